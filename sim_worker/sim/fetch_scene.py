"""The Fetch in the contact world (stateful): its joints, fingers, wrist force-torque sensor and
head RGB-D camera as the robot senses them, its motions, and the ground truth behind them.

A small scene of its own beside `Scene` (which assumes the torso's kinematic head at the world
origin and a hand with no fingers): fetch_world.py builds the model; this module holds one
MjData, one renderer and the trial's sensor errors. The robot's senses (`encoders`,
`finger_positions_m`, `grip_force_n`, `wrist_force_n`, `depth_frame`, `believed_camera`) carry
the trial's errors and noise; `truth_*` is for evaluation only and never decides an outcome.
World frame: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from planner.noise_profile import NoiseProfile
from planner.objects import ObjectSpec
from sim_worker.errors import PhysicsUnstable
from sim_worker.sim.assembly import Fixtures
from sim_worker.sim.camera import CameraPose, Intrinsics, intrinsics_from_fovy, pose_from_mujoco
from sim_worker.sim.contact_world import FLOOR_PLANE_GEOM, WRIST_FORCE_SENSOR
from sim_worker.sim.fetch_world import (
    HEAD_ACTUATORS,
    WRIST_TORQUE_SENSOR,
    FetchDescription,
    fetch_world_model,
)
from sim_worker.sim.free_tool import TOOL_REST_SETTLE_S, FreeTool
from sim_worker.sim.ik import ArmIk
from sim_worker.sim.lookup import object_id
from sim_worker.sim.object_mjcf import TOOL_JOINT, TOOL_TIP_SITE
from sim_worker.sim.rendering import RgbdRenderer, make_renderer
from sim_worker.sim.sensor import (
    TrialErrors,
    apply_depth_noise,
    believed_camera_pose,
    force_generator,
    frame_generator,
    noisy_force_n,
    noisy_frame,
)
from sim_worker.sim.stepping import MAX_JOINT_SPEED_RAD_S, SETTLE_STILL_STEPS, SETTLE_VEL_RAD_S

# The head looks down at the stand from its rest pan: 0.7 rad of tilt centres the stand's post
# in the head camera's view from the base pose.
HEAD_LOOK_TILT_RAD = 0.7
SPEED_FRACTION = 0.5
# A move holds its target until the arm is still (as stepping.py) or this much time has passed.
MOVE_SETTLE_MAX_S = 1.5
# Fingers: still when slower than this for SETTLE_STILL_STEPS steps, or after the cap.
FINGER_STILL_M_S = 1e-3
FINGER_SETTLE_MAX_S = 1.5
# A touching close travels at most the fingers' 5 cm at its speed: it may take this long.
TOUCH_MAX_S = 20.0
# close_fingers_touching judges a touch only once a finger has closed this far.
TOUCH_ARMED_AFTER_M = 0.001
# The physics has gone wrong beyond this tool speed (as stepping.MAX_TOOL_SPEED_M_S).
MAX_TOOL_SPEED_M_S = 10.0
#: A guarded move's stop test: the wrist's noisy force reading (3,) N -> stop now.
ForceGuard = Callable[[np.ndarray], bool]


@dataclass(frozen=True, slots=True)
class MoveResult:
    """What a move did: reached joints (7,) rad (true), simulated time s, whether the guard
    stopped it."""

    q_rad: np.ndarray
    sim_time_s: float
    stopped: bool


class FetchScene:
    """The Fetch before the stand (or table) holding `obj`, rendering width_px x height_px
    depth frames from its head camera with `profile`'s noise (socket_plug: see
    fetch_world._add_socket_plug)."""

    def __init__(
        self,
        obj: ObjectSpec,
        fetch: FetchDescription,
        profile: NoiseProfile,
        width_px: int = 320,
        height_px: int = 240,
        socket_plug: bool = False,
    ) -> None:
        self.obj, self.fetch, self.profile = obj, fetch, profile
        self.model = m = fetch_world_model(obj, fetch, socket_plug)
        self.data = mujoco.MjData(m)
        arm = fetch.arm
        joints = [object_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in arm.arm_joints]
        self.qpos_index = np.array([m.jnt_qposadr[j] for j in joints])
        self.dof_index = np.array([m.jnt_dofadr[j] for j in joints])
        self.actuator_index = np.array(
            [object_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in arm.arm_actuators]
        )
        # The vendored arm's joint damping (50 N·m·s/rad) caps what a torque-limited servo can
        # follow: ramps stay within SPEED_FRACTION of limit / damping on every joint.
        torque = m.actuator_forcerange[self.actuator_index, 1]
        self.max_speed_rad_s = SPEED_FRACTION * torque / m.dof_damping[self.dof_index]
        self.lower_rad = m.jnt_range[joints, 0].copy()
        self.upper_rad = m.jnt_range[joints, 1].copy()
        fingers = [object_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in fetch.finger_joints]
        self.finger_qpos = np.array([m.jnt_qposadr[j] for j in fingers])
        self.finger_dof = np.array([m.jnt_dofadr[j] for j in fingers])
        self.finger_actuators = np.array(
            [object_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in fetch.finger_actuators]
        )
        self._finger_damping_n_s_m = float(np.max(m.dof_damping[self.finger_dof]))
        self.torso_qpos = int(
            m.jnt_qposadr[object_id(m, mujoco.mjtObj.mjOBJ_JOINT, fetch.torso_joint)]
        )
        self.torso_actuator = object_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, fetch.torso_actuator)
        self._head_joints = np.array(
            [
                object_id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
                for n in (fetch.pan_joint, fetch.tilt_joint)
            ]
        )
        self.head_qpos = m.jnt_qposadr[self._head_joints]
        self.head_dof = m.jnt_dofadr[self._head_joints]
        self.head_actuators = np.array(
            [object_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in HEAD_ACTUATORS]
        )
        self.camera_id = object_id(m, mujoco.mjtObj.mjOBJ_CAMERA, fetch.head_camera)
        self.grasp_site_id = object_id(m, mujoco.mjtObj.mjOBJ_SITE, arm.hand_site)
        self.force_adr = int(
            m.sensor_adr[object_id(m, mujoco.mjtObj.mjOBJ_SENSOR, WRIST_FORCE_SENSOR)]
        )
        self.torque_adr = int(
            m.sensor_adr[object_id(m, mujoco.mjtObj.mjOBJ_SENSOR, WRIST_TORQUE_SENSOR)]
        )
        self.fixtures = Fixtures.resolve(m)
        self.ik = ArmIk(m, arm.hand_site, arm.arm_joints)
        self.ik.data.qpos[self.torso_qpos] = fetch.torso_position_m
        self.intrinsics: Intrinsics = intrinsics_from_fovy(
            float(m.cam_fovy[self.camera_id]), width_px, height_px
        )
        self.renderer: RgbdRenderer = make_renderer(m, width_px, height_px)
        self._finger_geoms = {
            object_id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
            for n in arm.collision_geoms
            if int(m.geom_bodyid[object_id(m, mujoco.mjtObj.mjOBJ_GEOM, n)])
            in {int(m.jnt_bodyid[j]) for j in fingers}
        }
        self.tool = self._settled_tool()
        self.errors: TrialErrors | None = None
        #: The hand's orientation (3, 3) for the moves of this grasp: the spec's grasp rotation
        #: until a pregrasp turns it to suit the object (reset restores it).
        self.hand_rotation: np.ndarray = fetch.arm.grasp_rotation
        self._encoder_offsets = np.zeros(len(joints))
        self._frame_rng = frame_generator(0)
        self._force_rng = force_generator(0)

    # -- set-up --------------------------------------------------------------------------------

    def _pose_robot(self, q: np.ndarray, tilt_rad: float) -> None:
        """Put the robot at rest: torso up, head looking at the stand, arm at q, fingers open."""
        d, f = self.data, self.fetch
        d.qpos[self.torso_qpos] = d.ctrl[self.torso_actuator] = f.torso_position_m
        d.qpos[self.head_qpos] = d.ctrl[self.head_actuators] = (0.0, tilt_rad)
        d.qpos[self.qpos_index] = d.ctrl[self.actuator_index] = q
        d.qpos[self.finger_qpos] = d.ctrl[self.finger_actuators] = f.open_m

    def _settled_tool(self) -> FreeTool:
        """The free tool and its rest pose, found by letting it settle once (as FreeTool.settled
        does for the torso), the arm parked."""
        m, d = self.model, self.data
        joint = object_id(m, mujoco.mjtObj.mjOBJ_JOINT, TOOL_JOINT)
        adr, dof = int(m.jnt_qposadr[joint]), int(m.jnt_dofadr[joint])
        qpos_index = np.arange(adr, adr + 7)
        mujoco.mj_resetData(m, d)
        self._pose_robot(self.fetch.arm.park_q, HEAD_LOOK_TILT_RAD)
        for _ in range(round(TOOL_REST_SETTLE_S / m.opt.timestep)):
            mujoco.mj_step(m, d)
        rest = d.qpos[qpos_index].copy()
        rest[:3] -= d.mocap_pos[self.fixtures.tool_mocap_id]
        floor_z = float(m.geom_pos[object_id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_PLANE_GEOM)][2])
        tip = object_id(m, mujoco.mjtObj.mjOBJ_SITE, TOOL_TIP_SITE)
        return FreeTool(qpos_index, np.arange(dof, dof + 6), tip, floor_z, rest)

    def reset(self, errors: TrialErrors) -> None:
        """Start a trial with `errors`' draws: the stand (or tin) jittered, the arm parked, the
        sensor streams seeded from the trial's seed."""
        m, d = self.model, self.data
        self.errors = errors
        self.hand_rotation = self.fetch.arm.grasp_rotation
        self._encoder_offsets = np.array(errors.joint_encoder_offsets_rad[: len(self.qpos_index)])
        self._frame_rng = frame_generator(errors.seed)
        self._force_rng = force_generator(errors.seed)
        mujoco.mj_resetData(m, d)
        self._pose_robot(self.fetch.arm.park_q, HEAD_LOOK_TILT_RAD)
        shift = np.array(errors.tool_xy_jitter_m)
        self.fixtures.place_stand(d, shift, errors.tool_yaw_jitter_rad)
        d.qpos[self.tool.qpos_index] = self.tool.placed_qpos(
            d.mocap_pos[self.fixtures.tool_mocap_id].copy(), errors.tool_yaw_jitter_rad
        )
        mujoco.mj_forward(m, d)
        self.hold(0.3)

    # -- the robot's senses --------------------------------------------------------------------

    def encoders_rad(self) -> np.ndarray:
        """The arm's joint encoders (7,) rad: the true angles plus the trial's offsets."""
        return self.data.qpos[self.qpos_index] + self._encoder_offsets

    def finger_positions_m(self) -> np.ndarray:
        """The two finger encoders (2,) m of travel from closed."""
        return self.data.qpos[self.finger_qpos].copy()

    def grip_force_n(self) -> np.ndarray:
        """The finger motors' forces (2,) N, closing positive (the gripper's effort reading)."""
        return -self.data.actuator_force[self.finger_actuators].copy()

    def wrist_force_n(self) -> np.ndarray:
        """One wrist force reading (3,) N in the sensor's frame, with the profile's noise."""
        true = self.data.sensordata[self.force_adr : self.force_adr + 3]
        return noisy_force_n(true, self.profile.wrist_force_sigma_n, self._force_rng)

    def wrist_force_mean_n(self, duration_s: float = 0.1) -> np.ndarray:
        """The wrist force (3,) N averaged over duration_s of readings, one a step, while the
        robot holds still (physics steps on)."""
        steps = max(1, round(duration_s / self.model.opt.timestep))
        total = np.zeros(3)
        for _ in range(steps):
            mujoco.mj_step(self.model, self.data)
            total += self.wrist_force_n()
        return total / steps

    def wrist_world_rotation(self) -> np.ndarray:
        """The force sensor's frame (3, 3) in the world, by forward kinematics of the encoders
        (the robot's belief; the offsets are milliradians)."""
        _, rot = self.ik.forward(self.encoders_rad())
        return rot

    def believed_camera(self) -> CameraPose:
        """The head camera's pose as the robot believes it (the trial's calibration error)."""
        d = self.data
        true = pose_from_mujoco(d.cam_xpos[self.camera_id], d.cam_xmat[self.camera_id])
        assert self.errors is not None
        return believed_camera_pose(true, self.errors)

    def depth_frame(self) -> np.ndarray:
        """One depth frame (H, W) float32 m from the head camera, with the sensor's noise."""
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera_id)
        _, depth = self.renderer.render_rgbd()
        return apply_depth_noise(depth, self.profile, self._frame_rng)

    def rgbd_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """One RGB-D frame from the head camera as its sensor reports it: rgb (H, W, 3) uint8
        with the trial's lighting and noise, depth (H, W) float32 m with the depth noise."""
        mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera=self.camera_id)
        rgb, depth = self.renderer.render_rgbd()
        assert self.errors is not None
        return noisy_frame(rgb, depth, self.profile, self.errors, self._frame_rng)

    def look(self, pan_rad: float, tilt_rad: float) -> None:
        """Turn the head to (pan, tilt) rad within its joints' ranges: its servos hold it there
        (placed at once: the head carries nothing, as the torso's is)."""
        m, d = self.model, self.data
        lo = m.jnt_range[self._head_joints, 0]
        hi = m.jnt_range[self._head_joints, 1]
        target = np.clip([pan_rad, tilt_rad], lo, hi)
        d.qpos[self.head_qpos] = d.ctrl[self.head_actuators] = target
        d.qvel[self.head_dof] = 0.0
        mujoco.mj_forward(m, d)

    def believed_hand(self) -> tuple[np.ndarray, np.ndarray]:
        """The grasp site's position (3,) m and rotation (3, 3) from the encoders."""
        return self.ik.forward(self.encoders_rad())

    # -- motion --------------------------------------------------------------------------------

    def command_for(self, q_believed: np.ndarray) -> np.ndarray:
        """The servo command (7,) rad that brings the encoders to q_believed: the joint servos
        close their loop on the encoders, so the true joints end the offsets away."""
        return np.clip(q_believed - self._encoder_offsets, self.lower_rad, self.upper_rad)

    def move_arm(
        self,
        q_believed: np.ndarray,
        speed_rad_s: float = MAX_JOINT_SPEED_RAD_S,
        guard: ForceGuard | None = None,
    ) -> MoveResult:
        """Ramp the arm's command to q_believed (7,) rad at speed_rad_s, then hold it until the
        arm is still; a guard that trips stops the ramp and holds where the arm is."""
        m, d = self.model, self.data
        t0 = d.time
        start = d.ctrl[self.actuator_index].copy()
        target = self.command_for(np.asarray(q_believed, float))
        speed = np.minimum(speed_rad_s, self.max_speed_rad_s)
        steps = max(1, math.ceil(float(np.max(np.abs(target - start) / speed)) / m.opt.timestep))
        stopped = False
        for k in range(1, steps + 1):
            d.ctrl[self.actuator_index] = start + (target - start) * (k / steps)
            mujoco.mj_step(m, d)
            if guard is not None and guard(self.wrist_force_n()):
                d.ctrl[self.actuator_index] = d.qpos[self.qpos_index]
                stopped = True
                break
        self._settle_arm()
        self.check_stable()
        return MoveResult(d.qpos[self.qpos_index].copy(), float(d.time - t0), stopped)

    def move_arriving(
        self,
        q_believed: np.ndarray,
        speed_rad_s: float,
        tolerance_rad: float,
        tries: int,
        command: np.ndarray | None = None,
    ) -> np.ndarray:
        """Move the arm (to `command`, default q_believed (7,) rad) until its encoders read
        q_believed within tolerance_rad: each joint still short is commanded on by what it
        lacks, up to `tries` times (a servo's steady error under load, seen by the encoders).
        Returns the last command (7,) rad: `command` itself when no joint was short."""
        target = np.asarray(q_believed, float)
        command = target if command is None else np.asarray(command, float)
        self.move_arm(command, speed_rad_s)
        for _ in range(tries):
            short = target - self.encoders_rad()
            if np.max(np.abs(short)) <= tolerance_rad:
                break
            command = command + short
            self.move_arm(command, speed_rad_s)
        return command

    def _settle_arm(self) -> None:
        m, d = self.model, self.data
        still = 0
        for _ in range(round(MOVE_SETTLE_MAX_S / m.opt.timestep)):
            mujoco.mj_step(m, d)
            still = still + 1 if np.max(np.abs(d.qvel[self.dof_index])) < SETTLE_VEL_RAD_S else 0
            if still >= SETTLE_STILL_STEPS:
                return

    def move_fingers(self, target_m: float) -> None:
        """Command both fingers to target_m of travel and step until they are still (stopped on
        what they hold, or arrived)."""
        m, d = self.model, self.data
        d.ctrl[self.finger_actuators] = target_m
        still = 0
        for _ in range(round(FINGER_SETTLE_MAX_S / m.opt.timestep)):
            mujoco.mj_step(m, d)
            slow = np.max(np.abs(d.qvel[self.finger_dof])) < FINGER_STILL_M_S
            still = still + 1 if slow else 0
            if still >= SETTLE_STILL_STEPS:
                break
        self.check_stable()

    def close_fingers_touching(self, speed_m_s: float, touch_n: float) -> bool:
        """Close both fingers at speed_m_s; a finger whose motor force rises touch_n above what
        moving it takes (it met something) stops where it is, the other closes on. Returns
        whether both touched before closing (encoders and motor forces only)."""
        m, d = self.model, self.data
        fa = self.finger_actuators
        cmd = d.qpos[self.finger_qpos].copy()
        start = cmd.copy()
        touched = np.zeros(2, bool)
        step_m = speed_m_s * m.opt.timestep
        for _ in range(round(TOUCH_MAX_S / m.opt.timestep)):
            moving = ~touched & (cmd > self.fetch.closed_m)
            cmd[moving] = np.maximum(self.fetch.closed_m, cmd[moving] - step_m)
            d.ctrl[fa] = cmd
            mujoco.mj_step(m, d)
            # closing force beyond the finger's damping at the commanded speed
            free_n = self._finger_damping_n_s_m * speed_m_s
            pushing = -d.actuator_force[fa] > free_n + touch_n
            # a finger leaving its open stop pushes on the stop, not on the object
            pushing &= start - d.qpos[self.finger_qpos] > TOUCH_ARMED_AFTER_M
            for i in np.flatnonzero(pushing & ~touched):
                touched[i] = True
                cmd[i] = d.qpos[self.finger_qpos[i]]  # hold it where it met the object
            if touched.all() or not moving.any():
                break
        self.check_stable()
        return bool(touched.all())

    def squeeze_fingers(self, force_n: float) -> None:
        """Hold what the fingers have with force_n each, below the motors' limit: both are
        commanded force_n / kp inside their mean position, so unequal forces push the pair back
        to centre (saturated at the limit, the pair slides across the hand as one)."""
        m, d = self.model, self.data
        kp = float(m.actuator_gainprm[self.finger_actuators[0], 0])
        mean_m = float(np.mean(d.qpos[self.finger_qpos]))
        self.move_fingers(max(self.fetch.closed_m, mean_m - force_n / kp))

    def hold(self, duration_s: float) -> None:
        """Keep every command for duration_s of simulated time."""
        for _ in range(round(duration_s / self.model.opt.timestep)):
            mujoco.mj_step(self.model, self.data)
        self.check_stable()

    def check_stable(self) -> None:
        """PhysicsUnstable when the state is not finite or the tool flies."""
        d = self.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise PhysicsUnstable(f"the Fetch world's state is not finite at t={d.time:.3f} s")
        speed = float(np.linalg.norm(d.qvel[self.tool.dof_index[:3]]))
        if speed > MAX_TOOL_SPEED_M_S:
            raise PhysicsUnstable(f"the tool moves at {speed:.1f} m/s at t={d.time:.3f} s")

    # -- ground truth (evaluation only) --------------------------------------------------------

    def truth_tool_pos_m(self) -> np.ndarray:
        """The tool's body origin (3,) m. Evaluation only."""
        return self.data.qpos[self.tool.qpos_index[:3]].copy()

    def truth_tool_tilt_deg(self) -> float:
        """The tool's axis off vertical, degrees. Evaluation only."""
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self.data.qpos[self.tool.qpos_index[3:7]])
        return math.degrees(math.acos(float(np.clip(rot[8], -1.0, 1.0))))

    def truth_tool_rest_pos_m(self) -> np.ndarray:
        """Where the tool rested at the trial's start (3,) m. Evaluation only."""
        return self.tool.placed_qpos(
            self.data.mocap_pos[self.fixtures.tool_mocap_id].copy(),
            0.0 if self.errors is None else self.errors.tool_yaw_jitter_rad,
        )[:3]

    def truth_hand_pos_m(self) -> np.ndarray:
        """The grasp site (3,) m. Evaluation only."""
        return self.data.site_xpos[self.grasp_site_id].copy()

    def truth_fingers_on_tool(self) -> int:
        """How many of the two finger pads touch the tool now (0-2). Evaluation only."""
        m, d = self.model, self.data
        tool_body = int(m.body(self.obj.name).id)
        touching = set()
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            for finger, other in ((g1, g2), (g2, g1)):
                if finger in self._finger_geoms and int(m.geom_bodyid[other]) == tool_body:
                    touching.add(finger)
        return len(touching)

    def close(self) -> None:
        self.renderer.close()
