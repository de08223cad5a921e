"""The Fetch in atg's contact world: the vendored gymnasium-robotics model, edited for grasping
with mujoco.MjSpec at load, attached to the tool-stand world in place of the torso.

The vendored files (sim_worker/robots/library/fetch/mjcf/, PROVENANCE.md there) are never
edited; every change is made here, from the robot spec's values (robot.yaml) and the constants
below. The world is the torso scene's contact world (assembly.scene_xml and
contact_world.contact_spec: floor, table, stand with its socket, the object spliced in from its
spec) with the torso's bodies and actuators removed and the Fetch attached at the spec's base
pose. World frame: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import yaml

from planner.objects import ObjectSpec
from sim_worker.errors import SceneError
from sim_worker.sim.assembly import scene_xml, socket_of
from sim_worker.sim.contact_world import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    HIDDEN_GROUP,
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    WRIST_LOAD_CELL_SITE,
    contact_spec,
)
from sim_worker.sim.robot_body import JointServo, RobotDescription
from sim_worker.sim.worlds import World

FETCH_DIR = Path(__file__).resolve().parents[1] / "robots" / "library" / "fetch"
FETCH_YAML = FETCH_DIR / "robot.yaml"

# What atg changes in the vendored model (mjcf/PROVENANCE.md lists the same).
MOCAP_BODY = "robot0:mocap"
BASE_BODY = "robot0:base_link"
BASE_SLIDES = ("robot0:slide0", "robot0:slide1", "robot0:slide2")
UNUSED_TEXTURE = "texture_block"  # its block.png is not vendored; nothing uses it
# (and the skybox texture: vendored_spec drops it)
# The fingers as measured for grasping (NOTES.md, "The Fetch"): the shipped damping 1000 and
# armature 100 let them close at millimetres per second.
FINGER_DAMPING_N_S_M = 20.0
FINGER_ARMATURE_KG = 1.0
# Position gain of each finger: the force limit saturates once a finger is stopped 1 cm short
# of its command (a closed command on a 25-36 mm handle leaves 13-16 mm).
FINGER_KP_N_M = 5000.0
# An elliptic friction cone with impratio 10: with the default pyramidal cone a 3 s hold let
# the tool slip 7.5 mm, with this at most 0.2 mm (NOTES.md).
IMPRATIO = 10.0
# The continuous roll joints get a range so that their position actuators (and IK's limits)
# have one; a full turn either way is more than any grasp here uses.
ROLL_RANGE_RAD = (-math.pi, math.pi)
# Head and torso servos: stiff, they only hold a pose set at reset.
HEAD_KP_NM_RAD = 500.0
HEAD_MAX_TORQUE_NM = 50.0
TORSO_KP_N_M = 1.0e6
TORSO_MAX_FORCE_N = 5000.0
HEAD_ACTUATORS = ("head_pan", "head_tilt")
# The wrist's force-torque sensor: at the gripper link's origin (the body beyond the wrist
# roll joint), reading what the wrist exerts on the gripper, its fingers and what they hold.
WRIST_FT_SITE = "wrist_ft"
WRIST_TORQUE_SENSOR = "wrist_torque"
# The grasp site: the centre of the finger pads (the gripper link's origin; the palm's face is
# 5.4 cm behind it, the vendored robot0:grip site 2 cm ahead).
GRASP_SITE = "grasp"
GRASP_SITE_POS_M = (0.0, 0.0, 0.0)
# Tests' occupied socket: a 2 x 2 x 1 cm box (half-sizes) that sits on the post's top.
SOCKET_PLUG_BODY = "socket_plug"
SOCKET_PLUG_HALF_M = (0.01, 0.01, 0.005)


@dataclass(frozen=True, slots=True, eq=False)
class FetchDescription:
    """The Fetch's robot spec as atg uses it (robot.yaml).

    arm: the RobotDescription of the 7-DOF arm (joints shoulder to wrist, actuators, servos,
    bodies, collision geoms, grasp site, wrist body, named poses (7,) rad, grasp rotation).
    base_pos_m (3,), base_yaw_rad: where the robot stands. torso_joint, torso_actuator,
    torso_position_m: the lift and its height. finger_joints, finger_actuators: the gripper's
    two slides; open_m, closed_m: each finger's travel; max_force_n: the grip force limit.
    head_camera, pan_joint, tilt_joint: the head. noise: the robot's noise parameters.
    """

    arm: RobotDescription
    base_pos_m: tuple[float, float, float]
    base_yaw_rad: float
    torso_joint: str
    torso_actuator: str
    torso_position_m: float
    finger_joints: tuple[str, str]
    finger_actuators: tuple[str, str]
    open_m: float
    closed_m: float
    max_force_n: float
    head_camera: str
    pan_joint: str
    tilt_joint: str
    noise: dict[str, Any]


def _field(doc: dict[str, Any], path: str) -> Any:
    value: Any = doc
    for key in path.split("."):
        if not isinstance(value, dict) or key not in value:
            raise SceneError(f"{FETCH_YAML.name}: {path}: missing")
        value = value[key]
    return value


def load_fetch(path: Path = FETCH_YAML) -> FetchDescription:
    """The Fetch's description from its robot.yaml (SceneError naming a missing field)."""
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    arm = _field(doc, "arm")
    actuators = _field(doc, "arm.actuators")
    gripper = _field(doc, "gripper")
    description = RobotDescription(
        name=str(_field(doc, "name")),
        arm_joints=tuple(_field(doc, "arm.joints")),
        arm_actuators=tuple(a["name"] for a in actuators),
        servos=tuple(
            JointServo(float(a["kp"]), float(a["kv"]), float(a["max_torque_nm"]))
            for a in actuators
        ),
        arm_bodies=tuple(_field(doc, "arm.bodies")),
        collision_geoms=tuple(_field(doc, "arm.collision_geoms")),
        hand_site=str(arm["hand_site"]),
        head_camera=str(_field(doc, "head.camera")),
        wrist_body=str(arm["wrist_body"]),
        park_q=np.array(_field(doc, "arm.park_q_rad"), float),
        ready_q=np.array(_field(doc, "arm.ready_q_rad"), float),
        lift_q=np.array(_field(doc, "arm.lift_q_rad"), float),
        grasp_rotation=np.array(_field(doc, "arm.grasp_rotation"), float),
    )
    base = _field(doc, "base")
    pos = [float(v) for v in base["pos_m"]]
    return FetchDescription(
        arm=description,
        base_pos_m=(pos[0], pos[1], pos[2]),
        base_yaw_rad=float(base["yaw_rad"]),
        torso_joint=str(_field(doc, "torso_lift.joint")),
        torso_actuator=str(_field(doc, "torso_lift.actuator")),
        torso_position_m=float(_field(doc, "torso_lift.position_m")),
        finger_joints=(str(gripper["joints"][0]), str(gripper["joints"][1])),
        finger_actuators=(str(gripper["actuators"][0]), str(gripper["actuators"][1])),
        open_m=float(gripper["open_m"]),
        closed_m=float(gripper["closed_m"]),
        max_force_n=float(gripper["max_force_n"]),
        head_camera=str(_field(doc, "head.camera")),
        pan_joint=str(_field(doc, "head.pan_joint")),
        tilt_joint=str(_field(doc, "head.tilt_joint")),
        noise=dict(_field(doc, "noise")),
    )


def _inner(xml: str, name: str) -> str:
    """The children of a vendored file's bare <mujoco> root (the files are fragments meant to
    be included; MuJoCo's include cannot read from an in-memory asset)."""
    text = xml.strip()
    if not (text.startswith("<mujoco>") and text.endswith("</mujoco>")):
        raise SceneError(f"{FETCH_DIR / 'mjcf' / name}: expected a bare <mujoco> root")
    return text[len("<mujoco>") : -len("</mujoco>")]


def vendored_spec() -> mujoco.MjSpec:
    """The vendored Fetch as gymnasium-robotics composes it (shared.xml's assets and defaults,
    robot.xml's bodies), unedited but for the unused block texture, as an MjSpec."""
    mjcf = FETCH_DIR / "mjcf"
    shared = _inner((mjcf / "shared.xml").read_text(encoding="utf-8"), "shared.xml")
    robot = _inner((mjcf / "robot.xml").read_text(encoding="utf-8"), "robot.xml")
    xml = (
        '<mujoco model="fetch"><compiler angle="radian"/>'
        f"{shared}<worldbody>{robot}</worldbody></mujoco>"
    )
    assets = {p.name: p.read_bytes() for p in sorted(mjcf.glob("*.stl"))}
    spec = mujoco.MjSpec.from_string(xml, assets=assets)
    spec.delete(_element(spec.texture(UNUSED_TEXTURE), UNUSED_TEXTURE))
    for texture in list(spec.textures):
        if texture.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(texture)  # the gym's green sky; atg's world has none
    return spec


def _element(element: Any, name: str) -> Any:
    if element is None:
        raise SceneError(f"the Fetch model has no {name!r}")
    return element


def _position_actuator(
    spec: mujoco.MjSpec, name: str, joint: str, kp: float, limit: float
) -> mujoco.MjsActuator:
    actuator = spec.add_actuator(
        name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT
    )
    actuator.set_to_position(kp=kp)
    actuator.inheritrange = 1.0
    actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    actuator.forcerange = [-limit, limit]
    return actuator


def fetch_spec(fetch: FetchDescription) -> mujoco.MjSpec:
    """The vendored Fetch edited for grasping (see the module's constants): no mocap weld and
    no base slides; position actuators on the arm, the torso lift, the head and the fingers;
    gravity compensation on the arm; the grasp site between the fingers."""
    spec = vendored_spec()
    for equality in list(spec.equalities):
        spec.delete(equality)  # the mocap weld on the gripper
    spec.delete(_element(spec.body(MOCAP_BODY), MOCAP_BODY))
    # the base link at the attach frame's origin (robot.xml puts it at a table-side spot)
    _element(spec.body(BASE_BODY), BASE_BODY).pos = [0.0, 0.0, 0.0]
    for name in BASE_SLIDES:
        spec.delete(_element(spec.joint(name), name))
    for name in fetch.arm.arm_joints:
        joint = _element(spec.joint(name), name)
        if joint.limited != mujoco.mjtLimited.mjLIMITED_TRUE:
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = list(ROLL_RANGE_RAD)
    for name, joint_name in zip(fetch.arm.arm_actuators, fetch.arm.arm_joints, strict=True):
        spec.add_actuator(name=name, target=joint_name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    for name in fetch.arm.arm_bodies:
        _element(spec.body(name), name).gravcomp = 1.0
    for name in fetch.finger_joints:
        joint = _element(spec.joint(name), name)
        joint.damping = [FINGER_DAMPING_N_S_M, 0.0, 0.0]
        joint.armature = FINGER_ARMATURE_KG
    for name, joint_name in zip(fetch.finger_actuators, fetch.finger_joints, strict=True):
        _position_actuator(spec, name, joint_name, FINGER_KP_N_M, fetch.max_force_n)
    _position_actuator(
        spec, fetch.torso_actuator, fetch.torso_joint, TORSO_KP_N_M, TORSO_MAX_FORCE_N
    )
    for name, joint_name in zip(HEAD_ACTUATORS, (fetch.pan_joint, fetch.tilt_joint), strict=True):
        _position_actuator(spec, name, joint_name, HEAD_KP_NM_RAD, HEAD_MAX_TORQUE_NM)
    gripper = _element(spec.body(fetch.arm.wrist_body), fetch.arm.wrist_body)
    gripper.add_site(name=GRASP_SITE, pos=list(GRASP_SITE_POS_M), group=HIDDEN_GROUP)
    return spec


def _replace_torso(world: mujoco.MjSpec) -> None:
    """Remove the torso robot (its body tree, head camera and arm actuators) from the world."""
    for actuator in list(world.actuators):
        world.delete(actuator)
    world.delete(_element(world.body("torso"), "torso"))


def _finger_contacts(world: mujoco.MjSpec, fetch: FetchDescription) -> None:
    """The finger pads keep the vendored friction (1, condim 4) with atg's stiff contacts."""
    for name in fetch.arm.collision_geoms:
        if "finger" not in name:
            continue
        geom = _element(world.geom(name), name)
        geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        geom.condim = 4
        geom.friction = [1.0, 0.05, 0.01]
        geom.solref = list(CONTACT_SOLREF)
        geom.solimp = list(CONTACT_SOLIMP)


def _add_socket_plug(world: mujoco.MjSpec) -> None:
    """A mocap box parked under the floor that a test can put into the stand's socket (an
    occupied socket); static, so it touches nothing while parked."""
    plug = world.worldbody.add_body(name=SOCKET_PLUG_BODY, mocap=True, pos=[0.0, 0.0, -1.0])
    geom = plug.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=list(SOCKET_PLUG_HALF_M), rgba=[0.2, 0.2, 0.2, 1.0]
    )
    geom.contype, geom.conaffinity = WORLD_CONTYPE, WORLD_CONAFFINITY
    geom.solref = list(CONTACT_SOLREF)
    geom.solimp = list(CONTACT_SOLIMP)


def fetch_world_spec(
    obj: ObjectSpec, fetch: FetchDescription, socket_plug: bool = False
) -> mujoco.MjSpec:
    """The contact world with obj and the Fetch at its base pose, as an MjSpec (with the socket
    plug when socket_plug: see _add_socket_plug)."""
    xml, assets = scene_xml(World.CONTACT, obj)
    world = mujoco.MjSpec.from_string(xml, assets=assets)
    _replace_torso(world)
    half = fetch.base_yaw_rad / 2.0
    frame = world.worldbody.add_frame(
        pos=list(fetch.base_pos_m), quat=[math.cos(half), 0.0, 0.0, math.sin(half)]
    )
    world.attach(fetch_spec(fetch), frame=frame, prefix="")
    for geom in world.geoms:  # the vendored robot collides only where the spec lists
        if geom.name.startswith("robot0:") and geom.name not in fetch.arm.collision_geoms:
            geom.contype = geom.conaffinity = 0
    world.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    world.option.impratio = IMPRATIO
    contact_spec(world, socket_of(obj), _contact_arm(fetch))
    if socket_plug:
        _add_socket_plug(world)
    _finger_contacts(world, fetch)
    world.add_sensor(
        name=WRIST_TORQUE_SENSOR,
        type=mujoco.mjtSensor.mjSENS_TORQUE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=WRIST_LOAD_CELL_SITE,
    )
    return world


def _contact_arm(fetch: FetchDescription) -> RobotDescription:
    """The arm as contact_spec edits it: no bodies lose their gravity compensation (the Fetch
    keeps it, as the real arm's controller does)."""
    a = fetch.arm
    return RobotDescription(
        name=a.name,
        arm_joints=a.arm_joints,
        arm_actuators=a.arm_actuators,
        servos=a.servos,
        arm_bodies=(),
        collision_geoms=a.collision_geoms,
        hand_site=a.hand_site,
        head_camera=a.head_camera,
        wrist_body=a.wrist_body,
        park_q=a.park_q.copy(),
        ready_q=a.ready_q.copy(),
        lift_q=a.lift_q.copy(),
        grasp_rotation=a.grasp_rotation.copy(),
    )


def fetch_world_model(
    obj: ObjectSpec, fetch: FetchDescription, socket_plug: bool = False
) -> mujoco.MjModel:
    """The compiled contact world with obj and the Fetch (SceneError with MuJoCo's message)."""
    try:
        with warnings.catch_warnings():
            # attach's empty prefix keeps the spec's names; atg never saves the model as XML
            warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
            return fetch_world_spec(obj, fetch, socket_plug).compile()
    except ValueError as exc:
        raise SceneError(f"cannot build the Fetch world with {obj.name!r}: {exc}") from exc
