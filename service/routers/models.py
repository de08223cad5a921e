from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response, status
from starlette.concurrency import run_in_threadpool

from db import Sessions, repo
from planner.contract import MAX_INT, ModelIn, ModelList, ModelOut, ModelSummary
from service import operations as ops
from service.cache import ModelJsonCache
from service.deps import (
    CacheDep,
    JsonCacheDep,
    NowDep,
    ReadAuth,
    ReadSessionDep,
    SessionDep,
    SessionsDep,
    WriteAuth,
)
from service.routers import READ, WRITE, errors, json_response

router = APIRouter(prefix="/models", tags=["models"])
ModelId = Annotated[int, Path(ge=1, le=MAX_INT)]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ModelOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_model(body: ModelIn, session: SessionDep, now: NowDep) -> ModelOut:
    return ops.model_out(session, ops.create_model(session, body, now))


@router.get("", response_model=ModelList, responses=errors(*READ), dependencies=[ReadAuth])
def list_models(
    session: ReadSessionDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
) -> ModelList:
    items, total = repo.list_models(session, limit, offset)
    return ModelList(
        items=[ModelSummary(id=i, name=n, aspects=a, edges=e) for i, n, a, e in items],
        total=total,
    )


@router.get(
    "/{model_id}", response_model=ModelOut, responses=errors(*READ), dependencies=[ReadAuth]
)
async def get_model(model_id: ModelId, sessions: SessionsDep, cache: JsonCacheDep) -> Response:
    # A hot read (benchmarks/load.py): one thread-pool hop, the body cached per model version.
    return json_response(await run_in_threadpool(_model_json, sessions, cache, model_id))


def _model_json(sessions: Sessions, cache: ModelJsonCache, model_id: int) -> bytes:
    with sessions.read.begin() as session:
        return ops.model_json(session, cache, model_id)


@router.delete(
    "/{model_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def delete_model(
    model_id: ModelId, session: SessionDep, cache: CacheDep, json_cache: JsonCacheDep
) -> Response:
    repo.delete_model(session, model_id)
    cache.drop(model_id)
    json_cache.drop(model_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
