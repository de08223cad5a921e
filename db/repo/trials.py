"""The trial lease queue: list, claim, heartbeat, release, complete, and bury exhausted trials.

The claim is one portable ``UPDATE ... WHERE id = (SELECT ... FOR UPDATE SKIP LOCKED)
RETURNING`` (SQLAlchemy drops the locking clause on SQLite, where the write session's BEGIN
IMMEDIATE serialises writers instead).
"""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Update, and_, func, or_, select, update
from sqlalchemy.orm import Session, defer

from db.errors import Conflict, LeaseLost, NotFound
from db.tables import (
    TrialImageRow,
    TrialRow,
    TrialVideoRow,
)
from planner.enums import TrialStatus

# Messages as constants: tests assert on them.
LEASE_LOST = "lease lost: trial {trial_id} is {status} and the token is not its current lease"
RESULT_CONFLICT = "trial {trial_id} already has a different result"
TRIAL_DEAD = "trial {trial_id} is dead: {reason}"
DEAD_REASON = "lease expired on all {attempts} of max_attempts={max_attempts} attempts"
NOT_CANCELLABLE = (
    "trial {trial_id} is {status}: only a queued trial can be cancelled (a leased one finishes "
    "or is abandoned by its lease)"
)

ACTIVE = (TrialStatus.QUEUED, TrialStatus.LEASED)


def get_trial(session: Session, trial_id: int) -> TrialRow:
    row = session.get(TrialRow, trial_id)
    if row is None:
        raise NotFound("trial", trial_id)
    return row


def trial_of_belief(session: Session, belief_id: int) -> int | None:
    """The id of the trial whose belief this is (None for a free-standing belief)."""
    return session.scalars(
        select(TrialRow.id).where(TrialRow.belief_id == belief_id).limit(1)
    ).first()


def list_trials(
    session: Session, status: str | None, limit: int, offset: int
) -> tuple[list[tuple[TrialRow, str | None]], int]:
    """A page of trials with their result's outcome; the plan and result columns (megabytes
    per trial) are not loaded."""
    where = [] if status is None else [TrialRow.status == status]
    total = session.execute(select(func.count(TrialRow.id)).where(*where)).scalar_one()
    rows = session.execute(
        select(TrialRow, TrialRow.result["outcome"].as_string())
        .options(defer(TrialRow.plan), defer(TrialRow.result))
        .where(*where)
        .order_by(TrialRow.id)
        .limit(limit)
        .offset(offset)
    ).all()
    return [(t, outcome) for t, outcome in rows], total


def cancel(session: Session, trial_id: int, now: datetime) -> TrialRow:
    """Take a queued trial off the queue (Conflict naming its status otherwise)."""
    trial = session.execute(
        select(TrialRow).where(TrialRow.id == trial_id).with_for_update()
    ).scalar_one_or_none()
    if trial is None:
        raise NotFound("trial", trial_id)
    if trial.status != TrialStatus.QUEUED:
        raise Conflict(NOT_CANCELLABLE.format(trial_id=trial_id, status=trial.status), "status")
    trial.status = TrialStatus.CANCELLED
    trial.updated_at = now
    session.flush()
    return trial


def cancel_queued(session: Session, trial_ids: Any, now: datetime) -> int:
    """Cancel every queued trial among trial_ids (a select of ids) in one statement: how many.

    The status test is in the UPDATE itself, so a trial claimed meanwhile stays leased."""
    ids = session.scalars(
        update(TrialRow)
        .where(TrialRow.id.in_(trial_ids), TrialRow.status == TrialStatus.QUEUED)
        .values(status=TrialStatus.CANCELLED, updated_at=now)
        .returning(TrialRow.id)
        .execution_options(synchronize_session=False)
    ).all()
    session.expire_all()
    return len(ids)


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
    trial_id = session.execute(claim_statement(worker_id, lease_s, now, token)).scalar_one_or_none()
    if trial_id is None:
        return None
    trial = session.get(TrialRow, trial_id, populate_existing=True)
    assert trial is not None  # the UPDATE just returned it
    return trial, token


def claim_statement(worker_id: str, lease_s: float, now: datetime, token: str) -> Update:
    """The claim's one statement: lease the oldest claimable trial, returning its id (or none)."""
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
    return (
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
    video: tuple[str, bytes] | None = None,
) -> TrialRow:
    """Mark the trial done with its result, its images (name -> PNG) and its video (media
    type, bytes), in the caller's transaction."""
    trial.status = TrialStatus.DONE
    trial.result = result
    trial.result_sha256 = digest
    trial.lease_expires_at = None
    trial.updated_at = now
    for name, png in images.items():
        session.add(TrialImageRow(trial_id=trial.id, name=name, png=png))
    if video is not None:
        session.add(TrialVideoRow(trial_id=trial.id, media_type=video[0], data=video[1]))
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


def get_trial_video(session: Session, trial_id: int) -> tuple[str, bytes]:
    """The trial's video as (media type, bytes); NotFound for no trial or no video."""
    get_trial(session, trial_id)
    row = session.execute(
        select(TrialVideoRow.media_type, TrialVideoRow.data).where(
            TrialVideoRow.trial_id == trial_id
        )
    ).one_or_none()
    if row is None:
        raise NotFound("video of trial", trial_id, field="video")
    return str(row[0]), bytes(row[1])
