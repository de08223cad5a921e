"""The head's pan/tilt: the camera moves with it, the robot believes its pose from the head's
encoders plus the trial's camera error, and the default view renders as the scene file has it."""

from __future__ import annotations

import numpy as np
import pytest

from planner.noise_profile import PROFILES
from planner.objects import SpecError, demonstration_from_wire, load_demonstration
from planner.objects.spec import demonstration_to_wire
from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import pose_from_mujoco
from sim_worker.sim.head import HEAD_PIVOT_M, head_rotation
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import believed_camera_pose, draw_trial_errors


@pytest.fixture(scope="module")
def scene() -> Scene:
    with Scene(160, 120) as s:
        yield s


def test_the_camera_turns_about_the_neck_and_comes_back_exactly(scene: Scene) -> None:
    scene.reset()
    rgb0, depth0 = scene.render_rgbd()
    rest = scene.true_camera_pose_for_sensor()
    scene.move_head(0.15, 0.0)
    turned = scene.true_camera_pose_for_sensor()
    # Pan about the vertical through the pivot: the distance to the pivot and the height stay,
    # the optical axis turns by the pan angle about z.
    assert np.linalg.norm(turned.position_m - HEAD_PIVOT_M) == pytest.approx(
        np.linalg.norm(rest.position_m - HEAD_PIVOT_M)
    )
    assert turned.position_m[2] == pytest.approx(rest.position_m[2])
    z0, z1 = rest.rotation[:, 2], turned.rotation[:, 2]
    yaw = np.arctan2(z1[1], z1[0]) - np.arctan2(z0[1], z0[0])
    assert yaw == pytest.approx(0.15, abs=1e-9)
    rgb1, _ = scene.render_rgbd()
    assert np.mean(np.any(rgb1 != rgb0, axis=-1)) > 0.05
    scene.move_head(0.0, 0.12)
    down = scene.true_camera_pose_for_sensor()
    assert np.allclose(down.rotation, head_rotation(0.0, 0.12) @ rest.rotation, atol=1e-12)
    assert down.rotation[2, 2] < z0[2]  # the optical axis points further down
    scene.move_head(0.0, 0.0)
    rgb2, depth2 = scene.render_rgbd()
    assert np.array_equal(rgb2, rgb0) and np.array_equal(depth2, depth0)
    # reset always starts at the default view
    scene.move_head(-0.1, 0.1)
    scene.reset()
    assert scene.head_joint_positions() == (0.0, 0.0)
    assert np.array_equal(scene.render_rgbd()[0], rgb0)


def test_the_default_view_is_the_scene_files_camera(scene: Scene) -> None:
    scene.reset()
    m = scene.model
    cam = scene.camera_id
    # the camera sits in the scene file's place: (0.2, 0, 1.35) on the torso at the origin
    assert np.allclose(m.cam_pos[cam], [0.2, 0.0, 1.35])
    pose = scene.true_camera_pose_for_sensor()
    assert np.array_equal(pose.position_m, scene.data.cam_xpos[cam])


def test_head_angles_outside_the_joint_ranges_are_refused(scene: Scene) -> None:
    with pytest.raises(InvalidArgument, match="pan_rad"):
        scene.move_head(1.0, 0.0)
    with pytest.raises(InvalidArgument, match="tilt_rad"):
        scene.move_head(0.0, float("nan"))


def test_the_believed_camera_pose_follows_the_encoders_with_the_trial_error(scene: Scene) -> None:
    profile = PROFILES["realistic"]
    errors = draw_trial_errors(profile, 3, 7)
    assert np.any(np.asarray(errors.camera_position_error_m) != 0.0)
    scene.reset()
    robot = Robot(scene, profile, errors)
    for pan, tilt in ((0.0, 0.0), (0.15, 0.0), (-0.15, 0.0), (0.0, 0.12)):
        assert robot.move_head(pan, tilt) == (pan, tilt)
        assert robot.head_joint_positions() == (pan, tilt)
        true = scene.true_camera_pose_for_sensor()
        expected = believed_camera_pose(true, errors)
        believed = robot.camera_pose()
        assert np.allclose(believed.position_m, expected.position_m, atol=1e-12)
        assert np.allclose(believed.rotation, expected.rotation, atol=1e-12)
        # and the believed table plane is re-derived from the new pose
        depth = robot.table_depth_m()
        assert depth.shape == (scene.height_px, scene.width_px)
    tilted = robot.table_depth_m().copy()
    robot.move_head(0.0, 0.0)
    assert not np.allclose(robot.table_depth_m(), tilted)
    ideal = Robot(scene)
    rest = pose_from_mujoco(
        scene.data.cam_xpos[scene.camera_id], scene.data.cam_xmat[scene.camera_id]
    )
    assert np.array_equal(ideal.camera_pose().position_m, rest.position_m)
    assert np.array_equal(ideal.camera_pose().rotation, rest.rotation)


def test_every_library_demonstration_has_three_head_views_and_a_way_back() -> None:
    from planner.objects import demonstrated_model, library_names, slide_actions

    for name in library_names():
        spec = load_demonstration(name)
        assert len(spec.views) >= 3, name
        model = demonstrated_model(name, spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
        first = spec.aspects[0].name
        for v in spec.views:
            assert any(e.source == first and e.target == v.name for e in model.edges)
            assert any(e.source == v.name and e.target == first for e in model.edges)
            # the tins share their views' labels: no head pose tells them apart
            assert model.aspect(v.name).appearance.startswith(name.split("-")[0])


def test_a_view_at_the_default_head_pose_or_a_duplicate_action_is_a_spec_error() -> None:
    body = demonstration_to_wire(load_demonstration("screwdriver"))
    body["views"][0]["head"] = {"pan_rad": 0.0, "tilt_rad": 0.0}
    with pytest.raises(SpecError, match="default viewpoint"):
        demonstration_from_wire(body)
    body = demonstration_to_wire(load_demonstration("screwdriver"))
    body["views"][1]["action"] = "slide-to-beside"
    with pytest.raises(SpecError, match="views"):
        demonstration_from_wire(body)
    body = demonstration_to_wire(load_demonstration("screwdriver"))
    body["views"][0]["head"]["pan_rad"] = 0.9
    with pytest.raises(SpecError, match=r"views\.0\.head\.pan_rad"):
        demonstration_from_wire(body)
