"""Ground truth for evaluation only, enforced: a guarded Scene refuses its ground-truth
accessors outside `scene.evaluation()`, and whole trials (both structures, both noise profiles)
run to the end with the guard on, which execute_plan sets for every trial."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

import planner
from planner import ServoMode, Structure
from planner.noise_profile import PROFILES
from sim_worker.sim.robot import world_for
from sim_worker.sim.scene import GroundTruthAccess, Scene
from sim_worker.trial import steps
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import FunnelRecord, SlideRecord, TrialRecord
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan

pytestmark = pytest.mark.sim

TRUTH_READS: dict[str, Callable[[Scene], Any]] = {
    "hand_relative_to_tool_m": lambda s: s.hand_relative_to_tool_m(),
    "tool_handle_position_m": lambda s: s.tool_handle_position_m(),
    "object_offset_m": lambda s: s.object_offset_m(),
    "hand_position_m": lambda s: s.hand_position_m(),
    "hand_rotation": lambda s: s.hand_rotation(),
    "render_segmentation": lambda s: s.render_segmentation(),
    "tool_displacement_cm": lambda s: s.tool_displacement_cm(),
    "tool_tilt_rad": lambda s: s.tool_tilt_rad(),
    "tool_out_of_stand": lambda s: s.tool_out_of_stand(),
    "robot_contact_force_n": lambda s: s.robot_contact_force_n(),
    "camera_pose": lambda s: s.camera_pose(),
    "table_depth_m": lambda s: s.table_depth_m(),
    "last_move": lambda s: s.last_move,
    "segment_cloud": lambda s: s.segment_cloud(np.ones((s.height_px, s.width_px))),
}


@pytest.fixture(scope="module")
def contact_scene() -> Iterator[Scene]:
    with Scene(world="contact") as scene:
        yield scene


@pytest.fixture(scope="module")
def assets(demo: Demonstration) -> ModelAssets:
    return demo.assets()


@pytest.mark.parametrize("accessor", sorted(TRUTH_READS))
def test_a_guarded_scene_refuses_a_ground_truth_read_outside_evaluation(
    sim_scene: Scene, accessor: str
) -> None:
    read = TRUTH_READS[accessor]
    read(sim_scene)  # unguarded: allowed
    with sim_scene.guarded():
        with pytest.raises(GroundTruthAccess, match=rf"^Scene\.{accessor} is ground truth"):
            read(sim_scene)
        with sim_scene.evaluation():
            read(sim_scene)
        with pytest.raises(GroundTruthAccess):
            read(sim_scene)  # evaluation ended
    assert not sim_scene.truth_guarded
    read(sim_scene)


def _trial(
    scene: Scene, assets: ModelAssets, structure: Structure, profile: str, seed: int = 3
) -> TrialRecord:
    model = assets.model

    def replan(start: str) -> tuple[PlannedStep, ...]:
        return steps_from_plan(planner.plan(model, "pregrasp", structure, start=start))

    spec = TrialSpec(
        start="tool-in-view",
        goal="pregrasp",
        structure=structure,
        steps=steps_from_plan(planner.plan(model, "pregrasp", structure, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN,
        seed=seed,
        slide_offsets_m={"slide-to-beside": (0.007, -0.007), "slide-to-pregrasp": (0.002, 0.0)},
        max_iterations=150,
        noise_profile=PROFILES[profile],
    )
    return execute_plan(scene, assets, spec, LocalFilter(model), replan)


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
@pytest.mark.parametrize("structure", [Structure.FUNNEL_SLIDE_FUNNEL, Structure.SLIDE_SLIDE])
def test_whole_trials_run_with_the_ground_truth_guard_on(
    sim_scene: Scene,
    contact_scene: Scene,
    assets: ModelAssets,
    structure: Structure,
    profile: str,
) -> None:
    scene = {"ideal": sim_scene, "contact": contact_scene}[world_for(PROFILES[profile])]
    trial = _trial(scene, assets, structure, profile)  # a guarded read would raise out of it

    kinds = [type(s) for s in trial.steps]
    expected = (
        [SlideRecord, FunnelRecord, SlideRecord, FunnelRecord]
        if structure == Structure.FUNNEL_SLIDE_FUNNEL
        else [SlideRecord, SlideRecord]
    )
    assert kinds[: len(expected)] == expected
    assert not any("ground truth" in f for f in trial.failures)
    assert trial.noise_profile == profile and trial.tool_out_of_stand is not None
    # The evaluation read what it reports, inside evaluation().
    assert trial.final_error_xy_cm is not None
    for step in trial.steps:
        assert step.error_cm is not None and step.max_contact_force_n is not None
        assert step.tool_displacement_cm is not None
    assert not scene.truth_guarded  # the trial's guard is lifted when it ends


def test_a_trial_whose_robot_reads_ground_truth_raises(
    sim_scene: Scene, assets: ModelAssets, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_observe = steps.observe  # a slide's observation

    def cheating_observe(robot: Any, **kwargs: Any) -> Any:
        return real_observe(robot.scene, **kwargs)  # the scene's true table depth

    monkeypatch.setattr(steps, "observe", cheating_observe)
    with pytest.raises(GroundTruthAccess, match=r"^Scene\.table_depth_m"):
        _trial(sim_scene, assets, Structure.SLIDE_SLIDE, "ideal")
    assert not sim_scene.truth_guarded
