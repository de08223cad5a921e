"""Rows of an ATG model: the model, its aspects (with observation, J_v and calibration), actions
and edges.

``models.revision`` grows with every change to a model's aspects (and their observations),
actions or edges so that callers can cache a compiled planner model or a serialised response per
(model id, revision).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    ForeignKeyConstraint,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from db.tables.base import NAME_LEN, Base

#: The robot of a model that names none (and of every model before migration 0008): the torso,
#: which can slide and funnel. JSON text, so one server default serves SQLite and PostgreSQL.
TORSO_ROBOT_JSON = '{"name": "torso", "actions": ["slide", "funnel"]}'


class ModelRow(Base):
    __tablename__ = "models"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_LEN), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    revision: Mapped[int] = mapped_column(Integer, default=1)
    # The object spec's self-contained wire form (planner.objects); null for models without one.
    object: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    # {"name": str, "actions": [action kind, ...]}: the robot the model was built for.
    robot: Mapped[dict[str, Any]] = mapped_column(
        JSON, server_default=text(f"'{TORSO_ROBOT_JSON}'")
    )
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)

    aspects: Mapped[list[AspectRow]] = relationship(
        back_populates="model",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="AspectRow.id",
    )
    actions: Mapped[list[ActionRow]] = relationship(
        back_populates="model",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="ActionRow.id",
    )
    edges: Mapped[list[EdgeRow]] = relationship(
        back_populates="model",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="EdgeRow.id",
    )


class AspectRow(Base):
    __tablename__ = "aspects"
    __table_args__ = (
        UniqueConstraint("model_id", "name", name="uq_aspects_model_id_name"),
        # Lets edges reference (model_id, aspect id): an edge cannot join another model's aspect.
        UniqueConstraint("model_id", "id", name="uq_aspects_model_id_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("models.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(NAME_LEN))
    epsilon_radius_m: Mapped[float] = mapped_column(Float)
    roa_radius_m: Mapped[float] = mapped_column(Float)
    appearance: Mapped[str] = mapped_column(String(NAME_LEN))

    model: Mapped[ModelRow] = relationship(back_populates="aspects")
    observation: Mapped[ObservationRow | None] = relationship(
        back_populates="aspect", cascade="all, delete-orphan", passive_deletes=True, lazy="select"
    )
    jacobian: Mapped[JacobianRow | None] = relationship(
        back_populates="aspect", cascade="all, delete-orphan", passive_deletes=True, lazy="select"
    )
    calibration: Mapped[CalibrationRow | None] = relationship(
        back_populates="aspect", cascade="all, delete-orphan", passive_deletes=True, lazy="select"
    )


class ObservationRow(Base):
    """The stored observation of an aspect (one per aspect)."""

    __tablename__ = "observations"

    aspect_id: Mapped[int] = mapped_column(
        ForeignKey("aspects.id", ondelete="CASCADE"), primary_key=True
    )
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    fx: Mapped[float] = mapped_column(Float)
    fy: Mapped[float] = mapped_column(Float)
    cx: Mapped[float] = mapped_column(Float)
    cy: Mapped[float] = mapped_column(Float)
    descriptor_kind: Mapped[str] = mapped_column(String(16))
    keypoints: Mapped[list[Any]] = mapped_column(JSON)  # (N, 6) x, y, size, angle, resp, octave
    descriptors: Mapped[bytes] = mapped_column(LargeBinary)  # uint8 (N, 32) | float32 (N, 128)
    rgb_png: Mapped[bytes] = mapped_column(LargeBinary)  # PNG (H, W, 3)
    depth: Mapped[bytes] = mapped_column(LargeBinary)  # little-endian float32 (H, W), metres
    joint_positions: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    hand_pose_truth: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    updated_at: Mapped[datetime] = mapped_column(DateTime)

    aspect: Mapped[AspectRow] = relationship(back_populates="observation")


class JacobianRow(Base):
    """The learned visuomotor Jacobian of an aspect, memorised across runs."""

    __tablename__ = "jacobians"

    aspect_id: Mapped[int] = mapped_column(
        ForeignKey("aspects.id", ondelete="CASCADE"), primary_key=True
    )
    rows: Mapped[int] = mapped_column(Integer)
    cols: Mapped[int] = mapped_column(Integer)
    values: Mapped[list[Any]] = mapped_column(JSON)  # (rows, cols)
    runs: Mapped[int] = mapped_column(Integer, default=0)
    updated_at: Mapped[datetime] = mapped_column(DateTime)

    aspect: Mapped[AspectRow] = relationship(back_populates="jacobian")


class CalibrationRow(Base):
    """What the servo needs to funnel into an aspect, measured when the model was built: the
    probe-gn J_v (4 T, 7), the static target keypoints (indices into the T), and the
    convergence thresholds. Measured against the aspect's observation, so replacing the
    observation deletes it."""

    __tablename__ = "calibrations"

    aspect_id: Mapped[int] = mapped_column(
        ForeignKey("aspects.id", ondelete="CASCADE"), primary_key=True
    )
    rows: Mapped[int] = mapped_column(Integer)
    cols: Mapped[int] = mapped_column(Integer)
    values: Mapped[list[Any]] = mapped_column(JSON)  # (rows, cols)
    static_keypoints: Mapped[list[Any]] = mapped_column(JSON)  # sorted indices in [0, rows / 4)
    epsilon_residual_px: Mapped[float] = mapped_column(Float)
    epsilon_potential: Mapped[float] = mapped_column(Float)
    updated_at: Mapped[datetime] = mapped_column(DateTime)

    aspect: Mapped[AspectRow] = relationship(back_populates="calibration")


class ActionRow(Base):
    __tablename__ = "actions"
    __table_args__ = (
        UniqueConstraint("model_id", "name", name="uq_actions_model_id_name"),
        UniqueConstraint("model_id", "id", name="uq_actions_model_id_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("models.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(NAME_LEN))
    kind: Mapped[str] = mapped_column(String(16))
    controller: Mapped[str] = mapped_column(String(NAME_LEN), default="")
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON)
    motor_resources: Mapped[list[Any]] = mapped_column(JSON)
    # Its time cost in seconds; null: its kind's default (planner.model.DEFAULT_COST_S).
    cost_s: Mapped[float | None] = mapped_column(Float, nullable=True)

    model: Mapped[ModelRow] = relationship(back_populates="actions")


class EdgeRow(Base):
    """An action edge with the outcome statistics of the trials that ran it."""

    __tablename__ = "edges"
    __table_args__ = (
        UniqueConstraint(
            "model_id", "source_id", "target_id", "action_id", name="uq_edges_model_id_key"
        ),
        ForeignKeyConstraint(
            ["model_id", "source_id"],
            ["aspects.model_id", "aspects.id"],
            ondelete="CASCADE",
            name="fk_edges_source_aspects",
        ),
        ForeignKeyConstraint(
            ["model_id", "target_id"],
            ["aspects.model_id", "aspects.id"],
            ondelete="CASCADE",
            name="fk_edges_target_aspects",
        ),
        ForeignKeyConstraint(
            ["model_id", "action_id"],
            ["actions.model_id", "actions.id"],
            ondelete="CASCADE",
            name="fk_edges_action_actions",
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("models.id", ondelete="CASCADE"), index=True)
    source_id: Mapped[int] = mapped_column(Integer)
    target_id: Mapped[int] = mapped_column(Integer)
    action_id: Mapped[int] = mapped_column(Integer)
    error_bound_m: Mapped[float] = mapped_column(Float)
    successes: Mapped[int] = mapped_column(Integer, default=0)
    failures: Mapped[int] = mapped_column(Integer, default=0)
    errors_m: Mapped[list[Any]] = mapped_column(JSON)

    model: Mapped[ModelRow] = relationship(back_populates="edges")
    source: Mapped[AspectRow] = relationship(
        foreign_keys=[source_id], primaryjoin="EdgeRow.source_id == AspectRow.id", viewonly=True
    )
    target: Mapped[AspectRow] = relationship(
        foreign_keys=[target_id], primaryjoin="EdgeRow.target_id == AspectRow.id", viewonly=True
    )
    action: Mapped[ActionRow] = relationship(
        foreign_keys=[action_id], primaryjoin="EdgeRow.action_id == ActionRow.id", viewonly=True
    )
