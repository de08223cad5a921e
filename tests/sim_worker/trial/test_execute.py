"""Trial execution in the real scene with the in-process filter: the spec read from a claimed
trial body, the result body the service accepts, contacts and the start state (replanning after
off-plan landings: test_replan.py)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import planner
from planner import ServoMode, Structure
from planner.enums import FunnelStop
from planner.noise_profile import (
    IDEAL,
    REALISTIC,
    NoiseProfile,
    UnknownNoiseParameter,
    UnknownNoiseProfile,
)
from planner.paper import START_SETUP_TOOL_DISPLACEMENT_MAX_CM, START_UNREACHABLE
from sim_worker.errors import InvalidArgument
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import (
    failed_body,
    result_body,
)
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan
from sim_worker.trial.start_setup import unphysical_start

FSF = Structure.FUNNEL_SLIDE_FUNNEL


@pytest.fixture(scope="module")
def assets(demo: Demonstration) -> ModelAssets:
    return demo.assets()


def _validate(body: dict[str, Any]) -> None:
    from planner.contract import TrialResultIn

    TrialResultIn.model_validate(body)  # raises when the service would refuse it


def _claimed(**overrides: Any) -> dict[str, Any]:
    trial: dict[str, Any] = {
        "id": 1,
        "model_id": 1,
        "start": "tool-in-view",
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "servo_mode": "probe-gn",
        "seed": 4,
        "noise": {
            "slide_offsets_m": {"slide-to-beside": [0.01, -0.002]},
            "object_offset_m": [0.0, 0.001],
            "start_offset_m": [0.0, 0.0],
        },
        "max_iterations": 150,
        "plan": {
            "steps": [
                {"index": 0, "kind": "slide", "action": "slide-to-beside",
                 "source": "tool-in-view", "target": "hand-beside-tool"},
                {"index": 1, "kind": "funnel", "action": "servo",
                 "source": "hand-beside-tool", "target": "hand-beside-tool"},
            ]
        },
    }  # fmt: skip
    trial.update(overrides)
    return trial


def test_the_spec_takes_the_iteration_cap_from_the_trial_not_from_its_noise() -> None:
    trial = _claimed()
    spec = TrialSpec.from_trial(trial)
    assert spec.max_iterations == 150
    assert spec.structure is Structure.FUNNEL_SLIDE_FUNNEL and spec.closed_loop
    assert spec.servo_mode is ServoMode.PROBE_GN
    assert spec.slide_noise_m("slide-to-beside") == (0.01, -0.002)
    assert spec.slide_noise_m("slide-to-pregrasp") == (0.0, 0.0)
    assert spec.object_offset_m == (0.0, 0.001)
    del trial["max_iterations"]
    with pytest.raises(InvalidArgument, match=r"^max_iterations: got None"):
        TrialSpec.from_trial(trial)  # no fallback: the service always sends the trial's cap
    assert spec.steps == (
        PlannedStep(
            planner.ActionKind.SLIDE, "slide-to-beside", "tool-in-view", "hand-beside-tool"
        ),
        PlannedStep(planner.ActionKind.FUNNEL, "servo", "hand-beside-tool", "hand-beside-tool"),
    )


def test_the_spec_resolves_the_noise_profile_with_its_overrides() -> None:
    assert TrialSpec.from_trial(_claimed()).noise_profile == IDEAL  # no "profile": ideal
    trial = _claimed()
    trial["noise"].update(profile="realistic", depth_sigma_scale=0.5)
    spec = TrialSpec.from_trial(trial)
    assert spec.noise_profile == dataclasses.replace(REALISTIC, depth_sigma_scale=0.5)
    assert spec.slide_noise_m("slide-to-beside") == (0.01, -0.002)  # the offsets still read


@pytest.mark.parametrize(
    ("key", "value", "error", "message"),
    [
        ("profile", "noisy", UnknownNoiseProfile, "noise.profile"),
        ("max_iterations", 7, UnknownNoiseParameter, "noise.max_iterations"),
        ("rgb_sigma_levels", -1.0, planner.PlannerError, "noise.rgb_sigma_levels"),
    ],
)
def test_a_bad_noise_key_names_the_field(
    key: str, value: object, error: type[Exception], message: str
) -> None:
    trial = _claimed()
    trial["noise"][key] = value
    with pytest.raises(error, match=message):
        TrialSpec.from_trial(trial)


def test_the_spec_replans_unless_the_trial_says_not_to() -> None:
    assert TrialSpec.from_trial(_claimed()).replan is True
    assert TrialSpec.from_trial(_claimed(replan=False)).replan is False


def test_the_spec_names_the_scene_object_of_the_trial() -> None:
    assert TrialSpec.from_trial(_claimed()).scene_object is None
    assert TrialSpec.from_trial(_claimed(scene_object="awl")).scene_object == "awl"


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("structure", "slide-funnel", "funnel-slide-funnel, slide-slide"),
        ("servo_mode", "fast", "paper, probe-gn, oracle-gn"),
        ("max_iterations", 0, "a whole number >= 1"),
        ("scene_object", "anvil", "a library object: awl, chisel, hex-driver, screwdriver"),
        ("replan", "no", "true or false"),
    ],
)
def test_a_trial_body_the_worker_cannot_run_names_the_field_and_the_choices(
    field: str, value: object, message: str
) -> None:
    with pytest.raises(InvalidArgument, match=rf"^{field}: got .*expected .*{message}"):
        TrialSpec.from_trial(_claimed(**{field: value}))


def test_a_failed_result_is_the_empty_body_the_service_accepts() -> None:
    body = failed_body("aspect(s) b have no stored observation").model_dump(
        mode="json", exclude_unset=True
    )
    assert body == {
        "outcome": "failed",
        "reason": "aspect(s) b have no stored observation",
        "final_error_xy_cm": None,
        "noise_profile": None,
        "tool_out_of_stand": None,
        "steps": [],
        "edge_outcomes": [],
        "jacobians": {},
        "images": {},
    }
    _validate(body)


def _fsf_spec(assets: ModelAssets, profile: NoiseProfile, seed: int) -> TrialSpec:
    return TrialSpec(
        start="tool-in-view",
        goal="pregrasp",
        structure=FSF,
        steps=steps_from_plan(planner.plan(assets.model, "pregrasp", FSF, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN,
        seed=seed,
        slide_offsets_m={"slide-to-beside": (0.007, -0.007)},
        max_iterations=150,
        noise_profile=profile,
    )


def _no_replan(start: str) -> tuple[PlannedStep, ...]:
    raise AssertionError(f"unexpected replan from {start}")


@pytest.mark.sim
def test_an_ideal_trial_reports_no_contact_and_an_unmoved_tool(
    sim_scene: Scene, assets: ModelAssets
) -> None:
    trial = execute_plan(
        sim_scene, assets, _fsf_spec(assets, IDEAL, 2), LocalFilter(assets.model), _no_replan
    )
    body = result_body(trial).model_dump(mode="json")
    assert body["noise_profile"] == "ideal" and body["tool_out_of_stand"] is False
    for step in body["steps"]:
        assert step["max_contact_force_n"] == 0.0 and step["tool_displacement_cm"] == 0.0
        assert step["error_cm"] >= step["error_xy_cm"]


@pytest.mark.sim
def test_a_realistic_trial_runs_in_its_drawn_world_and_reports_its_contacts(
    contact_scene: Scene, assets: ModelAssets
) -> None:
    seed = 5
    trial = execute_plan(
        contact_scene,
        assets,
        _fsf_spec(assets, REALISTIC, seed),
        LocalFilter(assets.model),
        _no_replan,
    )
    # The tool's jitter drawn from the trial's seed was applied at reset (ground truth).
    jitter = draw_trial_errors(REALISTIC, seed).tool_xy_jitter_m
    with contact_scene.evaluation():
        np.testing.assert_allclose(contact_scene.object_offset_m(), jitter, atol=1e-12)
    body = result_body(trial).model_dump(mode="json")
    assert body["noise_profile"] == "realistic"
    assert isinstance(body["tool_out_of_stand"], bool)
    steps = body["steps"]
    assert [s["kind"] for s in steps] == ["slide", "funnel", "slide", "funnel"]
    for step in steps:
        assert step["max_contact_force_n"] >= 0.0 and step["tool_displacement_cm"] >= 0.0
        assert step["error_cm"] >= step["error_xy_cm"]
    for funnel in (s for s in steps if s["kind"] == "funnel"):
        assert funnel["start_error_cm"] >= funnel["start_error_xy_cm"] > 0.0
        assert funnel["max_excursion_cm"] > 0.0
        assert isinstance(funnel["diverged"], bool)
        # which test stopped it, typed: the ε-test exactly when it converged
        assert funnel["stop"] in set(FunnelStop)
        assert (funnel["stop"] == FunnelStop.CONVERGED) is funnel["converged"]
    # Slides and funnels say whether a guarded move stopped on a contact (these touch nothing).
    assert [s.get("guard_stopped") for s in steps] == [False, False, False, False]
    assert [s.get("guard_retries") for s in steps] == [0, None, 0, None]
    # The first funnel starts where the first slide left the hand.
    assert steps[1]["start_error_xy_cm"] == pytest.approx(steps[0]["error_xy_cm"], abs=1e-9)
    _validate(body)


@pytest.mark.sim
def test_a_start_that_knocks_the_tool_out_fails_the_trial_with_the_reason(
    contact_scene: Scene, assets: ModelAssets
) -> None:
    # The stand moved 3.6 cm onto the hand parked at pregrasp: in the contact world the reset
    # throws the tool out of its stand (665 N measured), which no robot start state can be.
    spec = dataclasses.replace(
        _fsf_spec(assets, REALISTIC, 41),
        start="pregrasp",
        steps=steps_from_plan(planner.plan(assets.model, "pregrasp", FSF, start="pregrasp")),
        slide_offsets_m={},
        object_offset_m=(0.036, -0.024),
    )
    trial = execute_plan(contact_scene, assets, spec, LocalFilter(assets.model), _no_replan)
    assert trial.steps == () and not trial.succeeded
    (reason,) = trial.failures
    assert "the start state puts the hand into the tool" in reason
    assert "knocked the tool out of its stand" in reason
    body = result_body(trial).model_dump(mode="json")
    assert body["outcome"] == "failed" and body["reason"] == reason


@pytest.mark.sim
def test_a_start_that_pushes_the_tool_is_unreachable_and_a_clear_one_is_not(
    contact_scene: Scene, assets: ModelAssets
) -> None:
    # The stand moved 2.4 cm towards the hand parked at pregrasp: the reset tilts the tool in its
    # stand (0.65 cm, 55 N in the object grid) without throwing it out. That is no state of the
    # grid either (the rule of the displaced starts), while a stand moved 1.2 cm away is.
    spec = dataclasses.replace(_fsf_spec(assets, REALISTIC, 41), start="pregrasp")
    q_pregrasp = assets.observations["pregrasp"].joint_positions
    for offset_m, reachable in (((0.0, -0.024), False), ((0.0, 0.012), True)):
        contact_scene.reset(object_offset_m=offset_m, q_arm=q_pregrasp)
        reason = unphysical_start(
            contact_scene, dataclasses.replace(spec, object_offset_m=offset_m)
        )
        with contact_scene.evaluation():
            moved_cm = contact_scene.tool_displacement_cm()
            out = contact_scene.tool_out_of_stand()
        if reachable:
            assert reason is None and moved_cm <= START_SETUP_TOOL_DISPLACEMENT_MAX_CM
        else:
            assert not out and moved_cm > START_SETUP_TOOL_DISPLACEMENT_MAX_CM
            assert reason is not None and reason.startswith(START_UNREACHABLE)
            assert "the reset moved the tool" in reason
