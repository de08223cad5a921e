"""Outcome distributions against the Dirichlet formula written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    ObjectModel,
    OutcomeStats,
    UnknownAction,
    UnknownAspect,
    outcome_distribution,
    screwdriver_model,
)
from planner.examples import random_model
from planner.transition import compile_model, outcome_probabilities


def _two_edge_model() -> ObjectModel:
    aspects = tuple(Aspect(n, 0.001, 0.01, n) for n in ("a", "b", "c"))
    return ObjectModel(
        "m",
        aspects,
        (Action("go", ActionKind.SLIDE), Action("idle", ActionKind.SLIDE)),
        (
            ActionEdge("a", "b", "go", 0.01, OutcomeStats(successes=3, failures=2)),
            ActionEdge("a", "c", "go", 0.01, OutcomeStats(successes=0, failures=1)),
        ),
    )


def test_outcome_distribution_is_the_dirichlet_posterior_mean() -> None:
    # counts: b = 1 + 3, c = 1 + 0, stay = 2 + 1; alpha 0.5 each; total 8 + 1.5 = 9.5
    dist = outcome_distribution(_two_edge_model(), "a", "go")
    assert dist == pytest.approx({"b": 4.5 / 9.5, "c": 1.5 / 9.5, "a": 3.5 / 9.5})


def test_a_fresh_demonstrated_edge_has_probability_three_quarters() -> None:
    # one demonstrated success (1 + 0.5) against an empty stay category (0 + 0.5)
    dist = outcome_distribution(screwdriver_model(), "tool-in-view", "slide-to-beside")
    assert dist == pytest.approx({"hand-beside-tool": 0.75, "tool-in-view": 0.25})


def test_an_action_without_an_edge_here_leaves_the_aspect_in_place() -> None:
    assert outcome_distribution(_two_edge_model(), "b", "go") == {"b": 1.0}
    assert outcome_distribution(_two_edge_model(), "a", "idle") == {"a": 1.0}


def test_a_self_loop_adds_to_the_stay_category() -> None:
    model = ObjectModel(
        "m",
        (Aspect("a", 0.001, 0.01, "a"), Aspect("b", 0.001, 0.01, "b")),
        (Action("go", ActionKind.SLIDE),),
        (ActionEdge("a", "a", "go", 0.01), ActionEdge("a", "b", "go", 0.01)),
    )
    # counts a->a 1, a->b 1, stay 0: (1.5 + 0.5) / 3.5 stays, 1.5 / 3.5 moves
    assert outcome_distribution(model, "a", "go") == pytest.approx({"a": 2 / 3.5, "b": 1.5 / 3.5})


def test_outcome_distribution_rejects_unknown_names() -> None:
    with pytest.raises(UnknownAspect) as e:
        outcome_distribution(_two_edge_model(), "z", "go")
    assert e.value.field == "source" and "known: a, b, c" in str(e.value)
    with pytest.raises(UnknownAction) as e2:
        outcome_distribution(_two_edge_model(), "a", "jump")
    assert e2.value.field == "action" and "known: go, idle" in str(e2.value)


def test_compiled_rows_match_outcome_distribution_on_a_random_model() -> None:
    model = random_model(np.random.default_rng(3), "r", 12, 60, 3)
    cm = compile_model(model)
    for action in ("a0", "a1", "a2"):
        dense = cm.transitions[action].toarray()
        np.testing.assert_allclose(dense.sum(axis=1), 1.0)
        for i, source in enumerate(cm.aspect_names):
            expected = np.zeros(len(cm.aspect_names))
            for target, p in outcome_distribution(model, source, action).items():
                expected[cm.index[target]] += p
            np.testing.assert_allclose(dense[i], expected, atol=1e-15)


def test_outcome_probabilities_match_each_edge() -> None:
    model = random_model(np.random.default_rng(4), "r", 8, 30, 2)
    probs = outcome_probabilities(model)
    for e, p in zip(model.edges, probs, strict=True):
        if e.source != e.target:
            assert p == pytest.approx(outcome_distribution(model, e.source, e.action)[e.target])


def test_the_compiled_model_is_cached_by_identity() -> None:
    model = screwdriver_model()
    assert compile_model(model) is compile_model(model)
    assert compile_model(screwdriver_model()) is not compile_model(model)
