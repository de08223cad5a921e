"""The Fetch in atg's contact world: the vendored gymnasium-robotics model, edited for grasping
with mujoco.MjSpec at load, attached to the tool-stand world in place of the torso.

The vendored files (sim_worker/robots/library/fetch/mjcf/, PROVENANCE.md there) are never
edited; the robot spec's loader composes them (fetch.xml) and adds the actuators robot.yaml
creates (sim_worker/robots/compile_check.robot_mjspec); every other change is made here, from the
spec's values and the constants below. The world is the torso scene's contact world
(assembly.scene_xml and contact_world.contact_spec: floor, table, stand with its socket, the
object spliced in from its spec) with the torso's bodies and actuators removed and the Fetch
attached at the spec's base pose. World frame: X forward, Y left, Z up, metres.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco

from planner.objects import ObjectSpec
from sim_worker.errors import SceneError
from sim_worker.robots.compile_check import robot_mjspec
from sim_worker.robots.library import LoadedRobot, load_robot
from sim_worker.sim.assembly import scene_xml, socket_of
from sim_worker.sim.contact_world import (
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    ROBOT_CONAFFINITY,
    ROBOT_CONTYPE,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    WRIST_LOAD_CELL_SITE,
    contact_spec,
)
from sim_worker.sim.robot_body import RobotDescription
from sim_worker.sim.worlds import World

FETCH_ROBOT = "fetch"

# What atg changes in the vendored model (mjcf/PROVENANCE.md lists the same).
MOCAP_BODY = "robot0:mocap"
BASE_BODY = "robot0:base_link"
BASE_SLIDES = ("robot0:slide0", "robot0:slide1", "robot0:slide2")
TORSO_BODY = "torso"  # the torso robot's body tree in tool_stand.xml
# Fingers that can close on a handle: the shipped damping and armature make them far too slow
# (decision 0042).
FINGER_DAMPING_N_S_M = 20.0
FINGER_ARMATURE_KG = 1.0
# The pads keep the vendored material: friction 1 with torsional and rolling terms, condim 4.
FINGER_FRICTION = (1.0, 0.05, 0.01)
FINGER_CONDIM = 4
# An elliptic friction cone with impratio 10: with the default pyramidal cone a 3 s hold let
# the tool slip 7.5 mm, with this at most 0.2 mm (NOTES.md).
IMPRATIO = 10.0
# The continuous roll joints get a range so that IK's limits have one; a full turn either way
# is more than any grasp here uses.
ROLL_RANGE_RAD = (-math.pi, math.pi)
# The head's servos (its joints have none in the spec's format): stiff, they hold a pose.
HEAD_ACTUATORS = ("head_pan", "head_tilt")
HEAD_KP_NM_RAD = 500.0
HEAD_MAX_TORQUE_NM = 50.0
# The wrist's force-torque sensor: contact_world's force sensor at the wrist body's origin
# (the gripper link, beyond the wrist roll joint) and a torque sensor at the same site.
WRIST_TORQUE_SENSOR = "wrist_torque"
# The grasp site: the vendored robot0:grip (2 cm ahead of the gripper link's origin) moved to
# the finger pads' centre, the link's origin (the palm's face is 5.4 cm behind it).
GRASP_SITE_POS_M = (0.0, 0.0, 0.0)
# Tests' occupied socket: a 2 x 2 x 1 cm box (half-sizes) that sits on the post's top.
SOCKET_PLUG_BODY = "socket_plug"
SOCKET_PLUG_HALF_M = (0.01, 0.01, 0.005)


@dataclass(frozen=True, slots=True, eq=False)
class FetchDescription:
    """The Fetch's robot spec as the contact world uses it (robot.yaml, validated).

    robot: the loaded spec. arm: the RobotDescription of the 7-DOF arm (joints shoulder to
    wrist, actuators, servos, bodies, collision geoms, grasp site, wrist body, named poses (7,)
    rad, grasp rotation). base_pos_m (3,), base_yaw_rad: where the robot stands. torso_joint,
    torso_actuator, torso_position_m: the lift and its height. finger_joints,
    finger_actuators: the gripper's two slides; open_m, closed_m: each finger's travel;
    max_force_n: the grip force limit. head_camera, pan_joint, tilt_joint: the head.
    """

    robot: LoadedRobot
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


def fetch_description(robot: LoadedRobot) -> FetchDescription:
    """The description of a loaded Fetch-like spec: an attached robot with a torso lift, a
    two-finger gripper and a jointed head (SceneError naming what it lacks)."""
    spec = robot.spec
    lift, gripper, head, base = spec.torso_lift, spec.gripper, spec.head, spec.base
    if lift is None or gripper is None or base is None or len(gripper.joints) != 2:
        raise SceneError(
            f"{robot.file}: the Fetch world needs a base, a torso_lift and a two-finger gripper"
        )
    if head.pan_joint is None or head.tilt_joint is None:
        raise SceneError(f"{robot.file}: head: the Fetch world needs pan and tilt joints")
    pos = base.pos_m
    return FetchDescription(
        robot=robot,
        arm=RobotDescription.from_robot(robot),
        base_pos_m=(pos[0], pos[1], pos[2]),
        base_yaw_rad=base.yaw_rad,
        torso_joint=lift.joint,
        torso_actuator=lift.actuator.name,
        torso_position_m=lift.position_m,
        finger_joints=(gripper.joints[0], gripper.joints[1]),
        finger_actuators=(gripper.actuators[0].name, gripper.actuators[1].name),
        open_m=gripper.open_m,
        closed_m=gripper.closed_m,
        max_force_n=gripper.max_force_n,
        head_camera=head.camera,
        pan_joint=head.pan_joint,
        tilt_joint=head.tilt_joint,
    )


def load_fetch(name_or_file: str | Path = FETCH_ROBOT) -> FetchDescription:
    """The library's Fetch (or a robot.yaml of the same shape), validated and compile-checked
    by the robot spec loader."""
    return fetch_description(load_robot(name_or_file))


def _element(element: Any, name: str) -> Any:
    if element is None:
        raise SceneError(f"the Fetch model has no {name!r}")
    return element


def _position_actuator(spec: mujoco.MjSpec, name: str, joint: str, kp: float, limit: float) -> None:
    actuator = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    actuator.set_to_position(kp=kp)
    actuator.inheritrange = 1.0
    actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    actuator.forcerange = [-limit, limit]


def fetch_spec(fetch: FetchDescription) -> mujoco.MjSpec:
    """The Fetch edited for grasping (see the module's constants): the spec's actuators added
    by its loader; no mocap weld, no base slides, the base at the origin; ranges on the roll
    joints; head servos; gravity compensation on the arm; the fingers' damping and armature;
    the grasp site at the pads' centre; no skybox."""
    spec = robot_mjspec(fetch.robot)
    for equality in list(spec.equalities):
        spec.delete(equality)  # the mocap weld on the gripper
    spec.delete(_element(spec.body(MOCAP_BODY), MOCAP_BODY))
    for name in BASE_SLIDES:
        spec.delete(_element(spec.joint(name), name))
    _element(spec.body(BASE_BODY), BASE_BODY).pos = [0.0, 0.0, 0.0]
    for texture in list(spec.textures):
        if texture.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
            spec.delete(texture)  # the gym's green sky; atg's world has none
    for name in fetch.arm.arm_joints:
        joint = _element(spec.joint(name), name)
        if joint.limited != mujoco.mjtLimited.mjLIMITED_TRUE:
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.range = list(ROLL_RANGE_RAD)
    for name in fetch.arm.arm_bodies:
        _element(spec.body(name), name).gravcomp = 1.0
    for name in fetch.finger_joints:
        joint = _element(spec.joint(name), name)
        joint.damping = [FINGER_DAMPING_N_S_M, 0.0, 0.0]
        joint.armature = FINGER_ARMATURE_KG
    for name, joint_name in zip(HEAD_ACTUATORS, (fetch.pan_joint, fetch.tilt_joint), strict=True):
        _position_actuator(spec, name, joint_name, HEAD_KP_NM_RAD, HEAD_MAX_TORQUE_NM)
    grasp = _element(spec.site(fetch.arm.hand_site), fetch.arm.hand_site)
    grasp.pos = list(GRASP_SITE_POS_M)
    return spec


def _finger_contacts(world: mujoco.MjSpec, fetch: FetchDescription) -> None:
    """The finger pads keep the vendored friction with atg's stiff contacts."""
    finger_bodies = {_element(world.joint(n), n).parent.name for n in fetch.finger_joints}
    for name in fetch.arm.collision_geoms:
        geom = _element(world.geom(name), name)
        if geom.parent.name not in finger_bodies:
            continue
        geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
        geom.condim = FINGER_CONDIM
        geom.friction = list(FINGER_FRICTION)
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


def _contact_arm(fetch: FetchDescription) -> RobotDescription:
    """The arm as contact_spec edits it: no body loses its gravity compensation (the Fetch keeps
    it, as the real arm's controller does)."""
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


# What MuJoCo warns of when attach keeps the child's names: harmless here (atg never saves the
# model as XML, and the child's meshes were read from disk by its loader).
ATTACH_NOTICES = (
    "Attaching a spec with an empty prefix",
    "Attaching a child without asset dict",
)


@contextmanager
def _attach_notices_quiet() -> Iterator[None]:
    """Within the block MuJoCo's ATTACH_NOTICES are dropped: its default warning handler would
    print them and append them to a MUJOCO_LOG.TXT in the working directory, and the bindings
    raise them as Python warnings too (at attach and again at compile). Any other MuJoCo
    warning is re-issued."""
    heard: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(heard.append)
    try:
        with warnings.catch_warnings():
            for notice in ATTACH_NOTICES:
                warnings.filterwarnings("ignore", message=notice)
            yield
    finally:
        mujoco.set_mju_user_warning(previous)
        for message in heard:
            if not message.startswith(ATTACH_NOTICES):
                warnings.warn(f"MuJoCo: {message}", stacklevel=3)


def fetch_world_spec(
    obj: ObjectSpec, fetch: FetchDescription, socket_plug: bool = False
) -> mujoco.MjSpec:
    """The contact world with obj and the Fetch at its base pose, as an MjSpec (with the socket
    plug when socket_plug: see _add_socket_plug)."""
    xml, assets = scene_xml(World.CONTACT, obj)
    world = mujoco.MjSpec.from_string(xml, assets=assets)
    for actuator in list(world.actuators):
        world.delete(actuator)  # the torso's arm servos
    world.delete(_element(world.body(TORSO_BODY), TORSO_BODY))
    half = fetch.base_yaw_rad / 2.0
    frame = world.worldbody.add_frame(
        pos=list(fetch.base_pos_m), quat=[math.cos(half), 0.0, 0.0, math.sin(half)]
    )
    with _attach_notices_quiet():
        world.attach(fetch_spec(fetch), frame=frame, prefix="")  # robot.yaml's names hold
    listed = set(fetch.arm.collision_geoms)
    for geom in world.geoms:  # the vendored robot collides only where the spec lists
        if geom.name.startswith("robot0:") and geom.name not in listed:
            geom.contype = geom.conaffinity = 0
    world.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    world.option.impratio = IMPRATIO
    contact_spec(world, socket_of(obj), _contact_arm(fetch))
    _finger_contacts(world, fetch)
    world.add_sensor(
        name=WRIST_TORQUE_SENSOR,
        type=mujoco.mjtSensor.mjSENS_TORQUE,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=WRIST_LOAD_CELL_SITE,
    )
    if socket_plug:
        _add_socket_plug(world)
    return world


def fetch_world_model(
    obj: ObjectSpec, fetch: FetchDescription, socket_plug: bool = False
) -> mujoco.MjModel:
    """The compiled contact world with obj and the Fetch (SceneError with MuJoCo's message)."""
    try:
        spec = fetch_world_spec(obj, fetch, socket_plug)
        with _attach_notices_quiet():
            return spec.compile()
    except ValueError as exc:
        raise SceneError(f"cannot build the Fetch world with {obj.name!r}: {exc}") from exc
