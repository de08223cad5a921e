"""models.object and the trial's belief, kind and identification settings

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-19 05:00:00

``models.object`` holds the object spec's wire form (null for models built before it).
A trial links its one belief (``belief_id``, set null if the belief goes) and says what it does:
``kind`` (existing rows are "manipulate", what they did), the identify kinds' candidate models,
policy, ``max_actions``, ``stop_entropy_bits`` and ``horizon``, and the ``scene_object`` placed
in the scene. Every new column but ``kind`` is nullable, so existing rows read unchanged.

SQLite adds a named table-level foreign key only by rebuilding the table, and dropping the old
``trials`` with foreign keys on cascades into its children, so their rows are kept aside and
put back around the rebuild.
"""

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import sqlalchemy as sa
from alembic import op
from alembic.operations import BatchOperations

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

FK_NAME = "fk_trials_belief_id_beliefs"
INDEX_NAME = "ix_trials_belief_id"
# Tables with a foreign key to trials (ON DELETE CASCADE).
TRIAL_CHILDREN = ("trial_images", "experiment_cases")


def _trial_columns() -> list[sa.Column[object]]:
    return [
        sa.Column("kind", sa.String(length=32), server_default="manipulate", nullable=False),
        sa.Column("belief_id", sa.Integer(), nullable=True),
        sa.Column("candidate_model_ids", sa.JSON(), nullable=True),
        sa.Column("scene_object", sa.String(length=128), nullable=True),
        sa.Column("policy", sa.String(length=16), nullable=True),
        sa.Column("max_actions", sa.Integer(), nullable=True),
        sa.Column("stop_entropy_bits", sa.Float(), nullable=True),
        sa.Column("horizon", sa.Integer(), nullable=True),
    ]


@contextmanager
def _rebuilding_trials() -> Iterator[BatchOperations]:
    sqlite = op.get_bind().dialect.name == "sqlite"
    if sqlite:
        for child in TRIAL_CHILDREN:
            op.execute(f"CREATE TEMP TABLE keep_{child} AS SELECT * FROM {child}")
    with op.batch_alter_table("trials", schema=None) as batch_op:
        yield batch_op
    if sqlite:
        for child in TRIAL_CHILDREN:
            op.execute(f"INSERT INTO {child} SELECT * FROM keep_{child}")
            op.execute(f"DROP TABLE keep_{child}")


def upgrade() -> None:
    with op.batch_alter_table("models", schema=None) as batch_op:
        batch_op.add_column(sa.Column("object", sa.JSON(), nullable=True))
    with _rebuilding_trials() as batch_op:
        for column in _trial_columns():
            batch_op.add_column(column)
        batch_op.create_index(INDEX_NAME, ["belief_id"], unique=False)
        batch_op.create_foreign_key(FK_NAME, "beliefs", ["belief_id"], ["id"], ondelete="SET NULL")


def downgrade() -> None:
    with _rebuilding_trials() as batch_op:
        batch_op.drop_constraint(FK_NAME, type_="foreignkey")
        batch_op.drop_index(INDEX_NAME)
        for column in reversed(_trial_columns()):
            batch_op.drop_column(column.name)
    if op.get_bind().dialect.name == "sqlite":
        # Native DROP COLUMN: a rebuild of models would cascade into aspects and trials.
        op.execute("ALTER TABLE models DROP COLUMN object")
    else:
        op.drop_column("models", "object")
