"""The app factory: settings, database, routers, and the one place errors are translated."""

from __future__ import annotations

from typing import Any

from fastapi import Depends, FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from fastapi_offline import FastAPIOffline
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.middleware.trustedhost import TrustedHostMiddleware

import planner
from db import Conflict, DbError, NotFound, Sessions, make_engine, upgrade
from planner.objects.spec_errors import excerpt
from service.cache import ModelCache, ModelJsonCache
from service.deps import Clock, reject_unknown_query, system_clock
from service.errors import DATABASE_BUSY, INTEGRITY, ServiceError
from service.middleware import BodyLimit
from service.routers import aspects, beliefs, experiments, health, models, plans, trials
from service.settings import Settings, get_settings
from service.ui import router as ui_router
from service.ui import static_router as ui_static_router

DESCRIPTION = """Belief-space planning over Aspect Transition Graph object models.

Writes and worker calls need `Authorization: Bearer <ATG_API_TOKEN>` when the service has a
token. Errors are `{"detail": message, "field": ..., "choices": [...]}`.
"""


def _body(
    detail: str, field: str | None = None, choices: list[str] | None = None
) -> dict[str, Any]:
    body: dict[str, Any] = {"detail": detail}
    if field is not None:
        body["field"] = field
    if choices is not None:
        body["choices"] = choices
    return body


#: A 422 lists at most this many validation issues.
MAX_ISSUES = 20


def _input_excerpt(value: Any) -> str:
    if isinstance(value, dict | list | tuple):
        return f"a {type(value).__name__} of {len(value)} items"
    return excerpt(repr(value))


def _issue(error: Any) -> dict[str, Any]:
    issue: dict[str, Any] = {
        "loc": [excerpt(str(p)) for p in error.get("loc", ())],
        "msg": excerpt(str(error.get("msg", "")), 300),
        "type": str(error.get("type", "")),
    }
    if "input" in error and error.get("type") != "missing":
        issue["input"] = _input_excerpt(error["input"])
    return issue


def planner_status(exc: planner.PlannerError) -> int:
    if isinstance(exc, planner.DuplicateName):
        return 409
    return 422


def install_error_handlers(app: FastAPI, routes: list[APIRoute]) -> None:
    @app.exception_handler(planner.PlannerError)
    async def on_planner_error(_request: Request, exc: planner.PlannerError) -> JSONResponse:
        field = "goal" if isinstance(exc, planner.UnreachableGoal) else getattr(exc, "field", None)
        known = getattr(exc, "known", None)
        return JSONResponse(
            _body(str(exc), field, list(known) if known is not None else None),
            status_code=planner_status(exc),
        )

    @app.exception_handler(StarletteHTTPException)
    async def on_http(request: Request, exc: StarletteHTTPException) -> Any:
        if exc.status_code == 405:
            # Starlette lists only the first matching route's methods; list every route's.
            methods: set[str] = set()
            for route in routes:
                if route.path_regex.match(request.url.path):
                    methods |= route.methods or set()
            exc.headers = {**(exc.headers or {}), "Allow": ", ".join(sorted(methods))}
        return await http_exception_handler(request, exc)

    @app.exception_handler(RequestValidationError)
    async def on_validation(_request: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's default echoes the whole input (megabytes, or a NaN that is not JSON): give
        # loc, msg and type, and the input as a short excerpt of its repr.
        issues = [_issue(e) for e in exc.errors()[:MAX_ISSUES]]
        field = ".".join(issues[0]["loc"]) if issues else None
        return JSONResponse(_body(issues, field), status_code=422)  # type: ignore[arg-type]

    @app.exception_handler(NotFound)
    async def on_not_found(_request: Request, exc: NotFound) -> JSONResponse:
        known = None if exc.known is None else list(exc.known)
        return JSONResponse(_body(str(exc), exc.field, known), status_code=404)

    @app.exception_handler(Conflict)
    async def on_conflict(_request: Request, exc: Conflict) -> JSONResponse:
        return JSONResponse(_body(exc.message, exc.field), status_code=409)

    @app.exception_handler(DbError)
    async def on_db_error(_request: Request, exc: DbError) -> JSONResponse:
        return JSONResponse(_body(str(exc)), status_code=409)

    @app.exception_handler(ServiceError)
    async def on_service_error(_request: Request, exc: ServiceError) -> JSONResponse:
        return JSONResponse(_body(str(exc), exc.field), status_code=exc.status_code)

    @app.exception_handler(IntegrityError)
    async def on_integrity(_request: Request, exc: IntegrityError) -> JSONResponse:
        # A race that a pre-check could not see (two requests creating one name at once).
        reason = str(exc.orig).splitlines()[0] if exc.orig is not None else "constraint"
        return JSONResponse(_body(INTEGRITY.format(reason=reason)), status_code=409)

    @app.exception_handler(OperationalError)
    async def on_operational(_request: Request, exc: OperationalError) -> JSONResponse:
        if "locked" in str(exc.orig) or "busy" in str(exc.orig):
            return JSONResponse(_body(DATABASE_BUSY), status_code=503, headers={"Retry-After": "1"})
        raise exc


def create_app(settings: Settings | None = None, clock: Clock = system_clock) -> FastAPI:
    """The ASGI app. Runs the migrations first when settings.migrate_on_start."""
    settings = settings or get_settings()
    if settings.migrate_on_start:
        upgrade(settings.database_url)
    app = FastAPIOffline(
        title="atg",
        version="0.1.0",
        description=DESCRIPTION,
        dependencies=[Depends(reject_unknown_query)],
    )
    app.state.settings = settings
    app.state.sessions = Sessions(make_engine(settings.database_url))
    app.state.model_cache = ModelCache(settings.model_cache_size)
    app.state.model_json_cache = ModelJsonCache(settings.model_cache_size)
    app.state.clock = clock
    routers = (
        health.router,
        models.router,
        aspects.router,
        plans.router,
        beliefs.router,
        trials.router,
        experiments.router,
    )
    install_error_handlers(
        app, [r for router in routers for r in router.routes if isinstance(r, APIRoute)]
    )
    for router in routers:
        app.include_router(router)
    app.include_router(ui_static_router)  # before /ui's catch-all 404
    app.include_router(ui_router)
    app.add_middleware(BodyLimit, max_body_bytes=settings.max_body_bytes)
    # Added last, so outermost: a request for another host is refused before anything else.
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=settings.trusted_hosts)
    return app
