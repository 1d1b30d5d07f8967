"""Retired baselines: a baseline replaced or removed is kept, so that a re-analysis of a diagnosis judged against
it (`planetscope reanalyze`) is judged against the same baseline.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-24 01:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "retired_baselines",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("created_by", sa.String(length=64), nullable=False),
        sa.Column("gearbox_hash", sa.String(length=64), nullable=False),
        sa.Column("selection", sa.JSON(), nullable=False),
        sa.Column("classes", sa.JSON(), nullable=False),
        sa.Column("diagnosis_ids", sa.JSON(), nullable=False),
        sa.Column("retired_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_index("ix_retired_baselines_asset", "retired_baselines", ["asset_id"])


def downgrade() -> None:
    op.drop_index("ix_retired_baselines_asset", table_name="retired_baselines")
    op.drop_table("retired_baselines")
