"""The Fetch's servo body: the funnel's SceneLike from the robot's senses only (real MuJoCo)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from planner.objects import load_object
from sim_worker.actions.grasp import pregrasp
from sim_worker.sim.fetch_scene import FetchScene
from sim_worker.sim.fetch_servo import ARRIVE_TOLERANCE_RAD, FetchServoBody
from sim_worker.sim.fetch_world import load_fetch
from sim_worker.sim.sensor import draw_trial_errors

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def body() -> FetchServoBody:
    scene = FetchScene(load_object("screwdriver"), load_fetch(), REALISTIC)
    scene.reset(draw_trial_errors(REALISTIC, 4, 7))
    outcome, _ = pregrasp(scene, scene.obj)
    assert outcome.ok
    return FetchServoBody(scene)


def test_joints_are_the_encoders_not_the_true_angles(body: FetchServoBody) -> None:
    scene = body.scene
    true_q = scene.data.qpos[scene.qpos_index]
    offsets = np.asarray(scene.errors.joint_encoder_offsets_rad[:7])  # type: ignore[union-attr]
    assert np.max(np.abs(offsets)) > 1e-4  # realistic: the encoders are off
    np.testing.assert_allclose(body.joint_positions(), true_q + offsets, atol=1e-12)


def test_a_move_brings_the_encoders_to_the_command(body: FetchServoBody) -> None:
    q0 = body.joint_positions()
    step = np.array([0.0, 0.01, 0.0, -0.01, 0.005, 0.01, 0.0])
    reached = body.move_joints(q0 + step)
    # the forearm roll rings lightly damped about its command: millirad, not the step's 10
    assert np.max(np.abs(reached - (q0 + step))) < 3e-3
    np.testing.assert_allclose(reached, body.joint_positions())
    back = body.move_joints(q0)
    assert np.max(np.abs(back - q0)) < 3e-3


def test_kinematics_are_of_the_believed_joints(body: FetchServoBody) -> None:
    q = body.joint_positions()
    believed, rotation = body.scene.believed_hand()
    np.testing.assert_allclose(body.hand_position_from_joints_m(q), believed)
    np.testing.assert_allclose(body.hand_pose_from_joints(q)[1], rotation)
    # the trial's encoder offsets put the believed hand millimetres off the true one
    off_m = float(np.linalg.norm(believed - body.scene.truth_hand_pos_m()))
    assert 1e-4 < off_m < 0.02
    # the analytic Jacobian's position rows match finite differences of forward kinematics
    jac = body.hand_jacobian_from_joints(q)
    assert jac.shape == (6, 7)
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = 1e-6
        fd = (body.hand_position_from_joints_m(q + dq) - body.hand_position_from_joints_m(q)) / 1e-6
        np.testing.assert_allclose(jac[:3, j], fd, atol=1e-4)


def test_ik_moves_the_believed_hand_where_asked(body: FetchServoBody) -> None:
    hand, rotation = body.hand_position_m(), body.hand_rotation()
    goal = hand + np.array([0.01, -0.01, 0.0])
    solved = body.solve_ik(goal, rotation, None)
    assert solved.converged
    np.testing.assert_allclose(body.hand_position_from_joints_m(solved.q), goal, atol=1e-4)


def test_frames_are_the_noisy_head_camera_and_its_believed_table(body: FetchServoBody) -> None:
    rgb, depth = body.render_rgbd()
    again, _ = body.render_rgbd()
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320)
    assert np.any(rgb != again)  # per-frame sensor noise
    table = body.table_depth_m()
    assert table.shape == (240, 320)
    seen = np.isfinite(table) & np.isfinite(depth) & (depth > 0)
    # the table plane is nearer than the floor and farther than the hand in view
    assert np.median(table[seen]) > 0.5
    assert body.intrinsics is body.scene.intrinsics


def test_a_joint_that_sags_under_the_turned_hand_is_commanded_on() -> None:
    # the hex driver's pregrasp turns the hand 30°: its forearm roll ends ~20 mrad short of a
    # plain move_arm command under the hand's weight, more than the funnel's command lead
    scene = FetchScene(load_object("hex-driver"), load_fetch(), REALISTIC)
    try:
        scene.reset(draw_trial_errors(REALISTIC, 4, 7))
        assert pregrasp(scene, scene.obj)[0].ok
        q0 = scene.encoders_rad()
        scene.move_arm(q0)
        assert np.max(np.abs(scene.encoders_rad() - q0)) > 0.01  # the sag, plain
        body = FetchServoBody(scene)
        step = np.array([0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0])
        reached = body.move_joints(q0 + step)
        assert np.max(np.abs(reached - (q0 + step))) <= ARRIVE_TOLERANCE_RAD
        reached = body.move_joints(q0)  # the sag carried: the next step arrives too
        assert np.max(np.abs(reached - q0)) <= ARRIVE_TOLERANCE_RAD
    finally:
        scene.close()
