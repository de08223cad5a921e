"""The funnel's stop tests, each a small function of what the loop senses: None, or a typed Stop.

The loop (`loop.run_funnel`) applies them in a fixed order at every observation: lost keypoints,
a non-finite potential, the controller's refusal, divergence, the iteration cap, the excursion
bound before a step, and the load cell's contact after it. A Stop's `detail` is the reason text
the funnel's result stores, word for word (results are compared across versions by it).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planner import ServoMode
from planner.enums import FunnelStop
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.safety import DivergenceWatch


class Stop(NamedTuple):
    """Why a funnel stopped unconverged: the kind, and the reason in words."""

    kind: FunnelStop
    detail: str


class LostKeypoints:
    """Fewer than `min_matched` keypoints matched for `patience` consecutive observations."""

    def __init__(self, min_matched: int, patience: int) -> None:
        self.min_matched = min_matched
        self.patience = patience
        self.count = 0  # consecutive observations with too few matches

    def update(self, matched: int) -> Stop | None:
        """Count one observation with `matched` keypoints; the stop when patience ran out."""
        if matched >= self.min_matched:
            self.count = 0
            return None
        self.count += 1
        if self.count < self.patience:
            return None
        if matched == 0:
            return Stop(FunnelStop.LOST_KEYPOINTS, "lost all keypoints")
        return Stop(
            FunnelStop.LOST_KEYPOINTS, f"lost keypoints: {matched} matched < {self.min_matched}"
        )


def potential_not_finite(potential: float, matched: int) -> Stop | None:
    """A potential that is not finite although >= 2 keypoints matched (with fewer it is inf by
    definition, which the lost-keypoints test judges)."""
    if matched >= 2 and not np.isfinite(potential):
        return Stop(FunnelStop.POTENTIAL_NOT_FINITE, "potential is not finite")
    return None


def divergence_watch(mode: ServoMode, config: FunnelConfig) -> DivergenceWatch:
    """The divergence test of a servo mode's error: the paper's potential is a squared distance
    (px^2), so the same growth of a distance is factor^2; the Gauss-Newton modes watch px."""
    if mode is ServoMode.PAPER:
        return DivergenceWatch(
            config.divergence_window, config.divergence_factor**2, config.epsilon.potential
        )
    return DivergenceWatch(
        config.divergence_window, config.divergence_factor, config.epsilon.residual_px
    )


def diverged(
    watch: DivergenceWatch, error: float, matched: int, min_matched: int, error_name: str
) -> Stop | None:
    """The controller's error (named `error_name`) watched for growth; frames with fewer than
    `min_matched` keypoints are not watched."""
    growth = watch.update(error) if matched >= min_matched else None
    if growth is None:
        return None
    return Stop(FunnelStop.DIVERGED, f"diverged: {error_name} {growth}")


def iteration_cap(iterations: int, max_iterations: int) -> Stop | None:
    """The cap: this observation, the run's `iterations + 1`-th, is its last allowed."""
    if iterations >= max_iterations - 1:
        return Stop(FunnelStop.MAX_ITERATIONS, f"not converged within {max_iterations} iterations")
    return None


def excursion(reach_m: float, max_excursion_m: float) -> Stop | None:
    """The next step would take the hand reach_m (m, forward kinematics) from where the funnel
    started, beyond max_excursion_m."""
    if reach_m > max_excursion_m:
        return Stop(
            FunnelStop.EXCURSION,
            f"excursion: the next step would take the hand {100.0 * reach_m:.2f} cm from "
            f"where the funnel started > {100.0 * max_excursion_m:.2f} cm",
        )
    return None


def contact(step: int, away_m: float) -> Stop:
    """The load cell stopped step `step` (1-based), which was undone; the hand is away_m (m)
    from where the funnel started."""
    return Stop(
        FunnelStop.CONTACT,
        f"contact: the load cell stopped step {step}, which was undone "
        f"(the hand {100.0 * away_m:.2f} cm from where the funnel started)",
    )
