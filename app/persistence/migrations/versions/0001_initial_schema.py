"""Initial schema: records, diagnoses, jobs, simulations and the template-set index.

Revision ID: 0001
Revises:
Create Date: 2026-12-12 11:33:49.752798

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

# revision identifiers, used by Alembic.
revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""

    op.create_table(
        "jobs",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("progress", sa.Float(), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("result_url", sa.String(length=255), nullable=True),
        sa.Column("error", sa.JSON(), nullable=True),
        sa.Column("dedup_key", sa.String(length=64), nullable=True),
        sa.Column("depends_on", sa.String(length=40), nullable=True),
        sa.Column("owner", sa.String(length=64), nullable=False),
        sa.Column("asset_id", sa.String(length=64), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("started_at", sa.DateTime(), nullable=True),
        sa.Column("finished_at", sa.DateTime(), nullable=True),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_jobs_dedup_key"), ["dedup_key"], unique=False)
        batch_op.create_index(batch_op.f("ix_jobs_depends_on"), ["depends_on"], unique=False)
        batch_op.create_index(batch_op.f("ix_jobs_status"), ["status"], unique=False)

    op.create_table(
        "records",
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("size_bytes", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("sha256"),
    )
    op.create_table(
        "simulations",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("summary", sa.JSON(), nullable=True),
        sa.Column("error", sa.JSON(), nullable=True),
        sa.Column("job_id", sa.String(length=40), nullable=True),
        sa.Column("owner", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )
    op.create_table(
        "template_sets",
        sa.Column("id", sa.String(length=64), nullable=False),
        sa.Column("gearbox_hash", sa.String(length=64), nullable=False),
        sa.Column("gearbox_name", sa.String(length=64), nullable=True),
        sa.Column("speed_rpm", sa.Float(), nullable=False),
        sa.Column("power_kw", sa.Float(), nullable=False),
        sa.Column("fs_hz", sa.Float(), nullable=False),
        sa.Column("duration_s", sa.Float(), nullable=False),
        sa.Column("degrees", sa.JSON(), nullable=False),
        sa.Column("degrees_key", sa.Text(), nullable=False),
        sa.Column("model_version", sa.String(length=16), nullable=False),
        sa.Column("analysis_version", sa.String(length=16), nullable=False),
        sa.Column("build_seconds", sa.Float(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("template_sets", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_template_sets_gearbox_hash"), ["gearbox_hash"], unique=False)

    op.create_table(
        "diagnoses",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("measured_at", sa.DateTime(), nullable=False),
        sa.Column("received_at", sa.DateTime(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("state", sa.String(length=16), nullable=True),
        sa.Column("degree_percent", sa.Float(), nullable=True),
        sa.Column("record_sha256", sa.String(length=64), nullable=False),
        sa.Column("record_info", sa.JSON(), nullable=False),
        sa.Column("request_metadata", sa.JSON(), nullable=False),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("error", sa.JSON(), nullable=True),
        sa.Column("dedup_key", sa.String(length=64), nullable=False),
        sa.Column("idempotency_owner", sa.String(length=64), nullable=False),
        sa.Column("idempotency_key", sa.String(length=255), nullable=True),
        sa.Column("job_id", sa.String(length=40), nullable=True),
        sa.Column("template_set_id", sa.String(length=64), nullable=True),
        sa.Column("owner", sa.String(length=64), nullable=False),
        sa.ForeignKeyConstraint(
            ["record_sha256"],
            ["records.sha256"],
        ),
        sa.PrimaryKeyConstraint("id"),
        sa.UniqueConstraint("dedup_key"),
        sa.UniqueConstraint("idempotency_owner", "idempotency_key", name="uq_diagnoses_idempotency"),
    )
    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_diagnoses_asset_id"), ["asset_id"], unique=False)
        batch_op.create_index("ix_diagnoses_asset_measured", ["asset_id", "measured_at", "id"], unique=False)
        batch_op.create_index("ix_diagnoses_measured", ["measured_at", "id"], unique=False)
        batch_op.create_index(batch_op.f("ix_diagnoses_state"), ["state"], unique=False)
        batch_op.create_index(batch_op.f("ix_diagnoses_status"), ["status"], unique=False)


def downgrade() -> None:
    """Downgrade schema."""

    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_diagnoses_status"))
        batch_op.drop_index(batch_op.f("ix_diagnoses_state"))
        batch_op.drop_index("ix_diagnoses_measured")
        batch_op.drop_index("ix_diagnoses_asset_measured")
        batch_op.drop_index(batch_op.f("ix_diagnoses_asset_id"))

    op.drop_table("diagnoses")
    with op.batch_alter_table("template_sets", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_template_sets_gearbox_hash"))

    op.drop_table("template_sets")
    op.drop_table("simulations")
    op.drop_table("records")
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_jobs_status"))
        batch_op.drop_index(batch_op.f("ix_jobs_depends_on"))
        batch_op.drop_index(batch_op.f("ix_jobs_dedup_key"))

    op.drop_table("jobs")
