"""Asset events: maintenance, a replaced bearing or sensor (`POST /v1/assets/{asset_id}/events`, `planetscope
events add`), one row per asset, type and time.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-24 18:10:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | Sequence[str] | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "asset_events",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("type", sa.String(length=32), nullable=False),
        sa.Column("at", sa.DateTime(), nullable=False),
        sa.Column("note", sa.String(length=500), nullable=True),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("created_by", sa.String(length=64), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("asset_id", "type", "at", name="uq_asset_events"),
    )
    op.create_index("ix_asset_events_asset_at", "asset_events", ["asset_id", "at"], unique=False)


def downgrade() -> None:
    op.drop_index("ix_asset_events_asset_at", table_name="asset_events")
    op.drop_table("asset_events")
