"""The robot's body in the scene's model: which joints, actuators, sites and bodies are the robot's.

A `RobotDescription` names the robot's parts in the MJCF and gives its named arm poses;
`RobotBody` resolves one against an MjModel (indices, joint limits, the head camera's rest
frame, the wrist's mass). Together they are the seam where another robot plugs in: nothing else
in sim_worker/sim spells the robot's names. Today's robot is `TORSO`, the arm-and-head torso of
tool_stand.xml. World frame: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sim_worker.errors import InvalidArgument, SceneError
from sim_worker.sim.lookup import SCENE_XML, object_id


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


_TORSO_ARM_JOINTS = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_yaw",
    "wrist_pitch",
    "wrist_roll",
)

TORSO = RobotDescription(
    name="torso",
    arm_joints=_TORSO_ARM_JOINTS,
    arm_actuators=_TORSO_ARM_JOINTS,
    # Shoulder and elbow carry the arm's weight; the wrist only the hand.
    servos=(
        JointServo(2000.0, 80.0, 60.0),  # shoulder_pitch
        JointServo(2000.0, 80.0, 60.0),  # shoulder_roll
        JointServo(1500.0, 50.0, 40.0),  # shoulder_yaw
        JointServo(1500.0, 50.0, 40.0),  # elbow
        JointServo(300.0, 6.0, 10.0),  # wrist_yaw
        JointServo(300.0, 6.0, 10.0),  # wrist_pitch
        JointServo(300.0, 6.0, 10.0),  # wrist_roll
    ),
    arm_bodies=("shoulder", "forearm", "wrist", "hand", "thumb", "index", "middle"),
    collision_geoms=("upper_arm", "forearm", "wrist_ball", "palm", "thumb", "index", "middle"),
    hand_site="grasp",
    head_camera="head",
    wrist_body="wrist",
    # The arm hanging at the robot's side, elbow slightly bent: nothing of the robot is in the
    # head camera's view (aspect 1, "tool-in-view").
    park_q=np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
    # The hand about 7 cm right of the handle at the grasp orientation; an IK seed for moves
    # that start far away (from the park pose).
    ready_q=np.array([0.501, 0.185, 0.115, 1.201, 0.107, 0.151, -0.174]),
    # A folded arm, hand raised beside the head, clear of the table: contact-world moves whose
    # straight joint path would sweep the hand through the table (from the park pose, whose hand
    # hangs below the table top) go through it.
    lift_q=np.array([-0.95, 0.0, 0.0, 2.2, 0.0, -1.2, 0.0]),
    # Hand x forward, palm normal (hand y) to the robot's left (towards the handle, which the
    # hand approaches from the right), hand z up.
    grasp_rotation=np.eye(3),
)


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
