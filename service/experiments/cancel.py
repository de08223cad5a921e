"""Bounds on experiments: the case cap of every kind, and cancelling an experiment's queued
trials (leased ones finish, or are abandoned by the lease rules)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from db.repo import experiments as xrepo
from db.repo import trials as trial_repo
from db.tables import ExperimentCaseRow, ExperimentRow, TrialRow
from planner.contract.experiments import ConvergenceParams, ExperimentIn
from service.errors import InvalidInput
from service.experiments import operations as xops
from service.experiments.identification import MAX_CASES

CONVERGENCE_TOO_MANY = (
    "{m1} slide-1 magnitudes x {m2} slide-2 magnitudes x {d} directions x {s} structures = "
    "{total} trials; at most {max_cases} per experiment"
)


def check_case_cap(body: ExperimentIn) -> None:
    """422 naming the limit when a convergence experiment would queue more than MAX_CASES
    trials. A roa grid is at most MAX_GRID_SIZE² = 1681 (its schema); identification checks
    its own, with its candidates resolved."""
    params = xops.parse_params(body.kind, body.params)
    if isinstance(params, ConvergenceParams):
        m1, m2 = len(params.slide1_magnitudes_m), len(params.slide2_magnitudes_m)
        d, n_s = params.directions, len(set(params.structures))
        total = m1 * m2 * d * n_s
        if total > MAX_CASES:
            raise InvalidInput(
                "params.directions",
                CONVERGENCE_TOO_MANY.format(
                    m1=m1, m2=m2, d=d, s=n_s, total=total, max_cases=MAX_CASES
                ),
            )


def cancel_experiment(session: Session, experiment_id: int, now: datetime) -> ExperimentRow:
    """Cancel the experiment's queued trials; it completes (its summary over the trials that
    finished) once no leased trial is left. A finished experiment is returned unchanged."""
    row = xrepo.get_experiment(session, experiment_id)
    ids = select(ExperimentCaseRow.trial_id).where(ExperimentCaseRow.experiment_id == row.id)
    trial_repo.cancel_queued(session, ids, now)
    xops.complete_if_finished(session, row, now)
    return row


def cancel_trial(session: Session, trial_id: int, now: datetime) -> TrialRow:
    """Cancel one queued trial (409 naming its status otherwise); its experiment completes if
    that was the last unfinished trial."""
    trial = trial_repo.cancel(session, trial_id, now)
    experiment = xrepo.experiment_of_trial(session, trial_id)
    if experiment is not None:
        xops.complete_if_finished(session, experiment, now)
    return trial
