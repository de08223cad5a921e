"""The MuJoCo tool-stand scene: arm, head RGB-D camera, an object on a stand or table (stateful).

One `Scene` holds one MjModel, one MjData and one `mujoco.Renderer` (creating a renderer is
slow: docs/decisions/0006-one-blas-thread-and-one-renderer-per-process.md), reused for every
frame: RGB and depth come from one render pass, the
segmentation (tests only) from the renderer's segmentation mode. Create it after any fork, in
the process that renders. World frame: X forward, Y left, Z up, metres.

The object comes from an object spec (planner.objects; default: the library's screwdriver),
spliced into the MJCF (sim_worker/sim/object_mjcf.py), with optional extra objects fixed on the
table. Two worlds share the one MJCF (`world=`): "ideal", no geom collides and the tool is fixed
to its stand; "contact", the arm, the tool, the stand and the table collide, the tool is a free
body (in a socket of the stand), and the arm holds itself against gravity with finite gains and
torque limits (sim_worker/sim/contact_world.py). The ideal world is the default.

Ground truth (the true hand and tool poses, the stand's offset, the true camera pose and table
depth, the segmentation, contact forces and `last_move`, the tool's displacement and tilt) is
for evaluation and tests only; the robot senses through `sim_worker.sim.robot.Robot`. With
`truth_guarded` set, a ground-truth accessor called outside `with scene.evaluation():` raises
GroundTruthAccess naming it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from importlib import resources
from typing import NamedTuple

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # after MUJOCO_GL is set

from planner.objects import ObjectSpec, load_object
from sim_worker.errors import (
    InvalidArgument,
    PhysicsUnstable,
    SceneError,
    SimError,
    UnknownChoice,
)
from sim_worker.sim.camera import (
    CameraPose,
    Intrinsics,
    intrinsics_from_fovy,
    plane_depth_m,
    pose_from_mujoco,
)
from sim_worker.sim.contact_world import (
    FLOOR_PLANE_GEOM,
    POST_TOP_Z_M,
    ROBOT_COLLISION_GEOMS,
    WRIST_BODY,
    WRIST_FORCE_SENSOR,
    contact_spec,
    peg_socket_m,
)
from sim_worker.sim.head import (
    camera_frame,
    check_head,
    check_zoom,
    zoomed_fovy_deg,
    zoomed_intrinsics,
)
from sim_worker.sim.ik import ArmIk, IkResult
from sim_worker.sim.object_mjcf import TOOL_JOINT, TOOL_TIP_SITE, object_mjcf
from sim_worker.sim.segmentation import segment_cloud
from sim_worker.sim.textures import texture_assets

SCENE_XML = "tool_stand.xml"
CAMERA_NAME = "head"
HAND_SITE = "grasp"
HANDLE_SITE = "handle"
TOOL_BODY = "tool_stand"
TABLE_GEOM = "table_top"
WORLDS: tuple[str, ...] = ("ideal", "contact")

ARM_JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_yaw",
    "wrist_pitch",
    "wrist_roll",
)

# The arm hanging at the robot's side, elbow slightly bent: nothing of the robot is in the head
# camera's view (aspect 1, "tool-in-view").
PARK_Q = np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])

# A configuration with the hand about 7 cm right of the handle at the grasp orientation; used as
# an IK seed for moves that start far away (from the park pose).
READY_Q = np.array([0.501, 0.185, 0.115, 1.201, 0.107, 0.151, -0.174])

# World orientation of the hand frame at pregrasp: hand x forward, palm normal (hand y) to the
# robot's left (towards the handle, which the hand approaches from the right), hand z up.
GRASP_ROTATION = np.eye(3)

# Settling of move_joints with physics: stop when every joint is this close to its target and
# this slow, or after the step cap.
SETTLE_TOL_RAD = 2e-5
SETTLE_VEL_RAD_S = 1e-3
SETTLE_MAX_STEPS = 4000

# A folded arm, hand raised beside the head, clear of the table: contact-world moves whose
# straight joint path would sweep the hand through the table (from the park pose, whose hand
# hangs below the table top) go through it.
LIFT_Q = np.array([-0.95, 0.0, 0.0, 2.2, 0.0, -1.2, 0.0])
PATH_CHECK_STEP_RAD = 0.05
# When the leg from LIFT_Q down to a target collides, the planner tries a second waypoint with
# the hand this far above the target.
APPROACH_RISE_M = 0.05

# Moves in the contact world: the command ramps to the target at a joint speed a real arm's
# trajectory generator would allow, then physics runs until every arm joint has been slower
# than SETTLE_VEL_RAD_S for SETTLE_STILL_STEPS steps (gravity and contacts leave a tracking
# error, so no position tolerance), or for at most CONTACT_SETTLE_MAX_S.
MAX_JOINT_SPEED_RAD_S = 1.0
# A guarded move ramps at this speed instead: a contact stops it before the hand's momentum has
# pushed what it touched (a real arm's guarded approach is slow for the same reason).
GUARDED_JOINT_SPEED_RAD_S = 0.2
SETTLE_STILL_STEPS = 10
CONTACT_SETTLE_MAX_S = 2.0
# Time the tool is left to settle in its socket once, when a contact scene is built; every
# reset then puts it back at that rest pose.
TOOL_REST_SETTLE_S = 1.0
# The tool is out of its stand when its shaft tip has left the socket: above the post's top
# face, or beyond the socket's wall by more than this margin.
OUT_OF_STAND_MARGIN_M = 0.002
# An object resting on the table is out of place when it has tipped further than this.
TIPPED_OVER_RAD = 0.35
# The physics has gone wrong when the tool moves faster than this (a fall from the table ends
# at under 4 m/s; the arm's joints ramp at MAX_JOINT_SPEED_RAD_S) or is this far below the floor.
MAX_TOOL_SPEED_M_S = 10.0
BELOW_FLOOR_M = 0.05
# MuJoCo's warnings of a step it could not take faithfully (a non-finite qacc also resets mjData).
INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)
DEFAULT_OBJECT = "screwdriver"
#: An extra object's place on the table: world (x, y) m and yaw rad.
Placement = tuple[float, float, float]
#: A guarded move's stop test: the wrist load cell's noise-free reading (3,) N -> stop now.
MoveGuard = Callable[[np.ndarray], bool]

for _constant in (PARK_Q, READY_Q, LIFT_Q, GRASP_ROTATION):
    _constant.setflags(write=False)  # shared module constants: copy before changing


class GroundTruthAccess(SimError):
    """A ground-truth accessor of a guarded Scene was called outside `scene.evaluation()`."""

    def __init__(self, accessor: str) -> None:
        super().__init__(
            f"Scene.{accessor} is ground truth: read it only inside `with scene.evaluation():` "
            "(the robot senses through sim_worker.sim.robot.Robot)"
        )
        self.accessor = accessor


class MoveReport(NamedTuple):
    """What one move (or the settling of a reset) did.

    q: reached arm joints (7,) rad. max_contact_force_n: the largest normal force of any contact
    between the robot and the tool, stand, table or floor during the move (0 in the ideal world,
    where nothing collides; ground truth, evaluation only). sim_time_s: simulated duration.
    settled: False when the step or time cap ended the move. stopped: a guard stopped it.
    """

    q: np.ndarray
    max_contact_force_n: float
    sim_time_s: float
    settled: bool
    stopped: bool = False


class RgbdRenderer(mujoco.Renderer):
    """mujoco.Renderer that reads colour and depth from one render pass.

    The stock renderer renders the scene twice for RGB then depth (once per mode); the depth
    buffer of the colour pass holds the same geometry, so one mjr_render and one mjr_readPixels
    give both, at about half the cost. Uses the stock renderer's GL state (private attributes,
    checked against mujoco 4.0.1 by tests/sim_worker/test_scene.py, which compares with the
    stock depth mode).
    """

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 and z-depth (H, W) float32 metres of the current scene."""
        if self._mjr_context is None:
            raise SceneError("render_rgbd called after close()")
        if self._gl_context:
            self._gl_context.make_current()
        rgb = np.empty((self._height, self._width, 3), np.uint8)
        raw = np.empty((self._height, self._width), np.float32)
        mujoco.mjr_render(self._rect, self._scene, self._mjr_context)
        mujoco.mjr_readPixels(rgb, raw, self._rect, self._mjr_context)
        # Reversed-Z (mjDEPTH_ZEROFAR) buffer -> metric z-depth, as mujoco.Renderer does it.
        extent = self._model.stat.extent
        znear = np.float32(self._model.vis.map.znear * extent)
        zfar = np.float32(self._model.vis.map.zfar * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
        d_coef = np.float32(-0.5) * d_coef
        depth = (d_coef / (raw.astype(np.float64) + c_coef)).astype(np.float32)
        return np.flipud(rgb).copy(), np.flipud(depth).copy()


def _socket(obj: ObjectSpec) -> tuple[float, float, float] | None:
    if obj.rests_on != "stand" or obj.stand_peg is None:
        return None
    peg = obj.part(obj.stand_peg)
    half = (peg.size_m[0], peg.size_m[1], peg.size_m[2])
    return peg_socket_m(half, peg.pos_m[2])


def scene_xml(
    world: str, obj: ObjectSpec, extras: Sequence[tuple[ObjectSpec, Placement]] = ()
) -> tuple[str, dict[str, bytes]]:
    """The scene's MJCF with `obj` (and `extras`) spliced in, and its asset files."""
    xml = resources.files("sim_worker.sim.assets").joinpath(SCENE_XML).read_text(encoding="utf-8")
    carrier = (0.6, 0.0, 0.70)  # the stand's pos in SCENE_XML
    fragments = object_mjcf(obj, world, carrier, tuple(extras))
    if obj.rests_on == "table":
        head, rest = xml.split("<!-- stand -->", 1)
        xml = head + rest.split("<!-- /stand -->", 1)[1]
    for marker, text in (
        ("<!-- object assets -->", fragments.assets_xml),
        ("<!-- carried object -->", fragments.carried_xml),
        ("<!-- top-level objects -->", fragments.top_xml),
    ):
        if marker not in xml:
            raise SceneError(f"{SCENE_XML} has no {marker} marker")
        xml = xml.replace(marker, text)
    return xml, {**texture_assets(), **fragments.files}


def load_model(
    world: str = "ideal",
    obj: ObjectSpec | None = None,
    extras: Sequence[tuple[ObjectSpec, Placement]] = (),
) -> mujoco.MjModel:
    """The scene's MjModel for world ("ideal" or "contact") with the object `obj` (default: the
    library's screwdriver) and `extras` fixed on the table, with their generated textures."""
    if world not in WORLDS:
        raise UnknownChoice("world", world, WORLDS)
    obj = load_object(DEFAULT_OBJECT) if obj is None else obj
    xml, assets = scene_xml(world, obj, extras)
    try:
        if world == "ideal":
            return mujoco.MjModel.from_xml_string(xml, assets=assets)
        spec = mujoco.MjSpec.from_string(xml, assets=assets)
        return contact_spec(spec, _socket(obj)).compile()
    except ValueError as exc:
        raise SceneError(
            f"cannot load {SCENE_XML} with {obj.name!r} ({world} world): {exc}"
        ) from exc


def _yaw_quat(yaw_rad: float) -> np.ndarray:
    """Unit quaternion (4,) w, x, y, z of a turn by yaw_rad about the world's z axis."""
    return np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    index = int(mujoco.mj_name2id(model, kind, name))
    if index < 0:
        raise SceneError(f"{SCENE_XML} has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return index


class Scene:
    """The tool-stand scene and its head camera.

    width_px, height_px: rendered image size (must fit offwidth/offheight, 1280x960).
    physics: True -> move_joints drives the position actuators and steps physics until settled;
        False -> move_joints sets the joint positions directly (kinematic).
    world: "ideal" (nothing collides, the tool is fixed, gravity-compensated arm) or "contact"
        (collisions, a free tool, an arm held by its servos against gravity; needs physics).
    object_spec: the object the hand works on (default: the library's screwdriver).
    extra_objects: more objects (resting on the table) fixed at their placements, (x, y, yaw).
    """

    arm_joint_names: tuple[str, ...] = ARM_JOINT_NAMES

    def __init__(
        self,
        width_px: int = 320,
        height_px: int = 240,
        physics: bool = True,
        world: str = "ideal",
        object_spec: ObjectSpec | None = None,
        extra_objects: Sequence[tuple[ObjectSpec, Placement]] = (),
    ) -> None:
        if world not in WORLDS:
            raise UnknownChoice("world", world, WORLDS)
        if world == "contact" and not physics:
            raise InvalidArgument(
                "physics", physics, "True for the contact world (moves are physical)"
            )
        self.world = world
        self.object_spec = load_object(DEFAULT_OBJECT) if object_spec is None else object_spec
        self.extra_objects = tuple(extra_objects)
        self.model = load_model(world, self.object_spec, self.extra_objects)
        self.data = mujoco.MjData(self.model)
        m = self.model
        max_w, max_h = int(m.vis.global_.offwidth), int(m.vis.global_.offheight)
        if not (0 < width_px <= max_w and 0 < height_px <= max_h):
            raise InvalidArgument(
                "width_px x height_px", (width_px, height_px), f"sizes up to {max_w}x{max_h}"
            )
        self.width_px = int(width_px)
        self.height_px = int(height_px)
        self.physics = physics
        self.camera_id = _id(m, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME)
        self.hand_site_id = _id(m, mujoco.mjtObj.mjOBJ_SITE, HAND_SITE)
        self.handle_site_id = _id(m, mujoco.mjtObj.mjOBJ_SITE, HANDLE_SITE)
        tool_body = _id(m, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY)
        self.tool_mocap_id = int(m.body_mocapid[tool_body])
        self.tool_nominal_pos_m = m.body_pos[tool_body].copy()
        table = _id(m, mujoco.mjtObj.mjOBJ_GEOM, TABLE_GEOM)
        table_pos = m.geom_pos[table] + m.body_pos[m.geom_bodyid[table]]
        self.table_top_z_m = float(table_pos[2] + m.geom_size[table][2])
        half = m.geom_size[table][:2]
        self.table_xy_bounds_m = (table_pos[:2] - half, table_pos[:2] + half)
        joint_ids = [_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINT_NAMES]
        self._qpos_index = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self._dof_index = np.array([m.jnt_dofadr[j] for j in joint_ids])
        self._lower = m.jnt_range[joint_ids, 0].copy()
        self._upper = m.jnt_range[joint_ids, 1].copy()
        actuator_ids = [_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in ARM_JOINT_NAMES]
        self._actuator_index = np.array(actuator_ids)
        camera_body = int(m.cam_bodyid[self.camera_id])
        if np.any(m.body_pos[camera_body] != 0.0) or np.any(
            m.body_quat[camera_body] != [1, 0, 0, 0]
        ):
            raise SceneError(f"{SCENE_XML}: the head camera's body must be at the world origin")
        self._camera_rest_pos = m.cam_pos[self.camera_id].copy()
        self._camera_rest_quat = m.cam_quat[self.camera_id].copy()
        self._camera_rest_fovy_deg = float(m.cam_fovy[self.camera_id])
        self._head_rad = (0.0, 0.0)
        self._zoom = 1.0
        self.intrinsics: Intrinsics = intrinsics_from_fovy(
            self._camera_rest_fovy_deg, self.width_px, self.height_px
        )
        try:
            self.renderer = RgbdRenderer(m, self.height_px, self.width_px)
        except Exception as exc:  # mujoco raises plain Exceptions when no GL context exists
            raise SceneError(
                f"cannot create a {self.width_px}x{self.height_px} renderer "
                f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}; use egl): {exc}"
            ) from exc
        self._table_depth: np.ndarray | None = None
        self.ik = ArmIk(m, HAND_SITE, ARM_JOINT_NAMES)
        self.truth_guarded = False
        self._evaluating = 0
        self._last_move = MoveReport(PARK_Q.copy(), 0.0, 0.0, True)
        self.tool_nominal_quat = m.body_quat[tool_body].copy()
        self._handle_at_reset_m = np.zeros(3)
        self._tool_qpos_index: np.ndarray | None = None
        self._wrist_force_adr: int | None = None
        self._wrist_body_id = _id(m, mujoco.mjtObj.mjOBJ_BODY, WRIST_BODY)
        self._wrist_mass_kg = float(m.body_subtreemass[self._wrist_body_id])
        if world == "contact":
            self._init_contact_world()
        self.reset()

    def _init_contact_world(self) -> None:
        m = self.model
        tool_joint = _id(m, mujoco.mjtObj.mjOBJ_JOINT, TOOL_JOINT)
        adr, dof = int(m.jnt_qposadr[tool_joint]), int(m.jnt_dofadr[tool_joint])
        self._tool_qpos_index = np.arange(adr, adr + 7)
        self._tool_dof_index = np.arange(dof, dof + 6)
        self.tool_tip_site_id = _id(m, mujoco.mjtObj.mjOBJ_SITE, TOOL_TIP_SITE)
        self._floor_z_m = float(m.geom_pos[_id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_PLANE_GEOM)][2])
        robot = np.zeros(m.ngeom, bool)
        for name in ROBOT_COLLISION_GEOMS:
            robot[_id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = True
        self._is_robot_geom = robot
        self._force6 = np.zeros(6)
        self._check_data = mujoco.MjData(m)  # scratch state for path collision checks
        sensor = _id(m, mujoco.mjtObj.mjOBJ_SENSOR, WRIST_FORCE_SENSOR)
        self._wrist_force_adr = int(m.sensor_adr[sensor])
        # The rest pose of the tool relative to its stand: the model's nominal pose after the
        # tool has sunk into its contacts, with the arm parked.
        mujoco.mj_resetData(m, self.data)
        self.data.qpos[self._qpos_index] = PARK_Q
        self.data.ctrl[self._actuator_index] = PARK_Q
        for _ in range(round(TOOL_REST_SETTLE_S / m.opt.timestep)):
            mujoco.mj_step(m, self.data)
        rest = self.data.qpos[self._tool_qpos_index].copy()
        rest[:3] -= self.data.mocap_pos[self.tool_mocap_id]
        self._tool_rest_qpos = rest

    # -- ground truth guard -------------------------------------------------------------------

    @contextmanager
    def evaluation(self) -> Iterator[Scene]:
        """Within this block ground truth may be read even when `truth_guarded` is set: the
        evaluation of a trial (its errors, contact forces, tool displacement), never control."""
        self._evaluating += 1
        try:
            yield self
        finally:
            self._evaluating -= 1

    @contextmanager
    def guarded(self) -> Iterator[Scene]:
        """Set `truth_guarded` for the block (restored after it)."""
        before = self.truth_guarded
        self.truth_guarded = True
        try:
            yield self
        finally:
            self.truth_guarded = before

    def _truth(self, accessor: str) -> None:
        if self.truth_guarded and not self._evaluating:
            raise GroundTruthAccess(accessor)

    @property
    def last_move(self) -> MoveReport:
        """What the last move (or reset) did. Ground truth: evaluation only."""
        self._truth("last_move")
        return self._last_move

    # -- state ---------------------------------------------------------------------------------

    def reset(
        self,
        object_offset_m: Sequence[float] | np.ndarray = (0.0, 0.0),
        q_arm: np.ndarray | None = None,
        stand_jitter_m: Sequence[float] | np.ndarray = (0.0, 0.0),
        stand_yaw_rad: float = 0.0,
    ) -> None:
        """Arm to q_arm (default: PARK_Q) at rest; tool stand moved by (dx, dy) m on the table.

        stand_jitter_m (dx, dy) m and stand_yaw_rad (about the stand's vertical axis): a
        trial's jitter of the tool's pose, applied to the stand with the tool in its socket
        (whose clearance is far smaller than the jitter).
        """
        offset = np.asarray(object_offset_m, float).reshape(-1)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise InvalidArgument("object_offset_m", object_offset_m, "(dx_m, dy_m), finite")
        jitter = np.asarray(stand_jitter_m, float).reshape(-1)
        if jitter.shape != (2,) or not np.all(np.isfinite(jitter)):
            raise InvalidArgument("stand_jitter_m", stand_jitter_m, "(dx_m, dy_m), finite")
        if not math.isfinite(stand_yaw_rad):
            raise InvalidArgument("stand_yaw_rad", stand_yaw_rad, "a finite angle (rad)")
        q = PARK_Q if q_arm is None else self._check_q("q_arm", q_arm)
        mujoco.mj_resetData(self.model, self.data)
        self._place_camera(0.0, 0.0, 1.0)
        shift = offset + jitter
        self.data.mocap_pos[self.tool_mocap_id] = self.tool_nominal_pos_m + np.array(
            [shift[0], shift[1], 0.0]
        )
        turned = stand_yaw_rad != 0.0
        if turned:
            quat = np.empty(4)
            mujoco.mju_mulQuat(quat, _yaw_quat(stand_yaw_rad), self.tool_nominal_quat)
            self.data.mocap_quat[self.tool_mocap_id] = quat
        self.data.qpos[self._qpos_index] = np.clip(q, self._lower, self._upper)
        self.data.ctrl[self._actuator_index] = self.data.qpos[self._qpos_index]
        if self._tool_qpos_index is not None:
            # The tool at rest in its stand (turned with it); then the arm sinks under gravity
            # until held.
            tool = self._tool_rest_qpos.copy()
            if turned:
                turn = _yaw_quat(stand_yaw_rad)
                rotated = np.empty(3)
                mujoco.mju_rotVecQuat(rotated, tool[:3], turn)
                tool[:3] = rotated
                quat = np.empty(4)
                mujoco.mju_mulQuat(quat, turn, tool[3:7])
                tool[3:7] = quat
            tool[:3] += self.data.mocap_pos[self.tool_mocap_id]
            self.data.qpos[self._tool_qpos_index] = tool
            mujoco.mj_forward(self.model, self.data)
            self._handle_at_reset_m = self._handle_m()
            self._last_move = self._settle(self.data.ctrl[self._actuator_index].copy(), 0)
            # A start that puts the hand into the tool throws it
            # (docs/decisions/0010-physics-instability-check.md): the trial reports that start
            # as unreachable, so the reset does not judge the tool's speed.
            self._check_stable(tool_speed=False)
            return
        mujoco.mj_forward(self.model, self.data)
        self._handle_at_reset_m = self._handle_m()
        self._last_move = MoveReport(self.joint_positions(), 0.0, 0.0, True)

    # -- head ----------------------------------------------------------------------------------

    def _place_camera(self, pan_rad: float, tilt_rad: float, zoom: float) -> None:
        m = self.model
        if (pan_rad, tilt_rad) == (0.0, 0.0):
            # exactly the scene file's pose, so the default view renders as it always has
            m.cam_pos[self.camera_id] = self._camera_rest_pos
            m.cam_quat[self.camera_id] = self._camera_rest_quat
        else:
            rest_rot = np.empty(9)
            mujoco.mju_quat2Mat(rest_rot, self._camera_rest_quat)
            position, rotation = camera_frame(
                self._camera_rest_pos, rest_rot.reshape(3, 3), pan_rad, tilt_rad
            )
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, rotation.reshape(-1))
            m.cam_pos[self.camera_id] = position
            m.cam_quat[self.camera_id] = quat
        # zoom 1 gives the scene file's exact fovy back, so the default view renders as it did
        m.cam_fovy[self.camera_id] = zoomed_fovy_deg(self._camera_rest_fovy_deg, zoom)
        self.intrinsics = zoomed_intrinsics(
            self._camera_rest_fovy_deg, zoom, self.width_px, self.height_px
        )
        if (self._head_rad, self._zoom) != ((pan_rad, tilt_rad), zoom):
            self._table_depth = None
        self._head_rad = (pan_rad, tilt_rad)
        self._zoom = zoom

    def move_head(self, pan_rad: float, tilt_rad: float, zoom: float = 1.0) -> tuple[float, float]:
        """Turn the head (and its camera) to pan_rad (left positive), tilt_rad (down positive)
        and set the lens to `zoom` (1: the scene file's field of view); returns the head's joint
        angles. The head's servos are stiff and the head carries nothing, so it is placed
        kinematically in both worlds; the arm and object are untouched."""
        pan, tilt = check_head(pan_rad, tilt_rad)
        self._place_camera(pan, tilt, check_zoom(zoom))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self._head_rad

    def head_joint_positions(self) -> tuple[float, float]:
        """The head's (pan, tilt) rad."""
        return self._head_rad

    def head_zoom(self) -> float:
        """The lens's zoom (focal-length multiple of the scene file's camera)."""
        return self._zoom

    def camera_rest_fovy_deg(self) -> float:
        """The head camera's vertical field of view at zoom 1 (the scene file's fovy, degrees):
        the robot's model of its lens."""
        return self._camera_rest_fovy_deg

    def camera_rest_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The head camera's nominal pose at head (0, 0): position (3,) m and MuJoCo camera
        rotation (3, 3) (the robot's kinematic model of its head)."""
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self._camera_rest_quat)
        return self._camera_rest_pos.copy(), rot.reshape(3, 3)

    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (7,) rad, in arm_joint_names order."""
        return self.data.qpos[self._qpos_index].copy()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (7,), upper (7,)) rad."""
        return self._lower.copy(), self._upper.copy()

    def move_joints(
        self, q_target: np.ndarray, guard: MoveGuard | None = None, detours: bool = True
    ) -> np.ndarray:
        """Move the arm to q_target (7,) rad, clipped to the limits; returns the reached q (7,).

        physics=True, ideal world: position actuators, physics stepped until settled (every
        joint within SETTLE_TOL_RAD of the target and slower than SETTLE_VEL_RAD_S) or
        SETTLE_MAX_STEPS.
        contact world: the command ramps at MAX_JOINT_SPEED_RAD_S, then physics runs until the
        arm is still (see SETTLE_STILL_STEPS) or CONTACT_SETTLE_MAX_S; gravity and contacts
        leave the reached q short of the target.
        physics=False: joint positions set directly.
        guard (contact world only; nothing touches anything in the ideal world): called with the
        wrist load cell's reading (`wrist_force_n`) after every physics step of the move; when
        it returns True the arm stops where it is (the command is its joints plus the tracking
        error it had at rest) and the move ends once it is still. A guarded move ramps at
        GUARDED_JOINT_SPEED_RAD_S; with detours False it takes the straight joint path only.
        What the move did (max contact force, time, settled, stopped) is in `last_move`.
        """
        q = np.clip(self._check_q("q_target", q_target), self._lower, self._upper)
        m, d = self.model, self.data
        if self._tool_qpos_index is not None:
            self._last_move = self._contact_move(q, guard, detours)
            return self._last_move.q
        t0 = d.time
        d.ctrl[self._actuator_index] = q
        if not self.physics:
            d.qpos[self._qpos_index] = q
            d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
            self._last_move = MoveReport(self.joint_positions(), 0.0, 0.0, True)
            return self.joint_positions()
        settled = False
        for _ in range(SETTLE_MAX_STEPS):
            mujoco.mj_step(m, d)
            if (
                np.max(np.abs(d.qpos[self._qpos_index] - q)) < SETTLE_TOL_RAD
                and np.max(np.abs(d.qvel[self._dof_index])) < SETTLE_VEL_RAD_S
            ):
                settled = True
                break
        mujoco.mj_forward(m, d)
        self._check_stable()
        self._last_move = MoveReport(self.joint_positions(), 0.0, float(d.time - t0), settled)
        return self.joint_positions()

    def _contact_move(
        self, q: np.ndarray, guard: MoveGuard | None = None, detours: bool = True
    ) -> MoveReport:
        """Contact world: ramp the command to q along the first collision-free route of: the
        straight joint path; through LIFT_Q; through LIFT_Q and the hand APPROACH_RISE_M above
        the target (a planner of one or two waypoints). When none is free (the target itself
        touches the object), the route that gets nearest the target before its first contact:
        a slide whose error puts the hand into the object meets it there, not on the way. With
        detours False, the straight joint path only."""
        start = self.data.ctrl[self._actuator_index].copy()
        legs, least_left = [q], math.inf
        for route in self._routes(q) if detours else ():
            left = self._route_left_at_contact(start, route)
            if left < least_left:
                legs, least_left = route, left
            if left == 0.0:
                break
        t0, max_force, settled, stopped = self.data.time, 0.0, True, False
        # The servos' tracking error at rest (gravity), which a stop keeps in its command.
        lag = self.data.ctrl[self._actuator_index] - self.data.qpos[self._qpos_index]
        for leg_end in legs:
            leg_start = self.data.ctrl[self._actuator_index].copy()
            speed = MAX_JOINT_SPEED_RAD_S if guard is None else GUARDED_JOINT_SPEED_RAD_S
            ramp_steps = math.ceil(
                float(np.max(np.abs(leg_end - leg_start))) / (speed * self.model.opt.timestep)
            )
            report = self._settle(leg_end, ramp_steps, leg_start, guard, lag)
            self._check_stable()
            max_force = max(max_force, report.max_contact_force_n)
            settled, stopped = report.settled, report.stopped
            if stopped:
                break
        return MoveReport(
            self.joint_positions(), max_force, float(self.data.time - t0), settled, stopped
        )

    def _above(self, q: np.ndarray) -> np.ndarray | None:
        """Joints (7,) with the hand APPROACH_RISE_M above where q puts it, at q's hand
        orientation (IK seeded at q), or None when no configuration reaches it."""
        hand_m, rotation = self.ik.forward(q)
        raised = self.ik.solve(hand_m + np.array([0.0, 0.0, APPROACH_RISE_M]), rotation, q)
        return np.clip(raised.q, self._lower, self._upper) if raised.converged else None

    def _routes(self, q: np.ndarray) -> Iterator[list[np.ndarray]]:
        """The candidate routes to q, in order of preference (waypoints, then q)."""
        yield [q]
        yield [LIFT_Q.copy(), q]
        # A low target (an object on the table) whose leg from LIFT_Q sweeps the hand through
        # the table: come down onto it from above.
        above = self._above(q)
        if above is not None:
            yield [LIFT_Q.copy(), above, q]

    def _route_left_at_contact(self, start: np.ndarray, route: Sequence[np.ndarray]) -> float:
        """How much of the joint route start -> route[0] -> ... is left (rad, the sum of each
        leg's largest joint change) at its first robot-world penetration; 0 when it is free."""
        ends = [start, *route]
        for k in range(len(route)):
            hit = self._first_contact(ends[k], ends[k + 1])
            if hit is not None:
                rest = sum(
                    float(np.max(np.abs(b - a)))
                    for a, b in zip(ends[k + 1 : -1], ends[k + 2 :], strict=True)
                )
                return (1.0 - hit) * float(np.max(np.abs(ends[k + 1] - ends[k]))) + rest
        return 0.0

    def _first_contact(self, q0: np.ndarray, q1: np.ndarray) -> float | None:
        """The fraction (0..1) of the straight joint path q0 -> q1 at which a robot geom first
        penetrates a world geom, or None when none does (kinematic check at the current tool
        pose, every PATH_CHECK_STEP_RAD)."""
        m, d = self.model, self._check_data
        d.qpos[:] = self.data.qpos
        d.mocap_pos[:] = self.data.mocap_pos
        n = max(2, math.ceil(float(np.max(np.abs(q1 - q0))) / PATH_CHECK_STEP_RAD) + 1)
        for s in np.linspace(0.0, 1.0, n):
            d.qpos[self._qpos_index] = q0 + (q1 - q0) * s
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            geoms = d.contact.geom[: d.ncon]
            robot = self._is_robot_geom[geoms]
            if np.any((robot[:, 0] | robot[:, 1]) & (d.contact.dist[: d.ncon] < 0.0)):
                return float(s)
        return None

    def _settle(
        self,
        q: np.ndarray,
        ramp_steps: int,
        start: np.ndarray | None = None,
        guard: MoveGuard | None = None,
        lag: np.ndarray | None = None,
    ) -> MoveReport:
        """Contact world: ramp the command from start to q over ramp_steps steps, then hold q
        until the arm is still or CONTACT_SETTLE_MAX_S has passed. When guard (see move_joints)
        trips, hold the joints where they are plus `lag` (default none) instead."""
        m, d = self.model, self.data
        t0 = d.time
        max_force = self._contact_force_n()
        stopped = False

        def tripped() -> bool:
            nonlocal stopped
            if guard is None or stopped or not guard(self.wrist_force_n()):
                return False
            stopped = True
            hold = d.qpos[self._qpos_index] + (0.0 if lag is None else lag)
            d.ctrl[self._actuator_index] = np.clip(hold, self._lower, self._upper)
            return True

        if start is not None:
            for k in range(1, ramp_steps + 1):
                d.ctrl[self._actuator_index] = start + (q - start) * (k / ramp_steps)
                mujoco.mj_step(m, d)
                max_force = max(max_force, self._contact_force_n())
                if tripped():
                    break
        if not stopped:
            d.ctrl[self._actuator_index] = q
        still, settled = 0, False
        for _ in range(round(CONTACT_SETTLE_MAX_S / m.opt.timestep)):
            mujoco.mj_step(m, d)
            max_force = max(max_force, self._contact_force_n())
            tripped()
            still = still + 1 if np.max(np.abs(d.qvel[self._dof_index])) < SETTLE_VEL_RAD_S else 0
            if still >= SETTLE_STILL_STEPS:
                settled = True
                break
        mujoco.mj_forward(m, d)
        return MoveReport(self.joint_positions(), max_force, float(d.time - t0), settled, stopped)

    @property
    def has_load_cell(self) -> bool:
        """Whether the world has the forearm load cell (the contact world; not the ideal one)."""
        return self._wrist_force_adr is not None

    def wrist_force_n(self) -> np.ndarray:
        """The forearm load cell's reading (3,) N, noise-free, in the wrist's frame: the force
        the forearm exerts on the wrist and hand (their weight, inertia and contacts). Zeros in
        the ideal world, which has no load cell (nothing there touches anything). The robot reads
        it with its sensor noise (`Robot.move_joints_guarded`)."""
        if self._wrist_force_adr is None:
            return np.zeros(3)
        adr = self._wrist_force_adr
        return self.data.sensordata[adr : adr + 3].copy()

    def load_cell_weight_n(self, q: np.ndarray) -> np.ndarray:
        """What the forearm load cell reads (3,) N at rest at joints q (7,) rad by the arm's
        nominal model: the weight of the wrist and hand in the wrist's frame (kinematics on the
        IK's scratch state; the simulated arm is not touched). Given the sensed joints it is the
        robot's own gravity compensation of its load cell."""
        m, d = self.ik.model, self.ik.data
        d.qpos[self.ik.qpos_index] = self._check_q("q", q)
        mujoco.mj_kinematics(m, d)
        rotation = d.xmat[self._wrist_body_id].reshape(3, 3)
        return rotation.T @ np.array([0.0, 0.0, -float(m.opt.gravity[2]) * self._wrist_mass_kg])

    def _check_stable(self, tool_speed: bool = True) -> None:
        """Raise PhysicsUnstable when the simulation has left what a physical world can do (the
        tool's speed is judged unless tool_speed is False)."""
        m, d = self.model, self.data
        warned = [
            f"{w.name} x{d.warning[int(w)].number}"
            for w in INSTABILITY_WARNINGS
            if d.warning[int(w)].number > 0
        ]
        problems = [f"MuJoCo warned {', '.join(warned)}"] if warned else []
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            problems.append("the state is not finite")
        if self._tool_qpos_index is not None:
            speed_m_s = float(np.linalg.norm(d.qvel[self._tool_dof_index[:3]]))
            z_m = float(d.qpos[self._tool_qpos_index[2]])
            if tool_speed and not speed_m_s <= MAX_TOOL_SPEED_M_S:
                problems.append(
                    f"the tool moves at {speed_m_s:.1f} m/s (at most {MAX_TOOL_SPEED_M_S} m/s)"
                )
            if not z_m >= self._floor_z_m - BELOW_FLOOR_M:
                problems.append(f"the tool is {self._floor_z_m - z_m:.2f} m below the floor")
        if problems:
            raise PhysicsUnstable(
                f"physics instability at t={d.time:.3f} s (timestep {m.opt.timestep} s): "
                + "; ".join(problems)
            )

    def robot_contact_force_n(self) -> float:
        """The largest normal force (N) of the current contacts between the robot and the tool,
        stand, table or floor; 0 when none (always, in the ideal world). Ground truth."""
        self._truth("robot_contact_force_n")
        return self._contact_force_n()

    def _contact_force_n(self) -> float:
        d = self.data
        if self._tool_qpos_index is None or d.ncon == 0:
            return 0.0
        geoms = d.contact.geom[: d.ncon]
        robot = self._is_robot_geom[geoms]
        largest = 0.0
        for i in np.flatnonzero(robot[:, 0] | robot[:, 1]):
            mujoco.mj_contactForce(self.model, d, int(i), self._force6)
            largest = max(largest, float(self._force6[0]))
        return largest

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Teleport the arm to q (7,) rad at rest (no physics), e.g. to restore a state."""
        q = np.clip(self._check_q("q", q), self._lower, self._upper)
        self.data.qpos[self._qpos_index] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[self._actuator_index] = q
        mujoco.mj_forward(self.model, self.data)

    def solve_ik(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None = GRASP_ROTATION,
        q_init: np.ndarray | None = None,
    ) -> IkResult:
        """Joint positions (7,) that put the grasp site at target_pos_m (3,) world m with the
        hand at target_rot (3, 3) (None: position only). Does not move the arm.

        Starts from q_init (default: the current joints); when that does not converge (far
        moves, e.g. from the park pose), retries from READY_Q and keeps the better result.
        """
        start = self.joint_positions() if q_init is None else self._check_q("q_init", q_init)
        best = self.ik.solve(target_pos_m, target_rot, start)
        if not best.converged:
            retry = self.ik.solve(target_pos_m, target_rot, READY_Q)
            if (retry.converged, -retry.position_error_m) > (
                best.converged,
                -best.position_error_m,
            ):
                best = retry
        return best

    def _check_q(self, name: str, q: np.ndarray) -> np.ndarray:
        arr = np.asarray(q, float).reshape(-1)
        if arr.shape != (len(ARM_JOINT_NAMES),) or not np.all(np.isfinite(arr)):
            raise InvalidArgument(name, q, f"{len(ARM_JOINT_NAMES)} finite joint positions (rad)")
        return arr

    # -- sensing -------------------------------------------------------------------------------

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """Head camera images: rgb (H, W, 3) uint8 and z-depth (H, W) float32 metres."""
        self.renderer.update_scene(self.data, camera=self.camera_id)
        return self.renderer.render_rgbd()

    def render_rgbd_two_pass(self) -> tuple[np.ndarray, np.ndarray]:
        """The same images through the stock renderer's RGB then depth modes (two passes):
        the reference that render_rgbd is tested against."""
        r = self.renderer
        r.update_scene(self.data, camera=self.camera_id)
        rgb = r.render()
        r.enable_depth_rendering()
        try:
            depth = r.render()
        finally:
            r.disable_depth_rendering()
        return rgb, depth.astype(np.float32, copy=False)

    def render_segmentation(self) -> np.ndarray:
        """Body id per pixel (H, W) int32, -1 for background. Ground truth: tests only."""
        self._truth("render_segmentation")
        r = self.renderer
        r.update_scene(self.data, camera=self.camera_id)
        r.enable_segmentation_rendering()
        try:
            seg = r.render()
        finally:
            r.disable_segmentation_rendering()
        geom = seg[..., 0]
        is_geom = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (geom >= 0)
        body = np.full(geom.shape, -1, np.int32)
        body[is_geom] = self.model.geom_bodyid[geom[is_geom]]
        return body

    def body_id(self, name: str) -> int:
        return _id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def camera_pose(self) -> CameraPose:
        """The head camera's true pose (optical frame: x right, y down, z forward). Ground
        truth: the robot believes `Robot.camera_pose()`."""
        self._truth("camera_pose")
        return self.true_camera_pose_for_sensor()

    def true_camera_pose_for_sensor(self) -> CameraPose:
        """The true camera pose, unguarded: only for a sensor model that turns it into what the
        robot believes (sim_worker.sim.robot)."""
        return pose_from_mujoco(
            self.data.cam_xpos[self.camera_id], self.data.cam_xmat[self.camera_id]
        )

    def table_depth_m(self) -> np.ndarray:
        """Z-depth (H, W) float32 of the table plane per pixel, from the true camera pose
        (cached until the head moves). Ground truth: the robot's is `Robot.table_depth_m`."""
        self._truth("table_depth_m")
        if self._table_depth is None:
            self._table_depth = plane_depth_m(
                self.intrinsics, self.true_camera_pose_for_sensor(), self.table_top_z_m
            )
        return self._table_depth

    def hand_position_m(self) -> np.ndarray:
        """World position (3,) of the hand's grasp site, true. Ground truth: the robot's own
        forward kinematics is `Robot.hand_position_m`."""
        self._truth("hand_position_m")
        return self.data.site_xpos[self.hand_site_id].copy()

    def hand_rotation(self) -> np.ndarray:
        """World orientation (3, 3) of the hand's grasp site, true. Ground truth."""
        self._truth("hand_rotation")
        return self.data.site_xmat[self.hand_site_id].reshape(3, 3).copy()

    def hand_position_from_joints_m(self, q: np.ndarray) -> np.ndarray:
        """World position (3,) of the grasp site at joint positions q (7,) rad: forward
        kinematics on the IK's scratch state, so the simulated arm is not touched. Given the
        sensed joints it is where the robot believes its hand is (proprioception)."""
        return self.ik.forward(self._check_q("q", q))[0]

    def _handle_m(self) -> np.ndarray:
        return self.data.site_xpos[self.handle_site_id].copy()

    def tool_handle_position_m(self) -> np.ndarray:
        """World position (3,) of the object's grasp site (the screwdriver's handle site, which
        demonstrations are relative to). Ground truth: evaluation only."""
        self._truth("tool_handle_position_m")
        return self._handle_m()

    def hand_relative_to_tool_m(self) -> np.ndarray:
        """Hand grasp site minus handle site (3,) m, world axes. Ground truth: evaluation only."""
        self._truth("hand_relative_to_tool_m")
        return self.data.site_xpos[self.hand_site_id] - self._handle_m()

    def tool_displacement_cm(self) -> float:
        """How far (cm) the handle site is from where the last reset put it: 0 in the ideal
        world, where the tool is fixed. Ground truth: evaluation only."""
        self._truth("tool_displacement_cm")
        return float(100.0 * np.linalg.norm(self._handle_m() - self._handle_at_reset_m))

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The object body's world position (3,) m and rotation (3, 3) as it lies now. Ground
        truth: evaluation, and the demonstrator placing the hand relative to a moved object."""
        self._truth("tool_pose")
        body = self.body_id(self.object_spec.name)
        return self.data.xpos[body].copy(), self.data.xmat[body].reshape(3, 3).copy()

    def tool_tilt_rad(self) -> float:
        """Angle (rad) between the tool's axis and the vertical. Ground truth: evaluation only."""
        self._truth("tool_tilt_rad")
        axis_z = float(self.data.xmat[self.body_id(self.object_spec.name)].reshape(3, 3)[2, 2])
        return float(np.arccos(np.clip(axis_z, -1.0, 1.0)))

    def tool_out_of_stand(self) -> bool:
        """Whether the tool has left its place. On the stand: its peg's tip is above the post's
        top face, or further than OUT_OF_STAND_MARGIN_M beyond the socket's wall; on the table:
        it has tipped over by more than TIPPED_OVER_RAD. Always False in the ideal world, where
        the tool is fixed. Ground truth: evaluation only."""
        self._truth("tool_out_of_stand")
        if self._tool_qpos_index is None:
            return False
        socket = _socket(self.object_spec)
        if socket is None:
            return self.tool_tilt_rad() > TIPPED_OVER_RAD
        tip = self.data.site_xpos[self.tool_tip_site_id] - self.data.mocap_pos[self.tool_mocap_id]
        wall_m = np.array(socket[:2]) + OUT_OF_STAND_MARGIN_M
        return bool(tip[2] > POST_TOP_Z_M or np.any(np.abs(tip[:2]) > wall_m))

    def object_offset_m(self) -> np.ndarray:
        """The tool stand's current (dx, dy) offset from its nominal place (2,) m. Ground truth."""
        self._truth("object_offset_m")
        return (self.data.mocap_pos[self.tool_mocap_id] - self.tool_nominal_pos_m)[:2].copy()

    def segment_cloud(self, depth: np.ndarray) -> np.ndarray:
        """World points (N, 3) of the pixels nearer to the camera than the table plane, placed
        by the true camera pose (see `segment_cloud`; ground truth: the robot's own cloud is
        `Robot.segment_cloud`)."""
        self._truth("segment_cloud")
        depth = np.asarray(depth, np.float32)
        if depth.shape != (self.height_px, self.width_px):
            raise InvalidArgument(
                "depth.shape", depth.shape, f"({self.height_px}, {self.width_px}) metres"
            )
        return segment_cloud(
            depth,
            self.intrinsics,
            self.true_camera_pose_for_sensor(),
            self.table_depth_m(),
            self.table_xy_bounds_m,
        )

    def tool_cloud_centre_m(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Centre (3,) world m of the segmented point cloud (see segment_cloud).

        rgb is accepted for symmetry with the observation and not used: segmentation is by depth.
        """
        del rgb
        points = self.segment_cloud(depth)
        if len(points) == 0:
            raise SceneError("no pixel is above the table: the tool is not in the camera's view")
        return points.mean(axis=0)

    def close(self) -> None:
        """Free the renderer's GL context."""
        self.renderer.close()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
