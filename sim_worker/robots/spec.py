"""The robot spec (pydantic v2): which parts of an MJCF file are the robot's arm, gripper, head,
sensors, and the noise of its sensors.

A `RobotSpec` is what `robot.yaml` holds, checked field by field: unknown keys are refused, every
required key must be present, lists that follow the arm's joints have its length, ranges are
ordered. What only the compiled MJCF can tell (that a named joint exists, that a pose is inside
its joint's range, that the gripper can push with its force limit) is compile_check.py's. World
frame: X forward, Y left, Z up; lengths metres, angles radians, forces newtons.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, StrictBool, field_validator, model_validator

#: A robot's name: its library folder's name.
ROBOT_NAME_PATTERN = r"^[a-z0-9][a-z0-9-]{0,62}$"
#: The longest one-line description, chars.
MAX_DESCRIPTION_CHARS = 200
#: The most joints (arm) or names (bodies, geoms) a list may hold.
MAX_PARTS = 64
#: An orthonormal grasp rotation: R Rᵀ = I and det R = 1 within this.
ROTATION_TOLERANCE = 1e-6
#: `mjcf: package:<module>/<file>` names a file shipped in a Python package (the torso's).
PACKAGE_PREFIX = "package:"

MjcfName = Annotated[
    str, Field(strict=True, min_length=1, max_length=200, pattern=r"^[^\x00-\x1f]+$")
]
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0.0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
Pair = Annotated[list[Number], Field(min_length=2, max_length=2)]
Names = Annotated[list[MjcfName], Field(min_length=1, max_length=MAX_PARTS)]
JointVector = Annotated[list[Number], Field(min_length=1, max_length=MAX_PARTS)]


class SceneMode(StrEnum):
    """How the robot's MJCF becomes a scene."""

    #: A robot-only MJCF, attached into atg's world (floor, table, stand) at `base`.
    ATTACH = "attach"
    #: The MJCF is the whole scene, world included (the torso's tool_stand.xml).
    SELF = "self"


class WristForceKind(StrEnum):
    """The wrist's force sensor: three force axes, or six (forces and torques)."""

    LOAD_CELL = "load-cell"
    FORCE_TORQUE = "force-torque"


class DepthModel(StrEnum):
    """The depth camera's axial noise model."""

    #: σ_z(z) = a + b (z − z0)², the structured-light fit of Nguyen, Izadi, Lovell 2012.
    AXIAL_QUADRATIC = "axial-quadratic"


class SpecProblem(ValueError):
    """A validation error about one field of the model being validated: the loader appends
    `field` (dotted) to the error's path, since a model validator's own path is the model's."""

    def __init__(self, field: str, detail: str) -> None:
        super().__init__(detail)
        self.field = field
        self.detail = detail


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        # pydantic's own "extra inputs are not permitted" does not say which keys are known.
        if isinstance(data, dict):
            for key in data:
                if key not in cls.model_fields:
                    known = ", ".join(cls.model_fields)
                    raise SpecProblem(str(key), f"unknown key; known: {known}")
        return data


def _as_actuator(value: Any) -> Any:
    """A bare name is an actuator the MJCF already has."""
    return {"name": value} if isinstance(value, str) else value


class ActuatorSpec(_Strict):
    """One arm joint's position servo, in the arm's joint order.

    kp N·m/rad, kv N·m·s/rad, max_torque_nm N·m: its gains and torque limit where the arm holds
    itself against gravity (the contact world). create: false names an actuator the MJCF has
    (the ideal world keeps its file's gains); true adds a position actuator with these gains on
    the joint, its control range the joint's range.
    """

    name: MjcfName
    kp: Positive
    kv: NonNegative
    max_torque_nm: Positive
    create: StrictBool = False


class AddedActuator(_Strict):
    """An actuator of the gripper or the torso lift: a bare name for one the MJCF has, or
    {name, create: true, kp, kv, max_force_n} for a position actuator atg adds (kp N/m, kv N·s/m;
    max_force_n defaults to the gripper's force limit)."""

    name: MjcfName
    create: StrictBool = False
    kp: Positive | None = None
    kv: NonNegative = 0.0
    max_force_n: Positive | None = None

    @model_validator(mode="after")
    def _gains(self) -> AddedActuator:
        if self.create and self.kp is None:
            raise SpecProblem("kp", "an actuator atg creates needs kp")
        if not self.create and (self.kp is not None or self.max_force_n is not None):
            raise SpecProblem("create", "kp and max_force_n are for an actuator atg creates")
        return self


class ArmSpec(_Strict):
    """The arm: joints shoulder to wrist (every arm vector follows this order), one actuator
    per joint, the hand's grasp site, the body beyond the wrist's force sensor, the arm's bodies
    (their gravity compensation is removed in the contact world), the geoms that collide, the
    named poses (n,) rad, and the hand's world orientation (3, 3) at pregrasp."""

    joints: Names
    actuators: Annotated[list[ActuatorSpec], Field(min_length=1, max_length=MAX_PARTS)]
    hand_site: MjcfName
    wrist_body: MjcfName
    bodies: Names
    collision_geoms: Names
    park_q_rad: JointVector
    ready_q_rad: JointVector
    lift_q_rad: JointVector
    grasp_rotation: Annotated[list[Vec3], Field(min_length=3, max_length=3)]

    @field_validator("joints")
    @classmethod
    def _unique(cls, joints: list[str]) -> list[str]:
        repeated = sorted({j for j in joints if joints.count(j) > 1})
        if repeated:
            raise ValueError(f"each joint once; repeated: {', '.join(repeated)}")
        return joints

    @model_validator(mode="after")
    def _lengths(self) -> ArmSpec:
        n = len(self.joints)
        for field in ("actuators", "park_q_rad", "ready_q_rad", "lift_q_rad"):
            size = len(getattr(self, field))
            if size != n:
                raise SpecProblem(field, f"has {size} entries; arm.joints has {n}")
        r = self.grasp_rotation
        for i in range(3):
            for j in range(3):
                dot = sum(r[i][k] * r[j][k] for k in range(3))
                if abs(dot - (1.0 if i == j else 0.0)) > ROTATION_TOLERANCE:
                    raise SpecProblem("grasp_rotation", "must be orthonormal (R Rᵀ = I)")
        det = (
            r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
        )
        if abs(det - 1.0) > ROTATION_TOLERANCE:
            raise SpecProblem("grasp_rotation", f"must be a rotation (det +1), det is {det:.6g}")
        return self


class BaseSpec(_Strict):
    """Where an attached robot stands: its base frame's position (3,) m and yaw rad."""

    pos_m: Vec3
    yaw_rad: Number = 0.0


class TorsoLiftSpec(_Strict):
    """A prismatic torso lift: its joint, its actuator, and the height it is held at, m."""

    joint: MjcfName
    actuator: AddedActuator
    position_m: Number

    @field_validator("actuator", mode="before")
    @classmethod
    def _bare_name(cls, value: Any) -> Any:
        return _as_actuator(value)


class GripperSpec(_Strict):
    """A gripper: its finger joints, their actuators (created ones act on the finger joint of
    the same index), the finger position open and closed, m, and the force each actuator must be
    able to push with, N (refused at load when it cannot)."""

    joints: Names
    actuators: Annotated[list[AddedActuator], Field(min_length=1, max_length=MAX_PARTS)]
    open_m: Number
    closed_m: Number
    max_force_n: Positive

    @field_validator("actuators", mode="before")
    @classmethod
    def _bare_names(cls, value: Any) -> Any:
        return [_as_actuator(v) for v in value] if isinstance(value, list) else value

    @model_validator(mode="after")
    def _fingers(self) -> GripperSpec:
        if self.open_m == self.closed_m:
            raise SpecProblem("open_m", f"equals closed_m ({self.closed_m}): the gripper must move")
        if any(a.create for a in self.actuators) and len(self.actuators) != len(self.joints):
            raise SpecProblem(
                "actuators",
                f"has {len(self.actuators)} entries; a gripper whose actuators atg creates needs "
                f"one per finger joint ({len(self.joints)})",
            )
        return self


def _check_range(field: str, pair: list[float], low_bound: float | None = None) -> None:
    low, high = pair
    if low > high:
        raise SpecProblem(field, f"[{low}, {high}] is not ordered low, high")
    if low_bound is not None and low < low_bound:
        raise SpecProblem(field, f"starts below {low_bound}: got {low}")


class HeadSpec(_Strict):
    """The head's RGB-D camera and how it turns: pan and tilt joints, or none for a kinematic
    head that turns about `pivot_m` (3,) world m (the torso's); their ranges, rad (pan left
    positive, tilt down positive); the lens's zoom range as focal-length multiples ([1, 1] for a
    lens that does not zoom)."""

    camera: MjcfName
    pan_joint: MjcfName | None
    tilt_joint: MjcfName | None
    pivot_m: Vec3 | None = None
    pan_range_rad: Pair
    tilt_range_rad: Pair
    zoom_range: Pair

    @model_validator(mode="after")
    def _turning(self) -> HeadSpec:
        jointed = (self.pan_joint is not None, self.tilt_joint is not None)
        if jointed[0] != jointed[1]:
            raise SpecProblem("tilt_joint", "give both pan_joint and tilt_joint, or neither")
        if not jointed[0] and self.pivot_m is None:
            raise SpecProblem("pivot_m", "a head without pan/tilt joints needs its pivot_m")
        if jointed[0] and self.pivot_m is not None:
            raise SpecProblem("pivot_m", "is for a kinematic head (its joints give the pivot)")
        _check_range("pan_range_rad", self.pan_range_rad)
        _check_range("tilt_range_rad", self.tilt_range_rad)
        _check_range("zoom_range", self.zoom_range, low_bound=1.0)
        return self


class WristForceSpec(_Strict):
    """The wrist's force sensor: its kind and the site it reads at (null: a site at the wrist
    body's origin, which the contact world adds)."""

    kind: WristForceKind
    site: MjcfName | None = None


class SensorsSpec(_Strict):
    """What the robot senses besides its head camera."""

    wrist_force: WristForceSpec
    finger_positions: StrictBool
    joint_encoders: StrictBool


class DepthNoiseSpec(_Strict):
    """The head camera's depth noise (planner/noise_profile.py uses these units): axial
    σ_z(z) = axial_a_m + axial_b_per_m (z − axial_z0_m)² m; the sampling grid jittered by
    lateral_px; pixels within edge_width_px of a jump over edge_jump_m read as missing."""

    model: DepthModel
    axial_a_m: NonNegative
    axial_b_per_m: NonNegative
    axial_z0_m: NonNegative
    lateral_px: NonNegative
    edge_jump_m: Positive
    edge_width_px: Annotated[int, Field(strict=True, ge=0, le=64)]


class NoiseSpec(_Strict):
    """The error sources that belong to the robot (its camera, its calibration, its encoders,
    its load cell) at their realistic magnitudes; the world's (placement jitter, lighting) stay
    in the noise profile. σ are standard deviations."""

    depth: DepthNoiseSpec
    rgb_sigma_levels: NonNegative
    camera_position_sigma_m: NonNegative
    camera_rotation_sigma_deg: NonNegative
    joint_encoder_offset_sigma_rad: NonNegative
    wrist_force_sigma_n: NonNegative

    @property
    def camera_rotation_sigma_rad(self) -> float:
        return math.radians(self.camera_rotation_sigma_deg)


class RobotSpec(_Strict):
    """A robot: its MJCF (a path relative to robot.yaml, an absolute path, or
    `package:<module>/<file>`), how that becomes a scene, and its parts."""

    name: Annotated[str, Field(strict=True, pattern=ROBOT_NAME_PATTERN)]
    description: Annotated[
        str,
        Field(strict=True, min_length=1, max_length=MAX_DESCRIPTION_CHARS, pattern=r"^[^\n\r]+$"),
    ]
    mjcf: MjcfName
    scene: SceneMode
    base: BaseSpec | None = None
    arm: ArmSpec
    torso_lift: TorsoLiftSpec | None
    gripper: GripperSpec | None
    head: HeadSpec
    sensors: SensorsSpec
    noise: NoiseSpec

    @model_validator(mode="after")
    def _consistent(self) -> RobotSpec:
        if self.scene == SceneMode.ATTACH and self.base is None:
            raise SpecProblem("base", "an attached robot needs its base pose")
        if self.scene == SceneMode.SELF and self.base is not None:
            raise SpecProblem("base", "a self-contained scene places its robot itself")
        if self.sensors.finger_positions and self.gripper is None:
            raise SpecProblem("sensors.finger_positions", "needs a gripper")
        return self

    @property
    def arm_dof(self) -> int:
        return len(self.arm.joints)
