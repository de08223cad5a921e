"""Reads the browser view needs that the REST routes do not (listing with dates and filters)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

import planner
from db import NotFound
from db.tables import (
    ActionRow,
    AspectRow,
    EdgeRow,
    ExperimentCaseRow,
    ModelRow,
    ObservationRow,
    TrialImageRow,
    TrialRow,
)


@dataclass(frozen=True, slots=True)
class ModelLine:
    id: int
    name: str
    aspects: int
    edges: int
    created_at: datetime


def model_lines(session: Session, limit: int, offset: int) -> tuple[list[ModelLine], int]:
    total = session.execute(select(func.count(ModelRow.id))).scalar_one()
    n_aspects = (
        select(func.count(AspectRow.id)).where(AspectRow.model_id == ModelRow.id).scalar_subquery()
    )
    n_edges = (
        select(func.count(EdgeRow.id)).where(EdgeRow.model_id == ModelRow.id).scalar_subquery()
    )
    rows = session.execute(
        select(ModelRow.id, ModelRow.name, n_aspects, n_edges, ModelRow.created_at)
        .order_by(ModelRow.id)
        .limit(limit)
        .offset(offset)
    ).all()
    return [ModelLine(r[0], r[1], r[2], r[3], r[4]) for r in rows], int(total)


def model_names(session: Session) -> dict[int, str]:
    return {int(i): str(n) for i, n in session.execute(select(ModelRow.id, ModelRow.name))}


def trials(
    session: Session, status: str | None, model_id: int | None, limit: int, offset: int
) -> tuple[Sequence[TrialRow], int]:
    where = []
    if status is not None:
        where.append(TrialRow.status == status)
    if model_id is not None:
        where.append(TrialRow.model_id == model_id)
    total = session.execute(select(func.count(TrialRow.id)).where(*where)).scalar_one()
    rows = (
        session.execute(
            select(TrialRow).where(*where).order_by(TrialRow.id.desc()).limit(limit).offset(offset)
        )
        .scalars()
        .all()
    )
    return rows, int(total)


def trial_image_names(session: Session, trial_id: int) -> list[str]:
    """The names only: the PNGs stay in the database until the browser asks for one."""
    stmt = select(TrialImageRow.name).where(TrialImageRow.trial_id == trial_id)
    return sorted(str(n) for n in session.execute(stmt).scalars())


@dataclass(frozen=True, slots=True)
class ModelHead:
    name: str
    description: str
    created_at: datetime


def model_head(session: Session, model_id: int) -> ModelHead:
    stmt = select(ModelRow.name, ModelRow.description, ModelRow.created_at).where(
        ModelRow.id == model_id
    )
    row = session.execute(stmt).first()
    if row is None:
        raise NotFound("model", model_id)
    return ModelHead(str(row[0]), str(row[1] or ""), row[2])


def edge_ids(session: Session, model_id: int) -> list[int]:
    """In the order of ModelRow.edges, which is the compiled model's edge order."""
    stmt = select(EdgeRow.id).where(EdgeRow.model_id == model_id).order_by(EdgeRow.id)
    return [int(i) for i in session.execute(stmt).scalars()]


def observed_aspect_names(session: Session, model_id: int) -> set[str]:
    stmt = (
        select(AspectRow.name)
        .join(ObservationRow, ObservationRow.aspect_id == AspectRow.id)
        .where(AspectRow.model_id == model_id)
    )
    return {str(n) for n in session.execute(stmt).scalars()}


@dataclass(frozen=True, slots=True)
class CaseHead:
    case_index: int
    trial_id: int
    status: str
    params: dict[str, Any]


def case_heads(session: Session, experiment_id: int) -> list[CaseHead]:
    """Every case with its trial's status, without the trials' results (the heavy part)."""
    stmt = (
        select(
            ExperimentCaseRow.case_index,
            ExperimentCaseRow.trial_id,
            TrialRow.status,
            ExperimentCaseRow.params,
        )
        .join(TrialRow, ExperimentCaseRow.trial_id == TrialRow.id)
        .where(ExperimentCaseRow.experiment_id == experiment_id)
        .order_by(ExperimentCaseRow.case_index)
    )
    return [CaseHead(int(i), int(t), str(st), dict(p)) for i, t, st, p in session.execute(stmt)]


def trials_by_id(session: Session, ids: Sequence[int], chunk: int = 500) -> list[TrialRow]:
    out: list[TrialRow] = []
    for i in range(0, len(ids), chunk):
        stmt = select(TrialRow).where(TrialRow.id.in_(ids[i : i + chunk]))
        out.extend(session.execute(stmt).scalars())
    return out


@dataclass(frozen=True, slots=True)
class ModelGraph:
    """A model as the page draws it: the planner model (edge outcome errors left out: the page
    shows counts and ε_u, not the error samples) and each edge's id, in the model's order."""

    model: planner.ObjectModel
    edge_ids: list[int]
    observed: set[str]


def model_graph(session: Session, model_id: int, name: str) -> ModelGraph:
    """Column reads on the session's connection (Core rows, no ORM loading): a 10,000-edge model
    compiles in a fraction of the time."""
    conn = session.connection()
    robot = conn.execute(select(ModelRow.robot).where(ModelRow.id == model_id)).scalar_one()
    aspects = conn.execute(
        select(
            AspectRow.id, AspectRow.name, AspectRow.epsilon_radius_m, AspectRow.roa_radius_m,
            AspectRow.appearance,
        )
        .where(AspectRow.model_id == model_id)
        .order_by(AspectRow.id)
    ).all()  # fmt: skip
    actions = conn.execute(
        select(
            ActionRow.id, ActionRow.name, ActionRow.kind, ActionRow.controller,
            ActionRow.parameters, ActionRow.motor_resources, ActionRow.cost_s,
        )
        .where(ActionRow.model_id == model_id)
        .order_by(ActionRow.id)
    ).all()  # fmt: skip
    edges = conn.execute(
        select(
            EdgeRow.id, EdgeRow.source_id, EdgeRow.target_id, EdgeRow.action_id,
            EdgeRow.error_bound_m, EdgeRow.successes, EdgeRow.failures,
        )
        .where(EdgeRow.model_id == model_id)
        .order_by(EdgeRow.id)
    ).all()  # fmt: skip
    names = {int(a[0]): str(a[1]) for a in aspects}
    action_names = {int(a[0]): str(a[1]) for a in actions}
    # Edges share one (immutable) OutcomeStats per count pair: a few dozen objects, not 10,000.
    stats: dict[tuple[int, int], planner.OutcomeStats] = {}
    domain_edges = []
    for _, source, target, action, bound, successes, failures in edges:
        counts = stats.get((successes, failures))
        if counts is None:
            counts = stats[successes, failures] = planner.OutcomeStats(successes, failures, ())
        domain_edges.append(
            planner.ActionEdge(names[source], names[target], action_names[action], bound, counts)
        )
    model = planner.ObjectModel(
        name,
        tuple(planner.Aspect(a[1], a[2], a[3], a[4]) for a in aspects),
        tuple(
            planner.Action(a[1], planner.ActionKind(a[2]), a[3], dict(a[4]), tuple(a[5]), a[6])
            for a in actions
        ),
        tuple(domain_edges),
        planner.robot_from_body(robot),
    )
    return ModelGraph(model, [int(e[0]) for e in edges], observed_aspect_names(session, model_id))
