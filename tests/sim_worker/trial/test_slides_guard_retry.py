"""A guarded cloud-centre slide stopped short of its target tries again once by a side approach:
one blocked on its route reaches its target that way; one whose target is in the handle stops
again at the handle and does not loop; one stopped at its target does not retry."""

from __future__ import annotations

import numpy as np

from planner import ActionKind
from planner.model import Action
from planner.noise_profile import REALISTIC
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import PARK_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import (
    RETRY_BEYOND_M,
    RETRY_STANDOFF_M,
    SlideResult,
    execute_slide,
    retry_standoff_m,
)

# The screwdriver's slide-to-beside as the demonstration memorised it (from park, the cloud's
# centre to hand-beside-tool).
TO_BESIDE = Action(
    "slide-to-beside",
    ActionKind.SLIDE,
    "relative_to_cloud_centre",
    {"dx_m": 0.01377, "dy_m": -0.06737, "dz_m": 0.08611},
)


def _count_guarded_moves(robot: Robot) -> list[bool]:
    """Record whether each of robot's guarded moves stopped, in the returned list."""
    guarded_move = robot.move_joints_guarded
    stops: list[bool] = []

    def counted(q: np.ndarray, detours: bool = False) -> tuple[np.ndarray, bool]:
        reached, stopped = guarded_move(q, detours=detours)
        stops.append(stopped)
        return reached, stopped

    robot.move_joints_guarded = counted  # type: ignore[method-assign,assignment]
    return stops


def _slide(
    scene: Scene, noise_xy_m: tuple[float, float], seed: int
) -> tuple[SlideResult, int, float, float]:
    """The guarded slide from park with that noise and trial seed (the post-slide grid's cell
    seed): its result, how many guarded moves it made, the tool's displacement (cm) and the
    hand's distance (m) from where the noise-free slide puts it relative to the tool."""
    moves: list[bool] = []
    nominal_m = np.zeros(3)
    for noise in ((0.0, 0.0), noise_xy_m):
        errors = draw_trial_errors(REALISTIC, seed, joint_count=7)
        scene.reset(
            q_arm=PARK_Q,
            stand_jitter_m=errors.tool_xy_jitter_m,
            stand_yaw_rad=errors.tool_yaw_jitter_rad,
        )
        robot = Robot(scene, REALISTIC, errors)
        moves = _count_guarded_moves(robot)
        self_filter = SelfFilter(scene.ik.model, scene.ik.qpos_index)
        with scene.guarded():
            result = execute_slide(
                robot, TO_BESIDE, noise_xy_m=noise, self_filter=self_filter, guarded=True
            )
        with scene.evaluation():
            hand_m = scene.hand_relative_to_tool_m()
            moved_cm = scene.tool_displacement_cm()
        if noise == (0.0, 0.0):
            assert not result.guard_stopped and result.guard_retries == 0
            nominal_m = hand_m
    return result, len(moves), moved_cm, float(np.linalg.norm(hand_m - nominal_m))


def test_a_slide_blocked_on_its_route_reaches_its_target_by_the_retry(
    contact_scene: Scene,
) -> None:
    # 3.6 cm towards the tool (cell (0, +3.6) cm): the target is free, the routes from park
    # through LIFT_Q meet the handle on the way
    result, moves, moved_cm, _ = _slide(contact_scene, (0.0, 0.036), seed=93)
    assert result.guard_retries == 1 and moves == 3
    assert not result.guard_stopped
    assert result.reach_error_m < 0.002, result.reach_error_m
    assert moved_cm < 0.3, moved_cm


def test_a_slide_whose_target_is_in_the_handle_stops_again_and_does_not_loop(
    contact_scene: Scene,
) -> None:
    # cell (-2.4, +2.4) cm: at the target the index and middle fingers are 12 mm into the handle
    result, moves, moved_cm, from_pose_m = _slide(contact_scene, (-0.024, 0.024), seed=80)
    assert result.guard_stopped
    assert result.guard_retries == 1 and moves == 3
    assert result.reach_error_m > RETRY_BEYOND_M / 2
    assert moved_cm < 1.0, moved_cm
    # the side approach ends nearer the pose than the first stop (4.4 cm from it)
    assert from_pose_m < 0.035, from_pose_m


def test_a_slide_stopped_at_its_target_does_not_retry(contact_scene: Scene) -> None:
    # cell (+2.4, +2.4) cm: the first stop is 0.65 cm from the target
    result, moves, _, _ = _slide(contact_scene, (0.024, 0.024), seed=84)
    assert result.guard_stopped
    assert result.guard_retries == 0 and moves == 1
    assert result.reach_error_m <= RETRY_BEYOND_M


def test_the_standoff_lies_beyond_the_target_away_from_the_cloud_s_centre() -> None:
    target_m = np.array([0.5, -0.04, 0.88])
    standoff_m = retry_standoff_m(target_m, np.array([0.5, 0.03, 0.79]))
    assert standoff_m is not None
    np.testing.assert_allclose(standoff_m, target_m + np.array([0.0, -RETRY_STANDOFF_M, 0.0]))
    assert retry_standoff_m(target_m, np.array([0.501, -0.04, 0.79])) is None
