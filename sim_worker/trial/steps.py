"""One step of a plan in the scene: a slide (open loop, then observed and filtered) or a funnel
(servoed into its aspect), each returning its record with the step's ground truth
(`monitor.StepMonitor`, read in evaluation only)."""

from __future__ import annotations

import dataclasses

import numpy as np

from planner import ServoMode
from sim_worker.errors import SimError
from sim_worker.servo import FunnelConfig, FunnelResult, jacobian_fits, run_funnel
from sim_worker.sim.robot import Robot
from sim_worker.trial.assets import TARGET_KEYPOINTS, ModelAssets
from sim_worker.trial.filters import AspectFilter
from sim_worker.trial.monitor import StepMonitor, errors_cm
from sim_worker.trial.result import FunnelRecord, SlideRecord, servo_rows
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import execute_slide
from sim_worker.trial.spec import PlannedStep, TrialSpec
from sim_worker.vision.figures import figure3_image
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import observe
from sim_worker.vision.target import ServoTarget, as_target


def _figure(target: ServoTarget, result: FunnelResult, which: str) -> np.ndarray | None:
    snap = result.start if which == "start" else result.final
    if snap is None or target.rgb is None:
        return None
    return figure3_image(target.rgb, snap.rgb, target.xy_px[snap.target_index], snap.current_xy_px)


def slide_step(
    robot: Robot,
    assets: ModelAssets,
    spec: TrialSpec,
    step: PlannedStep,
    index: int,
    current: str,
    aspect_filter: AspectFilter,
    self_filter: SelfFilter | None = None,
) -> tuple[SlideRecord, np.ndarray]:
    """Run one slide from aspect `current`, observe and filter. Returns its record and the hand
    position (3,) m right after it (the robot's forward kinematics)."""
    noise = spec.slide_noise_m(step.action)
    monitor = StepMonitor(robot.scene)
    with robot.watching(monitor):
        moved = execute_slide(
            robot,
            assets.model.action(step.action),
            noise_xy_m=noise,
            self_filter=self_filter,
            guarded=True,
        )
    hand_after_m = robot.hand_position_m()
    obs = observe(robot, with_truth=False)
    likelihoods = observation_likelihoods(as_target(obs, TARGET_KEYPOINTS), assets.targets)
    likely = aspect_filter.after_slide(current, step.action, likelihoods)
    error_xy_cm, error_cm = errors_cm(robot.scene, assets.truth_m(step.target))
    record = SlideRecord(
        index=index,
        action=step.action,
        planned_aspect=step.target,
        most_likely_aspect=likely,
        noise_xy_m=noise,
        error_xy_cm=error_xy_cm,
        error_cm=error_cm,
        max_contact_force_n=monitor.max_contact_force_n,
        tool_displacement_cm=monitor.tool_displacement_cm(),
        guard_stopped=moved.guard_stopped,
        guard_retries=moved.guard_retries,
    )
    return record, hand_after_m


def _funnel_jacobian(assets: ModelAssets, target: str, mode: ServoMode) -> np.ndarray | None:
    """The J_v a funnel into `target` starts from."""
    memorised = assets.jacobians.get(target)
    if mode != ServoMode.PAPER and target in assets.aspect_jacobians:
        # probe-gn: the J_v measured at the aspect itself. One measured where a converged run
        # ended is not it: the redundant arm ends in other wrist configurations, where J_v
        # differs, and its rows for the hand keypoints not matched there are zero.
        memorised = assets.aspect_jacobians[target]
    if not jacobian_fits(memorised, assets.targets[target], mode):
        return None  # learned in the other servo mode (another layout): start afresh
    return memorised


def funnel_step(
    robot: Robot,
    assets: ModelAssets,
    spec: TrialSpec,
    step: PlannedStep,
    index: int,
    rng: np.random.Generator,
) -> FunnelRecord:
    """Servo into `step.target`; memorise the J_v it learned in `assets`."""
    target = step.target
    servo_target = assets.targets.get(target)
    if servo_target is None:
        raise SimError(f"aspect {target!r} has no stored observation to servo to")
    assets.require_calibration(target)
    epsilon = assets.epsilons.get(target)
    scene = robot.scene
    truth_m = assets.truth_m(target)
    start_error_xy_cm, start_error_cm = errors_cm(scene, truth_m)
    monitor = StepMonitor(scene)
    with robot.watching(monitor):
        result = run_funnel(
            robot,
            servo_target,
            jacobian=_funnel_jacobian(assets, target, spec.servo_mode),
            mode=spec.servo_mode,
            max_iterations=spec.max_iterations,
            rng=rng,
            config=dataclasses.replace(FunnelConfig(), epsilon=epsilon) if epsilon else None,
            static=assets.static.get(target),
        )
    learned: np.ndarray | None = None
    paper = spec.servo_mode == ServoMode.PAPER
    if (result.converged or paper) and np.all(np.isfinite(result.jacobian)):
        # paper: what Broyden learned online, converged or not (the paper's memorisation);
        # probe-gn: the aspect's J_v, once it worked.
        learned = result.jacobian
        assets.jacobians[target] = result.jacobian
    error_xy_cm, error_cm = errors_cm(scene, truth_m)
    pictures = []
    for which in ("start", "final"):
        picture = _figure(servo_target, result, which)
        if picture is not None:
            label = "converged" if which == "final" and result.converged else which
            pictures.append((label, picture))
    return FunnelRecord(
        index=index,
        action=step.action,
        aspect=target,
        converged=bool(result.converged),
        iterations=int(result.iterations),
        reason=result.reason,
        stop=result.stop,
        error_xy_cm=error_xy_cm,
        records=servo_rows(result.records),
        learned_jacobian=learned,
        pictures=tuple(pictures),
        error_cm=error_cm,
        max_contact_force_n=monitor.max_contact_force_n,
        tool_displacement_cm=monitor.tool_displacement_cm(),
        start_error_cm=start_error_cm,
        start_error_xy_cm=start_error_xy_cm,
        max_excursion_cm=100.0 * monitor.max_excursion_m,
        # set by the servo's divergence and excursion stops
        diverged=bool(result.diverged),
        guard_stopped=bool(result.contact_stopped),
    )
