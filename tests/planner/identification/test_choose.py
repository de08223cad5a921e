"""The three action choosers behind choose_action, and the stop test, on models whose right
choice is known."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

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
    PouctBudget,
    belief_from,
    choose_action,
    model_entropy_bits,
    should_stop,
    uniform_belief,
)
from planner.examples import random_model
from tests.planner.twins import twins


def _hidden_twins() -> list[ObjectModel]:
    """Twins whose colour shows only after "open" and then "probe": no single action informs."""
    actions = tuple(Action(a, ActionKind.SLIDE) for a in ("nudge", "open", "probe"))
    models = []
    for name, colour in (("A", "red"), ("B", "blue")):
        aspects = (
            Aspect("rest", 0.001, 0.01, "grey"),
            Aspect("opened", 0.001, 0.01, "grey"),
            Aspect("shown", 0.001, 0.01, colour),
            Aspect("nudged", 0.001, 0.01, "grey"),
        )
        edges = (
            ActionEdge("rest", "opened", "open", 0.001),
            ActionEdge("opened", "shown", "probe", 0.001),
            ActionEdge("rest", "nudged", "nudge", 0.001),
        )
        models.append(ObjectModel(name, aspects, actions, edges))
    return models


def _at_rest(models: list[ObjectModel]) -> Belief:
    return belief_from(models, {("A", "rest"): 1.0, ("B", "rest"): 1.0})


@pytest.mark.parametrize("horizon", [1, 2])
def test_the_entropy_policy_takes_the_action_that_separates_the_twins(horizon: int) -> None:
    models = twins(("nudge", "probe"))
    d = choose_action(_at_rest(models), models, "entropy", horizon=horizon)
    assert d.action == "probe"
    assert d.candidates["probe"] < d.candidates["nudge"]
    if horizon == 1:
        assert d.candidates["nudge"] == pytest.approx(1.0)
    assert d.expected_entropy_bits == pytest.approx(d.candidates["probe"])
    assert d.expected_entropy_bits is not None and d.expected_entropy_bits < 0.6
    assert d.model_entropy_bits == pytest.approx(1.0)
    assert d.stop is False
    assert d.decision_ms > 0.0 and d.simulations == 0


def test_only_a_two_step_look_ahead_sees_that_opening_first_pays() -> None:
    models = _hidden_twins()
    belief = _at_rest(models)
    one = choose_action(belief, models, "entropy", horizon=1, only_runnable=False)
    # One step ahead every action leaves a full bit: nothing to choose between.
    assert dict(one.candidates) == pytest.approx({"nudge": 1.0, "open": 1.0, "probe": 1.0})
    two = choose_action(belief, models, "entropy", only_runnable=False)  # default horizon 2
    assert two.action == "open"
    assert two.candidates["open"] < 0.9
    assert two.candidates["nudge"] == pytest.approx(1.0)
    assert two.candidates["probe"] == pytest.approx(1.0)
    # probe has no edge out of rest, so by default it is not even a candidate.
    runnable = choose_action(belief, models, "entropy")
    assert runnable.action == "open"
    assert set(runnable.candidates) == {"nudge", "open"}


@pytest.mark.parametrize("seed", range(5))
def test_pouct_also_prefers_the_separating_action(seed: int) -> None:
    # A sampled search: with 1000 simulations 2 of 20 seeds still chose "nudge" here, with 3000
    # none did, so the test gives it 3000.
    models = twins(("nudge", "probe"))
    d = choose_action(_at_rest(models), models, "pouct", seed=seed, pouct=PouctBudget(3000))
    assert d.action == "probe"
    assert d.candidates["probe"] > d.candidates["nudge"]
    assert d.expected_entropy_bits is None
    assert d.simulations == 3000


def test_pouct_is_repeatable_for_a_seed() -> None:
    rng = np.random.default_rng(3)
    models = [random_model(rng, f"m{i}", 4, 8, 3, labels=["r", "g", "b"]) for i in range(3)]
    belief = uniform_belief(models)
    budget = PouctBudget(200)
    a = choose_action(belief, models, "pouct", seed=11, pouct=budget)
    b = choose_action(belief, models, "pouct", seed=11, pouct=budget)
    assert dict(a.candidates) == dict(b.candidates)
    assert a.action == b.action


def test_pouct_stops_searching_at_its_time_bound() -> None:
    models = twins(("nudge", "probe"))
    budget = PouctBudget(num_sims=10**7, max_time_s=0.05)
    d = choose_action(_at_rest(models), models, "pouct", seed=0, pouct=budget)
    assert 0 < d.simulations < 10**7
    # The bound is checked between chunks of 50 simulations, which take milliseconds here.
    assert d.decision_ms < 1000.0


def test_the_random_policy_is_seeded_and_scores_every_action_equally() -> None:
    models = twins(("nudge", "probe"))
    belief = _at_rest(models)
    draws = [choose_action(belief, models, "random", seed=s).action for s in range(30)]
    assert set(draws) == {"nudge", "probe"}
    assert draws == [choose_action(belief, models, "random", seed=s).action for s in range(30)]
    d = choose_action(belief, models, "random", seed=0)
    assert dict(d.candidates) == {"nudge": 0.5, "probe": 0.5}
    assert d.expected_entropy_bits is None


def test_the_stop_test_compares_the_model_entropy_with_its_threshold() -> None:
    models = twins(("nudge", "probe"))
    sure = belief_from(models, {("A", "rest"): 0.99, ("B", "rest"): 0.01})
    assert model_entropy_bits(sure) < 0.2
    assert should_stop(sure) is True
    assert should_stop(sure, stop_entropy_bits=0.05) is False
    assert should_stop(_at_rest(models)) is False
    assert choose_action(sure, models, "entropy").stop is True
    # The threshold is strict: a belief at exactly that entropy goes on.
    assert should_stop(_at_rest(models), stop_entropy_bits=1.0) is False


@pytest.mark.parametrize(
    ("kwargs", "field", "says"),
    [
        ({"policy": "greedy"}, "policy", "one of entropy, random, pouct"),
        ({"horizon": 0}, "horizon", "from 1"),
        ({"stop_entropy_bits": -0.1}, "stop_entropy_bits", ">= 0"),
        ({"stop_entropy_bits": math.nan}, "stop_entropy_bits", ">= 0"),
        ({"delta": 2.0}, "delta", ""),
    ],
)
def test_bad_arguments_name_the_field(kwargs: dict, field: str, says: str) -> None:
    models = twins(("nudge", "probe"))
    with pytest.raises(InvalidValue) as e:
        choose_action(uniform_belief(models), models, **kwargs)
    assert e.value.field == field
    assert says in str(e.value)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"num_sims": 0}, "pouct.num_sims"),
        ({"max_time_s": 0.0}, "pouct.max_time_s"),
        ({"max_depth": 0}, "pouct.max_depth"),
        ({"discount": 0.0}, "pouct.discount"),
    ],
)
def test_a_bad_pouct_budget_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(InvalidValue) as e:
        PouctBudget(**kwargs)
    assert e.value.field == field


def test_pouct_searches_in_parallel_threads_stay_repeatable() -> None:
    models = twins(("nudge", "probe"))
    belief = uniform_belief(models)
    budget = PouctBudget(300)
    alone = {
        s: dict(choose_action(belief, models, "pouct", seed=s, pouct=budget).candidates)
        for s in range(4)
    }
    with ThreadPoolExecutor(max_workers=4) as pool:
        runs = pool.map(
            lambda s: (
                s,
                dict(choose_action(belief, models, "pouct", seed=s, pouct=budget).candidates),
            ),
            range(4),
        )
        together = dict(runs)
    assert together == alone
