from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Path, Response, status
from starlette.concurrency import run_in_threadpool

import planner
from db import Sessions
from db.tables import BeliefRow
from planner.contract import (
    MAX_INT,
    AppearanceUpdate,
    BeliefIn,
    BeliefOut,
    LikelihoodUpdate,
    NextActionIn,
    NextActionOut,
    PredictIn,
)
from planner.contract.beliefs import BeliefHistoryOut
from service import convert
from service import operations as ops
from service.deps import (
    CacheDep,
    NowDep,
    ReadAuth,
    ReadSessionDep,
    SessionDep,
    SessionsDep,
    SettingsDep,
    WriteAuth,
    write_gate,
)
from service.operations import beliefs as belief_ops
from service.routers import READ, WRITE, errors, json_response

router = APIRouter(prefix="/beliefs", tags=["beliefs"])
BeliefId = Annotated[int, Path(ge=1, le=MAX_INT)]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_belief(body: BeliefIn, session: SessionDep, cache: CacheDep, now: NowDep) -> BeliefOut:
    row, b, ctx = ops.create_belief(session, cache, body, now)
    return convert.belief_out(row, b, ctx.ids)


@router.get(
    "/{belief_id}", response_model=BeliefOut, responses=errors(*READ), dependencies=[ReadAuth]
)
def get_belief(belief_id: BeliefId, session: ReadSessionDep, cache: CacheDep) -> BeliefOut:
    row, b, ctx = ops.load_belief(session, cache, belief_id, store=True)
    return convert.belief_out(row, b, ctx.ids)


@router.get(
    "/{belief_id}/history",
    response_model=BeliefHistoryOut,
    responses=errors(*READ),
    dependencies=[ReadAuth],
)
def get_history(belief_id: BeliefId, session: ReadSessionDep) -> BeliefHistoryOut:
    return belief_ops.history(session, belief_id)


@router.post(
    "/{belief_id}/predict",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
async def predict(
    belief_id: BeliefId, body: PredictIn, sessions: SessionsDep, cache: CacheDep, now: NowDep
) -> Response:
    async with write_gate(sessions):
        body_json = await run_in_threadpool(
            _write, sessions, ops.predict_free_belief, cache, belief_id, body, now
        )
    return json_response(body_json)


@router.post(
    "/{belief_id}/update",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
async def update(
    belief_id: BeliefId,
    body: LikelihoodUpdate | AppearanceUpdate,
    sessions: SessionsDep,
    cache: CacheDep,
    now: NowDep,
) -> Response:
    # A hot write (benchmarks/load.py): the gate, then one thread-pool hop for the whole
    # transaction and the serialisation, where a SessionDep route takes several.
    async with write_gate(sessions):
        body_json = await run_in_threadpool(
            _write, sessions, ops.update_free_belief, cache, belief_id, body, now
        )
    return json_response(body_json)


def _write(
    sessions: Sessions,
    operation: Callable[..., tuple[BeliefRow, planner.Belief, ops.BeliefContext]],
    *args: Any,
) -> bytes:
    """One write transaction (BEGIN IMMEDIATE on SQLite) that changes a belief: its JSON body."""
    with sessions.write.begin() as session:
        row, b, ctx = operation(session, *args)
    return convert.belief_out(row, b, ctx.ids).model_dump_json().encode()


@router.post(
    "/{belief_id}/next-action",
    response_model=NextActionOut,
    responses=errors(*READ, 400, 413, 503),
    dependencies=[ReadAuth],
)
def next_action(
    belief_id: BeliefId,
    body: NextActionIn,
    session: ReadSessionDep,
    cache: CacheDep,
    settings: SettingsDep,
) -> NextActionOut:
    """Bounded by ATG_DECISION_DEADLINE_S: past it, the best action found so far, marked
    `truncated` (503 when there is none yet)."""
    return ops.next_action(session, cache, belief_id, body, settings.decision_deadline_s)
