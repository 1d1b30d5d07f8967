"""An index of the queued and running re-analyses by asset: the transaction that ends an asset's re-analysis
counts the others of that asset (app/persistence/conditions.py), and without it the count read every active job
of the fleet, under the asset's lock.

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-25 09:30:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0014"
down_revision: str | Sequence[str] | None = "0013"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

ACTIVE_REANALYSIS = "kind = 'reanalysis' AND status IN ('queued', 'running')"


def upgrade() -> None:
    op.create_index(
        "ix_jobs_active_reanalysis",
        "jobs",
        ["asset_id"],
        unique=False,
        sqlite_where=sa.text(ACTIVE_REANALYSIS),
        postgresql_where=sa.text(ACTIVE_REANALYSIS),
    )


def downgrade() -> None:
    op.drop_index("ix_jobs_active_reanalysis", table_name="jobs")
