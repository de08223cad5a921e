"""Beliefs: create, predict, update from likelihoods or an appearance, their history, and the
next action to identify a model (planner.choose_action under one of its policies).

Every create, predict and update appends the belief it leaves to the belief's history, in the
same transaction.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime

import numpy as np
from sqlalchemy.orm import Session

import planner
from db import Conflict, repo
from db.repo import beliefs as belief_repo
from db.tables import BeliefRow
from planner import contract as s
from planner.active import CUT_DEADLINE, CUT_SIZE
from planner.contract.beliefs import (
    MAX_DECISION_VALUES,
    MAX_HYPOTHESES,
    MAX_POUCT_NODES,
    BeliefHistoryOut,
    BeliefStepOut,
)
from planner.deadline import Deadline, DeadlineExceeded
from planner.enums import Policy
from service import convert
from service.cache import ModelCache
from service.errors import (
    MODEL_NOT_IN_BELIEF,
    UNKNOWN_ASPECT,
    InvalidInput,
    ServiceError,
    known_names,
)
from service.operations.models import domain_model

TOO_MANY_HYPOTHESES = (
    "the models have {n} aspects in all; a belief holds at most {limit} (model, aspect) pairs"
)
DIFFERENT_ROBOTS = (
    "the models were built for different robots: {listed}; the candidate models of a belief "
    "(and of an identify trial) share one robot"
)
DECISION_TOO_LARGE = (
    "{n} hypotheses x {a} actions = {values} exceeds the {limit} one decision may search"
)
DEADLINE_EXCEEDED = (
    "no action found within the decision deadline of {limit_s:g} s (ATG_DECISION_DEADLINE_S)"
)
CUT_REASONS = {
    CUT_DEADLINE: "deadline: the search stopped at ATG_DECISION_DEADLINE_S = {limit_s:g} s",
    CUT_SIZE: "size: a deeper look-ahead needs more than {limit} numbers for these models",
}
SIMS_CAPPED = "size: pouct_sims capped at {sims} for {actions} actions (MAX_POUCT_NODES {limit})"


class DecisionTimeout(ServiceError):
    status_code = 503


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
    n = sum(len(m.aspects) for m in models)
    if n > MAX_HYPOTHESES:
        raise InvalidInput("models", TOO_MANY_HYPOTHESES.format(n=n, limit=MAX_HYPOTHESES))
    return BeliefContext(models, model_ids)


def check_one_robot(models: Sequence[planner.ObjectModel], ids: Sequence[int]) -> None:
    """The candidate models share one robot: an identification's actions run on one robot."""
    robots = {m.robot for m in models}
    if len(robots) > 1:
        listed = ", ".join(
            f"model {i} ({m.name}) robot {m.robot.name} [{', '.join(m.robot.actions)}]"
            for m, i in zip(models, ids, strict=True)
        )
        raise InvalidInput("models", DIFFERENT_ROBOTS.format(listed=listed))


def create_belief(
    session: Session, cache: ModelCache, body: s.BeliefIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    ctx = _context(session, cache, body.models, store=False)
    check_one_robot(ctx.models, body.models)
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
    _record(session, row, b, now, "create")
    return row, b, ctx


def load_belief(
    session: Session, cache: ModelCache, belief_id: int, store: bool
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    row = repo.get_belief(session, belief_id)
    ctx = _context(session, cache, [int(i) for i in row.model_ids], store=store)
    return row, convert.belief_to_domain(row, ctx.names, ctx.models), ctx


def refuse_trial_belief(session: Session, belief_id: int) -> None:
    """A trial's belief is stepped only under its lease (POST /trials/{id}/belief/...), so the
    generic belief routes refuse it: another caller could otherwise move a running trial's
    belief."""
    trial_id = repo.trial_of_belief(session, belief_id)
    if trial_id is not None:
        raise Conflict(
            f"belief {belief_id} is trial {trial_id}'s: step it through "
            f"POST /trials/{trial_id}/belief/predict or /update with the trial's lease_token",
            field="belief_id",
        )


def predict_free_belief(
    session: Session, cache: ModelCache, belief_id: int, body: s.PredictIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    """POST /beliefs/{id}/predict: a belief that no trial owns."""
    refuse_trial_belief(session, belief_id)
    return predict_belief(session, cache, belief_id, body, now)


def update_free_belief(
    session: Session,
    cache: ModelCache,
    belief_id: int,
    body: s.LikelihoodUpdate | s.AppearanceUpdate,
    now: datetime,
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    """POST /beliefs/{id}/update: a belief that no trial owns."""
    refuse_trial_belief(session, belief_id)
    return update_belief(session, cache, belief_id, body, now)


def predict_belief(
    session: Session, cache: ModelCache, belief_id: int, body: s.PredictIn, now: datetime
) -> tuple[BeliefRow, planner.Belief, BeliefContext]:
    row, b, ctx = load_belief(session, cache, belief_id, store=True)
    b = planner.predict(b, ctx.models, body.action, slip=body.slip)
    convert.belief_to_row(b, row, ctx.ids, now)
    _record(session, row, b, now, "predict", action=body.action)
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
        observation = f"appearance:{body.appearance}"
    else:
        observation = "likelihoods"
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
                    UNKNOWN_ASPECT.format(name=h.aspect, known=known_names(aspects)),
                )
            likelihood[key] = h.likelihood
        b = planner.update_likelihood(b, likelihood)
    convert.belief_to_row(b, row, ctx.ids, now)
    _record(session, row, b, now, "update", observation=observation)
    session.flush()
    return row, b, ctx


def _record(
    session: Session,
    row: BeliefRow,
    b: planner.Belief,
    now: datetime,
    kind: str,
    action: str | None = None,
    observation: str | None = None,
) -> None:
    belief_repo.append_step(
        session,
        row.id,
        kind,
        b.probabilities.tolist(),
        planner.entropy_bits(b),
        planner.model_entropy_bits(b),
        now,
        action=action,
        observation=observation,
    )


def history(session: Session, belief_id: int) -> BeliefHistoryOut:
    """A belief's steps, oldest first, each with its distribution over (model_id, aspect)."""
    row = repo.get_belief(session, belief_id)
    hypotheses = [(int(mid), str(aspect)) for mid, aspect in row.hypotheses]
    steps = [
        BeliefStepOut(
            index=i,
            kind=step.kind,  # type: ignore[arg-type]
            action=step.action,
            observation=step.observation,
            distribution=[
                s.HypothesisOut(model_id=mid, aspect=aspect, p=float(p))
                for (mid, aspect), p in zip(hypotheses, step.probabilities, strict=True)
            ],
            entropy_bits=step.entropy_bits,
            model_entropy_bits=step.model_entropy_bits,
            at=convert.utc(step.at),
        )
        for i, step in enumerate(belief_repo.history(session, belief_id))
    ]
    return BeliefHistoryOut(belief_id=belief_id, steps=steps)


def _check_decision_size(b: planner.Belief, models: Sequence[planner.ObjectModel]) -> int:
    """The models' shared actions; 422 when a decision over them would be too large."""
    n_actions = len({a.name for m in models for a in m.actions})
    values = len(b.hypotheses) * n_actions
    if values > MAX_DECISION_VALUES:
        raise InvalidInput(
            "models",
            DECISION_TOO_LARGE.format(
                n=len(b.hypotheses), a=n_actions, values=values, limit=MAX_DECISION_VALUES
            ),
        )
    return n_actions


def next_action(
    session: Session, cache: ModelCache, belief_id: int, body: s.NextActionIn, deadline_s: float
) -> s.NextActionOut:
    """The next action on the belief; the search stops deadline_s after this call started."""
    deadline = Deadline.after(deadline_s)
    _row, b, ctx = load_belief(session, cache, belief_id, store=True)
    n_actions = _check_decision_size(b, ctx.models)
    sims = min(body.pouct_sims, max(1, MAX_POUCT_NODES // max(1, n_actions)))
    # The beliefs after each observation so far say which views were seen (the entropy policy's
    # per-view sensor, when asked for); predictions saw nothing.
    history = tuple(
        planner.Belief(b.hypotheses, np.asarray(step.probabilities, dtype=float))
        for step in belief_repo.history(session, belief_id)
        if step.kind == "update"
    )
    budget = planner.PouctBudget(
        num_sims=sims,
        max_depth=body.pouct_depth,
        max_time_s=None if body.max_decision_ms is None else body.max_decision_ms / 1e3,
    )
    try:
        d = planner.choose_action(
            b,
            ctx.models,
            body.policy,
            horizon=body.horizon,
            delta=body.delta,
            seed=body.seed,
            pouct=budget,
            stop_entropy_bits=body.stop_entropy_bits,
            sensor=body.sensor,
            history=history,
            deadline=deadline,
            cost_aware=body.cost_aware,
            only_runnable=body.only_runnable,
        )
    except DeadlineExceeded:
        raise DecisionTimeout("deadline", DEADLINE_EXCEEDED.format(limit_s=deadline_s)) from None
    reason = (
        None
        if d.truncated is None
        else CUT_REASONS[d.truncated].format(limit_s=deadline_s, limit=MAX_DECISION_VALUES)
    )
    if reason is None and d.policy == Policy.POUCT and sims < body.pouct_sims:
        reason = SIMS_CAPPED.format(sims=sims, actions=n_actions, limit=MAX_POUCT_NODES)
    return s.NextActionOut(
        policy=d.policy,
        action=d.action,
        expected_entropy_bits=d.expected_entropy_bits,
        candidates={str(k): float(v) for k, v in d.candidates.items()},
        score=d.score,  # type: ignore[arg-type]
        model_entropy_bits=d.model_entropy_bits,
        stop=d.stop,
        stop_entropy_bits=body.stop_entropy_bits,
        decision_ms=d.decision_ms,
        simulations=d.simulations,
        truncated=reason is not None,
        truncated_reason=reason,
        searched_horizon=d.horizon,
        expected_cost_s=d.expected_cost_s,
    )
