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
"contact: ..." reason instead of pushing on.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from planner import ServoMode
from sim_worker.errors import InvalidArgument
from sim_worker.servo.command import JointCommand
from sim_worker.servo.config import FunnelConfig
from sim_worker.servo.controller import Controller, ControllerSetup
from sim_worker.servo.jacobian_layout import check_jacobian
from sim_worker.servo.modes import parse_servo_mode
from sim_worker.servo.observer import Frame, Observer, SceneLike, Snapshot
from sim_worker.servo.oracle import OracleGnController
from sim_worker.servo.paper import PaperController
from sim_worker.servo.probe_gn import ProbeGnController
from sim_worker.servo.result import FunnelResult, IterationRecord
from sim_worker.servo.safety import DivergenceWatch, excursion_m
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
        self.diverged = False
        self.contact_stopped = False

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

    def result(self, reason: str | None, start: Frame, last: Frame) -> FunnelResult:
        count = max(self.observer.count, 1)
        return FunnelResult(
            converged=reason is None,
            iterations=len(self.records),
            records=tuple(self.records),
            jacobian=self.controller.jacobian,
            reason=reason,
            mode=self.controller.mode,
            start=Snapshot.of(start),
            final=Snapshot.of(last),
            timings_ms={
                "render": 1e3 * self.observer.render_s / count,
                "features": 1e3 * self.observer.features_s / count,
                "control": 1e3 * self.control_s / max(len(self.records), 1),
            },
            static=self.controller.static,
            diverged=self.diverged,
            max_excursion_m=self.max_excursion_m,
            contact_stopped=self.contact_stopped,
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
    observations (probe moves included), never hangs; `reason` says why it stopped unconverged.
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

    # the probe moves' commands are the controller's: the funnel's own start at the sensed joints
    command = JointCommand(q, cfg.max_command_lead_rad)
    hand_start_m = scene.hand_position_from_joints_m(q_start)
    log.max_excursion_m = excursion_m(scene.hand_position_from_joints_m(q), hand_start_m)
    if servo_mode is ServoMode.PAPER:
        # the potential is a squared distance (px^2): the same growth of a distance is factor^2
        watch = DivergenceWatch(
            cfg.divergence_window, cfg.divergence_factor**2, cfg.epsilon.potential
        )
    else:
        watch = DivergenceWatch(
            cfg.divergence_window, cfg.divergence_factor, cfg.epsilon.residual_px
        )
    previous: Frame | None = None
    previous_q = q
    lost = 0
    while True:
        k = frame.matched
        if k < cfg.min_matched:
            lost += 1
            if lost >= cfg.lost_patience:
                if k == 0:
                    return log.result("lost all keypoints", start, frame)
                return log.result(f"lost keypoints: {k} matched < {cfg.min_matched}", start, frame)
        else:
            lost = 0
        t0, observing = time.perf_counter(), observer.busy_s
        if previous is not None:
            controller.learn(previous, frame, q - previous_q)
        phi = full_potential(frame, observer.target_v) if k >= 2 else float("inf")
        if not np.isfinite(phi) and k >= 2:
            return log.result("potential is not finite", start, frame)
        proposal = controller.propose(frame, q, phi)
        log.timed(t0, observing)
        if proposal.converged or proposal.refusal is not None:  # a refusal never converged
            log.add(frame, phi, proposal.residual_px, 0.0, probe=False)
            return log.result(proposal.refusal, start, frame)
        growth = watch.update(proposal.error) if k >= cfg.min_matched else None
        if growth is not None:
            log.add(frame, phi, proposal.residual_px, 0.0, probe=False)
            log.diverged = True
            return log.result(f"diverged: {controller.error_name} {growth}", start, frame)
        if len(log.records) >= max_iterations - 1:
            log.add(frame, phi, proposal.residual_px, 0.0, probe=False)
            return log.result(f"not converged within {max_iterations} iterations", start, frame)
        q_next = q + proposal.step_rad
        reach_m = excursion_m(scene.hand_position_from_joints_m(q_next), hand_start_m)
        if reach_m > cfg.max_excursion_m:
            log.add(frame, phi, proposal.residual_px, 0.0, probe=False)
            log.diverged = True
            return log.result(
                f"excursion: the next step would take the hand {100.0 * reach_m:.2f} cm from "
                f"where the funnel started > {100.0 * cfg.max_excursion_m:.2f} cm",
                start,
                frame,
            )
        previous, previous_q = frame, q
        stopped = False
        if np.any(proposal.step_rad):
            q_command = command.after(q, proposal.step_rad)
            if load_cell is not None:
                q, stopped = load_cell.move_joints_guarded(q_command, tare_n=tare_n)
                if stopped:
                    # back off: the command before the step, the way the hand came (free)
                    q = scene.move_joints(q_command - proposal.step_rad)
            else:
                q = scene.move_joints(q_command)
            q = np.asarray(q, np.float64)
        # else hold: no command at all, since commanding the sensed joints again would let a
        # position-controlled arm sag by its tracking error at every held frame
        log.max_excursion_m = max(
            log.max_excursion_m,
            excursion_m(scene.hand_position_from_joints_m(q), hand_start_m),
        )
        log.add(frame, phi, proposal.residual_px, float(np.linalg.norm(q - previous_q)), False)
        if stopped:
            log.contact_stopped = True
            away_m = excursion_m(scene.hand_position_from_joints_m(q), hand_start_m)
            return log.result(
                f"contact: the load cell stopped step {len(log.records)}, which was undone "
                f"(the hand {100.0 * away_m:.2f} cm from where the funnel started)",
                start,
                observer.observe(),
            )
        frame = observer.observe()
