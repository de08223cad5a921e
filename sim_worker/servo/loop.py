"""The funnel: closed-loop keypoint visual servoing into a target aspect's ε-region.

The loop observes, asks the mode's controller for a joint step and moves the arm until the
controller's ε-test passes or a stop test fires: keypoints lost for `lost_patience` observations,
divergence of the controller's error (`safety.DivergenceWatch`), a step that would take the hand
beyond `max_excursion_m` from where the funnel started (forward kinematics of the sensed joints,
checked before the step is made), a contact (below), or the iteration cap. A funnel that fails
thus stops near where it started instead of running away.
Servo steps use `scene.move_joints` (kinematic when the scene was built with physics=False), each
step added to the last command (`command.JointCommand`), so the arm's tracking error does not
accumulate. On a robot with a forearm load cell (`LoadCellScene`) every step is a guarded move, as
a real arm's contact monitor would make it, against one tare taken before the funnel moves: when
the cell trips, the step is undone (the last command again) and the funnel stops with a
contact stop instead of pushing on. The stop tests themselves are `stops`; every stop is typed
(`FunnelResult.stop`) beside its reason in words.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from planner import ServoMode
from planner.enums import FunnelStop
from sim_worker.errors import InvalidArgument
from sim_worker.servo.command import JointCommand
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.controller import Controller, ControllerSetup, Proposal
from sim_worker.servo.jacobian_layout import check_jacobian
from sim_worker.servo.modes import parse_servo_mode
from sim_worker.servo.observer import Frame, Observer, SceneLike, Snapshot
from sim_worker.servo.oracle import OracleGnController
from sim_worker.servo.paper import PaperController
from sim_worker.servo.probe_gn import ProbeGnController
from sim_worker.servo.result import FunnelResult, IterationRecord
from sim_worker.servo.safety import DivergenceWatch, excursion_m
from sim_worker.servo.stops import (
    LostKeypoints,
    Stop,
    contact,
    diverged,
    divergence_watch,
    excursion,
    iteration_cap,
    potential_not_finite,
)
from sim_worker.servo.target_error import full_potential
from sim_worker.vision.target import ServoTarget, as_target

CONTROLLERS: Mapping[ServoMode, Callable[[ControllerSetup], Controller]] = {
    ServoMode.PAPER: PaperController,
    ServoMode.PROBE_GN: ProbeGnController,
    ServoMode.ORACLE_GN: OracleGnController,
}


@runtime_checkable
class LoadCellScene(Protocol):
    """A scene that can make a guarded move (sim_worker.sim.robot.Robot)."""

    @property
    def has_load_cell(self) -> bool: ...

    def tare_load_cell(self) -> np.ndarray: ...

    def move_joints_guarded(
        self, q_target: np.ndarray, *, tare_n: np.ndarray | None = ...
    ) -> tuple[np.ndarray, bool]: ...


def _load_cell(scene: SceneLike, cfg: FunnelConfig) -> LoadCellScene | None:
    """The scene when the funnel's steps are guarded moves (a robot whose arm has the load
    cell), else None."""
    if cfg.contact_guard and isinstance(scene, LoadCellScene) and scene.has_load_cell:
        return scene
    return None


class _RunLog:
    """A run's records and control time, and the FunnelResult made from them."""

    def __init__(self, controller: Controller, observer: Observer) -> None:
        self.controller = controller
        self.observer = observer
        self.records: list[IterationRecord] = []
        self.control_s = 0.0
        self.t0_s = time.perf_counter()
        self.max_excursion_m = 0.0

    def add(
        self, frame: Frame, potential: float, residual_px: float, step_rad: float, probe: bool
    ) -> None:
        self.records.append(
            IterationRecord(
                iteration=len(self.records),
                potential=potential,
                residual_px=residual_px,
                matched=frame.matched,
                step_norm_rad=step_rad,
                elapsed_s=time.perf_counter() - self.t0_s,
                probe=probe,
            )
        )

    def timed(self, t0_s: float, observing_s: float) -> None:
        """Count the time since t0_s as control time, less what was spent observing."""
        self.control_s += time.perf_counter() - t0_s - (self.observer.busy_s - observing_s)

    def result(self, stop: Stop | None, start: Frame, last: Frame) -> FunnelResult:
        """The run's result; stop None: it converged."""
        count = max(self.observer.count, 1)
        kind = FunnelStop.CONVERGED if stop is None else stop.kind
        return FunnelResult(
            converged=stop is None,
            iterations=len(self.records),
            records=tuple(self.records),
            jacobian=self.controller.jacobian,
            reason=None if stop is None else stop.detail,
            mode=self.controller.mode,
            start=Snapshot.of(start),
            final=Snapshot.of(last),
            timings_ms={
                "render": 1e3 * self.observer.render_s / count,
                "features": 1e3 * self.observer.features_s / count,
                "control": 1e3 * self.control_s / max(len(self.records), 1),
            },
            static=self.controller.static,
            stop=kind,
            diverged=kind in (FunnelStop.DIVERGED, FunnelStop.EXCURSION),
            max_excursion_m=self.max_excursion_m,
            contact_stopped=kind is FunnelStop.CONTACT,
        )


def run_funnel(
    scene: SceneLike,
    target: ServoTarget | Any,
    jacobian: np.ndarray | None = None,
    mode: ServoMode | str = ServoMode.PAPER,
    max_iterations: int = 1000,
    rng: np.random.Generator | None = None,
    config: FunnelConfig | None = None,
    detect_kwargs: dict[str, Any] | None = None,
    static: np.ndarray | None = None,
) -> FunnelResult:
    """Servo the arm until the observation is in the target aspect's ε-region.

    target: a ServoTarget or an Observation. mode: a ServoMode or its value. jacobian: a memorised
    J_v for this aspect and mode ((3 T, 7) for paper, (4 T, 7) otherwise), or None (paper: random
    from `rng`; probe-gn: probe moves). static (T,) bool: the aspect's target keypoints measured
    not to move with the arm (`calibrate_epsilon` measures them at the aspect), the reference of
    the Gauss-Newton modes' relative residual; None: those the probe moves at the start show.
    probe-gn refuses a memorised J_v without `static`. Returns within max_iterations
    observations (probe moves included), never hangs; `stop` and `reason` say why it stopped
    unconverged.
    """
    servo_mode = parse_servo_mode(mode)
    if max_iterations < 1:
        raise InvalidArgument("max_iterations", max_iterations, "a whole number >= 1")
    target = as_target(target)
    if target.size < 2:
        raise InvalidArgument("target keypoints", target.size, "at least 2")
    cfg = config if config is not None else FunnelConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    observer = Observer(scene, target, cfg, detect_kwargs or {}, cfg.max_matched_for(servo_mode))
    q = np.asarray(scene.joint_positions(), np.float64).copy()
    n = q.shape[0]
    check_jacobian(jacobian, servo_mode, target, n)
    if static is not None and np.shape(static) != (target.size,):
        raise InvalidArgument("static", f"shape {np.shape(static)}", f"shape ({target.size},)")
    controller = CONTROLLERS[servo_mode](
        ControllerSetup(scene, observer, cfg, n, jacobian, static, rng)
    )
    log = _RunLog(controller, observer)
    q_start = q.copy()
    # One tare for the whole funnel, the arm at rest before it moves: a contact that grows over
    # several steps is not tared away at each one.
    load_cell = _load_cell(scene, cfg)
    tare_n = load_cell.tare_load_cell() if load_cell is not None else None

    frame = observer.observe()
    start = frame
    t0, observing = time.perf_counter(), observer.busy_s
    opening = controller.start(frame, q, max_iterations)
    log.timed(t0, observing)
    if opening.refusal is not None:
        return log.result(opening.refusal, start, frame)
    for seen, step_norm in opening.observations:
        log.add(seen, full_potential(seen, observer.target_v), np.nan, step_norm, probe=True)
    if opening.observations:
        q = np.asarray(scene.joint_positions(), np.float64).copy()
        frame = opening.observations[-1][0]
    servo = _Servo(scene, controller, log, cfg, servo_mode, max_iterations, (load_cell, tare_n))
    return servo.run(start, frame, q_start, q)


class _Servo:
    """The servo loop after the controller's opening: observe, learn, propose, the stop tests
    (`stops`), the step; one per run. guard: the load-cell scene and its tare when the steps are
    guarded moves, else (None, None)."""

    def __init__(
        self,
        scene: SceneLike,
        controller: Controller,
        log: _RunLog,
        cfg: FunnelConfig,
        mode: ServoMode,
        max_iterations: int,
        guard: tuple[LoadCellScene | None, np.ndarray | None],
    ) -> None:
        self.scene = scene
        self.controller = controller
        self.log = log
        self.cfg = cfg
        self.mode = mode
        self.max_iterations = max_iterations
        self.load_cell, self.tare_n = guard
        self.hand_start_m = np.full(3, np.nan)  # set when the loop starts

    def run(self, start: Frame, frame: Frame, q_start: np.ndarray, q: np.ndarray) -> FunnelResult:
        """Servo from `frame` at joints q (rad), the funnel having started at q_start (rad)."""
        cfg, log, controller, observer = self.cfg, self.log, self.controller, self.log.observer
        # the probe moves' commands are the controller's: the funnel's own start at the sensed
        # joints
        command = JointCommand(q, cfg.max_command_lead_rad)
        self.hand_start_m = self.scene.hand_position_from_joints_m(q_start)
        log.max_excursion_m = self._away_m(q)
        watch = divergence_watch(self.mode, cfg)
        lost = LostKeypoints(cfg.min_matched, cfg.lost_patience)
        previous: Frame | None = None
        previous_q = q
        while True:
            k = frame.matched
            stop = lost.update(k)
            if stop is not None:
                return log.result(stop, start, frame)
            t0, observing = time.perf_counter(), observer.busy_s
            if previous is not None:
                controller.learn(previous, frame, q - previous_q)
            phi = full_potential(frame, observer.target_v) if k >= 2 else float("inf")
            stop = potential_not_finite(phi, k)
            if stop is not None:
                return log.result(stop, start, frame)
            proposal = controller.propose(frame, q, phi)
            log.timed(t0, observing)
            if not proposal.converged:  # a refusal never converged
                stop = proposal.refusal or self._before_step(watch, proposal, k, q)
            if proposal.converged or stop is not None:
                log.add(frame, phi, proposal.residual_px, 0.0, probe=False)
                return log.result(stop, start, frame)
            previous, previous_q = frame, q
            q, stopped = self._step(command, q, proposal.step_rad)
            log.max_excursion_m = max(log.max_excursion_m, self._away_m(q))
            log.add(frame, phi, proposal.residual_px, float(np.linalg.norm(q - previous_q)), False)
            if stopped:
                stop = contact(len(log.records), self._away_m(q))
                return log.result(stop, start, observer.observe())
            frame = observer.observe()

    def _away_m(self, q: np.ndarray) -> float:
        """The hand's distance (m) at joints q from where the funnel started."""
        return excursion_m(self.scene.hand_position_from_joints_m(q), self.hand_start_m)

    def _before_step(
        self, watch: DivergenceWatch, proposal: Proposal, matched: int, q: np.ndarray
    ) -> Stop | None:
        """The stop tests of a proposed step, in order: divergence, the iteration cap, the
        excursion the step would make (forward kinematics of q + step, before moving)."""
        name = self.controller.error_name
        stop = diverged(watch, proposal.error, matched, self.cfg.min_matched, name)
        if stop is None:
            stop = iteration_cap(len(self.log.records), self.max_iterations)
        if stop is None:
            stop = excursion(self._away_m(q + proposal.step_rad), self.cfg.max_excursion_m)
        return stop

    def _step(
        self, command: JointCommand, q: np.ndarray, step_rad: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """Make the step (rad) from joints q: the sensed joints after it, and whether the load
        cell stopped it (then undone: the command before the step, the way the hand came)."""
        if not np.any(step_rad):
            # hold: no command at all, since commanding the sensed joints again would let a
            # position-controlled arm sag by its tracking error at every held frame
            return q, False
        q_command = command.after(q, step_rad)
        if self.load_cell is None:
            return np.asarray(self.scene.move_joints(q_command), np.float64), False
        q_moved, stopped = self.load_cell.move_joints_guarded(q_command, tare_n=self.tare_n)
        if stopped:
            q_moved = self.scene.move_joints(q_command - step_rad)
        return np.asarray(q_moved, np.float64), stopped
