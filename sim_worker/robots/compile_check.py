"""The robot spec against its MJCF: parse it, add the actuators the spec creates, compile it, and
check every part the spec names (joints, actuators, sites, bodies, geoms, the camera), that the
named poses lie inside their joints' ranges, and that the gripper can push with its force limit.

Each refusal is a RobotSpecError naming the robot.yaml and the field; MuJoCo's own message is
quoted when the file does not parse or compile.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from planner.objects.spec_errors import excerpt
from sim_worker.robots.errors import RobotSpecError
from sim_worker.robots.load import LoadedRobot
from sim_worker.robots.spec import AddedActuator, RobotSpec, SceneMode

#: How many of the MJCF's names an error lists when a named part is missing.
MAX_LISTED_NAMES = 12

_JOINT = mujoco.mjtObj.mjOBJ_JOINT
_ACTUATOR = mujoco.mjtObj.mjOBJ_ACTUATOR
_SLIDE_OR_HINGE = (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE)


def _fail(robot: LoadedRobot, field: str, message: str) -> RobotSpecError:
    return RobotSpecError(robot.file, field, message)


def _mujoco_says(exc: Exception) -> str:
    return "MuJoCo says: " + excerpt(" ".join(str(exc).split()), 400)


def parse_mjcf(robot: LoadedRobot) -> mujoco.MjSpec:
    """The robot's MJCF as an MjSpec, as written (no additions)."""
    assets = None
    if robot.spec.scene == SceneMode.SELF:
        # atg's own scene file draws its textures from seeds at load (sim_worker/sim/textures).
        from sim_worker.sim.textures import texture_assets

        assets = dict(texture_assets())
    try:
        return mujoco.MjSpec.from_file(str(robot.mjcf_path), assets=assets)
    except ValueError as exc:
        message = f"{robot.mjcf_path.name} does not parse: {_mujoco_says(exc)}"
        raise _fail(robot, "mjcf", message) from None


def _has_range(joint: mujoco.MjsJoint) -> bool:
    """Whether the joint will compile limited (explicitly, or by autolimits from its range)."""
    if joint.limited == mujoco.mjtLimited.mjLIMITED_AUTO:
        return bool(joint.range[0] < joint.range[1])
    return joint.limited == mujoco.mjtLimited.mjLIMITED_TRUE


def _add_position(
    mjspec: mujoco.MjSpec, name: str, joint: str, kp: float, kv: float, force_n: float | None
) -> None:
    actuator = mjspec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    actuator.set_to_position(kp=kp, kv=kv)
    if _has_range(mjspec.joint(joint)):
        actuator.inheritrange = 1.0  # ctrlrange = the joint's range; a roll joint has none
    if force_n is not None:
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-force_n, force_n]


class _Created(NamedTuple):
    """An actuator the spec creates: the field that asks for it, its name and joint, its gains
    and force limit (None: unlimited)."""

    field: str
    name: str
    joint: str
    kp: float
    kv: float
    force_n: float | None


def _created(spec: RobotSpec) -> Iterator[_Created]:
    for i, (joint, servo) in enumerate(zip(spec.arm.joints, spec.arm.actuators, strict=True)):
        if servo.create:
            yield _Created(
                f"arm.actuators[{i}]", servo.name, joint, servo.kp, servo.kv, servo.max_torque_nm
            )
    added: list[tuple[str, str, AddedActuator, float | None]] = []
    if spec.torso_lift is not None:
        lift = spec.torso_lift
        added.append(("torso_lift.actuator", lift.joint, lift.actuator, lift.actuator.max_force_n))
    if spec.gripper is not None:
        g = spec.gripper
        for i, (joint, a) in enumerate(zip(g.joints, g.actuators, strict=False)):
            added.append((f"gripper.actuators[{i}]", joint, a, a.max_force_n or g.max_force_n))
    for field, joint, a, force_n in added:
        if a.create and a.kp is not None:  # the spec requires kp with create
            yield _Created(field, a.name, joint, a.kp, a.kv, force_n)


def robot_mjspec(robot: LoadedRobot) -> mujoco.MjSpec:
    """The robot's MJCF as an MjSpec with the actuators its spec creates added (each a position
    actuator on its joint, control range the joint's, force limit as the spec says)."""
    mjspec = parse_mjcf(robot)
    for c in _created(robot.spec):
        if mjspec.actuator(c.name) is not None:
            raise _fail(
                robot, c.field, f"create: true, but the MJCF already has actuator {c.name!r}"
            )
        if mjspec.joint(c.joint) is None:
            raise _fail(
                robot, c.field, f"creates an actuator on joint {c.joint!r}, which the MJCF lacks"
            )
        _add_position(mjspec, c.name, c.joint, c.kp, c.kv, c.force_n)
    return mjspec


def compile_mjspec(robot: LoadedRobot, mjspec: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return mjspec.compile()
    except ValueError as exc:
        message = f"{robot.mjcf_path.name} does not compile: {_mujoco_says(exc)}"
        raise _fail(robot, "mjcf", message) from None


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) or f"#{i}" for i in range(count)]


# kind -> (MuJoCo's object type, the model's count of them, the plural in messages)
_KINDS: dict[str, tuple[mujoco.mjtObj, str, str]] = {
    "joint": (mujoco.mjtObj.mjOBJ_JOINT, "njnt", "joints"),
    "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu", "actuators"),
    "site": (mujoco.mjtObj.mjOBJ_SITE, "nsite", "sites"),
    "body": (mujoco.mjtObj.mjOBJ_BODY, "nbody", "bodies"),
    "geom": (mujoco.mjtObj.mjOBJ_GEOM, "ngeom", "geoms"),
    "camera": (mujoco.mjtObj.mjOBJ_CAMERA, "ncam", "cameras"),
}


def _named_parts(spec: RobotSpec) -> Iterator[tuple[str, str, str]]:
    """(field, kind, name) of every MJCF element the spec names."""
    arm = spec.arm
    yield from ((f"arm.joints[{i}]", "joint", n) for i, n in enumerate(arm.joints))
    yield from (
        (f"arm.actuators[{i}].name", "actuator", a.name) for i, a in enumerate(arm.actuators)
    )
    yield "arm.hand_site", "site", arm.hand_site
    yield "arm.wrist_body", "body", arm.wrist_body
    yield from ((f"arm.bodies[{i}]", "body", n) for i, n in enumerate(arm.bodies))
    yield from ((f"arm.collision_geoms[{i}]", "geom", n) for i, n in enumerate(arm.collision_geoms))
    if spec.torso_lift is not None:
        yield "torso_lift.joint", "joint", spec.torso_lift.joint
        yield "torso_lift.actuator.name", "actuator", spec.torso_lift.actuator.name
    if spec.gripper is not None:
        g = spec.gripper
        yield from ((f"gripper.joints[{i}]", "joint", n) for i, n in enumerate(g.joints))
        yield from (
            (f"gripper.actuators[{i}].name", "actuator", a.name) for i, a in enumerate(g.actuators)
        )
    yield "head.camera", "camera", spec.head.camera
    for field in ("pan_joint", "tilt_joint"):
        name = getattr(spec.head, field)
        if name is not None:
            yield f"head.{field}", "joint", name
    if spec.sensors.wrist_force.site is not None:
        yield "sensors.wrist_force.site", "site", spec.sensors.wrist_force.site


def check_names(robot: LoadedRobot, model: mujoco.MjModel) -> None:
    """RobotSpecError at the first part the spec names that the compiled model lacks."""
    for field, kind, name in _named_parts(robot.spec):
        obj, count, plural = _KINDS[kind]
        if mujoco.mj_name2id(model, obj, name) < 0:
            known = _names(model, obj, getattr(model, count))
            listed = ", ".join(known[:MAX_LISTED_NAMES]) or "(none)"
            if len(known) > MAX_LISTED_NAMES:
                listed += " ..."
            mjcf = robot.mjcf_path.name
            raise _fail(robot, field, f"{mjcf} has no {kind} {name!r}; its {plural}: {listed}")


def _joint(model: mujoco.MjModel, name: str) -> int:
    return int(mujoco.mj_name2id(model, _JOINT, name))


def _check_joint_types(robot: LoadedRobot, model: mujoco.MjModel) -> None:
    spec = robot.spec
    wanted: list[tuple[str, str, Sequence[mujoco.mjtJoint], str]] = [
        (f"arm.joints[{i}]", n, _SLIDE_OR_HINGE, "a hinge or slide")
        for i, n in enumerate(spec.arm.joints)
    ]
    if spec.torso_lift is not None:
        wanted.append(
            ("torso_lift.joint", spec.torso_lift.joint, (mujoco.mjtJoint.mjJNT_SLIDE,), "a slide")
        )
    if spec.gripper is not None:
        wanted += [
            (f"gripper.joints[{i}]", n, _SLIDE_OR_HINGE, "a hinge or slide")
            for i, n in enumerate(spec.gripper.joints)
        ]
    for field in ("pan_joint", "tilt_joint"):
        name = getattr(spec.head, field)
        if name is not None:
            wanted.append((f"head.{field}", name, (mujoco.mjtJoint.mjJNT_HINGE,), "a hinge"))
    for field, name, types, what in wanted:
        kind = mujoco.mjtJoint(int(model.jnt_type[_joint(model, name)]))
        if kind not in types:
            raise _fail(
                robot,
                field,
                f"joint {name!r} is {kind.name.removeprefix('mjJNT_').lower()}; it must be {what}",
            )


def _check_transmissions(robot: LoadedRobot, model: mujoco.MjModel) -> None:
    """Each arm actuator drives its own joint; the lift's drives the lift joint; a gripper
    actuator on a joint drives a finger joint."""
    spec = robot.spec
    pairs: list[tuple[str, str, tuple[str, ...]]] = [
        (f"arm.actuators[{i}].name", a.name, (joint,))
        for i, (joint, a) in enumerate(zip(spec.arm.joints, spec.arm.actuators, strict=True))
    ]
    if spec.torso_lift is not None:
        pairs.append(
            ("torso_lift.actuator.name", spec.torso_lift.actuator.name, (spec.torso_lift.joint,))
        )
    if spec.gripper is not None:
        fingers = tuple(spec.gripper.joints)
        pairs += [
            (f"gripper.actuators[{i}].name", a.name, fingers)
            for i, a in enumerate(spec.gripper.actuators)
        ]
    for field, name, joints in pairs:
        a = int(mujoco.mj_name2id(model, _ACTUATOR, name))
        if int(model.actuator_trntype[a]) != mujoco.mjtTrn.mjTRN_JOINT:
            if field.startswith("gripper"):
                continue  # a tendon-coupled gripper: its force bound is still checked
            raise _fail(
                robot, field, f"actuator {name!r} must drive a joint ({' or '.join(joints)})"
            )
        driven = mujoco.mj_id2name(model, _JOINT, int(model.actuator_trnid[a, 0]))
        if driven not in joints:
            raise _fail(
                robot,
                field,
                f"actuator {name!r} drives joint {driven!r}, not {' or '.join(map(repr, joints))}",
            )


def _in_range(
    robot: LoadedRobot, model: mujoco.MjModel, field: str, joint: str, value: float
) -> None:
    j = _joint(model, joint)
    if not model.jnt_limited[j]:
        return
    low, high = (float(v) for v in model.jnt_range[j])
    if not low <= value <= high:
        raise _fail(
            robot,
            field,
            f"{value} is outside the range of joint {joint!r}: [{low:.6g}, {high:.6g}]",
        )


def _check_ranges(robot: LoadedRobot, model: mujoco.MjModel) -> None:
    spec = robot.spec
    for pose in ("park_q_rad", "ready_q_rad", "lift_q_rad"):
        for i, (joint, q) in enumerate(zip(spec.arm.joints, getattr(spec.arm, pose), strict=True)):
            _in_range(robot, model, f"arm.{pose}[{i}]", joint, q)
    if spec.torso_lift is not None:
        _in_range(
            robot, model, "torso_lift.position_m", spec.torso_lift.joint, spec.torso_lift.position_m
        )
    if spec.gripper is not None:
        for field in ("open_m", "closed_m"):
            for joint in spec.gripper.joints:
                _in_range(robot, model, f"gripper.{field}", joint, getattr(spec.gripper, field))
    for field, joint_field in (("pan_range_rad", "pan_joint"), ("tilt_range_rad", "tilt_joint")):
        joint = getattr(spec.head, joint_field)
        if joint is not None:
            for k, value in enumerate(getattr(spec.head, field)):
                _in_range(robot, model, f"head.{field}[{k}]", joint, value)


def _times(coefficient: float, value: float) -> float:
    """coefficient · value, where a zero coefficient ignores an unbounded value."""
    return 0.0 if coefficient == 0.0 else coefficient * value


def actuator_force_bound_n(model: mujoco.MjModel, actuator: int) -> float:
    """The largest force (N, or N·m for a hinge) actuator `actuator` can apply to its joint at
    rest: its gain and bias over the corners of its control range and its joint's range, cut by
    its force range, times its gear. math.inf when nothing bounds it."""
    a = actuator
    gear = abs(float(model.actuator_gear[a, 0]))
    ctrl = model.actuator_ctrlrange[a] if model.actuator_ctrllimited[a] else (-math.inf, math.inf)
    lengths: Sequence[float] = (0.0,)
    if int(model.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT:
        j = int(model.actuator_trnid[a, 0])
        lengths = (
            tuple(gear * model.jnt_range[j]) if model.jnt_limited[j] else (-math.inf, math.inf)
        )
    gain, bias = model.actuator_gainprm[a], model.actuator_biasprm[a]
    affine_gain = int(model.actuator_gaintype[a]) == mujoco.mjtGain.mjGAIN_AFFINE
    affine_bias = int(model.actuator_biastype[a]) == mujoco.mjtBias.mjBIAS_AFFINE
    best = 0.0
    for u in ctrl:
        for length in lengths:
            g = float(gain[0]) + (_times(float(gain[1]), length) if affine_gain else 0.0)
            b = float(bias[0]) + _times(float(bias[1]), length) if affine_bias else 0.0
            force = abs(_times(g, float(u)) + b)
            best = max(best, math.inf if math.isnan(force) else force)
    if model.actuator_forcelimited[a]:
        best = min(best, float(np.max(np.abs(model.actuator_forcerange[a]))))
    return best * gear


def _check_gripper_force(robot: LoadedRobot, model: mujoco.MjModel) -> None:
    gripper = robot.spec.gripper
    if gripper is None:
        return
    for i, a in enumerate(gripper.actuators):
        bound = actuator_force_bound_n(model, int(mujoco.mj_name2id(model, _ACTUATOR, a.name)))
        if bound < gripper.max_force_n:
            raise _fail(
                robot,
                f"gripper.actuators[{i}]",
                f"actuator {a.name!r} can push with at most {bound:.4g} N (its gains, control "
                f"range, force range and gear), below gripper.max_force_n {gripper.max_force_n} "
                "N: refused at load",
            )


def check_robot(robot: LoadedRobot) -> mujoco.MjModel:
    """Compile the robot's MJCF (with the spec's actuator additions) and check the spec against
    it; returns the compiled model. Raises RobotSpecError naming the file and the field."""
    model = compile_mjspec(robot, robot_mjspec(robot))
    check_names(robot, model)
    _check_joint_types(robot, model)
    _check_transmissions(robot, model)
    _check_ranges(robot, model)
    _check_gripper_force(robot, model)
    return model
