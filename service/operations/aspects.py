"""Aspects and what is stored per aspect: add and patch aspects, observations, J_v, calibrations."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy.orm import Session

import planner
from db import repo
from db.tables import ModelRow, ObservationRow
from planner import contract as s
from service import convert
from service.errors import (
    JACOBIAN_SHAPE,
    STATIC_DUPLICATE,
    STATIC_KEYPOINT,
    InvalidInput,
)
from service.media import CheckedObservation


def add_aspect(session: Session, model_id: int, body: s.AspectIn, now: datetime) -> ModelRow:
    row = repo.get_model(session, model_id)
    aspect = convert.aspect_to_domain(body)
    repo.add_aspect(session, row, convert.aspect_row(aspect), now)
    return row


def patch_aspect(
    session: Session, model_id: int, name: str, body: s.AspectPatch, now: datetime
) -> ModelRow:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    changes = body.model_dump(exclude_none=True)
    for key, value in changes.items():
        setattr(aspect, key, value)
    planner.Aspect(aspect.name, aspect.epsilon_radius_m, aspect.roa_radius_m, aspect.appearance)
    if changes:
        repo.touch_model(row, now)
    session.flush()
    return row


def put_observation(
    session: Session, model_id: int, name: str, checked: CheckedObservation, now: datetime
) -> ObservationRow:
    """Store an observation whose buffers service.media checked (before the write gate)."""
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    obs = convert.observation_row(
        checked.body, checked.descriptors, checked.png, checked.depth, now
    )
    # The model's body says which aspects have an observation and a calibration (which goes).
    repo.touch_model(row, now)
    return repo.put_observation(session, aspect, obs)


def check_matrix(field: str, j: s.JacobianValues) -> None:
    if len(j.values) != j.rows or any(len(r) != j.cols for r in j.values):
        raise InvalidInput(field, JACOBIAN_SHAPE.format(rows=j.rows, cols=j.cols))


def put_jacobian(
    session: Session, model_id: int, name: str, body: s.JacobianIn, now: datetime
) -> s.JacobianOut:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    check_matrix("values", body)
    j = repo.put_jacobian(session, aspect.id, body.rows, body.cols, body.values, body.runs, now)
    return convert.jacobian_out(j)


def check_static_keypoints(field: str, indices: list[int], rows: int) -> None:
    size = rows // s.GN_ROWS_PER_KEYPOINT
    seen: set[int] = set()
    for i in indices:
        if i >= size:
            raise InvalidInput(field, STATIC_KEYPOINT.format(index=i, size=size, rows=rows))
        if i in seen:
            raise InvalidInput(field, STATIC_DUPLICATE.format(index=i))
        seen.add(i)


def put_calibration(
    session: Session, model_id: int, name: str, body: s.CalibrationIn, now: datetime
) -> s.CalibrationOut:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    check_matrix("jacobian.values", body.jacobian)
    check_static_keypoints("static_keypoints", body.static_keypoints, body.jacobian.rows)
    stored = repo.put_calibration(session, aspect.id, convert.calibration_row(body, now))
    repo.touch_model(row, now)  # the model's body says which aspects have a calibration
    return convert.calibration_out(aspect.name, stored)
