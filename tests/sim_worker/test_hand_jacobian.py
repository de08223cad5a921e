"""The hand's analytic Jacobian (ArmIk.jacobian, mj_jacSite) against finite differences of the
forward kinematics, and the servo holds' choice of it."""

from __future__ import annotations

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from sim_worker.errors import InvalidArgument
from sim_worker.servo.probe_gn import orientation_hold, self_motion_hold
from sim_worker.servo.self_motion import hand_jacobian, jacobian_from_joints, null_space_projector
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
