"""Repository functions of experiments: rows in and out, inside the caller's transaction."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from db.errors import NotFound
from db.tables import ExperimentCaseRow, ExperimentRow, TrialRow
from planner.enums import ExperimentStatus, TrialStatus


def add_experiment(
    session: Session,
    experiment: ExperimentRow,
    cases: Sequence[tuple[dict[str, Any], TrialRow]],
) -> ExperimentRow:
    """Insert an experiment, its trials and one case row per (params, trial), in case order."""
    session.add(experiment)
    for trial in (t for _p, t in cases):
        session.add(trial)
    session.flush()
    session.add_all(
        ExperimentCaseRow(
            experiment_id=experiment.id, case_index=i, trial_id=trial.id, params=params
        )
        for i, (params, trial) in enumerate(cases)
    )
    session.flush()
    return experiment


def get_experiment(session: Session, experiment_id: int) -> ExperimentRow:
    row = session.get(ExperimentRow, experiment_id)
    if row is None:
        raise NotFound("experiment", experiment_id)
    return row


def list_experiments(
    session: Session, limit: int, offset: int
) -> tuple[Sequence[ExperimentRow], int]:
    total = session.execute(select(func.count(ExperimentRow.id))).scalar_one()
    rows = (
        session.execute(
            select(ExperimentRow).order_by(ExperimentRow.id).limit(limit).offset(offset)
        )
        .scalars()
        .all()
    )
    return rows, total


def status_counts(session: Session, experiment_id: int) -> dict[str, int]:
    """How many of the experiment's trials are in each status (every status present)."""
    rows = session.execute(
        select(TrialRow.status, func.count(TrialRow.id))
        .join(ExperimentCaseRow, ExperimentCaseRow.trial_id == TrialRow.id)
        .where(ExperimentCaseRow.experiment_id == experiment_id)
        .group_by(TrialRow.status)
    ).all()
    counts: dict[str, int] = dict.fromkeys(TrialStatus, 0)
    counts.update({str(s): int(n) for s, n in rows})
    return counts


def cases_with_trials(
    session: Session, experiment_id: int
) -> list[tuple[ExperimentCaseRow, TrialRow]]:
    rows = session.execute(
        select(ExperimentCaseRow, TrialRow)
        .join(TrialRow, ExperimentCaseRow.trial_id == TrialRow.id)
        .where(ExperimentCaseRow.experiment_id == experiment_id)
        .order_by(ExperimentCaseRow.case_index)
    ).all()
    return [(c, t) for c, t in rows]


def experiment_of_trial(session: Session, trial_id: int) -> ExperimentRow | None:
    return session.execute(
        select(ExperimentRow)
        .join(ExperimentCaseRow, ExperimentCaseRow.experiment_id == ExperimentRow.id)
        .where(ExperimentCaseRow.trial_id == trial_id)
    ).scalar_one_or_none()


def done_roa_experiment(
    session: Session, model_id: int, aspect: str, noise: str
) -> ExperimentRow | None:
    """The latest finished region-of-attraction experiment of the model's aspect under `noise`."""
    rows = session.execute(
        select(ExperimentRow)
        .where(
            ExperimentRow.model_id == model_id,
            ExperimentRow.kind == "roa",
            ExperimentRow.status == ExperimentStatus.DONE,
        )
        .order_by(ExperimentRow.id.desc())
    ).scalars()
    for row in rows:
        if row.params.get("aspect") == aspect and row.params.get("noise") == noise:
            return row
    return None
