"""The hand's orientation by proprioception: what the Gauss-Newton modes hold while they servo.

The image residual is nearly blind to a rotation of the small hand about its own keypoints
combined with a translation of the grasp site, so a biased residual (per-trial depth and tool
errors) steers the hand along that direction: 18 degrees and 19 mm off the pose with an unchanged
residual. The funnels correct a position error (the slides keep the hand's orientation), so the
orientation is held at the funnel's start by forward kinematics of the sensed joints.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

RotationFn = Callable[[np.ndarray], np.ndarray]
_FD_RAD = 1e-4  # finite-difference step of the angular Jacobian


def rotation_vector_rad(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of a rotation matrix (3, 3) (the log map, angle in [0, pi])."""
    r = np.asarray(rotation, np.float64).reshape(3, 3)
    cos = float(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))
    angle = float(np.arccos(cos))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return 0.5 * axis
    sin = float(np.sin(angle))
    if sin < 1e-6:  # near pi: the axis from the symmetric part
        w = np.sqrt(np.maximum((np.diag(r) + 1.0) / 2.0, 0.0))
        return angle * w
    return angle * axis / (2.0 * sin)


def rotation_from_joints(scene: Any) -> RotationFn | None:
    """The hand's rotation (3, 3) at joints q by the scene's forward kinematics (a Robot's
    `hand_pose_from_joints`, a Scene's `ik.forward`), or None when the scene offers neither."""
    pose = getattr(scene, "hand_pose_from_joints", None)
    if callable(pose):
        return lambda q: np.asarray(pose(q)[1], np.float64)
    ik = getattr(scene, "ik", None)
    forward = getattr(ik, "forward", None)
    if callable(forward):
        return lambda q: np.asarray(forward(np.asarray(q, np.float64))[1], np.float64)
    return None


class OrientationHold:
    """The hand's orientation at the funnel's start and how far joints q turn it from there."""

    def __init__(
        self, rotation: RotationFn, q_start: np.ndarray, jacobian_rad: np.ndarray | None = None
    ) -> None:
        """jacobian_rad: the hand's angular Jacobian (3, n) at q_start (world axes), when the
        kinematic model gives it; else it is measured by finite differences."""
        self._rotation = rotation
        q0 = np.asarray(q_start, np.float64)
        self._start = rotation(q0)
        self._jacobian = None if jacobian_rad is None else np.asarray(jacobian_rad, np.float64)
        self._q0 = q0

    def deviation_rad(self, q: np.ndarray) -> np.ndarray:
        """Rotation vector (3,) rad, world axes, from the start orientation to the one at q."""
        return rotation_vector_rad(self._rotation(np.asarray(q, np.float64)) @ self._start.T)

    def linearised(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(deviation (3,) rad at q, its Jacobian (3, n) rad/rad). The Jacobian is taken once,
        at the start (given, or by finite differences): a funnel moves the arm by a few
        centimetres, over which the hand's angular Jacobian barely changes."""
        if self._jacobian is None:
            q0 = self._q0
            jac = np.empty((3, q0.shape[0]))
            for j in range(q0.shape[0]):
                moved = q0.copy()
                moved[j] += _FD_RAD
                jac[:, j] = self.deviation_rad(moved) / _FD_RAD
            self._jacobian = jac
        return self.deviation_rad(q), self._jacobian
