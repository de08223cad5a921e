"""The worker's result body is built through the contract (planner.contract.TrialResultIn): every
field the worker records reaches the body, and the body is what the service accepts."""

from __future__ import annotations

import json

import numpy as np

from planner.contract import TrialResultIn
from planner.enums import FunnelStop
from sim_worker.trial.result import (
    EdgeOutcome,
    FunnelRecord,
    SlideRecord,
    TrialRecord,
    failed_body,
    result_body,
)

# The keys of each step kind, written out (not read off the model): a field the contract loses
# or renames breaks the builder or this list.
SLIDE_KEYS = {
    "index", "kind", "action", "aspect", "error_xy_cm", "most_likely_aspect", "error_cm",
    "max_contact_force_n", "tool_displacement_cm", "guard_stopped", "guard_retries",
}  # fmt: skip
FUNNEL_KEYS = {
    "index", "kind", "action", "aspect", "converged", "iterations", "error_xy_cm",
    "most_likely_aspect", "records", "error_cm", "max_contact_force_n", "tool_displacement_cm",
    "start_error_cm", "start_error_xy_cm", "max_excursion_cm", "diverged", "guard_stopped",
    "stop",
}  # fmt: skip


def _record() -> TrialRecord:
    slide = SlideRecord(
        index=0, action="slide-to-beside", planned_aspect="hand-beside-tool",
        most_likely_aspect="hand-beside-tool", noise_xy_m=(0.01, 0.0), error_xy_cm=0.9,
        error_cm=1.0, max_contact_force_n=0.5, tool_displacement_cm=0.02, guard_stopped=True,
        guard_retries=1,
    )  # fmt: skip
    funnel = FunnelRecord(
        index=1, action="servo", aspect="hand-beside-tool", converged=True, iterations=7,
        reason=None, stop=FunnelStop.CONVERGED, error_xy_cm=0.1,
        records=((1.5, 40.0, 0.01), (None, 0.0, 0.0)),
        learned_jacobian=np.ones((8, 7)), pictures=(("final", np.zeros((4, 6, 3), np.uint8)),),
        error_cm=0.2, max_contact_force_n=0.1, tool_displacement_cm=0.0, start_error_cm=1.0,
        start_error_xy_cm=0.9, max_excursion_cm=0.3, diverged=False,
        most_likely_aspect="hand-beside-tool", guard_stopped=False,
    )  # fmt: skip
    return TrialRecord(
        steps=(slide, funnel),
        failures=(),
        reached_goal=True,
        final_error_xy_cm=0.1,
        noise_profile="realistic",
        tool_out_of_stand=False,
        edge_outcomes=(
            EdgeOutcome("tool-in-view", "hand-beside-tool", "slide-to-beside", "hand-beside-tool"),
        ),
        max_replans=3,
        start_unreachable=True,
    )


def test_every_recorded_field_reaches_the_body_and_the_body_validates() -> None:
    body = result_body(_record())
    sent = json.loads(json.dumps(body.model_dump(mode="json", exclude_unset=True)))
    slide, funnel = sent["steps"]
    assert set(slide) == SLIDE_KEYS
    assert set(funnel) >= FUNNEL_KEYS
    assert slide["guard_retries"] == 1 and funnel["max_excursion_cm"] == 0.3
    assert funnel["stop"] == "converged"
    assert sent["replans"] == {"count": 0, "max": 3} and sent["start_unreachable"] is True
    assert sent["jacobians"]["hand-beside-tool"]["rows"] == 8
    assert list(sent["images"]) == ["step1-hand-beside-tool-final"]
    # What the service parses: the same model, strict, from the JSON.
    assert TrialResultIn.model_validate_json(json.dumps(sent)) == body


def test_a_trial_that_could_not_run_is_a_failed_body_with_its_reason() -> None:
    body = failed_body("scene: unknown object 'spoon'")
    assert (body.outcome, body.steps) == ("failed", [])
    assert body.reason == "scene: unknown object 'spoon'"
    assert body.replans is None and body.start_unreachable is None
