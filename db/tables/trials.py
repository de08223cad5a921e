"""Trial rows (the lease queue) and the images and video a trial's result carries."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
    true,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from db.tables.base import NAME_LEN, Base
from planner.enums import TrialKind, TrialStatus
from planner.paper import DEFAULT_MAX_ITERATIONS

DEFAULT_KIND = TrialKind.MANIPULATE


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
    # The funnel iteration cap of every funnel of the trial.
    max_iterations: Mapped[int] = mapped_column(
        Integer, default=DEFAULT_MAX_ITERATIONS, server_default=str(DEFAULT_MAX_ITERATIONS)
    )
    seed: Mapped[int] = mapped_column(Integer)
    # Whether a slide the filter believes landed off plan is replanned (false: the plan runs as
    # planned, as a post-slide region-of-attraction cell does).
    replan: Mapped[bool] = mapped_column(Boolean, default=True, server_default=true())
    # "manipulate" | "identify" | "identify-then-manipulate" (planner.contract.trials.TrialKind).
    kind: Mapped[str] = mapped_column(String(32), default=DEFAULT_KIND, server_default=DEFAULT_KIND)
    # The trial's one belief, predicted and updated by every step the worker posts.
    belief_id: Mapped[int | None] = mapped_column(
        ForeignKey("beliefs.id", ondelete="SET NULL"), nullable=True, index=True
    )
    # The identify kinds' candidate model ids (model_id is the first); null for manipulate.
    candidate_model_ids: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    # A library object placed in the scene instead of the model's own (evaluation only).
    scene_object: Mapped[str | None] = mapped_column(String(NAME_LEN), nullable=True)
    # The identify kinds' action chooser and stopping rule; null for manipulate trials.
    policy: Mapped[str | None] = mapped_column(String(16), nullable=True)
    max_actions: Mapped[int | None] = mapped_column(Integer, nullable=True)
    stop_entropy_bits: Mapped[float | None] = mapped_column(Float, nullable=True)
    horizon: Mapped[int | None] = mapped_column(Integer, nullable=True)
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


class TrialVideoRow(Base):
    """A trial's head-camera video (at most one; deleted with its trial by the foreign key)."""

    __tablename__ = "trial_videos"

    trial_id: Mapped[int] = mapped_column(
        ForeignKey("trials.id", ondelete="CASCADE"), primary_key=True
    )
    media_type: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)
