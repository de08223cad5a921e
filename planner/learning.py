"""Learning an edge's outcome statistics and ε_u from trials.

Each trial of a slide reports whether it landed inside the target's region of attraction and the
end-of-slide error. Successes and failures feed the Dirichlet outcome distribution
(planner.transition); the errors replace the declared ε_u by their `quantile` once at least
MIN_OBSERVATIONS exist. Fewer than that say too little about a tail, so until then the declared
bound (from the demonstration) stays. The quantile uses numpy's "higher" method, so the bound is
always an observed error (with 3 observations and q = 0.95 it is their maximum).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planner.errors import InvalidValue, UnknownEdge
from planner.model import ObjectModel, OutcomeStats, check_nonnegative, check_probability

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
