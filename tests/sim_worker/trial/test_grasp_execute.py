"""A grasp trial's result from run_grasp_trial's row (decision 0046): the steps and edges are
the robot's verdicts, `grasp` ground truth's, and a plan that is not the grasp sequence is
refused before anything runs. The rows are hand-made (fixtures, not measurements)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from planner import ActionKind, Structure
from planner.contract.models import RobotOut
from planner.enums import FunnelStop
from planner.noise_profile import REALISTIC
from sim_worker.errors import SimError
from sim_worker.trial.grasp_execute import (
    FUNNEL_SEQUENCE,
    SEQUENCE,
    check_funnel,
    check_sequence,
    grasp_result,
    grasps,
)
from sim_worker.trial.spec import PlannedStep, TrialSpec

STEPS = (
    PlannedStep(ActionKind.SLIDE, "slide-to-pregrasp", "tool-in-view", "pregrasp"),
    PlannedStep(ActionKind.GRASP, "grasp", "pregrasp", "grasped"),
    PlannedStep(ActionKind.LIFT, "lift", "grasped", "lifted"),
    PlannedStep(ActionKind.PLACE, "place", "lifted", "placed"),
)
SPEC = TrialSpec(
    "tool-in-view", "placed", Structure.SLIDE_SLIDE, STEPS, seed=4, noise_profile=REALISTIC
)


def _ok(reason: str = "done", **readings: float) -> dict[str, Any]:
    return {"ok": True, "reason": reason, **readings}


def _row(**robot: dict[str, Any]) -> dict[str, Any]:
    return {
        "grasped": True, "lifted": True, "lift_height_cm": 9.9, "slip_cm": 0.01,
        "placed": False, "place_tilt_deg": 0.4, "dropped": False, "max_grip_force_n": 40.0,
        "knocked_out": False, "robot": robot,
    }  # fmt: skip


def test_a_place_the_robot_refused_ends_the_trial_in_lifted() -> None:
    row = _row(
        pregrasp=_ok(),
        grasp=_ok(empty_load_n=3.0),
        lift=_ok(load_rise_n=1.4),
        hold=_ok("held"),
        place={"ok": False, "reason": "met a support 1.9 cm above the place"},
    )
    result = grasp_result(SPEC, row)
    assert result.outcome == "failed"
    assert result.reason == "place: met a support 1.9 cm above the place"
    assert [s.most_likely_aspect for s in result.steps] == [
        "pregrasp", "grasped", "lifted", "lifted",
    ]  # fmt: skip
    assert [(e.landed_in, e.landed_in_roa) for e in result.edge_outcomes][-1] == ("lifted", False)
    assert result.grasp is not None
    verdict = result.grasp.robot_verdict
    assert (verdict.grasped, verdict.lifted, verdict.placed) == (True, True, False)
    assert verdict.wrist_load_rise_n == 1.4
    assert result.tool_out_of_stand is True  # lifted and not placed: in the hand
    assert result.noise_profile == "realistic"


def test_a_grasp_on_nothing_reports_two_steps_and_nothing_lifted() -> None:
    row = _row(pregrasp=_ok(), grasp={"ok": False, "reason": "the fingers closed on nothing"})
    row.update(grasped=False, lifted=False, lift_height_cm=-0.2, knocked_out=True)
    result = grasp_result(SPEC, row)
    assert [s.kind for s in result.steps] == ["slide", "grasp"]
    assert result.reason == "grasp: the fingers closed on nothing"
    assert result.grasp is not None and result.grasp.lift_height_cm == 0.0  # never negative
    v = result.grasp.robot_verdict
    assert (v.grasped, v.lifted, v.placed, v.wrist_load_rise_n) == (False, None, None, None)
    assert result.tool_out_of_stand is True


def test_a_slip_in_the_hold_fails_the_lift() -> None:
    row = _row(
        pregrasp=_ok(), grasp=_ok(empty_load_n=3.0), lift=_ok(load_rise_n=1.4),
        hold={"ok": False, "reason": "the fingers closed further: the object slipped"},
    )  # fmt: skip
    result = grasp_result(SPEC, row)
    assert result.reason == "lift: hold: the fingers closed further: the object slipped"
    assert result.steps[-1].kind == "lift" and result.steps[-1].most_likely_aspect == "grasped"


def test_every_step_done_succeeds() -> None:
    done = {k: _ok(load_rise_n=1.4) for k in ("pregrasp", "grasp", "lift", "hold", "place")}
    row = _row(**done)
    row["placed"] = True
    result = grasp_result(SPEC, row)
    assert result.outcome == "succeeded" and result.reason is None
    assert [e.landed_in for e in result.edge_outcomes] == [s.target for s in STEPS]


def test_a_plan_that_is_not_the_grasp_sequence_is_refused() -> None:
    spec = TrialSpec("tool-in-view", "lifted", Structure.SLIDE_SLIDE, STEPS[:3])
    with pytest.raises(SimError, match=r"runs slide, grasp, lift, place .* is slide, grasp, lift$"):
        check_sequence(spec)
    check_sequence(SPEC)


def test_which_claimed_trials_are_grasp_trials() -> None:
    assert grasps({"kind": "grasp", "plan": {"steps": []}})
    assert grasps({"kind": "manipulate", "plan": {"steps": [{"kind": "slide"}, {"kind": "lift"}]}})
    assert not grasps({"kind": "manipulate", "plan": {"steps": [{"kind": "funnel"}]}})
    assert not grasps({"kind": "identify", "plan": None})


FUNNEL_STEPS = (
    STEPS[0],
    PlannedStep(ActionKind.FUNNEL, "servo", "pregrasp", "pregrasp"),
    *STEPS[1:],
)
FUNNEL_SPEC = TrialSpec(
    "tool-in-view", "placed", Structure.FUNNEL_SLIDE_FUNNEL, FUNNEL_STEPS, seed=4,
    noise_profile=REALISTIC,
)  # fmt: skip


def _funnel(converged: bool) -> dict[str, Any]:
    return {
        "converged": converged, "iterations": 70 if converged else 300,
        "stop": str(FunnelStop.CONVERGED if converged else FunnelStop.MAX_ITERATIONS),
        "reason": None if converged else "reached the iteration cap", "diverged": False,
        "moved_xy_m": 0.0077, "max_excursion_cm": 0.83, "records": [(1.0, 40.0, 0.01)],
        "start_error_xy_cm": 0.81, "start_error_cm": 0.81, "error_xy_cm": 0.14, "error_cm": 0.14,
    }  # fmt: skip


def test_a_plan_with_the_funnel_reports_its_step_and_the_slide_s_outcome_as_the_torso_s() -> None:
    done = {k: _ok(load_rise_n=1.4) for k in ("pregrasp", "grasp", "lift", "hold", "place")}
    row = _row(**done)
    row.update(placed=True, funnel=_funnel(converged=True))
    result = grasp_result(FUNNEL_SPEC, row)
    assert result.outcome == "succeeded" and result.reason is None
    assert [s.kind for s in result.steps] == ["slide", "funnel", "grasp", "lift", "place"]
    funnel = result.steps[1]
    assert (funnel.converged, funnel.iterations, funnel.stop) == (True, 70, FunnelStop.CONVERGED)
    assert (funnel.start_error_xy_cm, funnel.error_xy_cm) == (0.81, 0.14)
    assert funnel.records == [[1.0, 40.0, 0.01]]
    # no edge of its own: the slide's says the funnel after it converged, and how far it moved
    slide = result.edge_outcomes[0]
    assert (slide.landed_in, slide.landed_in_roa, slide.error_m) == ("pregrasp", True, 0.0077)
    assert [e.action for e in result.edge_outcomes] == [
        "slide-to-pregrasp", "grasp", "lift", "place",
    ]  # fmt: skip


def test_a_funnel_that_did_not_converge_fails_the_trial_but_the_grasp_goes_on() -> None:
    done = {k: _ok(load_rise_n=1.4) for k in ("pregrasp", "grasp", "lift", "hold", "place")}
    row = _row(**done)
    row.update(placed=True, funnel=_funnel(converged=False))
    result = grasp_result(FUNNEL_SPEC, row)
    assert result.outcome == "failed"
    assert result.reason == "funnel into pregrasp did not converge: reached the iteration cap"
    assert len(result.steps) == 5 and result.steps[1].stop is FunnelStop.MAX_ITERATIONS
    slide = result.edge_outcomes[0]
    assert (slide.landed_in, slide.landed_in_roa, slide.error_m) == ("pregrasp", False, None)


def test_the_grasp_trial_runs_exactly_its_two_sequences() -> None:
    assert check_sequence(SPEC) is SEQUENCE
    assert check_sequence(FUNNEL_SPEC) is FUNNEL_SEQUENCE
    elsewhere = (STEPS[0], PlannedStep(ActionKind.FUNNEL, "servo", "placed", "placed"), *STEPS[1:])
    with pytest.raises(SimError, match="goes into placed, not into pregrasp"):
        check_sequence(dataclasses.replace(FUNNEL_SPEC, steps=elsewhere))
    twice = (*FUNNEL_STEPS[:2], FUNNEL_STEPS[1], *FUNNEL_STEPS[2:])
    with pytest.raises(SimError, match=r"or slide, funnel, grasp, lift, place .* is slide, funnel"):
        check_sequence(dataclasses.replace(FUNNEL_SPEC, steps=twice))


def test_a_plan_that_funnels_for_a_robot_that_cannot_is_refused() -> None:
    plain = RobotOut(name="fetch", actions=["slide", "grasp", "lift", "place"])
    with pytest.raises(SimError, match=r"funnels \(servo\), but the model's robot fetch does not"):
        check_funnel(plain, FUNNEL_SPEC)
    check_funnel(plain, SPEC)
    check_funnel(RobotOut(name="fetch", actions=["slide", "funnel", "grasp"]), FUNNEL_SPEC)
