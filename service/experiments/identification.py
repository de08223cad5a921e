"""The identification experiment (issue 14): fan out one identify trial per scene object, seed
and policy, and read each finished trial back as the facts its summary needs."""

from __future__ import annotations

import json
from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from db import repo
from db.repo.beliefs import history as belief_steps
from db.tables import TrialRow
from planner import contract as s
from planner.contract.experiments import ExperimentIn, IdentificationParams
from planner.enums import TrialStatus
from planner.objects import library_names
from planner.objects.goals import names_goal
from service.cache import ModelCache
from service.errors import InvalidInput
from service.experiments.identification_summary import IdentifyFacts
from service.experiments.scene_objects import declared_object, object_of

FEWER_THAN_TWO = "an identification experiment needs two or more candidate models; found {found}"
NO_LIBRARY_MODELS = (
    "no posted model is of a library object ({known}); post them (atg-worker demo-build "
    "--object NAME) or list the candidates in params.models"
)
DUPLICATE_MODEL = "list each candidate model once; {model_id} appears more than once"
UNKNOWN_SCENE_OBJECT = "unknown scene object {name!r}; library objects: {known}"
NOT_A_CANDIDATE_OBJECT = (
    "scene object {name!r} is no candidate's object, so no identification could be right; "
    "the candidates' objects: {known}"
)
MODEL_ID_MISMATCH = "model_id {model_id} is not one of the candidates {models}"
TOO_MANY_CASES = (
    "{objects} scene objects x {seeds} seeds x {policies} policies = {total} trials; at most "
    "{max_cases} per experiment"
)
# As many trials as the largest region-of-attraction grid (41 x 41), about.
MAX_CASES = 2000
# The default candidates are looked for among this many models at most.
MAX_MODELS = 10_000


def _library_candidates(session: Session) -> list[int]:
    """The newest posted model of each library object, in library order."""
    rows, _total = repo.list_models(session, MAX_MODELS, 0)
    newest: dict[str, int] = {}
    for model_id, _name, _aspects, _edges in rows:
        name = declared_object(repo.get_model(session, model_id))
        if name is not None:
            newest[name] = max(model_id, newest.get(name, 0))
    return [newest[n] for n in library_names() if n in newest]


def _candidates(session: Session, params: IdentificationParams) -> list[int]:
    if params.models is None:
        found = _library_candidates(session)
        if not found:
            raise InvalidInput(
                "params.models", NO_LIBRARY_MODELS.format(known=", ".join(library_names()))
            )
    else:
        found = []
        for mid in params.models:
            if mid in found:
                raise InvalidInput("params.models", DUPLICATE_MODEL.format(model_id=mid))
            repo.get_model(session, mid)  # 404 naming the model
            found.append(mid)
    if len(found) < 2:
        raise InvalidInput("params.models", FEWER_THAN_TWO.format(found=found))
    return found


def _scene_objects(params: IdentificationParams, objects: dict[int, str]) -> list[str]:
    chosen = params.scene_objects or list(dict.fromkeys(objects.values()))
    chosen = list(dict.fromkeys(chosen))
    for i, name in enumerate(chosen):
        if name not in library_names():
            raise InvalidInput(
                f"params.scene_objects[{i}]",
                UNKNOWN_SCENE_OBJECT.format(name=name, known=", ".join(library_names())),
            )
        if name not in objects.values():
            raise InvalidInput(
                f"params.scene_objects[{i}]",
                NOT_A_CANDIDATE_OBJECT.format(
                    name=name, known=", ".join(sorted(set(objects.values())))
                ),
            )
    return chosen


def identification_cases(
    scene_objects: Sequence[str], seeds_per_object: int, policies: Sequence[str]
) -> list[dict[str, Any]]:
    """Every (scene object, seed index, policy), policies adjacent so paired cases run close:
    {"scene_object", "seed_index", "policy"}."""
    return [
        {"scene_object": obj, "seed_index": j, "policy": policy}
        for obj in scene_objects
        for j in range(seeds_per_object)
        for policy in policies
    ]


def fan_out(
    session: Session,
    cache: ModelCache,
    body: ExperimentIn,
    params: IdentificationParams,
    now: datetime,
    out: list[tuple[dict[str, Any], TrialRow]],
) -> tuple[int, dict[str, Any]]:
    """Validate, create one identify trial (with its belief) per case into `out`; returns the
    experiment's model id (its first candidate) and its resolved params."""
    # The trials module calls back into the experiments on a trial's completion.
    from service.operations.trials import check_candidate_aspects, create_trial

    candidates = _candidates(session, params)
    if body.model_id is not None and body.model_id not in candidates:
        raise InvalidInput(
            "model_id", MODEL_ID_MISMATCH.format(model_id=body.model_id, models=candidates)
        )
    objects = {mid: object_of(repo.get_model(session, mid)) for mid in candidates}
    scene_objects = _scene_objects(params, objects)
    # Stored: every trial's checks and belief then reuse it (the cache is the request's).
    check_candidate_aspects(
        session,
        cache,
        candidates,
        {"start": params.start, "goal": params.goal},
        field_prefix="params.",
        store=True,
    )
    policies = list(dict.fromkeys(params.policies))
    total = len(scene_objects) * params.seeds_per_object * len(policies)
    if total > MAX_CASES:
        raise InvalidInput(
            "params.seeds_per_object",
            TOO_MANY_CASES.format(
                objects=len(scene_objects),
                seeds=params.seeds_per_object,
                policies=len(policies),
                total=total,
                max_cases=MAX_CASES,
            ),
        )
    for case in identification_cases(scene_objects, params.seeds_per_object, policies):
        trial_body = {
            "kind": params.trial_kind,
            "models": candidates,
            "scene_object": case["scene_object"],
            "policy": case["policy"],
            "max_actions": params.max_actions,
            "stop_entropy_bits": params.stop_entropy_bits,
            "horizon": params.horizon,
            "start": params.start,
            "goal": params.goal,
            "structure": str(params.structure),
            "servo_mode": str(body.servo_mode),
            "noise": {"profile": params.noise_profile},
            "max_iterations": params.max_iterations,
            "seed": body.seed + int(case["seed_index"]),
            "max_attempts": body.max_attempts,
        }
        trial = create_trial(
            session, cache, s.TrialIn.model_validate_json(json.dumps(trial_body)), now
        )
        out.append((case, trial))
    resolved = {
        **params.model_dump(mode="json"),
        "models": candidates,
        "scene_objects": scene_objects,
        "policies": policies,
        "candidate_objects": {str(mid): name for mid, name in objects.items()},
    }
    return candidates[0], resolved


def _true_object_probabilities(
    session: Session, trial: TrialRow, objects: dict[int, str], truth: str, n_actions: int
) -> list[float]:
    """The belief's probability of the true object after the initial observation (index 0) and
    after each identification action k (the last update before the (k+1)-th prediction)."""
    if trial.belief_id is None:
        return []
    hypotheses = repo.get_belief(session, trial.belief_id).hypotheses
    mask = [objects.get(int(mid)) == truth for mid, _aspect in hypotheses]
    out: dict[int, float] = {}
    predicted = 0
    for st in belief_steps(session, trial.belief_id):
        if st.kind == "predict":
            predicted += 1
            if predicted > n_actions:
                break
        elif st.kind == "update":
            out[predicted] = float(
                sum(float(p) for p, m in zip(st.probabilities, mask, strict=True) if m)
            )
    return [out[k] for k in sorted(out)]


def identify_facts(
    session: Session, params: dict[str, Any], case: dict[str, Any], trial: TrialRow
) -> IdentifyFacts:
    """The summary's view of one case (a dead trial has no result)."""
    objects = {int(k): str(v) for k, v in params["candidate_objects"].items()}
    truth = str(case["scene_object"])
    result = trial.result or {}
    ident = result.get("identification") or {}
    actions = ident.get("actions") or []
    goal = str(params.get("goal", "pregrasp"))
    into_goal = [
        st
        for st in result.get("steps") or []
        if st.get("kind") == "funnel" and names_goal(str(st.get("aspect")), goal)
    ]
    return IdentifyFacts(
        policy=str(case["policy"]),
        scene_object=truth,
        seed_index=int(case["seed_index"]),
        trial_id=trial.id,
        dead=trial.status == TrialStatus.DEAD,
        identified_object=None if not ident else str(ident.get("identified_object")),
        correct=bool(ident.get("correct")),
        actions=len(actions),
        stop_reason=ident.get("stop_reason"),
        decision_ms=tuple(float(a["decision_ms"]) for a in actions),
        true_object_p=tuple(
            _true_object_probabilities(session, trial, objects, truth, len(actions))
        ),
        outcome=result.get("outcome"),
        final_error_xy_cm=(
            None if result.get("final_error_xy_cm") is None else float(result["final_error_xy_cm"])
        ),
        manipulated=bool(result.get("steps")),
        goal_converged=bool(into_goal and into_goal[-1].get("converged")),
    )
