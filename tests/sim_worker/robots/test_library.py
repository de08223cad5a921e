"""The robot library: every robot's spec loads and its MJCF compiles with every named part; the
torso's spec gives exactly the values the code had before specs (bit for bit); its noise is the
realistic profile's; the Scene takes a robot it can build and refuses one it cannot yet."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from planner.noise_profile import IDEAL, REALISTIC, SOURCE_MAGNITUDES
from sim_worker.robots import (
    DEFAULT_ROBOT,
    RobotSpecError,
    RobotUnsupported,
    library_names,
    library_robot,
    load_robot,
    load_robot_file,
)
from sim_worker.robots.compile_check import check_robot
from sim_worker.robots.library import library_root
from sim_worker.robots.noise import ROBOT_MAGNITUDES, robot_noise_profile
from sim_worker.sim import head
from sim_worker.sim.assembly import load_model
from sim_worker.sim.robot_body import TORSO, TORSO_MJCF, RobotBody, scene_description
from sim_worker.sim.worlds import World
from tests.sim_worker.robots.user_robot import write_robot

TORSO_YAML = library_root() / "torso" / "robot.yaml"


@pytest.mark.parametrize("name", library_names())
def test_every_library_robot_loads_and_compiles_with_every_named_part(name: str) -> None:
    robot = load_robot(name)
    assert robot.name == name
    model = check_robot(robot)
    camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, robot.spec.head.camera)
    assert camera >= 0


def test_the_default_robot_is_the_torso_in_the_library() -> None:
    assert DEFAULT_ROBOT == "torso"
    assert "torso" in library_names()


def test_the_torso_from_its_spec_has_the_values_it_had_in_code() -> None:
    # The literals robot_body.py held before robot specs: any change here changes trials.
    joints = (
        "shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow",
        "wrist_yaw", "wrist_pitch", "wrist_roll",
    )  # fmt: skip
    assert TORSO.name == "torso"
    assert TORSO.arm_joints == joints
    assert TORSO.arm_actuators == joints
    assert [(s.kp, s.kv, s.max_torque_nm) for s in TORSO.servos] == [
        (2000.0, 80.0, 60.0), (2000.0, 80.0, 60.0), (1500.0, 50.0, 40.0), (1500.0, 50.0, 40.0),
        (300.0, 6.0, 10.0), (300.0, 6.0, 10.0), (300.0, 6.0, 10.0),
    ]  # fmt: skip
    assert TORSO.arm_bodies == ("shoulder", "forearm", "wrist", "hand", "thumb", "index", "middle")
    assert TORSO.collision_geoms == (
        "upper_arm", "forearm", "wrist_ball", "palm", "thumb", "index", "middle",
    )  # fmt: skip
    assert (TORSO.hand_site, TORSO.head_camera, TORSO.wrist_body) == ("grasp", "head", "wrist")
    for got, before in (
        (TORSO.park_q, np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0])),
        (TORSO.ready_q, np.array([0.501, 0.185, 0.115, 1.201, 0.107, 0.151, -0.174])),
        (TORSO.lift_q, np.array([-0.95, 0.0, 0.0, 2.2, 0.0, -1.2, 0.0])),
        (TORSO.grasp_rotation, np.eye(3)),
    ):
        assert got.dtype == before.dtype and got.tobytes() == before.tobytes()
        assert not got.flags.writeable


def test_the_heads_constants_come_from_the_torsos_spec_unchanged() -> None:
    assert head.HEAD_PIVOT_M.tobytes() == np.array([0.1, 0.0, 1.33]).tobytes()
    assert (head.PAN_RANGE_RAD, head.TILT_RANGE_RAD) == ((-0.6, 0.6), (-0.4, 0.4))
    assert head.ZOOM_RANGE == (1.0, 20.0)


def test_the_torsos_noise_is_the_realistic_profiles_and_ideal_stays_ideal() -> None:
    noise = library_robot("torso").spec.noise
    assert robot_noise_profile(REALISTIC, noise) == REALISTIC
    assert robot_noise_profile(IDEAL, noise) == IDEAL
    assert (
        math.radians(0.2) == noise.camera_rotation_sigma_rad == REALISTIC.camera_rotation_sigma_rad
    )


def test_another_robots_noise_replaces_only_the_robots_sources(tmp_path: Path) -> None:
    user = load_robot(write_robot(tmp_path / "mine"), compile=False).spec.noise
    realistic = robot_noise_profile(REALISTIC, user)
    assert realistic.depth_axial_a_m == 0.001 and realistic.wrist_force_sigma_n == 0.1
    assert realistic.camera_rotation_sigma_rad == math.radians(0.1)
    # The world's sources stay the profile's.
    for key in ("tool_position_jitter_m", "tool_yaw_jitter_rad", "lighting_gain_sigma"):
        assert getattr(realistic, key) == getattr(REALISTIC, key)
    ideal = robot_noise_profile(IDEAL, user)
    assert ideal.is_ideal()
    assert ideal.depth_axial_b_per_m == 0.002  # the model's shape, kept for an override
    assert set(ROBOT_MAGNITUDES) <= set(SOURCE_MAGNITUDES)


def test_the_torso_runs_in_the_scene_and_an_attached_robot_does_not_yet(tmp_path: Path) -> None:
    described = scene_description(load_robot("torso"))
    assert described.servos == TORSO.servos and described.arm_joints == TORSO.arm_joints
    user = load_robot(write_robot(tmp_path / "mine"))
    with pytest.raises(RobotUnsupported, match=r"robot 'user-arm' cannot run here yet: .*attach"):
        scene_description(user)


def test_a_self_contained_scene_other_than_the_stand_is_refused_by_the_scene(
    tmp_path: Path,
) -> None:
    robot = yaml.safe_load(TORSO_YAML.read_text())
    (tmp_path / "scene.xml").write_bytes(TORSO_MJCF.read_bytes())
    robot["mjcf"] = "scene.xml"
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(robot))
    with pytest.raises(RobotUnsupported, match="has no tool stand or table the Scene can use"):
        scene_description(load_robot(tmp_path / "robot.yaml"))


@pytest.mark.sim
def test_a_torso_spec_with_other_servos_reaches_the_scenes_contact_world(tmp_path: Path) -> None:
    robot = yaml.safe_load(TORSO_YAML.read_text())
    robot["name"] = "stiff-torso"
    robot["arm"]["actuators"][0]["kp"] = 2500.0
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(robot))
    described = scene_description(load_robot(tmp_path / "robot.yaml"))
    assert described.name == "stiff-torso"
    model = load_model(World.CONTACT, robot=described)
    body = RobotBody.resolve(model, described)
    assert model.actuator_gainprm[body.actuator_index[0], 0] == 2500.0
    torso = load_model(World.CONTACT)
    assert torso.actuator_gainprm[body.actuator_index[0], 0] == 2000.0


def test_a_library_spec_must_carry_its_folders_name(tmp_path: Path) -> None:
    path = write_robot(tmp_path / "other-name")
    with pytest.raises(RobotSpecError, match=r"name: 'user-arm' must equal its folder's name"):
        load_robot_file(path, folder_name="other-name")
