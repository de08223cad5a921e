"""Aspects, edges, observations, Jacobians and calibrations of one model."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response, status
from pydantic import TypeAdapter
from sqlalchemy.orm import Session

from db import repo
from db.repo import graph
from db.tables import AspectRow
from planner.contract import (
    MAX_INT,
    NAME_PATTERN,
    AspectIn,
    AspectOut,
    AspectPatch,
    CalibrationIn,
    CalibrationOut,
    EdgeIn,
    EdgeOut,
    EdgePatch,
    JacobianIn,
    JacobianOut,
    ObservationOut,
)
from service import convert
from service import operations as ops
from service.deps import NowDep, ReadAuth, ReadSessionDep, SessionDep, WriteAuth
from service.media import CheckedObservationDep
from service.routers import PNG_RESPONSE, READ, WRITE, errors, json_response

router = APIRouter(prefix="/models/{model_id}", tags=["aspects and edges"])
ModelId = Annotated[int, Path(ge=1, le=MAX_INT)]
EdgeId = Annotated[int, Path(ge=1, le=MAX_INT)]
AspectName = Annotated[str, Path(pattern=NAME_PATTERN, max_length=128)]
EDGE_LIST = TypeAdapter(list[EdgeOut])


def _aspect_row(session: Session, model_id: int, name: str) -> AspectRow:
    """One aspect, without loading the model's graph (seconds at the size limits)."""
    return graph.aspect_rows(session, model_id, name)[0]


def _aspect_out(session: Session, model_id: int, name: str) -> AspectOut:
    aspect = _aspect_row(session, model_id, name)
    return convert.aspect_out(
        aspect,
        aspect.id in repo.observed_aspect_ids(session, model_id),
        aspect.id in repo.calibrated_aspect_ids(session, model_id),
    )


# --- aspects ----------------------------------------------------------------------------------


@router.post(
    "/aspects",
    status_code=status.HTTP_201_CREATED,
    response_model=AspectOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_aspect(model_id: ModelId, body: AspectIn, session: SessionDep, now: NowDep) -> AspectOut:
    ops.add_aspect(session, model_id, body, now)
    return _aspect_out(session, model_id, body.name)


@router.get(
    "/aspects", response_model=list[AspectOut], responses=errors(*READ), dependencies=[ReadAuth]
)
def list_aspects(model_id: ModelId, session: ReadSessionDep) -> list[AspectOut]:
    rows = graph.aspect_rows(session, model_id)
    observed = repo.observed_aspect_ids(session, model_id)
    calibrated = repo.calibrated_aspect_ids(session, model_id)
    return [convert.aspect_out(a, a.id in observed, a.id in calibrated) for a in rows]


@router.get(
    "/aspects/{aspect}", response_model=AspectOut, responses=errors(*READ), dependencies=[ReadAuth]
)
def get_aspect(model_id: ModelId, aspect: AspectName, session: ReadSessionDep) -> AspectOut:
    return _aspect_out(session, model_id, aspect)


@router.patch(
    "/aspects/{aspect}",
    response_model=AspectOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def patch_aspect(
    model_id: ModelId, aspect: AspectName, body: AspectPatch, session: SessionDep, now: NowDep
) -> AspectOut:
    ops.patch_aspect(session, model_id, aspect, body, now)
    return _aspect_out(session, model_id, aspect)


@router.delete(
    "/aspects/{aspect}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def delete_aspect(
    model_id: ModelId, aspect: AspectName, session: SessionDep, now: NowDep
) -> Response:
    repo.delete_aspect(session, repo.get_model(session, model_id), aspect, now)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


# --- edges ------------------------------------------------------------------------------------


@router.post(
    "/edges",
    status_code=status.HTTP_201_CREATED,
    response_model=EdgeOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def create_edge(model_id: ModelId, body: EdgeIn, session: SessionDep, now: NowDep) -> EdgeOut:
    edge = ops.add_edge(session, model_id, body, now)
    return convert.edge_out(repo.get_model(session, model_id), edge)


@router.get(
    "/edges", response_model=list[EdgeOut], responses=errors(*READ), dependencies=[ReadAuth]
)
def list_edges(model_id: ModelId, session: ReadSessionDep) -> Response:
    """Linear in the edges: plain rows with their names joined in, no ORM graph, serialised
    once (FastAPI would validate the 50,000 edges of a model at the limits again)."""
    edges = [convert.edge_row_out(e) for e in graph.edge_rows(session, model_id)]
    return json_response(EDGE_LIST.dump_json(edges))


@router.get(
    "/edges/{edge_id}", response_model=EdgeOut, responses=errors(*READ), dependencies=[ReadAuth]
)
def get_edge(model_id: ModelId, edge_id: EdgeId, session: ReadSessionDep) -> EdgeOut:
    return convert.edge_row_out(graph.edge_rows(session, model_id, edge_id)[0])


@router.patch(
    "/edges/{edge_id}", response_model=EdgeOut, responses=errors(*WRITE), dependencies=[WriteAuth]
)
def patch_edge(
    model_id: ModelId, edge_id: EdgeId, body: EdgePatch, session: SessionDep, now: NowDep
) -> EdgeOut:
    row, edge = ops.patch_edge(session, model_id, edge_id, body, now)
    return convert.edge_out(row, edge)


@router.delete(
    "/edges/{edge_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def delete_edge(model_id: ModelId, edge_id: EdgeId, session: SessionDep, now: NowDep) -> Response:
    repo.delete_edge(session, repo.get_model(session, model_id), edge_id, now)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


# --- observation, jacobian and calibration -----------------------------------------------------


@router.put(
    "/aspects/{aspect}/observation",
    response_model=ObservationOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def put_observation(
    model_id: ModelId,
    aspect: AspectName,
    checked: CheckedObservationDep,  # before session: decoded outside the write gate
    session: SessionDep,
    now: NowDep,
) -> ObservationOut:
    return convert.observation_out(ops.put_observation(session, model_id, aspect, checked, now))


@router.get(
    "/aspects/{aspect}/observation",
    response_model=ObservationOut,
    responses=errors(*READ),
    dependencies=[ReadAuth],
)
def get_observation(
    model_id: ModelId, aspect: AspectName, session: ReadSessionDep
) -> ObservationOut:
    row = _aspect_row(session, model_id, aspect)
    return convert.observation_out(repo.get_observation(session, row))


@router.get(
    "/aspects/{aspect}/image.png",
    response_class=Response,
    responses=errors(*READ, extra=PNG_RESPONSE),
    dependencies=[ReadAuth],
)
def get_image(model_id: ModelId, aspect: AspectName, session: ReadSessionDep) -> Response:
    row = _aspect_row(session, model_id, aspect)
    return Response(repo.get_observation(session, row).rgb_png, media_type="image/png")


@router.put(
    "/aspects/{aspect}/jacobian",
    response_model=JacobianOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def put_jacobian(
    model_id: ModelId, aspect: AspectName, body: JacobianIn, session: SessionDep, now: NowDep
) -> JacobianOut:
    return ops.put_jacobian(session, model_id, aspect, body, now)


@router.get(
    "/aspects/{aspect}/jacobian",
    response_model=JacobianOut,
    responses=errors(*READ),
    dependencies=[ReadAuth],
)
def get_jacobian(model_id: ModelId, aspect: AspectName, session: ReadSessionDep) -> JacobianOut:
    row = _aspect_row(session, model_id, aspect)
    return convert.jacobian_out(repo.get_jacobian(session, row))


@router.put(
    "/aspects/{aspect}/calibration",
    response_model=CalibrationOut,
    responses=errors(*WRITE),
    dependencies=[WriteAuth],
)
def put_calibration(
    model_id: ModelId, aspect: AspectName, body: CalibrationIn, session: SessionDep, now: NowDep
) -> CalibrationOut:
    return ops.put_calibration(session, model_id, aspect, body, now)


@router.get(
    "/aspects/{aspect}/calibration",
    response_model=CalibrationOut,
    responses=errors(*READ),
    dependencies=[ReadAuth],
)
def get_calibration(
    model_id: ModelId, aspect: AspectName, session: ReadSessionDep
) -> CalibrationOut:
    row = _aspect_row(session, model_id, aspect)
    return convert.calibration_out(row.name, repo.get_calibration(session, row))
