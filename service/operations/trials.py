"""Trials: queue one with its plan, and accept a worker's result in one transaction."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections import deque
from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

import planner
from db import repo
from db.errors import LeaseLost, NotFound
from db.repo import experiments as xrepo
from db.repo.beliefs import history as belief_steps
from db.repo.trials import LEASE_LOST
from db.tables import BeliefRow, ModelRow, TrialRow
from planner import contract as s
from planner.contract.trials import (
    IDENTIFY_DEFAULTS,
    IDENTIFY_KINDS,
    TrialPredictIn,
    TrialUpdateIn,
)
from planner.enums import IdentifyStop, Outcome, TrialKind, TrialStatus
from planner.errors import UnknownName
from planner.learning import record_landing
from planner.objects import library_names
from service import convert
from service.cache import ModelCache
from service.errors import (
    NOISE_NUMBER,
    UNKNOWN_ACTION,
    UNKNOWN_ASPECT,
    UNKNOWN_EDGE,
    InvalidInput,
    known_names,
)
from service.experiments import operations as xops
from service.experiments.scene_objects import object_of
from service.operations.aspects import check_matrix
from service.operations.beliefs import (
    BeliefContext,
    create_belief,
    history,
    next_action,
    predict_belief,
    update_belief,
)
from service.operations.models import domain_model

MAX_NUMBER = 10**15

# Messages as constants: tests assert on them.
MODEL_ID_REQUIRED = "a {kind} trial needs model_id"
MODELS_REQUIRED = "a {kind} trial needs models: the candidate set of two or more model ids"
ONLY_IDENTIFY = "only the identify kinds ({kinds}) take {field}; kind is {kind}"
MODELS_DISTINCT = "list each candidate model once; {model_id} appears more than once"
MODEL_NOT_CANDIDATE = "model_id {model_id} is not one of the candidate models {models}"
MODEL_NOT_OF_TRIAL = "model {model_id} is not the trial's model or one of its candidates {models}"
NOT_IDENTIFY = "trial {trial_id} is a {kind} trial; only the identify kinds choose actions"
CANDIDATE_ASPECT = "candidate model {model_id} ({name}) has no aspect {aspect!r}; known: {known}"
IDENTIFICATION_REQUIRED = "a {kind} trial's succeeded result needs identification"
IDENTIFICATION_FORBIDDEN = "only the identify kinds' results carry identification; kind is {kind}"
IDENTIFIED_NOT_CANDIDATE = "identified_model_id {model_id} is not one of the candidates {models}"
IDENTIFIED_NOT_MOST_LIKELY = (
    "identified_model_id {model_id} (p {p:.4g}) is not the most likely model where "
    "identification ended (the trial belief's last update before any prediction beyond the "
    "reported actions): {best} (p {best_p:.4g})"
)
TOO_MANY_ACTIONS = "{n} actions reported; the trial allows max_actions {max_actions}"
IDENTIFY_OUTCOME = (
    "an identify trial's outcome is 'succeeded' exactly when it stopped by entropy; "
    "stop_reason is {reason!r}"
)
ACTION_NOT_PREDICTED = (
    "action {i} ({action!r}) is not the trial belief's prediction {i} ({got!r}): the belief is "
    "predicted with each executed action, in order"
)
GRASP_NEEDS_GRIPPER = "a grasp trial grasps, and model {model_id} ({name}) cannot: {refusal}"
GRASP_PLAN_NEEDED = (
    "a grasp trial's plan must pass a grasp edge; the plan from {start} to {goal} has none "
    "(steps: {steps}): name a goal beyond the grasp"
)
GRASP_FORBIDDEN = "trial {trial_id} ({kind}) does not grasp: its plan has no grasp step"
GRASP_REQUIRED = "a grasp trial's succeeded result needs grasp"
# Marginals this close to the largest count as tied for most likely.
MARGINAL_TIE = 1e-9


def _candidates(body: s.TrialIn) -> tuple[int, list[int] | None]:
    """The trial's model id and, for the identify kinds, its candidate model ids."""
    if body.kind not in IDENTIFY_KINDS:
        for field in ("models", *IDENTIFY_DEFAULTS):
            if getattr(body, field) is not None:
                kinds = ", ".join(IDENTIFY_KINDS)
                raise InvalidInput(
                    field, ONLY_IDENTIFY.format(kinds=kinds, field=field, kind=body.kind)
                )
        if body.model_id is None:
            raise InvalidInput("model_id", MODEL_ID_REQUIRED.format(kind=body.kind))
        return body.model_id, None
    if body.models is None:
        raise InvalidInput("models", MODELS_REQUIRED.format(kind=body.kind))
    seen: set[int] = set()
    for mid in body.models:
        if mid in seen:
            raise InvalidInput("models", MODELS_DISTINCT.format(model_id=mid))
        seen.add(mid)
    if body.model_id is not None and body.model_id not in seen:
        raise InvalidInput(
            "model_id", MODEL_NOT_CANDIDATE.format(model_id=body.model_id, models=body.models)
        )
    return (body.model_id if body.model_id is not None else body.models[0]), list(body.models)


def _check_scene_object(name: str | None) -> None:
    if name is not None and name not in library_names():
        raise UnknownName(name, library_names(), field="scene_object")


def check_candidate_aspects(
    session: Session,
    cache: ModelCache,
    candidates: Sequence[int],
    aspects: Mapping[str, str],
    *,
    field_prefix: str = "",
    store: bool = False,
) -> None:
    """Every candidate exists (404 otherwise) and has each aspect of `aspects` (field -> name);
    store keeps the compiled models in the cache for the rest of the request."""
    for mid in candidates:
        model = domain_model(session, cache, mid, store=store)
        for field, aspect in aspects.items():
            if aspect not in model.aspect_names:
                raise InvalidInput(
                    field_prefix + field,
                    CANDIDATE_ASPECT.format(
                        model_id=mid,
                        name=model.name,
                        aspect=aspect,
                        known=known_names(model.aspect_names),
                    ),
                )


def _check_grasp_plan(model_id: int, model: planner.ObjectModel, p: planner.Plan) -> None:
    """A grasp trial's plan passes a grasp edge (which its robot can execute)."""
    if any(st.kind == planner.ActionKind.GRASP for st in p.steps):
        return
    if not model.robot.can(planner.ActionKind.GRASP):
        refusal = model.robot.refusal(planner.ActionKind.GRASP)
        raise InvalidInput(
            "kind", GRASP_NEEDS_GRIPPER.format(model_id=model_id, name=model.name, refusal=refusal)
        )
    steps = ", ".join(st.kind for st in p.steps) or "none"
    raise InvalidInput("goal", GRASP_PLAN_NEEDED.format(start=p.start, goal=p.goal, steps=steps))


def _trial_belief(
    session: Session,
    cache: ModelCache,
    model_id: int,
    candidates: list[int] | None,
    start: str,
    now: datetime,
) -> BeliefRow:
    """The trial's one belief on the start aspect, where the robot knows its arm and head are:
    at certainty in its model (manipulate), or uniform over the candidates (identify)."""
    models = [model_id] if candidates is None else candidates
    prior = [s.Hypothesis(model_id=m, aspect=start, p=1.0 / len(models)) for m in models]
    row, _b, _ctx = create_belief(session, cache, s.BeliefIn(models=models, prior=prior), now)
    return row


def create_trial(session: Session, cache: ModelCache, body: s.TrialIn, now: datetime) -> TrialRow:
    model_id, candidates = _candidates(body)
    _check_scene_object(body.scene_object)
    if candidates is not None:
        check_candidate_aspects(
            session, cache, candidates, {"start": body.start, "goal": body.goal}
        )
    model = domain_model(session, cache, model_id, store=False)
    actions = [a.name for a in model.actions]
    for name in body.noise.slide_offsets_m:
        if name not in actions:
            raise InvalidInput(
                f"noise.slide_offsets_m.{name}",
                UNKNOWN_ACTION.format(name=name, known=known_names(actions)),
            )
    noise = body.noise.model_dump(mode="json")
    for key, value in (body.noise.model_extra or {}).items():
        # JSON integers have no bound and the profile's float() of one would overflow.
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) > MAX_NUMBER:
            raise InvalidInput(f"noise.{key}", NOISE_NUMBER.format(value=value, bound=MAX_NUMBER))
    profile = planner.profile_from_body(noise, other_keys=s.NOISE_OFFSET_KEYS)
    p = planner.plan(model, body.goal, body.structure, start=body.start)
    if body.kind == TrialKind.GRASP:
        _check_grasp_plan(model_id, model, p)
    identify: dict[str, Any] = {}
    if candidates is not None:
        identify = {
            k: (v if (v := getattr(body, k)) is not None else default)
            for k, default in IDENTIFY_DEFAULTS.items()
        }
    belief = _trial_belief(session, cache, model_id, candidates, body.start, now)
    trial = TrialRow(
        model_id=model_id,
        kind=body.kind,
        belief_id=belief.id,
        candidate_model_ids=candidates,
        scene_object=body.scene_object,
        **identify,
        start=body.start,
        goal=body.goal,
        structure=body.structure,
        servo_mode=body.servo_mode,
        noise={**noise, "profile": profile.name},
        max_iterations=body.max_iterations,
        replan=body.replan,
        seed=body.seed,
        status=TrialStatus.QUEUED,
        attempts=0,
        max_attempts=body.max_attempts,
        lease_s=30.0,
        plan=convert.plan_out(p).model_dump(mode="json"),
        created_at=now,
        updated_at=now,
    )
    session.add(trial)
    session.flush()
    return trial


def _outcomes_by_model(
    trial: TrialRow, outcomes: Sequence[s.EdgeOutcome]
) -> dict[int, list[tuple[int, s.EdgeOutcome]]]:
    """The result's edge outcomes (with their index) per model: the trial's unless one names
    another of its candidates (identify-then-manipulate runs the identified model)."""
    allowed = [trial.model_id, *(int(i) for i in trial.candidate_model_ids or ())]
    grouped: dict[int, list[tuple[int, s.EdgeOutcome]]] = {}
    for i, eo in enumerate(outcomes):
        model_id = trial.model_id if eo.model_id is None else eo.model_id
        if model_id not in allowed:
            raise InvalidInput(
                f"result.edge_outcomes[{i}].model_id",
                MODEL_NOT_OF_TRIAL.format(model_id=model_id, models=sorted(set(allowed))),
            )
        grouped.setdefault(model_id, []).append((i, eo))
    return grouped


Landings = dict[str, deque[dict[int, str]]]


def _belief_landings(session: Session, trial: TrialRow) -> Landings:
    """Where the trial's belief put each predicted action, by the update that followed it: per
    action, in order, each model's most likely aspect."""
    landings: Landings = {}
    if trial.belief_id is None:
        return landings
    hypotheses = [
        (int(mid), str(aspect))
        for mid, aspect in repo.get_belief(session, trial.belief_id).hypotheses
    ]
    steps = belief_steps(session, trial.belief_id)
    for before, after in itertools.pairwise(steps):
        if before.kind != "predict" or after.kind != "update" or before.action is None:
            continue
        best: dict[int, tuple[float, str]] = {}
        for (mid, aspect), p in zip(hypotheses, after.probabilities, strict=True):
            if mid not in best or float(p) > best[mid][0]:
                best[mid] = (float(p), aspect)
        landings.setdefault(before.action, deque()).append({m: a for m, (_, a) in best.items()})
    return landings


def _book_edge_outcomes(
    session: Session,
    row: ModelRow,
    outcomes: Sequence[tuple[int, s.EdgeOutcome]],
    landings: Landings,
    now: datetime,
    book: bool = True,
) -> None:
    """Book each slide where it landed (record_landing): the outcome's `landed_in`, else where
    the trial's belief put the k-th prediction of its action (matched in order). With neither,
    only a converged funnel books a success: a failed funnel says nothing of the slide.
    `book` false checks the outcomes the same way and stores nothing."""
    model = convert.row_to_domain(row)
    names = {a.id: a.name for a in row.aspects}
    action_names = {a.id: a.name for a in row.actions}
    edge_rows = {convert.edge_key(e, names, action_names): e for e in row.edges}
    for i, eo in outcomes:
        key = f"{eo.source}->{eo.target}:{eo.action}"
        if key not in edge_rows:
            raise InvalidInput(
                f"result.edge_outcomes[{i}]",
                UNKNOWN_EDGE.format(key=key, model=row.name, known=known_names(list(edge_rows))),
            )
        queue = landings.get(eo.action)
        believed = queue.popleft().get(row.id) if queue else None
        if eo.landed_in is None and believed is not None:
            # The funnel's correction measures the error only when it went into the target.
            error_m = eo.error_m if believed == eo.target else None
            model = record_landing(model, key, believed, error_m)
        elif eo.landed_in is not None:
            if eo.landed_in not in model.aspect_names:
                raise InvalidInput(
                    f"result.edge_outcomes[{i}].landed_in",
                    UNKNOWN_ASPECT.format(name=eo.landed_in, known=known_names(model.aspect_names)),
                )
            model = record_landing(model, key, eo.landed_in, eo.error_m)
        elif eo.landed_in_roa and eo.error_m is not None:
            model = planner.record_outcome(model, key, True, eo.error_m)
    if not outcomes or not book:
        return
    aspects = {a.name: a for a in row.aspects}
    actions = {a.name: a for a in row.actions}
    for edge in model.edges:
        stored = edge_rows.get(edge.key)
        if stored is None:  # an off-plan landing's new edge
            new = convert.edge_row(
                edge, aspects[edge.source], aspects[edge.target], actions[edge.action]
            )
            row.edges.append(new)
        else:
            convert.apply_edge_stats(stored, edge)
    repo.touch_model(row, now)
    session.flush()


def _identified_marginals(
    session: Session, trial: TrialRow, actions: Sequence[str]
) -> dict[int, float] | None:
    """Each candidate's marginal where identification ended: after the last update before the
    belief's prediction following the reported actions (a manipulation predicts and updates on).
    Raises InvalidInput when the belief's first predictions are not the reported actions. None
    when the belief has no update there."""
    if trial.belief_id is None:
        return None
    steps = belief_steps(session, trial.belief_id)
    predicted = [st.action for st in steps if st.kind == "predict"]
    for i, action in enumerate(actions):
        if i >= len(predicted) or predicted[i] != action:
            got = predicted[i] if i < len(predicted) else None
            raise InvalidInput(
                f"result.identification.actions[{i}].action",
                ACTION_NOT_PREDICTED.format(i=i, action=action, got=got),
            )
    last = None
    seen = 0
    for st in steps:
        if st.kind == "predict":
            seen += 1
            if seen > len(actions):
                break
        elif st.kind == "update":
            last = st
    if last is None:
        return None
    hypotheses = repo.get_belief(session, trial.belief_id).hypotheses
    marginals: dict[int, float] = {}
    for (mid, _aspect), p in zip(hypotheses, last.probabilities, strict=True):
        marginals[int(mid)] = marginals.get(int(mid), 0.0) + float(p)
    return marginals


def _identification(
    session: Session, trial: TrialRow, result: s.TrialResultIn
) -> dict[str, Any] | None:
    """Check an identify kind's identification against the trial and its belief, and add the
    evaluation (identified and true object, correct); None for a manipulate trial."""
    ident = result.identification
    if trial.kind not in IDENTIFY_KINDS:
        if ident is not None:
            raise InvalidInput(
                "result.identification", IDENTIFICATION_FORBIDDEN.format(kind=trial.kind)
            )
        return None
    if ident is None:
        if result.outcome == Outcome.FAILED:
            return None  # it failed before it identified anything (a scene or service error)
        raise InvalidInput("result.identification", IDENTIFICATION_REQUIRED.format(kind=trial.kind))
    field = "result.identification"
    candidates = [int(i) for i in trial.candidate_model_ids or ()]
    if ident.identified_model_id not in candidates:
        raise InvalidInput(
            f"{field}.identified_model_id",
            IDENTIFIED_NOT_CANDIDATE.format(model_id=ident.identified_model_id, models=candidates),
        )
    max_actions = trial.max_actions or IDENTIFY_DEFAULTS["max_actions"]
    if len(ident.actions) > max_actions:
        raise InvalidInput(
            f"{field}.actions",
            TOO_MANY_ACTIONS.format(n=len(ident.actions), max_actions=max_actions),
        )
    if trial.kind == TrialKind.IDENTIFY and (result.outcome == Outcome.SUCCEEDED) != (
        ident.stop_reason == IdentifyStop.ENTROPY
    ):
        raise InvalidInput("result.outcome", IDENTIFY_OUTCOME.format(reason=ident.stop_reason))
    marginals = _identified_marginals(session, trial, [a.action for a in ident.actions])
    if marginals is not None:
        best = max(marginals, key=lambda m: marginals[m])
        p = marginals.get(ident.identified_model_id, 0.0)
        if p < marginals[best] - MARGINAL_TIE:
            raise InvalidInput(
                f"{field}.identified_model_id",
                IDENTIFIED_NOT_MOST_LIKELY.format(
                    model_id=ident.identified_model_id, p=p, best=best, best_p=marginals[best]
                ),
            )
    identified = object_of(repo.get_model(session, ident.identified_model_id))
    truth = trial.scene_object or object_of(repo.get_model(session, trial.model_id))
    return {
        **ident.model_dump(mode="json"),
        "identified_object": identified,
        "true_object": truth,
        "correct": identified == truth,
    }


def _check_grasp(trial: TrialRow, result: s.TrialResultIn) -> None:
    """A result carries `grasp` exactly when its trial grasps: a grasp trial (which may fail
    before it grasps), a manipulate trial whose plan has a grasp step, or an
    identify-then-manipulate trial (its manipulation's plan is the worker's)."""
    if result.grasp is None:
        if trial.kind == TrialKind.GRASP and result.outcome == Outcome.SUCCEEDED:
            raise InvalidInput("result.grasp", GRASP_REQUIRED)
        return
    if trial.kind in (TrialKind.GRASP, TrialKind.IDENTIFY_THEN_MANIPULATE):
        return
    steps = (trial.plan or {}).get("steps", [])
    if not any(st.get("kind") == planner.ActionKind.GRASP for st in steps):
        raise InvalidInput(
            "result.grasp", GRASP_FORBIDDEN.format(trial_id=trial.id, kind=trial.kind)
        )


def result_digest(result: s.TrialResultIn) -> str:
    canonical = json.dumps(result.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def accept_result(
    session: Session,
    trial_id: int,
    body: s.ResultIn,
    now: datetime,
    images: dict[str, bytes],
    video: tuple[str, bytes] | None = None,
) -> TrialRow:
    """Store a result, book each slide where it landed and store the Jacobians (one tx).
    images: the result's PNGs, video: its (media type, WebM bytes), both decoded and checked by
    service.media before the write gate; the stored result names the video's media type."""
    result = body.result
    digest = result_digest(result)
    trial, is_new = repo.begin_completion(session, trial_id, body.lease_token, digest)
    if not is_new:
        return trial
    identification = _identification(session, trial, result)
    _check_grasp(trial, result)
    row = repo.get_model(session, trial.model_id)
    names = {a.id: a.name for a in row.aspects}
    landings = _belief_landings(session, trial)
    # An experiment measures the model as it was created: booking its cases' landings (under
    # injected offsets) would make each case's prior depend on the cases run before it.
    experiment = xrepo.experiment_of_trial(session, trial.id)
    book = experiment is None
    for model_id, outcomes in _outcomes_by_model(trial, result.edge_outcomes).items():
        booked = row if model_id == row.id else repo.get_model(session, model_id)
        _book_edge_outcomes(session, booked, outcomes, landings, now, book)
    for aspect_name, j in result.jacobians.items():
        aspect = repo.find_aspect(row, aspect_name)
        if aspect is None:
            raise InvalidInput(
                f"result.jacobians.{aspect_name}",
                UNKNOWN_ASPECT.format(name=aspect_name, known=known_names(list(names.values()))),
            )
        check_matrix(f"result.jacobians.{aspect_name}.values", j)
        repo.put_jacobian(session, aspect.id, j.rows, j.cols, j.values, None, now)
    stored = convert.stored_result(result)
    stored["identification"] = identification
    stored["video"] = None if video is None else video[0]
    finished = repo.finish(session, trial, stored, digest, images, now, video)
    if experiment is not None:
        xops.complete_if_finished(session, experiment, now)  # if this was its last case
    return finished


def claim_trial(
    session: Session, cache: ModelCache, worker_id: str, lease_s: float, now: datetime
) -> tuple[TrialRow, str] | None:
    """Lease the oldest claimable trial. An attempt starts from the trial's first state, so a
    belief that an earlier attempt stepped is replaced by a fresh one with the same prior."""
    claimed = repo.claim(session, worker_id, lease_s, now)
    if claimed is None:
        return None
    trial, token = claimed
    if trial.belief_id is not None and len(belief_steps(session, trial.belief_id)) > 1:
        candidates = None if trial.candidate_model_ids is None else list(trial.candidate_model_ids)
        try:
            fresh = _trial_belief(session, cache, trial.model_id, candidates, trial.start, now)
        except NotFound:  # a candidate deleted since: the worker fails the trial on loading it
            return trial, token
        trial.belief_id = fresh.id
        session.flush()
    return trial, token


def trial_detail(session: Session, trial_id: int) -> s.TrialOut:
    """A trial with its belief's history (every step: the distribution and its entropies)."""
    trial = repo.get_trial(session, trial_id)
    out = convert.trial_out(trial)
    if trial.belief_id is not None:
        steps = history(session, trial.belief_id).steps
        out.belief_history = [step.model_dump(mode="json") for step in steps]
    return out


def _leased_trial(session: Session, trial_id: int, token: str) -> TrialRow:
    """The trial, if `token` is its current lease (else LeaseLost: 409)."""
    trial = repo.get_trial(session, trial_id)
    if trial.status != TrialStatus.LEASED or trial.lease_token != token:
        raise LeaseLost(LEASE_LOST.format(trial_id=trial_id, status=trial.status), "lease_token")
    if trial.belief_id is None:
        raise NotFound("belief of trial", trial_id)
    return trial


def predict_trial_belief(
    session: Session, cache: ModelCache, trial_id: int, body: TrialPredictIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    """Predict the trial's belief through an executed action, under the trial's lease."""
    trial = _leased_trial(session, trial_id, body.lease_token)
    assert trial.belief_id is not None  # _leased_trial checked it
    return predict_belief(
        session, cache, trial.belief_id, s.PredictIn(action=body.action, slip=body.slip), now
    )


def update_trial_belief(
    session: Session, cache: ModelCache, trial_id: int, body: TrialUpdateIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    """Update the trial's belief with an observation's likelihoods, under the trial's lease."""
    trial = _leased_trial(session, trial_id, body.lease_token)
    assert trial.belief_id is not None
    rows = [s.Likelihood(**h.model_dump()) for h in body.likelihoods]
    return update_belief(session, cache, trial.belief_id, s.LikelihoodUpdate(likelihoods=rows), now)


def next_trial_action(
    session: Session, cache: ModelCache, trial_id: int, body: s.LeaseIn, deadline_s: float
) -> s.NextActionOut:
    """The next action of an identify trial, chosen on its belief by its own policy, horizon and
    stop test, under its lease; the seed is the trial's plus the belief's steps so far, so a
    decision is repeatable and no two decisions of a trial share one."""
    trial = _leased_trial(session, trial_id, body.lease_token)
    if trial.kind not in IDENTIFY_KINDS or trial.policy is None:
        raise InvalidInput("kind", NOT_IDENTIFY.format(trial_id=trial_id, kind=trial.kind))
    assert trial.belief_id is not None
    choice = s.NextActionIn(
        policy=trial.policy,  # type: ignore[arg-type]  # a Policy, as stored
        horizon=trial.horizon or IDENTIFY_DEFAULTS["horizon"],
        seed=trial.seed + len(belief_steps(session, trial.belief_id)),
        stop_entropy_bits=(
            IDENTIFY_DEFAULTS["stop_entropy_bits"]
            if trial.stop_entropy_bits is None
            else trial.stop_entropy_bits
        ),
    )
    return next_action(session, cache, trial.belief_id, choice, deadline_s)
