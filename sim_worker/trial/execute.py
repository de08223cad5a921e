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
from planner import TORSO, ActionKind, ObjectModel, ServoMode
from planner.contract import ModelOut, TrialResultIn
from planner.objects import ObjectSpec, library_names, load_object, object_from_wire
from sim_worker.errors import (
    InvalidArgument,
    LeaseLost,
    ServiceRejected,
    ServiceUnavailable,
    SimError,
)
from sim_worker.remote.client import ServiceClient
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
from sim_worker.trial.grasp_execute import GraspExecutor, grasps
from sim_worker.trial.monitor import errors_cm
from sim_worker.trial.result import (
    EdgeOutcome,
    StepRecord,
    TrialRecord,
    failed_body,
    result_body,
)
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import SlideFailed
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_of
from sim_worker.trial.start_setup import reset_to_start, set_up_start
from sim_worker.trial.steps import funnel_step, slide_step
from sim_worker.trial.video import FrameRecorder, trial_robot, with_video
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import Observation, observe
from sim_worker.vision.target import as_target

Log = Callable[[str], None]
#: Replans after off-plan landings a trial may make before it gives up: a plan of the library's
#: length (two slides) recovers from one mislanding per slide with one to spare, and a slide
#: that keeps landing elsewhere (a systematic error) stops after a few tries, not a lease.
MAX_REPLANS = 3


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
    recorder: FrameRecorder | None = None,
) -> TrialRecord:
    """Run the plan in the scene, step by step, replanning where a slide lands elsewhere.

    The scene must be of the world the spec's noise profile names. The trial's errors are drawn
    from its seed; the robot senses and acts through a Robot; the scene is guarded throughout.
    recorder: offered every frame the robot senses (the trial's video), when given.
    """
    profile = spec.noise_profile
    world = world_for(profile)
    if scene.world != world:
        raise InvalidArgument(
            "scene.world", scene.world, f"{world!r} for the {profile.name} noise profile"
        )
    _check_assets(assets, spec)
    errors = draw_trial_errors(profile, spec.seed, joint_count=len(scene.arm_joint_names))
    unreachable = reset_to_start(scene, assets, spec, errors)
    if unreachable is not None:
        return unreachable
    robot = trial_robot(scene, profile, errors, recorder)
    with scene.guarded():
        return run_steps(robot, assets, spec, aspect_filter, replan, stop, log)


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
    rng = np.random.default_rng(spec.seed)
    unreachable = set_up_start(robot, model, spec, say)
    if unreachable is not None:
        return unreachable
    run = _StepRun(robot, assets, spec, aspect_filter, replan, say, rng)
    if spec.closed_loop and model.aspect(spec.start).roa_radius_m > 0.0:
        # funnel-slide-funnel opens with a funnel when the robot starts inside a region of
        # attraction (the region-of-attraction experiments start displaced from the aspect).
        run.queue.insert(0, _opening_funnel(model, spec.start))
    while run.queue:
        if stop is not None and stop.is_set():
            raise TrialAbandoned("the lease was lost")
        step = run.queue.pop(0)
        if step.kind == ActionKind.SLIDE:
            if not run.slide(step):
                break
            continue
        run.funnel(step)
    return run.record()


class _StepRun:
    """One run of a trial's steps: the steps still to run, where the belief puts the hand, the
    records and failures so far, the slide whose error the next funnel measures, the replans."""

    def __init__(
        self,
        robot: Robot,
        assets: ModelAssets,
        spec: TrialSpec,
        aspect_filter: AspectFilter,
        replan: Replanner,
        say: Log,
        rng: np.random.Generator,
    ) -> None:
        self.robot, self.assets, self.spec = robot, assets, spec
        self.aspect_filter, self.replan, self.say, self.rng = aspect_filter, replan, say, rng
        self.records: list[StepRecord] = []
        self.failures: list[str] = []
        self.outcomes: list[EdgeOutcome] = []
        self.queue = list(spec.steps)
        self.current = spec.start
        self.replans = 0
        self.pending: PendingSlide | None = None
        # The robot's own body, from its nominal kinematic model (posed by its encoders per
        # slide).
        self.self_filter = SelfFilter(robot.scene.ik.model, robot.scene.ik.qpos_index)

    def slide(self, step: PlannedStep) -> bool:
        """Run one slide, replanning when it landed off the plan; False: the trial stops."""
        index = len(self.records)
        if self.pending is not None:  # no funnel measured the slide before this one
            self.outcomes.append(self.pending.outcome())
            self.pending = None
        try:
            slide, hand_after_m = slide_step(
                self.robot,
                self.assets,
                self.spec,
                step,
                index,
                self.current,
                self.aspect_filter,
                self.self_filter,
            )
        except SlideFailed as exc:
            # An unreachable target is an outcome of the trial (its noise or its sensing
            # put the target out of reach), reported like any other failed step.
            self.failures.append(str(exc))
            self.say(f"  step {index}: {exc}")
            return False
        self.say(
            f"  step {index}: slide {step.action} "
            f"(noise {np.round(slide.noise_xy_m, 4).tolist()} m) "
            f"-> most likely aspect {slide.most_likely_aspect}"
        )
        current = self.current = slide.most_likely_aspect
        self.pending = PendingSlide(step, current, hand_after_m)
        if self.spec.closed_loop and self.spec.replan and not slide.landed_as_planned:
            if self.replans >= MAX_REPLANS:
                self.records.append(slide)
                self.failures.append(f"gave up after {MAX_REPLANS} replans (at {current})")
                return False
            self.replans += 1
            self.say(f"  replanning from {current} (planned {step.target})")
            slide = dataclasses.replace(slide, replanned=True)
            self.queue = _recovery(self.assets, current, self.replan(current))
        self.records.append(slide)
        return True

    def funnel(self, step: PlannedStep) -> None:
        """Run one funnel, then observe and filter where it left the hand."""
        robot, assets = self.robot, self.assets
        index = len(self.records)
        funnel = funnel_step(robot, assets, self.spec, step, index, self.rng)
        obs = observe(robot, with_truth=False)
        likelihoods = observation_likelihoods(as_target(obs, TARGET_KEYPOINTS), assets.targets)
        believed = self.aspect_filter.after_funnel(funnel.aspect, step.action, likelihoods)
        funnel = dataclasses.replace(funnel, most_likely_aspect=believed)
        pending = self.pending
        if pending is not None:
            into_landing = funnel.aspect == pending.landed_in
            self.outcomes.append(
                pending.outcome(funnel.converged, robot.hand_position_m())
                if into_landing
                else pending.outcome()
            )
            self.pending = None
        if not funnel.converged:
            self.failures.append(f"funnel into {funnel.aspect} did not converge: {funnel.reason}")
        self.say(
            f"  step {index}: funnel into {funnel.aspect}: "
            + ("converged" if funnel.converged else f"did not converge ({funnel.reason})")
            + f" in {funnel.iterations} iterations"
        )
        self.records.append(funnel)
        self.current = funnel.aspect

    def record(self) -> TrialRecord:
        """The trial's record once its steps stopped (the goal ground truth, in evaluation)."""
        if self.pending is not None:
            self.outcomes.append(self.pending.outcome())
        spec, scene = self.spec, self.robot.scene
        reached = self.current == spec.goal
        if not reached and not self.failures:
            self.failures.append(f"ended at {self.current}, not at the goal {spec.goal}")
        final_error_xy_cm, _ = errors_cm(scene, self.assets.truth_m(spec.goal))
        with scene.evaluation():
            out_of_stand = scene.tool_out_of_stand()
        return TrialRecord(
            steps=tuple(self.records),
            failures=tuple(self.failures),
            reached_goal=reached,
            final_error_xy_cm=final_error_xy_cm,
            noise_profile=spec.noise_profile.name,
            tool_out_of_stand=out_of_stand,
            edge_outcomes=tuple(self.outcomes),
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
        self._grasp = GraspExecutor(self.log)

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

    def execute(
        self,
        trial: Mapping[str, Any],
        stop: threading.Event | None = None,
        recorder: FrameRecorder | None = None,
    ) -> TrialRecord:
        """Run a claimed trial body (filming it into recorder, when given); errors that are the
        trial's outcome become a failed record, a lost lease or a service gone mid-trial raise
        TrialAbandoned."""
        trial_id = int(trial["id"])
        model_id = int(trial["model_id"])
        try:
            spec = TrialSpec.from_trial(trial)
            assets, body = self._load(model_id)
            if body.robot.name != TORSO.name:
                # Only the torso's Scene runs slides and funnels here (decision 0046).
                raise SimError(
                    f"model {model_id} was built for robot {body.robot.name}; this worker runs "
                    f"its slides and funnels on the {TORSO.name} only ({body.robot.name}'s "
                    "trials here are grasp trials: kind grasp, tool-in-view to placed)"
                )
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
                recorder=recorder,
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
        """The result body of a claimed trial (what the worker posts), with its video: a grasp
        trial by the GraspExecutor (decision 0046), any other by execute."""
        recorder = FrameRecorder()
        if grasps(trial):
            return with_video(self._run_grasp(trial, recorder), recorder, self.log)
        return with_video(result_body(self.execute(trial, stop, recorder)), recorder, self.log)

    def _run_grasp(self, trial: Mapping[str, Any], recorder: FrameRecorder) -> TrialResultIn:
        """A grasp trial's result; its failures as execute's are (a failed result, or
        TrialAbandoned when the lease or the service is lost)."""
        model_id = int(trial["model_id"])
        try:
            body = self.client.get_model(model_id)
            obj = self.object_for(model_id, body, TrialSpec.from_trial(trial))
            # the model's assets (its funnel's target and calibration), fetched only to funnel
            return self._grasp.run(trial, body, obj, recorder, lambda: self._load(model_id)[0])
        except LeaseLost as exc:
            raise TrialAbandoned(str(exc)) from exc
        except (ServiceUnavailable, ServiceRejected) as exc:
            if isinstance(exc, ServiceRejected) and exc.status < 500:
                return failed_body(str(exc))
            raise TrialAbandoned(f"the service became unavailable: {exc}") from exc
        except (SimError, planner.PlannerError) as exc:
            return failed_body(str(exc))
        except Exception as exc:  # a bug: report it on the trial rather than hang or crash
            self.log(traceback.format_exc())
            return failed_body(f"internal error in the worker: {type(exc).__name__}: {exc}")
