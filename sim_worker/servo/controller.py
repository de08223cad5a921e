"""What a servo controller is to the funnel's loop: one per servo mode, behind one Protocol.

The loop observes, asks the controller for a step, moves the arm and applies the stop tests
(`stops`: lost keypoints, divergence, the iteration cap, ...); the controller owns J_v and its
ε-test, and says when it refuses to start or to pass it (a typed `stops.Stop`). A
controller reads only observations and its own joint positions, never the ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from planner import ServoMode
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.observer import Frame, Observer, SceneLike
from sim_worker.servo.stops import Stop


@dataclass(frozen=True, slots=True)
class ControllerSetup:
    """What a controller needs at start. jacobian: a memorised J_v in the mode's layout (checked
    by the loop) or None; static (T,) bool: the target keypoints measured not to move with the
    arm, or None; rng: the paper's random initial J_v."""

    scene: SceneLike
    observer: Observer
    config: FunnelConfig
    n_joints: int
    jacobian: np.ndarray | None
    static: np.ndarray | None
    rng: np.random.Generator


class Opening(NamedTuple):
    """What a controller did before its first step."""

    # observations of moves made while starting (probe moves), each with the norm rad of the
    # move that led to it; they count as iterations
    observations: list[tuple[Frame, float]]
    refusal: Stop | None = None  # why the funnel cannot start (it stops unconverged)


class Proposal(NamedTuple):
    """A controller's answer to one observation."""

    step_rad: np.ndarray  # (n,) joint step; zeros when converged or holding still
    converged: bool  # the controller's own ε-test passed
    error: float  # what the divergence test watches, in the units `Controller.error_name` says
    residual_px: float = float("nan")  # relative residual RMS px (Gauss-Newton modes), recorded
    # why the ε-test cannot pass here although its error is within ε; the loop stops the funnel
    # unconverged with it (Gauss-Newton modes: `EpsilonStreak` after `epsilon_frames` frames)
    refusal: Stop | None = None


def hold(n_joints: int, potential: float) -> Proposal:
    """No step: too few keypoints matched to steer by; the potential is what the loop watches."""
    return Proposal(np.zeros(n_joints), False, potential)


class Controller(Protocol):
    """One servo mode. `jacobian` is its current J_v (what a converged run memorises); `static`
    the static-keypoint set its residual used (None when it uses none)."""

    mode: ServoMode
    error_name: str
    jacobian: np.ndarray
    static: np.ndarray | None

    def start(self, frame: Frame, q: np.ndarray, max_iterations: int) -> Opening:
        """Prepare from the first observation `frame` at joints q (rad)."""
        ...

    def learn(self, before: Frame, after: Frame, delta_q_rad: np.ndarray) -> None:
        """Learn from the joint move delta_q_rad (n,) between two consecutive observations."""
        ...

    def propose(self, frame: Frame, q: np.ndarray, potential: float) -> Proposal:
        """The ε-test and the next joint step for the observation `frame` at joints q; potential
        is `full_potential` of the frame (px^2 + rad^2)."""
        ...
