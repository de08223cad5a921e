"""The cost-aware entropy policy: the most expected entropy removed per second of robot time.

Checked against a straightforward reference (one belief, one action, one label at a time, the
per-look sensor), on a hand-built choice between a cheap partial look and a dear decisive one,
and against the cost-blind policy, which it must equal when every action costs the same.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import (
    Action,
    ActionEdge,
    ActionKind,
    Aspect,
    Belief,
    InvalidValue,
    ObjectModel,
    OutcomeStats,
    belief_from,
    next_action,
    uniform_belief,
)
from planner.active import UNPRICED_COST_S
from planner.belief import joint
from planner.enums import Policy
from planner.examples import random_model
from planner.identification import choose_action
from planner.identification.costs import action_costs_s
from planner.model import DEFAULT_COST_S


def _entropy_bits(p: np.ndarray, model_of: np.ndarray) -> float:
    m = np.bincount(model_of, weights=p)
    m = m[m > 0.0]
    return float(max(-(m * np.log2(m)).sum(), 0.0))


def _ref_value(p, j, hit, other, costs, depth):  # type: ignore[no-untyped-def]
    """(V, C) of belief p: the path of the largest gain per second (first in name order)."""
    if depth == 0:
        return _entropy_bits(p, j.model_of), 0.0
    h = _entropy_bits(p, j.model_of)
    best = None
    for a in j.actions:
        v, c = _ref_score(p, j, a, hit, other, costs, depth)
        rate = max(h - v, 0.0) / c
        if best is None or rate > best[0]:
            best = (rate, v, c)
    assert best is not None
    return best[1], best[2]


def _ref_score(p, j, action, hit, other, costs, depth):  # type: ignore[no-untyped-def]
    predicted = j.transitions_t[action].toarray() @ p
    value, cost = 0.0, costs[action]
    for z in range(len(j.labels)):
        joint_z = predicted * np.where(j.label_of == z, hit, other)
        p_z = float(joint_z.sum())
        if p_z == 0.0:
            continue
        v, c = _ref_value(joint_z / p_z, j, hit, other, costs, depth - 1)
        value += p_z * v
        cost += p_z * c
    return value, cost


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("horizon", [1, 2])
def test_the_cost_aware_look_ahead_matches_the_reference(seed: int, horizon: int) -> None:
    rng = np.random.default_rng(300 + seed)
    models = [
        random_model(rng, f"m{i}", 4, 10, 3, labels=["r", "g", "b"], max_count=3) for i in range(3)
    ]
    belief = uniform_belief(models)
    costs = {f"a{i}": float(c) for i, c in enumerate(rng.uniform(0.5, 8.0, size=3))}
    choice = next_action(belief, models, horizon, 0.1, costs_s=costs)
    j = joint(belief, models)
    other = 0.1 / (len(j.labels) - 1)
    h = _entropy_bits(belief.probabilities, j.model_of)
    rates = {}
    for a in j.actions:
        v, c = _ref_score(belief.probabilities, j, a, 0.9, other, costs, horizon)
        assert choice.candidates[a] == pytest.approx(v, abs=1e-10)
        rates[a] = max(h - v, 0.0) / c
    assert choice.gain_rates_bits_per_s is not None
    assert dict(choice.gain_rates_bits_per_s) == pytest.approx(rates, abs=1e-10)
    assert choice.action == max(sorted(rates), key=rates.__getitem__)


def _cheap_and_dear() -> list[ObjectModel]:
    """A, B, C at "home" (alike). glance (cheap) shows a view that tells A from B and C;
    inspect (dear) shows one that tells all three apart."""
    stats = OutcomeStats(successes=8)
    edges = (
        ActionEdge("home", "side", "glance", 0.001, stats),
        ActionEdge("home", "tip", "inspect", 0.001, stats),
    )
    actions = (Action("glance", ActionKind.SLIDE), Action("inspect", ActionKind.SLIDE))
    out = []
    for name, side in (("A", "plain"), ("B", "ribbed"), ("C", "ribbed")):
        aspects = (
            Aspect("home", 0.001, 0.0, "tool"),
            Aspect("side", 0.001, 0.0, side),
            Aspect("tip", 0.001, 0.0, f"tip-{name}"),
        )
        out.append(ObjectModel(name, aspects, actions, edges))
    return out


def test_a_dear_decisive_action_gives_way_to_a_cheap_partial_one() -> None:
    models = _cheap_and_dear()
    belief = belief_from(models, {(m.name, "home"): 1.0 for m in models})
    blind = next_action(belief, models, horizon=1)
    assert blind.action == "inspect"  # it removes the most entropy
    aware = next_action(belief, models, horizon=1, costs_s={"glance": 1.0, "inspect": 10.0})
    assert aware.action == "glance"
    assert aware.expected_cost_s == 1.0
    assert aware.gain_rates_bits_per_s is not None
    assert aware.gain_rates_bits_per_s["glance"] > aware.gain_rates_bits_per_s["inspect"]
    # When inspecting costs only a little more, its larger gain pays for it.
    fair = next_action(belief, models, horizon=1, costs_s={"glance": 1.0, "inspect": 1.5})
    assert fair.action == "inspect"


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("horizon", [1, 2])
def test_equal_costs_choose_as_the_cost_blind_policy(seed: int, horizon: int) -> None:
    """Every look-ahead path has `horizon` actions, so equal costs rank as entropy alone does."""
    rng = np.random.default_rng(400 + seed)
    models = [random_model(rng, f"m{i}", 5, 12, 4, labels=["r", "g", "b"]) for i in range(4)]
    belief = uniform_belief(models)
    blind = next_action(belief, models, horizon, 0.1)
    aware = next_action(belief, models, horizon, 0.1, costs_s={f"a{i}": 3.0 for i in range(4)})
    assert aware.action == blind.action
    assert dict(aware.candidates) == pytest.approx(dict(blind.candidates), abs=1e-12)
    assert aware.expected_cost_s == pytest.approx(3.0 * horizon)


def test_choose_action_passes_costs_and_says_what_its_scores_mean() -> None:
    models = _cheap_and_dear()
    belief = belief_from(models, {(m.name, "home"): 1.0 for m in models})
    costs = {"glance": 1.0, "inspect": 10.0}
    d = choose_action(belief, models, Policy.ENTROPY, horizon=1, costs_s=costs, cost_aware=True)
    assert d.action == "glance"
    assert d.score == "entropy_gain_bits_per_s"
    assert d.expected_cost_s == 1.0
    blind = choose_action(belief, models, Policy.ENTROPY, horizon=1, costs_s=costs)
    assert blind.action == "inspect"
    assert blind.score == "expected_model_entropy_bits"
    assert blind.expected_cost_s is None


@pytest.mark.parametrize(
    ("costs", "field"),
    [
        ({"glance": 0.0}, "costs_s[glance]"),
        ({"glance": -1.0}, "costs_s[glance]"),
        ({"glance": math.nan}, "costs_s[glance]"),
        ({"glance": True}, "costs_s[glance]"),
        ({"fly": 1.0}, "costs_s[fly]"),
    ],
)
def test_bad_costs_name_the_action(costs: dict, field: str) -> None:
    models = _cheap_and_dear()
    with pytest.raises(InvalidValue) as e:
        next_action(uniform_belief(models), models, costs_s=costs)
    assert e.value.field == field


def test_an_action_the_costs_do_not_name_costs_the_default() -> None:
    models = _cheap_and_dear()
    belief: Belief = belief_from(models, {(m.name, "home"): 1.0 for m in models})
    one = next_action(belief, models, costs_s={"glance": UNPRICED_COST_S})
    assert one.expected_cost_s == UNPRICED_COST_S
    assert next_action(belief, models, costs_s={}).action == one.action


class _Timed(Action):
    """An action that carries its own time cost, as the models' actions will (time_cost_s)."""

    @property
    def time_cost_s(self) -> float:
        return 4.0 if self.name == "inspect" else 0.5


def test_the_models_own_costs_are_used_and_the_largest_wins() -> None:
    plain = _cheap_and_dear()
    slide_s = DEFAULT_COST_S[ActionKind.SLIDE]  # plain actions cost their kind's default
    assert action_costs_s(plain) == {"glance": slide_s, "inspect": slide_s}
    timed = ObjectModel(
        "D",
        plain[0].aspects,
        tuple(_Timed(a.name, a.kind) for a in plain[0].actions),
        plain[0].edges,
    )
    assert action_costs_s([*plain[1:], timed]) == {"glance": slide_s, "inspect": 4.0}
    assert action_costs_s([timed]) == {"glance": 0.5, "inspect": 4.0}
