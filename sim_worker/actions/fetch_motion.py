"""What the Fetch's grasp, lift and place controllers share: Cartesian moves of the grasp site
by IK on the encoders, the object's cloud in the head camera's depth, and the outcome record.

Every target comes from what the robot senses (its encoders, the depth image placed by the
believed camera pose, its object model); none from ground truth. World frame: X forward,
Y left, Z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.objects import ObjectSpec
from sim_worker.sim.camera import project
from sim_worker.sim.fetch_scene import FetchScene, ForceGuard, MoveResult
from sim_worker.sim.object_mjcf import STAND_TOP_Z_M
from sim_worker.sim.segmentation import segment_above_fitted_table

#: IK must put the grasp site this close to a target, or the move is refused.
IK_TOLERANCE_M = 0.002
#: A Cartesian move goes through a waypoint every this many metres.
WAYPOINT_STEP_M = 0.02
#: The object's points: within this of its grasp height (its handle or body there).
GRASP_BAND_M = 0.02
#: Fewer points than this in the grasp band: the object is not in view.
MIN_OBJECT_POINTS = 30
GRAVITY_M_S2 = 9.81
#: column_views: a ray ends "at" a point within this along the ray (several σ of the depth
#: noise at a metre, 1.9 mm).
RAY_TOLERANCE_M = 0.01
#: A move ends when the joints are slower than a milliradian per second, but the heavily damped
#: arm still creeps: the wrist's reading settles to a tenth of the tools' weight within 1 s.
LOAD_SETTLE_S = 1.0


@dataclass(frozen=True, slots=True)
class Outcome:
    """An action's verdict from the robot's own sensing: ok, a reason (why not, or what
    held), and the readings it judged (JSON-ready floats)."""

    ok: bool
    reason: str
    readings: dict[str, float] = field(default_factory=dict)


def support_z_m(scene: FetchScene, obj: ObjectSpec) -> float:
    """The top of what obj rests on (m): the stand's post or the table, from the world model."""
    top = scene.fixtures.table_top_z_m
    return top + STAND_TOP_Z_M if obj.rests_on == "stand" else top


def object_centre_m(scene: FetchScene, obj: ObjectSpec) -> np.ndarray | None:
    """The object's centre (3,) m at its grasp height, from one depth frame: the median (x, y)
    of the segmented points within GRASP_BAND_M of that height; None when too few."""
    cloud = segment_above_fitted_table(
        scene.depth_frame(),
        scene.intrinsics,
        scene.believed_camera(),
        scene.fixtures.table_top_z_m,
        scene.fixtures.table_xy_bounds_m,
    )
    grasp_z = support_z_m(scene, obj) + float(obj.grasp_site_m[2])
    band = cloud[np.abs(cloud[:, 2] - grasp_z) < GRASP_BAND_M]
    if len(band) < MIN_OBJECT_POINTS:
        return None
    return np.array([float(np.median(band[:, 0])), float(np.median(band[:, 1])), grasp_z])


def solve_pose(scene: FetchScene, target_m: np.ndarray, seed_q: np.ndarray) -> np.ndarray | None:
    """Encoder-space joints (7,) rad that put the grasp site at target_m (3,) in the hand's
    current grasp orientation (scene.hand_rotation), or None when IK cannot within
    IK_TOLERANCE_M."""
    rot = scene.hand_rotation
    result = scene.ik.solve(np.asarray(target_m, float), rot, seed_q)
    if result.position_error_m > IK_TOLERANCE_M:
        return None
    return result.q


def cartesian_move(
    scene: FetchScene,
    target_m: np.ndarray,
    speed_rad_s: float,
    guard: ForceGuard | None = None,
) -> MoveResult | None:
    """Move the grasp site in a straight line from where the encoders put it to target_m (3,),
    through a waypoint every WAYPOINT_STEP_M; None when a waypoint is out of reach. A guard
    that trips ends the move there."""
    start, _ = scene.believed_hand()
    q = scene.encoders_rad()
    steps = max(1, int(np.ceil(np.linalg.norm(target_m - start) / WAYPOINT_STEP_M)))
    path = []
    for k in range(1, steps + 1):
        solved = solve_pose(scene, start + (target_m - start) * (k / steps), q)
        if solved is None:
            return None
        path.append(q := solved)
    result = None
    for q_way in path:
        result = scene.move_arm(q_way, speed_rad_s, guard)
        if result.stopped:
            break
    return result


def weight_load_n(
    scene: FetchScene, duration_s: float = 0.2, settle_s: float = LOAD_SETTLE_S
) -> float:
    """The load the wrist carries (N), upward positive: the force readings of duration_s
    averaged after settle_s of stillness, turned into the world by the encoders' kinematics."""
    scene.hold(settle_s)
    force = scene.wrist_force_mean_n(duration_s)
    return float((scene.wrist_world_rotation() @ force)[2])


def column_views(
    scene: FetchScene, centre_m: np.ndarray, z_lo_m: float, z_hi_m: float, count: int = 5
) -> tuple[int, int, int]:
    """Look along the head camera's rays at `count` points of the vertical segment at
    centre_m's (x, y) from z_lo_m to z_hi_m: (occupied, clear, hidden) counts. A ray is
    occupied when its depth ends within RAY_TOLERANCE_M of the point, clear when it passes
    beyond that, hidden when something nearer blocks it (or no depth)."""
    depth = scene.depth_frame()
    pose = scene.believed_camera()
    points = np.array([[centre_m[0], centre_m[1], z] for z in np.linspace(z_lo_m, z_hi_m, count)])
    pixels, point_depths = project(points, pose, scene.intrinsics)
    occupied = clear = hidden = 0
    h, w = depth.shape
    for (u, v), point_depth in zip(pixels, point_depths, strict=True):
        col, row = round(float(u)), round(float(v))
        if not (0 <= row < h and 0 <= col < w) or depth[row, col] <= 0.0:
            hidden += 1
            continue
        gap = float(depth[row, col]) - float(point_depth)
        if gap < -RAY_TOLERANCE_M:
            hidden += 1
        elif gap > RAY_TOLERANCE_M:
            clear += 1
        else:
            occupied += 1
    return occupied, clear, hidden
