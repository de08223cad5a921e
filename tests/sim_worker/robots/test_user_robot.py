"""A user's own robot: a robot.yaml and a small MJCF written in tmp_path, loaded and compiled;
then every refusal of the loader, each from a spec (or MJCF) broken on purpose, naming the file
and the field."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from sim_worker.errors import SimError
from sim_worker.robots import RobotSpecError, load_robot
from sim_worker.robots.compile_check import actuator_force_bound_n, check_robot
from tests.sim_worker.robots.user_robot import FINGER_FORCE_N, arm_mjcf, spec, write_robot

Spec = dict[str, Any]


def test_a_users_robot_loads_compiles_and_names_its_parts(tmp_path: Path) -> None:
    robot = load_robot(write_robot(tmp_path / "mine"))
    assert robot.name == "user-arm"
    assert robot.mjcf_path == tmp_path / "mine" / "arm.xml"
    model = check_robot(robot)
    assert robot.spec.arm_dof == 7
    for name in robot.spec.arm.joints:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
    grip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "grip_left")
    # kp 1000 N/m over 4 cm of travel, cut by the force range: 40 N.
    assert actuator_force_bound_n(model, grip) == pytest.approx(FINGER_FORCE_N)


def test_a_folder_holding_robot_yaml_loads_as_the_file(tmp_path: Path) -> None:
    write_robot(tmp_path / "mine")
    assert load_robot(tmp_path / "mine").name == "user-arm"


def test_the_spec_creates_the_arm_actuators_an_mjcf_lacks(tmp_path: Path) -> None:
    robot = spec()
    for a in robot["arm"]["actuators"]:
        a["create"] = True
    # The wrist roll turns without limits, as the Fetch's roll joints do.
    mjcf = arm_mjcf(arm_actuators=False).replace('"j7" axis="0 0 1" range="-2.9 2.9"', '"j7"')
    loaded = load_robot(write_robot(tmp_path, robot, mjcf))
    model = check_robot(loaded)
    a3 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "a3")
    j3 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "j3")
    assert model.actuator_trnid[a3, 0] == j3
    assert model.actuator_gainprm[a3, 0] == 200.0
    assert model.actuator_biasprm[a3, 2] == -10.0  # kv
    np.testing.assert_array_equal(model.actuator_forcerange[a3], [-50.0, 50.0])
    np.testing.assert_array_equal(model.actuator_ctrlrange[a3], model.jnt_range[j3])
    a7 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "a7")
    assert not model.jnt_limited[model.actuator_trnid[a7, 0]]
    assert not model.actuator_ctrllimited[a7]


def test_a_gripper_the_spec_creates_gets_the_force_limit(tmp_path: Path) -> None:
    robot = spec()
    robot["gripper"]["actuators"] = [
        {"name": "close_l", "create": True, "kp": 5000.0},
        {"name": "close_r", "create": True, "kp": 5000.0},
    ]
    model = check_robot(load_robot(write_robot(tmp_path, robot)))
    close = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "close_r")
    np.testing.assert_array_equal(model.actuator_forcerange[close], [-30.0, 30.0])
    assert actuator_force_bound_n(model, close) == pytest.approx(30.0)


def _set(path: str, value: Any) -> Callable[[Spec], None]:
    """A breakage: set the value at a dotted path (list items by index)."""

    def apply(robot: Spec) -> None:
        *parents, last = path.split(".")
        node: Any = robot
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        if last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value

    return apply


def _delete(path: str) -> Callable[[Spec], None]:
    def apply(robot: Spec) -> None:
        *parents, last = path.split(".")
        node: Any = robot
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        del node[last]

    return apply


def _drop_last(path: str) -> Callable[[Spec], None]:
    def apply(robot: Spec) -> None:
        node: Any = robot
        for part in path.split("."):
            node = node[part]
        node.pop()

    return apply


def _swap_first_actuators(robot: Spec) -> None:
    acts = robot["arm"]["actuators"]
    acts[0], acts[1] = acts[1], acts[0]


# (id, breakage, MJCF text or None, field path, a fragment of the message)
BROKEN: list[tuple[str, Callable[[Spec], None], str | None, str, str]] = [
    ("unknown top-level key", _set("colour", "red"), None, "colour", "unknown key; known: name"),
    (
        "unknown nested key",
        _set("arm.actuators.2.kpp", 5.0),
        None,
        "arm.actuators[2].kpp",
        "unknown key; known: name, kp, kv, max_torque_nm, create",
    ),
    ("missing key", _delete("head"), None, "head", "missing required key"),
    ("missing nested key", _delete("arm.hand_site"), None, "arm.hand_site", "missing required key"),
    ("negative gain", _set("arm.actuators.2.kp", -1.0), None, "arm.actuators[2].kp", "got -1.0"),
    ("text for a number", _set("arm.park_q_rad.0", "zero"), None, "arm.park_q_rad[0]", "number"),
    ("six actuators", _drop_last("arm.actuators"), None, "arm.actuators", "has 6 entries"),
    ("six-vector pose", _drop_last("arm.ready_q_rad"), None, "arm.ready_q_rad", "has 6 entries"),
    ("repeated joint", _set("arm.joints.6", "j1"), None, "arm.joints", "repeated: j1"),
    ("bad name", _set("name", "My Arm"), None, "name", "pattern"),
    ("no such joint", _set("arm.joints.3", "j4x"), None, "arm.joints[3]", "no joint 'j4x'"),
    (
        "no such actuator",
        _set("arm.actuators.1.name", "nope"),
        None,
        "arm.actuators[1].name",
        "no actuator 'nope'",
    ),
    ("no such site", _set("arm.hand_site", "palm_centre"), None, "arm.hand_site", "no site"),
    ("no such body", _set("arm.wrist_body", "wristy"), None, "arm.wrist_body", "no body"),
    ("no such geom", _set("arm.collision_geoms.1", "x"), None, "arm.collision_geoms[1]", "geom"),
    ("no such camera", _set("head.camera", "nose"), None, "head.camera", "no camera 'nose'"),
    (
        "no such finger",
        _set("gripper.joints.1", "finger_z"),
        None,
        "gripper.joints[1]",
        "no joint",
    ),
    (
        "no such sensor site",
        _set("sensors.wrist_force.site", "ft"),
        None,
        "sensors.wrist_force.site",
        "no site 'ft'",
    ),
    ("no such MJCF file", _set("mjcf", "missing.xml"), None, "mjcf", "no such file"),
    ("MJCF does not parse", lambda r: None, "<mujoco><worldbody>", "mjcf", "does not parse"),
    (
        "MJCF does not compile",
        lambda r: None,
        arm_mjcf().replace('joint="j7" kp', 'joint="j9" kp'),
        "mjcf",
        "does not compile: MuJoCo says:",
    ),
    (
        "actuators out of order",
        _swap_first_actuators,
        None,
        "arm.actuators[0].name",
        "drives joint 'j2', not 'j1'",
    ),
    (
        "pose outside its joint's range",
        _set("arm.park_q_rad.3", 0.2),
        None,
        "arm.park_q_rad[3]",
        "outside the range of joint 'j4'",
    ),
    (
        "open beyond travel",
        _set("gripper.open_m", 0.05),
        None,
        "gripper.open_m",
        "outside the range",
    ),
    (
        "gripper asks more force than its actuators give",
        _set("gripper.max_force_n", 50.0),
        None,
        "gripper.actuators[0]",
        "at most 40 N",
    ),
    (
        "gripper whose force range is too small",
        lambda r: None,
        arm_mjcf(finger_force_n=10.0),
        "gripper.actuators[0]",
        "refused at load",
    ),
    (
        "create an actuator the MJCF has",
        _set("arm.actuators.0.create", True),
        None,
        "arm.actuators[0]",
        "already has actuator 'a1'",
    ),
    ("attached robot without base", _delete("base"), None, "base", "needs its base pose"),
    (
        "finger sensors without a gripper",
        _set("gripper", None),
        None,
        "sensors.finger_positions",
        "needs a gripper",
    ),
    (
        "kinematic head without pivot",
        _delete("head.pivot_m"),
        None,
        "head.pivot_m",
        "needs its pivot_m",
    ),
    ("zoom below 1", _set("head.zoom_range", [0.5, 2.0]), None, "head.zoom_range", "below 1.0"),
    (
        "not a rotation",
        _set("arm.grasp_rotation.0", [2.0, 0.0, 0.0]),
        None,
        "arm.grasp_rotation",
        "orthonormal",
    ),
    (
        "unknown depth model",
        _set("noise.depth.model", "kinect"),
        None,
        "noise.depth.model",
        "axial-quadratic",
    ),
]


@pytest.mark.parametrize(
    ("breakage", "mjcf", "field", "fragment"),
    [pytest.param(b, m, f, x, id=i) for i, b, m, f, x in BROKEN],
)
def test_a_broken_spec_is_refused_naming_the_file_and_the_field(
    tmp_path: Path,
    breakage: Callable[[Spec], None],
    mjcf: str | None,
    field: str,
    fragment: str,
) -> None:
    robot = spec()
    breakage(robot)
    path = write_robot(tmp_path / "mine", robot, mjcf)
    with pytest.raises(RobotSpecError) as caught:
        load_robot(path)
    error = caught.value
    assert isinstance(error, SimError)
    assert (error.file, error.field) == (str(path), field), str(error)
    assert fragment in error.message
    assert str(error).startswith(f"{path}: {field}: ")


def test_the_spec_checks_alone_stop_before_the_mjcf(tmp_path: Path) -> None:
    # compile=False reads and validates the spec only: a missing joint passes, a bad key not.
    robot = spec()
    robot["arm"]["joints"][3] = "j4x"
    assert load_robot(write_robot(tmp_path / "a", robot), compile=False).name == "user-arm"
    robot["arm"]["extra"] = 1
    with pytest.raises(RobotSpecError, match=r"arm\.extra: unknown key"):
        load_robot(write_robot(tmp_path / "b", robot), compile=False)


def test_yaml_aliases_are_refused_like_in_object_specs(tmp_path: Path) -> None:
    path = write_robot(tmp_path / "mine")
    text = path.read_text().replace("name: user-arm", "name: &n user-arm\nalias: *n", 1)
    path.write_text(text)
    with pytest.raises(RobotSpecError, match="aliases"):
        load_robot(path)


def test_a_name_that_is_neither_a_file_nor_a_library_robot_lists_the_library() -> None:
    with pytest.raises(RobotSpecError, match=r"not a library robot; library: .*torso"):
        load_robot("no-such-robot")
