"""Belief filtering against brute-force loops over hypotheses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import (
    Belief,
    CrossModelEdge,
    DuplicateName,
    InvalidValue,
    ObjectModel,
    UnexplainedObservation,
    UnknownAction,
    UnknownAspect,
    UnknownModel,
    belief_from,
    entropy_bits,
    model_entropy_bits,
    model_probabilities,
    most_likely,
    outcome_distribution,
    point_belief,
    predict,
    screwdriver_model,
    uniform_belief,
    update_appearance,
    update_likelihood,
)
from planner.examples import random_model

LABELS = ("red", "green", "blue")


def _models(seed: int, n_models: int = 3, n_aspects: int = 6) -> list[ObjectModel]:
    rng = np.random.default_rng(seed)
    return [
        random_model(rng, f"m{i}", n_aspects, 3 * n_aspects, 3, labels=LABELS)
        for i in range(n_models)
    ]


def _random_belief(models: list[ObjectModel], seed: int) -> Belief:
    rng = np.random.default_rng(seed)
    weights = {(m.name, a.name): float(rng.random()) for m in models for a in m.aspects}
    return belief_from(models, weights)


def _brute_predict(
    belief: Belief, models: list[ObjectModel], action: str, slip: float = 0.0
) -> dict:
    by_name = {m.name: m for m in models}
    out = {h: 0.0 for h in belief.hypotheses}
    for (m, a), p in zip(belief.hypotheses, belief.probabilities, strict=True):
        model = by_name[m]
        if action in {x.name for x in model.actions}:
            dist = outcome_distribution(model, a, action)
        else:
            dist = {a: 1.0}
        for target, q in dist.items():
            out[(m, target)] += p * q * (1.0 - slip)
        others = [x.name for x in model.aspects if x.name != a]
        for target in others:
            out[(m, target)] += p * slip / len(others)
    return out


def test_predict_matches_a_loop_over_hypotheses() -> None:
    models = _models(0)
    belief = _random_belief(models, 1)
    for action in ("a0", "a1", "a2"):
        got = predict(belief, models, action).as_dict()
        expected = _brute_predict(belief, models, action)
        for h in belief.hypotheses:
            assert got[h] == pytest.approx(expected[h], abs=1e-12)


@pytest.mark.parametrize("slip", [0.01, 0.05, 0.5])
def test_predict_with_slip_matches_a_loop_over_hypotheses(slip: float) -> None:
    models = _models(0)
    belief = _random_belief(models, 1)
    for action in ("a0", "a1", "a2"):
        got = predict(belief, models, action, slip=slip).as_dict()
        expected = _brute_predict(belief, models, action, slip)
        for h in belief.hypotheses:
            assert got[h] == pytest.approx(expected[h], abs=1e-12)


def test_slip_zero_is_the_learned_model_and_keeps_each_models_probability() -> None:
    models = _models(6)
    belief = _random_belief(models, 7)
    plain = predict(belief, models, "a1")
    assert np.array_equal(
        predict(belief, models, "a1", slip=0.0).probabilities, plain.probabilities
    )
    slipped = predict(belief, models, "a1", slip=0.2)
    for name, p in model_probabilities(plain).items():
        assert model_probabilities(slipped)[name] == pytest.approx(p, abs=1e-12)


def test_a_landing_the_model_cannot_predict_needs_the_slip_to_be_seen() -> None:
    # From certainty at tool-in-view, slide-to-beside names hand-beside-tool or a stay only; an
    # observation that clearly shows pregrasp cannot move a belief that gives it 0.
    sd = screwdriver_model()
    start = point_belief(sd, "tool-in-view")
    sees_pregrasp = {
        (sd.name, "tool-in-view"): math.exp(-6.0),
        (sd.name, "hand-beside-tool"): math.exp(-6.0),
        (sd.name, "pregrasp"): 1.0,
    }
    without = update_likelihood(predict(start, sd, "slide-to-beside"), sees_pregrasp)
    assert without.probability(sd.name, "pregrasp") == 0.0
    assert most_likely(without)[1] == "hand-beside-tool"
    with_slip = update_likelihood(predict(start, sd, "slide-to-beside", slip=0.05), sees_pregrasp)
    assert most_likely(with_slip)[1] == "pregrasp"


@pytest.mark.parametrize("slip", [-0.01, 1.5, math.nan])
def test_a_bad_slip_is_refused_naming_it(slip: float) -> None:
    sd = screwdriver_model()
    with pytest.raises(InvalidValue) as e:
        predict(uniform_belief(sd), sd, "servo", slip=slip)
    assert e.value.field == "slip"


def test_an_action_only_some_models_have_leaves_the_others_in_place() -> None:
    sd = screwdriver_model()
    other = _models(5, n_models=1)[0]
    belief = uniform_belief([sd, other])
    after = predict(belief, [sd, other], "servo").as_dict()
    for h, p in uniform_belief([sd, other]).as_dict().items():
        assert after[h] == pytest.approx(p)


def test_update_likelihood_matches_bayes_rule_by_hand() -> None:
    models = _models(2)
    belief = _random_belief(models, 3)
    rng = np.random.default_rng(4)
    lik = rng.random(len(belief.hypotheses)) * 7.0
    got = update_likelihood(belief, lik)
    unnorm = [p * q for p, q in zip(belief.probabilities, lik, strict=True)]
    total = sum(unnorm)
    np.testing.assert_allclose(got.probabilities, [u / total for u in unnorm], rtol=1e-12)


def test_update_likelihood_with_a_mapping_gives_missing_hypotheses_zero() -> None:
    sd = screwdriver_model()
    belief = uniform_belief(sd)
    got = update_likelihood(
        belief, {("screwdriver", "pregrasp"): 0.3, ("screwdriver", "tool-in-view"): 0.1}
    )
    assert got.as_dict() == pytest.approx(
        {
            ("screwdriver", "tool-in-view"): 0.25,
            ("screwdriver", "hand-beside-tool"): 0.0,
            ("screwdriver", "pregrasp"): 0.75,
        }
    )


def test_update_appearance_matches_the_sensor_model_by_hand() -> None:
    models = _models(6)
    belief = _random_belief(models, 7)
    delta = 0.2
    by_name = {m.name: m for m in models}
    labels = sorted({a.appearance for m in models for a in m.aspects})
    unnorm = {}
    for (m, a), p in zip(belief.hypotheses, belief.probabilities, strict=True):
        seen = by_name[m].aspect(a).appearance
        lik = 1 - delta if seen == "green" else delta / (len(labels) - 1)
        unnorm[(m, a)] = p * lik
    total = sum(unnorm.values())
    got = update_appearance(belief, models, "green", delta=delta).as_dict()
    for h, u in unnorm.items():
        assert got[h] == pytest.approx(u / total, abs=1e-12)


def test_the_screwdriver_belief_after_slide_and_look() -> None:
    sd = screwdriver_model()
    belief = predict(point_belief(sd, "tool-in-view"), sd, "slide-to-beside")
    assert belief.as_dict()[("screwdriver", "hand-beside-tool")] == pytest.approx(0.75)
    looked = update_appearance(belief, sd, "hand-beside", delta=0.1)
    # 0.75 * 0.9 against 0.25 * 0.05
    assert most_likely(looked) == ("screwdriver", "hand-beside-tool", pytest.approx(0.675 / 0.6875))


def test_entropies_in_bits() -> None:
    sd = screwdriver_model()
    other = _models(8, n_models=1, n_aspects=5)[0]
    belief = uniform_belief([sd, other])
    assert entropy_bits(belief) == pytest.approx(math.log2(8))
    # marginal 3/8, 5/8
    assert model_entropy_bits(belief) == pytest.approx(
        -(3 / 8) * math.log2(3 / 8) - (5 / 8) * math.log2(5 / 8)
    )
    assert model_probabilities(belief) == pytest.approx({"screwdriver": 3 / 8, other.name: 5 / 8})
    assert entropy_bits(point_belief(sd, "pregrasp")) == 0.0


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    steps=st.lists(
        st.one_of(
            st.sampled_from(["a0", "a1", "a2"]),
            st.sampled_from([f"look:{x}" for x in LABELS]),
        ),
        max_size=12,
    ),
    delta=st.floats(0.0, 0.9),
)
def test_beliefs_always_sum_to_one(seed: int, steps: list[str], delta: float) -> None:
    models = _models(seed % 50)
    belief = _random_belief(models, seed)
    for step in steps:
        if step.startswith("look:"):
            try:
                belief = update_appearance(belief, models, step[5:], delta=delta)
            except UnexplainedObservation:
                continue  # delta 0 and a label nothing likely shows: refused, not NaN
        else:
            belief = predict(belief, models, step)
        assert float(belief.probabilities.sum()) == pytest.approx(1.0, abs=1e-12)
        assert np.all(belief.probabilities >= 0.0)
        assert np.all(np.isfinite(belief.probabilities))


def test_an_observation_nothing_explains_is_refused_not_nan() -> None:
    sd = screwdriver_model()
    belief = point_belief(sd, "tool-in-view")
    with pytest.raises(UnexplainedObservation, match="observation: no aspect"):
        update_appearance(belief, sd, "pregrasp", delta=0.0)
    with pytest.raises(UnexplainedObservation):
        update_likelihood(belief, np.array([0.0, 1.0, 1.0]))
    with pytest.raises(UnexplainedObservation):
        update_likelihood(belief, np.zeros(3))


def test_a_label_no_model_has_names_the_known_labels() -> None:
    sd = screwdriver_model()
    with pytest.raises(InvalidValue) as e:
        update_appearance(uniform_belief(sd), sd, "wrench")
    assert e.value.field == "appearance"
    assert "hand-beside, pregrasp, tool" in str(e.value)


@pytest.mark.parametrize(
    ("likelihood", "field"),
    [
        (np.array([1.0, np.nan, 1.0]), "likelihood"),
        (np.array([1.0, np.inf, 1.0]), "likelihood"),
        (np.array([1.0, -0.5, 1.0]), "likelihood"),
        (np.array([1.0, 1.0]), "likelihood"),
        ({("screwdriver", "pregrasp"): float("nan")}, "likelihood[screwdriver/pregrasp]"),
    ],
)
def test_update_likelihood_rejects_bad_numbers(likelihood: object, field: str) -> None:
    with pytest.raises(InvalidValue) as e:
        update_likelihood(uniform_belief(screwdriver_model()), likelihood)  # type: ignore[arg-type]
    assert e.value.field == field


def test_update_likelihood_rejects_unknown_hypotheses() -> None:
    belief = uniform_belief(screwdriver_model())
    with pytest.raises(UnknownAspect) as e:
        update_likelihood(belief, {("screwdriver", "handle"): 1.0})
    assert e.value.field == "likelihood[screwdriver]" and "pregrasp" in str(e.value)
    with pytest.raises(UnknownModel) as e2:
        update_likelihood(belief, {("drill", "handle"): 1.0})
    assert e2.value.field == "likelihood" and "known: screwdriver" in str(e2.value)


def test_belief_construction_rejects_bad_input() -> None:
    h = (("m", "a"), ("m", "b"))
    with pytest.raises(InvalidValue, match="summing to 1"):
        Belief(h, np.array([0.5, 0.6]))
    with pytest.raises(InvalidValue, match="finite"):
        Belief(h, np.array([np.nan, 1.0]))
    with pytest.raises(InvalidValue, match=">= 0"):
        Belief(h, np.array([-0.5, 1.5]))
    with pytest.raises(InvalidValue, match=r"shape \(2,\)"):
        Belief(h, np.array([1.0]))
    with pytest.raises(DuplicateName) as e:
        Belief((("m", "a"), ("m", "a")), np.array([0.5, 0.5]))
    assert e.value.field == "belief.hypotheses" and e.value.name == "m/a"
    with pytest.raises(InvalidValue, match="pairs"):
        Belief(("ma", "mb", "c"), np.array([0.5, 0.25, 0.25]))  # type: ignore[arg-type]
    ok = Belief(h, np.array([0.25, 0.75]))
    with pytest.raises(ValueError, match="read-only"):
        ok.probabilities[0] = 1.0


def test_belief_from_rejects_bad_weights() -> None:
    sd = screwdriver_model()
    with pytest.raises(InvalidValue) as e:
        belief_from(sd, {("screwdriver", "pregrasp"): -1.0})
    assert e.value.field == "weights[screwdriver/pregrasp]"
    with pytest.raises(InvalidValue, match="at least one positive weight"):
        belief_from(sd, {("screwdriver", "pregrasp"): 0.0})
    with pytest.raises(UnknownAspect) as e2:
        belief_from(sd, {("screwdriver", "handle"): 1.0})
    assert e2.value.field == "weights"
    with pytest.raises(UnknownModel):
        belief_from(sd, {("drill", "handle"): 1.0})
    with pytest.raises(DuplicateName) as e3:
        uniform_belief([sd, screwdriver_model()])
    assert e3.value.field == "models" and e3.value.name == "screwdriver"


def test_predict_rejects_unknown_actions_and_models() -> None:
    sd = screwdriver_model()
    with pytest.raises(UnknownAction) as e:
        predict(uniform_belief(sd), sd, "twist")
    assert e.value.field == "action" and "known: servo, slide-to-beside, slide-to-pregrasp" in str(
        e.value
    )
    other = _models(9, n_models=1)[0]
    with pytest.raises(UnknownModel) as e2:
        predict(uniform_belief([sd, other]), [sd], "servo")
    assert e2.value.field == "belief.hypotheses"


def test_an_edge_into_another_models_aspect_is_a_cross_model_edge() -> None:
    sd = screwdriver_model()
    other = _models(10, n_models=1)[0]
    bad_edge = type(sd.edges[0])("pregrasp", "x0", "servo", 0.001)
    # A model cannot be built with such an edge; a hand-assembled one (as a store might
    # produce) is caught when a joint belief puts both models side by side.
    object.__setattr__(sd, "edges", (*sd.edges, bad_edge))
    with pytest.raises(CrossModelEdge) as e:
        predict(uniform_belief([sd, other]), [sd, other], "servo")
    assert e.value.field == "models[screwdriver].edges[pregrasp->x0:servo].target"
    assert "belongs to model 'm0'" in str(e.value)


def test_predict_and_update_follow_the_beliefs_own_hypothesis_order() -> None:
    models = _models(12)
    canonical = _random_belief(models, 13)
    order = np.random.default_rng(14).permutation(len(canonical.hypotheses))
    shuffled = Belief(tuple(canonical.hypotheses[i] for i in order), canonical.probabilities[order])
    for action in ("a0", "a2"):
        got = predict(shuffled, models, action).as_dict()
        want = _brute_predict(canonical, models, action)
        for h, p in want.items():
            assert got[h] == pytest.approx(p, abs=1e-12)
    looked = update_appearance(shuffled, models, "blue", delta=0.1).as_dict()
    for h, p in update_appearance(canonical, models, "blue", delta=0.1).as_dict().items():
        assert looked[h] == pytest.approx(p, abs=1e-12)


def test_a_belief_missing_aspects_of_a_model_cannot_be_predicted() -> None:
    sd = screwdriver_model()
    partial = Belief((("screwdriver", "tool-in-view"),), np.array([1.0]))
    with pytest.raises(InvalidValue) as e:
        predict(partial, sd, "slide-to-beside")
    assert e.value.field == "belief.hypotheses"
    assert "every aspect of each model" in str(e.value)
    stranger = Belief((("screwdriver", "handle"),), np.array([1.0]))
    with pytest.raises(UnknownAspect) as e2:
        predict(stranger, sd, "servo")
    assert e2.value.field == "belief.hypotheses[screwdriver]"
