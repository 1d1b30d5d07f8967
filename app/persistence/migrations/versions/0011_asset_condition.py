"""The asset's condition fused over its records: each done diagnosis's change likelihood (condition_evidence),
and the fused condition on the fleet table (assets.condition, assets.condition_state, its sort key
assets.condition_rank). Existing diagnoses
carry no likelihood (they were analysed before it existed): `planetscope reanalyze` gives them one.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-24 20:50:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | Sequence[str] | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "condition_evidence",
        sa.Column("diagnosis_id", sa.String(length=40), nullable=False),
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("measured_at", sa.DateTime(), nullable=False),
        sa.Column("baseline_id", sa.String(length=40), nullable=False),
        sa.Column("operating_class", sa.String(length=16), nullable=False),
        sa.Column("reference", sa.String(length=40), nullable=False),
        sa.Column("quality", sa.String(length=16), nullable=False),
        sa.Column("degree_step", sa.Float(), nullable=False),
        sa.Column("log_likelihood", sa.JSON(), nullable=False),
        sa.Column("unexplained_log", sa.Float(), nullable=False),
        sa.PrimaryKeyConstraint("diagnosis_id"),
    )
    op.create_index("ix_condition_evidence_asset", "condition_evidence", ["asset_id", "measured_at"], unique=False)
    with op.batch_alter_table("assets", schema=None) as batch_op:
        batch_op.add_column(sa.Column("condition", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("condition_state", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("condition_rank", sa.Integer(), nullable=False, server_default="0"))
    op.create_index(
        "ix_assets_condition", "assets", ["condition_rank", "state_rank", "degree_rank", "asset_id"], unique=False
    )


def downgrade() -> None:
    op.drop_index("ix_assets_condition", table_name="assets")
    with op.batch_alter_table("assets", schema=None) as batch_op:
        batch_op.drop_column("condition_rank")
        batch_op.drop_column("condition_state")
        batch_op.drop_column("condition")
    op.drop_index("ix_condition_evidence_asset", table_name="condition_evidence")
    op.drop_table("condition_evidence")
