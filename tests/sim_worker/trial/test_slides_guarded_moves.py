"""Guarded slides: the forearm load cell stops a hand-relative slide at the first contact, so a
slide whose error puts the thumb into the handle does not push the tool; one that touches
nothing goes where an unguarded one goes; the ideal world has no load cell and never stops."""

from __future__ import annotations

import numpy as np
import pytest

from planner import ActionKind
from planner.model import Action
from planner.noise_profile import IDEAL, REALISTIC
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import LIFT_Q, PARK_Q, READY_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors, force_generator, noisy_force_n
from sim_worker.trial.slides import GUARD_BACK_OFF_M, SlideResult, execute_slide

pytestmark = pytest.mark.sim

# The screwdriver's slide-to-pregrasp (READY_Q is hand-beside-tool: 7 cm right of the handle).
TO_PREGRASP = Action(
    "slide-to-pregrasp",
    ActionKind.SLIDE,
    "relative_to_hand",
    {"dx_m": 0.0, "dy_m": 0.0701, "dz_m": 0.001},
)
SEED = 3


def _slide(
    scene: Scene, noise_xy_m: tuple[float, float], guarded: bool
) -> tuple[SlideResult, float, np.ndarray]:
    """The slide from READY_Q with that noise: its result, the tool's displacement (cm) and the
    hand relative to the handle (3,) m after it."""
    scene.reset(q_arm=READY_Q)
    robot = Robot(scene, REALISTIC, draw_trial_errors(REALISTIC, SEED))
    with scene.guarded():
        result = execute_slide(robot, TO_PREGRASP, noise_xy_m=noise_xy_m, guarded=guarded)
    with scene.evaluation():
        return result, scene.tool_displacement_cm(), scene.hand_relative_to_tool_m()


def test_a_guarded_slide_into_the_handle_stops_before_it_pushes_the_tool(
    contact_scene: Scene,
) -> None:
    # 1.2 cm forward: the thumb sweeps the handle (the first failing column of the post-slide grid)
    plain, plain_moved_cm, _ = _slide(contact_scene, (0.012, 0.0), guarded=False)
    guarded, moved_cm, hand_m = _slide(contact_scene, (0.012, 0.0), guarded=True)
    assert not plain.guard_stopped and plain_moved_cm > 0.5
    assert guarded.guard_stopped
    assert moved_cm < 0.3, moved_cm
    # stopped short of the handle and backed off along the approach (+Y)
    assert hand_m[1] < -GUARD_BACK_OFF_M


def test_a_guarded_slide_that_touches_nothing_goes_where_an_unguarded_one_goes(
    contact_scene: Scene,
) -> None:
    _, _, plain_hand_m = _slide(contact_scene, (0.0, 0.0), guarded=False)
    guarded, moved_cm, hand_m = _slide(contact_scene, (0.0, 0.0), guarded=True)
    assert not guarded.guard_stopped
    assert moved_cm < 1e-6
    assert np.linalg.norm(hand_m - plain_hand_m) < 0.001


@pytest.mark.parametrize("q", [PARK_Q, READY_Q, LIFT_Q])
def test_the_arm_s_model_of_the_hand_s_weight_is_what_the_load_cell_reads_at_rest(
    contact_scene: Scene, q: np.ndarray
) -> None:
    contact_scene.reset(q_arm=q)
    weight_n = contact_scene.load_cell_weight_n(contact_scene.joint_positions())
    assert np.linalg.norm(contact_scene.wrist_force_n() - weight_n) < 0.02
    assert np.linalg.norm(weight_n) > 1.0  # the hand weighs something, in a pose-dependent frame


def test_a_guarded_move_through_the_lift_detour_does_not_trip_on_the_hand_s_weight(
    contact_scene: Scene,
) -> None:
    # park -> READY_Q goes through LIFT_Q: the wrist turns and its weight's reading changes
    # by more than the threshold.
    contact_scene.reset()
    robot = Robot(contact_scene, REALISTIC, draw_trial_errors(REALISTIC, SEED))
    target = READY_Q + robot.joint_positions() - contact_scene.joint_positions()
    reached, stopped = robot.move_joints_guarded(target, detours=True)
    assert not stopped
    assert np.max(np.abs(reached - target)) < 0.05


def test_the_ideal_world_has_no_load_cell_and_a_guarded_move_is_a_plain_move() -> None:
    with Scene(world="ideal") as scene:
        scene.reset(q_arm=READY_Q)
        assert np.all(scene.wrist_force_n() == 0.0)
        robot = Robot(scene, IDEAL)
        target = scene.ik.solve(scene.ik.forward(READY_Q)[0] + [0.0, 0.07, 0.0], None, READY_Q).q
        reached, stopped = robot.move_joints_guarded(target)
        assert not stopped
        scene.reset(q_arm=READY_Q)
        assert np.array_equal(reached, robot.move_joints(target))


def test_the_load_cell_noise_is_its_sigma_and_reproducible_from_the_trial_seed() -> None:
    sigma_n = REALISTIC.wrist_force_sigma_n
    force = np.array([1.0, -2.0, 3.0])
    draws = np.array([noisy_force_n(force, sigma_n, force_generator(7)) for _ in range(2)])
    assert np.array_equal(draws[0], draws[1])
    rng = force_generator(7)
    many = np.array([noisy_force_n(force, sigma_n, rng) for _ in range(4000)])
    assert many.std(axis=0) == pytest.approx([sigma_n] * 3, rel=0.1)
    assert np.array_equal(noisy_force_n(force, IDEAL.wrist_force_sigma_n, rng), force)
