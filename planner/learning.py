"""Learning an edge's outcome statistics and ε_u from trials.

Each trial of a slide reports whether it landed inside the target's region of attraction and the
end-of-slide error. Successes and failures feed the Dirichlet outcome distribution
(planner.transition); the errors replace the declared ε_u by their `quantile` once at least
MIN_OBSERVATIONS exist. Fewer than that say too little about a tail, so until then the declared
bound (from the demonstration) stays. The quantile uses numpy's "higher" method, so the bound is
always an observed error (with 3 observations and q = 0.95 it is their maximum).

`record_landing` books where a slide actually landed (by the belief after the observation that
followed it) as one count of the Dirichlet category it fell in (planner.transition): the planned
target (a success of the planned edge), the source (its stay category: a failure of the planned
edge), or another aspect (a success of that off-plan edge, created if the model lacks it).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planner.errors import InvalidValue, UnknownAspect, UnknownEdge
from planner.model import (
    ActionEdge,
    ObjectModel,
    OutcomeStats,
    check_nonnegative,
    check_probability,
)

MIN_OBSERVATIONS = 3


def error_bound_from(errors_m: tuple[float, ...], declared_m: float, quantile: float) -> float:
    """ε_u in metres: the `quantile` of the observed errors, or the declared bound if too few."""
    if len(errors_m) < MIN_OBSERVATIONS:
        return declared_m
    return float(np.quantile(np.asarray(errors_m), quantile, method="higher"))


def record_outcome(
    model: ObjectModel,
    edge_key: str,
    landed_in_roa: bool,
    error_m: float,
    quantile: float = 0.95,
) -> ObjectModel:
    """A new model whose edge `edge_key` ("src->dst:action") has one more observed outcome.

    landed_in_roa: the slide ended inside the target's region of attraction (a success).
    error_m: distance between where the slide ended and the target aspect, metres.
    """
    if not isinstance(landed_in_roa, bool):
        raise InvalidValue("landed_in_roa", landed_in_roa, "true or false")
    error_m = check_nonnegative("error_m", error_m)
    quantile = check_probability("quantile", quantile)
    for k, edge in enumerate(model.edges):
        if edge.key != edge_key:
            continue
        s = edge.stats
        stats = OutcomeStats(
            successes=s.successes + int(landed_in_roa),
            failures=s.failures + int(not landed_in_roa),
            errors_m=(*s.errors_m, error_m),
        )
        bound = error_bound_from(stats.errors_m, edge.error_bound_m, quantile)
        new_edge = dataclasses.replace(edge, stats=stats, error_bound_m=bound)
        edges = (*model.edges[:k], new_edge, *model.edges[k + 1 :])
        return dataclasses.replace(model, edges=edges)
    raise UnknownEdge(edge_key, [e.key for e in model.edges], field="edge_key")


def _find_edge(model: ObjectModel, key: str) -> int | None:
    for k, edge in enumerate(model.edges):
        if edge.key == key:
            return k
    return None


def _replace_edge(model: ObjectModel, k: int, edge: ActionEdge) -> ObjectModel:
    return dataclasses.replace(model, edges=(*model.edges[:k], edge, *model.edges[k + 1 :]))


def record_landing(
    model: ObjectModel,
    edge_key: str,
    landed_in: str,
    error_m: float | None = None,
    quantile: float = 0.95,
) -> ObjectModel:
    """A new model that counts one landing of the planned slide `edge_key` ("src->dst:action").

    landed_in: the aspect the slide landed in. dst: a success of the planned edge; src: a
    failure (the stay category); any other aspect: a success of the edge src->landed_in:action,
    created when the model lacks it (with the planned edge's ε_u, and no success counted: like a
    demonstrated edge, its first landing is the one pseudo-count every edge starts with).
    error_m: how far the funnel into `landed_in` moved the hand (metres), added to the errors
    of the edge that is credited; None when no funnel measured it. A stay adds no error.
    """
    k = _find_edge(model, edge_key)
    if k is None:
        raise UnknownEdge(edge_key, [e.key for e in model.edges], field="edge_key")
    if landed_in not in model.aspect_names:
        raise UnknownAspect(landed_in, model.aspect_names, field="landed_in")
    errors = () if error_m is None else (check_nonnegative("error_m", error_m),)
    quantile = check_probability("quantile", quantile)
    planned = model.edges[k]
    if landed_in == planned.source and landed_in != planned.target:
        s = planned.stats
        stats = OutcomeStats(s.successes, s.failures + 1, s.errors_m)
        return _replace_edge(model, k, dataclasses.replace(planned, stats=stats))
    key = f"{planned.source}->{landed_in}:{planned.action}"
    k = _find_edge(model, key)
    if k is None:
        created = ActionEdge(
            planned.source,
            landed_in,
            planned.action,
            planned.error_bound_m,
            OutcomeStats(0, 0, errors),
        )
        return dataclasses.replace(model, edges=(*model.edges, created))
    edge = model.edges[k]
    s = edge.stats
    stats = OutcomeStats(s.successes + 1, s.failures, (*s.errors_m, *errors))
    bound = error_bound_from(stats.errors_m, edge.error_bound_m, quantile)
    return _replace_edge(model, k, dataclasses.replace(edge, stats=stats, error_bound_m=bound))
