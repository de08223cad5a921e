"""What the experiment routes do: validate, fan out one trial per case, track, summarise.

Every function runs inside the caller's transaction. An experiment is created with all its
trials and case rows in one transaction; it is completed (summary stored, and for a
region-of-attraction experiment under post-slide noise, or relative noise when the aspect has
no finished post-slide experiment, the radius written back to the aspect's roa_radius_m)
exactly once, in the transaction that finishes its last trial or in the first
GET that finds every trial done or dead.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from datetime import datetime
from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session

import planner
from db import repo
from db.repo import experiments as xrepo
from db.tables import ExperimentRow, TrialRow
from planner import paper
from planner.contract.experiments import (
    CaseOut,
    ConvergenceParams,
    ExperimentIn,
    ExperimentOut,
    IdentificationParams,
    Progress,
    RoaParams,
)
from planner.enums import (
    ExperimentKind,
    ExperimentStatus,
    ProfileName,
    RoaNoise,
    TrialKind,
    TrialStatus,
)
from planner.model import Structure
from service import convert
from service.cache import ModelCache
from service.errors import UNKNOWN_ASPECT, InvalidInput, ServiceError, known_names
from service.experiments import cases, identification
from service.experiments import summary as summ
from service.experiments.identification_summary import identification_summary
from service.experiments.plots import PLOTS

NO_FUNNEL = "aspect {name!r} has no funnel (roa_radius_m is 0); aspects with a funnel: {known}"
NO_OBSERVATION = "aspect {name!r} has no stored observation to servo to; observed: {known}"
SLIDE_COUNT = (
    "the funnel-slide-funnel plan {start} -> {goal} has {n} slide(s) ({slides}); the convergence "
    "test needs exactly 2"
)
NOT_FINISHED = "experiment {id} is still running ({finished} of {total} cases finished)"
UNKNOWN_PLOT = "unknown plot {name!r} for a {kind} experiment; known: {known}"
WRITE_BACK_ZERO = "not written: a radius of 0 would remove the aspect's funnel"
WRITE_BACK_OBJECT = "not written: certificates compare slide errors with kinematic (relative) noise"
WRITE_BACK_SUPERSEDED = (
    "not written: the post-slide experiment {id} of this aspect set its radius (it measures the "
    "error a slide really leaves)"
)
NO_PREDECESSOR = (
    "aspect {name!r} has no slide edge into it, so post-slide noise has no slide to push; "
    "aspects with one: {known}"
)
MODEL_ID_REQUIRED = "a {kind} experiment needs model_id"


class ExperimentNotFinished(ServiceError):
    status_code = 409


class UnknownPlot(ServiceError):
    status_code = 404


Params = RoaParams | ConvergenceParams | IdentificationParams
SCHEMAS: dict[str, type[Params]] = {
    ExperimentKind.ROA: RoaParams,
    ExperimentKind.CONVERGENCE: ConvergenceParams,
    ExperimentKind.IDENTIFICATION: IdentificationParams,
}


def parse_params(kind: str, params: dict[str, Any]) -> Params:
    """The kind's params, validated (422 naming params.<field> and what is expected)."""
    schema = SCHEMAS[kind]
    try:
        return schema.model_validate(params)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first.get("loc", ()))
        raise InvalidInput(f"params.{loc}" if loc else "params", str(first["msg"])) from None


def _trial_row(
    body: ExperimentIn,
    start: str,
    goal: str,
    structure: str,
    noise: dict[str, Any],
    max_iterations: int,
    seed: int,
    plan_json: dict[str, Any],
    now: datetime,
    replan: bool = True,
) -> TrialRow:
    assert body.model_id is not None  # create_experiment checked it
    return TrialRow(
        model_id=body.model_id,
        start=start,
        goal=goal,
        structure=structure,
        servo_mode=str(body.servo_mode),
        noise=noise,
        max_iterations=max_iterations,
        replan=replan,
        seed=seed,
        status=TrialStatus.QUEUED,
        attempts=0,
        max_attempts=body.max_attempts,
        lease_s=30.0,
        plan=plan_json,
        created_at=now,
        updated_at=now,
    )


def _plan_json(model: planner.ObjectModel, start: str, goal: str, structure: str) -> Any:
    return convert.plan_out(planner.plan(model, goal, structure, start=start)).model_dump(
        mode="json"
    )


def create_experiment(
    session: Session, body: ExperimentIn, now: datetime, cache: ModelCache | None = None
) -> ExperimentRow:
    """Validate, then insert the experiment, one queued trial per case and the case rows."""
    params = parse_params(body.kind, body.params)
    fanned: list[tuple[dict[str, Any], TrialRow]] = []
    if isinstance(params, IdentificationParams):
        cache = cache if cache is not None else ModelCache(size=64)
        model_id, resolved = identification.fan_out(session, cache, body, params, now, fanned)
    else:
        if body.model_id is None:
            raise InvalidInput("model_id", MODEL_ID_REQUIRED.format(kind=body.kind))
        model_id = body.model_id
        model_row = repo.get_model(session, model_id)
        model = convert.row_to_domain(model_row)
        if isinstance(params, RoaParams):
            resolved = _roa_fan_out(session, body, params, model_row.id, model, now, fanned)
        else:
            resolved = _convergence_fan_out(body, params, model, now, fanned)
    row = ExperimentRow(
        model_id=model_id,
        kind=body.kind,
        servo_mode=str(body.servo_mode),
        seed=body.seed,
        params=resolved,
        status=ExperimentStatus.RUNNING,
        cases_total=len(fanned),
        created_at=now,
        updated_at=now,
    )
    return xrepo.add_experiment(session, row, fanned)


def _roa_fan_out(
    session: Session,
    body: ExperimentIn,
    params: RoaParams,
    model_id: int,
    model: planner.ObjectModel,
    now: datetime,
    out: list[tuple[dict[str, Any], TrialRow]],
) -> dict[str, Any]:
    names = [a.name for a in model.aspects]
    if params.aspect not in names:
        raise InvalidInput(
            "params.aspect", UNKNOWN_ASPECT.format(name=params.aspect, known=known_names(names))
        )
    aspect = model.aspect(params.aspect)
    with_funnel = [a.name for a in model.aspects if a.roa_radius_m > 0.0]
    if aspect.roa_radius_m <= 0.0:
        raise InvalidInput(
            "params.aspect", NO_FUNNEL.format(name=aspect.name, known=known_names(with_funnel))
        )
    observed_ids = repo.observed_aspect_ids(session, model_id)
    row = repo.get_model(session, model_id)
    observed = [a.name for a in row.aspects if a.id in observed_ids]
    if aspect.name not in observed:
        raise InvalidInput(
            "params.aspect", NO_OBSERVATION.format(name=aspect.name, known=known_names(observed))
        )
    half_range_m = params.half_range_m or paper.default_half_range_m(
        aspect.name, aspect.roa_radius_m
    )
    start, slide = aspect.name, None
    if params.noise == RoaNoise.POST_SLIDE:
        start, slide = _predecessor(model, aspect.name)
    plan_json = _plan_json(model, start, aspect.name, Structure.FUNNEL_SLIDE_FUNNEL)
    extra: dict[str, Any] = {}
    if slide is not None:
        # The worker opens with a funnel into a start that has a region of attraction.
        opening = [start] if model.aspect(start).roa_radius_m > 0.0 else []
        _check_funnels_observed(plan_json, opening, observed)
        extra = {"predecessor": start, "slide_action": slide}
    for i, case in enumerate(cases.roa_cases(half_range_m, params.grid_size)):
        noise = cases.roa_trial_noise(case, params.noise, params.noise_profile, slide)
        trial = _trial_row(
            body,
            start,
            aspect.name,
            Structure.FUNNEL_SLIDE_FUNNEL,
            noise,
            params.max_iterations,
            body.seed + i,
            plan_json,
            now,
            # A post-slide cell measures the funnel from wherever the slide put the hand, as the
            # relative grid does from its displaced start: no replan on the filter's belief.
            replan=slide is None,
        )
        out.append((case, trial))
    return {
        **params.model_dump(mode="json"),
        "half_range_m": half_range_m,
        "cell_spacing_m": paper.cell_spacing_m(half_range_m, params.grid_size),
        "previous_roa_radius_m": aspect.roa_radius_m,
        "roa_radii_m": _radii(model),
        **extra,
    }


def _radii(model: planner.ObjectModel) -> dict[str, float]:
    """Every aspect's roa_radius_m when the experiment was created: the certificates its
    trials ran with."""
    return {a.name: a.roa_radius_m for a in model.aspects}


def _predecessor(model: planner.ObjectModel, aspect: str) -> tuple[str, str]:
    """(source, slide action) of the first slide edge into the aspect, in model order."""
    kinds = {a.name: str(a.kind) for a in model.actions}
    into = [e for e in model.edges if e.target == aspect and kinds[e.action] == "slide"]
    if not into:
        with_slide = {e.target for e in model.edges if kinds[e.action] == "slide"}
        raise InvalidInput(
            "params.aspect", NO_PREDECESSOR.format(name=aspect, known=known_names(with_slide))
        )
    return into[0].source, into[0].action


def _check_funnels_observed(
    plan_json: dict[str, Any], opening: Sequence[str], observed: Sequence[str]
) -> None:
    funnels = [*opening, *(s["target"] for s in plan_json["steps"] if s["kind"] == "funnel")]
    for aspect in funnels:
        if aspect not in observed:
            raise InvalidInput(
                "params.aspect", NO_OBSERVATION.format(name=aspect, known=known_names(observed))
            )


def _convergence_fan_out(
    body: ExperimentIn,
    params: ConvergenceParams,
    model: planner.ObjectModel,
    now: datetime,
    out: list[tuple[dict[str, Any], TrialRow]],
) -> dict[str, Any]:
    names = [a.name for a in model.aspects]
    for field, name in (("params.start", params.start), ("params.goal", params.goal)):
        if name not in names:
            raise InvalidInput(field, UNKNOWN_ASPECT.format(name=name, known=known_names(names)))
    fsf = planner.plan(model, params.goal, Structure.FUNNEL_SLIDE_FUNNEL, start=params.start)
    slides = [s.action for s in fsf.steps if str(s.kind) == "slide"]
    if len(slides) != 2:
        raise InvalidInput(
            "params.goal",
            SLIDE_COUNT.format(
                start=params.start, goal=params.goal, n=len(slides), slides=", ".join(slides)
            ),
        )
    funnel_aspects = [s.target for s in fsf.steps if str(s.kind) == "funnel"]
    structures = list(dict.fromkeys(params.structures))
    plans = {s: _plan_json(model, params.start, params.goal, s) for s in structures}
    generated = cases.convergence_cases(
        params.slide1_magnitudes_m,
        params.slide2_magnitudes_m,
        params.directions,
        params.direction_phase_rad,
        structures,
    )
    for case in generated:
        noise = cases.convergence_trial_noise(case, slides, params.noise_profile)
        structure = case["structure"]
        trial = _trial_row(
            body,
            params.start,
            params.goal,
            structure,
            noise,
            params.max_iterations,
            body.seed + int(case["case"]),  # the same seed for every structure of a case
            plans[structure],
            now,
        )
        out.append((case, trial))
    return {
        **params.model_dump(mode="json"),
        "structures": structures,
        "slide_actions": slides,
        "funnel_aspects": funnel_aspects,
        "roa_radii_m": _radii(model),
    }


# --- reading results --------------------------------------------------------------------------


def funnels_of(trial: TrialRow) -> list[dict[str, Any]]:
    """[{"aspect", "converged", "iterations"}] of the trial's funnel steps, in order."""
    steps = (trial.result or {}).get("steps", [])
    return [
        {
            "aspect": s.get("aspect"),
            "converged": bool(s.get("converged")),
            "iterations": s.get("iterations"),
        }
        for s in steps
        if s.get("kind") == "funnel"
    ]


def _final_error(trial: TrialRow) -> float | None:
    value = (trial.result or {}).get("final_error_xy_cm")
    return None if value is None else float(value)


def _number(value: Any) -> float | None:
    return None if value is None else float(value)


def trial_facts(trial: TrialRow) -> summ.TrialFacts:
    """The summary's view of a finished trial's result (fields it did not report are None)."""
    result = trial.result or {}
    steps = tuple(_step_facts(s) for s in result.get("steps", []))
    return summ.TrialFacts(steps, result.get("tool_out_of_stand"), _start_unreachable(trial))


def _step_facts(s: dict[str, Any]) -> summ.StepFacts:
    return summ.StepFacts(
        kind=str(s.get("kind")),
        aspect=str(s.get("aspect")),
        converged=s.get("converged"),
        error_cm=_number(s.get("error_cm")),
        start_error_xy_cm=_number(s.get("start_error_xy_cm")),
        max_excursion_cm=_number(s.get("max_excursion_cm")),
        tool_displacement_cm=_number(s.get("tool_displacement_cm")),
        start_error_cm=_number(s.get("start_error_cm")),
    )


def _start_unreachable(trial: TrialRow) -> bool:
    """A finished trial whose start state could not be set up (its result says so), which no
    funnel case is."""
    result = trial.result or {}
    return (
        trial.status == TrialStatus.DONE
        and not result.get("steps")
        and result.get("start_unreachable") is True
    )


def _case_funnel(funnels: list[dict[str, Any]], aspect: str | None) -> dict[str, Any] | None:
    """The funnel a case is judged by: the first one, or with `aspect` the last one into it."""
    if aspect is None:
        return funnels[0] if funnels else None
    into = [f for f in funnels if f.get("aspect") == aspect]
    return into[-1] if into else None


def roa_outcomes(
    pairs: Sequence[tuple[Any, TrialRow]], last_into: str | None = None
) -> list[summ.RoaOutcome]:
    """last_into: judge each case by its last funnel into this aspect (post-slide grids)."""
    out = []
    for case, trial in pairs:
        steps = (trial.result or {}).get("steps", [])
        step = _case_funnel([s for s in steps if s.get("kind") == "funnel"], last_into)
        before = steps[: steps.index(step)] if step is not None else []
        out.append(
            summ.RoaOutcome(
                row=int(case.params["row"]),
                col=int(case.params["col"]),
                dead=trial.status == TrialStatus.DEAD,
                converged=bool(step and step.get("converged")),
                iterations=None if step is None else step.get("iterations"),
                final_error_xy_cm=_final_error(trial),
                excluded=(trial.result or {}).get("reason") if _start_unreachable(trial) else None,
                false_convergence=step is not None and summ.is_false_convergence(_step_facts(step)),
                tool_moved_before=any(
                    (_number(s.get("tool_displacement_cm")) or 0.0)
                    > paper.START_SETUP_TOOL_DISPLACEMENT_MAX_CM
                    for s in before
                ),
            )
        )
    return out


def convergence_outcomes(pairs: Sequence[tuple[Any, TrialRow]]) -> list[summ.ConvergenceOutcome]:
    out = []
    for case, trial in pairs:
        converged: dict[str, bool] = {}
        for f in funnels_of(trial):
            converged[str(f["aspect"])] = f["converged"]  # the last funnel into an aspect counts
        p = case.params
        out.append(
            summ.ConvergenceOutcome(
                case=int(p["case"]),
                structure=str(p["structure"]),
                slide1_xy_m=(float(p["slide1_xy_m"][0]), float(p["slide1_xy_m"][1])),
                slide2_xy_m=(float(p["slide2_xy_m"][0]), float(p["slide2_xy_m"][1])),
                dead=trial.status == TrialStatus.DEAD,
                converged=converged,
                final_error_xy_cm=_final_error(trial),
            )
        )
    return out


def _radii_of(params: dict[str, Any]) -> dict[str, float]:
    """The radii the experiment's trials ran with (experiments from before roa_radii_m was
    stored know only their own aspect's)."""
    if "roa_radii_m" in params:
        return {str(k): float(v) for k, v in params["roa_radii_m"].items()}
    if "previous_roa_radius_m" in params:
        return {str(params["aspect"]): float(params["previous_roa_radius_m"])}
    return {}


def summarise(
    session: Session, row: ExperimentRow, pairs: Sequence[tuple[Any, TrialRow]]
) -> dict[str, Any]:
    p = row.params
    if row.kind == ExperimentKind.IDENTIFICATION:
        facts = [identification.identify_facts(session, p, c.params, t) for c, t in pairs]
        objects = list(dict.fromkeys(p["candidate_objects"].values()))
        manipulate = p.get("trial_kind") == TrialKind.IDENTIFY_THEN_MANIPULATE
        return identification_summary(facts, p["policies"], objects, manipulate)
    finished = [trial_facts(t) for _c, t in pairs if t.status != TrialStatus.DEAD]
    # Experiments from before noise profiles ran in today's world, the ideal one.
    noise = summ.noise_summary(
        finished, _radii_of(p), str(p.get("noise_profile", ProfileName.IDEAL))
    )
    if row.kind == ExperimentKind.ROA:
        axis = paper.grid_axis_m(float(p["half_range_m"]), int(p["grid_size"]))
        last_into = str(p["aspect"]) if p.get("noise") == RoaNoise.POST_SLIDE else None
        result = summ.roa_summary(
            roa_outcomes(pairs, last_into),
            int(p["grid_size"]),
            axis,
            float(p["cell_spacing_m"]),
            float(p.get("accuracy_tolerance_cm", 1.0)),
        )
        return {**result, **noise}
    outcomes = convergence_outcomes(pairs)
    result = summ.convergence_summary(outcomes, list(p["funnel_aspects"]))
    result.update(noise)
    result.update(summ.slide_slide_noise(outcomes))
    result["table1_markdown"] = summ.table1_markdown(result)
    return result


# --- progress and completion ------------------------------------------------------------------


def progress(session: Session, row: ExperimentRow) -> Progress:
    c = xrepo.status_counts(session, row.id)
    done, dead, cancelled = c[TrialStatus.DONE], c[TrialStatus.DEAD], c[TrialStatus.CANCELLED]
    return Progress(
        total=row.cases_total,
        queued=c[TrialStatus.QUEUED],
        leased=c[TrialStatus.LEASED],
        done=done,
        dead=dead,
        cancelled=cancelled,
        finished=done + dead + cancelled,
    )


def _write_back(session: Session, row: ExperimentRow, radius_m: float, now: datetime) -> str:
    """Set the aspect's roa_radius_m to the measured radius; returns what was done."""
    noise = row.params.get("noise")
    if noise not in (RoaNoise.RELATIVE, RoaNoise.POST_SLIDE):
        return WRITE_BACK_OBJECT
    if radius_m <= 0.0:
        return WRITE_BACK_ZERO
    if noise == RoaNoise.RELATIVE:
        post_slide = xrepo.done_roa_experiment(
            session, row.model_id, str(row.params["aspect"]), RoaNoise.POST_SLIDE
        )
        if post_slide is not None:
            return WRITE_BACK_SUPERSEDED.format(id=post_slide.id)
    model_row = repo.get_model(session, row.model_id)
    aspect = repo.find_aspect(model_row, str(row.params["aspect"]))
    if aspect is None:
        return f"not written: aspect {row.params['aspect']!r} no longer exists"
    aspect.roa_radius_m = radius_m
    repo.touch_model(model_row, now)
    row.written_roa_radius_m = radius_m
    return f"written: roa_radius_m = {radius_m:.4f} m (was {row.params['previous_roa_radius_m']})"


def complete_if_finished(session: Session, row: ExperimentRow, now: datetime) -> bool:
    """Store the summary (and write the radius back) once every trial is done, dead or
    cancelled."""
    if row.status != ExperimentStatus.RUNNING:
        return False
    if progress(session, row).finished < row.cases_total:
        return False
    # Cancelled trials never ran: the summary is over the ones that finished.
    pairs = [
        (c, t)
        for c, t in xrepo.cases_with_trials(session, row.id)
        if t.status != TrialStatus.CANCELLED
    ]
    summary = summarise(session, row, pairs)
    if row.kind == ExperimentKind.ROA:
        # The certified radius must be a pose region: the accurate one (<= the visual one).
        summary["write_back"] = _write_back(session, row, float(summary["accurate_radius_m"]), now)
    row.summary = summary
    row.status = ExperimentStatus.DONE
    row.completed_at = now
    row.updated_at = now
    session.flush()
    return True


# --- output -----------------------------------------------------------------------------------


def experiment_out(
    session: Session, row: ExperimentRow, with_summary: bool = True
) -> ExperimentOut:
    done = row.status == ExperimentStatus.DONE
    return ExperimentOut(
        id=row.id,
        model_id=row.model_id,
        kind=row.kind,
        servo_mode=row.servo_mode,
        seed=row.seed,
        params=row.params,
        status=row.status,  # type: ignore[arg-type]
        progress=progress(session, row),
        summary=row.summary if with_summary else None,
        written_roa_radius_m=row.written_roa_radius_m,
        plots=sorted(PLOTS[row.kind]) if done else [],
        created_at=convert.utc(row.created_at),
        updated_at=convert.utc(row.updated_at),
        completed_at=None if row.completed_at is None else convert.utc(row.completed_at),
    )


def case_outs(session: Session, row: ExperimentRow) -> list[CaseOut]:
    out = []
    for case, trial in xrepo.cases_with_trials(session, row.id):
        funnels = funnels_of(trial)
        out.append(
            CaseOut(
                case_index=case.case_index,
                trial_id=trial.id,
                status=trial.status,
                params=case.params,
                outcome=(trial.result or {}).get("outcome"),
                converged=all(f["converged"] for f in funnels) if funnels else None,
                iterations=funnels[0]["iterations"] if funnels else None,
                final_error_xy_cm=_final_error(trial),
                funnels=funnels,
            )
        )
    return out


class PlotCache:
    """Rendered PNGs of finished experiments (immutable once done), least recently used out."""

    def __init__(self, size: int = 64) -> None:
        self.size = size
        self._items: OrderedDict[tuple[int, str], bytes] = OrderedDict()

    def get(self, key: tuple[int, str]) -> bytes | None:
        png = self._items.get(key)
        if png is not None:
            self._items.move_to_end(key)
        return png

    def put(self, key: tuple[int, str], png: bytes) -> None:
        self._items[key] = png
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)


def plot_png(row: ExperimentRow, name: str, finished: int, cache: PlotCache) -> bytes:
    known = PLOTS[row.kind]
    if name not in known:
        raise UnknownPlot(
            "name", UNKNOWN_PLOT.format(name=name, kind=row.kind, known=known_names(list(known)))
        )
    if row.status != ExperimentStatus.DONE or row.summary is None:
        raise ExperimentNotFinished(
            "status", NOT_FINISHED.format(id=row.id, finished=finished, total=row.cases_total)
        )
    key = (row.id, name)
    png = cache.get(key)
    if png is None:
        experiment = {"params": row.params, "servo_mode": row.servo_mode, "kind": row.kind}
        png = known[name](row.summary, experiment)
        cache.put(key, png)
    return png
