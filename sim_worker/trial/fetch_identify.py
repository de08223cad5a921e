"""Identify trials on the Fetch (decision 0050): which candidate is the object on the stand, told
apart by lifting and inspecting it, then set down.

The scene is a FetchScene of the trial's scene object (ground truth: the robot never reads it).
As identify.py does for the torso, the worker posts the current view's keypoint likelihood
under every aspect of every candidate, asks the service for the next action (only runnable
ones), predicts the belief with it, executes it by the Fetch's controllers (a look turns the
head, decision 0051; slide to pregrasp, grasp, lift and hold, inspect, place) with the most
likely candidate's object spec, and observes again, until the service's stop test or
`max_actions`. After an inspect every candidate's aspects are also weighed by the reading's
likelihood under that candidate's signature (its inspect action's parameters,
planner/inspection.py). An identification that ends with the object in the hand sets it down
by the identified model's place; identify-then-manipulate then plans the identified model from
where the belief puts the robot to the trial's goal and runs it.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from planner import ActionKind
from planner.belief import SLIDE_SLIP
from planner.contract import BeliefOut, EdgeOutcome, Likelihood, StepResult, TrialResultIn
from planner.enums import Controller, IdentifyStop, Outcome, ProfileName, TrialKind
from planner.errors import InvalidValue
from planner.inspection import (
    Signature,
    signature_from_parameters,
    signature_log_likelihood,
)
from planner.objects import ObjectSpec
from sim_worker.actions.fetch_motion import Outcome as Verdict
from sim_worker.actions.grasp import grasp, pregrasp
from sim_worker.actions.inspect import InspectCamera, inspect
from sim_worker.actions.lift import hold, lift
from sim_worker.actions.place import place
from sim_worker.errors import SimError
from sim_worker.remote.client import ServiceClient
from sim_worker.sim.fetch_scene import HEAD_LOOK_TILT_RAD, FetchScene
from sim_worker.sim.fetch_servo import HeadView
from sim_worker.sim.sensor import draw_trial_errors
from sim_worker.trial.assets import TARGET_KEYPOINTS, ModelAssets
from sim_worker.trial.execute import TrialAbandoned
from sim_worker.trial.filters import ServiceFilter
from sim_worker.trial.grasp_trial import HOLD_S, stands_where_it_rested
from sim_worker.trial.identify import (
    HEAD_SLIP,
    Identification,
    IdentifyStep,
    defined_at,
    most_likely_aspect,
    most_likely_model,
    plan_to_goal,
)
from sim_worker.trial.spec import TrialSpec
from sim_worker.trial.video import FrameRecorder
from sim_worker.vision.likelihood import observation_likelihoods
from sim_worker.vision.observation import observe
from sim_worker.vision.target import as_target

Log = Callable[[str], None]
#: Ground truth's topple (evaluation only): the object ends this tilted (grasp_trial's knock).
TOPPLED_TILT_DEG = 10.0


def signatures(assets: Mapping[int, ModelAssets]) -> dict[int, Signature]:
    """Each candidate's inspection signature: its inspect action's parameters (a candidate with
    no inspect action has none)."""
    out: dict[int, Signature] = {}
    for model_id, a in assets.items():
        for action in a.model.actions:
            if action.kind == ActionKind.INSPECT:
                out[model_id] = signature_from_parameters(action.parameters)
    return out


def inspection_weights(seen: Signature, stored: Mapping[int, Signature]) -> dict[int, float]:
    """{model id: p(seen | its signature) / the best candidate's}, in (0, 1]; a candidate with
    no signature, or turns other than the reading's, weighs as the best (no evidence)."""
    logs: dict[int, float] = {}
    for model_id, sig in stored.items():
        try:
            logs[model_id] = signature_log_likelihood(seen, sig)
        except InvalidValue:  # read at other turns: not comparable
            continue
    top = max(logs.values(), default=0.0)
    # A floor above 0: a likelihood of exactly 0 would be refused by a belief whose every
    # aspect of the true model is so weighed; 1e-300 is still decisive against the best.
    return {m: max(math.exp(v - top), 1e-300) for m, v in logs.items()}


class FetchRunner:
    """Executes one model action on the FetchScene by its controller, with the object spec of
    the model the action is taken from; remembers the grasp (its pose, fingers and the open
    hand's load) for the lift, the inspect and the place, and the last inspection's reading."""

    def __init__(self, scene: FetchScene, camera: InspectCamera, log: Log) -> None:
        self.scene, self.camera, self.log = scene, camera, log
        self.target: np.ndarray | None = None
        self.grasp: tuple[np.ndarray, np.ndarray, np.ndarray, float] | None = None
        self.holding = False
        self.seen: Signature | None = None
        self.frames: list[np.ndarray] = []
        #: Every action the robot judged failed, in order ("name: reason").
        self.failures: list[str] = []

    def run(self, assets: ModelAssets, name: str, obj: ObjectSpec) -> Verdict:
        """The robot's verdict of running action `name` of assets' model."""
        action = assets.model.action(name)
        self.seen = None
        if action.controller == Controller.HEAD_VIEWPOINT:
            # A look turns the head (decision 0051); the next observation tells where it ended.
            params = action.parameters
            self.scene.look(float(params["pan_rad"]), float(params["tilt_rad"]))
            return Verdict(True, "", {})
        # the candidate's own spec: its shape, mass and grasp site (decision 0050)
        verdict = self._run(action.kind, dict(action.parameters), obj)
        if not verdict.ok:
            self.log(f"  {name}: {verdict.reason}")
            self.failures.append(f"{name}: {verdict.reason}")
        return verdict

    def _run(self, kind: ActionKind, parameters: dict[str, float], obj: ObjectSpec) -> Verdict:
        s = self.scene
        if kind == ActionKind.SLIDE:
            # The pregrasp's approach is along the camera's line of sight to the cloud's centre,
            # as demonstrated from the default view: the head goes back there first.
            home = (0.0, HEAD_LOOK_TILT_RAD)
            if not np.allclose(s.data.qpos[s.head_qpos], home, atol=1e-6):
                s.look(*home)
            verdict, self.target = pregrasp(s, obj)
            return verdict
        if kind == ActionKind.GRASP:
            if self.target is None:
                return Verdict(False, "no pregrasp target to close on", {})
            verdict = grasp(s, self.target, free=obj.rests_on == "table")
            pose, rotation = s.believed_hand()
            empty = float(verdict.readings.get("empty_load_n", 0.0))
            self.grasp = (pose, rotation, s.finger_positions_m(), empty)
            self.holding = verdict.ok
            return verdict
        if self.grasp is None:
            return Verdict(False, f"{kind}: nothing was grasped", {})
        pose, rotation, fingers, empty_n = self.grasp
        if kind == ActionKind.LIFT:
            verdict = lift(s, obj, empty_n)
            return hold(s, obj, float(parameters.get("hold_s", HOLD_S))) if verdict.ok else verdict
        if kind == ActionKind.INSPECT:
            turns = signature_from_parameters(parameters).turns_rad
            with self.camera:
                seen = inspect(s, obj, empty_n, turns)
            self.seen = seen.signature if seen.outcome.ok else None
            self.frames.extend(seen.frames)
            return seen.outcome
        if kind == ActionKind.PLACE:
            verdict = place(s, obj, pose, fingers, rotation)
            self.holding = False
            return verdict
        raise SimError(f"the Fetch's identification cannot run a {kind} action")


@dataclasses.dataclass
class FetchIdentifyContext:
    """What one Fetch identify trial runs with: the service, the claimed trial, its scene,
    the candidates' assets and object specs, the spec, and the worker's stop and log."""

    client: ServiceClient
    trial: Mapping[str, Any]
    scene: FetchScene
    assets: Mapping[int, ModelAssets]
    objects: Mapping[int, ObjectSpec]
    spec: TrialSpec
    stop: threading.Event | None
    say: Log


def keypoint_rows(
    scene: FetchScene,
    assets: Mapping[int, ModelAssets],
    weights: Mapping[int, float] | None = None,
) -> list[Likelihood]:
    """The head camera's current view's likelihood under every stored aspect of every
    candidate, each candidate's times its inspection weight when given."""
    current = as_target(observe(HeadView(scene), with_truth=False), TARGET_KEYPOINTS)
    rows: list[Likelihood] = []
    for model_id, a in assets.items():
        w = 1.0 if weights is None else weights.get(model_id, 1.0)
        for aspect, p in observation_likelihoods(current, a.targets).items():
            rows.append(Likelihood(model_id=model_id, aspect=aspect, likelihood=p * w))
    return rows


def identify_on_fetch(
    ctx: FetchIdentifyContext, runner: FetchRunner
) -> tuple[Identification, ServiceFilter]:
    """Observe, ask, predict, act, until the service says stop or max_actions actions ran."""
    trial_id, token = int(ctx.trial["id"]), str(ctx.trial["lease_token"])
    max_actions = int(ctx.trial.get("max_actions") or 20)
    stored = signatures(ctx.assets)
    belief_filter = ServiceFilter(ctx.client, int(ctx.trial["model_id"]), trial=ctx.trial)
    if belief_filter.trial_id is None:
        raise SimError("an identify trial needs its own belief (belief_id) and lease_token")
    belief = belief_filter.update(keypoint_rows(ctx.scene, ctx.assets))
    initial = belief.model_entropy_bits
    ctx.say(f"  observed: model entropy {initial:.3f} bits")
    steps: list[IdentifyStep] = []
    stop_reason = IdentifyStop.MAX_ACTIONS
    while True:
        if ctx.stop is not None and ctx.stop.is_set():
            raise TrialAbandoned("the lease was lost")
        t0 = time.perf_counter()
        decision = ctx.client.next_trial_action(trial_id, token)
        request_ms = (time.perf_counter() - t0) * 1e3
        if decision.stop:
            stop_reason = IdentifyStop.ENTROPY
            break
        if len(steps) >= max_actions:
            break
        action, owner = decision.action, most_likely_model(belief)
        where = most_likely_aspect(belief, owner)
        if not defined_at(ctx.assets[owner], action, where):
            ctx.say(f"  {action}: not run, model {owner} has no such edge from {where}")
            stop_reason = IdentifyStop.NO_RUNNABLE_ACTION
            break
        # A look lands where it is commanded, an arm action may slip (as identify.py predicts)
        looks = ctx.assets[owner].model.action(action).controller == Controller.HEAD_VIEWPOINT
        belief_filter.slip = HEAD_SLIP if looks else SLIDE_SLIP
        belief_filter.predict(action, ctx.spec.start)
        runner.run(ctx.assets[owner], action, ctx.objects[owner])
        weights = None if runner.seen is None else inspection_weights(runner.seen, stored)
        belief = belief_filter.update(keypoint_rows(ctx.scene, ctx.assets, weights))
        steps.append(IdentifyStep.after(action, belief, decision, request_ms))
        ctx.say(f"  action {len(steps)}: {action} -> model entropy {belief.model_entropy_bits:.3f}")
    found = Identification(tuple(steps), most_likely_model(belief), stop_reason, initial)
    return found, belief_filter


def _run_plan(
    ctx: FetchIdentifyContext,
    runner: FetchRunner,
    belief_filter: ServiceFilter,
    model_id: int,
    start: str,
    goal: str,
) -> tuple[list[StepResult], list[EdgeOutcome], str | None]:
    """Plan the identified model from `start` to `goal` through the service and run each step
    (stopping at the first the robot judges failed): its steps, booked edges and failure."""
    assets, obj = ctx.assets[model_id], ctx.objects[model_id]
    goal, planned = plan_to_goal(ctx.client, model_id, assets.model, ctx.spec, start)
    ctx.say(f"  manipulating {assets.model.name} (model {model_id}) {start} -> {goal}")
    belief_filter.model_id = model_id
    steps: list[StepResult] = []
    edges: list[EdgeOutcome] = []
    for i, step in enumerate(planned):
        if ctx.stop is not None and ctx.stop.is_set():
            raise TrialAbandoned("the lease was lost")
        belief_filter.predict(step.action, step.source)
        verdict = runner.run(assets, step.action, obj)
        belief_filter.update(keypoint_rows(ctx.scene, {model_id: assets}))
        landed = step.target if verdict.ok else step.source
        steps.append(
            StepResult(
                index=i, kind=step.kind, action=step.action, aspect=step.target,
                most_likely_aspect=landed,
            )
        )  # fmt: skip
        edges.append(
            EdgeOutcome(
                source=step.source, target=step.target, action=step.action,
                landed_in_roa=verdict.ok, landed_in=landed, model_id=model_id,
            )
        )  # fmt: skip
        if not verdict.ok:
            return steps, edges, f"{step.action}: {verdict.reason}"
    return steps, edges, None


def run_fetch_identify_trial(
    ctx: FetchIdentifyContext, recorder: FrameRecorder | None = None
) -> TrialResultIn:
    """The result body of a claimed identify trial on the Fetch (see the module docstring)."""
    profile = ctx.spec.noise_profile
    scene = ctx.scene
    scene.reset(draw_trial_errors(profile, ctx.spec.seed, len(scene.qpos_index)))
    rest_m = scene.truth_tool_rest_pos_m()
    camera = InspectCamera(scene)
    runner = FetchRunner(scene, camera, ctx.say)
    try:
        found, belief_filter = identify_on_fetch(ctx, runner)
        model_id = found.identified_model_id
        belief = belief_filter.last
        start = _believed_aspect(belief, model_id, ctx.spec.start)
        goal = ctx.spec.goal if ctx.trial.get("kind") != TrialKind.IDENTIFY else None
        if goal is None and runner.holding:
            goal = _set_down_goal(ctx.assets[model_id])
        steps: list[StepResult] = []
        edges: list[EdgeOutcome] = []
        failure: str | None = None
        if goal is not None and start != goal:
            steps, edges, failure = _run_plan(ctx, runner, belief_filter, model_id, start, goal)
    finally:
        camera.close()
        if recorder is not None:
            for rgb in runner.frames:
                recorder.add(rgb)
    if ctx.trial.get("kind") == TrialKind.IDENTIFY:
        reached = found.stop_reason == IdentifyStop.ENTROPY and failure is None
    else:
        # The manipulation needs every action the robot ran to have done what it planned.
        failure = failure or next(iter(runner.failures), None)
        reached = failure is None
    # Ground truth (evaluation only): the object stands where it rested, upright.
    standing = stands_where_it_rested(scene, rest_m)
    toppled = scene.truth_tool_tilt_deg() > TOPPLED_TILT_DEG
    ctx.say(f"  ground truth: standing {standing}, toppled {toppled}")
    return TrialResultIn(
        outcome=Outcome.SUCCEEDED if reached else Outcome.FAILED,
        reason=failure
        or (None if reached else f"model entropy above the stop threshold ({found.stop_reason})"),
        steps=steps,
        edge_outcomes=edges,
        noise_profile=ProfileName(profile.name),
        tool_out_of_stand=not standing,
        identification=found.body(),
    )


def _believed_aspect(belief: BeliefOut | None, model_id: int, default: str) -> str:
    return default if belief is None else most_likely_aspect(belief, model_id)


def _set_down_goal(assets: ModelAssets) -> str | None:
    """The aspect a place edge leads to (the object set down), None when the model has none."""
    return next(
        (e.target for e in assets.model.edges if assets.model.action(e.action).kind == "place"),
        None,
    )
