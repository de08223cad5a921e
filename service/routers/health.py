from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from service.deps import ReadSessionDep
from service.routers import errors
from service.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, responses=errors(503))
def healthz(session: ReadSessionDep) -> Health:
    session.execute(text("SELECT 1"))
    return Health(status="ok", database="ok")
