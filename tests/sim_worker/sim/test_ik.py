"""Damped least-squares IK: reaches poses within 1 mm, respects limits, leaves the scene alone."""

from __future__ import annotations

import numpy as np
import pytest

from sim_worker.sim.ik import ArmIk, rotation_error_rad
from sim_worker.sim.scene import ARM_JOINT_NAMES, GRASP_ROTATION, READY_Q, Scene

pytestmark = pytest.mark.sim


def test_rotation_error_is_the_rotation_vector_between_two_frames() -> None:
    angle = 0.3
    c, s = np.cos(angle), np.sin(angle)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(rotation_error_rad(np.eye(3), rz), [0.0, 0.0, angle], atol=1e-12)


def test_ik_reaches_poses_near_the_workspace_within_a_millimetre(sim_scene: Scene) -> None:
    ik = ArmIk(sim_scene.model, "grasp", ARM_JOINT_NAMES)
    lo, hi = ik.lower, ik.upper
    rng = np.random.default_rng(4)
    # Reachable targets by construction: the forward kinematics of random joint vectors near
    # the ready pose (within 0.3 rad per joint), solved from READY_Q with the orientation.
    for _ in range(40):
        q_true = np.clip(READY_Q + rng.uniform(-0.3, 0.3, 7), lo, hi)
        pos, rot = ik.forward(q_true)
        result = ik.solve(pos, rot, READY_Q)
        assert result.converged
        assert result.position_error_m < 1e-3
        assert result.rotation_error_rad < 1e-2
        assert np.all(result.q >= lo) and np.all(result.q <= hi)
        reached, _ = ik.forward(result.q)
        assert np.linalg.norm(reached - pos) < 1e-3


def test_position_only_ik_from_the_park_pose(sim_scene: Scene) -> None:
    ik = ArmIk(sim_scene.model, "grasp", ARM_JOINT_NAMES)
    target = np.array([0.55, -0.1, 0.9])
    result = ik.solve(target, None, np.zeros(7))
    assert result.converged and result.position_error_m < 1e-3


def test_an_unreachable_target_reports_failure_within_limits(sim_scene: Scene) -> None:
    ik = ArmIk(sim_scene.model, "grasp", ARM_JOINT_NAMES)
    result = ik.solve(np.array([2.0, 0.0, 0.9]), None, READY_Q, max_iterations=50)
    assert not result.converged and result.position_error_m > 0.5
    assert np.all(result.q >= ik.lower) and np.all(result.q <= ik.upper)


def test_solving_does_not_disturb_the_scene(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    before = sim_scene.data.qpos.copy()
    hand = sim_scene.hand_position_m()
    sim_scene.solve_ik(hand + np.array([0.0, 0.05, 0.0]), GRASP_ROTATION)
    np.testing.assert_array_equal(sim_scene.data.qpos, before)
    np.testing.assert_array_equal(sim_scene.hand_position_m(), hand)


def test_slide_sized_solves_from_the_ready_pose_reach_within_a_millimetre(
    sim_scene: Scene,
) -> None:
    # How long these take is benchmarks/scene.py's ik_ms, not a test's.
    sim_scene.reset(q_arm=READY_Q)
    hand, rot = sim_scene.hand_position_m(), sim_scene.hand_rotation()
    rng = np.random.default_rng(0)
    for offset in rng.uniform(-0.02, 0.02, size=(30, 3)):
        result = sim_scene.ik.solve(hand + offset, rot, READY_Q)
        assert result.converged
        assert result.position_error_m < 1e-3
