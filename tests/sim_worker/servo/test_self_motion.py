"""The hand's analytic Jacobian (ArmIk.jacobian, mj_jacSite) against finite differences of the
forward kinematics, and the servo holds' choice of it.

The self-motion hold (sim_worker/servo/self_motion.py) in the Gauss-Newton step, pure maths: a
planar 4-link chain whose hand has a position and an orientation about z (3 task dimensions, one
self-motion).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from sim_worker.errors import InvalidArgument
from sim_worker.servo import maths
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.orientation import OrientationHold
from sim_worker.servo.probe_gn import gn_prior, orientation_hold, self_motion_hold
from sim_worker.servo.self_motion import (
    SelfMotionHold,
    hand_jacobian,
    jacobian_from_joints,
    null_space_projector,
)
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import READY_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors

pytestmark = pytest.mark.sim

# Forward differences of 1e-4 rad are off by about h/2 times the second derivative, far below
# this; a wrong row, sign or axis convention is off by orders of magnitude more
# (docs/decisions/0021-self-motion-hold.md).
FD_TOLERANCE = 1e-4


def configurations(scene: Scene, n: int = 20) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    lo, hi = scene.ik.lower, scene.ik.upper
    return [np.clip(READY_Q + rng.uniform(-0.4, 0.4, 7), lo, hi) for _ in range(n)]


def test_the_analytic_jacobian_matches_finite_differences(sim_scene: Scene) -> None:
    ik = sim_scene.ik
    for q in configurations(sim_scene):
        analytic = ik.jacobian(q)
        numeric = hand_jacobian(ik.forward, q)
        assert analytic.shape == (6, 7)
        np.testing.assert_allclose(analytic, numeric, atol=FD_TOLERANCE)
        # the self-motion hold's projector, from either
        np.testing.assert_allclose(
            null_space_projector(analytic), null_space_projector(numeric), atol=FD_TOLERANCE
        )


def test_the_holds_use_the_analytic_jacobian_of_a_scene_and_a_robot(sim_scene: Scene) -> None:
    robot = Robot(sim_scene, REALISTIC, draw_trial_errors(REALISTIC, 4))
    q = configurations(sim_scene, 1)[0]
    for scene in (sim_scene, robot):
        jacobian = jacobian_from_joints(scene)
        assert jacobian is not None
        # the analytic one exactly (finite differences would differ by ~1e-5)
        np.testing.assert_array_equal(jacobian(q), sim_scene.ik.jacobian(q))
        hold = orientation_hold(scene, q)
        assert hold is not None
        deviation, angular = hold.linearised(q)
        np.testing.assert_allclose(deviation, 0.0, atol=1e-12)
        np.testing.assert_array_equal(angular, sim_scene.ik.jacobian(q)[3:])
        swivel = self_motion_hold(scene, q)
        assert swivel is not None
        np.testing.assert_allclose(swivel.linearised(q)[1], 0.0, atol=1e-12)
    with pytest.raises(InvalidArgument, match="q"):
        robot.hand_jacobian_from_joints(np.zeros(3))


def test_a_scene_with_forward_kinematics_only_gets_finite_differences(sim_scene: Scene) -> None:
    class PoseOnly:
        def hand_pose_from_joints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return sim_scene.ik.forward(q)

    q = configurations(sim_scene, 1)[0]
    jacobian = jacobian_from_joints(PoseOnly())
    assert jacobian is not None
    np.testing.assert_array_equal(jacobian(q), hand_jacobian(sim_scene.ik.forward, q))
    assert jacobian_from_joints(object()) is None


LINKS_M = np.array([0.30, 0.25, 0.20, 0.10])
PX_PER_M = 1000.0  # image pixels per metre of hand motion (x, y channels)
Q0 = np.array([0.3, 0.6, -0.5, 0.4])
WEIGHTS = np.array([1.0, 1.0, 0.0, 1.0])  # x, y, angle, depth: as FunnelConfig's default
CONFIG = FunnelConfig()


def pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    angles = np.cumsum(q)
    position = np.array([np.sum(LINKS_M * np.cos(angles)), np.sum(LINKS_M * np.sin(angles)), 0.0])
    c, s = np.cos(angles[-1]), np.sin(angles[-1])
    return position, np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def analytic_jacobian(q: np.ndarray) -> np.ndarray:
    angles = np.cumsum(q)
    jac = np.zeros((6, q.size))
    for j in range(q.size):
        jac[0, j] = -np.sum(LINKS_M[j:] * np.sin(angles[j:]))
        jac[1, j] = np.sum(LINKS_M[j:] * np.cos(angles[j:]))
        jac[5, j] = 1.0
    return jac


def image_rows(q: np.ndarray, spurious_px_per_rad: float) -> np.ndarray:
    """J_v (4, n) of one hand keypoint at the hand: x, y follow the hand; the depth row holds a
    probe's error along the self-motion (the true depth does not change in the plane)."""
    rows = np.zeros((4, q.size))
    rows[:2] = PX_PER_M * analytic_jacobian(q)[:2]
    null = np.linalg.svd(analytic_jacobian(q))[2][-1]
    rows[3] = spurious_px_per_rad * null
    return rows


def servo(
    target_m: np.ndarray, depth_bias_px: float, spurious: float, hold: bool, iterations: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Gauss-Newton steps of probe-gn's form on one keypoint, J_v measured once at the start;
    returns the final joints and every step."""
    rows = image_rows(Q0, spurious)
    turn = OrientationHold(lambda q: pose(q)[1], Q0)  # as probe-gn holds it
    swivel = SelfMotionHold(analytic_jacobian, Q0) if hold else None
    q, steps = Q0.copy(), []
    for _ in range(iterations):
        xy = PX_PER_M * (pose(q)[0][:2] - target_m[:2])
        residual = np.array([[xy[0], xy[1], 0.0, depth_bias_px]])
        deviation, jac_rot = turn.linearised(q)
        held = None if swivel is None else swivel.linearised(q)
        prior = gn_prior(1, CONFIG, (jac_rot, deviation), held)
        step = maths.gn_step(
            residual, rows, WEIGHTS, 1.0, CONFIG.gn_damping, CONFIG.max_step_rad, prior=prior
        ).delta_tau_rad
        steps.append(step)
        q = q + step
    return q, steps


def self_motion_rad(q: np.ndarray) -> float:
    return float(np.linalg.norm(SelfMotionHold(analytic_jacobian, Q0).linearised(q)[1]))


def test_the_hand_jacobian_and_its_null_space() -> None:
    jac = hand_jacobian(pose, Q0)
    np.testing.assert_allclose(jac, analytic_jacobian(Q0), atol=1e-3)
    projector = null_space_projector(jac)
    np.testing.assert_allclose(np.trace(projector), 1.0, atol=1e-6)  # one self-motion
    np.testing.assert_allclose(jac @ projector, 0.0, atol=1e-8)
    swivel = SelfMotionHold(analytic_jacobian, Q0)
    _, start = swivel.linearised(Q0)
    np.testing.assert_allclose(start, 0.0, atol=1e-12)
    # a hand motion (the least-norm joint motion for it) is no self-motion
    task = np.linalg.pinv(jac) @ np.array([0.004, -0.003, 0.0, 0.0, 0.0, 0.01])
    assert np.linalg.norm(swivel.linearised(Q0 + task)[1]) < 1e-3 * np.linalg.norm(task)


def test_a_biased_residual_drives_the_self_motion_without_the_hold_and_not_with_it() -> None:
    """The hand is at the target, but a depth bias the arm cannot remove and a probe's small
    error along the self-motion make every step swivel the elbow: it adds up without the hold."""
    at_pose = pose(Q0)[0]
    free, _ = servo(at_pose, depth_bias_px=2.0, spurious=30.0, hold=False, iterations=60)
    held, _ = servo(at_pose, depth_bias_px=2.0, spurious=30.0, hold=True, iterations=60)
    assert self_motion_rad(free) > np.radians(10.0)  # and growing with every step
    assert self_motion_rad(held) < np.radians(0.5)
    for q in (free, held):  # either way the hand itself stays put
        assert np.linalg.norm(pose(q)[0] - at_pose) < 1e-3
    no_hold = dataclasses.replace(CONFIG, gn_self_motion_px_per_rad=0.0)
    assert (
        gn_prior(1, no_hold, None, SelfMotionHold(analytic_jacobian, Q0).linearised(free)) is None
    )


def test_the_hold_does_not_resist_a_motion_of_the_hand() -> None:
    """A 1.5 cm hand error, no bias: with the hold the hand gets there as without it, and the
    first step moves it as far."""
    start = pose(Q0)[0]
    target = start + np.array([0.012, -0.009, 0.0])
    free_q, free_steps = servo(target, 0.0, 0.0, hold=False, iterations=40)
    held_q, held_steps = servo(target, 0.0, 0.0, hold=True, iterations=40)
    moved = [float(np.linalg.norm(pose(Q0 + s[0])[0] - start)) for s in (free_steps, held_steps)]
    assert moved[1] >= 0.95 * moved[0]
    for q in (free_q, held_q):
        assert np.linalg.norm(pose(q)[0] - target) < 1e-4
    assert self_motion_rad(free_q) > np.radians(1.0)  # the damped step swivels when it may
    assert self_motion_rad(held_q) < np.radians(0.01)
