"""The grasp experiment (issue 26, decision 0046): fan out `trials_per_model` grasp trials per
model of a robot with a gripper, and summarise each model's trials by ground truth's judgement
(evaluation only) with Wilson 95 % intervals, beside how often the robot's own verdicts agreed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from db import repo
from db.tables import TrialRow
from planner import ActionKind
from planner import contract as s
from planner.contract.experiments import ExperimentIn, GraspParams
from planner.contract.summaries import GraspObjectSummary, GraspSummary, Rate
from planner.enums import TrialKind, TrialStatus
from planner.intervals import wilson_interval_95
from planner.objects import library_names
from service import convert
from service.cache import ModelCache
from service.errors import InvalidInput
from service.experiments.scene_objects import declared_object, object_of

NO_GRASP_MODELS = (
    "no posted model of a library object is of a robot that grasps; post them (atg-worker "
    "demo-build --robot fetch --object NAME) or list them in params.models"
)
CANNOT_GRASP = "model {model_id} ({name}) cannot grasp: {refusal}"
DUPLICATE_MODEL = "list each model once; {model_id} appears more than once"
MODEL_ID_MISMATCH = "model_id {model_id} is not one of the experiment's models {models}"
TOO_MANY_CASES = "{models} models x {trials} trials = {total} trials; at most {max_cases}"
# As many trials as the largest region-of-attraction grid (41 x 41), about.
MAX_CASES = 2000
# The default models are looked for among this many models at most.
MAX_MODELS = 10_000


def _grasps(session: Session, model_id: int) -> tuple[bool, str, str]:
    """(whether the model's robot can grasp, its name, why not)."""
    row = repo.get_model(session, model_id)
    robot = convert.row_to_domain(row).robot
    return robot.can(ActionKind.GRASP), row.name, robot.refusal(ActionKind.GRASP)


def _default_models(session: Session) -> list[int]:
    """The newest posted model of each library object whose robot grasps, in library order."""
    rows, _total = repo.list_models(session, MAX_MODELS, 0)
    newest: dict[str, int] = {}
    for model_id, _name, _aspects, _edges in rows:
        name = declared_object(repo.get_model(session, model_id))
        if name is not None and _grasps(session, model_id)[0]:
            newest[name] = max(model_id, newest.get(name, 0))
    return [newest[n] for n in library_names() if n in newest]


def _models(session: Session, params: GraspParams) -> list[int]:
    if params.models is None:
        found = _default_models(session)
        if not found:
            raise InvalidInput("params.models", NO_GRASP_MODELS)
        return found
    found = []
    for i, mid in enumerate(params.models):
        if mid in found:
            raise InvalidInput("params.models", DUPLICATE_MODEL.format(model_id=mid))
        can, name, refusal = _grasps(session, mid)  # 404 naming the model
        if not can:
            raise InvalidInput(
                f"params.models[{i}]",
                CANNOT_GRASP.format(model_id=mid, name=name, refusal=refusal),
            )
        found.append(mid)
    return found


def fan_out(
    session: Session,
    cache: ModelCache,
    body: ExperimentIn,
    params: GraspParams,
    now: datetime,
    out: list[tuple[dict[str, Any], TrialRow]],
) -> tuple[int, dict[str, Any]]:
    """Validate, create one grasp trial per (model, trial index) into `out`; returns the
    experiment's model id (its first model) and its resolved params."""
    from service.operations.trials import create_trial

    models = _models(session, params)
    if body.model_id is not None and body.model_id not in models:
        raise InvalidInput(
            "model_id", MODEL_ID_MISMATCH.format(model_id=body.model_id, models=models)
        )
    total = len(models) * params.trials_per_model
    if total > MAX_CASES:
        raise InvalidInput(
            "params.trials_per_model",
            TOO_MANY_CASES.format(
                models=len(models), trials=params.trials_per_model, total=total,
                max_cases=MAX_CASES,
            ),
        )  # fmt: skip
    objects = {mid: object_of(repo.get_model(session, mid)) for mid in models}
    for mid in models:
        for j in range(params.trials_per_model):
            trial_body = {
                "kind": TrialKind.GRASP,
                "model_id": mid,
                "start": params.start,
                "goal": params.goal,
                "structure": str(params.structure),
                "noise": {"profile": params.noise_profile},
                "seed": body.seed + j,
                "max_attempts": body.max_attempts,
            }
            trial = create_trial(
                session, cache, s.TrialIn.model_validate_json(json.dumps(trial_body)), now
            )
            out.append(({"model_id": mid, "object": objects[mid], "seed_index": j}, trial))
    resolved = {
        **params.model_dump(mode="json"),
        "models": models,
        "model_objects": {str(mid): name for mid, name in objects.items()},
    }
    return models[0], resolved


@dataclass(frozen=True, slots=True)
class GraspFacts:
    """The summary's view of one finished grasp trial (ground truth's fields; None: the trial
    is dead or reported no grasp)."""

    model_id: int
    dead: bool
    grasp: dict[str, Any] | None
    knocked_out: bool


def grasp_facts(case: dict[str, Any], trial: TrialRow) -> GraspFacts:
    result = trial.result or {}
    grasp = result.get("grasp")
    lifted = bool(grasp and grasp.get("lifted"))
    return GraspFacts(
        model_id=int(case["model_id"]),
        dead=trial.status == TrialStatus.DEAD,
        grasp=grasp,
        # Out of the stand without having been lifted: knocked out (a lifted tool that is not
        # placed is out of the stand too, in the hand).
        knocked_out=bool(result.get("tool_out_of_stand")) and not lifted,
    )


def wilson_95(count: int, n: int) -> Rate:
    """count of n with its Wilson score 95 % interval (no interval without trials)."""
    if n == 0:
        return Rate(count=count, n=n, rate=None, low=None, high=None)
    low, high = wilson_interval_95(count, n)
    return Rate(count=count, n=n, rate=count / n, low=low, high=high)


def _agrees(grasp: dict[str, Any]) -> bool:
    """The robot's verdicts (grasped, lifted, placed; a step that did not run: not done) are
    ground truth's."""
    verdict = grasp.get("robot_verdict") or {}
    return all(bool(verdict.get(k)) == bool(grasp.get(k)) for k in ("grasped", "lifted", "placed"))


def _mean(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def object_summary(name: str, model_id: int, facts: Sequence[GraspFacts]) -> GraspObjectSummary:
    """One model's row (or every model's, for the total)."""
    n = len(facts)
    grasps = [f.grasp for f in facts if f.grasp is not None]

    def count(test: str) -> int:
        return sum(1 for g in grasps if g.get(test))

    held = sum(1 for g in grasps if g.get("grasped") and g.get("lifted") and not g.get("dropped"))
    return GraspObjectSummary(
        object=name,
        model_id=model_id,
        trials=n,
        dead=sum(1 for f in facts if f.dead),
        no_grasp_result=sum(1 for f in facts if f.grasp is None and not f.dead),
        grasp_lift_hold=wilson_95(held, n),
        placed=wilson_95(count("placed"), n),
        dropped=wilson_95(count("dropped"), n),
        knocked_out=wilson_95(sum(1 for f in facts if f.knocked_out), n),
        verdict_agreement=wilson_95(sum(1 for g in grasps if _agrees(g)), len(grasps)),
        mean_slip_cm=_mean([float(g["slip_cm"]) for g in grasps if g.get("lifted")]),
        mean_max_grip_force_n=_mean([float(g["max_grip_force_n"]) for g in grasps]),
    )


def grasp_summary(params: dict[str, Any], facts: Sequence[GraspFacts]) -> GraspSummary:
    """Every model's row in the params' order, and the total over all of them."""
    objects = {int(k): str(v) for k, v in params["model_objects"].items()}
    rows = [
        object_summary(objects[mid], mid, [f for f in facts if f.model_id == mid])
        for mid in (int(m) for m in params["models"])
    ]
    return GraspSummary(
        cases=len(facts),
        dead_cases=sum(1 for f in facts if f.dead),
        objects=rows,
        total=object_summary("all", 0, facts),
    )
