"""A model's graph read as plain rows (no ORM objects): the hot reads of big models.

Loading a model at the size limits as ORM objects (5,000 aspects, 1,000 actions, 50,000 edges)
took seconds; the same columns as tuples take a fraction of that. Rows come in id order, as the
ORM relationships give them (ModelRow's order_by), so planner models built from either agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, aliased

from db.errors import NotFound
from db.tables import ActionRow, AspectRow, EdgeRow, ModelRow


@dataclass(frozen=True, slots=True)
class Graph:
    """header: (id, name, description, object, created_at, robot); aspects: (id, name,
    epsilon_radius_m, roa_radius_m, appearance); actions: (name, kind, controller, parameters,
    motor_resources, cost_s); edges: see edge_rows."""

    header: tuple[Any, ...]
    aspects: list[tuple[Any, ...]]
    actions: list[tuple[Any, ...]]
    edges: list[tuple[Any, ...]]

    @property
    def name(self) -> str:
        return str(self.header[1])


def _check_model(session: Session, model_id: int) -> str:
    name = session.execute(select(ModelRow.name).where(ModelRow.id == model_id)).scalar()
    if name is None:
        raise NotFound("model", model_id)
    return name


def edge_rows(session: Session, model_id: int, edge_id: int | None = None) -> list[tuple[Any, ...]]:
    """(id, source, target, action, error_bound_m, successes, failures, errors_m) of the model's
    edges in id order (or of its one edge edge_id: NotFound if it has none such)."""
    _check_model(session, model_id)
    source, target = aliased(AspectRow), aliased(AspectRow)
    query = (
        select(
            EdgeRow.id,
            source.name,
            target.name,
            ActionRow.name,
            EdgeRow.error_bound_m,
            EdgeRow.successes,
            EdgeRow.failures,
            EdgeRow.errors_m,
        )
        .join(source, source.id == EdgeRow.source_id)
        .join(target, target.id == EdgeRow.target_id)
        .join(ActionRow, ActionRow.id == EdgeRow.action_id)
        .where(EdgeRow.model_id == model_id)
        .order_by(EdgeRow.id)
    )
    if edge_id is not None:
        query = query.where(EdgeRow.id == edge_id)
    rows = [tuple(r) for r in session.execute(query).all()]
    if edge_id is not None and not rows:
        raise NotFound("edge", edge_id)
    return rows


def aspect_rows(session: Session, model_id: int, name: str | None = None) -> list[AspectRow]:
    """The model's aspects in id order (or its one aspect `name`: NotFound naming the known
    ones if it has none such), without their observations, Jacobians or calibrations."""
    _check_model(session, model_id)
    query = select(AspectRow).where(AspectRow.model_id == model_id).order_by(AspectRow.id)
    if name is None:
        return list(session.scalars(query).all())
    row = session.scalars(query.where(AspectRow.name == name)).first()
    if row is None:
        known = session.scalars(select(AspectRow.name).where(AspectRow.model_id == model_id)).all()
        raise NotFound("aspect", name, known=tuple(sorted(known)))
    return [row]


def model_graph(session: Session, model_id: int) -> Graph:
    header = session.execute(
        select(
            ModelRow.id,
            ModelRow.name,
            ModelRow.description,
            ModelRow.object,
            ModelRow.created_at,
            ModelRow.robot,
        ).where(ModelRow.id == model_id)
    ).first()
    if header is None:
        raise NotFound("model", model_id)
    aspects = session.execute(
        select(
            AspectRow.id,
            AspectRow.name,
            AspectRow.epsilon_radius_m,
            AspectRow.roa_radius_m,
            AspectRow.appearance,
        )
        .where(AspectRow.model_id == model_id)
        .order_by(AspectRow.id)
    ).all()
    actions = session.execute(
        select(
            ActionRow.name,
            ActionRow.kind,
            ActionRow.controller,
            ActionRow.parameters,
            ActionRow.motor_resources,
            ActionRow.cost_s,
        )
        .where(ActionRow.model_id == model_id)
        .order_by(ActionRow.id)
    ).all()
    return Graph(
        tuple(header),
        [tuple(r) for r in aspects],
        [tuple(r) for r in actions],
        edge_rows(session, model_id),
    )
