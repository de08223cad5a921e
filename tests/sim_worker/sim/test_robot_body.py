"""The robot's body is one part: a description of its names and poses, resolved against the
scene's model; the contact world takes the robot's colliding geoms and servos from it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from sim_worker.errors import SceneError
from sim_worker.sim.assembly import load_model
from sim_worker.sim.robot_body import TORSO, RobotBody
from sim_worker.sim.worlds import World

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def ideal_model() -> mujoco.MjModel:
    return load_model(World.IDEAL)


def test_the_torso_resolves_to_its_joints_by_name(ideal_model: mujoco.MjModel) -> None:
    body = RobotBody.resolve(ideal_model, TORSO)
    joints = [ideal_model.joint(name) for name in TORSO.arm_joints]
    np.testing.assert_array_equal(body.qpos_index, [int(j.qposadr[0]) for j in joints])
    np.testing.assert_array_equal(body.lower_rad, [float(j.range[0]) for j in joints])
    np.testing.assert_array_equal(body.upper_rad, [float(j.range[1]) for j in joints])
    assert ideal_model.site(body.hand_site_id).name == TORSO.hand_site
    assert ideal_model.body(body.wrist_body_id).name == TORSO.wrist_body


def test_a_description_naming_a_joint_the_model_lacks_is_refused_naming_it(
    ideal_model: mujoco.MjModel,
) -> None:
    renamed = dataclasses.replace(TORSO, arm_joints=(*TORSO.arm_joints[:-1], "wrist_twist"))
    with pytest.raises(SceneError, match=r"has no joint 'wrist_twist'"):
        RobotBody.resolve(ideal_model, renamed)


def test_a_description_whose_poses_do_not_fit_its_arm_is_refused() -> None:
    with pytest.raises(SceneError, match=r"park_q has shape \(6,\), not \(7,\)"):
        dataclasses.replace(TORSO, park_q=np.zeros(6))
    with pytest.raises(SceneError, match=r"servos has 6 entries, not 7"):
        dataclasses.replace(TORSO, servos=TORSO.servos[:-1])


def test_the_contact_world_makes_only_the_described_geoms_collide() -> None:
    without_palm = tuple(g for g in TORSO.collision_geoms if g != "palm")
    model = load_model(
        World.CONTACT, robot=dataclasses.replace(TORSO, collision_geoms=without_palm)
    )
    assert int(model.geom("palm").contype[0]) == 0
    assert all(int(model.geom(name).contype[0]) != 0 for name in without_palm)
    torso = load_model(World.CONTACT)
    assert int(torso.geom("palm").contype[0]) != 0
