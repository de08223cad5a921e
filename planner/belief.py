"""Bayesian filtering over (model name, aspect name) hypotheses.

A belief is a categorical distribution over hypotheses. `predict` pushes it through an action's
outcome distributions (planner.transition); `update_likelihood` and `update_appearance` apply a
measurement with filterpy's discrete Bayes update (posterior = normalize(prior * likelihood)).
Joint structures (hypothesis order, labels, sparse transition matrices) are compiled once per
(hypotheses tuple, models) and cached by identity, so repeated calls cost one sparse mat-vec.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp
from filterpy.discrete_bayes import update as bayes_update

from planner.cache import cached
from planner.errors import (
    CrossModelEdge,
    DuplicateName,
    InvalidValue,
    UnexplainedObservation,
    UnknownAction,
    UnknownAspect,
    UnknownModel,
)
from planner.model import ObjectModel, check_finite, check_probability
from planner.transition import compile_model

Hypothesis = tuple[str, str]
Models = ObjectModel | Iterable[ObjectModel]

_SUM_TOLERANCE = 1e-6

#: The slip an executed open-loop slide is predicted with (see `predict`): the probability that
#: it lands in an aspect its edges do not name. The observation likelihood is exp(10 (s - 1)) of
#: an inlier score s in [0, 1]; at 0.05 on a 3-aspect model, an off-plan aspect whose score beats
#: the planned one's by about a third of that range (ln(0.95 (3 - 1) / 0.05) / 10 = 0.36) wins one
#: update, while every planned outcome keeps 95 % of its predicted mass.
SLIDE_SLIP = 0.05


@dataclass(frozen=True, slots=True, eq=False)
class Belief:
    """A distribution over hypotheses (model name, aspect name).

    hypotheses: (N,) distinct (model, aspect) pairs.
    probabilities: (N,) float64, non-negative, sums to 1 (renormalised exactly on construction;
        a sum off by more than 1e-6 is an error). Read-only.
    """

    hypotheses: tuple[Hypothesis, ...]
    probabilities: np.ndarray

    def __post_init__(self) -> None:
        try:
            hyps = tuple((str(m), str(a)) for m, a in self.hypotheses)
        except (TypeError, ValueError):
            raise InvalidValue(
                "belief.hypotheses", self.hypotheses, "(model name, aspect name) pairs"
            ) from None
        if not hyps:
            raise InvalidValue("belief.hypotheses", [], "at least one (model, aspect) hypothesis")
        seen: set[Hypothesis] = set()
        for h in hyps:
            if h in seen:
                raise DuplicateName("belief.hypotheses", f"{h[0]}/{h[1]}")
            seen.add(h)
        p = np.asarray(self.probabilities, dtype=float)
        if p.shape != (len(hyps),):
            raise InvalidValue("belief.probabilities", p.shape, f"an array of shape ({len(hyps)},)")
        if not np.all(np.isfinite(p)):
            raise InvalidValue("belief.probabilities", p.tolist(), "finite numbers")
        if np.any(p < 0.0):
            raise InvalidValue("belief.probabilities", p.tolist(), "numbers >= 0")
        total = float(p.sum())
        if abs(total - 1.0) > _SUM_TOLERANCE:
            raise InvalidValue("belief.probabilities", total, "probabilities summing to 1")
        p = p / total
        p.setflags(write=False)
        object.__setattr__(self, "hypotheses", hyps)
        object.__setattr__(self, "probabilities", p)

    def probability(self, model: str, aspect: str) -> float:
        """P(model, aspect); 0 for a pair the belief does not hold."""
        i = _positions(self.hypotheses).get((model, aspect))
        return 0.0 if i is None else float(self.probabilities[i])

    def as_dict(self) -> dict[Hypothesis, float]:
        return {h: float(p) for h, p in zip(self.hypotheses, self.probabilities, strict=True)}


def _trusted(hypotheses: tuple[Hypothesis, ...], probabilities: np.ndarray) -> Belief:
    """Build a Belief from already-validated parts (the hot path skips re-validation)."""
    b = object.__new__(Belief)
    probabilities.setflags(write=False)
    object.__setattr__(b, "hypotheses", hypotheses)
    object.__setattr__(b, "probabilities", probabilities)
    return b


def as_models(models: Models) -> tuple[ObjectModel, ...]:
    """One model or several, as a tuple with distinct names."""
    out = (models,) if isinstance(models, ObjectModel) else tuple(models)
    if not out:
        raise InvalidValue("models", [], "at least one object model")
    seen: set[str] = set()
    for m in out:
        if not isinstance(m, ObjectModel):
            raise InvalidValue("models", type(m).__name__, "ObjectModel instances")
        if m.name in seen:
            raise DuplicateName("models", m.name)
        seen.add(m.name)
    return out


def _positions(hypotheses: tuple[Hypothesis, ...]) -> Mapping[Hypothesis, int]:
    return cached(
        "positions",
        (hypotheses,),
        lambda: MappingProxyType({h: i for i, h in enumerate(hypotheses)}),
    )


def _model_of(hypotheses: tuple[Hypothesis, ...]) -> tuple[tuple[str, ...], np.ndarray]:
    """Model names in order of first appearance and (N,) index of each hypothesis' model."""

    def build() -> tuple[tuple[str, ...], np.ndarray]:
        names: dict[str, int] = {}
        idx = np.array([names.setdefault(m, len(names)) for m, _ in hypotheses], dtype=np.intp)
        idx.setflags(write=False)
        return tuple(names), idx

    return cached("model-of", (hypotheses,), build)


def canonical_hypotheses(models: Models) -> tuple[Hypothesis, ...]:
    """Every (model, aspect) of the models, in model order then aspect order (cached)."""
    ms = as_models(models)
    return cached(
        "hypotheses",
        ms,
        lambda: tuple((m.name, a.name) for m in ms for a in m.aspects),
    )


@dataclass(frozen=True, slots=True)
class Joint:
    """Everything predict and update need about one hypothesis order and model set.

    model_names: models in order of first appearance in the hypotheses.
    model_of: (N,) index into model_names.
    labels: sorted appearance labels occurring in the models.
    label_of: (N,) index into labels of each hypothesis' appearance.
    transitions_t: action -> (N, N) CSR of T^T (row = target), so p' = T^T p; actions no
        model defines are absent, actions undefined at an aspect keep it in place.
    actions: every action name of the models, sorted.
    """

    hypotheses: tuple[Hypothesis, ...]
    model_names: tuple[str, ...]
    model_of: np.ndarray
    labels: tuple[str, ...]
    label_of: np.ndarray
    transitions_t: Mapping[str, sp.csr_matrix]
    actions: tuple[str, ...]


def _check_edges_inside(models: tuple[ObjectModel, ...]) -> None:
    """Every edge must join two aspects of its own model (a joint belief makes this checkable)."""
    owner: dict[str, str] = {}
    for m in models:
        for a in m.aspects:
            owner.setdefault(a.name, m.name)
    for m in models:
        own = set(m.aspect_names)
        for e in m.edges:
            for end, name in (("source", e.source), ("target", e.target)):
                if name in own:
                    continue
                field = f"models[{m.name}].edges[{e.key}].{end}"
                if name in owner:
                    raise CrossModelEdge(
                        field,
                        f"aspect {name!r} belongs to model {owner[name]!r}, not {m.name!r}; "
                        "an edge must join two aspects of one model",
                    )
                raise UnknownAspect(name, own, field=field)


def _build_joint(hypotheses: tuple[Hypothesis, ...], models: tuple[ObjectModel, ...]) -> Joint:
    _check_edges_inside(models)
    by_name = {m.name: m for m in models}
    model_names, model_of = _model_of(hypotheses)
    pos = _positions(hypotheses)
    for m_name, a_name in hypotheses:
        if m_name not in by_name:
            raise UnknownModel(m_name, by_name, field="belief.hypotheses")
        if a_name not in compile_model(by_name[m_name]).index:
            raise UnknownAspect(
                a_name, by_name[m_name].aspect_names, field=f"belief.hypotheses[{m_name}]"
            )
    labels = tuple(sorted({a.appearance for m in models for a in m.aspects}))
    label_index = {label: i for i, label in enumerate(labels)}
    label_of = np.empty(len(hypotheses), dtype=np.intp)
    local_pos: dict[str, np.ndarray] = {}
    for m_name in model_names:
        cm = compile_model(by_name[m_name])
        try:
            p = np.array([pos[(m_name, a)] for a in cm.aspect_names], dtype=np.intp)
        except KeyError as exc:
            raise InvalidValue(
                "belief.hypotheses",
                f"{m_name}/{exc.args[0][1]} missing",
                "every aspect of each model the belief mentions",
            ) from None
        local_pos[m_name] = p
        label_of[p] = [label_index[x] for x in cm.appearances]
    actions = tuple(sorted({a.name for m in models for a in m.actions}))
    n = len(hypotheses)
    transitions_t: dict[str, sp.csr_matrix] = {}
    for action in actions:
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        for m_name in model_names:
            p = local_pos[m_name]
            t = compile_model(by_name[m_name]).transitions.get(action)
            if t is None:
                rows.append(p)
                cols.append(p)
                vals.append(np.ones(len(p)))
                continue
            coo = t.tocoo()
            rows.append(p[coo.row])
            cols.append(p[coo.col])
            vals.append(coo.data)
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        # Transposed on purpose: row = target, so predict is one CSR mat-vec.
        transitions_t[action] = sp.csr_matrix((v, (c, r)), shape=(n, n))
    label_of.setflags(write=False)
    return Joint(
        hypotheses=hypotheses,
        model_names=model_names,
        model_of=model_of,
        labels=labels,
        label_of=label_of,
        transitions_t=MappingProxyType(transitions_t),
        actions=actions,
    )


def joint(belief_or_hypotheses: Belief | tuple[Hypothesis, ...], models: Models) -> Joint:
    """The compiled joint structure for a belief's hypotheses over these models (cached)."""
    hyps = (
        belief_or_hypotheses.hypotheses
        if isinstance(belief_or_hypotheses, Belief)
        else belief_or_hypotheses
    )
    ms = as_models(models)
    return cached("joint", (hyps, *ms), lambda: _build_joint(hyps, ms))


def uniform_belief(models: Models) -> Belief:
    """Equal probability on every (model, aspect) of the models."""
    hyps = canonical_hypotheses(models)
    return _trusted(hyps, np.full(len(hyps), 1.0 / len(hyps)))


def point_belief(model: ObjectModel, aspect: str) -> Belief:
    """Certainty of one aspect of one model (hypotheses: every aspect of that model)."""
    hyps = canonical_hypotheses(model)
    i = _positions(hyps).get((model.name, aspect))
    if i is None:
        raise UnknownAspect(aspect, model.aspect_names, field="aspect")
    p = np.zeros(len(hyps))
    p[i] = 1.0
    return _trusted(hyps, p)


def belief_from(models: Models, weights: Mapping[Hypothesis, float]) -> Belief:
    """A belief over every (model, aspect) of the models proportional to non-negative weights.

    Pairs missing from `weights` get 0; at least one weight must be positive.
    """
    ms = as_models(models)
    hyps = canonical_hypotheses(ms)
    pos = _positions(hyps)
    by_name = {m.name: m for m in ms}
    w = np.zeros(len(hyps))
    for key, value in weights.items():
        model_name, aspect = key
        if model_name not in by_name:
            raise UnknownModel(model_name, by_name, field="weights")
        i = pos.get((model_name, aspect))
        if i is None:
            raise UnknownAspect(aspect, by_name[model_name].aspect_names, field="weights")
        value = check_finite(f"weights[{model_name}/{aspect}]", value)
        if value < 0.0:
            raise InvalidValue(f"weights[{model_name}/{aspect}]", value, "a weight >= 0")
        w[i] = value
    total = float(w.sum())
    if not total > 0.0:
        raise InvalidValue("weights", dict(weights), "at least one positive weight")
    return _trusted(hyps, w / total)


def _slip_spread(j: Joint, p: np.ndarray) -> np.ndarray:
    """(N,) each hypothesis' mass spread evenly over the other aspects of its own model (kept in
    place in a model of one aspect)."""
    size = np.bincount(j.model_of)[j.model_of]
    mass = np.bincount(j.model_of, weights=p)[j.model_of]
    others = np.maximum(size - 1, 1)
    return np.where(size > 1, (mass - p) / others, p)


def predict(belief: Belief, models: Models, action: str, slip: float = 0.0) -> Belief:
    """b'(x') = sum_x P_slip(x' | x, action) b(x). An action undefined at x leaves x in place.

    slip: the probability that the action lands in an aspect its outcome distribution does not
    name. P_slip(x' | x, a) = (1 - slip) P(x' | x, a) + slip / (n - 1) for every other aspect x'
    of x's model (n aspects), so an off-plan landing keeps a probability an observation can
    raise; the model's own probability never moves. 0 (the default) is the model as learned.
    """
    slip = check_probability("slip", slip)
    j = joint(belief, models)
    t = j.transitions_t.get(action)
    if t is None:
        raise UnknownAction(action, j.actions, field="action")
    p = t @ belief.probabilities
    if slip > 0.0:
        p = (1.0 - slip) * p + slip * _slip_spread(j, belief.probabilities)
    # Rows of T sum to 1 up to rounding; renormalise so errors do not accumulate over steps.
    return _trusted(belief.hypotheses, p / p.sum())


def _apply(belief: Belief, likelihood: np.ndarray, what: str) -> Belief:
    """posterior = normalize(prior * likelihood), refusing an observation nothing explains."""
    peak = float(likelihood.max())
    if not peak > 0.0:
        raise UnexplainedObservation(f"{what}: every hypothesis has likelihood 0")
    # Scaling by the peak keeps the product finite; the posterior does not change.
    scaled = likelihood / peak
    if not float(np.dot(scaled, belief.probabilities)) > 0.0:
        raise UnexplainedObservation(f"{what}: the likelihood is 0 wherever the belief is not")
    posterior = np.asarray(bayes_update(scaled, belief.probabilities), dtype=float)
    return _trusted(belief.hypotheses, posterior)


def update_likelihood(
    belief: Belief, likelihood: Mapping[Hypothesis, float] | np.ndarray
) -> Belief:
    """Bayes update with P(z | hypothesis): an (N,) array in hypothesis order, or a mapping.

    A mapping's missing hypotheses get likelihood 0. Likelihoods are finite and >= 0 (they need
    not be <= 1 or sum to 1).
    """
    n = len(belief.hypotheses)
    if isinstance(likelihood, Mapping):
        pos = _positions(belief.hypotheses)
        vec = np.zeros(n)
        known_models = {m for m, _ in belief.hypotheses}
        for key, value in likelihood.items():
            i = pos.get(tuple(key))  # type: ignore[arg-type]
            if i is None:
                model_name, aspect = key
                if model_name not in known_models:
                    raise UnknownModel(model_name, known_models, field="likelihood")
                raise UnknownAspect(
                    aspect,
                    [a for m, a in belief.hypotheses if m == model_name],
                    field=f"likelihood[{model_name}]",
                )
            vec[i] = check_finite(f"likelihood[{key[0]}/{key[1]}]", value)
    else:
        vec = np.asarray(likelihood, dtype=float)
        if vec.shape != (n,):
            raise InvalidValue("likelihood", vec.shape, f"an array of shape ({n},)")
        if not np.all(np.isfinite(vec)):
            raise InvalidValue("likelihood", vec.tolist(), "finite numbers")
    if np.any(vec < 0.0):
        raise InvalidValue("likelihood", vec.tolist(), "likelihoods >= 0")
    return _apply(belief, vec, "likelihood")


def appearance_likelihood(j: Joint, appearance: str, delta: float) -> np.ndarray:
    """(N,) P(label | hypothesis): 1 - δ for the stored label, δ/(K-1) for each other label."""
    if appearance not in j.labels:
        raise InvalidValue(
            "appearance",
            appearance,
            "one of the labels in the models: " + ", ".join(j.labels),
        )
    k = j.labels.index(appearance)
    other = delta / (len(j.labels) - 1) if len(j.labels) > 1 else 0.0
    return np.where(j.label_of == k, 1.0 - delta, other)


def update_appearance(
    belief: Belief, models: Models, appearance: str, delta: float = 0.1
) -> Belief:
    """Bayes update with an observed appearance label under the δ sensor model."""
    delta = check_probability("delta", delta)
    j = joint(belief, models)
    return _apply(belief, appearance_likelihood(j, appearance, delta), f"appearance {appearance!r}")


def most_likely(belief: Belief) -> tuple[str, str, float]:
    """(model, aspect, p) of the most probable hypothesis (the first one on ties)."""
    i = int(np.argmax(belief.probabilities))
    m, a = belief.hypotheses[i]
    return m, a, float(belief.probabilities[i])


def entropy_bits(belief: Belief) -> float:
    """Shannon entropy of the belief over hypotheses, bits."""
    p = belief.probabilities[belief.probabilities > 0.0]
    return float(max(0.0, -np.sum(p * np.log2(p))))


def model_probabilities(belief: Belief) -> dict[str, float]:
    """Marginal probability of each model."""
    names, idx = _model_of(belief.hypotheses)
    marg = np.bincount(idx, weights=belief.probabilities, minlength=len(names))
    return {n: float(p) for n, p in zip(names, marg, strict=True)}


def model_entropy_bits(belief: Belief) -> float:
    """Entropy of the marginal over model identity, bits."""
    p = np.array(list(model_probabilities(belief).values()))
    p = p[p > 0.0]
    return float(max(0.0, -np.sum(p * np.log2(p))))
