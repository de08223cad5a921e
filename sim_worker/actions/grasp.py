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
from collections import OrderedDict

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import (
    Outcome,
    cartesian_move,
    object_centre_m,
    solve_pose,
    weight_load_n,
)
from sim_worker.sim.fetch_scene import TOUCH_MAX_S, FetchScene
from sim_worker.sim.fetch_world import fetch_world_model

#: The pregrasp: the hand this far short of the object along the approach.
PREGRASP_BACK_M = 0.10
#: The approach waypoint: above and behind the pregrasp, clear of the stand and the table.
APPROACH_UP_M = 0.08
APPROACH_BACK_M = 0.08
#: The near face's depth is read at this many points evenly across the object's silhouette
#: (see visible_face_offset_m).
FACE_SAMPLES = 101
#: A round part's outline: a polygon of this many corners.
ROUND_CORNERS = 64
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
#: A lone finger's probe (see centre_on_handle) judges a touch only after this much travel: a
#: 4 kg finger on a 5000 N/m servo with damping 20 rings (ζ 0.07, decaying in 0.4 s) at the
#: ramp's start with ~0.4 N, more than the touch. The handles lie 14 mm or more inside the
#: open fingers.
PROBE_ARMED_AFTER_M = 0.003
#: The fingers, reopened after a probe, ring as long: they settle this long before the next.
PROBE_SETTLE_S = 1.0
#: Once in hand the fingers hold at this fraction of the limit, where the motors' forces still
#: differ with the fingers' positions: the pair then centres the object in the hand instead of
#: sliding across it as one.
HOLD_FORCE_FRACTION = 0.75
#: Object shapes kept compiled (shape_model); the least recently used is dropped first.
SHAPE_CACHE_SIZE = 16
_SHAPES: OrderedDict[str, mujoco.MjModel] = OrderedDict()


def shape_model(scene: FetchScene, obj: ObjectSpec) -> mujoco.MjModel:
    """The model obj's shape is read from: the Fetch world compiled with obj, the spec the robot
    believes, never the scene's own body (in an identify trial the scene holds an object the
    robot has yet to tell apart). Compiled once per spec; the object's body-frame geometry does
    not depend on the rest of the world."""
    key = obj.model_dump_json()
    model = _SHAPES.pop(key, None)
    if model is None:
        model = fetch_world_model(obj, scene.fetch)
    _SHAPES[key] = model
    while len(_SHAPES) > SHAPE_CACHE_SIZE:
        _SHAPES.popitem(last=False)
    return model


def pregrasp(scene: FetchScene, obj: ObjectSpec) -> tuple[Outcome, np.ndarray | None]:
    """Move the open hand beside obj; returns the outcome and the grasp target (3,) m the
    robot found (None when it found none)."""
    centre = object_centre_m(scene, obj)
    if centre is None:
        return Outcome(False, f"{obj.name} is not in the head camera's view"), None
    view = centre[:2] - scene.believed_camera().position_m[:2]
    view /= np.linalg.norm(view)
    offset_m = visible_face_offset_m(shape_model(scene, obj), obj, view)
    target = centre + offset_m * np.array([view[0], view[1], 0.0])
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


_GEOM = mujoco.mjtGeom
ROUND_GEOMS = frozenset(
    int(k) for k in (_GEOM.mjGEOM_CYLINDER, _GEOM.mjGEOM_CAPSULE, _GEOM.mjGEOM_SPHERE)
)


def _outline_xy(model: mujoco.MjModel, geom: int) -> np.ndarray | None:
    """The geom's horizontal outline points (K, 2) m in its body's frame (a round part's as a
    ROUND_CORNERS-gon), or None for a kind without one."""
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
    elif int(kind) in ROUND_GEOMS:
        turn = np.linspace(0.0, 2.0 * math.pi, ROUND_CORNERS, endpoint=False)
        points = model.geom_size[geom][0] * np.c_[np.cos(turn), np.sin(turn)]
    else:
        return None
    return np.asarray(points + model.geom_pos[geom][:2])


def _grasp_height_geoms(model: mujoco.MjModel, obj: ObjectSpec) -> list[int]:
    """obj's solid geoms that reach its grasp height."""
    body = int(model.body(obj.name).id)
    grasp_z = float(obj.grasp_site_m[2])
    near = np.abs(model.geom_pos[:, 2] - grasp_z) <= model.geom_rbound
    solid = (model.geom_bodyid == body) & (model.geom_contype != 0) & near
    return [int(g) for g in np.flatnonzero(solid)]


def visible_face_offset_m(model: mujoco.MjModel, obj: ObjectSpec, view_xy: np.ndarray) -> float:
    """How far (m) obj's axis lies beyond the median of its visible points at its grasp height,
    seen along the horizontal unit direction view_xy (2,), by its model: the median, across its
    silhouette, of its near face's depth. A depth camera samples the silhouette evenly across, so
    a round handle's median is (√3/2)r in front of its axis (not its arc's mean, 2r/π), a hexagon
    seen across its flats its apothem."""
    outlines = [_outline_xy(model, g) for g in _grasp_height_geoms(model, obj)]
    points = np.concatenate([p for p in outlines if p is not None])
    along = points @ view_xy
    across = points @ np.array([-view_xy[1], view_xy[0]])
    ring = ConvexHull(np.c_[across, along]).vertices  # counter-clockwise
    a, b = np.c_[across, along][ring], np.c_[across, along][np.roll(ring, -1)]
    near = []
    for s in np.linspace(across.min(), across.max(), FACE_SAMPLES)[1:-1]:
        crossing = (a[:, 0] - s) * (b[:, 0] - s) <= 0.0
        crossing &= a[:, 0] != b[:, 0]
        t = (s - a[crossing, 0]) / (b[crossing, 0] - a[crossing, 0])
        near.append(float(np.min(a[crossing, 1] + t * (b[crossing, 1] - a[crossing, 1]))))
    return -float(np.median(near))


def _widths_m(model: mujoco.MjModel, geom: int, directions: np.ndarray) -> np.ndarray | None:
    """The geom's width (m) along each horizontal unit direction (K, 2) of its body's frame, or
    None when it is round (the same every way)."""
    if int(model.geom_type[geom]) in ROUND_GEOMS:
        return None
    points = _outline_xy(model, geom)
    if points is None:
        return None
    along = points @ directions.T
    return np.asarray(along.max(axis=0) - along.min(axis=0))


def grasp_yaw_rad(scene: FetchScene, obj: ObjectSpec) -> float:
    """The hand's turn about the vertical (rad, within ±GRASP_YAW_RANGE_DEG) that closes the
    fingers across the object's narrowest width at its grasp height, by its model's geometry:
    flat pads on a hexagon's corners turn it in the grip until they meet flats (30° later, and
    then its square peg no longer fits the socket). Round parts, and ties, keep the spec's
    orientation (0)."""
    m = shape_model(scene, obj)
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
    centred_m = 0.0
    if free:
        scene.close_fingers_touching(TOUCH_SPEED_M_S, TOUCH_FORCE_N)
    else:
        centred_m = centre_on_handle(scene)
    scene.move_fingers(scene.fetch.closed_m)
    scene.hold(GRIP_SETTLE_S)
    verdict = judge_grip(scene)
    if verdict.ok:
        scene.squeeze_fingers(HOLD_FORCE_FRACTION * scene.fetch.max_force_n)
    readings = {
        **verdict.readings,
        "empty_load_n": empty_n,
        "centred_by_m": centred_m,
    }
    return Outcome(verdict.ok, verdict.reason, readings)


def probe_finger_m(scene: FetchScene, finger: int) -> float | None:
    """Close one finger (0 or 1) alone at TOUCH_SPEED_M_S until its motor pushes TOUCH_FORCE_N
    beyond moving it, then reopen both; its travel (m) at the touch, or None when it closed on
    nothing. Encoder and motor force only."""
    m, d, f = scene.model, scene.data, scene.fetch
    act, qadr = int(scene.finger_actuators[finger]), int(scene.finger_qpos[finger])
    start = cmd = float(d.qpos[qadr])
    free_n = float(m.dof_damping[scene.finger_dof[finger]]) * TOUCH_SPEED_M_S
    touched = None
    for _ in range(round(TOUCH_MAX_S / m.opt.timestep)):
        cmd = max(f.closed_m, cmd - TOUCH_SPEED_M_S * m.opt.timestep)
        d.ctrl[act] = cmd
        mujoco.mj_step(m, d)
        armed = start - float(d.qpos[qadr]) > PROBE_ARMED_AFTER_M
        if armed and -float(d.actuator_force[act]) > free_n + TOUCH_FORCE_N:
            touched = float(d.qpos[qadr])
            break
        if cmd <= f.closed_m:
            break
    scene.move_fingers(f.open_m)
    scene.hold(PROBE_SETTLE_S)
    return touched


def centre_on_handle(scene: FetchScene) -> float:
    """Move the open hand across so the handle it straddles lies midway between the pads; the
    move (m, along the gripper's y). A tool standing loose in its socket tilts away from any
    finger that touches it until its peg jams, so a close with the hand off centre grips it
    tilted, and lifted it hangs straight with its peg beside the socket. Each finger alone
    touches it from its side: the handle pushed to the one jam, then to the other, by the same
    distance, so the mean of the two touches is where it stands upright. A finger that closes
    on nothing passed a handle lying far toward the other one (9-14 mm off centre in the misses
    measured): its touch counts as at closed, the nearest it could have been."""
    right = probe_finger_m(scene, 0)
    left = probe_finger_m(scene, 1)
    if right is None and left is None:
        return 0.0  # nothing between the fingers: the grasp's verdict will say so
    closed = scene.fetch.closed_m
    # the handle's centre along the gripper's y
    across_m = ((closed if right is None else right) - (closed if left is None else left)) / 2
    here, _ = scene.believed_hand()
    cartesian_move(scene, here + across_m * scene.wrist_world_rotation()[:, 1], SLIDE_SPEED_RAD_S)
    return across_m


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
