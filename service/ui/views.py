"""View-models: what each page shows, built from the operations layer and the repository.

Each function runs inside the caller's read transaction and returns plain data for a template.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

import planner
from db import repo
from db.repo import experiments as xrepo
from db.tables import ModelRow, TrialRow
from planner.cache import forget
from planner.contract.experiments import Progress
from planner.enums import ExperimentStatus, TrialStatus
from planner.plan import plan_graph
from service.cache import VersionCache
from service.experiments import operations as xops
from service.experiments.plots import PLOTS
from service.operations import beliefs as belief_ops
from service.ui import charts, graph, queries
from service.ui.collector import collector_paused
from service.ui.queries import trial_image_names

EDGES_PER_PAGE = 200


@dataclass(frozen=True, slots=True)
class PlanView:
    plan: planner.Plan
    steps: Sequence[planner.PlanStep]
    broken: Mapping[int, str]


@dataclass(frozen=True, slots=True)
class ModelBase:
    """What the model page shows that depends on the model's version only (cached per version,
    as the REST body is): the graph drawn, the tables' rows, the analysis."""

    id: int
    name: str
    description: str
    created_at: datetime
    nodes: Sequence[graph.Node]
    edges: Sequence[graph.Edge]
    actions: Sequence[planner.Action]
    analysis: planner.Analysis
    drawing: graph.Drawing
    robot: planner.Robot = planner.TORSO


class ModelPageCache(VersionCache[ModelBase]):
    """ModelBase per model version."""


@dataclass(frozen=True, slots=True)
class ModelView:
    base: ModelBase
    svg: str
    plan: PlanView | None
    edges_offset: int
    edges_per_page: int = EDGES_PER_PAGE


def image_url(model_id: int, aspect: str) -> str:
    return f"/ui/models/{model_id}/aspects/{aspect}/image.png"


def overlay(p: planner.Plan) -> graph.PlanOverlay:
    # Every step but a funnel runs one edge (slides and the gripper's grasp, lift, ...).
    slides = {f"{s.source}->{s.target}:{s.action}": s.index for s in p.steps if s.kind != "funnel"}
    funnels = {s.target: s.index for s in p.steps if s.kind == "funnel"}
    return graph.PlanOverlay(
        slides, funnels, {b.index: b.reason for b in p.broken}, p.start, p.goal
    )


def model_base(session: Session, model_id: int) -> ModelBase:
    head = queries.model_head(session, model_id)
    g = queries.model_graph(session, model_id, head.name)
    domain = g.model
    nodes = [
        graph.Node(
            a.name,
            a.epsilon_radius_m,
            a.roa_radius_m,
            image_url(model_id, a.name) if a.name in g.observed else None,
        )
        for a in domain.aspects
    ]
    # The plan graph analyse() compiles holds P(target | source, a) of every edge already.
    probabilities: Sequence[float] = (
        plan_graph(domain).edge_probability.tolist() if domain.edges else []
    )
    es = domain.edges
    edges = graph.EdgeTable(
        g.edge_ids,
        [e.source for e in es],
        [e.target for e in es],
        [e.action for e in es],
        probabilities,
        [e.stats.successes for e in es],
        [e.stats.failures for e in es],
        [e.error_bound_m for e in es],
    )
    analysis = planner.analyse(domain)
    # This model is built for the page only: its compiled graph must not outlive it in the
    # planner's cache (a 10,000-edge graph per model version would pile up there).
    forget(domain)
    return ModelBase(
        id=model_id,
        name=head.name,
        description=head.description,
        created_at=head.created_at,
        nodes=nodes,
        edges=edges,
        actions=domain.actions,
        analysis=analysis,
        drawing=graph.draw(nodes, edges),
        robot=domain.robot,
    )


def model_view(
    session: Session,
    pages: ModelPageCache,
    model_id: int,
    plan: planner.Plan | None = None,
    edges_offset: int = 0,
) -> ModelView:
    version = repo.model_version(session, model_id)
    base = pages.get(model_id, version)
    if base is None:
        with collector_paused():
            base = model_base(session, model_id)
        pages.put(model_id, version, base)
    plan_view = None
    if plan is not None:
        plan_view = PlanView(plan, plan.steps, {b.index: b.reason for b in plan.broken})
    return ModelView(
        base=base,
        svg=graph.svg(base.drawing, overlay(plan) if plan is not None else None),
        plan=plan_view,
        edges_offset=edges_offset,
    )


# --- trials -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class StepView:
    step: Mapping[str, Any]
    images: Sequence[tuple[str, str]]  # (label, url)
    potential_svg: str | None


@dataclass(frozen=True, slots=True)
class TrialView:
    trial: TrialRow
    model_name: str | None
    result: Mapping[str, Any] | None
    steps: Sequence[StepView]
    other_images: Sequence[tuple[str, str]]
    belief_svg: str
    model_belief_svg: str | None
    belief_source: str
    experiment_id: int | None
    video_url: str | None = None  # the head-camera video, when the result has one


def _step_label(kind: str, action: str | None, observation: str | None) -> str:
    if kind == "predict" and action:
        return f"predict {action}"
    if kind == "update" and observation:
        return f"see {observation.removeprefix('appearance:')}"
    return kind


@dataclass(frozen=True, slots=True)
class BeliefSeries:
    """The belief after each step (per hypothesis), per model when it spans several, and where
    the numbers come from."""

    points: list[charts.BeliefPoint]
    model_points: list[charts.BeliefPoint]
    source: str


def belief_series(session: Session, trial: TrialRow) -> BeliefSeries:
    """The trial's belief history (every create, predict and update of its belief) when it has
    one, else the most likely aspect each step of its result reported (a point belief per
    step). A history of its creation only (a worker that did not step the belief) is no history."""
    belief_id = trial.belief_id
    if belief_id is not None:
        steps = belief_ops.history(session, belief_id).steps
        if len(steps) > 1:
            models = {d.model_id for st in steps for d in st.distribution}
            names = queries.model_names(session) if len(models) > 1 else {}
            points, per_model = [], []
            for st in steps:
                probs: dict[str, float] = {}
                marginal: dict[str, float] = {}
                for d in st.distribution:
                    model = str(names.get(d.model_id, d.model_id))
                    key = f"{model}:{d.aspect}" if names else d.aspect
                    probs[key] = probs.get(key, 0.0) + d.p
                    marginal[model] = marginal.get(model, 0.0) + d.p
                label = f"{st.index} {_step_label(st.kind, st.action, st.observation)}"
                points.append(charts.BeliefPoint(label, probs))
                per_model.append(charts.BeliefPoint(label, marginal))
            return BeliefSeries(
                points,
                per_model if names else [],
                f"the trial's belief {belief_id}: every create, predict and update",
            )
    result = trial.result or {}
    points = [charts.BeliefPoint("start", {trial.start: 1.0})]
    for st in result.get("steps", []):
        aspect = st.get("most_likely_aspect")
        if aspect is not None:
            points.append(charts.BeliefPoint(f"{st['index']} {st['kind']}", {str(aspect): 1.0}))
    return BeliefSeries(
        points, [], "the most likely aspect each step reported (this trial has no belief history)"
    )


def trial_view(session: Session, trial_id: int) -> TrialView:
    trial = repo.get_trial(session, trial_id)
    names = trial_image_names(session, trial_id)
    used: set[str] = set()
    steps = []
    result = trial.result
    for s in (result or {}).get("steps", []):
        prefix = f"step{s['index']}-"
        # The picture at the funnel's start first, then the converged / final one.
        mine = sorted(
            (n for n in names if n.startswith(prefix)), key=lambda n: not n.endswith("start")
        )
        used.update(mine)
        records = s.get("records") or []
        # A record's potential is null where no keypoint matched (the schema allows it).
        potentials = [math.nan if r[0] is None else float(r[0]) for r in records]
        potential = charts.potential_chart(potentials) if records else None
        steps.append(
            StepView(
                s,
                [(n[len(prefix) :], f"/ui/trials/{trial_id}/images/{n}.png") for n in mine],
                potential,
            )
        )
    others = [(n, f"/ui/trials/{trial_id}/images/{n}.png") for n in names if n not in used]
    model = session.get(ModelRow, trial.model_id)
    belief = belief_series(session, trial)
    experiment = xrepo.experiment_of_trial(session, trial_id)
    return TrialView(
        trial=trial,
        model_name=None if model is None else model.name,
        result=result,
        steps=steps,
        other_images=others,
        belief_svg=charts.belief_chart(belief.points),
        model_belief_svg=charts.belief_chart(belief.model_points) if belief.model_points else None,
        belief_source=belief.source,
        experiment_id=None if experiment is None else experiment.id,
        video_url=f"/ui/trials/{trial_id}/video" if (result or {}).get("video") else None,
    )


# --- experiments ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class CaseFacts:
    """What the per-case table shows of a finished trial (done and dead are final)."""

    outcome: str | None
    converged: bool | None
    iterations: int | None
    final_error_xy_cm: float | None


@dataclass(frozen=True, slots=True)
class CaseLine:
    case_index: int
    trial_id: int
    status: str
    params: Mapping[str, Any]
    outcome: str | None = None
    converged: bool | None = None
    iterations: int | None = None
    final_error_xy_cm: float | None = None


class FinishedTrialFacts:
    """CaseFacts per finished trial id: a finished trial never changes, so an experiment page
    reads each result once, not at every poll or reload. Least recently used out."""

    def __init__(self, size: int = 20_000) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._items: OrderedDict[int, CaseFacts] = OrderedDict()

    def get(self, trial_id: int) -> CaseFacts | None:
        with self._lock:
            facts = self._items.get(trial_id)
            if facts is not None:
                self._items.move_to_end(trial_id)
            return facts

    def put(self, trial_id: int, facts: CaseFacts) -> None:
        with self._lock:
            self._items[trial_id] = facts
            self._items.move_to_end(trial_id)
            while len(self._items) > self.size:
                self._items.popitem(last=False)


def case_facts(trial: TrialRow) -> CaseFacts:
    """As GET /experiments/{id}/cases reports them (service.experiments.operations.case_outs)."""
    funnels = xops.funnels_of(trial)
    error = (trial.result or {}).get("final_error_xy_cm")
    return CaseFacts(
        outcome=(trial.result or {}).get("outcome"),
        converged=all(f["converged"] for f in funnels) if funnels else None,
        iterations=funnels[0]["iterations"] if funnels else None,
        final_error_xy_cm=None if error is None else float(error),
    )


def case_lines(session: Session, experiment_id: int, cache: FinishedTrialFacts) -> list[CaseLine]:
    heads = queries.case_heads(session, experiment_id)
    final = (TrialStatus.DONE, TrialStatus.DEAD)
    facts = {h.trial_id: cache.get(h.trial_id) for h in heads if h.status in final}
    missing = [tid for tid, f in facts.items() if f is None]
    # 289 parsed results are tens of thousands of short-lived lists (see collector.py).
    with collector_paused():
        for trial in queries.trials_by_id(session, missing):
            facts[trial.id] = fresh = case_facts(trial)
            if trial.status in final:
                cache.put(trial.id, fresh)
    out = []
    for h in heads:
        f = facts.get(h.trial_id)
        if f is None:
            out.append(CaseLine(h.case_index, h.trial_id, h.status, h.params))
        else:
            out.append(
                CaseLine(
                    h.case_index, h.trial_id, h.status, h.params,
                    f.outcome, f.converged, f.iterations, f.final_error_xy_cm,
                )
            )  # fmt: skip
    return out


@dataclass(frozen=True, slots=True)
class ExperimentView:
    id: int
    model_id: int
    kind: str
    servo_mode: str
    status: str
    params: Mapping[str, Any]
    progress: Progress
    summary_rows: Sequence[tuple[str, Any]]
    table1_markdown: str | None
    plots: Sequence[str]
    cases: Sequence[CaseLine]


def summary_rows(summary: Mapping[str, Any] | None) -> list[tuple[str, Any]]:
    """The summary's scalar facts (the grids and per-case lists are drawn or tabled instead)."""
    if not summary:
        return []
    rows = []
    for key, value in summary.items():
        if key == "table1_markdown":
            continue
        if isinstance(value, dict) and all(not isinstance(v, list | dict) for v in value.values()):
            rows.append((key, ", ".join(f"{k}: {_short(v)}" for k, v in value.items())))
        elif not isinstance(value, list | dict):
            rows.append((key, value))
    return rows


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def experiment_progress(
    session: Session, experiment_id: int, facts: FinishedTrialFacts
) -> dict[str, Any]:
    """What the running experiment's page polls: status, counts, and every case's row."""
    row = xrepo.get_experiment(session, experiment_id)
    cases = [
        {"trial_id": c.trial_id, "status": c.status, "outcome": c.outcome,
         "converged": c.converged, "iterations": c.iterations,
         "final_error_xy_cm": c.final_error_xy_cm}
        for c in case_lines(session, experiment_id, facts)
    ]  # fmt: skip
    return {
        "status": row.status,
        "progress": xops.progress(session, row).model_dump(),
        "cases": cases,
    }


def experiment_view(
    session: Session, experiment_id: int, facts: FinishedTrialFacts
) -> ExperimentView:
    row = xrepo.get_experiment(session, experiment_id)
    done = row.status == ExperimentStatus.DONE
    summary = row.summary if done else None
    return ExperimentView(
        id=row.id,
        model_id=row.model_id,
        kind=row.kind,
        servo_mode=row.servo_mode,
        status=row.status,
        params=row.params,
        progress=xops.progress(session, row),
        summary_rows=summary_rows(summary),
        table1_markdown=None if summary is None else summary.get("table1_markdown"),
        plots=sorted(PLOTS[row.kind]) if done else [],
        cases=case_lines(session, experiment_id, facts),
    )
