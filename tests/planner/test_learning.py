"""Learning ε_u and outcome statistics from trials."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from planner import (
    ActionEdge,
    InvalidValue,
    ObjectModel,
    UnknownAspect,
    UnknownEdge,
    outcome_distribution,
    plan,
    record_outcome,
    screwdriver_model,
)
from planner.learning import record_landing

BESIDE = "tool-in-view->hand-beside-tool:slide-to-beside"


def test_the_declared_bound_stays_until_three_observations() -> None:
    m = screwdriver_model()
    m = record_outcome(m, BESIDE, True, 0.004)
    m = record_outcome(m, BESIDE, False, 0.02)
    edge = m.edges[0]
    assert edge.error_bound_m == 0.015
    assert (edge.stats.successes, edge.stats.failures, edge.stats.errors_m) == (1, 1, (0.004, 0.02))
    m = record_outcome(m, BESIDE, True, 0.006)
    # q = 0.95 of three errors with the "higher" method is their maximum
    assert m.edges[0].error_bound_m == 0.02


def test_the_bound_is_the_quantile_of_observed_errors() -> None:
    rng = np.random.default_rng(11)
    errors = rng.uniform(0.001, 0.01, size=40)
    m = screwdriver_model()
    for e in errors:
        m = record_outcome(m, BESIDE, True, float(e), quantile=0.9)
    assert m.edges[0].error_bound_m == pytest.approx(np.quantile(errors, 0.9, method="higher"))
    assert m.edges[1] == screwdriver_model().edges[1]


def test_learning_tightens_the_bound_and_raises_success_probability() -> None:
    m = screwdriver_model()
    p0 = plan(m, "pregrasp", "funnel-slide-funnel", start="tool-in-view").success_probability
    bounds = [m.edges[0].error_bound_m]
    probs = [p0]
    rng = np.random.default_rng(5)
    for _ in range(20):
        m = record_outcome(m, BESIDE, True, float(rng.uniform(0.002, 0.006)))
        bounds.append(m.edges[0].error_bound_m)
        probs.append(
            plan(m, "pregrasp", "funnel-slide-funnel", start="tool-in-view").success_probability
        )
    assert bounds[-1] <= 0.006 < bounds[0]
    assert all(b <= 0.006 for b in bounds[3:])
    assert all(b > a for a, b in itertools.pairwise(probs))
    # the demonstration and 20 successes: (21 + 0.5) / (21 + 1) on the first hop, 0.75 after
    assert probs[-1] == pytest.approx(21.5 / 22 * 0.75)


def test_failures_lower_the_probability_of_landing() -> None:
    m = screwdriver_model()
    for _ in range(4):
        m = record_outcome(m, BESIDE, False, 0.03)
    # edge 1 + 0.5 against stay 4 + 0.5
    assert outcome_distribution(m, "tool-in-view", "slide-to-beside") == pytest.approx(
        {"hand-beside-tool": 0.25, "tool-in-view": 0.75}
    )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"error_m": -0.001}, "error_m"),
        ({"error_m": math.nan}, "error_m"),
        ({"error_m": math.inf}, "error_m"),
        ({"quantile": 1.5}, "quantile"),
        ({"quantile": -0.1}, "quantile"),
        ({"landed_in_roa": 1}, "landed_in_roa"),
    ],
)
def test_record_outcome_rejects_bad_values(kwargs: dict, field: str) -> None:
    args = {"landed_in_roa": True, "error_m": 0.001, "quantile": 0.95} | kwargs
    with pytest.raises(InvalidValue) as e:
        record_outcome(screwdriver_model(), BESIDE, **args)
    assert e.value.field == field


def test_record_outcome_rejects_an_unknown_edge() -> None:
    with pytest.raises(UnknownEdge) as e:
        record_outcome(screwdriver_model(), "a->b:c", True, 0.001)
    assert e.value.field == "edge_key"
    assert BESIDE in str(e.value)


# --- where a slide landed ---------------------------------------------------------------------

PREGRASP = "hand-beside-tool->pregrasp:slide-to-pregrasp"


def _edge(m: ObjectModel, key: str) -> ActionEdge:
    (edge,) = [e for e in m.edges if e.key == key]
    return edge


def test_a_landing_in_the_planned_target_is_a_success_of_the_planned_edge() -> None:
    m = record_landing(screwdriver_model(), BESIDE, "hand-beside-tool", 0.003)
    edge = m.edges[0]
    assert (edge.stats.successes, edge.stats.failures, edge.stats.errors_m) == (1, 0, (0.003,))
    assert len(m.edges) == 2


def test_a_landing_in_the_source_is_the_stay_category_and_adds_no_error() -> None:
    before = outcome_distribution(screwdriver_model(), "tool-in-view", "slide-to-beside")
    m = record_landing(screwdriver_model(), BESIDE, "tool-in-view", 0.01)
    edge = m.edges[0]
    assert (edge.stats.successes, edge.stats.failures, edge.stats.errors_m) == (0, 1, ())
    after = outcome_distribution(m, "tool-in-view", "slide-to-beside")
    assert after["tool-in-view"] > before["tool-in-view"]


def test_an_off_plan_landing_creates_the_edge_and_the_planner_sees_it() -> None:
    m0 = screwdriver_model()
    m = record_landing(m0, BESIDE, "pregrasp", 0.002)
    created = _edge(m, "tool-in-view->pregrasp:slide-to-beside")
    planned = _edge(m, BESIDE)
    assert created.stats.errors_m == (0.002,)
    assert created.error_bound_m == planned.error_bound_m
    assert planned.stats == m0.edges[0].stats
    dist = outcome_distribution(m, "tool-in-view", "slide-to-beside")
    assert set(dist) == {"hand-beside-tool", "pregrasp", "tool-in-view"}
    # One landing each way so far (the demonstration and this one): equal odds.
    assert math.isclose(dist["pregrasp"], dist["hand-beside-tool"])
    # A second off-plan landing adds to the created edge, not a third edge.
    m = record_landing(m, BESIDE, "pregrasp", None)
    assert len(m.edges) == 3
    created = _edge(m, "tool-in-view->pregrasp:slide-to-beside")
    assert created.stats.successes == 1
    dist = outcome_distribution(m, "tool-in-view", "slide-to-beside")
    assert dist["pregrasp"] > dist["hand-beside-tool"]
    p = plan(m, "pregrasp", "slide-slide", start="tool-in-view")
    assert [s.action for s in p.steps] == ["slide-to-beside"]


def test_a_landing_names_a_known_edge_and_aspect() -> None:
    with pytest.raises(UnknownEdge):
        record_landing(screwdriver_model(), "a->b:c", "pregrasp")
    with pytest.raises(UnknownAspect) as err:
        record_landing(screwdriver_model(), BESIDE, "nowhere")
    assert err.value.field == "landed_in"
    with pytest.raises(InvalidValue):
        record_landing(screwdriver_model(), BESIDE, "pregrasp", -1.0)
