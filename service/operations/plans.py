"""Certified plans and model analysis."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

import planner
from planner import contract as s
from planner.analysis import start_aspects
from service.cache import ModelCache
from service.errors import InvalidInput
from service.operations.models import domain_model

#: Plans one analysis may make (each goal from each start aspect): about 2 s on a model at the
#: size limits, where a plan takes a few milliseconds.
MAX_ANALYSIS_PLANS = 500
TOO_MANY_PLANS = (
    "{goals} goal(s) x {starts} start aspect(s) = {plans} plans to check; at most {limit} per "
    "analysis (name fewer goals)"
)


def plan(session: Session, cache: ModelCache, model_id: int, body: s.PlanIn) -> planner.Plan:
    model = domain_model(session, cache, model_id, store=True)
    return planner.plan(model, body.goal, body.structure, start=body.start, belief=body.belief)


def analyse(
    session: Session, cache: ModelCache, model_id: int, goals: Sequence[str]
) -> planner.Analysis:
    model = domain_model(session, cache, model_id, store=True)
    n_starts = len(start_aspects(model)) if goals else 0
    if len(goals) * n_starts > MAX_ANALYSIS_PLANS:
        raise InvalidInput(
            "goals",
            TOO_MANY_PLANS.format(
                goals=len(goals),
                starts=n_starts,
                plans=len(goals) * n_starts,
                limit=MAX_ANALYSIS_PLANS,
            ),
        )
    return planner.analyse(model, tuple(goals))
