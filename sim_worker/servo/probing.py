"""Orthogonal probe moves: J_v measured one joint at a time, and the keypoints it shows static."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sim_worker.servo import maths
from sim_worker.servo.broyden import broyden_between
from sim_worker.servo.observer import Frame, Observer, SceneLike


class ProbeMoves(NamedTuple):
    """J_v after a round of probe moves and what each move observed."""

    jacobian: np.ndarray  # (4 T, n)
    # (frame, norm rad of the joint move that led to it): n probes, then the return to q if made
    observations: list[tuple[Frame, float]]


def probe_jacobian(
    scene: SceneLike,
    observer: Observer,
    q: np.ndarray,
    delta_rad: float,
    base: Frame,
    jacobian: np.ndarray,
    return_to_start: bool = True,
) -> ProbeMoves:
    """J_v by orthogonal probe moves: q + delta e_j for each joint j, each observation compared
    with `base` (the observation at q) by Broyden's rule with mu = 1 (for a linear map this is
    exactly the finite difference of the rows matched in both), then back to q (unless
    return_to_start is False: the servo then starts from the last probe, one observation less).

    Rows of keypoints never matched in a probe keep their value in `jacobian`.
    """
    n = q.shape[0]
    jac = np.array(jacobian, np.float64, copy=True)
    frames: list[tuple[Frame, float]] = []
    q_prev = q
    for joint in range(n):
        step = np.zeros(n)
        step[joint] = delta_rad
        q_moved = np.asarray(scene.move_joints(q + step), np.float64)
        moved = observer.observe()
        jac = broyden_between(jac, base, moved, q_moved - q, maths.GN_ROWS_PER_KEYPOINT, 1.0)
        frames.append((moved, float(np.linalg.norm(q_moved - q_prev))))
        q_prev = q_moved
    if return_to_start:
        q_back = np.asarray(scene.move_joints(q), np.float64)
        frames.append((observer.observe(), float(np.linalg.norm(q_back - q_prev))))
    return ProbeMoves(jac, frames)


class Measurement(NamedTuple):
    """A J_v measured by probe moves, and what the probes showed about each target keypoint."""

    jacobian: np.ndarray  # (4 T, n)
    static: np.ndarray  # (T,) bool: matched in a probe and not moved by the arm (background)


def static_keypoints(
    base: Frame, probes: list[Frame], jacobian: np.ndarray, min_px_per_rad: float
) -> np.ndarray:
    """Target keypoints (T,) bool that the probes measured and J_v shows to be uncontrollable.

    A keypoint counts as measured when it was matched in `base` and in every probe: a probe
    that did not see it leaves its J_v column at zero, so a forearm keypoint seen only in the
    wrist probes would look static, and static keypoints are the reference the hand's residual
    is taken against (they must move with the object, not stay with the arm).
    """
    rows_per = maths.GN_ROWS_PER_KEYPOINT
    size = jacobian.shape[0] // rows_per
    measured = np.zeros(size, dtype=bool)
    measured[base.target_index] = True
    for moved in probes:
        seen = np.zeros(size, dtype=bool)
        seen[moved.target_index] = True
        measured &= seen
    if not probes:
        measured[:] = False
    index = np.flatnonzero(measured)
    moving = maths.controllable_keypoints(jacobian, index, rows_per, min_px_per_rad)
    static = np.zeros(size, dtype=bool)
    static[index[~moving]] = True
    return static


def measure_at(
    scene: SceneLike, observer: Observer, q: np.ndarray, delta_rad: float, base: Frame | None = None
) -> Measurement:
    """Finite-difference J_v (4 T, n) at q from zero by `probe_jacobian` (the scene is left at q),
    and the static keypoints it shows.

    Rows of keypoints not matched in both observations stay zero. Used by oracle-gn (before every
    step) and by calibrate_epsilon.
    """
    n = q.shape[0]
    zero = np.zeros((maths.GN_ROWS_PER_KEYPOINT * observer.target.size, n))
    base = base if base is not None else observer.observe()
    moves = probe_jacobian(scene, observer, q, delta_rad, base, zero)
    probes = [f for f, _ in moves.observations[:n]]
    return Measurement(
        moves.jacobian,
        static_keypoints(base, probes, moves.jacobian, observer.config.controllable_px_per_rad),
    )
