"""Slides: zero noise reproduces the demonstration, noise moves the result by its magnitude."""

from __future__ import annotations

import numpy as np
import pytest

import planner
from planner import Action, ActionKind, ServoMode, Structure
from sim_worker.errors import InvalidArgument, UnknownController
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.execute import execute_plan
from sim_worker.trial.filters import LocalFilter
from sim_worker.trial.noise import directions_xy_m, grid_xy_m, paper_cases, random_directions_xy_m
from sim_worker.trial.result import result_body
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import SlideFailed, execute_slide, object_cloud_centre_m
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_from_plan

pytestmark = pytest.mark.sim

# IK stops at 0.05 mm and physics settles to 2e-5 rad per joint (~0.02 mm at the hand), and the
# cloud centre is observed before the slide moves anything: a noise offset must reappear in the
# result to well under a millimetre. 0.3 mm leaves room for both and is 1/10 of the smallest
# noise magnitude the paper uses on slide 2.
NOISE_TOLERANCE_M = 3e-4


def run_two_slides(
    scene: Scene,
    demo: Demonstration,
    noise1: tuple[float, float] = (0.0, 0.0),
    noise2: tuple[float, float] = (0.0, 0.0),
    object_offset_m: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    scene.reset(object_offset_m=object_offset_m, q_arm=PARK_Q)
    execute_slide(scene, demo.model.action("slide-to-beside"), noise1)
    beside = scene.hand_relative_to_tool_m()
    execute_slide(scene, demo.model.action("slide-to-pregrasp"), noise2)
    return beside, scene.hand_relative_to_tool_m()


def test_zero_noise_slides_land_within_2_mm_of_the_demonstrated_poses(
    sim_scene: Scene, demo: Demonstration
) -> None:
    beside, pregrasp = run_two_slides(sim_scene, demo)
    demo_beside = demo.aspect("hand-beside-tool").observation.hand_pose_truth_m
    demo_pregrasp = demo.aspect("pregrasp").observation.hand_pose_truth_m
    assert demo_beside is not None and demo_pregrasp is not None
    assert np.linalg.norm(beside - demo_beside) < 2e-3
    assert np.linalg.norm(pregrasp - demo_pregrasp) < 2e-3


def test_slide_one_follows_a_moved_tool(sim_scene: Scene, demo: Demonstration) -> None:
    beside, _ = run_two_slides(sim_scene, demo, object_offset_m=(0.03, -0.02))
    demo_beside = demo.aspect("hand-beside-tool").observation.hand_pose_truth_m
    assert demo_beside is not None
    assert np.linalg.norm(beside - demo_beside) < 2e-3


@pytest.mark.parametrize("magnitude_m", [0.005, 0.015])
def test_slide_one_noise_moves_the_hand_by_its_magnitude(
    sim_scene: Scene, demo: Demonstration, magnitude_m: float
) -> None:
    clean, _ = run_two_slides(sim_scene, demo)
    for noise in directions_xy_m(magnitude_m):
        noisy, _ = run_two_slides(sim_scene, demo, noise1=(noise[0], noise[1]))
        np.testing.assert_allclose(noisy - clean, [noise[0], noise[1], 0.0], atol=NOISE_TOLERANCE_M)


def test_slide_two_noise_moves_the_hand_by_its_magnitude(
    sim_scene: Scene, demo: Demonstration
) -> None:
    _, clean = run_two_slides(sim_scene, demo)
    for noise in directions_xy_m(0.003):
        _, noisy = run_two_slides(sim_scene, demo, noise2=(noise[0], noise[1]))
        np.testing.assert_allclose(noisy - clean, [noise[0], noise[1], 0.0], atol=NOISE_TOLERANCE_M)


def test_slide_result_reports_target_and_reach(sim_scene: Scene, demo: Demonstration) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    result = execute_slide(sim_scene, demo.model.action("slide-to-beside"), (0.01, 0.0))
    assert result.controller == "relative_to_cloud_centre"
    assert result.ik_converged and result.ik_error_m < 1e-4 and result.reach_error_m < 1e-3
    np.testing.assert_allclose(result.reached_hand_m, sim_scene.hand_position_m())
    np.testing.assert_allclose(result.q_reached, sim_scene.joint_positions())


def test_an_unknown_controller_names_the_valid_ones(sim_scene: Scene) -> None:
    action = Action("wave", ActionKind.SLIDE, controller="wave_hand", parameters={"dx_m": 0.0})
    with pytest.raises(UnknownController, match="relative_to_cloud_centre, relative_to_hand"):
        execute_slide(sim_scene, action)


def test_missing_slide_parameters_are_named(sim_scene: Scene) -> None:
    action = Action(
        "half", ActionKind.SLIDE, controller="relative_to_hand", parameters={"dx_m": 0.1}
    )
    with pytest.raises(InvalidArgument, match="missing dy_m, dz_m"):
        execute_slide(sim_scene, action)
    good = Action("ok", ActionKind.SLIDE, "relative_to_hand", {"dx_m": 0, "dy_m": 0, "dz_m": 0})
    with pytest.raises(InvalidArgument, match="noise_xy_m"):
        execute_slide(sim_scene, good, (0.0, 0.0, 0.0))


def test_noise_helpers_follow_the_paper_protocol() -> None:
    eight = directions_xy_m(0.01)
    assert eight.shape == (8, 2)
    np.testing.assert_allclose(np.linalg.norm(eight, axis=1), 0.01)
    np.testing.assert_allclose(eight.sum(axis=0), [0.0, 0.0], atol=1e-15)
    grid = grid_xy_m(0.02)
    assert grid.shape == (289, 2) and np.allclose(grid[144], [0.0, 0.0])
    assert grid.min() == -0.02 and grid.max() == 0.02
    cases = paper_cases()
    assert len(cases) == 72
    assert {round(float(np.linalg.norm(c.slide1_xy_m)), 4) for c in cases} == {0.005, 0.01, 0.015}
    assert {round(float(np.linalg.norm(c.slide2_xy_m)), 4) for c in cases} == {0.001, 0.002, 0.003}
    np.testing.assert_array_equal(
        random_directions_xy_m(3, 0.01, 5), random_directions_xy_m(3, 0.01, 5)
    )
    with pytest.raises(InvalidArgument, match="magnitude_m"):
        directions_xy_m(-1.0)


@pytest.mark.parametrize(
    "grid",
    [
        pytest.param(grid_xy_m(0.04, 5), id="5x5"),
        pytest.param(grid_xy_m(0.04), id="17x17", marks=pytest.mark.slow),
    ],
)
def test_slide_one_follows_the_tool_over_an_object_offset_grid(
    sim_scene: Scene, demo: Demonstration, grid: np.ndarray
) -> None:
    """The paper's second kind of noise: the tool stand moved up to 4 cm. The cloud centre sees
    a slightly different surface from a different angle (measured: 0.8 mm median, 1.6 mm max on
    the 17 x 17 grid); the slide must still land within 2 mm of the demonstrated pose."""
    demo_beside = demo.aspect("hand-beside-tool").observation.hand_pose_truth_m
    assert demo_beside is not None
    for offset in grid:
        beside, _ = run_two_slides(sim_scene, demo, object_offset_m=(offset[0], offset[1]))
        assert np.linalg.norm(beside - demo_beside) < 2e-3, offset


def test_an_unreachable_slide_target_is_a_clear_error(
    sim_scene: Scene, demo: Demonstration
) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    with pytest.raises(SlideFailed, match=r"^slide 'slide-to-beside': no joint configuration"):
        execute_slide(sim_scene, demo.model.action("slide-to-beside"), (1.5, 0.0))


def test_a_trial_whose_slide_target_is_out_of_reach_fails_with_that_reason(
    sim_scene: Scene, demo: Demonstration
) -> None:
    model = demo.model
    fsf = Structure.FUNNEL_SLIDE_FUNNEL
    spec = TrialSpec(
        start="tool-in-view",
        goal="pregrasp",
        structure=fsf,
        steps=steps_from_plan(planner.plan(model, "pregrasp", fsf, start="tool-in-view")),
        servo_mode=ServoMode.PROBE_GN,
        seed=0,
        slide_offsets_m={"slide-to-beside": (1.5, 0.0)},
    )

    def no_replan(start: str) -> tuple[PlannedStep, ...]:
        raise AssertionError(f"unexpected replan from {start}")

    trial = execute_plan(sim_scene, demo.assets(), spec, LocalFilter(model), no_replan)
    assert not trial.succeeded and trial.steps == ()
    assert len(trial.failures) == 1
    assert trial.failures[0].startswith("slide 'slide-to-beside': no joint configuration reaches")
    body = result_body(trial).model_dump(mode="json")
    assert body["outcome"] == "failed" and body["reason"] == trial.failures[0]
    assert body["final_error_xy_cm"] is not None  # measured where the arm stayed


def _self_filter(scene: Scene) -> SelfFilter:
    return SelfFilter(scene.ik.model, scene.ik.qpos_index)


def test_the_self_filter_keeps_the_objects_cloud_wherever_the_hand_is(
    sim_scene: Scene, demo: Demonstration
) -> None:
    sim_scene.reset(q_arm=PARK_Q)
    rgb, depth = sim_scene.render_rgbd()
    parked = sim_scene.tool_cloud_centre_m(rgb, depth)
    # The parked arm is out of view: the filter drops nothing there.
    np.testing.assert_allclose(
        object_cloud_centre_m(sim_scene, depth, _self_filter(sim_scene)), parked
    )
    for aspect in ("hand-beside-tool", "pregrasp"):
        sim_scene.reset(q_arm=demo.aspect(aspect).observation.joint_positions)
        rgb, depth = sim_scene.render_rgbd()
        whole = sim_scene.tool_cloud_centre_m(rgb, depth)
        own = object_cloud_centre_m(sim_scene, depth, _self_filter(sim_scene))
        assert np.linalg.norm(whole - parked) > 0.05  # the arm drags the whole cloud's centre
        # The hand hides some of the object at pregrasp: the centre of what is left moves a bit.
        assert np.linalg.norm(own - parked) < (1e-3 if aspect == "hand-beside-tool" else 1e-2)


def test_a_cloud_centre_slide_with_the_hand_in_view_goes_where_the_demonstration_did(
    sim_scene: Scene, demo: Demonstration
) -> None:
    action = demo.model.action("slide-to-beside")
    demo_beside = demo.aspect("hand-beside-tool").observation.hand_pose_truth_m
    assert demo_beside is not None
    landed = {}
    for filtered in (True, False):
        # The hand already beside the tool, as after a slide that stayed and was replanned.
        sim_scene.reset(q_arm=demo.aspect("hand-beside-tool").observation.joint_positions)
        execute_slide(sim_scene, action, self_filter=_self_filter(sim_scene) if filtered else None)
        landed[filtered] = np.linalg.norm(sim_scene.hand_relative_to_tool_m() - demo_beside)
    assert landed[True] < 2e-3
    assert landed[False] > 3e-2
