"""The Fetch's pregrasp and grasp controllers.

pregrasp: from the parked arm the robot finds the object's centre at its grasp height in the
head camera's depth (the segmented cloud above the fitted table, placed by the believed camera
pose), then moves the open hand to beside it, PREGRASP_BACK_M short of it along the approach
(the gripper's x axis, the world's +x), through a waypoint above and behind.
grasp: slides in to the centre, reads the open hand's own load on the wrist (the baseline
the lift's weight test needs: once closed, the grip passes the stand's contact forces to the
wrist), closes the fingers to the force limit and judges from the
finger encoders and the motors' force that the object is in hand: both fingers stopped short
of closed, and the grip force held at the limit. It then holds at HOLD_FORCE_FRACTION of the
limit (see there).
"""

from __future__ import annotations

import numpy as np

from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import (
    Outcome,
    cartesian_move,
    object_centre_m,
    solve_pose,
    weight_load_n,
)
from sim_worker.sim.fetch_scene import FetchScene

#: The pregrasp: the hand this far short of the object along the approach.
PREGRASP_BACK_M = 0.10
#: The approach waypoint: above and behind the pregrasp, clear of the stand and the table.
APPROACH_UP_M = 0.08
APPROACH_BACK_M = 0.08
#: A depth camera sees a round handle's near face: its visible points' centre lies about
#: 2r/π (1 cm for these handles) in front of the axis, so the hand's target is that far beyond.
VISIBLE_FACE_OFFSET_M = 0.01
#: Slides and the close are slow, so a contact does not knock the object out.
SLIDE_SPEED_RAD_S = 0.3
REACH_SPEED_RAD_S = 1.0
#: In hand: each finger stopped at least this far short of closed (something between them)...
MIN_FINGER_GAP_M = 0.003
#: ...and the motors' force held at this fraction of the limit.
HELD_FORCE_FRACTION = 0.9
GRIP_SETTLE_S = 0.2
#: Once in hand the fingers hold at this fraction of the limit, where the motors' forces still
#: differ with the fingers' positions: the pair then centres the object in the hand instead of
#: sliding across it as one.
HOLD_FORCE_FRACTION = 0.75


def pregrasp(scene: FetchScene, obj: ObjectSpec) -> tuple[Outcome, np.ndarray | None]:
    """Move the open hand beside obj; returns the outcome and the grasp target (3,) m the
    robot found (None when it found none)."""
    centre = object_centre_m(scene, obj)
    if centre is None:
        return Outcome(False, f"{obj.name} is not in the head camera's view"), None
    target = centre + np.array([VISIBLE_FACE_OFFSET_M, 0.0, 0.0])
    pre = target - np.array([PREGRASP_BACK_M, 0.0, 0.0])
    approach = pre + np.array([-APPROACH_BACK_M, 0.0, APPROACH_UP_M])
    seed = scene.fetch.arm.ready_q
    q_approach = solve_pose(scene, approach, seed)
    q_pre = None if q_approach is None else solve_pose(scene, pre, q_approach)
    if q_approach is None or q_pre is None:
        return Outcome(False, f"the pregrasp beside {obj.name} is out of the arm's reach"), None
    scene.move_fingers(scene.fetch.open_m)
    scene.move_arm(q_approach, REACH_SPEED_RAD_S)
    scene.move_arm(q_pre, SLIDE_SPEED_RAD_S)
    readings = {"target_x_m": float(target[0]), "target_y_m": float(target[1])}
    return Outcome(True, "hand beside the object", readings), target


def grasp(scene: FetchScene, target_m: np.ndarray) -> Outcome:
    """Slide the hand's centre to target_m (3,) m, close to the force limit, and judge."""
    if cartesian_move(scene, target_m, SLIDE_SPEED_RAD_S) is None:
        return Outcome(False, "the grasp pose is out of the arm's reach")
    empty_n = weight_load_n(scene)  # the open hand's own load, before it touches anything
    scene.move_fingers(scene.fetch.closed_m)
    scene.hold(GRIP_SETTLE_S)
    verdict = judge_grip(scene)
    if verdict.ok:
        scene.squeeze_fingers(HOLD_FORCE_FRACTION * scene.fetch.max_force_n)
    return Outcome(verdict.ok, verdict.reason, {**verdict.readings, "empty_load_n": empty_n})


def judge_grip(scene: FetchScene) -> Outcome:
    """In hand when both fingers stopped short of closed and the grip force holds."""
    f = scene.fetch
    fingers = scene.finger_positions_m()
    force = scene.grip_force_n()
    readings = {
        "finger_r_m": float(fingers[0]),
        "finger_l_m": float(fingers[1]),
        "grip_force_n": float(np.min(force)),
        "max_grip_force_n": float(np.max(force)),
    }
    if np.any(fingers < f.closed_m + MIN_FINGER_GAP_M):
        return Outcome(False, "the fingers closed on nothing", readings)
    if np.any(force < HELD_FORCE_FRACTION * f.max_force_n):
        return Outcome(False, "the grip force does not hold", readings)
    return Outcome(
        True, "in hand: the fingers stopped short of closed at the force limit", readings
    )
