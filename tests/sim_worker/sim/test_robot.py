"""The Robot facade: in `ideal` it reads exactly what the Scene does; under `realistic` every
per-trial and per-frame noise source reaches what it senses, reproducibly from the seed."""

from __future__ import annotations

import numpy as np
import pytest

from planner.noise_profile import IDEAL, REALISTIC
from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import plane_depth_m
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import PARK_Q, READY_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors, rotation_from_rotvec

pytestmark = pytest.mark.sim

SEED = 11


def test_each_profile_names_its_world() -> None:
    assert world_for(IDEAL) == "ideal" and world_for(REALISTIC) == "contact"


def test_an_ideal_robot_reads_exactly_what_the_scene_does(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    robot = Robot(sim_scene, IDEAL, draw_trial_errors(IDEAL, SEED))
    np.testing.assert_array_equal(robot.joint_positions(), sim_scene.joint_positions())
    np.testing.assert_array_equal(robot.hand_position_m(), sim_scene.hand_position_m())
    np.testing.assert_array_equal(robot.hand_rotation(), sim_scene.hand_rotation())
    pose, true_pose = robot.camera_pose(), sim_scene.camera_pose()
    np.testing.assert_array_equal(pose.position_m, true_pose.position_m)
    np.testing.assert_array_equal(pose.rotation, true_pose.rotation)
    np.testing.assert_array_equal(robot.table_depth_m(), sim_scene.table_depth_m())
    rgb, depth = robot.render_rgbd()
    true_rgb, true_depth = sim_scene.render_rgbd()
    np.testing.assert_array_equal(rgb, true_rgb)
    np.testing.assert_array_equal(depth, true_depth)
    sim_scene.reset(q_arm=PARK_Q)
    _, park_depth = robot.render_rgbd()
    np.testing.assert_array_equal(
        robot.segment_cloud(park_depth), sim_scene.segment_cloud(park_depth)
    )
    reached = robot.move_joints(READY_Q)
    np.testing.assert_array_equal(reached, sim_scene.joint_positions())
    ik, true_ik = (
        robot.solve_ik(robot.hand_position_m()),
        sim_scene.solve_ik(sim_scene.hand_position_m()),
    )
    np.testing.assert_array_equal(ik.q, true_ik.q)


def test_the_encoders_read_the_true_joints_plus_the_drawn_offsets(sim_scene: Scene) -> None:
    errors = draw_trial_errors(REALISTIC, SEED)
    offsets = np.asarray(errors.joint_encoder_offsets_rad)
    assert np.all(offsets != 0.0)
    robot = Robot(sim_scene, REALISTIC, errors)
    sim_scene.reset(q_arm=READY_Q)
    np.testing.assert_allclose(
        robot.joint_positions() - sim_scene.joint_positions(), offsets, rtol=0, atol=1e-15
    )
    # A command is in the encoders' frame: the true arm goes to it minus the offsets (the ideal
    # world's servos settle within 2e-5 rad).
    command = READY_Q + np.array([0.02, -0.01, 0.0, 0.03, 0.0, 0.01, 0.0])
    reached = robot.move_joints(command)
    np.testing.assert_allclose(sim_scene.joint_positions(), command - offsets, atol=5e-5)
    np.testing.assert_allclose(reached, sim_scene.joint_positions() + offsets, atol=1e-15)
    # The hand the robot believes is the forward kinematics of its encoders, not the true site.
    believed = robot.hand_position_m()
    np.testing.assert_array_equal(believed, robot.hand_position_from_joints_m(reached))
    assert np.linalg.norm(believed - sim_scene.hand_position_m()) > 5e-4
    with pytest.raises(InvalidArgument, match=r"^q: "):
        robot.hand_position_from_joints_m(np.zeros(3))


def test_the_camera_pose_and_table_are_the_believed_ones(sim_scene: Scene) -> None:
    errors = draw_trial_errors(REALISTIC, SEED)
    robot = Robot(sim_scene, REALISTIC, errors)
    true_pose, pose = sim_scene.camera_pose(), robot.camera_pose()
    np.testing.assert_allclose(
        pose.position_m - true_pose.position_m, errors.camera_position_error_m, atol=1e-15
    )
    turn = true_pose.rotation.T @ pose.rotation
    np.testing.assert_allclose(
        turn, rotation_from_rotvec(np.asarray(errors.camera_rotation_error_rad)), atol=1e-12
    )
    expected = plane_depth_m(robot.intrinsics, pose, sim_scene.table_top_z_m)
    np.testing.assert_array_equal(robot.table_depth_m(), expected)
    assert np.max(np.abs(robot.table_depth_m() - sim_scene.table_depth_m())) > 1e-3


def test_frames_are_noisy_reproducible_from_the_seed_and_differ_across_seeds(
    sim_scene: Scene,
) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    true_rgb, true_depth = sim_scene.render_rgbd()

    def frames(seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
        robot = Robot(sim_scene, REALISTIC, draw_trial_errors(REALISTIC, seed))
        return [robot.render_rgbd() for _ in range(2)]

    first, again, other = frames(SEED), frames(SEED), frames(SEED + 1)
    for (rgb, depth), (rgb2, depth2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(rgb, rgb2)
        np.testing.assert_array_equal(depth, depth2)
    assert not np.array_equal(first[0][1], first[1][1])  # fresh noise every frame
    assert not np.array_equal(first[0][1], other[0][1])
    rgb, depth = first[0]
    assert np.mean(rgb != true_rgb) > 0.5
    valid = (depth > 0) & (true_depth > 0)
    assert np.std(depth[valid] - true_depth[valid]) > 1e-3
    assert np.any(depth == 0.0)  # missing depth at the tool's edges


def test_the_cloud_excludes_missing_depth(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    robot = Robot(sim_scene, REALISTIC, draw_trial_errors(REALISTIC, SEED))
    _, depth = robot.render_rgbd()
    holes = depth.copy()
    holes[::2, :] = 0.0  # half the rows missing
    points = robot.segment_cloud(holes)
    assert 0 < len(points) < len(robot.segment_cloud(depth))
    camera = robot.camera_pose().position_m
    assert np.min(np.linalg.norm(points - camera, axis=1)) > 0.1  # none at the camera centre


def test_a_contact_world_robot_senses_its_sagging_arm(contact_scene: Scene) -> None:
    errors = draw_trial_errors(REALISTIC, SEED)
    scene = contact_scene
    scene.reset(q_arm=READY_Q)
    robot = Robot(scene, REALISTIC, errors)
    reached = robot.move_joints(READY_Q)
    offsets = np.asarray(errors.joint_encoder_offsets_rad)
    # Gravity leaves a tracking error (about a milliradian) between command and encoders.
    np.testing.assert_allclose(reached, scene.joint_positions() + offsets, atol=1e-15)
    assert 1e-5 < np.max(np.abs(reached - READY_Q)) < 5e-3
