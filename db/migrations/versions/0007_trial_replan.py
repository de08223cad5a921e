"""trials.replan: whether a trial replans after a slide its filter believes landed off plan

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16 17:00:00

Every existing row replanned (the worker had no other behaviour), so the server default is true.
A plain added column: SQLite takes it without rebuilding ``trials`` (whose children cascade).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column(
        "trials", sa.Column("replan", sa.Boolean(), server_default=sa.true(), nullable=False)
    )


def downgrade() -> None:
    op.drop_column("trials", "replan")
