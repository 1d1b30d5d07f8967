"""The fleet table keeps each asset's P(looseness) (its latest done diagnosis's ``severity.looseness.probability``),
for the per-asset Prometheus gauges; filled here from the stored diagnoses.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-24 18:30:00

"""

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | Sequence[str] | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

CHUNK = 500


def upgrade() -> None:
    with op.batch_alter_table("assets", schema=None) as batch_op:
        batch_op.add_column(sa.Column("looseness_probability", sa.Float(), nullable=True))
    bind = op.get_bind()
    assets = sa.table(
        "assets",
        sa.column("asset_id", sa.String),
        sa.column("latest_diagnosis_id", sa.String),
        sa.column("looseness_probability", sa.Float),
    )
    diagnoses = sa.table(
        "diagnoses", sa.column("id", sa.String), sa.column("status", sa.String), sa.column("result", sa.JSON)
    )
    latest = [tuple(r) for r in bind.execute(sa.select(assets.c.asset_id, assets.c.latest_diagnosis_id)).all()]
    for start in range(0, len(latest), CHUNK):
        chunk = dict((d, a) for a, d in latest[start : start + CHUNK])
        rows = bind.execute(
            sa.select(diagnoses.c.id, diagnoses.c.status, diagnoses.c.result).where(diagnoses.c.id.in_(list(chunk)))
        ).all()
        for diagnosis_id, status, result in rows:
            if isinstance(result, str):
                result = json.loads(result)
            value = (
                (((result or {}).get("severity") or {}).get("looseness") or {}).get("probability")
                if status == "done"
                else None
            )
            if isinstance(value, int | float) and not isinstance(value, bool):
                bind.execute(
                    assets.update().where(assets.c.asset_id == chunk[diagnosis_id]).values(looseness_probability=value)
                )


def downgrade() -> None:
    with op.batch_alter_table("assets", schema=None) as batch_op:
        batch_op.drop_column("looseness_probability")
