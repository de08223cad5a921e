"""The tool-stand scene: loading, RGB-D rendering, camera geometry, joints, segmentation.

The contact world's move planner: a target near the tool is reached through the tool, never by
a route that sweeps the arm through the table. A reset contact scene moves as a fresh one (the
session's shared `contact_scene` relies on it).

Ground truth for evaluation only, enforced: a guarded Scene refuses its ground-truth
accessors outside `scene.evaluation()`, and whole trials (both structures, both noise profiles)
run to the end with the guard on, which execute_plan sets for every trial.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import planner
from planner import ServoMode, Structure
from planner.noise_profile import PROFILES
from sim_worker.errors import InvalidArgument, SceneError
from sim_worker.sim.camera import backproject, intrinsics_from_fovy, project, to_world
from sim_worker.sim.robot import world_for
from sim_worker.sim.scene import ARM_JOINT_NAMES, PARK_Q, READY_Q, GroundTruthAccess, Scene
from sim_worker.trial import steps
from sim_worker.trial.assets import ModelAssets
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.result import FunnelRecord, SlideRecord, TrialRecord
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan

pytestmark = pytest.mark.sim


ROBOT_BODIES = ("shoulder", "forearm", "wrist", "hand", "thumb", "index", "middle")


def test_the_scene_renders_rgb_and_depth_at_320x240(sim_scene: Scene) -> None:
    sim_scene.reset()
    rgb, depth = sim_scene.render_rgbd()
    assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    # The head camera is ~0.65 m from the tool and the table fills the lower image.
    assert 0.4 < float(depth.min()) < 0.7
    assert rgb.std() > 10.0  # not a blank frame


def test_table_pixels_lie_on_the_table_plane(sim_scene: Scene) -> None:
    sim_scene.reset()
    _, depth = sim_scene.render_rgbd()
    seg = sim_scene.render_segmentation()
    table = seg == sim_scene.body_id("table")
    assert table.sum() > 0.4 * table.size
    plane = sim_scene.table_depth_m()
    np.testing.assert_allclose(depth[table], plane[table], atol=1e-3)
    points = to_world(backproject(depth, sim_scene.intrinsics)[table], sim_scene.camera_pose())
    np.testing.assert_allclose(points[:, 2], sim_scene.table_top_z_m, atol=1e-3)


def test_one_pass_rgbd_equals_the_stock_two_pass_rendering(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    rgb, depth = sim_scene.render_rgbd()
    rgb2, depth2 = sim_scene.render_rgbd_two_pass()
    np.testing.assert_array_equal(rgb, rgb2)
    np.testing.assert_allclose(depth, depth2, atol=1e-5)


def test_intrinsics_project_the_handle_site_onto_the_handle(sim_scene: Scene) -> None:
    sim_scene.reset()
    intr = sim_scene.intrinsics
    assert intr == intrinsics_from_fovy(30.0, 320, 240)
    assert intr.fx == pytest.approx(120.0 / np.tan(np.radians(15.0)))
    xy, z = project(sim_scene.tool_handle_position_m()[None], sim_scene.camera_pose(), intr)
    u, v = np.rint(xy[0]).astype(int)
    seg = sim_scene.render_segmentation()
    assert seg[v, u] == sim_scene.body_id("screwdriver")
    _, depth = sim_scene.render_rgbd()
    # The ray meets the vertical handle's side before its axis: 1.6 cm of radius seen 53 degrees
    # from above is 0.016 / cos(53°) = 2.66 cm along the ray.
    assert 0.0 < z[0] - depth[v, u] < 0.016 / np.cos(np.radians(53.0)) + 1e-3


def test_the_camera_looks_53_degrees_down(sim_scene: Scene) -> None:
    axis = sim_scene.camera_pose().rotation[:, 2]
    assert np.degrees(np.arcsin(-axis[2])) == pytest.approx(53.0, abs=0.5)


def test_the_park_pose_shows_no_robot_part(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    seg = sim_scene.render_segmentation()
    visible = {int(b) for b in np.unique(seg)}
    robot = {sim_scene.body_id(name) for name in ROBOT_BODIES}
    assert not visible & robot
    assert sim_scene.body_id("screwdriver") in visible


def test_ready_pose_shows_every_hand_part(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    visible = {int(b) for b in np.unique(sim_scene.render_segmentation())}
    for name in ("hand", "thumb", "index", "middle", "screwdriver", "tool_stand"):
        assert sim_scene.body_id(name) in visible, name


def test_move_joints_settles_within_a_millimetre_of_the_kinematic_pose(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    reached = sim_scene.move_joints(READY_Q)
    np.testing.assert_allclose(reached, READY_Q, atol=1e-4)
    hand_physics = sim_scene.hand_position_m()
    sim_scene.set_joint_positions(READY_Q)
    assert np.linalg.norm(hand_physics - sim_scene.hand_position_m()) < 1e-3
    assert np.all(np.abs(sim_scene.data.qvel) < 1e-2)


def test_kinematic_scene_sets_joints_directly() -> None:
    with Scene(physics=False) as scene:
        q = scene.move_joints(READY_Q)
        np.testing.assert_array_equal(q, READY_Q)
        assert scene.data.time == 0.0


def test_move_joints_clips_to_the_joint_limits(sim_scene: Scene) -> None:
    lo, hi = sim_scene.joint_limits()
    assert lo.shape == hi.shape == (7,) and np.all(lo < hi)
    sim_scene.reset()
    q = sim_scene.move_joints(hi + 1.0)
    assert np.all(q <= hi + 1e-3)
    assert len(sim_scene.arm_joint_names) == 7 and sim_scene.arm_joint_names == ARM_JOINT_NAMES


def test_object_offset_moves_the_tool_and_its_cloud_centre(sim_scene: Scene) -> None:
    sim_scene.reset()
    handle0 = sim_scene.tool_handle_position_m()
    centre0 = sim_scene.tool_cloud_centre_m(*sim_scene.render_rgbd())
    sim_scene.reset(object_offset_m=(0.02, -0.01))
    np.testing.assert_allclose(sim_scene.tool_handle_position_m() - handle0, [0.02, -0.01, 0.0])
    np.testing.assert_allclose(sim_scene.object_offset_m(), [0.02, -0.01], atol=1e-12)
    centre1 = sim_scene.tool_cloud_centre_m(*sim_scene.render_rgbd())
    # The visible surface changes a little with the viewing angle: within 1 mm of the offset.
    np.testing.assert_allclose(centre1 - centre0, [0.02, -0.01, 0.0], atol=1e-3)


def test_the_cloud_centre_lies_inside_the_tool_stand(sim_scene: Scene) -> None:
    sim_scene.reset()
    centre = sim_scene.tool_cloud_centre_m(*sim_scene.render_rgbd())
    stand = sim_scene.tool_nominal_pos_m
    assert np.all(np.abs(centre[:2] - stand[:2]) < 0.045)
    assert sim_scene.table_top_z_m < centre[2] < sim_scene.tool_handle_position_m()[2]


def test_hand_relative_to_tool_is_hand_minus_handle(sim_scene: Scene) -> None:
    sim_scene.reset(q_arm=READY_Q)
    np.testing.assert_allclose(
        sim_scene.hand_relative_to_tool_m(),
        sim_scene.hand_position_m() - sim_scene.tool_handle_position_m(),
    )


def test_bad_arguments_name_the_value_and_the_valid_range(sim_scene: Scene) -> None:
    with pytest.raises(InvalidArgument, match="up to 1280x960"):
        Scene(width_px=4000, height_px=240)
    with pytest.raises(InvalidArgument, match="q_target"):
        sim_scene.move_joints(np.zeros(6))
    with pytest.raises(InvalidArgument, match="object_offset_m"):
        sim_scene.reset(object_offset_m=(0.0, float("nan")))
    with pytest.raises(InvalidArgument, match=r"depth\.shape"):
        sim_scene.segment_cloud(np.zeros((10, 10), np.float32))
    far = np.full((240, 320), 5.0, np.float32)
    with pytest.raises(SceneError, match="not in the camera's view"):
        sim_scene.tool_cloud_centre_m(np.zeros((240, 320, 3), np.uint8), far)


def test_a_target_every_route_to_which_touches_the_tool_is_still_reached(
    contact_scene: Scene,
) -> None:
    scene = contact_scene
    beside_m, rotation = scene.ik.forward(READY_Q)
    # 4 cm nearer the handle than the ready pose: the fingers sweep the handle on every route
    target_m = beside_m + np.array([0.0, 0.04, 0.0])
    ik = scene.ik.solve(target_m, rotation, READY_Q)
    assert ik.converged
    start = scene.data.ctrl[scene._actuator_index].copy()
    assert all(scene._route_left_at_contact(start, r) > 0.0 for r in scene._routes(ik.q))
    scene.move_joints(ik.q)
    with scene.evaluation():
        reached_m = scene.hand_position_m()
        force_n = scene.last_move.max_contact_force_n
    # Before: the straight route from the park pose, which jams the palm on the table
    # about 48 cm from the target.
    assert np.linalg.norm(reached_m - target_m) < 0.01, reached_m
    assert force_n > 0.0  # it met the tool on the way


def _moves(scene: Scene) -> list[np.ndarray]:
    """A start with the stand moved, a move into the tool and a look: every state they leave."""
    scene.reset(object_offset_m=(0.01, -0.005), q_arm=READY_Q)
    beside_m, rotation = scene.ik.forward(READY_Q)
    scene.move_joints(scene.ik.solve(beside_m + np.array([0.0, 0.04, 0.0]), rotation, READY_Q).q)
    scene.move_head(0.05, -0.03, 1.2)
    rgb, depth = scene.render_rgbd()
    return [scene.data.qpos.copy(), scene.data.qvel.copy(), scene.data.ctrl.copy(), rgb, depth]


def test_a_used_and_reset_contact_scene_moves_bit_for_bit_as_a_fresh_one(
    contact_scene: Scene,
) -> None:
    used = _moves(contact_scene)
    contact_scene.truth_guarded = True  # what a test may leave behind
    contact_scene.reset()
    contact_scene.truth_guarded = False
    again = _moves(contact_scene)
    with Scene(world="contact") as fresh:
        first = _moves(fresh)
    for a, b, c in zip(first, used, again, strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)


TRUTH_READS: dict[str, Callable[[Scene], Any]] = {
    "hand_relative_to_tool_m": lambda s: s.hand_relative_to_tool_m(),
    "tool_handle_position_m": lambda s: s.tool_handle_position_m(),
    "object_offset_m": lambda s: s.object_offset_m(),
    "hand_position_m": lambda s: s.hand_position_m(),
    "hand_rotation": lambda s: s.hand_rotation(),
    "render_segmentation": lambda s: s.render_segmentation(),
    "tool_displacement_cm": lambda s: s.tool_displacement_cm(),
    "tool_tilt_rad": lambda s: s.tool_tilt_rad(),
    "tool_out_of_stand": lambda s: s.tool_out_of_stand(),
    "robot_contact_force_n": lambda s: s.robot_contact_force_n(),
    "camera_pose": lambda s: s.camera_pose(),
    "table_depth_m": lambda s: s.table_depth_m(),
    "last_move": lambda s: s.last_move,
    "segment_cloud": lambda s: s.segment_cloud(np.ones((s.height_px, s.width_px))),
}


@pytest.fixture(scope="module")
def assets(demo: Demonstration) -> ModelAssets:
    return demo.assets()


@pytest.mark.parametrize("accessor", sorted(TRUTH_READS))
def test_a_guarded_scene_refuses_a_ground_truth_read_outside_evaluation(
    sim_scene: Scene, accessor: str
) -> None:
    read = TRUTH_READS[accessor]
    read(sim_scene)  # unguarded: allowed
    with sim_scene.guarded():
        with pytest.raises(GroundTruthAccess, match=rf"^Scene\.{accessor} is ground truth"):
            read(sim_scene)
        with sim_scene.evaluation():
            read(sim_scene)
        with pytest.raises(GroundTruthAccess):
            read(sim_scene)  # evaluation ended
    assert not sim_scene.truth_guarded
    read(sim_scene)


def _trial(
    scene: Scene, assets: ModelAssets, structure: Structure, profile: str, seed: int = 3
) -> TrialRecord:
    model = assets.model

    def replan(start: str) -> tuple[PlannedStep, ...]:
        return steps_from_plan(planner.plan(model, "pregrasp", structure, start=start))

    spec = TrialSpec(
        start="tool-in-view",
        goal="pregrasp",
        structure=structure,
        steps=steps_from_plan(planner.plan(model, "pregrasp", structure, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN,
        seed=seed,
        slide_offsets_m={"slide-to-beside": (0.007, -0.007), "slide-to-pregrasp": (0.002, 0.0)},
        max_iterations=150,
        noise_profile=PROFILES[profile],
    )
    return execute_plan(scene, assets, spec, LocalFilter(model), replan)


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
@pytest.mark.parametrize("structure", [Structure.FUNNEL_SLIDE_FUNNEL, Structure.SLIDE_SLIDE])
def test_whole_trials_run_with_the_ground_truth_guard_on(
    sim_scene: Scene,
    contact_scene: Scene,
    assets: ModelAssets,
    structure: Structure,
    profile: str,
) -> None:
    scene = {"ideal": sim_scene, "contact": contact_scene}[world_for(PROFILES[profile])]
    trial = _trial(scene, assets, structure, profile)  # a guarded read would raise out of it

    kinds = [type(s) for s in trial.steps]
    expected = (
        [SlideRecord, FunnelRecord, SlideRecord, FunnelRecord]
        if structure == Structure.FUNNEL_SLIDE_FUNNEL
        else [SlideRecord, SlideRecord]
    )
    assert kinds[: len(expected)] == expected
    assert not any("ground truth" in f for f in trial.failures)
    assert trial.noise_profile == profile and trial.tool_out_of_stand is not None
    # The evaluation read what it reports, inside evaluation().
    assert trial.final_error_xy_cm is not None
    for step in trial.steps:
        assert step.error_cm is not None and step.max_contact_force_n is not None
        assert step.tool_displacement_cm is not None
    assert not scene.truth_guarded  # the trial's guard is lifted when it ends


def test_a_trial_whose_robot_reads_ground_truth_raises(
    sim_scene: Scene, assets: ModelAssets, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_observe = steps.observe  # a slide's observation

    def cheating_observe(robot: Any, **kwargs: Any) -> Any:
        return real_observe(robot.scene, **kwargs)  # the scene's true table depth

    monkeypatch.setattr(steps, "observe", cheating_observe)
    with pytest.raises(GroundTruthAccess, match=r"^Scene\.table_depth_m"):
        _trial(sim_scene, assets, Structure.SLIDE_SLIDE, "ideal")
    assert not sim_scene.truth_guarded
