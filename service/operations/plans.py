"""Certified plans and model analysis."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

import planner
from planner import contract as s
from service.cache import ModelCache
from service.operations.models import domain_model


def plan(session: Session, cache: ModelCache, model_id: int, body: s.PlanIn) -> planner.Plan:
    model = domain_model(session, cache, model_id, store=True)
    return planner.plan(model, body.goal, body.structure, start=body.start, belief=body.belief)


def analyse(
    session: Session, cache: ModelCache, model_id: int, goals: Sequence[str]
) -> planner.Analysis:
    model = domain_model(session, cache, model_id, store=True)
    return planner.analyse(model, tuple(goals))
