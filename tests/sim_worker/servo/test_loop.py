"""The funnel in the MuJoCo scene: real rendering, real ORB, ground truth only to evaluate.

Guarded funnel steps: on a robot with the forearm load cell a funnel driven into the handle
stops at the contact and undoes the step instead of pushing the tool; a funnel that touches
nothing is not stopped; where there is no load cell (the ideal world) the funnel moves as before.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from planner import ServoMode
from planner.contract.trials import StepResult
from planner.enums import FunnelStop
from planner.noise_profile import IDEAL, REALISTIC
from sim_worker.errors import InvalidArgument, UnknownChoice
from sim_worker.servo import (
    CONTROLLERS,
    Calibration,
    FunnelConfig,
    FunnelResult,
    Observer,
    ServoTarget,
    calibrate_epsilon,
    jacobian_fits,
    maths,
    measure_at,
    run_funnel,
    to_paper_layout,
)
from sim_worker.sim.robot import Robot
from sim_worker.sim.scene import READY_Q, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.demonstration import Demonstration
from sim_worker.trial.result import FunnelRecord, TrialRecord, result_body
from tests.sim_worker.servo_scene import hand_offset_q, make_ik, observe_target

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    with Scene(physics=False) as s:
        yield s


@pytest.fixture(scope="module")
def beside(scene: Scene) -> ServoTarget:
    return observe_target(scene, READY_Q)


def xy_error_m(scene: Scene, truth_at_aspect: np.ndarray) -> float:
    return float(np.linalg.norm((scene.hand_relative_to_tool_m() - truth_at_aspect)[:2]))


@pytest.mark.parametrize("offset_m", [(0.005, 0.0), (0.0, -0.005), (-0.0035, 0.0035)])
def test_probe_gn_converges_from_5_mm_beside_the_tool_and_ends_closer(
    scene: Scene, beside: ServoTarget, offset_m: tuple[float, float]
) -> None:
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, *offset_m))
    start_error_m = xy_error_m(scene, truth)
    result = run_funnel(scene, beside, mode=ServoMode.PROBE_GN, max_iterations=300)
    final_error_m = xy_error_m(scene, truth)
    assert result.converged, result.reason
    assert result.reason is None and result.stop is FunnelStop.CONVERGED
    assert final_error_m < start_error_m
    assert final_error_m < 0.003
    assert result.jacobian.shape == (4 * beside.size, 7)
    assert result.start is not None and result.final is not None
    # the 7 probe moves come first and count as iterations; the last record passed the ε-test
    records = result.records
    assert len(records) == result.iterations
    assert [r.iteration for r in records] == list(range(result.iterations))
    assert [r.probe for r in records] == [True] * 7 + [False] * (result.iterations - 7)
    assert all(np.isnan(r.residual_px) for r in records[:7])
    assert records[-1].residual_px < FunnelConfig().epsilon.residual_px
    assert records[-1].step_norm_rad == 0.0
    assert np.all(np.diff([r.elapsed_s for r in records]) >= 0.0)
    assert result.record_rows().shape == (result.iterations, 3)


def test_memorised_jacobian_skips_the_probes(scene: Scene, beside: ServoTarget) -> None:
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.004, 0.0))
    first = run_funnel(scene, beside, mode="probe-gn", max_iterations=300)
    assert first.static is not None
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.0, 0.004))
    second = run_funnel(
        scene, beside, jacobian=first.jacobian, mode="probe-gn", static=first.static
    )
    assert second.converged, second.reason
    assert second.iterations < first.iterations  # no 14 probe moves
    assert xy_error_m(scene, truth) < 0.003


def test_paper_mode_from_a_random_jacobian_converges_5_mm_off_and_ends_closer(
    scene: Scene, beside: ServoTarget
) -> None:
    """The paper's controller (random J_v, seeded) from 5 mm beside the aspect. Its ε-test is
    the potential, which admits hands a few mm off; a run that passes it from 5 mm must have
    descended: the bound is 90 % of the start error (the controller ends 3.8 mm off).
    The random J_v first walks the hand more than 3 cm away while the potential grows: with the
    default stop tests the funnel stops there, safely; without them (the paper has none) it
    comes back and converges."""
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    ik = make_ik(scene)
    q_start = hand_offset_q(scene, ik, READY_Q, 0.005, 0.0)
    scene.reset(q_arm=q_start)
    hand_start_m = scene.hand_position_m()
    bounded = run_funnel(
        scene, beside, mode="paper", max_iterations=40, rng=np.random.default_rng(3)
    )
    assert bounded.diverged and bounded.reason is not None
    assert bounded.stop in (FunnelStop.EXCURSION, FunnelStop.DIVERGED), bounded.reason
    moved_m = float(np.linalg.norm(scene.hand_position_m() - hand_start_m))
    assert moved_m <= FunnelConfig().max_excursion_m
    scene.reset(q_arm=q_start)
    start_error_m = xy_error_m(scene, truth)
    result = run_funnel(
        scene, beside, mode="paper", max_iterations=40, rng=np.random.default_rng(3),
        config=FunnelConfig(max_excursion_m=np.inf, divergence_window=10**6),
    )  # fmt: skip
    assert result.converged, result.reason
    assert result.jacobian.shape == (3 * beside.size, 7)
    assert result.records[-1].potential < FunnelConfig().epsilon.potential
    assert xy_error_m(scene, truth) < 0.9 * start_error_m


def test_paper_mode_with_a_probed_jacobian_descends_into_the_aspect(
    scene: Scene, beside: ServoTarget
) -> None:
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()
    observer = Observer(scene, beside, FunnelConfig(), {}, 500)
    probed = measure_at(scene, observer, READY_Q, 0.01).jacobian
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.01, 0.0))
    start_error_m = xy_error_m(scene, truth)
    result = run_funnel(
        scene, beside, jacobian=to_paper_layout(probed), mode="paper", max_iterations=200
    )
    assert result.converged, result.reason
    assert xy_error_m(scene, truth) < 0.5 * start_error_m


def test_a_target_nothing_matches_fails_with_lost_keypoints(
    scene: Scene, beside: ServoTarget
) -> None:
    rng = np.random.default_rng(4)
    alien = ServoTarget(
        xy_px=beside.xy_px,
        angle_rad=beside.angle_rad,
        depth_m=beside.depth_m,
        descriptors=rng.integers(0, 256, size=beside.descriptors.shape, dtype=np.uint8),
    )
    scene.reset(q_arm=READY_Q)
    result = run_funnel(scene, alien, mode="probe-gn", max_iterations=1000)
    assert not result.converged
    assert result.stop is FunnelStop.LOST_KEYPOINTS and result.reason is not None
    assert result.iterations < 30


def test_the_epsilon_calibration_orders_the_aspect_before_its_ring(
    scene: Scene, beside: ServoTarget
) -> None:
    ik = make_ik(scene)
    ring = [
        hand_offset_q(scene, ik, READY_Q, 0.002 * np.cos(a), 0.002 * np.sin(a))
        for a in np.linspace(0.0, 2.0 * np.pi, 4, endpoint=False)
    ]
    at_aspect, jac, static = calibrate_epsilon(scene, beside, [READY_Q])
    with_ring = calibrate_epsilon(
        scene, beside, [READY_Q, *ring], jacobian=jac, static=static
    ).epsilon
    assert at_aspect.potential == pytest.approx(0.0, abs=1e-9)
    assert with_ring.potential > 0.0 and with_ring.residual_px > 0.5


def test_the_calibration_tells_static_keypoints_from_unseen_ones(
    scene: Scene, beside: ServoTarget
) -> None:
    """Regression: a J_v whose rows are zero for hand keypoints it never saw made them count
    as static; with the object moved, the hand was then compared with itself and the funnel
    passed the ε-test at once with the hand still 3 cm off."""
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()
    ik = make_ik(scene)
    ring = [
        hand_offset_q(scene, ik, READY_Q, 0.002 * np.cos(a), 0.002 * np.sin(a))
        for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ]
    cal = calibrate_epsilon(scene, beside, [READY_Q, *ring])
    rows = maths.GN_ROWS_PER_KEYPOINT
    moving = maths.controllable_keypoints(cal.jacobian, np.arange(beside.size), rows, 20.0)
    assert cal.static.sum() >= 20 and moving.sum() >= 20
    assert not np.any(cal.static & moving)
    # forget the rows of half the hand keypoints, as a J_v measured elsewhere would have them
    partial = cal.jacobian.copy()
    forgotten = np.flatnonzero(moving)[::2]
    partial[maths.keypoint_rows(forgotten, rows)] = 0.0
    scene.reset(object_offset_m=(0.03, 0.0), q_arm=READY_Q)
    config = FunnelConfig(epsilon=cal.epsilon)
    with_static = run_funnel(
        scene, beside, jacobian=partial, mode="probe-gn", max_iterations=3, config=config,
        static=cal.static,
    )  # fmt: skip
    assert not with_static.converged  # the hand is 3 cm from where the object wants it
    assert xy_error_m(scene, truth) > 0.02
    scene.reset(q_arm=READY_Q)


def test_probe_gn_refuses_a_memorised_jacobian_without_static_keypoints(
    scene: Scene, beside: ServoTarget
) -> None:
    """Without the aspect's static keypoints, every keypoint whose J_v row is zero would be the
    reference: with the object moved, the hand was compared with itself and passed the ε-test
    at once, 3 cm off. The call is refused before the arm moves."""
    scene.reset(q_arm=READY_Q)
    cal = calibrate_epsilon(scene, beside, [READY_Q])
    scene.reset(object_offset_m=(0.03, 0.0), q_arm=READY_Q)
    q_before = scene.joint_positions().copy()
    with pytest.raises(InvalidArgument, match="static") as refused:
        run_funnel(scene, beside, jacobian=cal.jacobian, mode="probe-gn", max_iterations=3)
    assert refused.value.field == "static"
    np.testing.assert_array_equal(scene.joint_positions(), q_before)
    scene.reset(q_arm=READY_Q)


def _calibrated(scene: Scene, target: ServoTarget, q_aspect: np.ndarray) -> Calibration:
    ik = make_ik(scene)
    ring = [
        hand_offset_q(scene, ik, q_aspect, 0.002 * np.cos(a), 0.002 * np.sin(a))
        for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ]
    return calibrate_epsilon(scene, target, [q_aspect, *ring])


@pytest.mark.parametrize("wrong", ["negated", "columns reversed"])
def test_a_funnel_given_a_wrong_jacobian_stops_by_its_divergence_test_within_the_bound(
    scene: Scene, beside: ServoTarget, wrong: str
) -> None:
    cal = _calibrated(scene, beside, READY_Q)
    jac = -cal.jacobian if wrong == "negated" else cal.jacobian[:, ::-1].copy()
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.005, 0.0))
    hand_start_m = scene.hand_position_m()  # evaluation only
    start_error_m = float(np.linalg.norm(scene.hand_relative_to_tool_m() - truth))
    config = FunnelConfig(epsilon=cal.epsilon)
    result = run_funnel(
        scene, beside, jacobian=jac, static=cal.static, mode="probe-gn", max_iterations=300,
        config=config,
    )  # fmt: skip
    assert not result.converged
    assert result.diverged
    assert result.stop is FunnelStop.DIVERGED and result.reason is not None, result.reason
    assert 0.0 < result.max_excursion_m <= config.max_excursion_m
    # ground truth: the hand stayed within the bound of where it started, and the end error
    # within the bound of the start error
    moved_m = float(np.linalg.norm(scene.hand_position_m() - hand_start_m))
    final_error_m = float(np.linalg.norm(scene.hand_relative_to_tool_m() - truth))
    assert moved_m <= config.max_excursion_m
    assert final_error_m <= start_error_m + config.max_excursion_m
    assert result.iterations < 100
    scene.reset(q_arm=READY_Q)


def test_the_excursion_test_stops_a_funnel_before_the_step_that_would_pass_the_bound(
    scene: Scene, beside: ServoTarget
) -> None:
    cal = _calibrated(scene, beside, READY_Q)
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.005, 0.0))
    hand_start_m = scene.hand_position_m()  # evaluation only
    # a wrong J_v with the divergence test off: only the excursion bound can stop it
    config = FunnelConfig(epsilon=cal.epsilon, divergence_window=10**6, max_excursion_m=0.01)
    result = run_funnel(
        scene, beside, jacobian=-cal.jacobian, static=cal.static, mode="probe-gn",
        max_iterations=300, config=config,
    )  # fmt: skip
    assert result.diverged
    assert result.stop is FunnelStop.EXCURSION and result.reason is not None, result.reason
    assert result.max_excursion_m <= 0.01
    assert float(np.linalg.norm(scene.hand_position_m() - hand_start_m)) <= 0.01
    scene.reset(q_arm=READY_Q)


def test_a_converging_funnel_reports_its_excursion_and_did_not_diverge(
    scene: Scene, beside: ServoTarget
) -> None:
    cal = _calibrated(scene, beside, READY_Q)
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.0, 0.006))
    hand_start_m = scene.hand_position_m()
    result = run_funnel(
        scene, beside, jacobian=cal.jacobian, static=cal.static, mode="probe-gn",
        max_iterations=300, config=FunnelConfig(epsilon=cal.epsilon),
    )  # fmt: skip
    assert result.converged, result.reason
    assert not result.diverged
    # kinematic scene, exact encoders: the sensed excursion ends where the hand is
    moved_m = float(np.linalg.norm(scene.hand_position_m() - hand_start_m))
    assert moved_m <= result.max_excursion_m + 1e-9
    assert 0.002 < result.max_excursion_m < 0.02
    scene.reset(q_arm=READY_Q)


def test_the_epsilon_test_refuses_a_hand_off_the_moved_object(scene: Scene) -> None:
    """Regression: at pregrasp with the object 6 cm away, the object's keypoints were mostly
    hidden and the reference was taken from forearm keypoints the wrist probes alone had seen
    (their J_v rows looked static); the hand, compared with the arm, passed the ε-test at once."""
    ik = make_ik(scene)
    q_pre = hand_offset_q(scene, ik, READY_Q, 0.0, 0.07)
    target = observe_target(scene, q_pre)
    cal = _calibrated(scene, target, q_pre)
    scene.reset(object_offset_m=(0.0, -0.06), q_arm=q_pre)
    result = run_funnel(
        scene, target, jacobian=cal.jacobian, static=cal.static, mode="probe-gn",
        max_iterations=3, config=FunnelConfig(epsilon=cal.epsilon),
    )  # fmt: skip
    assert not result.converged
    scene.reset(q_arm=READY_Q)


def test_oracle_gn_converges_from_5_mm_beside_the_tool(scene: Scene, beside: ServoTarget) -> None:
    scene.reset(q_arm=READY_Q)
    truth = scene.hand_relative_to_tool_m()  # evaluation only
    ik = make_ik(scene)
    scene.reset(q_arm=hand_offset_q(scene, ik, READY_Q, 0.005, 0.0))
    result = run_funnel(scene, beside, mode="oracle-gn", max_iterations=40)
    assert result.converged, result.reason
    assert not any(r.probe for r in result.records)  # its probes are not iterations
    assert xy_error_m(scene, truth) < 0.003


def test_every_servo_mode_has_a_controller() -> None:
    assert set(CONTROLLERS) == set(ServoMode)
    for mode, make in CONTROLLERS.items():
        assert getattr(make, "mode", None) is mode


def test_bad_arguments_are_refused(scene: Scene, beside: ServoTarget) -> None:
    with pytest.raises(UnknownChoice, match="servo_mode: unknown 'surf'; known: oracle-gn, paper"):
        run_funnel(scene, beside, mode="surf")
    with pytest.raises(UnknownChoice, match="servo_mode"):
        jacobian_fits(np.zeros((3 * beside.size, 7)), beside, "surf")
    with pytest.raises(InvalidArgument, match="jacobian"):
        run_funnel(scene, beside, jacobian=np.zeros((3, 7)), mode="paper")
    with pytest.raises(InvalidArgument, match="static"):
        run_funnel(scene, beside, mode="probe-gn", static=np.zeros(3, bool))


@pytest.mark.parametrize(
    ("aspect", "offset_m"), [("hand-beside-tool", (0.006, 0.004)), ("pregrasp", (-0.003, 0.002))]
)
def test_probe_gn_servos_into_a_demonstrated_aspect_with_physics(
    sim_scene: Scene, demo: Demonstration, aspect: str, offset_m: tuple[float, float]
) -> None:
    observation = demo.aspect(aspect).observation
    q_aspect, truth = observation.joint_positions, observation.hand_pose_truth_m
    assert q_aspect is not None and truth is not None
    sim_scene.reset(q_arm=q_aspect)
    ik = make_ik(sim_scene)
    sim_scene.reset(q_arm=hand_offset_q(sim_scene, ik, q_aspect, *offset_m))
    start_error_m = xy_error_m(sim_scene, truth)
    result = run_funnel(sim_scene, observation, mode="probe-gn", max_iterations=300)
    assert result.converged, result.reason
    # the ε-test (residual at the 2 mm ring's median) admits up to ~3 mm (benchmarks/servo.py)
    assert xy_error_m(sim_scene, truth) < min(start_error_m, 0.004)


SEED = 3
PLAIN = FunnelConfig(contact_guard=False)


@pytest.fixture(scope="module")
def kinematic() -> Iterator[Scene]:
    with Scene(physics=False) as scene:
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
