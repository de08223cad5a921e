"""Execute one trial: a plan's slides and funnels in the MuJoCo scene (the paper, section 5).

For every slide: run it open loop (with the trial's kinematic noise on its target), observe,
and let the Bayesian filter (the trial's one belief, predicted with a slip so an off-plan landing
can be seen) pick the most likely post-slide aspect from likelihoods of the observation under
every aspect. That aspect is where the slide landed, reported as its edge outcome whatever the
next steps do. When it is not the planned aspect (closed-loop structures only), the executor
first funnels into it when it has a funnel, then plans from there, at most MAX_REPLANS times;
a trial with `replan` false runs its plan as planned instead (a post-slide region-of-attraction
cell, which measures the next funnel from wherever the slide left the hand).
For every funnel: servo into the aspect's ε-region with the aspect's visuomotor Jacobian (paper
mode: the memorised one, learned further; probe-gn: the one measured at the aspect when the
model was built) and post it back when the funnel converged. A cloud-centre slide measures the
object's cloud without the robot's own arm (its self-filter, by forward kinematics of its
encoders); a hand-relative slide, from where the hand is.

The trial runs in the world its noise profile names (`world_for`), with the robot using only what
it senses (sim_worker.sim.robot.Robot: encoders, noisy frames, the camera pose it believes). The
scene is guarded for the whole trial: ground truth is read only inside `scene.evaluation()`, to
report errors, contact forces, the tool's displacement and the funnels' excursions, never to
decide.
"""

from __future__ import annotations

import dataclasses
import threading
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import planner
from planner import ActionKind, ObjectModel, ServoMode
from planner.contract import ModelOut, TrialResultIn
from planner.enums import Controller
from planner.objects import ObjectSpec, library_names, load_object, object_from_wire
from planner.paper import (
    START_SETUP_CONTACT_FORCE_MAX_N,
    START_SETUP_TOOL_DISPLACEMENT_MAX_CM,
    START_UNREACHABLE,
)
from sim_worker.errors import (
    InvalidArgument,
    LeaseLost,
    ServiceRejected,
    ServiceUnavailable,
    SimError,
)
from sim_worker.remote.client import ServiceClient
from sim_worker.servo import FunnelConfig, FunnelResult, jacobian_fits, run_funnel
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import DEFAULT_OBJECT, Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import (
    TARGET_KEYPOINTS,
    ModelAssets,
    assets_from_observations,
    fetch_calibrations,
)
from sim_worker.trial.filters import AspectFilter, ServiceFilter
from sim_worker.trial.result import (
    EdgeOutcome,
    FunnelRecord,
    SlideRecord,
    StepRecord,
    TrialRecord,
    result_body,
    servo_rows,
)
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import SlideFailed, execute_slide, slide_offset_m
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_of
from sim_worker.vision.figures import figure3_image
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import Observation, observe
from sim_worker.vision.target import ServoTarget, as_target

Log = Callable[[str], None]
#: Replans after off-plan landings a trial may make before it gives up: a plan of the library's
#: length (two slides) recovers from one mislanding per slide with one to spare, and a slide
#: that keeps landing elsewhere (a systematic error) stops after a few tries, not a lease.
MAX_REPLANS = 3
#: A displaced start is set up by straight hand moves of at most this length, m.
SETUP_STEP_M = 0.01


class TrialAbandoned(SimError):
    """The lease went to another worker while this one was running the trial."""


class Replanner(Protocol):
    """A plan's steps from `start` to the trial's goal."""

    def __call__(self, start: str) -> Sequence[PlannedStep]: ...


@dataclasses.dataclass(frozen=True, slots=True)
class PendingSlide:
    """A slide that landed in `landed_in` (the belief's), whose error the next funnel into that
    aspect measures."""

    step: PlannedStep
    landed_in: str
    hand_after_m: np.ndarray  # (3,) m, the robot's forward kinematics

    def outcome(self, converged: bool = False, hand_now_m: np.ndarray | None = None) -> EdgeOutcome:
        """The slide's edge outcome; with `hand_now_m` (where a converged funnel into
        `landed_in` left the hand), how far that funnel moved it: what the slide missed by."""
        error_m = None
        if converged and hand_now_m is not None:
            error_m = float(np.linalg.norm((hand_now_m - self.hand_after_m)[:2]))
        s = self.step
        return EdgeOutcome(s.source, s.target, s.action, self.landed_in, converged, error_m)


def _finite_or_none(value: float) -> float | None:
    return value if np.isfinite(value) else None


def _errors_cm(scene: Scene, truth_m: np.ndarray | None) -> tuple[float | None, float | None]:
    """The hand's X-Y and 3-D distances (cm) from a demonstrated pose relative to the tool
    (ground truth, read in evaluation); None without a demonstrated pose."""
    if truth_m is None:
        return None, None
    with scene.evaluation():
        delta = scene.hand_relative_to_tool_m() - np.asarray(truth_m, float)
    return (
        _finite_or_none(float(np.linalg.norm(delta[:2]) * 100.0)),
        _finite_or_none(float(np.linalg.norm(delta) * 100.0)),
    )


class StepMonitor:
    """The ground truth of one step, read in evaluation after each of the robot's moves: the
    largest robot-vs-world contact force and the hand's largest distance from where the step
    started (a funnel moves many times)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.max_contact_force_n = 0.0
        self.max_excursion_m = 0.0
        with scene.evaluation():
            self._start_hand_m = scene.hand_position_m()

    def __call__(self) -> None:
        with self.scene.evaluation():
            force_n = self.scene.last_move.max_contact_force_n
            hand_m = self.scene.hand_position_m()
        self.max_contact_force_n = max(self.max_contact_force_n, float(force_n))
        excursion_m = float(np.linalg.norm(hand_m - self._start_hand_m))
        self.max_excursion_m = max(self.max_excursion_m, excursion_m)

    def tool_displacement_cm(self) -> float:
        with self.scene.evaluation():
            return self.scene.tool_displacement_cm()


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
    error_xy_cm, error_cm = _errors_cm(robot.scene, assets.truth_m(step.target))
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
    start_error_xy_cm, start_error_cm = _errors_cm(scene, truth_m)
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
    error_xy_cm, error_cm = _errors_cm(scene, truth_m)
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


def _check_assets(assets: ModelAssets, spec: TrialSpec) -> None:
    funnel_targets = {s.target for s in spec.steps if s.kind == ActionKind.FUNNEL}
    missing = sorted(funnel_targets - set(assets.targets))
    if missing:
        raise SimError(
            f"aspect(s) {', '.join(missing)} have no stored observation to servo to; store one "
            "with PUT /models/{id}/aspects/{aspect}/observation (atg-worker demo-build does)"
        )
    if not assets.targets and any(s.kind == ActionKind.SLIDE for s in spec.steps):
        raise SimError("no aspect of the model has a stored observation for the Bayesian filter")


def execute_plan(
    scene: Scene,
    assets: ModelAssets,
    spec: TrialSpec,
    aspect_filter: AspectFilter,
    replan: Replanner,
    stop: threading.Event | None = None,
    log: Log | None = None,
) -> TrialRecord:
    """Run the plan in the scene, step by step, replanning where a slide lands elsewhere.

    The scene must be of the world the spec's noise profile names. The trial's errors are drawn
    from its seed; the robot senses and acts through a Robot; the scene is guarded throughout.
    """
    profile = spec.noise_profile
    world = world_for(profile)
    if scene.world != world:
        raise InvalidArgument(
            "scene.world", scene.world, f"{world!r} for the {profile.name} noise profile"
        )
    _check_assets(assets, spec)
    errors = draw_trial_errors(profile, spec.seed, joint_count=len(scene.arm_joint_names))
    start_obs = assets.observations.get(spec.start)
    q_start = start_obs.joint_positions if start_obs is not None else None
    scene.reset(
        object_offset_m=spec.object_offset_m,
        q_arm=q_start,
        stand_jitter_m=errors.tool_xy_jitter_m,
        stand_yaw_rad=errors.tool_yaw_jitter_rad,
    )
    refused = _unphysical_start(scene, spec)
    if refused is not None:
        return TrialRecord.unreachable_start(refused)
    robot = Robot(scene, profile, errors)
    with scene.guarded():
        return run_steps(robot, assets, spec, aspect_filter, replan, stop, log)


def _unphysical_start(scene: Scene, spec: TrialSpec) -> str | None:
    """Why the trial's start state cannot be set up in this world, or None.

    A start that puts the hand into the tool (a stand moved onto the hand parked at its aspect)
    is not a state a robot can be in: the contact world's reset pushes the tool, tilts it in its
    stand or throws it out. By the rule of the displaced starts (`_set_up_displaced_start`), a
    reset that moved the tool or pressed on something did not reach a state of the grid (the
    hand relative to a tool at rest). Judging the set-up is the experiment's business, not the
    robot's, so it reads the scene.
    """
    with scene.evaluation():
        out = scene.tool_out_of_stand()
        moved_cm = scene.tool_displacement_cm()
        force_n = scene.last_move.max_contact_force_n
    where = f"(object offset {list(spec.object_offset_m)} m at {spec.start!r})"
    if out:
        return (
            f"{START_UNREACHABLE}the start state puts the hand into the tool {where}: the reset "
            f"knocked the tool out of its stand ({force_n:.0f} N)"
        )
    disturbed = _set_up_disturbance(moved_cm, force_n)
    if disturbed is None:
        return None
    return (
        f"{START_UNREACHABLE}the start state puts the hand into the tool {where}: the reset "
        f"{disturbed}"
    )


def _set_up_disturbance(moved_cm: float, force_n: float) -> str | None:
    """How a start's set-up disturbed the tool beyond what a state of the grid allows (it moved
    the tool more than START_SETUP_TOOL_DISPLACEMENT_MAX_CM or pressed with more than
    START_SETUP_CONTACT_FORCE_MAX_N), or None."""
    if (
        moved_cm <= START_SETUP_TOOL_DISPLACEMENT_MAX_CM
        and force_n <= START_SETUP_CONTACT_FORCE_MAX_N
    ):
        return None
    return (
        f"moved the tool {moved_cm:.2f} cm with a contact force of {force_n:.0f} N "
        f"(allowed: {START_SETUP_TOOL_DISPLACEMENT_MAX_CM} cm, "
        f"{START_SETUP_CONTACT_FORCE_MAX_N:.0f} N)"
    )


def run_steps(
    robot: Robot,
    assets: ModelAssets,
    spec: TrialSpec,
    aspect_filter: AspectFilter,
    replan: Replanner,
    stop: threading.Event | None,
    log: Log | None,
) -> TrialRecord:
    """Execute spec's steps on robot with assets' model: slides, funnels, landings through
    aspect_filter and replans through replan, until the goal, a failure or stop is set."""
    say = log or (lambda _line: None)
    model = assets.model
    scene = robot.scene
    rng = np.random.default_rng(spec.seed)
    if any(spec.start_offset_m):
        unreachable = _set_up_displaced_start(robot, model, spec)
        if unreachable is not None:
            say(f"  {unreachable}")
            return TrialRecord.unreachable_start(unreachable)

    records: list[StepRecord] = []
    failures: list[str] = []
    outcomes: list[EdgeOutcome] = []
    queue = list(spec.steps)
    if spec.closed_loop and model.aspect(spec.start).roa_radius_m > 0.0:
        # funnel-slide-funnel opens with a funnel when the robot starts inside a region of
        # attraction (the region-of-attraction experiments start displaced from the aspect).
        queue.insert(0, _opening_funnel(model, spec.start))
    current = spec.start
    replans = 0
    pending: PendingSlide | None = None
    # The robot's own body, from its nominal kinematic model (posed by its encoders per slide).
    self_filter = SelfFilter(scene.ik.model, scene.ik.qpos_index)

    while queue:
        if stop is not None and stop.is_set():
            raise TrialAbandoned("the lease was lost")
        step = queue.pop(0)
        index = len(records)
        if step.kind == ActionKind.SLIDE:
            if pending is not None:  # no funnel measured the slide before this one
                outcomes.append(pending.outcome())
                pending = None
            try:
                slide, hand_after_m = slide_step(
                    robot, assets, spec, step, index, current, aspect_filter, self_filter
                )
            except SlideFailed as exc:
                # An unreachable target is an outcome of the trial (its noise or its sensing
                # put the target out of reach), reported like any other failed step.
                failures.append(str(exc))
                say(f"  step {index}: {exc}")
                break
            say(
                f"  step {index}: slide {step.action} "
                f"(noise {np.round(slide.noise_xy_m, 4).tolist()} m) "
                f"-> most likely aspect {slide.most_likely_aspect}"
            )
            current = slide.most_likely_aspect
            pending = PendingSlide(step, current, hand_after_m)
            if spec.closed_loop and spec.replan and not slide.landed_as_planned:
                if replans >= MAX_REPLANS:
                    records.append(slide)
                    failures.append(f"gave up after {MAX_REPLANS} replans (at {current})")
                    break
                replans += 1
                say(f"  replanning from {current} (planned {step.target})")
                slide = dataclasses.replace(slide, replanned=True)
                queue = _recovery(assets, current, replan(current))
            records.append(slide)
            continue

        funnel = funnel_step(robot, assets, spec, step, index, rng)
        obs = observe(robot, with_truth=False)
        likelihoods = observation_likelihoods(as_target(obs, TARGET_KEYPOINTS), assets.targets)
        believed = aspect_filter.after_funnel(funnel.aspect, step.action, likelihoods)
        funnel = dataclasses.replace(funnel, most_likely_aspect=believed)
        if pending is not None:
            into_landing = funnel.aspect == pending.landed_in
            outcomes.append(
                pending.outcome(funnel.converged, robot.hand_position_m())
                if into_landing
                else pending.outcome()
            )
            pending = None
        if not funnel.converged:
            failures.append(f"funnel into {funnel.aspect} did not converge: {funnel.reason}")
        say(
            f"  step {index}: funnel into {funnel.aspect}: "
            + ("converged" if funnel.converged else f"did not converge ({funnel.reason})")
            + f" in {funnel.iterations} iterations"
        )
        records.append(funnel)
        current = funnel.aspect
    if pending is not None:
        outcomes.append(pending.outcome())

    reached = current == spec.goal
    if not reached and not failures:
        failures.append(f"ended at {current}, not at the goal {spec.goal}")
    final_error_xy_cm, _ = _errors_cm(scene, assets.truth_m(spec.goal))
    with scene.evaluation():
        out_of_stand = scene.tool_out_of_stand()
    return TrialRecord(
        steps=tuple(records),
        failures=tuple(failures),
        reached_goal=reached,
        final_error_xy_cm=final_error_xy_cm,
        noise_profile=spec.noise_profile.name,
        tool_out_of_stand=out_of_stand,
        edge_outcomes=tuple(outcomes),
        max_replans=MAX_REPLANS,
    )


def _recovery(
    assets: ModelAssets, landed_in: str, plan: Sequence[PlannedStep]
) -> list[PlannedStep]:
    """The steps after an off-plan landing in `landed_in`: first a funnel into it when it has
    one (a region of attraction and a stored view to servo to), so the plan from there starts
    where the hand is, then the plan from there."""
    steps = list(plan)
    model = assets.model
    if model.aspect(landed_in).roa_radius_m <= 0.0 or landed_in not in assets.targets:
        return steps
    if steps and steps[0].kind == ActionKind.FUNNEL and steps[0].target == landed_in:
        return steps
    return [_opening_funnel(model, landed_in), *steps]


def _opening_funnel(model: ObjectModel, aspect: str) -> PlannedStep:
    funnels = [a.name for a in model.actions if a.kind == ActionKind.FUNNEL]
    return PlannedStep(ActionKind.FUNNEL, funnels[0] if funnels else "servo", aspect, aspect)


def _back_out_m(model: ObjectModel, aspect: str) -> np.ndarray:
    """How far (3,) m the hand backs out of `aspect` before moving over: the demonstrated
    approach reversed (the offset of a hand-relative slide into it), zero when none enters it."""
    for edge in model.edges:
        action = model.action(edge.action)
        if (
            edge.target == aspect
            and edge.source != aspect
            and action.kind == ActionKind.SLIDE
            and action.controller == Controller.RELATIVE_TO_HAND
        ):
            return -slide_offset_m(action)
    return np.zeros(3)


def _straight_legs(start_m: np.ndarray, waypoints_m: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The hand targets (3,) m of straight lines start -> each waypoint in turn, every
    SETUP_STEP_M at most."""
    targets: list[np.ndarray] = []
    here = start_m
    for end in waypoints_m:
        steps = max(1, int(np.ceil(float(np.linalg.norm(end - here)) / SETUP_STEP_M)))
        targets.extend(here + (end - here) * (k / steps) for k in range(1, steps + 1))
        here = end
    return targets


def _displace_hand(robot: Robot, offset_xy_m: Sequence[float], back_out_m: np.ndarray) -> None:
    """Move the hand by (dx, dy) m in the table plane from where the robot believes it is,
    orientation kept, the way a robot gets there: back out along `back_out_m`, move over, and
    come in along the same approach (one move when back_out_m is zero)."""
    dx, dy = (float(v) for v in offset_xy_m)
    start_m = robot.hand_position_m()
    rotation = robot.hand_rotation()
    goal_m = start_m + np.array([dx, dy, 0.0])
    if np.any(back_out_m):
        targets = _straight_legs(start_m, [start_m + back_out_m, goal_m + back_out_m, goal_m])
    else:
        targets = [goal_m]
    q = robot.joint_positions()
    for target in targets:
        ik = robot.solve_ik(target, rotation, q)
        if ik.position_error_m > 1e-3:
            raise SimError(
                f"noise.start_offset_m: the hand cannot be displaced by {[dx, dy]} m "
                f"(IK residual {ik.position_error_m * 1e3:.1f} mm at "
                f"{np.round(target, 4).tolist()} m)"
            )
        q = ik.q
        robot.move_joints(q)


def _set_up_displaced_start(robot: Robot, model: ObjectModel, spec: TrialSpec) -> str | None:
    """Displace the hand by the trial's start offset (`_displace_hand`); why that start is not
    reachable, or None.

    A set-up that moved the tool or pressed on something did not reach a state of the grid
    (the hand relative to a tool at rest), nor did one the arm cannot reach by IK: the trial is
    then not a case of the funnel (planner.paper.START_UNREACHABLE). Judging
    the set-up is the experiment's business, not the robot's, so it reads the scene.
    """
    scene = robot.scene
    monitor = StepMonitor(scene)
    try:
        with robot.watching(monitor):
            _displace_hand(robot, spec.start_offset_m, _back_out_m(model, spec.start))
    except SimError as exc:  # no arm configuration reaches it
        return f"{START_UNREACHABLE}{exc}"
    disturbed = _set_up_disturbance(monitor.tool_displacement_cm(), monitor.max_contact_force_n)
    if disturbed is None:
        return None
    return (
        f"{START_UNREACHABLE}setting up the start offset {list(spec.start_offset_m)} m at "
        f"{spec.start!r} {disturbed}"
    )


class TrialExecutor:
    """Runs claimed trials for `atg-worker run`: one Scene per world in this process (built when
    a trial first needs it, rebuilt when a trial needs another object, reset per trial), assets
    cached per model.

    The scene's object is the trial's `scene_object` (a library name) when it names one, else
    the model's own: its `object` spec (what demo-build posted), else the library object of the
    model's name, else the screwdriver (models posted before objects were specs)."""

    def __init__(
        self,
        client: ServiceClient,
        output_dir: str | Path = "atg-output",
        log: Log | None = None,
        scene: Scene | None = None,
    ) -> None:
        self.client = client
        self.output_dir = Path(output_dir)
        self.log = log or (lambda _line: None)
        self._scenes: dict[str, Scene] = {} if scene is None else {scene.world: scene}
        self._assets: dict[int, ModelAssets] = {}
        self._objects: dict[int, ObjectSpec] = {}

    def scene_for(self, world: str, obj: ObjectSpec | None = None) -> Scene:
        """This process's Scene of `world` ("ideal" or "contact") with `obj` (default: the
        screwdriver); a scene of another object is closed and rebuilt (one renderer each)."""
        obj = load_object(DEFAULT_OBJECT) if obj is None else obj
        scene = self._scenes.get(world)
        if scene is not None and scene.object_spec != obj:
            scene.close()
            scene = None
        if scene is None:
            scene = self._scenes[world] = Scene(world=world, object_spec=obj)
        return scene

    def object_for(self, model_id: int, body: ModelOut, spec: TrialSpec) -> ObjectSpec:
        """The object a trial's scene holds (see the class docstring)."""
        if spec.scene_object is not None:
            return load_object(spec.scene_object)
        if model_id not in self._objects:
            wire = body.object
            if wire is not None:
                obj = object_from_wire(wire, source=f"model {model_id}: object")
            elif body.name in library_names():
                obj = load_object(body.name)
            else:
                obj = load_object(DEFAULT_OBJECT)
            self._objects[model_id] = obj
        return self._objects[model_id]

    def _load(self, model_id: int) -> tuple[ModelAssets, ModelOut]:
        """The model (fetched every trial: its statistics change) and its aspects' observations
        and ε thresholds (fetched and calibrated once per model for this worker's lifetime),
        with the model's body."""
        body = self.client.get_model(model_id)
        model = planner.model_from_body(body)
        cached = self._assets.get(model_id)
        if cached is not None:
            cached.model = model
            return cached, body
        observations: dict[str, Observation] = {}
        for a in body.aspects:
            if a.has_observation:
                obs_body = self.client.get_observation(model_id, a.name)
                observations[a.name] = Observation.from_body(obs_body)
        assets = assets_from_observations(model, observations)
        fetch_calibrations(self.client, model_id, assets)
        self._assets[model_id] = assets
        return assets, body

    def _jacobians(self, model_id: int, assets: ModelAssets, servo_mode: ServoMode) -> None:
        """Fetch the memorised J_v of every aspect the trial will use one of (other workers may
        have improved them); probe-gn uses the J_v its own calibration measured at the aspect."""
        for aspect in assets.targets:
            if servo_mode != ServoMode.PAPER and aspect in assets.aspect_jacobians:
                continue
            body = self.client.get_jacobian(model_id, aspect)
            if body is not None:
                assets.jacobians[aspect] = np.asarray(body.values, float)

    def execute(self, trial: Mapping[str, Any], stop: threading.Event | None = None) -> TrialRecord:
        """Run a claimed trial body; errors that are the trial's outcome become a failed record,
        a lost lease or a service gone mid-trial raise TrialAbandoned."""
        trial_id = int(trial["id"])
        model_id = int(trial["model_id"])
        try:
            spec = TrialSpec.from_trial(trial)
            assets, body = self._load(model_id)
            self._jacobians(model_id, assets, spec.servo_mode)
            obj = self.object_for(model_id, body, spec)
            scene = self.scene_for(world_for(spec.noise_profile), obj)

            def replan(start: str) -> Sequence[PlannedStep]:
                return steps_of(self.client.plan(model_id, spec.goal, spec.structure, start))

            self.log(f"trial {trial_id}: {spec.structure} {spec.start} -> {spec.goal} ({obj.name})")
            return execute_plan(
                scene,
                assets,
                spec,
                # The trial's own belief, under its lease (the claimed body carries the token).
                ServiceFilter(self.client, model_id, trial=trial),
                replan,
                stop=stop,
                log=self.log,
            )
        except TrialAbandoned:
            raise
        except LeaseLost as exc:
            # Another worker holds the trial now: no result of ours may be posted for it.
            raise TrialAbandoned(str(exc)) from exc
        except (ServiceUnavailable, ServiceRejected) as exc:
            if isinstance(exc, ServiceRejected) and exc.status < 500:
                return TrialRecord.failed(str(exc))
            # The service went away (or failed) mid-trial: that is no outcome of the trial. Leave
            # it to the lease: it expires and the trial is run again (at-least-once).
            raise TrialAbandoned(f"the service became unavailable: {exc}") from exc
        except (SimError, planner.PlannerError) as exc:
            return TrialRecord.failed(str(exc))
        except Exception as exc:  # a bug: report it on the trial rather than hang or crash
            self.log(traceback.format_exc())
            return TrialRecord.failed(f"internal error in the worker: {type(exc).__name__}: {exc}")

    def run(self, trial: Mapping[str, Any], stop: threading.Event | None = None) -> TrialResultIn:
        """The result body of a claimed trial (what the worker posts)."""
        return result_body(self.execute(trial, stop))
