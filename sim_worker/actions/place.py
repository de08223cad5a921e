"""The Fetch's place controller: the held object back where it was taken from.

The hand goes above the place it grasped the object (the encoders' record of the grasp pose,
less how far the object slid across the hand since, by the finger encoders) and lowers
guarded: in LOWER_STEP_M steps, each settled before the wrist's load is read, so the
hand's own acceleration (9.5 kg of gripper and fingers) never reads as a support. The support
has the object when the load fell by half its weight. Met near the place, the hand opens,
backs out along the approach and rises. Met higher (a peg on the socket's rim, or something
in the socket), it backs up and tries again beside it, along a small spiral (a peg-in-hole
search); met high at every try, the robot lifts back, keeps holding and says where it met it.
"""

from __future__ import annotations

import numpy as np

from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import (
    GRAVITY_M_S2,
    Outcome,
    cartesian_move,
    solve_pose,
    weight_load_n,
)
from sim_worker.actions.grasp import PREGRASP_BACK_M, SLIDE_SPEED_RAD_S
from sim_worker.sim.fetch_scene import FetchScene

#: The lowering starts this far above the grasp pose (clear of a socket's plug) and may go
#: this far below it.
ABOVE_M = 0.04
BELOW_M = 0.005
LOWER_STEP_M = 0.002
#: Within FINE_FROM_M of the place the steps are FINE_STEP_M: a peg that lands on the socket's
#: rim is then pressed by a fraction of a millimetre of servo travel, not enough to turn it in
#: the grip before the search moves it aside.
FINE_FROM_M = 0.03
FINE_STEP_M = 0.0003
GUARDED_SPEED_RAD_S = 0.1
#: Each step's load: readings over LOAD_READ_S after LOAD_SETTLE_S of stillness.
LOAD_SETTLE_S = 0.1
LOAD_READ_S = 0.05
#: The support has the object when the load fell by this fraction of its weight.
UNLOADED_FRACTION = 0.5
#: Met higher than this above the place: the peg is not in its socket.
PLACED_WITHIN_M = 0.005
RETREAT_UP_M = 0.1
#: The peg-in-hole search: the lowering is tried at the place, then at points of a square
#: spiral around it, SEARCH_STEP_M apart out to SEARCH_RADIUS_M (the socket leaves half a
#: millimetre per side, less than the tool's tilt in the grip moves its peg), backing up
#: SEARCH_BACKUP_M between tries.
SEARCH_STEP_M = 0.0004
SEARCH_RADIUS_M = 0.0012
SEARCH_BACKUP_M = 0.003
#: A servo's steady error under load: a joint whose encoder ends farther than this from its
#: command is re-commanded by the difference, up to ARRIVE_TRIES times: a turned hand's forearm
#: roll ends short enough to miss the socket (decision 0042).
ARRIVE_TOLERANCE_RAD = 0.001
ARRIVE_TRIES = 3


def search_offsets_m() -> list[tuple[float, float]]:
    """The search's (dx, dy) m: the place, then rings of the square grid SEARCH_STEP_M apart,
    nearest first, out to SEARCH_RADIUS_M."""
    n = round(SEARCH_RADIUS_M / SEARCH_STEP_M)
    cells = [(i, j) for i in range(-n, n + 1) for j in range(-n, n + 1)]
    cells.sort(key=lambda c: (max(abs(c[0]), abs(c[1])), c[0] * c[0] + c[1] * c[1], c))
    return [(i * SEARCH_STEP_M, j * SEARCH_STEP_M) for i, j in cells]


def lower_until_unloaded(
    scene: FetchScene, xy_m: np.ndarray, bottom_z_m: float, held_n: float, drop_n: float
) -> tuple[float, bool] | None:
    """Lower the hand at xy_m (2,) in LOWER_STEP_M steps down to bottom_z_m until the load
    falls below held_n - drop_n; returns (the hand's height m when it fell or at the bottom,
    whether it fell), or None when a step is out of reach."""
    here, _ = scene.believed_hand()
    z = float(here[2])
    q = scene.encoders_rad()
    fine_from_z = bottom_z_m + BELOW_M + FINE_FROM_M
    while z > bottom_z_m:
        step = LOWER_STEP_M if z > fine_from_z else FINE_STEP_M
        z = max(bottom_z_m, z - step)
        solved = solve_pose(scene, np.array([xy_m[0], xy_m[1], z]), q)
        if solved is None:
            return None
        q = solved
        scene.move_arriving(q, GUARDED_SPEED_RAD_S, ARRIVE_TOLERANCE_RAD, ARRIVE_TRIES)
        if weight_load_n(scene, LOAD_READ_S, LOAD_SETTLE_S) < held_n - drop_n:
            return float(scene.believed_hand()[0][2]), True
    return z, False


def _search(
    scene: FetchScene, place_m: np.ndarray, held_n: float, drop_n: float
) -> tuple[float, bool] | None:
    """Lower at the place, then at each search offset while the support is met high; the
    last (met height m, fell) or None when out of reach."""
    result = None
    for dx, dy in search_offsets_m():
        xy = place_m[:2] + np.array([dx, dy])
        if result is not None:  # back up off the rim, then beside it
            here, _ = scene.believed_hand()
            cartesian_move(
                scene, np.array([here[0], here[1], here[2] + SEARCH_BACKUP_M]), SLIDE_SPEED_RAD_S
            )
            here, _ = scene.believed_hand()
            cartesian_move(scene, np.array([xy[0], xy[1], here[2]]), SLIDE_SPEED_RAD_S)
        result = lower_until_unloaded(scene, xy, float(place_m[2]) - BELOW_M, held_n, drop_n)
        if result is None or not result[1] or result[0] - place_m[2] <= PLACED_WITHIN_M:
            break
    return result


def held_shift_m(scene: FetchScene, grasp_fingers_m: np.ndarray) -> np.ndarray:
    """How far (3,) m, world, the object moved in the hand since it was grasped, by the finger
    encoders: the two fingers press equally once it is off its support, so together they can
    slide across the hand; the object's centre is (right - left) / 2 along the gripper's y."""
    now = scene.finger_positions_m()
    moved = ((now[0] - now[1]) - (grasp_fingers_m[0] - grasp_fingers_m[1])) / 2.0
    return moved * scene.wrist_world_rotation()[:, 1]


def place(
    scene: FetchScene,
    obj: ObjectSpec,
    grasp_pose_m: np.ndarray,
    grasp_fingers_m: np.ndarray,
    grasp_rotation: np.ndarray,
) -> Outcome:
    """Set obj down where it was grasped: the hand at grasp_pose_m (3,) m turned as
    grasp_rotation (3, 3) (both by the encoders at the grasp), with the fingers at
    grasp_fingers_m (2,) m, less the slide of the object in the hand since. The place's moves
    keep grasp_rotation (it becomes scene.hand_rotation): the servos hold a turned hand a little
    short of its command, 20 mrad on the forearm roll, and the peg 9 cm below the pads swings
    2 mm with it (decision 0042)."""
    grasp_pose_m = grasp_pose_m - held_shift_m(scene, grasp_fingers_m)
    scene.hand_rotation = np.asarray(grasp_rotation, float)
    above = grasp_pose_m + np.array([0.0, 0.0, ABOVE_M])
    if cartesian_move(scene, above, SLIDE_SPEED_RAD_S) is None:
        return Outcome(False, "the place above the socket is out of the arm's reach")
    held_n = weight_load_n(scene)
    drop_n = UNLOADED_FRACTION * obj.mass_kg * GRAVITY_M_S2
    result = _search(scene, grasp_pose_m, held_n, drop_n)
    if result is None:
        return Outcome(False, "the place is out of the arm's reach")
    met_z, fell = result
    readings = {"met_above_place_m": met_z - float(grasp_pose_m[2])}
    if not fell:
        return Outcome(False, "lowered to the bottom and the load never fell", readings)
    if met_z - grasp_pose_m[2] > PLACED_WITHIN_M:
        here, _ = scene.believed_hand()
        cartesian_move(scene, here + np.array([0.0, 0.0, ABOVE_M]), SLIDE_SPEED_RAD_S)
        return Outcome(
            False,
            f"met a support {100 * readings['met_above_place_m']:.1f} cm above the place at "
            f"every one of {len(search_offsets_m())} tries (the socket occupied, or the peg on "
            "its rim); still holding the object",
            readings,
        )
    scene.move_fingers(scene.fetch.open_m)
    here, _ = scene.believed_hand()
    back = here - PREGRASP_BACK_M * scene.hand_rotation[:, 0]  # out along the approach
    cartesian_move(scene, back, SLIDE_SPEED_RAD_S)
    cartesian_move(scene, back + np.array([0.0, 0.0, RETREAT_UP_M]), SLIDE_SPEED_RAD_S)
    return Outcome(
        True, "placed: the support took the load, the hand opened and backed out", readings
    )
