"""Active identification against a brute-force expectimin over actions and labels, under the
per-look sensor (every look a fresh δ-model label: planner.update_appearance is its filter).

The batched look-ahead of planner.active against a straightforward one: one belief, one
action and one label at a time, every label expanded, for both sensor models.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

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
    UnexplainedObservation,
    active,
    belief_from,
    model_entropy_bits,
    next_action,
    predict,
    random_action,
    uniform_belief,
    update_appearance,
)
from planner.belief import joint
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


def _model_entropy(p: np.ndarray, model_of: np.ndarray) -> float:
    mass = np.bincount(model_of, weights=p)
    mass = mass[mass > 0.0]
    return max(0.0, float(-np.sum(mass * np.log2(mass))))


def _given_model(p: np.ndarray, model_of: np.ndarray) -> np.ndarray:
    mass = np.bincount(model_of, weights=p)[model_of]
    return np.divide(p, mass, out=np.zeros_like(p), where=mass > 0.0)


def _ref_value(p, seen, j, hit, other, depth) -> float:  # type: ignore[no-untyped-def]
    if depth == 0:
        return _model_entropy(p, j.model_of)
    return min(_ref_score(p, seen, j, a, hit, other, depth) for a in j.actions)


def _ref_score(p, seen, j, action, hit, other, depth) -> float:  # type: ignore[no-untyped-def]
    """E_z[V_{depth-1}] after `action` from belief p; seen None means the per-look sensor."""
    t = j.transitions_t[action]  # a dense (N, N) array here: see _reference
    predicted = t @ p
    if seen is None:
        fresh, repeat = predicted, np.zeros_like(predicted)
    else:
        stayed = np.diagonal(t) * p
        fresh = np.maximum(predicted - stayed, 0.0) * (1.0 - seen)
        repeat = predicted - fresh
    total = 0.0
    outcomes = [fresh * np.where(j.label_of == z, hit, other) for z in range(len(j.label_names))]
    for joint_z in [*outcomes, repeat]:
        p_z = float(joint_z.sum())
        if p_z == 0.0:
            continue
        post = joint_z / p_z
        child_seen = None if seen is None else np.maximum(seen, _given_model(post, j.model_of))
        total += p_z * _ref_value(post, child_seen, j, hit, other, depth - 1)
    return total


def _reference(belief: Belief, models, horizon, delta, sensor, history=()):  # type: ignore[no-untyped-def]
    full = joint(belief, models)
    j = SimpleNamespace(
        actions=full.actions,
        label_names=full.labels,
        label_of=full.label_of,
        model_of=full.model_of,
        transitions_t={a: t.toarray() for a, t in full.transitions_t.items()},
    )
    k = len(full.labels)
    hit, other = (1.0 - delta, delta / (k - 1)) if k > 1 else (1.0, 0.0)
    seen = None
    if sensor == "per-view":
        seen = np.max(
            [_given_model(b.probabilities, j.model_of) for b in (belief, *history)], axis=0
        )
    return {a: _ref_score(belief.probabilities, seen, j, a, hit, other, horizon) for a in j.actions}


def _random_belief(models: list[ObjectModel], rng: np.random.Generator) -> Belief:
    """A belief with some exact zeros, so zero-probability branches occur."""
    hyps = [(m.name, a.name) for m in models for a in m.aspects]
    w = rng.random(len(hyps)) * (rng.random(len(hyps)) < 0.6)
    w[0] += 0.1
    return belief_from(models, dict(zip(hyps, w, strict=True)))


def _check_same(belief, models, horizon, delta, sensor, history=()) -> None:  # type: ignore[no-untyped-def]
    choice = next_action(belief, models, horizon, delta, sensor=sensor, history=history)
    ref = _reference(belief, models, horizon, delta, sensor, history)
    for action, bits in ref.items():
        assert choice.candidates[action] == pytest.approx(bits, abs=1e-12), action
    best = min(ref.values())
    tied = [a for a in sorted(ref) if ref[a] <= best + 1e-9]
    assert choice.action in tied
    if len(tied) == 1:
        assert choice.action == tied[0]


@pytest.mark.parametrize("sensor", ["per-view", "per-look"])
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("horizon", [1, 2, 3])
def test_the_batched_look_ahead_matches_the_reference(sensor: str, seed: int, horizon: int) -> None:
    rng = np.random.default_rng(100 + seed)
    labels = ["r", "g", "b", "w"][: 2 + seed % 3]
    models = [random_model(rng, f"m{i}", 4, 10, 3, labels=labels, max_count=3) for i in range(3)]
    belief = uniform_belief(models) if seed % 2 else _random_belief(models, rng)
    _check_same(belief, models, horizon, 0.05 + 0.05 * seed, sensor)


@pytest.mark.slow
@pytest.mark.parametrize("sensor", ["per-view", "per-look"])
def test_the_look_ahead_matches_the_reference_at_the_library_size(sensor: str) -> None:
    """6 models of 7 aspects, 10 shared actions, labels mostly per model (as in the library);
    slow because the reference expands every label one at a time (~15 s each)."""
    rng = np.random.default_rng(5)
    models = []
    for i in range(6):
        own = [f"o{i}-{k}" for k in range(5)] + ["shared-a", "shared-b"]
        models.append(random_model(rng, f"m{i}", 7, 30, 10, labels=own, max_count=4))
    belief = update_appearance(uniform_belief(models), models, "shared-a", 0.1)
    history = (uniform_belief(models),)
    _check_same(belief, models, 2, 0.1, sensor, history)
    after = update_appearance(predict(belief, models, "a3"), models, "o2-1", 0.1)
    _check_same(after, models, 2, 0.1, sensor, (*history, belief))


@pytest.mark.parametrize("sensor", ["per-view", "per-look"])
def test_the_look_ahead_matches_the_reference_with_own_labels_and_a_history(sensor: str) -> None:
    """The library's shape, smaller: labels mostly per model, a belief two steps in."""
    rng = np.random.default_rng(6)
    models = []
    for i in range(4):
        own = [f"o{i}-{k}" for k in range(3)] + ["shared"]
        models.append(random_model(rng, f"m{i}", 5, 14, 5, labels=own, max_count=4))
    first = update_appearance(uniform_belief(models), models, "shared", 0.1)
    second = update_appearance(predict(first, models, "a2"), models, "o1-0", 0.1)
    _check_same(second, models, 2, 0.1, sensor, (uniform_belief(models), first))


def test_chunked_batches_give_the_same_scores(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(7)
    models = [random_model(rng, f"m{i}", 5, 12, 3, labels=["r", "g", "b"]) for i in range(3)]
    belief = _random_belief(models, rng)
    whole = next_action(belief, models, horizon=3)
    monkeypatch.setattr(active, "CHUNK_VALUES", 50)
    chunked = next_action(belief, models, horizon=3)
    for action, bits in whole.candidates.items():
        assert chunked.candidates[action] == pytest.approx(bits, abs=1e-12)
    assert chunked.action == whole.action


def test_a_single_label_model_set_matches_the_reference() -> None:
    """Per look, one label tells nothing; per view, "repeat" still says whether a look moved."""
    rng = np.random.default_rng(8)
    models = [random_model(rng, f"m{i}", 4, 8, 2, labels=["grey"]) for i in range(3)]
    belief = _random_belief(models, rng)
    for sensor in ("per-view", "per-look"):
        _check_same(belief, models, 2, 0.1, sensor)
    per_look = next_action(belief, models, horizon=2, sensor="per-look")
    for bits in per_look.candidates.values():
        assert bits == pytest.approx(model_entropy_bits(belief), abs=1e-12)


def test_bad_sensor_and_history_name_the_field() -> None:
    rng = np.random.default_rng(9)
    models = [random_model(rng, f"m{i}", 3, 5, 2, labels=["r", "g"]) for i in range(2)]
    other = [random_model(rng, f"n{i}", 3, 5, 2, labels=["r", "g"]) for i in range(2)]
    with pytest.raises(InvalidValue) as e:
        next_action(uniform_belief(models), models, sensor="per-frame")  # type: ignore[arg-type]
    assert e.value.field == "sensor"
    assert "per-view" in str(e.value)
    with pytest.raises(InvalidValue) as e:
        next_action(uniform_belief(models), models, history=(uniform_belief(other),))
    assert e.value.field == "history[0]"


def _view_twins(telling: tuple[str, ...] = ("above",)) -> list[ObjectModel]:
    """Two tools alike from every view but the `telling` ones (each twin its own label there).

    Views as the library builds them: each look reaches its view from home and from every other
    view; look-ahead goes home from any view; a look at the view the head is at is undefined
    (it stays)."""
    views = {"look-left": "left", "look-right": "right", "look-down": "above"}
    actions = tuple(Action(a, ActionKind.SLIDE) for a in (*views, "look-ahead"))
    models = []
    for name in ("A", "B"):
        aspects = [Aspect("home", 0.001, 0.0, "tool-ahead")]
        for view in views.values():
            label = f"{name}-from-{view}" if view in telling else f"from-{view}"
            aspects.append(Aspect(view, 0.001, 0.0, label))
        edges = []
        stats = OutcomeStats(successes=8)
        for look, view in views.items():
            for source in ["home", *[v for v in views.values() if v != view]]:
                edges.append(ActionEdge(source, view, look, 0.001, stats))
            edges.append(ActionEdge(view, "home", "look-ahead", 0.001, stats))
        models.append(ObjectModel(name, tuple(aspects), actions, tuple(edges)))
    return models


_TARGET = {"look-left": "left", "look-right": "right", "look-down": "above", "look-ahead": "home"}


def _run(models, sensor, horizon, steps, delta):  # type: ignore[no-untyped-def]
    """The policy's actions on twin A, each look landing in its view and showing that view's
    label (filtered with the planner's own predict and update, history passed along)."""
    label_at = {a.name: a.appearance for a in models[0].aspects}
    belief = belief_from(models, {("A", "home"): 1.0, ("B", "home"): 1.0})
    history: list[Belief] = []
    taken = []
    for _ in range(steps):
        choice = next_action(
            belief, models, horizon=horizon, delta=delta, sensor=sensor, history=tuple(history)
        )
        taken.append(choice.action)
        history.append(belief)
        seen = label_at[_TARGET[choice.action]]
        belief = update_appearance(predict(belief, models, choice.action), models, seen, delta)
    return taken, belief, history


@pytest.mark.parametrize("horizon", [1, 2])
def test_twins_that_differ_in_one_view_send_the_policy_there_and_a_repeat_is_worth_little(
    horizon: int,
) -> None:
    models = _view_twins(("above",))
    taken, belief, history = _run(models, "per-view", horizon, 1, 0.3)
    assert taken == ["look-down"]
    h_now = model_entropy_bits(belief)
    assert h_now > 0.2  # one look of this weak sensor does not settle it
    view = next_action(belief, models, horizon, 0.3, "per-view", (*history,))
    look = next_action(belief, models, horizon, 0.3, "per-look")
    # Per view, a second look from above gains only through the chance the first one missed
    # the view; per look it counts as a whole new label.
    assert h_now - view.candidates["look-down"] < 0.01
    assert h_now - look.candidates["look-down"] > 0.1
    assert look.action == "look-down"


@pytest.mark.parametrize("horizon", [1, 2])
def test_the_per_view_policy_takes_each_telling_view_once(horizon: int) -> None:
    models = _view_twins(("above", "left"))
    taken, belief, _ = _run(models, "per-view", horizon, 2, 0.3)
    assert sorted(taken) == ["look-down", "look-left"]
    assert model_entropy_bits(belief) < 1.0


def test_the_per_look_policy_repeats_a_telling_view() -> None:
    """The failure the per-view sensor removes: each repeat scores as a new label."""
    taken, _, _ = _run(_view_twins(("above", "left")), "per-look", 2, 4, 0.3)
    assert len(set(taken)) < len(taken)


def _phantom_pair() -> list[ObjectModel]:
    """Two models alike but for u (green in A, blue in B); s and t are red in both.

    swap trades s and t, so every outcome is red under both models: it cannot tell them apart.
    probe takes t to u, the one view that differs (from s and u it is undefined: it stays)."""
    stats = OutcomeStats(successes=8)
    edges = (
        ActionEdge("s", "t", "swap", 0.001, stats),
        ActionEdge("t", "s", "swap", 0.001, stats),
        ActionEdge("t", "u", "probe", 0.001, stats),
    )
    actions = (Action("probe", ActionKind.SLIDE), Action("swap", ActionKind.SLIDE))
    out = []
    for name, u in (("A", "green"), ("B", "blue")):
        aspects = tuple(Aspect(a, 0.001, 0.0, lab) for a, lab in (("s", "red"), ("t", "red")))
        out.append(ObjectModel(name, (*aspects, Aspect("u", 0.001, 0.0, u)), actions, edges))
    return out


def test_the_per_view_repeat_tells_models_apart_that_no_label_can() -> None:
    """The per-view model's flaw (decision 0045): "repeat" is scored as an observation, but a
    sensor shows a label. A was at s before and is there now; B was at t and is now at s or t.
    swap sends B's mass back to views it has seen (a "repeat") and A's to a new one, so per view
    the repeat says B; yet both models show red after a swap, and no outcome moves the belief."""
    models = _phantom_pair()
    belief = belief_from(models, {("A", "s"): 0.5, ("B", "s"): 0.25, ("B", "t"): 0.25})
    history = (belief_from(models, {("A", "s"): 0.5, ("B", "t"): 0.5}),)
    labels = sorted({a.appearance for m in models for a in m.aspects})
    # Under the filter's own update (and in a per-view world: s and t were seen red) a swap
    # leaves the model entropy at its 1 bit; probe can show u's colour.
    truth = {a: _brute_score(belief, models, a, 1, 0.1, labels) for a in ("probe", "swap")}
    assert truth["swap"] == pytest.approx(1.0, abs=1e-9)
    assert truth["probe"] < 0.85
    view = next_action(belief, models, horizon=1, delta=0.1, sensor="per-view", history=history)
    assert view.candidates["swap"] < 0.6  # 0.4 bits promised that no label delivers
    assert view.action == "swap"
    look = next_action(belief, models, horizon=1, delta=0.1, history=history)
    assert look.candidates == pytest.approx(truth, abs=1e-12)
    assert look.action == "probe"
