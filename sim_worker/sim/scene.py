"""The MuJoCo tool-stand scene: arm, head RGB-D camera, an object on a stand or table (stateful).

`Scene` is the composition root: it builds the model (assembly.py: tool_stand.xml with the
object spliced in, in the ideal or the contact world, worlds.py), resolves the robot's body in
it (robot_body.py), and holds one MjData, the head camera and its one renderer (head_camera.py,
rendering.py; creating a renderer is slow, so make the Scene after any fork, in the process that
renders), the arm's driver (stepping.py, with routes.py and load_cell.py in the contact world)
and the ground truth behind its guard (truth.py). Its methods delegate to those parts. World
frame: X forward, Y left, Z up, metres.

Ground truth (the true hand and tool poses, the stand's offset, the true camera pose and table
depth, the segmentation, contact forces and `last_move`, the tool's displacement and tilt) is
for evaluation and tests only; the robot senses through `sim_worker.sim.robot.Robot`. With
`truth_guarded` set, a ground-truth accessor called outside `with scene.evaluation():` raises
GroundTruthAccess naming it.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import mujoco
import numpy as np

from planner.objects import ObjectSpec, load_object
from sim_worker.errors import InvalidArgument, SceneError
from sim_worker.sim.assembly import (
    DEFAULT_OBJECT,
    TABLE_GEOM,
    TOOL_BODY,
    Fixtures,
    Placement,
    load_model,
    scene_xml,
)
from sim_worker.sim.camera import CameraPose, Intrinsics
from sim_worker.sim.free_tool import TOOL_REST_SETTLE_S, FreeTool
from sim_worker.sim.head_camera import HeadCamera
from sim_worker.sim.ik import ArmIk, IkResult
from sim_worker.sim.load_cell import LoadCell
from sim_worker.sim.lookup import SCENE_XML, object_id
from sim_worker.sim.rendering import RgbdRenderer
from sim_worker.sim.robot_body import TORSO, RobotBody, RobotDescription
from sim_worker.sim.routes import APPROACH_RISE_M, PATH_CHECK_STEP_RAD, RoutePlanner
from sim_worker.sim.stepping import (
    CONTACT_SETTLE_MAX_S,
    GUARDED_JOINT_SPEED_RAD_S,
    MAX_JOINT_SPEED_RAD_S,
    SETTLE_MAX_STEPS,
    SETTLE_STILL_STEPS,
    SETTLE_TOL_RAD,
    SETTLE_VEL_RAD_S,
    ArmDriver,
    ContactParts,
    MoveGuard,
    MoveReport,
)
from sim_worker.sim.truth import GroundTruth, GroundTruthAccess
from sim_worker.sim.worlds import WORLDS, World, check_world

# The torso's names and poses, re-exported for the callers that import them from here.
ARM_JOINT_NAMES: tuple[str, ...] = TORSO.arm_joints
PARK_Q = TORSO.park_q
READY_Q = TORSO.ready_q
LIFT_Q = TORSO.lift_q
GRASP_ROTATION = TORSO.grasp_rotation

__all__ = [
    "APPROACH_RISE_M",
    "ARM_JOINT_NAMES",
    "CONTACT_SETTLE_MAX_S",
    "DEFAULT_OBJECT",
    "GRASP_ROTATION",
    "GUARDED_JOINT_SPEED_RAD_S",
    "LIFT_Q",
    "MAX_JOINT_SPEED_RAD_S",
    "PARK_Q",
    "PATH_CHECK_STEP_RAD",
    "READY_Q",
    "SCENE_XML",
    "SETTLE_MAX_STEPS",
    "SETTLE_STILL_STEPS",
    "SETTLE_TOL_RAD",
    "SETTLE_VEL_RAD_S",
    "TABLE_GEOM",
    "TOOL_BODY",
    "TOOL_REST_SETTLE_S",
    "WORLDS",
    "GroundTruthAccess",
    "MoveGuard",
    "MoveReport",
    "Placement",
    "RgbdRenderer",
    "Scene",
    "World",
    "load_model",
    "scene_xml",
]


def _finite_pair(name: str, value: Sequence[float] | np.ndarray) -> np.ndarray:
    """value as a finite (2,) float array, or InvalidArgument naming `name`."""
    arr = np.asarray(value, float).reshape(-1)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InvalidArgument(name, value, "(dx_m, dy_m), finite")
    return arr


class Scene:
    """The tool-stand scene and its head camera.

    width_px, height_px: rendered image size (must fit offwidth/offheight, 1280x960).
    physics: True -> move_joints drives the position actuators and steps physics until settled;
        False -> move_joints sets the joint positions directly (kinematic).
    world: World.IDEAL (nothing collides, the tool is fixed, gravity-compensated arm) or
        World.CONTACT (collisions, a free tool, an arm held by its servos against gravity;
        needs physics).
    object_spec: the object the hand works on (default: the library's screwdriver).
    extra_objects: more objects (resting on the table) fixed at their placements, (x, y, yaw).
    robot: the names of the robot's parts in the scene's MJCF (default: the torso).
    """

    def __init__(
        self,
        width_px: int = 320,
        height_px: int = 240,
        physics: bool = True,
        world: str = World.IDEAL,
        object_spec: ObjectSpec | None = None,
        extra_objects: Sequence[tuple[ObjectSpec, Placement]] = (),
        robot: RobotDescription = TORSO,
    ) -> None:
        world = check_world(world)
        if world == World.CONTACT and not physics:
            raise InvalidArgument(
                "physics", physics, "True for the contact world (moves are physical)"
            )
        self.world = world
        self.physics = physics
        self.object_spec = load_object(DEFAULT_OBJECT) if object_spec is None else object_spec
        self.extra_objects = tuple(extra_objects)
        self.model = m = load_model(world, self.object_spec, self.extra_objects, robot)
        self.data = d = mujoco.MjData(m)
        self.body = RobotBody.resolve(m, robot)
        self.fixtures = Fixtures.resolve(m)
        self.head = HeadCamera(m, d, self.body, width_px, height_px)
        self.ik = ArmIk(m, robot.hand_site, robot.arm_joints)
        contact = None
        if world == World.CONTACT:
            tool = FreeTool.settled(m, d, self.body, self.fixtures.tool_mocap_id)
            contact = ContactParts(tool, RoutePlanner(m, d, self.body, self.ik))
        load_cell = LoadCell(m, d, self.body, self.ik, contact is not None)
        self.driver = ArmDriver(m, d, self.body, physics, load_cell, contact)
        self.truth = GroundTruth(
            d, self.body, self.fixtures, self.head, self.driver, self.object_spec
        )
        self.arm_joint_names: tuple[str, ...] = robot.arm_joints
        self.width_px, self.height_px = self.head.width_px, self.head.height_px
        self.camera_id = self.body.camera_id
        self.tool_nominal_pos_m = self.fixtures.tool_nominal_pos_m
        self.table_top_z_m = self.fixtures.table_top_z_m
        self.table_xy_bounds_m = self.fixtures.table_xy_bounds_m
        self.reset()

    # -- ground truth guard -------------------------------------------------------------------

    @contextmanager
    def evaluation(self) -> Iterator[Scene]:
        """Within this block ground truth may be read even when `truth_guarded` is set: the
        evaluation of a trial (its errors, contact forces, tool displacement), never control."""
        with self.truth.evaluation():
            yield self

    @contextmanager
    def guarded(self) -> Iterator[Scene]:
        """Set `truth_guarded` for the block (restored after it)."""
        with self.truth.guarded():
            yield self

    @property
    def truth_guarded(self) -> bool:
        """Whether ground truth is refused outside `evaluation()`."""
        return self.truth.truth_guarded

    @truth_guarded.setter
    def truth_guarded(self, value: bool) -> None:
        self.truth.truth_guarded = value

    @property
    def last_move(self) -> MoveReport:
        """What the last move (or reset) did. Ground truth: evaluation only."""
        return self.truth.last_move()

    # -- state ---------------------------------------------------------------------------------

    def reset(
        self,
        object_offset_m: Sequence[float] | np.ndarray = (0.0, 0.0),
        q_arm: np.ndarray | None = None,
        stand_jitter_m: Sequence[float] | np.ndarray = (0.0, 0.0),
        stand_yaw_rad: float = 0.0,
    ) -> None:
        """Arm to q_arm (default: the robot's park pose) at rest; tool stand moved by (dx, dy) m
        on the table.

        stand_jitter_m (dx, dy) m and stand_yaw_rad (about the stand's vertical axis): a
        trial's jitter of the tool's pose, applied to the stand with the tool in its socket
        (whose clearance is far smaller than the jitter). In the contact world the tool is put
        at rest in its stand (turned with it), then the arm sinks under gravity until held.
        """
        offset = _finite_pair("object_offset_m", object_offset_m)
        jitter = _finite_pair("stand_jitter_m", stand_jitter_m)
        if not math.isfinite(stand_yaw_rad):
            raise InvalidArgument("stand_yaw_rad", stand_yaw_rad, "a finite angle (rad)")
        q = self.body.description.park_q if q_arm is None else self.body.check_q("q_arm", q_arm)
        mujoco.mj_resetData(self.model, self.data)
        self.head.place(0.0, 0.0, 1.0)
        self.fixtures.place_stand(self.data, offset + jitter, stand_yaw_rad)
        self.driver.rest_at(q)
        if self.driver.contact is not None:
            carrier_m = self.data.mocap_pos[self.fixtures.tool_mocap_id]
            tool = self.driver.contact.tool
            self.data.qpos[tool.qpos_index] = tool.placed_qpos(carrier_m, stand_yaw_rad)
        mujoco.mj_forward(self.model, self.data)
        self.truth.mark_reset()
        self.driver.settle_reset()

    # -- head ----------------------------------------------------------------------------------

    def move_head(self, pan_rad: float, tilt_rad: float, zoom: float = 1.0) -> tuple[float, float]:
        """Turn the head (and its camera) to pan_rad (left positive), tilt_rad (down positive)
        and set the lens to `zoom` (1: the scene file's field of view); returns the head's joint
        angles. The head's servos are stiff and the head carries nothing, so it is placed
        kinematically in both worlds; the arm and object are untouched."""
        return self.head.move(pan_rad, tilt_rad, zoom)

    def head_joint_positions(self) -> tuple[float, float]:
        """The head's (pan, tilt) rad."""
        return self.head.head_joint_positions()

    def head_zoom(self) -> float:
        """The lens's zoom (focal-length multiple of the scene file's camera)."""
        return self.head.zoom()

    @property
    def intrinsics(self) -> Intrinsics:
        """The head camera's intrinsics at the lens's zoom."""
        return self.head.intrinsics

    def camera_rest_fovy_deg(self) -> float:
        """The head camera's vertical field of view at zoom 1 (the scene file's fovy, degrees):
        the robot's model of its lens."""
        return self.body.camera_rest_fovy_deg

    def camera_rest_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The head camera's nominal pose at head (0, 0): position (3,) m and MuJoCo camera
        rotation (3, 3) (the robot's kinematic model of its head)."""
        return self.body.camera_rest_frame()

    # -- the arm -------------------------------------------------------------------------------

    def joint_positions(self) -> np.ndarray:
        """Arm joint positions (7,) rad, in arm_joint_names order."""
        return self.driver.joint_positions()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower (7,), upper (7,)) rad."""
        return self.body.lower_rad.copy(), self.body.upper_rad.copy()

    def move_joints(
        self, q_target: np.ndarray, guard: MoveGuard | None = None, detours: bool = True
    ) -> np.ndarray:
        """Move the arm to q_target (7,) rad, clipped to the limits; returns the reached q (7,).

        physics=True, ideal world: position actuators, physics stepped until settled (every
        joint within SETTLE_TOL_RAD of the target and slower than SETTLE_VEL_RAD_S) or
        SETTLE_MAX_STEPS.
        contact world: the command ramps at MAX_JOINT_SPEED_RAD_S, then physics runs until the
        arm is still (see SETTLE_STILL_STEPS) or CONTACT_SETTLE_MAX_S; gravity and contacts
        leave the reached q short of the target. The route is the first collision-free one of:
        the straight joint path; through the lift pose; through the lift pose and the hand
        APPROACH_RISE_M above the target; when none is free (the target itself touches the
        object), the one that gets nearest the target before its first contact.
        physics=False: joint positions set directly.
        guard (contact world only; nothing touches anything in the ideal world): called with the
        wrist load cell's reading (`wrist_force_n`) after every physics step of the move; when
        it returns True the arm stops where it is (the command is its joints plus the tracking
        error it had at rest) and the move ends once it is still. A guarded move ramps at
        GUARDED_JOINT_SPEED_RAD_S; with detours False it takes the straight joint path only.
        What the move did (max contact force, time, settled, stopped) is in `last_move`.
        """
        return self.driver.move_joints(q_target, guard, detours)

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Teleport the arm to q (7,) rad at rest (no physics), e.g. to restore a state."""
        self.driver.set_joint_positions(q)

    def solve_ik(
        self,
        target_pos_m: np.ndarray,
        target_rot: np.ndarray | None = GRASP_ROTATION,
        q_init: np.ndarray | None = None,
    ) -> IkResult:
        """Joint positions (7,) that put the grasp site at target_pos_m (3,) world m with the
        hand at target_rot (3, 3) (None: position only). Does not move the arm.

        Starts from q_init (default: the current joints); when that does not converge (far
        moves, e.g. from the park pose), retries from the robot's ready pose and keeps the
        better result.
        """
        start = self.joint_positions() if q_init is None else self.body.check_q("q_init", q_init)
        return self.ik.solve_or_retry(
            target_pos_m, target_rot, start, self.body.description.ready_q
        )

    def hand_position_from_joints_m(self, q: np.ndarray) -> np.ndarray:
        """World position (3,) of the grasp site at joint positions q (7,) rad: forward
        kinematics on the IK's scratch state, so the simulated arm is not touched. Given the
        sensed joints it is where the robot believes its hand is (proprioception)."""
        return self.ik.forward(self.body.check_q("q", q))[0]

    # -- the load cell -------------------------------------------------------------------------

    @property
    def has_load_cell(self) -> bool:
        """Whether the world has the forearm load cell (the contact world; not the ideal one)."""
        return self.driver.load_cell.present

    def wrist_force_n(self) -> np.ndarray:
        """The forearm load cell's reading (3,) N, noise-free, in the wrist's frame: the force
        the forearm exerts on the wrist and hand (their weight, inertia and contacts). Zeros in
        the ideal world, which has no load cell (nothing there touches anything). The robot reads
        it with its sensor noise (`Robot.move_joints_guarded`)."""
        return self.driver.load_cell.wrist_force_n()

    def load_cell_weight_n(self, q: np.ndarray) -> np.ndarray:
        """What the forearm load cell reads (3,) N at rest at joints q (7,) rad by the arm's
        nominal model: the weight of the wrist and hand in the wrist's frame (kinematics on the
        IK's scratch state; the simulated arm is not touched). Given the sensed joints it is the
        robot's own gravity compensation of its load cell."""
        return self.driver.load_cell.weight_n(q)

    def robot_contact_force_n(self) -> float:
        """The largest normal force (N) of the current contacts between the robot and the tool,
        stand, table or floor; 0 when none (always, in the ideal world). Ground truth."""
        return self.truth.robot_contact_force_n()

    # -- sensing -------------------------------------------------------------------------------

    def render_rgbd(self) -> tuple[np.ndarray, np.ndarray]:
        """Head camera images: rgb (H, W, 3) uint8 and z-depth (H, W) float32 metres."""
        return self.head.render_rgbd()

    def render_rgbd_two_pass(self) -> tuple[np.ndarray, np.ndarray]:
        """The same images through the stock renderer's RGB then depth modes (two passes):
        the reference that render_rgbd is tested against."""
        return self.head.render_rgbd_two_pass()

    def render_segmentation(self) -> np.ndarray:
        """Body id per pixel (H, W) int32, -1 for background. Ground truth: tests only."""
        return self.truth.render_segmentation()

    def body_id(self, name: str) -> int:
        """The id of the body called `name` (SceneError when the scene has none)."""
        return object_id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def camera_pose(self) -> CameraPose:
        """The head camera's true pose (optical frame: x right, y down, z forward). Ground
        truth: the robot believes `Robot.camera_pose()`."""
        return self.truth.camera_pose()

    def true_camera_pose_for_sensor(self) -> CameraPose:
        """The true camera pose, unguarded: only for a sensor model that turns it into what the
        robot believes (sim_worker.sim.robot)."""
        return self.head.true_pose()

    def table_depth_m(self) -> np.ndarray:
        """Z-depth (H, W) float32 of the table plane per pixel, from the true camera pose
        (cached until the head moves). Ground truth: the robot's is `Robot.table_depth_m`."""
        return self.truth.table_depth_m()

    def hand_position_m(self) -> np.ndarray:
        """World position (3,) of the hand's grasp site, true. Ground truth: the robot's own
        forward kinematics is `Robot.hand_position_m`."""
        return self.truth.hand_position_m()

    def hand_rotation(self) -> np.ndarray:
        """World orientation (3, 3) of the hand's grasp site, true. Ground truth."""
        return self.truth.hand_rotation()

    def tool_handle_position_m(self) -> np.ndarray:
        """World position (3,) of the object's grasp site (the screwdriver's handle site, which
        demonstrations are relative to). Ground truth: evaluation only."""
        return self.truth.tool_handle_position_m()

    def hand_relative_to_tool_m(self) -> np.ndarray:
        """Hand grasp site minus handle site (3,) m, world axes. Ground truth: evaluation only."""
        return self.truth.hand_relative_to_tool_m()

    def tool_displacement_cm(self) -> float:
        """How far (cm) the handle site is from where the last reset put it: 0 in the ideal
        world, where the tool is fixed. Ground truth: evaluation only."""
        return self.truth.tool_displacement_cm()

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The object body's world position (3,) m and rotation (3, 3) as it lies now. Ground
        truth: evaluation, and the demonstrator placing the hand relative to a moved object."""
        return self.truth.tool_pose()

    def tool_tilt_rad(self) -> float:
        """Angle (rad) between the tool's axis and the vertical. Ground truth: evaluation only."""
        return self.truth.tool_tilt_rad()

    def tool_out_of_stand(self) -> bool:
        """Whether the tool has left its place. On the stand: its peg's tip is above the post's
        top face, or further than OUT_OF_STAND_MARGIN_M beyond the socket's wall; on the table:
        it has tipped over by more than TIPPED_OVER_RAD. Always False in the ideal world, where
        the tool is fixed. Ground truth: evaluation only."""
        return self.truth.tool_out_of_stand()

    def object_offset_m(self) -> np.ndarray:
        """The tool stand's current (dx, dy) offset from its nominal place (2,) m. Ground truth."""
        return self.truth.object_offset_m()

    def segment_cloud(self, depth: np.ndarray) -> np.ndarray:
        """World points (N, 3) of the pixels nearer to the camera than the table plane, placed
        by the true camera pose (see `segment_cloud`; ground truth: the robot's own cloud is
        `Robot.segment_cloud`)."""
        return self.truth.segment_cloud(depth)

    def tool_cloud_centre_m(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Centre (3,) world m of the segmented point cloud (see segment_cloud).

        rgb is accepted for symmetry with the observation and not used: segmentation is by depth.
        """
        del rgb
        return self.truth.tool_cloud_centre_m(depth)

    # -- contact-world internals, for tests ----------------------------------------------------

    @property
    def _actuator_index(self) -> np.ndarray:
        return self.body.actuator_index

    @property
    def _tool_qpos_index(self) -> np.ndarray | None:
        return None if self.driver.contact is None else self.driver.contact.tool.qpos_index

    @property
    def _tool_dof_index(self) -> np.ndarray | None:
        return None if self.driver.contact is None else self.driver.contact.tool.dof_index

    def _route_planner(self) -> RoutePlanner:
        if self.driver.contact is None:
            raise SceneError("route planning is the contact world's; this scene is ideal")
        return self.driver.contact.routes

    def _routes(self, q: np.ndarray) -> Iterator[list[np.ndarray]]:
        return self._route_planner().routes(q)

    def _route_left_at_contact(self, start: np.ndarray, route: Sequence[np.ndarray]) -> float:
        return self._route_planner().left_at_contact(start, route)

    def close(self) -> None:
        """Free the renderer's GL context."""
        self.head.close()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
