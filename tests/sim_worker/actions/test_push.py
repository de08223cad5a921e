"""The push: a manual action that moves the object through contacts, by its own controller."""

from __future__ import annotations

import numpy as np
import pytest

from planner.enums import Controller
from planner.noise_profile import IDEAL, PROFILES
from planner.objects import demonstrated_model, load_demonstration, load_object, slide_actions
from sim_worker.actions.push import PushFailed, PushParameters, run_push
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors

pytestmark = pytest.mark.sim


def _push_action() -> PushParameters:
    spec = load_demonstration("tin-red")
    model = demonstrated_model("tin-red", spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
    action = model.action(spec.manual[0].action)
    assert action.controller == Controller.PUSH
    # its edges: from the first aspect, and on by the cloud-centre slide
    assert any(e.action == action.name and e.source == "tool-in-view" for e in model.edges)
    assert any(
        e.source == spec.manual[0].name and e.action == "slide-to-beside" for e in model.edges
    )
    return PushParameters.from_action(action.parameters)


def test_the_push_moves_the_tin_through_contacts_and_parks_again() -> None:
    profile = PROFILES["realistic"]
    errors = draw_trial_errors(profile, 0, 7)
    with Scene(world="contact", object_spec=load_object("tin-red")) as scene:
        scene.reset(
            stand_jitter_m=errors.tool_xy_jitter_m, stand_yaw_rad=errors.tool_yaw_jitter_rad
        )
        robot = Robot(scene, profile, errors)
        before = scene.tool_handle_position_m()
        with scene.guarded():
            run_push(robot, _push_action())
        moved = scene.tool_handle_position_m() - before
        # pushed towards the robot's left (+y), still standing, the arm parked out of view
        assert moved[1] > 0.01, moved
        assert not scene.tool_out_of_stand()
        assert np.allclose(robot.joint_positions(), PARK_Q, atol=0.05)


def test_in_the_ideal_world_nothing_collides_and_the_push_moves_nothing() -> None:
    with Scene(world="ideal", object_spec=load_object("tin-red")) as scene:
        scene.reset()
        robot = Robot(scene, IDEAL)
        before = scene.tool_handle_position_m()
        run_push(robot, _push_action())
        assert np.array_equal(scene.tool_handle_position_m(), before)


def test_a_push_out_of_reach_is_refused_before_the_arm_moves() -> None:
    far = PushParameters(np.array([0.0, 0.0, 2.0]), np.zeros(3), np.zeros(3), 2)
    with Scene(world="ideal", object_spec=load_object("tin-red")) as scene:
        scene.reset()
        with pytest.raises(PushFailed, match="out of reach"):
            run_push(Robot(scene, IDEAL), far)
        assert np.array_equal(scene.joint_positions(), PARK_Q)
    with pytest.raises(PushFailed, match="missing"):
        PushParameters.from_action({"waypoints": 3.0})
