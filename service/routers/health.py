from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text
from sqlalchemy.exc import SQLAlchemyError

from planner.contract import Health
from service.deps import SessionsDep
from service.routers import errors

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, responses=errors(503))
def healthz(sessions: SessionsDep) -> Health | JSONResponse:
    try:
        with sessions.read.begin() as session:
            session.execute(text("SELECT 1"))
    except SQLAlchemyError as exc:
        reason = str(getattr(exc, "orig", None) or exc).splitlines()[0]
        return JSONResponse({"detail": f"database: {reason}"}, status_code=503)
    return Health(status="ok", database="ok")
