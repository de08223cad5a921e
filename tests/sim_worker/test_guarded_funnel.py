"""Guarded funnel steps: on a robot with the forearm load cell a funnel driven into the handle
stops at the contact and undoes the step instead of pushing the tool; a funnel that touches
nothing is not stopped; where there is no load cell (the ideal world) the funnel moves as before."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from planner import ServoMode
from planner.contract.trials import StepResult
from planner.enums import FunnelStop
from planner.noise_profile import IDEAL, REALISTIC
from sim_worker.servo import FunnelConfig, FunnelResult, ServoTarget, run_funnel
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import READY_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.result import FunnelRecord, TrialRecord, result_body
from tests.sim_worker.servo_scene import hand_offset_q, make_ik, observe_target

pytestmark = pytest.mark.sim

SEED = 3
PLAIN = FunnelConfig(contact_guard=False)


@pytest.fixture(scope="module")
def kinematic() -> Iterator[Scene]:
    with Scene(physics=False) as scene:
        yield scene


@pytest.fixture(scope="module")
def contact_scene() -> Iterator[Scene]:
    with Scene(world="contact") as scene:
        yield scene


@pytest.fixture(scope="module")
def pregrasp_q(kinematic: Scene) -> np.ndarray:
    return hand_offset_q(kinematic, make_ik(kinematic), READY_Q, 0.0, 0.07)


@pytest.fixture(scope="module")
def in_the_handle(kinematic: Scene, pregrasp_q: np.ndarray) -> ServoTarget:
    """The view with the hand 2.4 cm along X from pregrasp, rendered kinematically: there the
    fingers are inside the handle, so a funnel to it from pregrasp must meet the tool."""
    q_in = hand_offset_q(kinematic, make_ik(kinematic), pregrasp_q, 0.024, 0.0)
    return observe_target(kinematic, q_in)


def _funnel(
    scene: Scene, q0: np.ndarray, target: ServoTarget, config: FunnelConfig | None = None
) -> tuple[FunnelResult, float]:
    """A probe-gn funnel from q0 by a realistic robot: its result and the tool's displacement."""
    scene.reset(q_arm=q0)
    robot = Robot(scene, REALISTIC, draw_trial_errors(REALISTIC, SEED))
    assert robot.has_load_cell
    with scene.guarded():
        result = run_funnel(
            robot, target, mode=ServoMode.PROBE_GN, max_iterations=150, config=config
        )
    with scene.evaluation():
        return result, scene.tool_displacement_cm()


def test_a_funnel_driven_into_the_handle_stops_on_contact_and_moves_the_tool_less(
    contact_scene: Scene, pregrasp_q: np.ndarray, in_the_handle: ServoTarget
) -> None:
    plain, plain_moved_cm = _funnel(contact_scene, pregrasp_q, in_the_handle, PLAIN)
    guarded, moved_cm = _funnel(contact_scene, pregrasp_q, in_the_handle)
    assert not plain.contact_stopped and plain_moved_cm > 1.0, (plain.reason, plain_moved_cm)
    assert guarded.contact_stopped and not guarded.converged
    assert guarded.stop is FunnelStop.CONTACT and guarded.reason is not None
    assert moved_cm < 0.3 and moved_cm < plain_moved_cm / 5, (moved_cm, plain_moved_cm)
    # it stopped at once: no step after the one the load cell stopped
    assert guarded.iterations < plain.iterations


def test_a_funnel_that_touches_nothing_is_not_stopped(
    contact_scene: Scene, kinematic: Scene, pregrasp_q: np.ndarray
) -> None:
    # from pregrasp to a view 1 cm back from it (-Y, away from the handle)
    away = observe_target(
        kinematic, hand_offset_q(kinematic, make_ik(kinematic), pregrasp_q, 0.0, -0.01)
    )
    result, moved_cm = _funnel(contact_scene, pregrasp_q, away)
    assert result.converged and not result.contact_stopped, result.reason
    assert result.stop is FunnelStop.CONVERGED
    assert result.max_excursion_m > 0.005  # it moved the hand about the centimetre asked
    assert moved_cm < 0.1


def test_in_the_ideal_world_the_funnel_is_unchanged(
    kinematic: Scene, pregrasp_q: np.ndarray, in_the_handle: ServoTarget
) -> None:
    runs = []
    for config in (None, PLAIN):
        kinematic.reset(q_arm=pregrasp_q)
        robot = Robot(kinematic, IDEAL, draw_trial_errors(IDEAL, SEED))
        assert not robot.has_load_cell
        result = run_funnel(
            robot, in_the_handle, mode=ServoMode.PROBE_GN, max_iterations=40, config=config
        )
        runs.append((result, robot.joint_positions()))
    (guarded, q_guarded), (plain, q_plain) = runs
    assert not guarded.contact_stopped
    assert guarded.reason == plain.reason and guarded.iterations == plain.iterations
    assert guarded.stop is plain.stop
    assert np.array_equal(guarded.record_rows(), plain.record_rows())
    assert np.array_equal(q_guarded, q_plain)


def test_a_contact_stop_is_in_the_trial_result_as_guard_stopped_and_its_stop() -> None:
    funnel = FunnelRecord(
        index=1,
        action="funnel",
        aspect="pregrasp",
        converged=False,
        iterations=12,
        reason="contact: the load cell stopped step 12",
        stop=FunnelStop.CONTACT,
        error_xy_cm=1.0,
        records=(),
        learned_jacobian=None,
        pictures=(),
        guard_stopped=True,
    )
    trial = TrialRecord(steps=(funnel,), failures=(), reached_goal=False, final_error_xy_cm=None)
    body = result_body(trial).model_dump(mode="json")
    step = StepResult.model_validate(body["steps"][0])
    assert step.kind == "funnel" and step.guard_stopped is True
    assert step.stop is FunnelStop.CONTACT
