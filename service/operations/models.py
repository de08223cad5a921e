"""Models and their edges: create, read (cached per model version), add and patch edges.

Compiled planner models are cached per model version (service/cache.py), and only from
transactions that have not changed that model (reads, belief updates), so an uncommitted revision
never enters the cache. The version is read before the model: a value is never older than the
version it is stored under.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

import planner
from db import repo
from db.repo import graph
from db.tables import EdgeRow, ModelRow
from planner import contract as s
from planner.objects import SpecError, object_from_wire, object_to_wire
from service import convert
from service.cache import ModelCache, ModelJsonCache
from service.errors import InvalidInput


def domain_model(
    session: Session, cache: ModelCache, model_id: int, *, store: bool
) -> planner.ObjectModel:
    version = repo.model_version(session, model_id)
    model = cache.get(model_id, version)
    if model is None:
        model = convert.graph_to_domain(graph.model_graph(session, model_id))
        if store:
            cache.put(model_id, version, model)
    return model


def model_out(session: Session, row: ModelRow) -> s.ModelOut:
    return convert.model_out(
        row, repo.observed_aspect_ids(session, row.id), repo.calibrated_aspect_ids(session, row.id)
    )


def model_json(session: Session, cache: ModelJsonCache, model_id: int) -> bytes:
    """The `GET /models/{id}` body as JSON, served from the cache while the version holds.

    Call it in a read transaction only: the version and the body then come from one snapshot.
    """
    version = repo.model_version(session, model_id)
    body = cache.get(model_id, version)
    if body is None:
        out = convert.graph_model_out(
            graph.model_graph(session, model_id),
            repo.observed_aspect_ids(session, model_id),
            repo.calibrated_aspect_ids(session, model_id),
        )
        body = out.model_dump_json().encode()
        cache.put(model_id, version, body)
    return body


def _object_wire(body: dict[str, Any] | None) -> dict[str, Any] | None:
    """The model's object spec, validated by the planner's model (422 naming its field)."""
    if body is None:
        return None
    try:
        spec = object_from_wire(body, source="object")
    except SpecError as exc:
        field = "object" if exc.field == "(top level)" else f"object.{exc.field}"
        raise InvalidInput(field, exc.message) from exc
    return object_to_wire(spec)


def create_model(session: Session, body: s.ModelIn, now: datetime) -> ModelRow:
    domain = convert.model_to_domain(body)
    spec = _object_wire(body.object)
    model = convert.model_to_row(domain, body.description, now)
    model.object = spec
    row = repo.add_model(session, model)
    convert.attach_edges(row, domain)
    session.flush()
    return row


def add_edge(session: Session, model_id: int, body: s.EdgeIn, now: datetime) -> EdgeRow:
    row = repo.get_model(session, model_id)
    domain = convert.row_to_domain(row)
    new = convert.edge_to_domain(body)
    # Constructing the model validates the edge: unknown aspects / actions, duplicate key.
    planner.ObjectModel(
        domain.name, domain.aspects, domain.actions, (*domain.edges, new), domain.robot
    )
    source = repo.get_aspect(row, body.source)
    target = repo.get_aspect(row, body.target)
    action = repo.find_action(row, body.action)
    assert action is not None  # validated above
    return repo.add_edge(session, row, convert.edge_row(new, source, target, action), new.key, now)


def patch_edge(
    session: Session, model_id: int, edge_id: int, body: s.EdgePatch, now: datetime
) -> tuple[ModelRow, EdgeRow]:
    row = repo.get_model(session, model_id)
    edge = repo.get_edge(row, edge_id)
    changes = body.model_dump(exclude_none=True)
    for key, value in changes.items():
        setattr(edge, key, value)
    if changes:
        repo.touch_model(row, now)
    session.flush()
    return row, edge
