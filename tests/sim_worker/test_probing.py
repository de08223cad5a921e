"""Probe moves (sim_worker/servo/probing.py) on an arm that settles short of its command by a
steady tracking error, as a position-controlled arm under gravity does, seen by a linear camera."""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from sim_worker.servo import maths
from sim_worker.servo.observer import Frame
from sim_worker.servo.probing import probe_jacobian

# a steady tracking error (rad) as large as the contact world's arm shows under gravity (5.18)
SAG_RAD = np.array([1.38, 0.35, 0.09, 0.82, 0.01, -0.32, 0.0]) * 1e-3
DELTA_RAD = 0.01
KEYPOINTS = 6


class SaggingArmCamera:
    """Reaches its command less SAG_RAD; sees every keypoint at J_TRUE q (no noise)."""

    def __init__(self, jacobian: np.ndarray, commanded: np.ndarray) -> None:
        self.jacobian = jacobian
        self.q = np.asarray(commanded, float) - SAG_RAD
        self.commands: list[np.ndarray] = []

    def move_joints(self, command: np.ndarray) -> np.ndarray:
        self.commands.append(np.array(command, float))
        self.q = np.asarray(command, float) - SAG_RAD
        return self.q.copy()

    def observe(self) -> Frame:
        v = (self.jacobian @ self.q).reshape(KEYPOINTS, maths.GN_ROWS_PER_KEYPOINT)
        index = np.arange(KEYPOINTS)
        return Frame(v, index, np.zeros((1, 1, 3), np.uint8), np.ones(KEYPOINTS))


def column_errors(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Relative error (n,) of each column."""
    return cast(
        np.ndarray, np.linalg.norm(estimate - truth, axis=0) / np.linalg.norm(truth, axis=0)
    )


def probe(arm: SaggingArmCamera, **kwargs: Any) -> Any:
    zero = np.zeros((maths.GN_ROWS_PER_KEYPOINT * KEYPOINTS, 7))
    scene, observer = cast(Any, arm), cast(Any, arm)
    return probe_jacobian(scene, observer, arm.q.copy(), DELTA_RAD, arm.observe(), zero, **kwargs)


def jacobian_truth() -> np.ndarray:
    """px/rad on x, y, depth; rad/rad on the angle (a probe's turn stays far from wrapping)."""
    rows = maths.GN_ROWS_PER_KEYPOINT
    jac = np.random.default_rng(3).normal(0.0, 300.0, (rows * KEYPOINTS, 7))
    jac[2::rows] /= 300.0
    return jac


def test_probes_from_the_base_command_measure_the_jacobian() -> None:
    truth = jacobian_truth()
    commanded = np.linspace(-0.5, 0.5, 7)
    arm = SaggingArmCamera(truth, commanded)
    start = arm.q.copy()
    moves = probe(arm, base_command=commanded)
    np.testing.assert_allclose(moves.jacobian, truth, rtol=1e-9, atol=1e-6)
    for joint, sent in enumerate(arm.commands[:7]):
        np.testing.assert_allclose(sent - commanded, DELTA_RAD * np.eye(7)[joint], atol=1e-15)
    np.testing.assert_allclose(arm.q, start, atol=1e-15)  # back at the base, not sunk
    assert len(moves.observations) == 8 and len(moves.probes) == 7


def test_probes_from_the_sensed_joints_carry_the_tracking_error() -> None:
    truth = jacobian_truth()
    arm = SaggingArmCamera(truth, np.linspace(-0.5, 0.5, 7))
    moves = probe(arm, base_command=arm.q.copy())  # q + delta e_j: each move is short by SAG
    errors = column_errors(moves.jacobian, truth)
    assert errors.max() > 0.1  # 14 % of delta on joint 0
    np.testing.assert_allclose(arm.q, arm.commands[0] - DELTA_RAD * np.eye(7)[0] - SAG_RAD)


def test_an_unknown_command_settles_the_arm_first() -> None:
    truth = jacobian_truth()
    arm = SaggingArmCamera(truth, np.linspace(-0.5, 0.5, 7))
    sensed = arm.q.copy()
    moves = probe(arm, return_to_start=False)
    np.testing.assert_allclose(moves.jacobian, truth, rtol=1e-9, atol=1e-6)
    # one settling move to the sensed joints (it sinks by SAG), then the 7 probes
    assert len(moves.observations) == 8 and len(moves.probes) == 7
    np.testing.assert_allclose(arm.commands[0], sensed)
    np.testing.assert_allclose(moves.base.v.reshape(-1), truth @ (sensed - SAG_RAD))
    np.testing.assert_allclose(moves.command, sensed + DELTA_RAD * np.eye(7)[6])
