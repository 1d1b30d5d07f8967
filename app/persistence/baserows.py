"""The asset's baseline row: the lock its changes take and the retirement of the one replaced. Shared by the
routes' baseline changes (:mod:`app.persistence.repository`) and the learned baselines
(:mod:`app.persistence.learning`)."""

from __future__ import annotations

from sqlalchemy import delete, select, text
from sqlalchemy.orm import Session

from app.persistence.db import BaselineRow, RetiredBaselineRow, utcnow

#: PostgreSQL advisory lock class of an asset's baseline (the two-key form: its own key space, apart from the
#: migrations' one-key lock): "plnb" as a 32-bit integer, the asset's hashtext as the second key.
BASELINE_LOCK_CLASS = 0x706C6E62


def lock_baseline(session: Session, asset_id: str) -> BaselineRow | None:
    """Take the asset's baseline for this transaction and return it (None when it has none).

    PostgreSQL: a transaction-level advisory lock on the asset, so that concurrent replacements run one after
    the other; a row lock cannot serve, since there is no row to lock before the first baseline (two first PUTs
    both inserted, and one failed on ``uq_baselines_asset``). SQLite has one writer at a time already."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(
            text("SELECT pg_advisory_xact_lock(:cls, hashtext(:asset))"),
            {"cls": BASELINE_LOCK_CLASS, "asset": asset_id},
        )
    return session.scalars(select(BaselineRow).where(BaselineRow.asset_id == asset_id)).first()


def retire(session: Session, row: BaselineRow) -> None:
    """Move the asset's baseline ``row`` to the retired ones (kept for re-analyses of diagnoses judged against it)."""
    session.add(
        RetiredBaselineRow(
            id=row.id,
            asset_id=row.asset_id,
            created_at=row.created_at,
            created_by=row.created_by,
            gearbox_hash=row.gearbox_hash,
            selection=row.selection,
            classes=row.classes,
            diagnosis_ids=row.diagnosis_ids,
            retired_at=utcnow(),
        )
    )
    session.execute(delete(BaselineRow).where(BaselineRow.id == row.id))
