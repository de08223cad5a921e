"""Only actions that can run from the believed aspect are proposed (decision 0045).

The models are shaped like the demo's stand tools: looks are defined from the parked arm only,
slides from their own sources, so at pregrasp a look would be "not run".
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    Belief,
    ObjectModel,
    PouctBudget,
    belief_from,
    choose_action,
    next_action,
)
from planner.belief import Joint, joint
from planner.examples import random_model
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


def test_the_most_likely_model_decides_as_the_worker_does() -> None:
    models = _tools()
    # awl believed beside (slide-to-pregrasp runs), chisel too (it has no such edge).
    b = _belief(models, {("awl", "beside"): 0.8, ("chisel", "beside"): 0.2})
    assert most_likely_aspects(b, models)["awl"] == ("beside", pytest.approx(0.8))
    assert runnable_actions(b, models) == ("slide-to-pregrasp",)
    # The chisel most likely: nothing runs from its beside, so every action comes back.
    flipped = _belief(models, {("awl", "beside"): 0.2, ("chisel", "beside"): 0.8})
    assert runnable_actions(flipped, models) == (
        "look-left",
        "look-right",
        "slide-to-beside",
        "slide-to-pregrasp",
    )
    # awl believed parked (looks run), screwdriver at left (no look would run from there).
    split = _belief(models, {("awl", "parked"): 0.6, ("screwdriver", "left"): 0.4})
    assert runnable_actions(split, models) == ("look-left", "look-right", "slide-to-beside")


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


def _entropy_bits(p: np.ndarray, model_of: np.ndarray) -> float:
    m = np.bincount(model_of, weights=p)
    m = m[m > 0.0]
    return float(max(-(m * np.log2(m)).sum(), 0.0))


def _ref_runnable(p: np.ndarray, j: Joint, defined: dict[str, set[int]]) -> list[str]:
    """The worker's test at belief p: actions with an edge out of the most likely model's most
    likely aspect (first on ties)."""
    masses = np.bincount(j.model_of, weights=p, minlength=len(j.model_names))
    own = [i for i in range(len(p)) if j.model_of[i] == int(np.argmax(masses))]
    at = max(own, key=lambda i: (p[i], -i))
    return [a for a in j.actions if at in defined[a]]


def _ref_value(p, j, defined, hit, other, depth):  # type: ignore[no-untyped-def]
    if depth == 0:
        return _entropy_bits(p, j.model_of)
    ok = _ref_runnable(p, j, defined)
    if not ok:  # nothing runs: the identification ends here
        return _entropy_bits(p, j.model_of)
    return min(_ref_score(p, j, a, defined, hit, other, depth) for a in ok)


def _ref_score(p, j, action, defined, hit, other, depth):  # type: ignore[no-untyped-def]
    predicted = j.transitions_t[action].toarray() @ p
    total = 0.0
    for z in range(len(j.labels)):
        joint_z = predicted * np.where(j.label_of == z, hit, other)
        p_z = float(joint_z.sum())
        if p_z > 0.0:
            total += p_z * _ref_value(joint_z / p_z, j, defined, hit, other, depth - 1)
    return total


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("horizon", [1, 2, 3])
def test_the_look_ahead_plans_with_runnable_actions_only(seed: int, horizon: int) -> None:
    """Against a reference that, at every depth, weighs only the actions the worker would run
    and ends where none would (the value is then the entropy there)."""
    rng = np.random.default_rng(500 + seed)
    models = [random_model(rng, f"m{i}", 4, 7, 3, labels=["r", "g", "b"]) for i in range(3)]
    hyps = [(m.name, a.name) for m in models for a in m.aspects]
    belief = belief_from(models, dict(zip(hyps, rng.random(len(hyps)) + 0.01, strict=True)))
    j = joint(belief, models)
    pos = {h: i for i, h in enumerate(j.hypotheses)}
    defined = {a: {pos[(m.name, e.source)] for m in models for e in m.edges if e.action == a}
               for a in j.actions}  # fmt: skip
    choice = next_action(belief, models, horizon, 0.1, only_runnable=True)
    root = _ref_runnable(belief.probabilities, j, defined) or list(j.actions)
    assert set(choice.candidates) == set(root)
    other = 0.1 / (len(j.labels) - 1)
    for a in root:
        ref = _ref_score(belief.probabilities, j, a, defined, 0.9, other, horizon)
        assert choice.candidates[a] == pytest.approx(ref, abs=1e-10), a
    # Without the rule, undefined actions are scored as staying put (a free look) at every depth.
    free = next_action(belief, models, horizon, 0.1)
    assert set(free.candidates) == set(j.actions)
