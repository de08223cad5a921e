"""What the routes do: parse -> planner / repository -> rows. Routes stay thin.

Each function runs inside the request's one transaction (the caller's session). Compiled planner
models are cached per model version (service/cache.py), and only from transactions that have not
changed that model (reads, belief updates), so an uncommitted revision never enters the cache.
The version is read before the model: a value is never older than the version it is stored under.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from datetime import datetime

from sqlalchemy.orm import Session

import planner
from db import repo
from db.tables import BeliefRow, EdgeRow, ModelRow, ObservationRow, TrialRow
from service import convert, experiment_ops
from service import schemas as s
from service.cache import ModelCache, ModelJsonCache
from service.errors import (
    JACOBIAN_SHAPE,
    MODEL_NOT_IN_BELIEF,
    UNKNOWN_ACTION,
    UNKNOWN_ASPECT,
    UNKNOWN_EDGE,
    InvalidInput,
)
from service.media import check_depth, check_descriptors, check_png, decode_b64


def _known(names: Sequence[str]) -> str:
    return ", ".join(sorted(names)) or "(none)"


# --- models -----------------------------------------------------------------------------------


def domain_model(
    session: Session, cache: ModelCache, model_id: int, *, store: bool
) -> planner.ObjectModel:
    version = repo.model_version(session, model_id)
    model = cache.get(model_id, version)
    if model is None:
        model = convert.row_to_domain(repo.get_model(session, model_id))
        if store:
            cache.put(model_id, version, model)
    return model


def model_out(session: Session, row: ModelRow) -> s.ModelOut:
    return convert.model_out(row, repo.observed_aspect_ids(session, row.id))


def model_json(session: Session, cache: ModelJsonCache, model_id: int) -> bytes:
    """The `GET /models/{id}` body as JSON, served from the cache while the version holds.

    Call it in a read transaction only: the version and the body then come from one snapshot.
    """
    version = repo.model_version(session, model_id)
    body = cache.get(model_id, version)
    if body is None:
        body = model_out(session, repo.get_model(session, model_id)).model_dump_json().encode()
        cache.put(model_id, version, body)
    return body


def create_model(session: Session, body: s.ModelIn, now: datetime) -> ModelRow:
    domain = convert.model_to_domain(body)
    row = repo.add_model(session, convert.model_to_row(domain, body.description, now))
    convert.attach_edges(row, domain)
    session.flush()
    return row


def add_aspect(session: Session, model_id: int, body: s.AspectIn, now: datetime) -> ModelRow:
    row = repo.get_model(session, model_id)
    aspect = convert.aspect_to_domain(body)
    repo.add_aspect(session, row, convert.aspect_row(aspect), now)
    return row


def patch_aspect(
    session: Session, model_id: int, name: str, body: s.AspectPatch, now: datetime
) -> ModelRow:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    changes = body.model_dump(exclude_none=True)
    for key, value in changes.items():
        setattr(aspect, key, value)
    planner.Aspect(aspect.name, aspect.epsilon_radius_m, aspect.roa_radius_m, aspect.appearance)
    if changes:
        repo.touch_model(row, now)
    session.flush()
    return row


def add_edge(session: Session, model_id: int, body: s.EdgeIn, now: datetime) -> EdgeRow:
    row = repo.get_model(session, model_id)
    domain = convert.row_to_domain(row)
    new = convert.edge_to_domain(body)
    # Constructing the model validates the edge: unknown aspects / actions, duplicate key.
    planner.ObjectModel(domain.name, domain.aspects, domain.actions, (*domain.edges, new))
    source = repo.get_aspect(row, body.source)
    target = repo.get_aspect(row, body.target)
    action = repo.find_action(row, body.action)
    assert action is not None  # validated above
    return repo.add_edge(session, row, convert.edge_row(new, source, target, action), new.key, now)


def patch_edge(
    session: Session, model_id: int, edge_id: int, body: s.EdgePatch, now: datetime
) -> tuple[ModelRow, EdgeRow]:
    row = repo.get_model(session, model_id)
    edge = repo.get_edge(row, edge_id)
    changes = body.model_dump(exclude_none=True)
    for key, value in changes.items():
        setattr(edge, key, value)
    if changes:
        repo.touch_model(row, now)
    session.flush()
    return row, edge


# --- observations and jacobians ---------------------------------------------------------------


def put_observation(
    session: Session, model_id: int, name: str, body: s.ObservationIn, now: datetime
) -> ObservationRow:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    descriptors = decode_b64("descriptors_b64", body.descriptors_b64)
    check_descriptors("descriptors_b64", descriptors, body.descriptor_kind, len(body.keypoints))
    png = decode_b64("rgb_png_b64", body.rgb_png_b64)
    check_png("rgb_png_b64", png, body.width, body.height)
    depth = decode_b64("depth_b64", body.depth_b64)
    check_depth("depth_b64", depth, body.width, body.height)
    obs = convert.observation_row(body, descriptors, png, depth, now)
    repo.touch_model(row, now)  # the model's body says which aspects have an observation
    return repo.put_observation(session, aspect, obs)


def check_matrix(field: str, j: s.JacobianValues) -> None:
    if len(j.values) != j.rows or any(len(r) != j.cols for r in j.values):
        raise InvalidInput(field, JACOBIAN_SHAPE.format(rows=j.rows, cols=j.cols))


def put_jacobian(
    session: Session, model_id: int, name: str, body: s.JacobianIn, now: datetime
) -> s.JacobianOut:
    row = repo.get_model(session, model_id)
    aspect = repo.get_aspect(row, name)
    check_matrix("values", body)
    j = repo.put_jacobian(session, aspect.id, body.rows, body.cols, body.values, body.runs, now)
    return convert.jacobian_out(j)


# --- plans ------------------------------------------------------------------------------------


def plan(session: Session, cache: ModelCache, model_id: int, body: s.PlanIn) -> planner.Plan:
    model = domain_model(session, cache, model_id, store=True)
    return planner.plan(model, body.goal, body.structure, start=body.start, belief=body.belief)


def analyse(
    session: Session, cache: ModelCache, model_id: int, goals: Sequence[str]
) -> planner.Analysis:
    model = domain_model(session, cache, model_id, store=True)
    return planner.analyse(model, tuple(goals))


# --- beliefs ----------------------------------------------------------------------------------


class BeliefContext:
    """The models a belief ranges over and the id <-> name maps between API and planner."""

    def __init__(self, models: list[planner.ObjectModel], ids: Sequence[int]) -> None:
        self.models = models
        self.ids = {m.name: i for m, i in zip(models, ids, strict=True)}
        self.names = {i: m.name for m, i in zip(models, ids, strict=True)}


def _context(
    session: Session, cache: ModelCache, model_ids: Sequence[int], store: bool
) -> BeliefContext:
    if len(set(model_ids)) != len(model_ids):
        raise InvalidInput("models", "list each model once")
    models = [domain_model(session, cache, mid, store=store) for mid in model_ids]
    return BeliefContext(models, model_ids)


def create_belief(
    session: Session, cache: ModelCache, body: s.BeliefIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    ctx = _context(session, cache, body.models, store=False)
    if body.prior is None:
        b = planner.uniform_belief(ctx.models)
    else:
        weights: dict[tuple[str, str], float] = {}
        for i, h in enumerate(body.prior):
            if h.model_id not in ctx.names:
                raise InvalidInput(
                    f"prior[{i}].model_id",
                    MODEL_NOT_IN_BELIEF.format(model_id=h.model_id, known=list(body.models)),
                )
            weights[(ctx.names[h.model_id], h.aspect)] = h.p
        b = planner.belief_from(ctx.models, weights)
    row = BeliefRow(model_ids=list(body.models), hypotheses=[], probabilities=[], created_at=now)
    convert.belief_to_row(b, row, ctx.ids, now)
    session.add(row)
    session.flush()
    return row, b, ctx


def load_belief(
    session: Session, cache: ModelCache, belief_id: int, store: bool
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    row = repo.get_belief(session, belief_id)
    ctx = _context(session, cache, [int(i) for i in row.model_ids], store=store)
    return row, convert.belief_to_domain(row, ctx.names), ctx


def predict_belief(
    session: Session, cache: ModelCache, belief_id: int, body: s.PredictIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    row, b, ctx = load_belief(session, cache, belief_id, store=True)
    b = planner.predict(b, ctx.models, body.action)
    convert.belief_to_row(b, row, ctx.ids, now)
    session.flush()
    return row, b, ctx


def update_belief(
    session: Session,
    cache: ModelCache,
    belief_id: int,
    body: s.LikelihoodUpdate | s.AppearanceUpdate,
    now: datetime,
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    row, b, ctx = load_belief(session, cache, belief_id, store=True)
    if isinstance(body, s.AppearanceUpdate):
        b = planner.update_appearance(b, ctx.models, body.appearance, body.delta)
    else:
        known = set(b.hypotheses)
        likelihood: dict[tuple[str, str], float] = {}
        for i, h in enumerate(body.likelihoods):
            if h.model_id not in ctx.names:
                raise InvalidInput(
                    f"likelihoods[{i}].model_id",
                    MODEL_NOT_IN_BELIEF.format(model_id=h.model_id, known=list(ctx.names)),
                )
            key = (ctx.names[h.model_id], h.aspect)
            if key not in known:
                aspects = [a for m, a in known if m == key[0]]
                raise InvalidInput(
                    f"likelihoods[{i}].aspect",
                    UNKNOWN_ASPECT.format(name=h.aspect, known=_known(aspects)),
                )
            likelihood[key] = h.likelihood
        b = planner.update_likelihood(b, likelihood)
    convert.belief_to_row(b, row, ctx.ids, now)
    session.flush()
    return row, b, ctx


def next_action(
    session: Session, cache: ModelCache, belief_id: int, body: s.NextActionIn
) -> planner.ActionChoice:
    _row, b, ctx = load_belief(session, cache, belief_id, store=True)
    return planner.next_action(b, ctx.models, horizon=body.horizon)


# --- trials -----------------------------------------------------------------------------------


def create_trial(session: Session, cache: ModelCache, body: s.TrialIn, now: datetime) -> TrialRow:
    model = domain_model(session, cache, body.model_id, store=False)
    actions = [a.name for a in model.actions]
    for name in body.noise.slide_offsets_m:
        if name not in actions:
            raise InvalidInput(
                f"noise.slide_offsets_m.{name}",
                UNKNOWN_ACTION.format(name=name, known=_known(actions)),
            )
    p = planner.plan(model, body.goal, body.structure, start=body.start)
    trial = TrialRow(
        model_id=body.model_id,
        start=body.start,
        goal=body.goal,
        structure=body.structure,
        servo_mode=body.servo_mode,
        noise=body.noise.model_dump(mode="json"),
        seed=body.seed,
        status="queued",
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


def result_digest(result: s.TrialResultIn) -> str:
    canonical = json.dumps(result.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def accept_result(session: Session, trial_id: int, body: s.ResultIn, now: datetime) -> TrialRow:
    """Store a result, apply record_outcome to the edges and store the Jacobians (one tx)."""
    result = body.result
    digest = result_digest(result)
    trial, is_new = repo.begin_completion(session, trial_id, body.lease_token, digest)
    if not is_new:
        return trial
    row = repo.get_model(session, trial.model_id)
    model = convert.row_to_domain(row)
    names = {a.id: a.name for a in row.aspects}
    action_names = {a.id: a.name for a in row.actions}
    edge_rows = {convert.edge_key(e, names, action_names): e for e in row.edges}
    for i, eo in enumerate(result.edge_outcomes):
        key = f"{eo.source}->{eo.target}:{eo.action}"
        if key not in edge_rows:
            raise InvalidInput(
                f"result.edge_outcomes[{i}]",
                UNKNOWN_EDGE.format(key=key, model=row.name, known=_known(list(edge_rows))),
            )
        model = planner.record_outcome(model, key, eo.landed_in_roa, eo.error_m)
    touched = {f"{eo.source}->{eo.target}:{eo.action}" for eo in result.edge_outcomes}
    for edge in model.edges:
        if edge.key in touched:
            convert.apply_edge_stats(edge_rows[edge.key], edge)
    if touched:
        repo.touch_model(row, now)
    for aspect_name, j in result.jacobians.items():
        aspect = repo.find_aspect(row, aspect_name)
        if aspect is None:
            raise InvalidInput(
                f"result.jacobians.{aspect_name}",
                UNKNOWN_ASPECT.format(name=aspect_name, known=_known(list(names.values()))),
            )
        check_matrix(f"result.jacobians.{aspect_name}.values", j)
        repo.put_jacobian(session, aspect.id, j.rows, j.cols, j.values, None, now)
    images: dict[str, bytes] = {}
    for name, text in result.images.items():
        data = decode_b64(f"result.images.{name}", text)
        check_png(f"result.images.{name}", data)
        images[name] = data
    finished = repo.finish(session, trial, convert.stored_result(result), digest, images, now)
    experiment_ops.on_trial_finished(session, finished, now)  # completes its experiment, if last
    return finished
