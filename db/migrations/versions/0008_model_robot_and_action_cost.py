"""models.robot: the robot a model was built for; actions.cost_s: an action's time cost

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-24 10:00:00

Every existing model was built for the torso (the only robot there was), which can slide and
funnel, so the server default is that robot's JSON and existing rows read it. ``cost_s`` is
nullable: null is the action kind's default cost (planner.model.DEFAULT_COST_S), what every
existing action had. Plain added columns: SQLite takes both without rebuilding a table (a rebuild
of ``models`` would cascade into its children), and a JSON text default serves PostgreSQL too.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# Written out rather than imported from db.tables: a migration keeps the value it was written
# with.
TORSO_ROBOT_JSON = '{"name": "torso", "actions": ["slide", "funnel"]}'


def upgrade() -> None:
    op.add_column(
        "models",
        sa.Column(
            "robot", sa.JSON(), server_default=sa.text(f"'{TORSO_ROBOT_JSON}'"), nullable=False
        ),
    )
    op.add_column("actions", sa.Column("cost_s", sa.Float(), nullable=True))


def downgrade() -> None:
    op.drop_column("actions", "cost_s")
    op.drop_column("models", "robot")
