"""The robot's body in the scene's model: which joints, actuators, sites and bodies are the robot's.

A `RobotDescription` names the robot's parts in the MJCF and gives its named arm poses;
`RobotBody` resolves one against an MjModel (indices, joint limits, the head camera's rest
frame, the wrist's mass). Together they are the seam where another robot plugs in: nothing else
in sim_worker/sim spells the robot's names. Today's robot is `TORSO`, the arm-and-head torso of
tool_stand.xml, made from its robot spec (sim_worker/robots/library/torso/robot.yaml);
`scene_description` turns a loaded spec into the description a Scene can build, or says what is
missing. World frame: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from sim_worker.errors import InvalidArgument, SceneError
from sim_worker.robots import TORSO_ROBOT, LoadedRobot, RobotUnsupported, SceneMode, library_robot
from sim_worker.sim.lookup import SCENE_XML, object_id

#: The scene file the Scene builds (assembly.py), the torso's MJCF.
TORSO_MJCF = Path(str(resources.files("sim_worker.sim.assets").joinpath(SCENE_XML)))


@dataclass(frozen=True, slots=True)
class JointServo:
    """One arm joint's position servo: kp N·m/rad, kv N·m·s/rad, torque limit N·m."""

    kp: float
    kv: float
    max_torque_nm: float


@dataclass(frozen=True, slots=True, eq=False)
class RobotDescription:
    """The names of a robot's parts in the scene's MJCF, and its named arm poses.

    arm_joints: the arm's hinge joints, shoulder to wrist; every arm joint vector (n,) rad
        follows this order. arm_actuators: the position actuator of each arm joint (same order).
    servos: each arm actuator's servo in the contact world (same order).
    arm_bodies: the arm's bodies (the contact world removes their gravity compensation).
    collision_geoms: the robot's geoms that collide with the world in the contact world.
    hand_site: the hand's grasp site. head_camera: the head's RGB-D camera.
    wrist_body: the body beyond the forearm's load cell (wrist, hand and fingers).
    park_q, ready_q, lift_q: named arm poses (n,) rad (see TORSO).
    grasp_rotation: world orientation (3, 3) of the hand frame at pregrasp.
    loaded: the robot spec it was made from (from_robot), None for one written in code.
    """

    name: str
    arm_joints: tuple[str, ...]
    arm_actuators: tuple[str, ...]
    servos: tuple[JointServo, ...]
    arm_bodies: tuple[str, ...]
    collision_geoms: tuple[str, ...]
    hand_site: str
    head_camera: str
    wrist_body: str
    park_q: np.ndarray
    ready_q: np.ndarray
    lift_q: np.ndarray
    grasp_rotation: np.ndarray
    loaded: LoadedRobot | None = None

    @classmethod
    def from_robot(cls, robot: LoadedRobot) -> RobotDescription:
        """The description of a loaded robot spec (its arm, hand, head camera and poses)."""
        arm = robot.spec.arm
        return cls(
            name=robot.name,
            arm_joints=tuple(arm.joints),
            arm_actuators=tuple(a.name for a in arm.actuators),
            servos=tuple(JointServo(a.kp, a.kv, a.max_torque_nm) for a in arm.actuators),
            arm_bodies=tuple(arm.bodies),
            collision_geoms=tuple(arm.collision_geoms),
            hand_site=arm.hand_site,
            head_camera=robot.spec.head.camera,
            wrist_body=arm.wrist_body,
            park_q=np.array(arm.park_q_rad),
            ready_q=np.array(arm.ready_q_rad),
            lift_q=np.array(arm.lift_q_rad),
            grasp_rotation=np.array(arm.grasp_rotation),
            loaded=robot,
        )

    def __post_init__(self) -> None:
        n = len(self.arm_joints)
        for field, size in (
            ("arm_actuators", len(self.arm_actuators)),
            ("servos", len(self.servos)),
        ):
            if size != n:
                raise SceneError(f"robot {self.name!r}: {field} has {size} entries, not {n}")
        for field, pose in (
            ("park_q", self.park_q),
            ("ready_q", self.ready_q),
            ("lift_q", self.lift_q),
        ):
            if pose.shape != (n,):
                raise SceneError(f"robot {self.name!r}: {field} has shape {pose.shape}, not ({n},)")
            pose.setflags(write=False)  # shared constants: copy before changing
        self.grasp_rotation.setflags(write=False)


TORSO = RobotDescription.from_robot(library_robot(TORSO_ROBOT))


def scene_description(robot: LoadedRobot) -> RobotDescription:
    """The description a Scene builds `robot` from, or RobotUnsupported naming what is missing.

    Today the Scene builds only atg's own scene file (tool_stand.xml, assembly.py): a robot runs
    when its spec is a self-contained scene over that same file (the torso, or a copy of its
    spec with other gains or poses)."""
    spec = robot.spec
    if spec.scene != SceneMode.SELF:
        raise RobotUnsupported(
            robot.name,
            f"the scene cannot attach a robot-only MJCF ({robot.file}: scene: {spec.scene}) into "
            f"atg's world yet; the Scene builds only {SCENE_XML} (robot {TORSO_ROBOT!r})",
        )
    if robot.mjcf_path.resolve() != TORSO_MJCF.resolve():
        raise RobotUnsupported(
            robot.name,
            f"a self-contained scene other than {SCENE_XML} ({robot.mjcf_path}) has no tool stand "
            "or table the Scene can use",
        )
    return RobotDescription.from_robot(robot)


@dataclass(frozen=True, slots=True, eq=False)
class RobotBody:
    """A RobotDescription resolved against one MjModel.

    qpos_index, dof_index, actuator_index: (n,) addresses of the arm joints in qpos, qvel and
    ctrl. lower_rad, upper_rad: (n,) joint limits. hand_site_id, camera_id: ids in the model.
    camera_rest_pos_m (3,), camera_rest_quat (4,) w, x, y, z, camera_rest_fovy_deg: the head
    camera at head (0, 0) and zoom 1, as the scene file puts it. wrist_body_id and
    wrist_mass_kg: the body beyond the load cell and the mass of its subtree.
    """

    description: RobotDescription
    qpos_index: np.ndarray
    dof_index: np.ndarray
    actuator_index: np.ndarray
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    hand_site_id: int
    camera_id: int
    camera_rest_pos_m: np.ndarray
    camera_rest_quat: np.ndarray
    camera_rest_fovy_deg: float
    wrist_body_id: int
    wrist_mass_kg: float

    @classmethod
    def resolve(cls, model: mujoco.MjModel, description: RobotDescription) -> RobotBody:
        """The description's parts in model (SceneError naming the first one it lacks)."""
        m, names = model, description
        camera_id = object_id(m, mujoco.mjtObj.mjOBJ_CAMERA, names.head_camera)
        joint_ids = [object_id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names.arm_joints]
        actuator_ids = [object_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names.arm_actuators]
        camera_body = int(m.cam_bodyid[camera_id])
        if np.any(m.body_pos[camera_body] != 0.0) or np.any(
            m.body_quat[camera_body] != [1, 0, 0, 0]
        ):
            raise SceneError(f"{SCENE_XML}: the head camera's body must be at the world origin")
        wrist_body_id = object_id(m, mujoco.mjtObj.mjOBJ_BODY, names.wrist_body)
        return cls(
            description=description,
            qpos_index=np.array([m.jnt_qposadr[j] for j in joint_ids]),
            dof_index=np.array([m.jnt_dofadr[j] for j in joint_ids]),
            actuator_index=np.array(actuator_ids),
            lower_rad=m.jnt_range[joint_ids, 0].copy(),
            upper_rad=m.jnt_range[joint_ids, 1].copy(),
            hand_site_id=object_id(m, mujoco.mjtObj.mjOBJ_SITE, names.hand_site),
            camera_id=camera_id,
            camera_rest_pos_m=m.cam_pos[camera_id].copy(),
            camera_rest_quat=m.cam_quat[camera_id].copy(),
            camera_rest_fovy_deg=float(m.cam_fovy[camera_id]),
            wrist_body_id=wrist_body_id,
            wrist_mass_kg=float(m.body_subtreemass[wrist_body_id]),
        )

    @property
    def n_joints(self) -> int:
        return len(self.description.arm_joints)

    def check_q(self, name: str, q: np.ndarray) -> np.ndarray:
        """q as (n,) float, or InvalidArgument naming `name`."""
        arr = np.asarray(q, float).reshape(-1)
        if arr.shape != (self.n_joints,) or not np.all(np.isfinite(arr)):
            raise InvalidArgument(name, q, f"{self.n_joints} finite joint positions (rad)")
        return arr

    def clip(self, q: np.ndarray) -> np.ndarray:
        """q (n,) rad clipped to the joint limits."""
        return np.clip(q, self.lower_rad, self.upper_rad)

    def joint_positions(self, data: mujoco.MjData) -> np.ndarray:
        """The arm's joint positions (n,) rad in data (a copy)."""
        return data.qpos[self.qpos_index].copy()

    def robot_geom_mask(self, model: mujoco.MjModel) -> np.ndarray:
        """(ngeom,) bool: True for the robot's colliding geoms."""
        robot = np.zeros(model.ngeom, bool)
        for name in self.description.collision_geoms:
            robot[object_id(model, mujoco.mjtObj.mjOBJ_GEOM, name)] = True
        return robot

    def camera_rest_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """The head camera's pose at head (0, 0): position (3,) m and MuJoCo camera rotation
        (3, 3)."""
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self.camera_rest_quat)
        return self.camera_rest_pos_m.copy(), rot.reshape(3, 3)
