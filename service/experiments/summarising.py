"""Reading finished trials back as the summaries' facts, and summarising an experiment: the
typed summary of its kind (planner.contract.summaries), built by the pure functions of
summary.py and identification_summary.py."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy.orm import Session

from db.tables import ExperimentRow, TrialRow
from planner import paper
from planner.contract.summaries import ConvergenceSummary, RoaSummary, Summary
from planner.enums import ExperimentKind, ProfileName, RoaNoise, TrialKind, TrialStatus
from service.experiments import grasp, identification
from service.experiments import summary as summ
from service.experiments.identification_summary import identification_summary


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


def final_error_xy_cm(trial: TrialRow) -> float | None:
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
                final_error_xy_cm=final_error_xy_cm(trial),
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
                final_error_xy_cm=final_error_xy_cm(trial),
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
) -> Summary:
    """The summary of the experiment's kind (a region of attraction's without its write_back)."""
    p = row.params
    if row.kind == ExperimentKind.GRASP:
        return grasp.grasp_summary(p, [grasp.grasp_facts(c.params, t) for c, t in pairs])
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
        grid = summ.roa_summary(
            roa_outcomes(pairs, last_into),
            int(p["grid_size"]),
            axis,
            float(p["cell_spacing_m"]),
            float(p.get("accuracy_tolerance_cm", 1.0)),
        )
        return RoaSummary.model_validate({**grid.model_dump(), **noise.model_dump()})
    outcomes = convergence_outcomes(pairs)
    figures = summ.convergence_summary(outcomes, list(p["funnel_aspects"]))
    return ConvergenceSummary.model_validate(
        {
            **figures.model_dump(),
            **noise.model_dump(),
            **summ.slide_slide_noise(outcomes),
            "table1_markdown": summ.table1_markdown(figures),
        }
    )
