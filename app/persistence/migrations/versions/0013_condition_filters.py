"""An asset's condition filter kept between its records (condition_filters), so that a new record costs one step
of the filter instead of the whole history. Derived: empty after the upgrade, each asset's filled at its next
condition recompute; and an index that covers the count of an asset's evidence rows that count (a kept filter's
check).

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-25 06:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0013"
down_revision: str | Sequence[str] | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "condition_filters",
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("key", sa.String(length=64), nullable=False),
        sa.Column("last_at", sa.Float(), nullable=False),
        sa.Column("rows", sa.Integer(), nullable=False),
        sa.Column("state", sa.LargeBinary(), nullable=False),
        sa.Column("updated_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("asset_id"),
    )
    op.create_index(
        "ix_condition_evidence_class",
        "condition_evidence",
        ["asset_id", "reference", "operating_class", "measured_at"],
        unique=False,
    )


def downgrade() -> None:
    op.drop_index("ix_condition_evidence_class", table_name="condition_evidence")
    op.drop_table("condition_filters")
