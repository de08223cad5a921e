from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, status

from service import convert
from service import operations as ops
from service.deps import CacheDep, NowDep, ReadAuth, ReadSessionDep, SessionDep, WriteAuth
from service.routers import READ, WRITE, errors
from service.schemas import (
    MAX_INT,
    AppearanceUpdate,
    BeliefIn,
    BeliefOut,
    LikelihoodUpdate,
    NextActionIn,
    NextActionOut,
    PredictIn,
)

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


@router.post(
    "/{belief_id}/predict",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def predict(
    belief_id: BeliefId, body: PredictIn, session: SessionDep, cache: CacheDep, now: NowDep
) -> BeliefOut:
    row, b, ctx = ops.predict_belief(session, cache, belief_id, body, now)
    return convert.belief_out(row, b, ctx.ids)


@router.post(
    "/{belief_id}/update",
    response_model=BeliefOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def update(
    belief_id: BeliefId,
    body: LikelihoodUpdate | AppearanceUpdate,
    session: SessionDep,
    cache: CacheDep,
    now: NowDep,
) -> BeliefOut:
    row, b, ctx = ops.update_belief(session, cache, belief_id, body, now)
    return convert.belief_out(row, b, ctx.ids)


@router.post(
    "/{belief_id}/next-action",
    response_model=NextActionOut,
    responses=errors(*READ, 400, 413),
    dependencies=[ReadAuth],
)
def next_action(
    belief_id: BeliefId, body: NextActionIn, session: ReadSessionDep, cache: CacheDep
) -> NextActionOut:
    return convert.choice_out(ops.next_action(session, cache, belief_id, body))
