"""Job leases and one active build per bank: the node that runs a job, its heartbeat, and a partial unique
index on the active template jobs' bank key (several nodes on one PostgreSQL).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17 20:40:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

ACTIVE_TEMPLATE = "kind = 'template' AND status IN ('queued', 'running')"


def upgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("node_id", sa.String(length=64), nullable=True))
        batch_op.add_column(sa.Column("heartbeat_at", sa.DateTime(), nullable=True))
    # a database from before the index may hold two active builds of one bank (the race it closes): the
    # younger ones are cancelled, and the diagnoses waiting on them wait on the oldest instead
    bind = op.get_bind()
    rows = bind.execute(
        sa.text(f"SELECT id, dedup_key FROM jobs WHERE {ACTIVE_TEMPLATE} ORDER BY created_at, id")
    ).all()
    first: dict[str, str] = {}
    for job_id, key in rows:
        if key not in first:
            first[key] = job_id
            continue
        bind.execute(
            sa.text("UPDATE jobs SET status = 'cancelled', finished_at = CURRENT_TIMESTAMP WHERE id = :id"),
            {"id": job_id},
        )
        bind.execute(
            sa.text("UPDATE jobs SET depends_on = :keep WHERE depends_on = :id"), {"keep": first[key], "id": job_id}
        )
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.create_index(
            "uq_jobs_active_template",
            ["dedup_key"],
            unique=True,
            sqlite_where=sa.text(ACTIVE_TEMPLATE),
            postgresql_where=sa.text(ACTIVE_TEMPLATE),
        )


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index("uq_jobs_active_template")
        batch_op.drop_column("heartbeat_at")
        batch_op.drop_column("node_id")
