"""What a funnel run returns: one record per observation and the run's outcome."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from planner import ServoMode
from planner.enums import FunnelStop
from sim_worker.servo.observer import Snapshot


class IterationRecord(NamedTuple):
    """One observation of a funnel run (probe moves included)."""

    iteration: int  # 0-based index among the run's observations
    potential: float  # the paper's all-pairs potential, px^2 + rad^2; inf with < 2 matches
    residual_px: float  # relative residual RMS px (Gauss-Newton modes); nan when not computed
    matched: int  # keypoints matched to the target
    # ||joint move|| rad: the step taken after this observation (0 on the last), or for a probe
    # the probe move that led to it
    step_norm_rad: float
    elapsed_s: float  # wall clock since the run's first observation
    probe: bool  # an observation of a probe move, not of a servo step


@dataclass(frozen=True, slots=True)
class FunnelResult:
    """converged, iterations (= len(records)), records, jacobian (the learned J_v, to memorise),
    reason (the stop in words, None when converged), stop (which test stopped the run,
    FunnelStop.CONVERGED when it converged), mode, start/final snapshots for the figure,
    timings (mean ms: render and features per observation, control per iteration), static (T,)
    bool (the static-keypoint set the relative residual used; None in paper mode), diverged
    (stopped by the divergence or the excursion test; `stop` says which), max_excursion_m (the
    largest distance of the hand from where the funnel started, by forward kinematics of the
    sensed joints), contact_stopped (the robot's load cell stopped a step, which was undone;
    `stop` is FunnelStop.CONTACT)."""

    converged: bool
    iterations: int
    records: tuple[IterationRecord, ...]
    jacobian: np.ndarray
    reason: str | None
    stop: FunnelStop
    mode: ServoMode
    start: Snapshot | None
    final: Snapshot | None
    timings_ms: dict[str, float]
    static: np.ndarray | None
    diverged: bool = False
    max_excursion_m: float = 0.0
    contact_stopped: bool = False

    def record_rows(self) -> np.ndarray:
        """(iterations, 3) = potential, matched, step_norm_rad: the trial result's "records"."""
        rows = [(r.potential, r.matched, r.step_norm_rad) for r in self.records]
        return np.array(rows, np.float64).reshape(-1, 3)
