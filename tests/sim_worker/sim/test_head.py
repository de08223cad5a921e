"""The head's pan/tilt/zoom: the camera moves with it, the robot believes its pose from the head's
encoders plus the trial's camera error and its intrinsics from the zoom encoder, and the default
view renders as the scene file has it."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from planner.noise_profile import PROFILES
from planner.objects import SpecError, demonstration_from_wire, load_demonstration
from planner.objects.spec import demonstration_to_wire
from sim_worker.errors import InvalidArgument
from sim_worker.sim.camera import intrinsics_from_fovy, pose_from_mujoco
from sim_worker.sim.head import HEAD_PIVOT_M, head_rotation, zoomed_fovy_deg
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import believed_camera_pose, draw_trial_errors


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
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
    # and after a zoom: the field of view and the intrinsics are the scene file's again
    fovy = float(scene.model.cam_fovy[scene.camera_id])
    intrinsics = scene.intrinsics
    scene.move_head(0.073, 0.011, 20.0)
    assert scene.head_zoom() == 20.0
    assert not np.array_equal(scene.render_rgbd()[0], rgb0)
    scene.move_head(0.0, 0.0)
    assert scene.head_zoom() == 1.0
    assert float(scene.model.cam_fovy[scene.camera_id]) == fovy
    assert scene.intrinsics == intrinsics
    rgb3, depth3 = scene.render_rgbd()
    assert np.array_equal(rgb3, rgb0) and np.array_equal(depth3, depth0)
    # reset always starts at the default view
    scene.move_head(-0.1, 0.1, 4.0)
    scene.reset()
    assert scene.head_joint_positions() == (0.0, 0.0)
    assert scene.head_zoom() == 1.0
    assert np.array_equal(scene.render_rgbd()[0], rgb0)


def test_the_zoom_narrows_the_field_of_view_about_the_optical_axis(scene: Scene) -> None:
    scene.reset()
    rest = scene.intrinsics
    rest_pose = scene.true_camera_pose_for_sensor()
    _, wide = scene.render_rgbd()
    scene.move_head(0.0, 0.0, 5.0)
    zoomed = scene.intrinsics
    assert zoomed.fx == pytest.approx(5.0 * rest.fx, rel=1e-12)
    assert (zoomed.cx, zoomed.cy) == (rest.cx, rest.cy)
    # a zoom turns nothing: the pose is the default view's
    pose = scene.true_camera_pose_for_sensor()
    assert np.array_equal(pose.position_m, rest_pose.position_m)
    assert np.allclose(pose.rotation, rest_pose.rotation, atol=1e-12)
    # the rendered depth is the wide view's centre, 5x magnified: pixel (u, v) of the zoomed
    # frame sees along the ray of (cx + (u - cx) / 5, cy + (v - cy) / 5) in the wide one
    _, narrow = scene.render_rgbd()
    v, u = np.mgrid[0 : scene.height_px : 8, 0 : scene.width_px : 8]
    wu = np.rint(rest.cx + (u - rest.cx) / 5.0).astype(int)
    wv = np.rint(rest.cy + (v - rest.cy) / 5.0).astype(int)
    ratio = narrow[v, u] / wide[wv, wu]
    assert np.median(np.abs(ratio - 1.0)) < 0.01
    assert zoomed_fovy_deg(30.0, 1.0) == 30.0
    assert zoomed_fovy_deg(30.0, 20.0) == pytest.approx(1.5351, abs=1e-4)
    scene.reset()


def test_zoom_outside_its_range_is_refused_naming_zoom(scene: Scene) -> None:
    for bad in (0.5, 21.0, float("inf"), True, "2"):
        with pytest.raises(InvalidArgument, match="zoom"):
            scene.move_head(0.0, 0.0, bad)  # type: ignore[arg-type]
    assert scene.head_zoom() == 1.0


def test_the_robot_knows_its_intrinsics_from_the_zoom_encoder(scene: Scene) -> None:
    profile = PROFILES["realistic"]
    scene.reset()
    robot = Robot(scene, profile, draw_trial_errors(profile, 3, 7))
    assert robot.intrinsics == scene.intrinsics
    wide_depth = robot.table_depth_m().copy()
    robot.move_head(0.0, 0.0, 4.0)
    assert robot.head_zoom() == 4.0
    assert robot.intrinsics == intrinsics_from_fovy(
        zoomed_fovy_deg(scene.camera_rest_fovy_deg(), 4.0), scene.width_px, scene.height_px
    )
    assert robot.intrinsics == scene.intrinsics
    # the believed table plane is re-derived through the zoomed lens: the centre pixel's depth
    # is the same ray, the corners are nearer the centre's
    narrow = robot.table_depth_m()
    v, u = scene.height_px // 2, scene.width_px // 2
    assert narrow[v, u] == pytest.approx(wide_depth[v, u], rel=5e-3)
    assert abs(narrow[0, 0] - narrow[v, u]) < abs(wide_depth[0, 0] - wide_depth[v, u])
    robot.move_head(0.0, 0.0)
    assert robot.intrinsics == scene.intrinsics
    assert np.array_equal(robot.table_depth_m(), wide_depth)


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


def test_every_library_demonstration_has_its_head_views_a_zoom_and_a_way_back() -> None:
    from planner.objects import demonstrated_model, library_names, load_object, slide_actions

    labels: dict[str, dict[str, str]] = {}
    for name in library_names():
        spec = load_demonstration(name)
        assert len(spec.views) >= 4, name
        model = demonstrated_model(name, spec, {a: (0.0, 0.0, 0.0) for a in slide_actions(spec)})
        first = spec.aspects[0].name
        for v in spec.views:
            assert any(e.source == first and e.target == v.name for e in model.edges)
            assert any(e.source == v.name and e.target == first for e in model.edges)
        labels[name] = {v.name: model.aspect(v.name).appearance for v in spec.views}
        # the zoom is the last view, so the chain's observations draw the noise they always did
        assert spec.views[-1].head.zoom > 1.0, name
        zoom = model.action(spec.views[-1].action)
        assert zoom.parameters["zoom"] == spec.views[-1].head.zoom
        assert all("zoom" not in model.action(v.action).parameters for v in spec.views[:-1])
        if load_object(name).rests_on == "stand":
            assert labels[name][spec.views[-1].name] == f"{name}-zoomed"
    # views that do not tell look-alikes apart share their labels (measured:
    # docs/decisions/0031-honest-labels-and-the-zoom.md)
    for a, b in (("screwdriver", "awl"), ("screwdriver", "chisel"), ("tin-red", "tin-blue")):
        shared = {v for v in labels[a] if labels[a][v] == labels[b].get(v)}
        assert {"tool-from-left", "tool-from-right", "tool-from-above"} <= shared, (a, b)
        if a == "screwdriver":
            assert "tool-zoomed" not in shared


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


def test_a_zoom_is_a_view_and_its_range_is_checked_by_field() -> None:
    body = demonstration_to_wire(load_demonstration("screwdriver"))
    body["views"][0]["head"] = {"pan_rad": 0.0, "tilt_rad": 0.0, "zoom": 4.0}
    assert demonstration_from_wire(body).views[0].head.zoom == 4.0  # a zoom alone is a view
    body["views"][0]["head"] = {"pan_rad": 0.0, "tilt_rad": 0.0, "zoom": 1.0}
    with pytest.raises(SpecError, match="default viewpoint"):
        demonstration_from_wire(body)
    for bad in (0.5, 25.0, "2", True, float("nan")):
        body["views"][0]["head"] = {"pan_rad": 0.1, "tilt_rad": 0.0, "zoom": bad}
        with pytest.raises(SpecError, match=r"views\.0\.head\.zoom"):
            demonstration_from_wire(body)
    body = demonstration_to_wire(load_demonstration("screwdriver"))
    body["aspects"][1]["head"] = {"zoom": 2.0}
    with pytest.raises(SpecError, match="head actions do not exist yet"):
        demonstration_from_wire(body)
