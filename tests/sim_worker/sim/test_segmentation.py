"""Table segmentation: the plane fit recovers known planes among outliers, and the robot's
cloud, segmented above the plane fitted to its own depth, no longer leaks table pixels when it
believes a tilted camera pose."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.noise_profile import REALISTIC
from sim_worker.errors import SceneError
from sim_worker.sim.camera import CameraPose, Intrinsics, backproject, plane_depth_m, to_world
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.segmentation import (
    Plane,
    fit_plane,
    fit_table_plane,
    segment_cloud,
)
from sim_worker.sim.sensor import draw_trial_errors


def _plane_points(
    normal: np.ndarray, offset_m: float, n: int, rng: np.random.Generator, half_m: float = 0.5
) -> np.ndarray:
    """n points on normal · p = offset_m, up to half_m from its point nearest the origin."""
    normal = normal / np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a, b = rng.uniform(-half_m, half_m, (2, n))
    return offset_m * normal + a[:, None] * u + b[:, None] * v


@pytest.mark.parametrize(
    ("normal", "offset_m"),
    [
        (np.array([0.0, 0.0, -1.0]), -1.2),
        (np.array([0.0, -0.8, -0.6]), -0.9),
        (np.array([0.3, -0.5, -0.81]), -1.5),
    ],
)
def test_the_fit_recovers_a_known_plane_among_outliers_and_noise(
    normal: np.ndarray, offset_m: float
) -> None:
    rng = np.random.default_rng(3)
    unit = normal / np.linalg.norm(normal)
    on_plane = _plane_points(unit, offset_m, 6000, rng)
    on_plane += rng.normal(0.0, 0.002, on_plane.shape)  # 2 mm noise
    # A third as many outliers: a box 2 to 10 cm above the plane (towards the camera).
    box = _plane_points(unit, offset_m, 2000, rng, half_m=0.1)
    box += unit * rng.uniform(0.02, 0.1, (2000, 1))
    plane = fit_plane(np.concatenate([on_plane, box]))
    assert np.degrees(np.arccos(min(1.0, abs(float(plane.normal @ unit))))) < 0.2
    # Oriented to face the camera (the origin): the same sign convention as the truth here.
    assert plane.offset_m < 0.0 and plane.normal @ unit > 0.0
    assert abs(plane.offset_m - offset_m) < 5e-4
    assert np.all(plane.height_m(box) > 0.015)
    # Deterministic: the same points fit the same plane.
    again = fit_plane(np.concatenate([on_plane, box]))
    np.testing.assert_array_equal(again.normal, plane.normal)
    assert again.offset_m == plane.offset_m


def test_a_plane_depth_agrees_with_the_horizontal_plane_seen_from_a_pose() -> None:
    intrinsics = Intrinsics(fx=200.0, fy=200.0, cx=31.5, cy=23.5, width=64, height=48)
    # Looking down at 60 degrees from 1.5 m above the plane z = 0.7.
    c, s = np.cos(np.radians(60.0)), np.sin(np.radians(60.0))
    rotation = np.column_stack([[1.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])
    pose = CameraPose(position_m=np.array([0.0, -0.5, 2.2]), rotation=rotation)
    world_normal = np.array([0.0, 0.0, 1.0])
    normal = rotation.T @ world_normal  # optical-frame normal, towards the camera
    offset = float(normal @ (rotation.T @ (np.array([0.0, 0.0, 0.7]) - pose.position_m)))
    plane = Plane(normal=normal, offset_m=offset)
    np.testing.assert_allclose(
        plane.depth_m(intrinsics), plane_depth_m(intrinsics, pose, 0.7), rtol=1e-6
    )


def test_too_few_points_is_a_clear_error() -> None:
    with pytest.raises(SceneError, match="cannot fit a plane to 2 points"):
        fit_plane(np.zeros((2, 3)))


@pytest.mark.sim
def test_a_frame_without_the_table_in_view_is_a_clear_error(sim_scene: Scene) -> None:
    robot = Robot(sim_scene, REALISTIC, draw_trial_errors(REALISTIC, 0))
    far = np.full((sim_scene.height_px, sim_scene.width_px), 50.0, np.float32)
    with pytest.raises(SceneError, match="the table is not in the camera's view"):
        fit_table_plane(
            far,
            robot.intrinsics,
            robot.camera_pose(),
            sim_scene.table_top_z_m,
            sim_scene.table_xy_bounds_m,
        )


# Four times the realistic camera rotation σ: a tilt of about a centimetre over the table.
TILTED = dataclasses.replace(
    REALISTIC, camera_rotation_sigma_rad=4.0 * REALISTIC.camera_rotation_sigma_rad
)
TILTED_SEED = 2


@pytest.mark.sim
def test_a_tilted_believed_pose_no_longer_leaks_the_table_into_the_cloud(sim_scene: Scene) -> None:
    errors = draw_trial_errors(TILTED, TILTED_SEED)
    assert np.linalg.norm(errors.camera_rotation_error_rad) > 0.01  # a large drawn tilt
    sim_scene.reset(q_arm=PARK_Q)
    _, clean_depth = sim_scene.render_rgbd()
    clean = sim_scene.segment_cloud(clean_depth)
    robot = Robot(sim_scene, TILTED, errors)
    _, depth = robot.render_rgbd()
    pose = robot.camera_pose()
    # Against the plane placed from the believed pose, table pixels count as "above the table".
    believed_plane = segment_cloud(
        depth, robot.intrinsics, pose, robot.table_depth_m(), sim_scene.table_xy_bounds_m
    )
    assert len(believed_plane) > 1.5 * len(clean)
    cloud = robot.segment_cloud(depth)
    # Missing depth at the tool's edges removes some of its pixels; no table pixel comes in.
    assert 0.8 * len(clean) < len(cloud) < 1.02 * len(clean)
    # The centre the robot segments is the clean cloud's, as its believed pose places it (the
    # pose's own error moves every point alike, and no segmentation can undo that).
    keep = (clean_depth > 0) & (clean_depth < sim_scene.table_depth_m() - 0.008)
    optical = backproject(clean_depth, robot.intrinsics)[keep]
    true_pose = sim_scene.camera_pose()
    lo, hi = sim_scene.table_xy_bounds_m
    on_table = np.all((to_world(optical, true_pose)[:, :2] >= lo), axis=1) & np.all(
        to_world(optical, true_pose)[:, :2] <= hi, axis=1
    )
    expected = to_world(optical[on_table], pose).mean(axis=0)
    assert np.linalg.norm(cloud.mean(axis=0) - expected) < 3e-3
