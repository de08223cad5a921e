"""The belief row, a distribution over (model, aspect) hypotheses, and its history of steps."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
)
from sqlalchemy.orm import Mapped, mapped_column

from db.tables.base import NAME_LEN, Base


class BeliefRow(Base):
    """A belief over (model, aspect) hypotheses; ``hypotheses`` is [[model_id, aspect], ...]."""

    __tablename__ = "beliefs"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_ids: Mapped[list[Any]] = mapped_column(JSON)
    hypotheses: Mapped[list[Any]] = mapped_column(JSON)
    probabilities: Mapped[list[Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime)


class BeliefStepRow(Base):
    """The belief after one of its steps: creation, a predict (action) or an update (observation).

    ``probabilities`` is in the order of the belief's ``hypotheses`` (which no step changes);
    steps are ordered by ``id``.
    """

    __tablename__ = "belief_steps"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    belief_id: Mapped[int] = mapped_column(ForeignKey("beliefs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    action: Mapped[str | None] = mapped_column(String(NAME_LEN), nullable=True)
    observation: Mapped[str | None] = mapped_column(String(2 * NAME_LEN), nullable=True)
    probabilities: Mapped[list[Any]] = mapped_column(JSON)
    entropy_bits: Mapped[float] = mapped_column(Float)
    model_entropy_bits: Mapped[float] = mapped_column(Float)
    at: Mapped[datetime] = mapped_column(DateTime)
