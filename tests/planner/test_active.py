"""Active identification against a brute-force expectimin over actions and labels, under the
per-look sensor (every look a fresh δ-model label: planner.update_appearance is its filter)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import (
    Belief,
    InvalidValue,
    ObjectModel,
    UnexplainedObservation,
    belief_from,
    model_entropy_bits,
    next_action,
    predict,
    random_action,
    uniform_belief,
    update_appearance,
)
from planner.examples import random_model
from tests.planner.twins import twins


def _brute_value(belief: Belief, models: list[ObjectModel], depth: int, delta: float) -> float:
    if depth == 0:
        return model_entropy_bits(belief)
    labels = sorted({a.appearance for m in models for a in m.aspects})
    actions = sorted({a.name for m in models for a in m.actions})
    return min(_brute_score(belief, models, a, depth, delta, labels) for a in actions)


def _brute_score(
    belief: Belief,
    models: list[ObjectModel],
    action: str,
    depth: int,
    delta: float,
    labels: list[str],
) -> float:
    by_name = {m.name: m for m in models}
    predicted = predict(belief, models, action)
    total = 0.0
    for label in labels:
        p_z = 0.0
        for (m, a), p in zip(predicted.hypotheses, predicted.probabilities, strict=True):
            seen = by_name[m].aspect(a).appearance
            p_z += p * (1 - delta if seen == label else delta / (len(labels) - 1))
        if p_z == 0.0:
            continue
        try:
            posterior = update_appearance(predicted, models, label, delta=delta)
        except UnexplainedObservation:
            continue
        total += p_z * _brute_value(posterior, models, depth - 1, delta)
    return total


def test_next_action_picks_the_only_action_that_tells_the_twins_apart() -> None:
    models = twins()
    belief = belief_from(models, {("A", "rest"): 1.0, ("B", "rest"): 1.0})
    choice = next_action(belief, models, delta=0.1, sensor="per-look")
    assert choice.action == "probe"
    # nudge only ever shows grey: still one bit. probe lands with P 0.75 in each twin (0.375 of
    # the belief per twin, 0.125 left at rest); delta 0.1 over three labels: 0.9 right, 0.05 each
    # wrong. Red is seen with 0.375 * 0.9 + 0.625 * 0.05 and then says A with the odds below;
    # blue mirrors it; grey leaves the twins at one bit.
    assert choice.candidates["nudge"] == pytest.approx(1.0)
    p_red = 0.375 * 0.9 + 0.625 * 0.05
    a_if_red = (0.375 * 0.9 + 0.125 * 0.05) / p_red
    h_if_red = -a_if_red * math.log2(a_if_red) - (1 - a_if_red) * math.log2(1 - a_if_red)
    assert choice.expected_entropy_bits == pytest.approx(2 * p_red * h_if_red + (1 - 2 * p_red))
    assert choice.expected_entropy_bits == pytest.approx(0.5262, abs=1e-4)
    labels = ["blue", "grey", "red"]
    for action in ("nudge", "probe"):
        assert choice.candidates[action] == pytest.approx(
            _brute_score(belief, models, action, 1, 0.1, labels), abs=1e-12
        )


@pytest.mark.parametrize("horizon", [1, 2])
def test_next_action_matches_brute_force_expectimin(horizon: int) -> None:
    rng = np.random.default_rng(21)
    models = [
        random_model(rng, f"m{i}", 4, 8, 3, labels=["r", "g", "b"], max_count=2) for i in range(3)
    ]
    belief = uniform_belief(models)
    choice = next_action(belief, models, horizon=horizon, delta=0.15, sensor="per-look")
    labels = sorted({a.appearance for m in models for a in m.aspects})
    for action, bits in choice.candidates.items():
        expected = _brute_score(belief, models, action, horizon, 0.15, labels)
        assert bits == pytest.approx(expected, abs=1e-10)
    assert choice.expected_entropy_bits == min(choice.candidates.values())


@pytest.mark.parametrize("seed", [8, 9, 10])
def test_a_longer_horizon_never_expects_more_entropy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    models = [random_model(rng, f"m{i}", 5, 10, 3, labels=["r", "g"]) for i in range(4)]
    belief = uniform_belief(models)
    one = next_action(belief, models, horizon=1).expected_entropy_bits
    two = next_action(belief, models, horizon=2).expected_entropy_bits
    assert two <= one + 1e-12 <= math.log2(4) + 1e-12


def test_random_action_is_seeded_and_covers_the_actions() -> None:
    models = twins()
    belief = uniform_belief(models)
    draws = [random_action(belief, models, np.random.default_rng(s)) for s in range(40)]
    assert set(draws) == {"nudge", "probe"}
    again = [random_action(belief, models, np.random.default_rng(s)) for s in range(40)]
    assert draws == again


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"horizon": 0}, "horizon"),
        ({"horizon": 9}, "horizon"),
        ({"horizon": True}, "horizon"),
        ({"delta": 1.5}, "delta"),
        ({"delta": float("nan")}, "delta"),
    ],
)
def test_next_action_rejects_bad_arguments(kwargs: dict, field: str) -> None:
    models = twins()
    with pytest.raises(InvalidValue) as e:
        next_action(uniform_belief(models), models, **kwargs)
    assert e.value.field == field


def test_models_with_a_single_label_give_no_information() -> None:
    rng = np.random.default_rng(30)
    models = [random_model(rng, f"m{i}", 4, 8, 2, labels=["grey"]) for i in range(3)]
    belief = belief_from(models, {("m0", "x0"): 2.0, ("m1", "x1"): 1.0, ("m2", "x2"): 1.0})
    choice = next_action(belief, models, horizon=2, sensor="per-look")
    for bits in choice.candidates.values():
        assert bits == pytest.approx(model_entropy_bits(belief), abs=1e-12)


def test_a_horizon_too_large_for_the_belief_is_refused_with_the_feasible_one() -> None:
    rng = np.random.default_rng(31)
    models = [random_model(rng, f"m{i}", 1000, 100, 2) for i in range(3)]
    with pytest.raises(InvalidValue) as e:
        next_action(uniform_belief(models), models, horizon=4)
    assert e.value.field == "horizon"
    assert "at most 2 for 3000 hypotheses and 3000 labels" in str(e.value)
