"""Plans and analysis of a model (reads: they change nothing)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query

from service import convert
from service import operations as ops
from service.deps import CacheDep, ReadAuth, ReadSessionDep
from service.routers import READ, errors
from service.schemas import MAX_INT, NAME_PATTERN, AnalysisOut, PlanIn, PlanOut

router = APIRouter(prefix="/models/{model_id}", tags=["plans"])
ModelId = Annotated[int, Path(ge=1, le=MAX_INT)]


@router.post(
    "/plan",
    response_model=PlanOut,
    responses=errors(*READ, 400, 413),
    dependencies=[ReadAuth],
)
def plan(model_id: ModelId, body: PlanIn, session: ReadSessionDep, cache: CacheDep) -> PlanOut:
    return convert.plan_out(ops.plan(session, cache, model_id, body))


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
