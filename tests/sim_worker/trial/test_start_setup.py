"""The region-of-attraction grid's displaced start, set up in the contact world the way a robot
gets there (back out along the demonstrated approach, move over, come in), and a start that
cannot be set up without moving the tool reported as not reachable, not as a funnel case."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import planner
from planner import ServoMode, Structure
from planner.noise_profile import REALISTIC
from planner.paper import (
    START_SETUP_CONTACT_FORCE_MAX_N,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    START_UNREACHABLE,
)
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.monitor import StepMonitor
from sim_worker.trial.result import result_body
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan
from sim_worker.trial.start_setup import set_up_displaced_start

FSF = Structure.FUNNEL_SLIDE_FUNNEL
SEED = 3


@pytest.fixture(scope="module")
def assets(demo: Demonstration) -> ModelAssets:
    return demo.assets()


def _spec(assets: ModelAssets, offset_m: tuple[float, float]) -> TrialSpec:
    return TrialSpec(
        start="pregrasp",
        goal="pregrasp",
        structure=FSF,
        steps=steps_from_plan(planner.plan(assets.model, "pregrasp", FSF, start="pregrasp")),
        servo_mode=ServoMode.PROBE_GN,
        seed=SEED,
        start_offset_m=offset_m,
        max_iterations=5,
        noise_profile=REALISTIC,
    )


def _robot_at_pregrasp(scene: Scene, assets: ModelAssets) -> Robot:
    errors = draw_trial_errors(REALISTIC, SEED, joint_count=len(scene.arm_joint_names))
    scene.reset(
        q_arm=assets.observations["pregrasp"].joint_positions,
        stand_jitter_m=errors.tool_xy_jitter_m,
        stand_yaw_rad=errors.tool_yaw_jitter_rad,
    )
    return Robot(scene, REALISTIC, errors)


def _no_replan(start: str) -> tuple[PlannedStep, ...]:
    raise AssertionError(f"unexpected replan from {start}")


@pytest.mark.sim
@pytest.mark.parametrize("offset_m", [(0.0, -0.02), (-0.06, -0.06), (0.06, 0.0)])
def test_a_displaced_pregrasp_start_is_reached_without_touching_the_tool(
    contact_scene: Scene, assets: ModelAssets, offset_m: tuple[float, float]
) -> None:
    # Moved there by IK in one go (the set-up before), the fingers around the handle dragged
    # the tool 6.0 cm at (-6, -6) cm and at (+6, 0) cm (350-460 N).
    robot = _robot_at_pregrasp(contact_scene, assets)
    monitor = StepMonitor(contact_scene)
    with robot.watching(monitor), contact_scene.guarded():
        assert set_up_displaced_start(robot, assets.model, _spec(assets, offset_m)) is None
    with contact_scene.evaluation():
        assert contact_scene.tool_displacement_cm() <= START_SETUP_TOOL_DISPLACEMENT_MAX_CM
        relative_m = contact_scene.hand_relative_to_tool_m() - assets.truth_m("pregrasp")
    assert monitor.max_contact_force_n <= START_SETUP_CONTACT_FORCE_MAX_N
    # where the grid wanted the hand, relative to the tool, up to the encoders' error
    np.testing.assert_allclose(relative_m[:2], offset_m, atol=0.005)


@pytest.mark.sim
def test_a_start_inside_the_handle_is_reported_not_reachable_not_as_a_funnel(
    contact_scene: Scene, assets: ModelAssets
) -> None:
    # 2 cm to the side of the handle the fingers are where the handle is.
    spec = _spec(assets, (0.02, 0.0))
    trial = execute_plan(contact_scene, assets, spec, LocalFilter(assets.model), _no_replan)
    assert trial.steps == () and not trial.succeeded
    (reason,) = trial.failures
    assert reason.startswith(START_UNREACHABLE) and trial.start_unreachable
    assert result_body(trial).start_unreachable is True
    assert "moved the tool" in reason
    with contact_scene.evaluation():
        assert contact_scene.tool_displacement_cm() > START_SETUP_TOOL_DISPLACEMENT_MAX_CM


@pytest.mark.sim
def test_a_start_the_arm_cannot_reach_is_reported_not_reachable(
    contact_scene: Scene, assets: ModelAssets
) -> None:
    spec = dataclasses.replace(_spec(assets, (0.0, 0.0)), start_offset_m=(0.0, -0.6))
    trial = execute_plan(contact_scene, assets, spec, LocalFilter(assets.model), _no_replan)
    (reason,) = trial.failures
    assert trial.start_unreachable and "cannot be displaced" in reason
