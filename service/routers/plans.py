"""Plans and analysis of a model (reads: they change nothing)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response
from starlette.concurrency import run_in_threadpool

from db import Sessions
from planner.contract import MAX_INT, NAME_PATTERN, AnalysisOut, PlanIn, PlanOut
from service import convert
from service import operations as ops
from service.cache import ModelCache
from service.deps import CacheDep, ReadAuth, ReadSessionDep, SessionsDep
from service.routers import READ, errors, json_response

router = APIRouter(prefix="/models/{model_id}", tags=["plans"])
ModelId = Annotated[int, Path(ge=1, le=MAX_INT)]


@router.post(
    "/plan",
    response_model=PlanOut,
    responses=errors(*READ, 400, 413),
    dependencies=[ReadAuth],
)
async def plan(model_id: ModelId, body: PlanIn, sessions: SessionsDep, cache: CacheDep) -> Response:
    # The hot path: one thread-pool hop for the whole read transaction and the serialisation
    # (benchmarks/service.py, benchmarks/load.py).
    return json_response(await run_in_threadpool(_plan, sessions, cache, model_id, body))


def _plan(sessions: Sessions, cache: ModelCache, model_id: int, body: PlanIn) -> bytes:
    with sessions.read.begin() as session:
        p = ops.plan(session, cache, model_id, body)
    return convert.plan_out(p).model_dump_json().encode()


@router.get(
    "/analysis", response_model=AnalysisOut, responses=errors(*READ), dependencies=[ReadAuth]
)
def analysis(
    model_id: ModelId,
    session: ReadSessionDep,
    cache: CacheDep,
    goals: Annotated[
        list[Annotated[str, Query(pattern=NAME_PATTERN, max_length=128)]] | None,
        Query(max_length=1000),
    ] = None,
) -> AnalysisOut:
    return convert.analysis_out(ops.analyse(session, cache, model_id, goals or []))
