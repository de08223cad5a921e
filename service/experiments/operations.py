"""What the experiment routes do: validate, fan out one trial per case, track, complete (the
summary itself is service/experiments/summarising.py's).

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
    CaseFunnel,
    CaseOut,
    ConvergenceParams,
    ExperimentIn,
    ExperimentOut,
    GraspParams,
    IdentificationParams,
    Progress,
    RoaParams,
)
from planner.contract.summaries import RoaSummary, parse_summary
from planner.enums import (
    ExperimentKind,
    ExperimentStatus,
    RoaNoise,
    TrialStatus,
)
from planner.model import Structure
from service import convert
from service.cache import ModelCache
from service.errors import UNKNOWN_ASPECT, InvalidInput, ServiceError, known_names
from service.experiments import cases, grasp, identification
from service.experiments.plots import PLOTS
from service.experiments.summarising import final_error_xy_cm, funnels_of, summarise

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


Params = RoaParams | ConvergenceParams | IdentificationParams | GraspParams
SCHEMAS: dict[str, type[Params]] = {
    ExperimentKind.ROA: RoaParams,
    ExperimentKind.CONVERGENCE: ConvergenceParams,
    ExperimentKind.IDENTIFICATION: IdentificationParams,
    ExperimentKind.GRASP: GraspParams,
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
    elif isinstance(params, GraspParams):
        cache = cache if cache is not None else ModelCache(size=64)
        model_id, resolved = grasp.fan_out(session, cache, body, params, now, fanned)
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
    if isinstance(summary, RoaSummary):
        # The certified radius must be a pose region: the accurate one (<= the visual one).
        summary.write_back = _write_back(session, row, float(summary.accurate_radius_m or 0.0), now)
    row.summary = summary.model_dump(mode="json")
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
        kind=ExperimentKind(row.kind),
        servo_mode=row.servo_mode,
        seed=row.seed,
        params=row.params,
        status=row.status,  # type: ignore[arg-type]
        progress=progress(session, row),
        summary=parse_summary(row.kind, row.summary) if with_summary else None,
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
                final_error_xy_cm=final_error_xy_cm(trial),
                funnels=[CaseFunnel.model_validate(f) for f in funnels],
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
