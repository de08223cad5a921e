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

import math

import mujoco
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
#: The hand may turn this far (whole degrees) about the vertical to close across the narrowest
#: width; it turns only for a gain of more than GRASP_WIDTH_GAIN_M.
GRASP_YAW_RANGE_DEG = 30
GRASP_WIDTH_GAIN_M = 0.0005
#: Slides and the close are slow, so a contact does not knock the object out.
SLIDE_SPEED_RAD_S = 0.3
REACH_SPEED_RAD_S = 1.0
#: In hand: each finger stopped at least this far short of closed (something between them)...
MIN_FINGER_GAP_M = 0.003
#: ...and the motors' force held at this fraction of the limit.
HELD_FORCE_FRACTION = 0.9
GRIP_SETTLE_S = 0.2
#: A free object: the fingers close at TOUCH_SPEED_M_S and each stops when its motor pushes
#: TOUCH_FORCE_N more than moving it takes (by statics an 18 cm tin tips under 0.3 N at its
#: grasp height; the vendored fingers weigh 4 kg each, so they must also meet it slowly).
TOUCH_SPEED_M_S = 0.003
TOUCH_FORCE_N = 0.3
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
    yaw = grasp_yaw_rad(scene, obj)
    if yaw != 0.0:
        scene.hand_rotation = yaw_rotation(yaw) @ scene.fetch.arm.grasp_rotation
    a = scene.hand_rotation[:, 0]  # the approach: the gripper's x axis
    pre = target - PREGRASP_BACK_M * a
    approach = pre + np.array([-APPROACH_BACK_M * a[0], -APPROACH_BACK_M * a[1], APPROACH_UP_M])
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


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """The world rotation (3, 3) by yaw_rad about the vertical."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _widths_m(model: mujoco.MjModel, geom: int, directions: np.ndarray) -> np.ndarray | None:
    """The geom's width (m) along each horizontal unit direction (K, 2) of its body's frame, or
    None when it is round (the same every way)."""
    kind = model.geom_type[geom]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
    xy = rot.reshape(3, 3)[:2, :2]  # geom frame -> body frame, horizontal part
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[geom]
        start = model.mesh_vertadr[mesh]
        points = model.mesh_vert[start : start + model.mesh_vertnum[mesh], :2] @ xy.T
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        hx, hy = model.geom_size[geom][:2]
        points = np.array([[hx, hy], [hx, -hy], [-hx, hy], [-hx, -hy]]) @ xy.T
    else:
        return None
    along = points @ directions.T
    return np.asarray(along.max(axis=0) - along.min(axis=0))


def grasp_yaw_rad(scene: FetchScene, obj: ObjectSpec) -> float:
    """The hand's turn about the vertical (rad, within ±GRASP_YAW_RANGE_DEG) that closes the
    fingers across the object's narrowest width at its grasp height, by its model's geometry:
    flat pads on a hexagon's corners turn it in the grip until they meet flats (30° later, and
    then its square peg no longer fits the socket). Round parts, and ties, keep the spec's
    orientation (0)."""
    m = scene.model
    body = int(m.body(obj.name).id)
    grasp_z = float(obj.grasp_site_m[2])
    candidates = sorted(
        range(-GRASP_YAW_RANGE_DEG, GRASP_YAW_RANGE_DEG + 1), key=lambda d: (abs(d), -d)
    )
    closing = np.array(
        [[-math.sin(math.radians(d)), math.cos(math.radians(d))] for d in candidates]
    )
    widest = np.zeros(len(candidates))
    for geom in np.flatnonzero(m.geom_bodyid == body):
        if m.geom_contype[geom] == 0 or abs(m.geom_pos[geom][2] - grasp_z) > m.geom_rbound[geom]:
            continue  # not solid, or nowhere near the grasp height
        widths = _widths_m(m, int(geom), closing)
        if widths is not None:
            widest = np.maximum(widest, widths)
    best = int(np.argmin(widest))  # the first minimum: the smallest turn
    if widest[best] >= widest[0] - GRASP_WIDTH_GAIN_M:
        return 0.0
    return math.radians(candidates[best])


def grasp(scene: FetchScene, target_m: np.ndarray, free: bool = False) -> Outcome:
    """Slide the hand's centre to target_m (3,) m, close to the force limit, and judge. free:
    the object stands free (on the table, not in a socket): the fingers first close one by one
    until each touches it, so neither pushes it over before the other holds it."""
    if cartesian_move(scene, target_m, SLIDE_SPEED_RAD_S) is None:
        return Outcome(False, "the grasp pose is out of the arm's reach")
    empty_n = weight_load_n(scene)  # the open hand's own load, before it touches anything
    scene.close_fingers_touching(TOUCH_SPEED_M_S, TOUCH_FORCE_N)
    touch = scene.finger_positions_m()
    scene.move_fingers(scene.fetch.closed_m)
    scene.hold(GRIP_SETTLE_S)
    verdict = judge_grip(scene)
    if verdict.ok:
        scene.squeeze_fingers(HOLD_FORCE_FRACTION * scene.fetch.max_force_n)
    readings = {
        **verdict.readings,
        "empty_load_n": empty_n,
        "touch_finger_r_m": float(touch[0]),
        "touch_finger_l_m": float(touch[1]),
    }
    return Outcome(verdict.ok, verdict.reason, readings)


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
