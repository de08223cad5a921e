"""A grasp trial's result from run_grasp_trial's row (decision 0046): the steps and edges are
the robot's verdicts, `grasp` ground truth's, and a plan that is not the grasp sequence is
refused before anything runs. The rows are hand-made (fixtures, not measurements)."""

from __future__ import annotations

from typing import Any

import pytest

from planner import ActionKind, Structure
from planner.noise_profile import REALISTIC
from sim_worker.errors import SimError
from sim_worker.trial.grasp_execute import check_sequence, grasp_result, grasps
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
    with pytest.raises(SimError, match=r"runs slide, grasp, lift, place .* is slide, grasp, lift"):
        check_sequence(spec)
    check_sequence(SPEC)


def test_which_claimed_trials_are_grasp_trials() -> None:
    assert grasps({"kind": "grasp", "plan": {"steps": []}})
    assert grasps({"kind": "manipulate", "plan": {"steps": [{"kind": "slide"}, {"kind": "lift"}]}})
    assert not grasps({"kind": "manipulate", "plan": {"steps": [{"kind": "funnel"}]}})
    assert not grasps({"kind": "identify", "plan": None})
