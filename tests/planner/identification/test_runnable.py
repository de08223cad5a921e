"""Only actions that can run from the believed aspect are proposed (decision 0045).

The models are shaped like the demo's stand tools: looks are defined from the parked arm only,
slides from their own sources, so at pregrasp a look would be "not run".
"""

from __future__ import annotations

import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    Belief,
    InvalidValue,
    ObjectModel,
    PouctBudget,
    belief_from,
    choose_action,
)
from planner.identification.runnable import most_likely_aspects, runnable_actions

LOOKS = ("look-left", "look-right")


def _tool(name: str, *, slide_from_beside: bool = True) -> ObjectModel:
    """parked --slide-to-beside--> beside --slide-to-pregrasp--> pregrasp; looks from parked."""
    aspects = (
        Aspect("parked", 0.001, 0.0, "stand"),
        Aspect("beside", 0.001, 0.01, f"{name}-beside"),
        Aspect("pregrasp", 0.001, 0.01, f"{name}-pregrasp"),
        Aspect("left", 0.001, 0.0, f"{name}-left"),
        Aspect("right", 0.001, 0.0, f"{name}-right"),
    )
    actions = tuple(
        Action(a, ActionKind.SLIDE) for a in ("slide-to-beside", "slide-to-pregrasp", *LOOKS)
    )
    edges = [
        ActionEdge("parked", "beside", "slide-to-beside", 0.001),
        ActionEdge("parked", "left", "look-left", 0.001),
        ActionEdge("parked", "right", "look-right", 0.001),
        ActionEdge("left", "parked", "slide-to-beside", 0.001),
    ]
    if slide_from_beside:
        edges.append(ActionEdge("beside", "pregrasp", "slide-to-pregrasp", 0.001))
    return ObjectModel(name, aspects, actions, tuple(edges))


def _tools() -> list[ObjectModel]:
    return [_tool("awl"), _tool("screwdriver"), _tool("chisel", slide_from_beside=False)]


def _belief(models: list[ObjectModel], weights: dict[tuple[str, str], float]) -> Belief:
    return belief_from(models, weights)


def test_at_pregrasp_no_look_is_proposed() -> None:
    models = _tools()
    parked = _belief(models, {("awl", "parked"): 0.7, ("screwdriver", "parked"): 0.3})
    assert runnable_actions(parked, models) == ("look-left", "look-right", "slide-to-beside")
    beside = _belief(models, {("awl", "beside"): 0.7, ("screwdriver", "beside"): 0.3})
    assert runnable_actions(beside, models) == ("slide-to-pregrasp",)
    # Nothing has an edge out of pregrasp: every action comes back (none can run).
    at = _belief(models, {("awl", "pregrasp"): 0.9, ("screwdriver", "pregrasp"): 0.1})
    assert runnable_actions(at, models) == (
        "look-left",
        "look-right",
        "slide-to-beside",
        "slide-to-pregrasp",
    )


def test_when_the_likely_models_share_no_action_the_most_likely_decides() -> None:
    models = _tools()
    # chisel has no slide-to-pregrasp out of beside: no action runs in both, so the awl's.
    b = _belief(models, {("awl", "beside"): 0.8, ("chisel", "beside"): 0.2})
    assert most_likely_aspects(b, models)["awl"] == ("beside", pytest.approx(0.8))
    assert runnable_actions(b, models, min_model_p=0.05) == ("slide-to-pregrasp",)
    flipped = _belief(models, {("awl", "beside"): 0.2, ("chisel", "beside"): 0.8})
    assert runnable_actions(flipped, models) == (
        "look-left",
        "look-right",
        "slide-to-beside",
        "slide-to-pregrasp",
    )


def test_the_most_likely_model_decides_unless_others_are_asked_too() -> None:
    models = _tools()
    # awl believed parked (looks run), screwdriver believed at left (no look runs from there).
    b = _belief(models, {("awl", "parked"): 0.6, ("screwdriver", "left"): 0.4})
    # The worker asks the awl only: its looks run.
    assert runnable_actions(b, models) == ("look-left", "look-right", "slide-to-beside")
    # Asking every model with at least 5 %, a look the screwdriver cannot run is dropped.
    assert runnable_actions(b, models, min_model_p=0.05) == ("slide-to-beside",)
    # Over 40 % the screwdriver is not asked, and the awl's looks come back.
    assert runnable_actions(b, models, min_model_p=0.5) == (
        "look-left",
        "look-right",
        "slide-to-beside",
    )


@pytest.mark.parametrize("policy", ["entropy", "random", "pouct"])
def test_no_policy_proposes_an_action_that_cannot_run(policy: str) -> None:
    models = _tools()
    b = _belief(models, {("awl", "beside"): 0.5, ("screwdriver", "beside"): 0.5})
    for seed in range(8):
        d = choose_action(b, models, policy, seed=seed, pouct=PouctBudget(num_sims=100))
        assert d.action == "slide-to-pregrasp"
        assert set(d.candidates) == {"slide-to-pregrasp"}
    anything = {
        choose_action(b, models, "random", seed=s, only_runnable=False).action for s in range(30)
    }
    assert len(anything) > 1


def test_a_bad_min_model_p_names_the_field() -> None:
    models = _tools()
    with pytest.raises(InvalidValue) as e:
        runnable_actions(_belief(models, {("awl", "parked"): 1.0}), models, min_model_p=2.0)
    assert e.value.field == "min_model_p"
