"""The arm's self-motion by proprioception: what the Gauss-Newton modes hold besides the hand's
orientation.

A 7-joint arm can turn its elbow about the shoulder-wrist line (its self-motion) while the hand
stays put. The image residual near its floor does not constrain that motion, but a probe-measured
J_v attributes small spurious image motion to it, so a persistent residual bias drives the arm
along it: the forearm keypoints that count as the hand change appearance and stop matching, and
the ε-test never passes. The hold is a spring on the self-motion alone, N (q - q_start) with
N = I - J6+ J6 the projector onto the null space of the hand's 6-D Jacobian J6 (forward
kinematics of the sensed joints): it costs nothing along a joint motion that moves or turns the
hand.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sim_worker.servo.orientation import rotation_vector_rad

PoseFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
JacobianFn = Callable[[np.ndarray], np.ndarray]
_FD_RAD = 1e-4  # finite-difference step of the hand's Jacobian


def pose_from_joints(scene: Any) -> PoseFn | None:
    """The hand's position (3,) m and rotation (3, 3) at joints q by the scene's forward
    kinematics (a Robot's `hand_pose_from_joints`, a Scene's `ik.forward`), or None."""
    pose = getattr(scene, "hand_pose_from_joints", None)
    if not callable(pose):
        pose = getattr(getattr(scene, "ik", None), "forward", None)
    if not callable(pose):
        return None
    fk = pose

    def at(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        position, rotation = fk(np.asarray(q, np.float64))
        return np.asarray(position, np.float64), np.asarray(rotation, np.float64)

    return at


def jacobian_from_joints(scene: Any) -> JacobianFn | None:
    """The hand's 6-D Jacobian (6, n) at joints q (rows as `hand_jacobian`): the scene's analytic
    one (a Robot's `hand_jacobian_from_joints`, a Scene's `ik.jacobian`), else finite
    differences of its forward kinematics, else None."""
    analytic = getattr(scene, "hand_jacobian_from_joints", None)
    if not callable(analytic):
        analytic = getattr(getattr(scene, "ik", None), "jacobian", None)
    if callable(analytic):
        jac = analytic
        return lambda q: np.asarray(jac(np.asarray(q, np.float64)), np.float64)
    pose = pose_from_joints(scene)
    if pose is None:
        return None
    fk = pose
    return lambda q: hand_jacobian(fk, q)


def hand_jacobian(pose: PoseFn, q: np.ndarray) -> np.ndarray:
    """The hand's 6-D Jacobian (6, n) at joints q, by finite differences of `pose`: rows m/rad of
    position, then rad/rad of the rotation vector (world axes)."""
    q = np.asarray(q, np.float64)
    p0, r0 = pose(q)
    jac = np.empty((6, q.shape[0]))
    for j in range(q.shape[0]):
        moved = q.copy()
        moved[j] += _FD_RAD
        p, r = pose(moved)
        jac[:3, j] = (p - p0) / _FD_RAD
        jac[3:, j] = rotation_vector_rad(r @ r0.T) / _FD_RAD
    return jac


def null_space_projector(jacobian: np.ndarray, rcond: float = 1e-6) -> np.ndarray:
    """N = I - J+ J (n, n): the joint motions that J (m, n) maps to zero. Position (m) and
    rotation (rad) rows are mixed; only J's null space matters here, not their relative scale."""
    jac = np.asarray(jacobian, np.float64)
    return np.eye(jac.shape[1]) - np.linalg.pinv(jac, rcond=rcond) @ jac


class SelfMotionHold:
    """The arm's self-motion held at the funnel's start."""

    def __init__(self, jacobian: JacobianFn, q_start: np.ndarray) -> None:
        self._jacobian = jacobian
        self._q0 = np.asarray(q_start, np.float64).copy()

    def linearised(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N (n, n), N (q - q_start) (n,) rad) at the sensed joints q, N measured at q: the
        hand's Jacobian changes along the funnel's path, and a hand motion at q must cost
        nothing. One Jacobian (analytic where the scene has one) and a pseudo-inverse per call."""
        q = np.asarray(q, np.float64)
        projector = null_space_projector(self._jacobian(q))
        return projector, projector @ (q - self._q0)
