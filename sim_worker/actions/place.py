"""The Fetch's place controller: the held object back where it was taken from.

The hand goes above the place it grasped the object (the encoders' record of the grasp pose),
lowers guarded until the wrist's load falls (the support took the object's weight), opens,
backs out along the approach and rises. A support met well above the place (an occupied socket,
something in the way) stops the lowering early: the robot lifts back, keeps holding and
reports the height it met it at.
"""

from __future__ import annotations

import numpy as np

from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import (
    GRAVITY_M_S2,
    Outcome,
    cartesian_move,
    weight_load_n,
)
from sim_worker.actions.grasp import PREGRASP_BACK_M, SLIDE_SPEED_RAD_S
from sim_worker.sim.fetch_scene import FetchScene, ForceGuard, MoveResult

#: The lowering starts this far above the grasp pose and may go this far below it.
ABOVE_M = 0.015
BELOW_M = 0.01
GUARDED_SPEED_RAD_S = 0.1
#: The support has the object when the load fell by this fraction of its weight.
UNLOADED_FRACTION = 0.5
#: Met higher than this above the place: something occupies it.
OCCUPIED_ABOVE_M = 0.008
RETREAT_UP_M = 0.1
#: The peg-in-hole search: where the lowering is tried, relative to the grasp pose (x, y) m.
SEARCH_OFFSETS_M = (
    (0.0, 0.0),
    (-0.001, 0.0),
    (0.001, 0.0),
    (0.0, -0.001),
    (0.0, 0.001),
    (-0.002, 0.0),
    (0.002, 0.0),
    (0.0, -0.002),
    (0.0, 0.002),
)
#: The guard's running mean of the load: weight of each new reading.
GUARD_SMOOTHING = 0.05


def place(scene: FetchScene, obj: ObjectSpec, grasp_pose_m: np.ndarray) -> Outcome:
    """Set obj down at grasp_pose_m (3,) m (where the hand held it when it was grasped)."""
    above = grasp_pose_m + np.array([0.0, 0.0, ABOVE_M])
    if cartesian_move(scene, above, SLIDE_SPEED_RAD_S) is None:
        return Outcome(False, "the place above the socket is out of the arm's reach")
    held_n = weight_load_n(scene)
    weight_n = obj.mass_kg * GRAVITY_M_S2
    rotation = scene.wrist_world_rotation()

    mean_n = held_n

    def unloaded(force_n: np.ndarray) -> bool:
        # a running mean over about 1/GUARD_SMOOTHING readings: one noisy reading never trips it
        nonlocal mean_n
        mean_n += GUARD_SMOOTHING * (float((rotation @ force_n)[2]) - mean_n)
        return mean_n < held_n - UNLOADED_FRACTION * weight_n

    met_z, lowered = _search_lower(scene, grasp_pose_m, unloaded)
    readings = {"met_above_place_m": met_z - float(grasp_pose_m[2])}
    if lowered is None:
        return Outcome(False, "the place is out of the arm's reach", readings)
    if not lowered.stopped:
        return Outcome(False, "lowered to the bottom and the load never fell", readings)
    if met_z - grasp_pose_m[2] > OCCUPIED_ABOVE_M:
        cartesian_move(scene, above + np.array([0.0, 0.0, RETREAT_UP_M]), SLIDE_SPEED_RAD_S)
        return Outcome(
            False,
            f"met a support {100 * readings['met_above_place_m']:.1f} cm above the place at "
            f"every one of {len(SEARCH_OFFSETS_M)} tries (the socket occupied, or the peg on "
            "its rim); still holding the object",
            readings,
        )
    scene.move_fingers(scene.fetch.open_m)
    here, _ = scene.believed_hand()
    back = here - np.array([PREGRASP_BACK_M, 0.0, 0.0])
    cartesian_move(scene, back, SLIDE_SPEED_RAD_S)
    cartesian_move(scene, back + np.array([0.0, 0.0, RETREAT_UP_M]), SLIDE_SPEED_RAD_S)
    return Outcome(True, "placed: the support took the load, the hand opened and backed out", readings)


def _search_lower(
    scene: FetchScene, grasp_pose_m: np.ndarray, guard: ForceGuard
) -> tuple[float, MoveResult | None]:
    """Lower guarded at the place, and again at each SEARCH_OFFSETS_M beside it while the
    support is met early (a peg on the socket's rim: a peg-in-hole search); returns the height
    (m) the hand was stopped at and the last lowering."""
    lowered: MoveResult | None = None
    met_z = float("inf")
    for dx, dy in SEARCH_OFFSETS_M:
        place_here = grasp_pose_m + np.array([dx, dy, 0.0])
        if lowered is not None:  # back up above the rim and beside it
            cartesian_move(scene, place_here + np.array([0.0, 0.0, ABOVE_M]), SLIDE_SPEED_RAD_S)
        lowered = cartesian_move(
            scene, place_here - np.array([0.0, 0.0, BELOW_M]), GUARDED_SPEED_RAD_S, guard=guard
        )
        met_z = float(scene.believed_hand()[0][2])
        if lowered is None or not lowered.stopped or met_z - grasp_pose_m[2] <= OCCUPIED_ABOVE_M:
            break
    return met_z, lowered
