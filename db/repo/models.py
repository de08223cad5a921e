"""Models, aspects, actions, edges, observations, J_v and calibrations: queries and changes."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from db.errors import Conflict, NotFound
from db.repo.trials import ACTIVE
from db.tables import (
    ActionRow,
    AspectRow,
    CalibrationRow,
    EdgeRow,
    JacobianRow,
    ModelRow,
    ObservationRow,
    TrialRow,
)

# Messages as constants: tests assert on them.
DUPLICATE_MODEL = "name: a model named {name!r} already exists"
DUPLICATE_ASPECT = "name: model {model_id} already has an aspect named {name!r}"
DUPLICATE_EDGE = "edge: model {model_id} already has the edge {key!r}"
MODEL_BUSY = "model {model_id} has {n} queued or leased trial(s); wait for them or let them die"
ASPECT_IN_USE = "aspect {name!r} is used by edge(s) {edges}; delete those edges first"


def model_query() -> Any:
    return select(ModelRow).options(
        selectinload(ModelRow.aspects)
        .selectinload(AspectRow.observation)
        .load_only(ObservationRow.aspect_id),
        selectinload(ModelRow.actions),
        selectinload(ModelRow.edges),
    )


def get_model(session: Session, model_id: int) -> ModelRow:
    row = session.execute(model_query().where(ModelRow.id == model_id)).scalar_one_or_none()
    if row is None:
        raise NotFound("model", model_id)
    return row


def get_model_by_name(session: Session, name: str) -> ModelRow | None:
    return session.execute(model_query().where(ModelRow.name == name)).scalar_one_or_none()


def model_version(session: Session, model_id: int) -> tuple[int, datetime]:
    """(revision, created_at) of a model: a cache key that a re-created model with the same id
    (SQLite reuses the highest rowid after a delete) does not share."""
    row = session.execute(
        select(ModelRow.revision, ModelRow.created_at).where(ModelRow.id == model_id)
    ).first()
    if row is None:
        raise NotFound("model", model_id)
    return int(row[0]), row[1]


def touch_model(model: ModelRow, now: datetime) -> None:
    """Record a change of the model's graph (cache keys use the revision)."""
    model.revision = (model.revision or 0) + 1
    model.updated_at = now


def list_models(
    session: Session, limit: int, offset: int
) -> tuple[list[tuple[int, str, int, int]], int]:
    total = session.execute(select(func.count(ModelRow.id))).scalar_one()
    n_aspects = (
        select(func.count(AspectRow.id)).where(AspectRow.model_id == ModelRow.id).scalar_subquery()
    )
    n_edges = (
        select(func.count(EdgeRow.id)).where(EdgeRow.model_id == ModelRow.id).scalar_subquery()
    )
    rows = session.execute(
        select(ModelRow.id, ModelRow.name, n_aspects, n_edges)
        .order_by(ModelRow.id)
        .limit(limit)
        .offset(offset)
    ).all()
    return [(r[0], r[1], r[2], r[3]) for r in rows], total


def add_model(session: Session, model: ModelRow) -> ModelRow:
    exists = session.execute(select(ModelRow.id).where(ModelRow.name == model.name)).first()
    if exists is not None:
        raise Conflict(DUPLICATE_MODEL.format(name=model.name), field="name")
    session.add(model)
    session.flush()
    return model


def delete_model(session: Session, model_id: int) -> None:
    model = session.get(ModelRow, model_id)
    if model is None:
        raise NotFound("model", model_id)
    active = session.execute(
        select(TrialRow.model_id, TrialRow.candidate_model_ids).where(TrialRow.status.in_(ACTIVE))
    ).all()
    # An identify trial needs every candidate it names, not only its first (model_id).
    busy = sum(1 for mid, candidates in active if mid == model_id or model_id in (candidates or ()))
    if busy:
        raise Conflict(MODEL_BUSY.format(model_id=model_id, n=busy))
    session.delete(model)
    session.flush()


def find_aspect(model: ModelRow, name: str) -> AspectRow | None:
    for a in model.aspects:
        if a.name == name:
            return a
    return None


def get_aspect(model: ModelRow, name: str) -> AspectRow:
    row = find_aspect(model, name)
    if row is None:
        raise NotFound("aspect", name, known=tuple(sorted(a.name for a in model.aspects)))
    return row


def find_action(model: ModelRow, name: str) -> ActionRow | None:
    for a in model.actions:
        if a.name == name:
            return a
    return None


def add_aspect(session: Session, model: ModelRow, aspect: AspectRow, now: datetime) -> AspectRow:
    if find_aspect(model, aspect.name) is not None:
        raise Conflict(DUPLICATE_ASPECT.format(model_id=model.id, name=aspect.name), "name")
    model.aspects.append(aspect)
    touch_model(model, now)
    session.flush()
    return aspect


def delete_aspect(session: Session, model: ModelRow, name: str, now: datetime) -> None:
    aspect = get_aspect(model, name)
    using = [e.id for e in model.edges if aspect.id in (e.source_id, e.target_id)]
    if using:
        raise Conflict(ASPECT_IN_USE.format(name=name, edges=using))
    model.aspects.remove(aspect)
    touch_model(model, now)
    session.flush()


def get_edge(model: ModelRow, edge_id: int) -> EdgeRow:
    for e in model.edges:
        if e.id == edge_id:
            return e
    raise NotFound("edge", edge_id)


def add_edge(session: Session, model: ModelRow, edge: EdgeRow, key: str, now: datetime) -> EdgeRow:
    for e in model.edges:
        if (e.source_id, e.target_id, e.action_id) == (
            edge.source_id,
            edge.target_id,
            edge.action_id,
        ):
            raise Conflict(DUPLICATE_EDGE.format(model_id=model.id, key=key), "edge")
    model.edges.append(edge)
    touch_model(model, now)
    session.flush()
    return edge


def delete_edge(session: Session, model: ModelRow, edge_id: int, now: datetime) -> None:
    edge = get_edge(model, edge_id)
    model.edges.remove(edge)
    touch_model(model, now)
    session.flush()


def get_observation(session: Session, aspect: AspectRow) -> ObservationRow:
    row = session.get(ObservationRow, aspect.id)
    if row is None:
        raise NotFound("observation of aspect", aspect.name)
    return row


def put_observation(session: Session, aspect: AspectRow, obs: ObservationRow) -> ObservationRow:
    """Store the aspect's observation; its calibration was measured against the old one, so it
    goes too."""
    old = session.get(ObservationRow, aspect.id)
    if old is not None:
        session.delete(old)
        session.flush()
    delete_calibration(session, aspect.id)
    obs.aspect_id = aspect.id
    session.add(obs)
    session.flush()
    return obs


def get_jacobian(session: Session, aspect: AspectRow) -> JacobianRow:
    row = session.get(JacobianRow, aspect.id)
    if row is None:
        raise NotFound("jacobian of aspect", aspect.name)
    return row


def put_jacobian(
    session: Session,
    aspect_id: int,
    rows: int,
    cols: int,
    values: list[list[float]],
    runs: int | None,
    now: datetime,
) -> JacobianRow:
    """Store a Jacobian; ``runs=None`` counts one more run than the stored one had."""
    row = session.get(JacobianRow, aspect_id)
    if row is None:
        row = JacobianRow(aspect_id=aspect_id, runs=0)
        session.add(row)
    row.rows, row.cols, row.values = rows, cols, values
    row.runs = (row.runs or 0) + 1 if runs is None else runs
    row.updated_at = now
    session.flush()
    return row


def get_calibration(session: Session, aspect: AspectRow) -> CalibrationRow:
    row = session.get(CalibrationRow, aspect.id)
    if row is None:
        raise NotFound("calibration of aspect", aspect.name, field="aspect")
    return row


def put_calibration(session: Session, aspect_id: int, row: CalibrationRow) -> CalibrationRow:
    """Store (or replace) an aspect's calibration."""
    delete_calibration(session, aspect_id)
    row.aspect_id = aspect_id
    session.add(row)
    session.flush()
    return row


def delete_calibration(session: Session, aspect_id: int) -> None:
    old = session.get(CalibrationRow, aspect_id)
    if old is not None:
        session.delete(old)
        session.flush()


def calibrated_aspect_ids(session: Session, model_id: int) -> set[int]:
    rows = session.execute(
        select(CalibrationRow.aspect_id)
        .join(AspectRow, AspectRow.id == CalibrationRow.aspect_id)
        .where(AspectRow.model_id == model_id)
    ).scalars()
    return set(rows)


def observed_aspect_ids(session: Session, model_id: int) -> set[int]:
    rows = session.execute(
        select(ObservationRow.aspect_id)
        .join(AspectRow, AspectRow.id == ObservationRow.aspect_id)
        .where(AspectRow.model_id == model_id)
    ).scalars()
    return set(rows)
