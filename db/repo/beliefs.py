"""Belief rows, their history of steps, and the models they range over."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from db.errors import NotFound
from db.repo.models import model_query
from db.tables import (
    BeliefRow,
    ModelRow,
)
from db.tables.beliefs import BeliefStepRow


def get_belief(session: Session, belief_id: int) -> BeliefRow:
    row = session.get(BeliefRow, belief_id)
    if row is None:
        raise NotFound("belief", belief_id)
    return row


def get_models(session: Session, model_ids: Sequence[int]) -> list[ModelRow]:
    rows = session.execute(model_query().where(ModelRow.id.in_(model_ids))).scalars().all()
    by_id = {r.id: r for r in rows}
    for mid in model_ids:
        if mid not in by_id:
            raise NotFound("model", mid)
    return [by_id[mid] for mid in model_ids]


def append_step(
    session: Session,
    belief_id: int,
    kind: str,
    probabilities: Sequence[float],
    entropy_bits: float,
    model_entropy_bits: float,
    at: datetime,
    action: str | None = None,
    observation: str | None = None,
) -> BeliefStepRow:
    """Record the belief after a step (kind: "create", "predict" or "update") in its history."""
    row = BeliefStepRow(
        belief_id=belief_id,
        kind=kind,
        action=action,
        observation=observation,
        probabilities=[float(p) for p in probabilities],
        entropy_bits=float(entropy_bits),
        model_entropy_bits=float(model_entropy_bits),
        at=at,
    )
    session.add(row)
    return row


def history(session: Session, belief_id: int) -> list[BeliefStepRow]:
    """Every step of a belief, oldest first (NotFound for an unknown belief).

    Each step's probabilities follow the belief row's ``hypotheses`` ([[model_id, aspect], ...]).
    """
    get_belief(session, belief_id)
    query = select(BeliefStepRow).where(BeliefStepRow.belief_id == belief_id)
    return list(session.execute(query.order_by(BeliefStepRow.id)).scalars().all())
