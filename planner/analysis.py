"""Completeness and sufficiency of an ATG model (the paper, section 3).

complete: the union of the regions of attraction covers the observation space and a path joins
    every ordered pair of aspects. With aspects as points and radii as the only geometry, "the
    regions cover the space" is checkable only as "every aspect has a region of attraction"
    (roa_radius_m > 0): an aspect without one is a hole no funnel can recover from.
sufficient for goals G: from every start aspect of the model, every goal has a guaranteed
    funnel-slide-funnel plan (every slide's ε_u within its target's RoA). The start aspects are
    the aspects no edge leads into (where the robot begins, like tool-in-view), or every aspect
    when the graph has none (a cycle covers all of them). No goals: sufficient, vacuously.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from planner.errors import UnknownAspect, UnreachableGoal
from planner.model import ObjectModel, Structure
from planner.plan import plan, plan_graph

MAX_LISTED_PAIRS = 10


@dataclass(frozen=True, slots=True)
class Analysis:
    """Whether the model is complete / sufficient, and why not (empty reasons when it is)."""

    complete: bool
    complete_reasons: tuple[str, ...]
    sufficient: bool
    sufficient_reasons: tuple[str, ...]


def start_aspects(model: ObjectModel) -> tuple[str, ...]:
    """Aspects without incoming edges (from another aspect); all aspects if there are none."""
    entered = {e.target for e in model.edges if e.target != e.source}
    starts = tuple(a for a in model.aspect_names if a not in entered)
    return starts or model.aspect_names


def _completeness(model: ObjectModel) -> list[str]:
    reasons = [
        f"aspect {a.name} has no region of attraction (roa_radius_m {a.roa_radius_m:g})"
        for a in model.aspects
        if not a.roa_radius_m > 0.0
    ]
    g = plan_graph(model)
    n_components, _ = connected_components(g.weights, directed=True, connection="strong")
    if n_components > 1:
        reach = np.isfinite(dijkstra(g.weights, directed=True, unweighted=True))
        missing = np.argwhere(~reach)
        names = model.aspect_names
        listed = [f"no path from {names[i]} to {names[j]}" for i, j in missing[:MAX_LISTED_PAIRS]]
        reasons.extend(listed)
        if len(missing) > MAX_LISTED_PAIRS:
            reasons.append(f"... and {len(missing) - MAX_LISTED_PAIRS} more unconnected pairs")
    return reasons


def _sufficiency(model: ObjectModel, goals: tuple[str, ...]) -> list[str]:
    reasons: list[str] = []
    for goal in goals:
        for start in start_aspects(model):
            try:
                p = plan(model, goal, Structure.FUNNEL_SLIDE_FUNNEL, start=start)
            except UnreachableGoal:
                reasons.append(f"goal {goal} cannot be reached from {start}")
                continue
            reasons.extend(f"{start} -> {goal}, step {b.index}: {b.reason}" for b in p.broken)
    return reasons


def analyse(model: ObjectModel, goals: Iterable[str] = ()) -> Analysis:
    """Completeness of the model and its sufficiency for reaching `goals` (aspect names)."""
    goal_names = tuple(goals)
    for g in goal_names:
        if g not in model.aspect_names:
            raise UnknownAspect(g, model.aspect_names, field="goals")
    complete = _completeness(model)
    sufficient = _sufficiency(model, goal_names)
    return Analysis(not complete, tuple(complete), not sufficient, tuple(sufficient))
