"""Outcome distributions P(x' | x, a) of the actions of one model, and their compiled form.

For action a at aspect x the categories are the targets of a's edges from x plus "stays at x".
P is the posterior mean of a Dirichlet with pseudo-count `alpha` per category: an edge's count
is 1 + stats.successes (the demonstration counts as one success) and the stay category's count
is the sum of those edges' failures. An action with no edge from x leaves x in place.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from planner.cache import cached
from planner.errors import UnknownAction, UnknownAspect
from planner.model import ActionEdge, ObjectModel, check_nonnegative

DEFAULT_ALPHA = 0.5


def _categories(source: str, edges: list[ActionEdge], alpha: float) -> tuple[list[str], np.ndarray]:
    """Targets and Dirichlet-mean probabilities for the edges of one action from one aspect."""
    names = [e.target for e in edges] + [source]
    counts = np.array(
        [1.0 + e.stats.successes for e in edges] + [float(sum(e.stats.failures for e in edges))]
    )
    probs = (counts + alpha) / float(np.sum(counts + alpha))
    return names, probs


def outcome_distribution(
    model: ObjectModel, source: str, action: str, alpha: float = DEFAULT_ALPHA
) -> dict[str, float]:
    """P(x' | source, action) as {target aspect: probability}; the values sum to 1.

    A self-loop edge (target == source) adds to the stay category. An action the model has but
    that has no edge from `source` gives {source: 1.0}.
    """
    alpha = check_nonnegative("alpha", alpha)
    if source not in model.aspect_names:
        raise UnknownAspect(source, model.aspect_names, field="source")
    if action not in {a.name for a in model.actions}:
        raise UnknownAction(action, [a.name for a in model.actions], field="action")
    edges = [e for e in model.edges if e.source == source and e.action == action]
    if not edges:
        return {source: 1.0}
    names, probs = _categories(source, edges, alpha)
    out: dict[str, float] = {}
    for name, p in zip(names, probs, strict=True):
        out[name] = out.get(name, 0.0) + float(p)
    return out


def outcome_probabilities(model: ObjectModel, alpha: float = DEFAULT_ALPHA) -> np.ndarray:
    """(E,) P(edge.target | edge.source, edge.action) of every edge of the model, in order.

    Vectorised form of `outcome_distribution`; a self-loop edge's value is its own category only
    (without the stay category).
    """
    alpha = check_nonnegative("alpha", alpha)
    if not model.edges:
        return np.zeros(0)
    groups: dict[tuple[str, str], int] = {}
    group = np.array(
        [groups.setdefault((e.source, e.action), len(groups)) for e in model.edges], dtype=np.intp
    )
    edge_counts = np.array([1.0 + e.stats.successes for e in model.edges]) + alpha
    failures = np.array([float(e.stats.failures) for e in model.edges])
    stay = np.bincount(group, weights=failures) + alpha
    total = np.bincount(group, weights=edge_counts) + stay
    return edge_counts / total[group]


@dataclass(frozen=True, slots=True)
class CompiledModel:
    """Index arrays and sparse transition matrices of one model (built once, cached by id).

    index: aspect name -> row.
    transitions: action name -> (n, n) CSR, row = source, column = target, rows sum to 1;
        actions of the model without any edge are absent (they are the identity).
    appearances: (n,) appearance label of each aspect.
    """

    model: ObjectModel
    aspect_names: tuple[str, ...]
    index: Mapping[str, int]
    appearances: tuple[str, ...]
    transitions: Mapping[str, sp.csr_matrix]


def _build(model: ObjectModel, alpha: float) -> CompiledModel:
    names = model.aspect_names
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    grouped: dict[str, dict[str, list[ActionEdge]]] = defaultdict(lambda: defaultdict(list))
    for e in model.edges:
        grouped[e.action][e.source].append(e)
    transitions: dict[str, sp.csr_matrix] = {}
    for action, by_source in grouped.items():
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        for source, edges in by_source.items():
            targets, probs = _categories(source, edges, alpha)
            i = index[source]
            rows.extend([i] * len(targets))
            cols.extend(index[t] for t in targets)
            vals.extend(probs.tolist())
        covered = {index[s] for s in by_source}
        # Aspects without an edge for this action stay where they are.
        for i in range(n):
            if i not in covered:
                rows.append(i)
                cols.append(i)
                vals.append(1.0)
        # coo -> csr sums duplicates, which merges a self-loop edge into the stay category.
        transitions[action] = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    return CompiledModel(
        model=model,
        aspect_names=names,
        index=MappingProxyType(index),
        appearances=tuple(a.appearance for a in model.aspects),
        transitions=MappingProxyType(transitions),
    )


def compile_model(model: ObjectModel, alpha: float = DEFAULT_ALPHA) -> CompiledModel:
    """The model's compiled transition structure, cached by the model's identity."""
    alpha = check_nonnegative("alpha", alpha)
    return cached(f"transition:{alpha!r}", (model,), lambda: _build(model, alpha))
