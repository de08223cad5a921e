"""Identify trials: which candidate model is the object on the stand? (Ruiken et al. 2016)

The scene holds the trial's `scene_object` (ground truth: the robot never reads it). The worker
fetches every candidate model, observes, and posts the observation's likelihood under EVERY
aspect of EVERY candidate to the trial's one belief; it asks the service for the next action
(the trial's policy), predicts the belief with it, executes it and observes again, until the
service's stop test says stop or `max_actions` actions have run. The identified model is the
largest model marginal of the belief after the last update. For "identify-then-manipulate" the
head turns back to its default view and the identified model's plan from where the belief puts
the robot is executed (execute.py's steps), on the same belief.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from planner import TORSO, ActionKind, ObjectModel, PlannerError
from planner.belief import SLIDE_SLIP
from planner.contract import (
    BeliefOut,
    IdentificationIn,
    IdentifyAction,
    Likelihood,
    ModelOut,
    NextActionOut,
    TrialResultIn,
)
from planner.contract.trials import IDENTIFY_KINDS
from planner.enums import IdentifyStop, TrialKind
from planner.objects import HEAD_VIEWPOINT
from planner.objects.goals import goal_aspects
from sim_worker.actions.manual import MANUAL_CONTROLLERS, run_manual_action
from sim_worker.errors import (
    InvalidArgument,
    LeaseLost,
    ServiceRejected,
    ServiceUnavailable,
    SimError,
)
from sim_worker.remote.client import ServiceClient
from sim_worker.sim.robot import Robot, world_for
from sim_worker.sim.scene import Scene
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import TARGET_KEYPOINTS, ModelAssets
from sim_worker.trial.execute import TrialAbandoned, TrialExecutor, funnel_step, run_steps
from sim_worker.trial.filters import ServiceFilter
from sim_worker.trial.result import TrialRecord, failed_body, result_body
from sim_worker.trial.self_filter import SelfFilter
from sim_worker.trial.slides import SlideFailed, execute_slide
from sim_worker.trial.spec import PlannedStep, TrialSpec, steps_of
from sim_worker.trial.video import FrameRecorder, trial_robot, with_video
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import observe
from sim_worker.vision.target import as_target

Log = Callable[[str], None]
#: Head actions land where they are commanded (no slip); arm actions are predicted with the
#: manipulation's slip (the filter's default).
HEAD_SLIP = 0.0


@dataclasses.dataclass(frozen=True, slots=True)
class IdentifyStep:
    """One executed identification action and what the belief said after it."""

    action: str
    model_entropy_bits: float
    decision_ms: float
    expected_entropy_bits: float | None
    request_ms: float

    @classmethod
    def after(
        cls, action: str, belief: BeliefOut, decision: NextActionOut, request_ms: float
    ) -> IdentifyStep:
        """The step of `action`, the service's `decision` for it (asked in request_ms), with
        the belief after its observation."""
        return cls(
            action=action,
            model_entropy_bits=belief.model_entropy_bits,
            decision_ms=decision.decision_ms,
            expected_entropy_bits=decision.expected_entropy_bits,
            request_ms=request_ms,
        )


@dataclasses.dataclass(frozen=True, slots=True)
class Identification:
    """The identification part of a trial: its actions, the model it identified, why it
    stopped, and the belief's model entropy after the first observation."""

    steps: tuple[IdentifyStep, ...]
    identified_model_id: int
    stop_reason: str
    initial_model_entropy_bits: float

    def body(self) -> IdentificationIn:
        """The result's `identification`."""
        return IdentificationIn(
            actions=[IdentifyAction(**dataclasses.asdict(s)) for s in self.steps],
            identified_model_id=self.identified_model_id,
            stop_reason=IdentifyStop(self.stop_reason),
        )


def candidate_ids(trial: Mapping[str, Any]) -> list[int]:
    """The trial's candidate model ids (`models`), at least two."""
    models = trial.get("models")
    if not isinstance(models, list) or len(models) < 2:
        raise InvalidArgument("models", models, "at least two candidate model ids")
    return [int(m) for m in models]


def likelihood_rows(robot: Robot, assets: Mapping[int, ModelAssets]) -> list[Likelihood]:
    """The current observation's likelihood under every stored aspect of every candidate."""
    current = as_target(observe(robot, with_truth=False), TARGET_KEYPOINTS)
    rows: list[Likelihood] = []
    for model_id, a in assets.items():
        for aspect, p in observation_likelihoods(current, a.targets).items():
            rows.append(Likelihood(model_id=model_id, aspect=aspect, likelihood=p))
    return rows


def most_likely_model(belief: BeliefOut) -> int:
    """The candidate with the largest model marginal of a belief."""
    marginal: dict[int, float] = {}
    for h in belief.distribution:
        marginal[h.model_id] = marginal.get(h.model_id, 0.0) + h.p
    return max(marginal, key=lambda m: marginal[m])


def defined_at(assets: ModelAssets, action: str, aspect: str) -> bool:
    """Whether the model has an edge by `action` out of `aspect`."""
    return any(e.action == action and e.source == aspect for e in assets.model.edges)


def most_likely_aspect(belief: BeliefOut, model_id: int) -> str:
    own = [h for h in belief.distribution if h.model_id == model_id]
    return max(own, key=lambda h: h.p).aspect


class ActionRunner:
    """Executes one model action in the scene by its controller: head viewpoints turn the head;
    slides run open loop; a funnel servos into the most likely aspect when it has a region of
    attraction (else nothing moves)."""

    def __init__(self, robot: Robot, spec: TrialSpec, rng: np.random.Generator, log: Log) -> None:
        self.robot = robot
        self.spec = spec
        self.rng = rng
        self.log = log
        self.self_filter = SelfFilter(robot.scene.ik.model, robot.scene.ik.qpos_index)

    def run(
        self, assets: ModelAssets, action_name: str, belief: BeliefOut | None, model_id: int
    ) -> None:
        action = assets.model.action(action_name)
        if action.controller == HEAD_VIEWPOINT:
            params = action.parameters
            self.robot.move_head(
                float(params["pan_rad"]), float(params["tilt_rad"]), float(params.get("zoom", 1.0))
            )
            return
        if action.controller in MANUAL_CONTROLLERS:
            try:
                run_manual_action(self.robot, action)
            except SimError as exc:  # a failed manual action is an outcome; the belief sees it
                self.log(f"  {action_name}: {exc}")
            return
        if action.kind == ActionKind.SLIDE:
            try:
                execute_slide(
                    self.robot,
                    action,
                    noise_xy_m=self.spec.slide_noise_m(action_name),
                    self_filter=self.self_filter,
                )
            except SlideFailed as exc:
                self.log(f"  {action_name}: {exc}")
            return
        if belief is None:
            raise SimError(f"{action_name}: a funnel needs the trial's belief")
        target = most_likely_aspect(belief, model_id)
        aspect = assets.model.aspect(target)
        if aspect.roa_radius_m <= 0.0 or target not in assets.targets:
            return
        step = PlannedStep(ActionKind.FUNNEL, action_name, target, target)
        funnel_step(self.robot, assets, self.spec, step, 0, self.rng)


def identify(
    client: ServiceClient,
    trial: Mapping[str, Any],
    robot: Robot,
    assets: Mapping[int, ModelAssets],
    spec: TrialSpec,
    stop: threading.Event | None = None,
    log: Log | None = None,
) -> tuple[Identification, ServiceFilter, ActionRunner]:
    """Observe, ask, predict, act, until the service says stop or max_actions actions ran."""
    say = log or (lambda _line: None)
    trial_id = int(trial["id"])
    token = str(trial["lease_token"])
    max_actions = int(trial.get("max_actions") or 20)
    belief_filter = ServiceFilter(client, int(trial["model_id"]), trial=trial)
    if belief_filter.trial_id is None:
        raise SimError("an identify trial needs its own belief (belief_id) and lease_token")
    runner = ActionRunner(robot, spec, np.random.default_rng(spec.seed), say)
    belief = belief_filter.update(likelihood_rows(robot, assets))
    initial = belief.model_entropy_bits
    say(f"  observed: model entropy {initial:.3f} bits")
    steps: list[IdentifyStep] = []
    stop_reason = IdentifyStop.MAX_ACTIONS
    while True:
        if stop is not None and stop.is_set():
            raise TrialAbandoned("the lease was lost")
        t0 = time.perf_counter()
        decision = client.next_trial_action(trial_id, token)
        request_ms = (time.perf_counter() - t0) * 1e3
        if decision.stop:
            stop_reason = IdentifyStop.ENTROPY
            break
        if len(steps) >= max_actions:
            break
        action = decision.action
        owner = most_likely_model(belief)
        if not any(a.name == action for a in assets[owner].model.actions):
            owner = next(
                m for m, a in assets.items() if any(x.name == action for x in a.model.actions)
            )
        where = most_likely_aspect(belief, owner)
        if not defined_at(assets[owner], action, where):
            # The models say such an action leaves the object where it is; run from elsewhere a
            # slide or a look would go where no model predicts (a second relative slide, say).
            # It is neither run nor counted, nor predicted (decision 0045); the service proposes
            # only runnable actions, so none can run from here and the identification ends.
            say(f"  {action}: not run, {assets[owner].model.name} has no such edge from {where}")
            stop_reason = IdentifyStop.NO_RUNNABLE_ACTION
            break
        head = assets[owner].model.action(action).controller == HEAD_VIEWPOINT
        belief_filter.slip = HEAD_SLIP if head else SLIDE_SLIP
        belief_filter.predict(action, spec.start)
        runner.run(assets[owner], action, belief, owner)
        belief = belief_filter.update(likelihood_rows(robot, assets))
        steps.append(IdentifyStep.after(action, belief, decision, request_ms))
        say(
            f"  action {len(steps)}: {action} -> model entropy "
            f"{steps[-1].model_entropy_bits:.3f} bits"
        )
    result = Identification(tuple(steps), most_likely_model(belief), stop_reason, initial)
    return result, belief_filter, runner


def run_identify_trial(
    client: ServiceClient,
    trial: Mapping[str, Any],
    scene: Scene,
    assets: Mapping[int, ModelAssets],
    spec: TrialSpec,
    stop: threading.Event | None = None,
    log: Log | None = None,
    recorder: FrameRecorder | None = None,
) -> TrialResultIn:
    """The result body of a claimed identify trial run in `scene` (holding its scene object);
    recorder is offered every frame the robot senses (the trial's video), when given."""
    say = log or (lambda _line: None)
    kind = str(trial.get("kind"))
    if kind not in IDENTIFY_KINDS:
        raise InvalidArgument("kind", kind, "one of " + ", ".join(IDENTIFY_KINDS))
    profile = spec.noise_profile
    if scene.world != world_for(profile):
        raise InvalidArgument("scene.world", scene.world, f"the world of {profile.name}")
    errors = draw_trial_errors(profile, spec.seed, joint_count=len(scene.arm_joint_names))
    first = assets[int(trial["model_id"])].observations.get(spec.start)
    scene.reset(
        object_offset_m=spec.object_offset_m,
        q_arm=first.joint_positions if first is not None else None,
        stand_jitter_m=errors.tool_xy_jitter_m,
        stand_yaw_rad=errors.tool_yaw_jitter_rad,
    )
    robot = trial_robot(scene, profile, errors, recorder)
    with scene.guarded():
        found, belief_filter, runner = identify(client, trial, robot, assets, spec, stop, say)
        if kind == TrialKind.IDENTIFY:
            with scene.evaluation():
                out_of_stand = scene.tool_out_of_stand()
            record = TrialRecord(
                steps=(),
                failures=()
                if found.stop_reason == IdentifyStop.ENTROPY
                else (
                    "model entropy still above the stop threshold after "
                    f"{len(found.steps)} actions",
                ),
                reached_goal=found.stop_reason == IdentifyStop.ENTROPY,
                final_error_xy_cm=None,
                noise_profile=profile.name,
                tool_out_of_stand=out_of_stand,
            )
            body = result_body(record)
        else:
            try:
                body = _manipulate(
                    client, trial, robot, assets, spec, found, belief_filter, runner, stop, say
                )
            except (ServiceRejected, PlannerError) as exc:
                if isinstance(exc, ServiceRejected) and exc.status >= 500:
                    raise
                # The identification stands; its manipulation failed (e.g. no plan from a
                # toppled tin), and the result says so with the identification.
                say(f"  manipulation not possible: {exc}")
                body = failed_body(f"the identified model's manipulation: {exc}")
    return body.model_copy(update={"identification": found.body()})


def _manipulate(
    client: ServiceClient,
    trial: Mapping[str, Any],
    robot: Robot,
    assets: Mapping[int, ModelAssets],
    spec: TrialSpec,
    found: Identification,
    belief_filter: ServiceFilter,
    runner: ActionRunner,
    stop: threading.Event | None,
    say: Log,
) -> TrialResultIn:
    """Plan and execute the identified model's manipulation from where the belief puts the
    robot, after turning the head back to the default view the model's arm aspects were seen
    from."""
    model_id = found.identified_model_id
    chosen = assets[model_id]
    belief = belief_filter.last
    home = [
        a.name
        for a in chosen.model.actions
        if a.controller == HEAD_VIEWPOINT and not any(a.parameters.values())
    ]
    if (robot.head_joint_positions(), robot.head_zoom()) != ((0.0, 0.0), 1.0) and home:
        belief_filter.slip = HEAD_SLIP
        belief_filter.predict(home[0], spec.start)
        runner.run(chosen, home[0], belief, model_id)
        belief = belief_filter.update(likelihood_rows(robot, assets))
    start = most_likely_aspect(belief, model_id) if belief is not None else spec.start
    goal, steps = plan_to_goal(client, model_id, chosen.model, spec, start)
    say(
        f"  manipulating {chosen.model.name} (model {model_id}) from {start} to {goal}: "
        f"{len(steps)} steps"
    )
    manip_spec = dataclasses.replace(spec, start=start, goal=goal, steps=tuple(steps))
    belief_filter.model_id = model_id
    belief_filter.slip = SLIDE_SLIP

    def replan(start: str) -> Sequence[PlannedStep]:
        return steps_of(client.plan(model_id, goal, spec.structure.value, start=start))

    record = run_steps(robot, chosen, manip_spec, belief_filter, replan, stop, say)
    body = result_body(record)
    outcomes = [o.model_copy(update={"model_id": model_id}) for o in body.edge_outcomes]
    # The jacobians are keyed by the trial model's aspects: another model's are dropped.
    jacobians = body.jacobians if model_id == int(trial["model_id"]) else {}
    return body.model_copy(update={"edge_outcomes": outcomes, "jacobians": jacobians})


def plan_to_goal(
    client: ServiceClient, model_id: int, model: ObjectModel, spec: TrialSpec, start: str
) -> tuple[str, Sequence[PlannedStep]]:
    """The first of the trial goal's aspects (the goal, then its variants for a moved object:
    planner.objects.goals) that the service plans a path to from `start`, and that plan; the
    goal's own refusal when none is reachable."""
    goals = goal_aspects(model, spec.goal) or (spec.goal,)
    refused: ServiceRejected | None = None
    for goal in goals:
        try:
            plan = client.plan(model_id, goal, spec.structure.value, start=start)
        except ServiceRejected as exc:
            if exc.status >= 500:
                raise
            refused = refused or exc
            continue
        return goal, steps_of(plan)
    assert refused is not None
    raise refused


def execute_identify(
    executor: TrialExecutor, trial: Mapping[str, Any], stop: threading.Event | None = None
) -> TrialResultIn:
    """The result body of a claimed identify trial, run with the executor's scenes and model
    cache, with its video; errors that are the trial's outcome become a failed result (without
    an identification, which a failed identify result may omit), a lost lease or a service gone
    mid-trial raise TrialAbandoned."""
    recorder = FrameRecorder()
    return with_video(_identify_body(executor, trial, stop, recorder), recorder, executor.log)


def _identify_body(
    executor: TrialExecutor,
    trial: Mapping[str, Any],
    stop: threading.Event | None,
    recorder: FrameRecorder,
) -> TrialResultIn:
    trial_id = int(trial["id"])
    try:
        spec = TrialSpec.from_trial(trial)
        ids = candidate_ids(trial)
        assets: dict[int, ModelAssets] = {}
        bodies: dict[int, ModelOut] = {}
        for model_id in ids:
            assets[model_id], bodies[model_id] = executor._load(model_id)
        model_id = int(trial["model_id"])
        if model_id not in assets:
            assets[model_id], bodies[model_id] = executor._load(model_id)
        if bodies[model_id].robot.name != TORSO.name:
            return _fetch_identify(executor, trial, spec, assets, bodies, stop, recorder)
        for m in ids:
            executor._jacobians(m, assets[m], spec.servo_mode)
        obj = executor.object_for(model_id, bodies[model_id], spec)
        scene = executor.scene_for(world_for(spec.noise_profile), obj)
        executor.log(
            f"trial {trial_id}: {trial.get('kind')} among {len(ids)} models "
            f"({obj.name} in the scene)"
        )
        return run_identify_trial(
            executor.client, trial, scene, assets, spec, stop, executor.log, recorder
        )
    except TrialAbandoned:
        raise
    except LeaseLost as exc:
        raise TrialAbandoned(str(exc)) from exc
    except (ServiceUnavailable, ServiceRejected) as exc:
        if isinstance(exc, ServiceRejected) and exc.status < 500:
            return failed_body(str(exc))
        raise TrialAbandoned(f"the service became unavailable: {exc}") from exc
    except (SimError, PlannerError) as exc:
        return failed_body(str(exc))


def _fetch_identify(
    executor: TrialExecutor,
    trial: Mapping[str, Any],
    spec: TrialSpec,
    assets: dict[int, ModelAssets],
    bodies: dict[int, ModelOut],
    stop: threading.Event | None,
    recorder: FrameRecorder,
) -> TrialResultIn:
    """An identify trial whose candidates are a gripper robot's (the service checked they share
    one): run on the executor's FetchScene of the scene object (decision 0050)."""
    from sim_worker.trial.fetch_identify import FetchIdentifyContext, run_fetch_identify_trial

    model_id = int(trial["model_id"])
    own = dataclasses.replace(spec, scene_object=None)  # each candidate's own object spec
    objects = {m: executor.object_for(m, bodies[m], own) for m in assets}
    scene_obj = executor.object_for(model_id, bodies[model_id], spec)
    robot = bodies[model_id].robot.name
    scene = executor._grasp.scene_for(robot, scene_obj, spec.noise_profile)
    executor.log(
        f"trial {trial['id']}: {trial.get('kind')} on the {robot} among {len(assets)} models "
        f"({scene_obj.name} in the scene)"
    )
    ctx = FetchIdentifyContext(
        executor.client, trial, scene, assets, objects, spec, stop, executor.log
    )
    return run_fetch_identify_trial(ctx, recorder)
