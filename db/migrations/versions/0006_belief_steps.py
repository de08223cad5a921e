"""belief_steps: a belief's history, the distribution after each create, predict and update

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16 05:00:00

A new table only (no rebuild of a parent table); beliefs made before it have no history.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "belief_steps",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("belief_id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("action", sa.String(length=128), nullable=True),
        sa.Column("observation", sa.String(length=256), nullable=True),
        sa.Column("probabilities", sa.JSON(), nullable=False),
        sa.Column("entropy_bits", sa.Float(), nullable=False),
        sa.Column("model_entropy_bits", sa.Float(), nullable=False),
        sa.Column("at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(
            ["belief_id"],
            ["beliefs.id"],
            name=op.f("fk_belief_steps_belief_id_beliefs"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_belief_steps")),
    )
    op.create_index(op.f("ix_belief_steps_belief_id"), "belief_steps", ["belief_id"], unique=False)


def downgrade() -> None:
    op.drop_table("belief_steps")
