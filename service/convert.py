"""The one place where ORM rows, API schemas and planner domain types are converted.

Directions: API schema -> planner type (validation by construction), planner type -> rows,
rows -> planner type (for planning), rows / planner results -> API schema (responses).
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np

import planner
from db.repo.graph import Graph
from db.tables import (
    ActionRow,
    AspectRow,
    BeliefRow,
    CalibrationRow,
    EdgeRow,
    JacobianRow,
    ModelRow,
    ObservationRow,
    TrialRow,
)
from planner import contract as s
from planner.belief import _trusted as trusted_belief
from planner.belief import canonical_hypotheses
from planner.enums import TrialStatus
from planner.model import ActionKind, ServoMode, Structure

# --- times ------------------------------------------------------------------------------------


def utc(t: datetime) -> datetime:
    """Stored naive UTC -> aware UTC for responses."""
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t.astimezone(UTC)


def naive_utc(t: datetime) -> datetime:
    return t if t.tzinfo is None else t.astimezone(UTC).replace(tzinfo=None)


# --- API -> planner ---------------------------------------------------------------------------


def aspect_to_domain(a: s.AspectIn) -> planner.Aspect:
    return planner.Aspect(a.name, a.epsilon_radius_m, a.roa_radius_m, a.appearance)


def action_to_domain(a: s.ActionIn) -> planner.Action:
    return planner.Action(
        a.name,
        planner.ActionKind(a.kind),
        a.controller,
        dict(a.parameters),
        tuple(a.motor_resources),
        a.cost_s,
    )


def robot_to_domain(r: s.RobotIn) -> planner.Robot:
    return planner.Robot(r.name, tuple(r.actions))


def edge_to_domain(e: s.EdgeIn) -> planner.ActionEdge:
    return planner.ActionEdge(
        e.source,
        e.target,
        e.action,
        e.error_bound_m,
        planner.OutcomeStats(e.successes, e.failures, ()),
    )


def model_to_domain(m: s.ModelIn) -> planner.ObjectModel:
    """Validates the whole graph (duplicates, unknown aspects and actions in edges, actions
    the robot cannot execute)."""
    return planner.ObjectModel(
        m.name,
        tuple(aspect_to_domain(a) for a in m.aspects),
        tuple(action_to_domain(a) for a in m.actions),
        tuple(edge_to_domain(e) for e in m.edges),
        robot_to_domain(m.robot),
    )


# --- planner -> rows --------------------------------------------------------------------------


def model_to_row(model: planner.ObjectModel, description: str, now: datetime) -> ModelRow:
    row = ModelRow(
        name=model.name,
        description=description,
        revision=1,
        robot=planner.robot_to_body(model.robot),
        created_at=now,
        updated_at=now,
    )
    aspects = {a.name: aspect_row(a) for a in model.aspects}
    actions = {a.name: action_row(a) for a in model.actions}
    row.aspects = list(aspects.values())
    row.actions = list(actions.values())
    return row


def attach_edges(row: ModelRow, model: planner.ObjectModel) -> None:
    """Add the model's edges to a flushed ModelRow (aspect and action ids must exist)."""
    aspects = {a.name: a for a in row.aspects}
    actions = {a.name: a for a in row.actions}
    for e in model.edges:
        row.edges.append(edge_row(e, aspects[e.source], aspects[e.target], actions[e.action]))


def aspect_row(a: planner.Aspect) -> AspectRow:
    return AspectRow(
        name=a.name,
        epsilon_radius_m=a.epsilon_radius_m,
        roa_radius_m=a.roa_radius_m,
        appearance=a.appearance,
    )


def action_row(a: planner.Action) -> ActionRow:
    return ActionRow(
        name=a.name,
        kind=a.kind.value,
        controller=a.controller,
        parameters=dict(a.parameters),
        motor_resources=list(a.motor_resources),
        cost_s=a.cost_s,
    )


def edge_row(
    e: planner.ActionEdge, source: AspectRow, target: AspectRow, action: ActionRow
) -> EdgeRow:
    return EdgeRow(
        source_id=source.id,
        target_id=target.id,
        action_id=action.id,
        error_bound_m=e.error_bound_m,
        successes=e.stats.successes,
        failures=e.stats.failures,
        errors_m=list(e.stats.errors_m),
    )


def apply_edge_stats(row: EdgeRow, e: planner.ActionEdge) -> None:
    row.error_bound_m = e.error_bound_m
    row.successes = e.stats.successes
    row.failures = e.stats.failures
    row.errors_m = list(e.stats.errors_m)


# --- rows -> planner --------------------------------------------------------------------------


def edge_key(row: EdgeRow, names: dict[int, str], actions: dict[int, str]) -> str:
    return f"{names[row.source_id]}->{names[row.target_id]}:{actions[row.action_id]}"


def graph_to_domain(g: Graph) -> planner.ObjectModel:
    """The planner model of db.repo.graph.model_graph's rows (equal to row_to_domain's)."""
    return planner.ObjectModel(
        g.name,
        tuple(
            planner.Aspect(name, epsilon_radius_m, roa_radius_m, appearance)
            for _id, name, epsilon_radius_m, roa_radius_m, appearance in g.aspects
        ),
        tuple(
            planner.Action(
                name,
                planner.ActionKind(kind),
                controller,
                dict(parameters),
                tuple(motor_resources),
                cost_s,
            )
            for name, kind, controller, parameters, motor_resources, cost_s in g.actions
        ),
        tuple(
            planner.ActionEdge(
                source,
                target,
                action,
                error_bound_m,
                planner.OutcomeStats(successes, failures, tuple(errors_m)),
            )
            for _id, source, target, action, error_bound_m, successes, failures, errors_m in g.edges
        ),
        planner.robot_from_body(g.header[5]),
    )


def row_to_domain(row: ModelRow) -> planner.ObjectModel:
    names = {a.id: a.name for a in row.aspects}
    actions = {a.id: a.name for a in row.actions}
    return planner.ObjectModel(
        row.name,
        tuple(
            planner.Aspect(a.name, a.epsilon_radius_m, a.roa_radius_m, a.appearance)
            for a in row.aspects
        ),
        tuple(
            planner.Action(
                a.name,
                planner.ActionKind(a.kind),
                a.controller,
                dict(a.parameters),
                tuple(a.motor_resources),
                a.cost_s,
            )
            for a in row.actions
        ),
        tuple(
            planner.ActionEdge(
                names[e.source_id],
                names[e.target_id],
                actions[e.action_id],
                e.error_bound_m,
                planner.OutcomeStats(e.successes, e.failures, tuple(e.errors_m)),
            )
            for e in row.edges
        ),
        planner.robot_from_body(row.robot),
    )


# --- rows / planner -> API --------------------------------------------------------------------


def aspect_out(a: AspectRow, has_observation: bool, has_calibration: bool) -> s.AspectOut:
    return s.AspectOut(
        name=a.name,
        epsilon_radius_m=a.epsilon_radius_m,
        roa_radius_m=a.roa_radius_m,
        appearance=a.appearance,
        has_observation=has_observation,
        has_calibration=has_calibration,
    )


def _time_cost_s(kind: str, cost_s: float | None) -> float:
    return planner.DEFAULT_COST_S[ActionKind(kind)] if cost_s is None else cost_s


def action_out(a: ActionRow) -> s.ActionOut:
    return s.ActionOut(
        name=a.name,
        kind=a.kind,
        controller=a.controller,
        parameters=dict(a.parameters),
        motor_resources=list(a.motor_resources),
        cost_s=a.cost_s,
        time_cost_s=_time_cost_s(a.kind, a.cost_s),
    )


def robot_out(robot: dict[str, Any] | None) -> s.RobotOut:
    """The stored robot JSON (None: the torso) as the response's robot."""
    r = planner.robot_from_body(robot)
    return s.RobotOut(name=r.name, actions=list(r.actions))


def edge_out(row: ModelRow, e: EdgeRow) -> s.EdgeOut:
    """One edge (builds the model's name maps: use edges_out for a list)."""
    return edges_out(row, [e])[0]


def edges_out(row: ModelRow, edges: Sequence[EdgeRow]) -> list[s.EdgeOut]:
    """The edges of one model, the name maps built once (per edge made listing quadratic)."""
    names = {a.id: a.name for a in row.aspects}
    actions = {a.id: a.name for a in row.actions}
    return [_edge_out(e, names, actions) for e in edges]


def _edge_out(e: EdgeRow, names: dict[int, str], actions: dict[int, str]) -> s.EdgeOut:
    return s.EdgeOut(
        id=e.id,
        source=names[e.source_id],
        target=names[e.target_id],
        action=actions[e.action_id],
        error_bound_m=e.error_bound_m,
        successes=e.successes,
        failures=e.failures,
        errors_m=list(e.errors_m),
    )


def edge_row_out(e: tuple[Any, ...]) -> s.EdgeOut:
    """An edge from db.repo.graph.edge_rows (its names already joined in)."""
    eid, source, target, action, error_bound_m, successes, failures, errors_m = e
    return s.EdgeOut(
        id=eid,
        source=source,
        target=target,
        action=action,
        error_bound_m=error_bound_m,
        successes=successes,
        failures=failures,
        errors_m=list(errors_m),
    )


def graph_model_out(g: Graph, observed: set[int], calibrated: set[int]) -> s.ModelOut:
    """model_out of db.repo.graph.model_graph's rows (the same body, without the ORM graph)."""
    model_id, name, description, obj, created_at, robot = g.header
    return s.ModelOut(
        id=model_id,
        name=name,
        description=description,
        robot=robot_out(robot),
        aspects=[
            s.AspectOut(
                name=a_name,
                epsilon_radius_m=eps,
                roa_radius_m=roa,
                appearance=appearance,
                has_observation=aid in observed,
                has_calibration=aid in calibrated,
            )
            for aid, a_name, eps, roa, appearance in g.aspects
        ],
        actions=[
            s.ActionOut(
                name=a_name,
                kind=kind,
                controller=controller,
                parameters=dict(parameters),
                motor_resources=list(motor_resources),
                cost_s=cost_s,
                time_cost_s=_time_cost_s(kind, cost_s),
            )
            for a_name, kind, controller, parameters, motor_resources, cost_s in g.actions
        ],
        edges=[edge_row_out(e) for e in g.edges],
        object=obj,
        created_at=utc(created_at),
    )


def model_out(row: ModelRow, observed: set[int], calibrated: set[int]) -> s.ModelOut:
    names = {a.id: a.name for a in row.aspects}
    actions = {a.id: a.name for a in row.actions}
    return s.ModelOut(
        id=row.id,
        name=row.name,
        description=row.description,
        robot=robot_out(row.robot),
        aspects=[aspect_out(a, a.id in observed, a.id in calibrated) for a in row.aspects],
        actions=[action_out(a) for a in row.actions],
        edges=[_edge_out(e, names, actions) for e in row.edges],
        object=row.object,
        created_at=utc(row.created_at),
    )


def plan_out(p: planner.Plan) -> s.PlanOut:
    return s.PlanOut(
        structure=Structure(p.structure),
        start=p.start,
        goal=p.goal,
        steps=[
            s.PlanStepOut(
                index=st.index,
                kind=ActionKind(st.kind),
                action=st.action,
                source=st.source,
                target=st.target,
                error_bound_m=st.error_bound_m,
                target_roa_radius_m=st.target_roa_radius_m,
                certified=st.certified,
            )
            for st in p.steps
        ],
        success_probability=float(p.success_probability),
        guaranteed=bool(p.guaranteed),
        broken=[s.BrokenStepOut(index=b.index, reason=b.reason) for b in p.broken],
    )


def analysis_out(a: planner.Analysis) -> s.AnalysisOut:
    return s.AnalysisOut(
        complete=bool(a.complete),
        complete_reasons=list(a.complete_reasons),
        sufficient=bool(a.sufficient),
        sufficient_reasons=list(a.sufficient_reasons),
    )


# --- observations and jacobians ---------------------------------------------------------------


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def observation_row(
    o: s.ObservationIn, descriptors: bytes, png: bytes, depth: bytes, now: datetime
) -> ObservationRow:
    return ObservationRow(
        width=o.width,
        height=o.height,
        fx=o.intrinsics.fx,
        fy=o.intrinsics.fy,
        cx=o.intrinsics.cx,
        cy=o.intrinsics.cy,
        descriptor_kind=o.descriptor_kind,
        keypoints=[list(k) for k in o.keypoints],
        descriptors=descriptors,
        rgb_png=png,
        depth=depth,
        joint_positions=None if o.joint_positions is None else list(o.joint_positions),
        hand_pose_truth=None if o.hand_pose_truth is None else o.hand_pose_truth.model_dump(),
        updated_at=now,
    )


def observation_out(r: ObservationRow) -> s.ObservationOut:
    return s.ObservationOut(
        width=r.width,
        height=r.height,
        intrinsics={"fx": r.fx, "fy": r.fy, "cx": r.cx, "cy": r.cy},
        descriptor_kind=r.descriptor_kind,
        keypoints=r.keypoints,
        descriptors_b64=b64(r.descriptors),
        rgb_png_b64=b64(r.rgb_png),
        depth_b64=b64(r.depth),
        joint_positions=r.joint_positions,
        hand_pose_truth=r.hand_pose_truth,
    )


def jacobian_out(r: JacobianRow) -> s.JacobianOut:
    return s.JacobianOut(rows=r.rows, cols=r.cols, values=r.values, runs=r.runs)


def calibration_row(c: s.CalibrationIn, now: datetime) -> CalibrationRow:
    return CalibrationRow(
        rows=c.jacobian.rows,
        cols=c.jacobian.cols,
        values=[list(r) for r in c.jacobian.values],
        static_keypoints=list(c.static_keypoints),
        epsilon_residual_px=c.epsilon_residual_px,
        epsilon_potential=c.epsilon_potential,
        updated_at=now,
    )


def calibration_out(aspect: str, r: CalibrationRow) -> s.CalibrationOut:
    return s.CalibrationOut(
        aspect=aspect,
        jacobian=s.JacobianValues(rows=r.rows, cols=r.cols, values=r.values),
        static_keypoints=list(r.static_keypoints),
        epsilon_residual_px=r.epsilon_residual_px,
        epsilon_potential=r.epsilon_potential,
        updated_at=utc(r.updated_at),
    )


# --- beliefs ----------------------------------------------------------------------------------


def belief_to_domain(
    row: BeliefRow, names: dict[int, str], models: Sequence[planner.ObjectModel] = ()
) -> planner.Belief:
    """models: the belief's models; when its hypotheses are theirs in canonical order (as
    every belief the service makes), the canonical tuple itself is used, so the planner's
    identity-keyed caches (the joint: seconds and ~150 MB at the size limits) hit instead of
    compiling again for every request."""
    hyps = tuple((names[int(mid)], str(aspect)) for mid, aspect in row.hypotheses)
    b = planner.Belief(hyps, np.asarray(row.probabilities, dtype=float))
    if models:
        canonical = canonical_hypotheses(tuple(models))
        if canonical == b.hypotheses:
            # The validated belief, holding the canonical tuple (Belief() copies its argument).
            return trusted_belief(canonical, b.probabilities)
    return b


def belief_to_row(b: planner.Belief, row: BeliefRow, ids: dict[str, int], now: datetime) -> None:
    row.hypotheses = [[ids[m], a] for m, a in b.hypotheses]
    row.probabilities = [float(p) for p in b.probabilities]
    row.updated_at = now


def belief_out(row: BeliefRow, b: planner.Belief, ids: dict[str, int]) -> s.BeliefOut:
    m, a, p = planner.most_likely(b)
    return s.BeliefOut(
        id=row.id,
        distribution=[
            s.HypothesisOut(model_id=ids[hm], aspect=ha, p=float(hp))
            for (hm, ha), hp in zip(b.hypotheses, b.probabilities, strict=True)
        ],
        most_likely=s.HypothesisOut(model_id=ids[m], aspect=a, p=float(p)),
        entropy_bits=float(planner.entropy_bits(b)),
        model_entropy_bits=float(planner.model_entropy_bits(b)),
    )


# --- trials -----------------------------------------------------------------------------------


def stored_result(r: s.TrialResultIn) -> dict[str, Any]:
    data = r.model_dump(mode="json", exclude={"images"})
    data["images"] = sorted(r.images)
    return data


def _trial_fields(t: TrialRow) -> dict[str, Any]:
    """The fields every view of a trial shares (planner.contract.TrialFields)."""
    return {
        "id": t.id,
        "kind": t.kind,  # a TrialKind: only those are stored
        "model_id": t.model_id,
        "models": None
        if t.candidate_model_ids is None
        else [int(i) for i in t.candidate_model_ids],
        "scene_object": t.scene_object,
        "policy": t.policy,  # a Policy or null, as stored
        "max_actions": t.max_actions,
        "stop_entropy_bits": t.stop_entropy_bits,
        "horizon": t.horizon,
        "belief_id": t.belief_id,
        "start": t.start,
        "goal": t.goal,
        "structure": Structure(t.structure),
        "servo_mode": ServoMode(t.servo_mode),
        "noise": t.noise,
        "max_iterations": t.max_iterations,
        "replan": t.replan,
        "seed": t.seed,
        "status": TrialStatus(t.status),
        "attempts": t.attempts,
        "max_attempts": t.max_attempts,
        "dead_reason": t.dead_reason,
        "created_at": utc(t.created_at),
        "updated_at": utc(t.updated_at),
    }


def trial_summary(t: TrialRow, outcome: str | None) -> s.TrialSummary:
    """A listed trial (its plan and result columns need not be loaded)."""
    return s.TrialSummary(**_trial_fields(t), outcome=outcome)


def trial_out(t: TrialRow) -> s.TrialOut:
    return s.TrialOut(
        **_trial_fields(t),
        plan=s.PlanOut.model_validate(t.plan),
        result=None if t.result is None else s.TrialResultOut.model_validate(t.result),
    )
