"""Repository functions over a Session: queries and state changes of rows, no planner logic.

Every function works inside the caller's transaction; the caller commits (one transaction per
request). Queries use portable SQL only: the claim is one ``UPDATE ... WHERE id = (SELECT ...
FOR UPDATE SKIP LOCKED) RETURNING`` (SQLAlchemy drops the locking clause on SQLite, where the
write session's BEGIN IMMEDIATE serialises writers instead).
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.orm import Session, selectinload

from db.errors import Conflict, LeaseLost, NotFound
from db.tables import (
    ActionRow,
    AspectRow,
    BeliefRow,
    EdgeRow,
    JacobianRow,
    ModelRow,
    ObservationRow,
    TrialImageRow,
    TrialRow,
    TrialStatus,
)

# Messages as constants: tests assert on them.
DUPLICATE_MODEL = "name: a model named {name!r} already exists"
DUPLICATE_ASPECT = "name: model {model_id} already has an aspect named {name!r}"
DUPLICATE_EDGE = "edge: model {model_id} already has the edge {key!r}"
MODEL_BUSY = "model {model_id} has {n} queued or leased trial(s); wait for them or let them die"
ASPECT_IN_USE = "aspect {name!r} is used by edge(s) {edges}; delete those edges first"
LEASE_LOST = "lease lost: trial {trial_id} is {status} and the token is not its current lease"
RESULT_CONFLICT = "trial {trial_id} already has a different result"
TRIAL_DEAD = "trial {trial_id} is dead: {reason}"
DEAD_REASON = "lease expired on all {attempts} of max_attempts={max_attempts} attempts"

ACTIVE = (TrialStatus.QUEUED, TrialStatus.LEASED)


# --- models, aspects, actions, edges ---------------------------------------------------------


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
    busy = session.execute(
        select(func.count(TrialRow.id)).where(
            TrialRow.model_id == model_id, TrialRow.status.in_(ACTIVE)
        )
    ).scalar_one()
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
        raise NotFound("aspect", name)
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
    old = session.get(ObservationRow, aspect.id)
    if old is not None:
        session.delete(old)
        session.flush()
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


# --- beliefs ----------------------------------------------------------------------------------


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


# --- trials and leases ------------------------------------------------------------------------


def get_trial(session: Session, trial_id: int) -> TrialRow:
    row = session.get(TrialRow, trial_id)
    if row is None:
        raise NotFound("trial", trial_id)
    return row


def list_trials(
    session: Session, status: str | None, limit: int, offset: int
) -> tuple[Sequence[TrialRow], int]:
    where = [] if status is None else [TrialRow.status == status]
    total = session.execute(select(func.count(TrialRow.id)).where(*where)).scalar_one()
    rows = (
        session.execute(
            select(TrialRow).where(*where).order_by(TrialRow.id).limit(limit).offset(offset)
        )
        .scalars()
        .all()
    )
    return rows, total


def bury_exhausted(session: Session, now: datetime) -> int:
    """Mark dead every leased trial whose lease expired on its last allowed attempt."""
    rows = (
        session.execute(
            select(TrialRow).where(
                TrialRow.status == TrialStatus.LEASED,
                TrialRow.lease_expires_at < now,
                TrialRow.attempts >= TrialRow.max_attempts,
            )
        )
        .scalars()
        .all()
    )
    for t in rows:
        t.status = TrialStatus.DEAD
        t.dead_reason = DEAD_REASON.format(attempts=t.attempts, max_attempts=t.max_attempts)
        t.lease_token = None
        t.lease_expires_at = None
        t.updated_at = now
    session.flush()
    return len(rows)


def claim(
    session: Session, worker_id: str, lease_s: float, now: datetime
) -> tuple[TrialRow, str] | None:
    """Lease the oldest claimable trial (queued, or leased with an expired lease) in one statement.

    Returns the trial and its fresh lease token, or None when nothing is claimable. Each claim
    counts one attempt; a trial whose lease expired on its last attempt is buried first.
    """
    bury_exhausted(session, now)
    token = secrets.token_urlsafe(24)
    candidate = (
        select(TrialRow.id)
        .where(
            or_(
                TrialRow.status == TrialStatus.QUEUED,
                and_(TrialRow.status == TrialStatus.LEASED, TrialRow.lease_expires_at < now),
            ),
            TrialRow.attempts < TrialRow.max_attempts,
        )
        .order_by(TrialRow.id)
        .limit(1)
        .with_for_update(skip_locked=True)
        .scalar_subquery()
    )
    stmt = (
        update(TrialRow)
        .where(TrialRow.id == candidate)
        .values(
            status=TrialStatus.LEASED,
            lease_token=token,
            lease_expires_at=now + timedelta(seconds=lease_s),
            lease_s=lease_s,
            worker_id=worker_id,
            attempts=TrialRow.attempts + 1,
            updated_at=now,
        )
        .returning(TrialRow.id)
        .execution_options(synchronize_session=False)
    )
    trial_id = session.execute(stmt).scalar_one_or_none()
    if trial_id is None:
        return None
    trial = session.get(TrialRow, trial_id, populate_existing=True)
    assert trial is not None  # the UPDATE just returned it
    return trial, token


def _lease_lost(session: Session, trial_id: int) -> LeaseLost:
    trial = get_trial(session, trial_id)
    return LeaseLost(LEASE_LOST.format(trial_id=trial_id, status=trial.status), "lease_token")


def heartbeat(session: Session, trial_id: int, token: str, now: datetime) -> datetime:
    """Extend a live lease by its length; LeaseLost when it expired or was taken over."""
    trial = session.execute(
        select(TrialRow)
        .where(
            TrialRow.id == trial_id,
            TrialRow.status == TrialStatus.LEASED,
            TrialRow.lease_token == token,
            TrialRow.lease_expires_at >= now,
        )
        .with_for_update()
    ).scalar_one_or_none()
    if trial is None:
        raise _lease_lost(session, trial_id)
    trial.lease_expires_at = now + timedelta(seconds=trial.lease_s)
    trial.updated_at = now
    session.flush()
    return trial.lease_expires_at


def release(session: Session, trial_id: int, token: str, now: datetime) -> TrialRow:
    """Give a lease back: the trial is queued again and the attempt is not counted."""
    trial = session.execute(
        select(TrialRow)
        .where(
            TrialRow.id == trial_id,
            TrialRow.status == TrialStatus.LEASED,
            TrialRow.lease_token == token,
        )
        .with_for_update()
    ).scalar_one_or_none()
    if trial is None:
        raise _lease_lost(session, trial_id)
    trial.status = TrialStatus.QUEUED
    trial.attempts = max(0, trial.attempts - 1)
    trial.lease_token = None
    trial.lease_expires_at = None
    trial.worker_id = None
    trial.updated_at = now
    session.flush()
    return trial


def begin_completion(
    session: Session, trial_id: int, token: str, digest: str
) -> tuple[TrialRow, bool]:
    """Check that a result may be stored. Returns (trial, is_new).

    Accepted with the current lease token (even if the lease has expired, as long as nobody took
    it over); the same result with the same token again is a no-op (is_new False); a stale token
    or a different result is a Conflict.
    """
    trial = session.execute(
        select(TrialRow).where(TrialRow.id == trial_id).with_for_update()
    ).scalar_one_or_none()
    if trial is None:
        raise NotFound("trial", trial_id)
    if trial.status == TrialStatus.DONE:
        if trial.lease_token == token and trial.result_sha256 == digest:
            return trial, False
        if trial.lease_token == token:
            raise Conflict(RESULT_CONFLICT.format(trial_id=trial_id), "result")
        raise LeaseLost(LEASE_LOST.format(trial_id=trial_id, status=trial.status), "lease_token")
    if trial.status == TrialStatus.DEAD:
        raise Conflict(TRIAL_DEAD.format(trial_id=trial_id, reason=trial.dead_reason))
    if trial.status != TrialStatus.LEASED or trial.lease_token != token:
        raise LeaseLost(LEASE_LOST.format(trial_id=trial_id, status=trial.status), "lease_token")
    return trial, True


def finish(
    session: Session,
    trial: TrialRow,
    result: dict[str, Any],
    digest: str,
    images: dict[str, bytes],
    now: datetime,
) -> TrialRow:
    trial.status = TrialStatus.DONE
    trial.result = result
    trial.result_sha256 = digest
    trial.lease_expires_at = None
    trial.updated_at = now
    for name, png in images.items():
        session.add(TrialImageRow(trial_id=trial.id, name=name, png=png))
    session.flush()
    return trial


def get_trial_image(session: Session, trial_id: int, name: str) -> bytes:
    get_trial(session, trial_id)
    png = session.execute(
        select(TrialImageRow.png).where(
            TrialImageRow.trial_id == trial_id, TrialImageRow.name == name
        )
    ).scalar_one_or_none()
    if png is None:
        raise NotFound("image", name)
    return png


def observed_aspect_ids(session: Session, model_id: int) -> set[int]:
    rows = session.execute(
        select(ObservationRow.aspect_id)
        .join(AspectRow, AspectRow.id == ObservationRow.aspect_id)
        .where(AspectRow.model_id == model_id)
    ).scalars()
    return set(rows)
