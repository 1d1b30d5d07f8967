"""The fleet table: one row per asset with its latest diagnosis's summary, so that `GET /v1/assets` filters, sorts,
pages and counts the fleet in one indexed query (issue #26 item 1). Filled here from the diagnoses already stored;
from then on every transaction that writes an asset's diagnoses refreshes its row (app/jobs/fleet.py).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-24 14:00:00

"""

from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# the summary rules of app/jobs/fleet.py as they stand at this revision (a migration does not follow later code)
STATE_RANK = {"alarm": 5, "watch": 4, "normal": 3, "pending": 2, "failed": 1, "no_verdict": 0}
NO_DEGREE = -1.0e9
CHUNK = 200


def _values(asset_id: str, count: int, latest: Any) -> dict[str, Any]:
    name = (latest.state or "no_verdict") if latest.status == "done" else latest.status
    name = name if name in STATE_RANK else "no_verdict"
    result = latest.result
    if isinstance(result, str):  # a JSON column read through a plain select on some drivers
        import json

        result = json.loads(result)
    severity = ((result or {}).get("severity") or {}) if latest.status == "done" else {}
    base = severity.get("baseline") or {}
    interval = (base.get("change") or {}).get("interval_percent") if base.get("covered") else None
    causes = [c for c in severity.get("causes") or [] if isinstance(c, dict) and c.get("cause")]
    top = max(causes, key=lambda c: float(c.get("probability") or 0.0)) if causes else None
    return {
        "asset_id": asset_id,
        "diagnoses": count,
        "latest_diagnosis_id": latest.id,
        "latest_measured_at": latest.measured_at,
        "state": None if name == "no_verdict" else name,
        "state_rank": STATE_RANK[name],
        "degree_percent": latest.degree_percent,
        "degree_rank": NO_DEGREE if latest.degree_percent is None else float(latest.degree_percent),
        "interval_percent": interval if interval is not None else severity.get("interval_percent"),
        "cause": top["cause"] if top else None,
        "cause_probability": float(top["probability"]) if top and top.get("probability") is not None else None,
    }


def _backfill(assets: sa.Table) -> None:
    bind = op.get_bind()
    diagnoses = sa.table(
        "diagnoses",
        sa.column("id", sa.String),
        sa.column("asset_id", sa.String),
        sa.column("measured_at", sa.DateTime),
        sa.column("status", sa.String),
        sa.column("state", sa.String),
        sa.column("degree_percent", sa.Float),
        sa.column("result", sa.JSON),
    )
    counts = bind.execute(
        sa.select(diagnoses.c.asset_id, sa.func.count()).group_by(diagnoses.c.asset_id).order_by(diagnoses.c.asset_id)
    ).all()
    for start in range(0, len(counts), CHUNK):
        chunk = dict(counts[start : start + CHUNK])
        branches = [
            sa.select(*diagnoses.c)
            .where(diagnoses.c.asset_id == asset)
            .order_by(diagnoses.c.measured_at.desc(), diagnoses.c.id.desc())
            .limit(1)
            .subquery()
            for asset in chunk
        ]
        query = (
            sa.select(*branches[0].c)
            if len(branches) == 1
            else sa.select(*sa.union_all(*[sa.select(*b.c) for b in branches]).subquery().c)
        )
        rows = [_values(row.asset_id, chunk[row.asset_id], row) for row in bind.execute(query).all()]
        op.bulk_insert(assets, rows)


def upgrade() -> None:
    assets = op.create_table(
        "assets",
        sa.Column("asset_id", sa.String(length=64), nullable=False),
        sa.Column("diagnoses", sa.Integer(), nullable=False),
        sa.Column("latest_diagnosis_id", sa.String(length=40), nullable=False),
        sa.Column("latest_measured_at", sa.DateTime(), nullable=False),
        sa.Column("state", sa.String(length=16), nullable=True),
        sa.Column("state_rank", sa.Integer(), nullable=False),
        sa.Column("degree_percent", sa.Float(), nullable=True),
        sa.Column("degree_rank", sa.Float(), nullable=False),
        sa.Column("interval_percent", sa.JSON(), nullable=True),
        sa.Column("cause", sa.String(length=32), nullable=True),
        sa.Column("cause_probability", sa.Float(), nullable=True),
        sa.PrimaryKeyConstraint("asset_id"),
    )
    op.create_index("ix_assets_severity", "assets", ["state_rank", "degree_rank", "asset_id"])
    op.create_index("ix_assets_degree", "assets", ["degree_rank", "state_rank", "asset_id"])
    op.create_index("ix_assets_latest", "assets", ["latest_measured_at", "asset_id"])
    _backfill(assets)


def downgrade() -> None:
    op.drop_index("ix_assets_latest", table_name="assets")
    op.drop_index("ix_assets_degree", table_name="assets")
    op.drop_index("ix_assets_severity", table_name="assets")
    op.drop_table("assets")
