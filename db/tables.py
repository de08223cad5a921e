"""ORM rows (SQLAlchemy 2 typed mapping). Rows only: conversions live in service/convert.py.

Times are naive UTC datetimes (the server clock); ``models.revision`` grows with every change to
a model's aspects (and their observations), actions or edges so that callers can cache a compiled
planner model or a serialised response per (model id, revision).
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
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

NAME_LEN = 128


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)


class ModelRow(Base):
    __tablename__ = "models"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_LEN), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    revision: Mapped[int] = mapped_column(Integer, default=1)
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


class BeliefRow(Base):
    """A belief over (model, aspect) hypotheses; ``hypotheses`` is [[model_id, aspect], ...]."""

    __tablename__ = "beliefs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_ids: Mapped[list[Any]] = mapped_column(JSON)
    hypotheses: Mapped[list[Any]] = mapped_column(JSON)
    probabilities: Mapped[list[Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)


class TrialStatus:
    QUEUED = "queued"
    LEASED = "leased"
    DONE = "done"
    DEAD = "dead"
    ALL = (QUEUED, LEASED, DONE, DEAD)


class TrialRow(Base):
    __tablename__ = "trials"
    __table_args__ = (Index("ix_trials_status_id", "status", "id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_id: Mapped[int] = mapped_column(ForeignKey("models.id", ondelete="CASCADE"), index=True)
    start: Mapped[str] = mapped_column(String(NAME_LEN))
    goal: Mapped[str] = mapped_column(String(NAME_LEN))
    structure: Mapped[str] = mapped_column(String(32))
    servo_mode: Mapped[str] = mapped_column(String(32))
    noise: Mapped[dict[str, Any]] = mapped_column(JSON)
    seed: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(16), default=TrialStatus.QUEUED)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer, default=3)
    lease_token: Mapped[str | None] = mapped_column(String(64), nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    lease_s: Mapped[float] = mapped_column(Float, default=30.0)
    worker_id: Mapped[str | None] = mapped_column(String(NAME_LEN), nullable=True)
    dead_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    plan: Mapped[dict[str, Any]] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    result_sha256: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)

    images: Mapped[list[TrialImageRow]] = relationship(
        back_populates="trial", cascade="all, delete-orphan", passive_deletes=True
    )


class TrialImageRow(Base):
    __tablename__ = "trial_images"
    __table_args__ = (UniqueConstraint("trial_id", "name", name="uq_trial_images_trial_id_name"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(NAME_LEN))
    png: Mapped[bytes] = mapped_column(LargeBinary)

    trial: Mapped[TrialRow] = relationship(back_populates="images")
