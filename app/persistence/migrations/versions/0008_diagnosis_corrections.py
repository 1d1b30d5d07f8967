"""Diagnosis corrections: a new diagnosis of a stored record with corrected metadata supersedes the old one
(`POST /v1/diagnoses/{diagnosis_id}/corrections`, `planetscope correct`), which stays readable.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-28 10:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.add_column(sa.Column("supersedes", sa.String(length=40), nullable=True))
        batch_op.add_column(sa.Column("superseded_by", sa.String(length=40), nullable=True))
        batch_op.add_column(sa.Column("corrected_fields", sa.JSON(), nullable=True))
        batch_op.create_index("uq_diagnoses_supersedes", ["supersedes"], unique=True)


def downgrade() -> None:
    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.drop_index("uq_diagnoses_supersedes")
        batch_op.drop_column("corrected_fields")
        batch_op.drop_column("superseded_by")
        batch_op.drop_column("supersedes")
