"""The batched look-ahead of planner.active against a straightforward one: one belief, one
action and one label at a time, every label expanded, for both sensor models."""

from __future__ import annotations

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
    active,
    belief_from,
    next_action,
    predict,
    uniform_belief,
    update_appearance,
)
from planner.belief import joint, model_entropy_bits
from planner.examples import random_model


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
