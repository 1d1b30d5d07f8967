"""The fleet table: ``GET /v1/assets`` reads the ``assets`` table, one row per asset with its latest diagnosis's
summary: :func:`keep_assets` makes every session recompute, just before it commits, the rows of the assets
whose diagnoses it inserted, changed or deleted (:func:`refresh_assets`), in the same transaction. So the fleet
is never out of step with its diagnoses, and the route reads it with one indexed query, filtered, sorted and
counted in SQL (:mod:`app.persistence.repository`), instead of a query per asset.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from sqlalchemy import delete, event, func, select, text
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.sql.selectable import TextualSelect

from app.persistence.db import AssetRow, DiagnosisRow

#: The severity order of an asset's state, most severe first: the fleet's default sort puts an alarm on top.
#: ``no_verdict`` is a done diagnosis without a state (its record's quality is bad); it is served as null.
STATE_RANK: dict[str, int] = {"alarm": 5, "watch": 4, "normal": 3, "pending": 2, "failed": 1, "no_verdict": 0}
#: the sort key of an asset without a degree (pending, failed, no verdict): below any degree or change of one
NO_DEGREE = -1.0e9
#: PostgreSQL advisory lock class of an asset's fleet row ("plna"; the asset's hashtext as the second key)
ASSETS_LOCK_CLASS = 0x706C6E61
#: assets per statement of a refresh (each is one branch of a UNION ALL: SQLite allows 500)
REFRESH_CHUNK = 200
_NOTED = "planetscope.assets"


def state_name(status: str, state: str | None) -> str:
    """The fleet state of a diagnosis: its state when done (``no_verdict`` without one), else its status."""
    if status == "done":
        return state or "no_verdict"
    return status if status in STATE_RANK else "no_verdict"


def asset_values(asset_id: str, count: int, latest: Any) -> dict[str, Any]:
    """The ``assets`` row of an asset with ``count`` diagnoses whose latest is ``latest`` (id, measured_at,
    status, state, degree_percent, result): its state and degree, the interval of that degree (the change's,
    when a baseline judged it), and its most probable cause."""
    name = state_name(latest.status, latest.state)
    severity = ((latest.result or {}).get("severity") or {}) if latest.status == "done" else {}
    base = severity.get("baseline") or {}
    interval = (base.get("change") or {}).get("interval_percent") if base.get("covered") else None
    causes = [c for c in severity.get("causes") or [] if isinstance(c, dict) and c.get("cause")]
    top = max(causes, key=lambda c: float(c.get("probability") or 0.0)) if causes else None
    degree = latest.degree_percent
    return {
        "asset_id": asset_id,
        "diagnoses": count,
        "latest_diagnosis_id": latest.id,
        "latest_measured_at": latest.measured_at,
        "state": None if name == "no_verdict" else name,
        "state_rank": STATE_RANK[name],
        "degree_percent": degree,
        "degree_rank": NO_DEGREE if degree is None else float(degree),
        "interval_percent": interval if interval is not None else severity.get("interval_percent"),
        "cause": top["cause"] if top else None,
        "cause_probability": float(top["probability"]) if top and top.get("probability") is not None else None,
        "looseness_probability": _probability((severity.get("looseness") or {}).get("probability")),
    }


def _probability(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def newest_per_asset(columns: Sequence[Any], asset_ids: Sequence[str], n: int, dialect: str) -> TextualSelect:
    """One statement: the newest ``n`` diagnoses (``columns`` of them, columns of ``diagnoses``) of each asset,
    those a correction superseded left out (the asset's readings),
    each read from the (asset_id, measured_at, id) index by a ``LIMIT n`` of its own, however long the asset's
    history. PostgreSQL: a LATERAL join over the ids (one small plan). SQLite, which has no LATERAL: a UNION ALL
    of one branch per asset (on PostgreSQL its plan cost 20-60 ms for 100 assets, the LATERAL join 2-4 ms).

    Written as SQL text with bound values: building the union as SQLAlchemy subqueries cost 1.5 ms of Python per
    asset, more than the query itself."""
    names = ", ".join(c.name for c in columns)
    if dialect == "postgresql":
        sql = (
            f"SELECT {', '.join(f'd.{c.name}' for c in columns)} FROM unnest(CAST(:ids AS VARCHAR[])) AS a(asset_id) "
            f"CROSS JOIN LATERAL (SELECT {names} FROM diagnoses WHERE diagnoses.asset_id = a.asset_id "
            "AND diagnoses.superseded_by IS NULL ORDER BY measured_at DESC, id DESC LIMIT :n) AS d"
        )
        return text(sql).bindparams(ids=list(asset_ids), n=n).columns(*columns)
    branch = (
        f"SELECT * FROM (SELECT {names} FROM diagnoses WHERE asset_id = :a{{i}} AND superseded_by IS NULL "
        "ORDER BY measured_at DESC, id DESC LIMIT :n) AS b{i}"
    )
    sql = " UNION ALL ".join(branch.format(i=i) for i in range(len(asset_ids)))
    values = {f"a{i}": asset for i, asset in enumerate(asset_ids)}
    return text(sql).bindparams(n=n, **values).columns(*columns)


#: The columns of a diagnosis a trend point shows (the batch sparklines), and with its result those a fleet row
#: is made from
TREND_COLUMNS = (
    DiagnosisRow.asset_id,
    DiagnosisRow.id,
    DiagnosisRow.measured_at,
    DiagnosisRow.status,
    DiagnosisRow.state,
    DiagnosisRow.degree_percent,
)
_LATEST_COLUMNS = (*TREND_COLUMNS, DiagnosisRow.result)


def refresh_assets(session: Session, asset_ids: Iterable[str]) -> None:
    """Recompute the ``assets`` rows of ``asset_ids`` from their diagnoses, in the session's transaction: the
    count and the latest (by measured_at, then id) of those no correction superseded (the asset's readings); the
    row goes when the asset has no diagnosis left.

    PostgreSQL: each asset's row is taken under a transaction-level advisory lock first, in the order of the
    ids, and read after it: a concurrent transaction that changed the same asset's diagnoses has then
    committed (and its own refresh with it), so this one counts its rows too. :func:`keep_assets` runs this
    last in a transaction, after every other lock it takes, so the lock waits on nothing but other refreshes.
    SQLite has one writer at a time already."""
    assets = sorted(set(asset_ids))
    if not assets:
        return
    dialect = session.get_bind().dialect.name
    insert = sqlite_insert if dialect == "sqlite" else postgresql_insert
    for start in range(0, len(assets), REFRESH_CHUNK):
        chunk = assets[start : start + REFRESH_CHUNK]
        if dialect == "postgresql":
            session.execute(
                text("SELECT pg_advisory_xact_lock(:cls, hashtext(:asset))"),
                [{"cls": ASSETS_LOCK_CLASS, "asset": a} for a in chunk],
            )
        counts = dict(
            session.execute(
                select(DiagnosisRow.asset_id, func.count())
                .where(DiagnosisRow.asset_id.in_(chunk), DiagnosisRow.superseded_by.is_(None))
                .group_by(DiagnosisRow.asset_id)
            ).all()
        )
        present = [a for a in chunk if counts.get(a)]
        gone = [a for a in chunk if not counts.get(a)]
        if gone:
            session.execute(delete(AssetRow).where(AssetRow.asset_id.in_(gone)))
        if not present:
            continue
        latest = session.execute(newest_per_asset(_LATEST_COLUMNS, present, 1, dialect)).all()
        rows = [asset_values(row.asset_id, counts[row.asset_id], row) for row in latest]
        upsert = insert(AssetRow)
        session.execute(
            upsert.on_conflict_do_update(
                index_elements=["asset_id"],
                set_={c: upsert.excluded[c] for c in rows[0] if c != "asset_id"},
            ),
            rows,
        )


def rebuild_assets(sessions: Any) -> dict[str, int]:
    """Recompute the ``assets`` row of every asset from its diagnoses (``planetscope fleet refresh``): after a
    rolling upgrade, when nodes still on a code before the fleet table wrote diagnoses without refreshing it, or
    after diagnoses were written by hand. One transaction per :data:`REFRESH_CHUNK` assets; rows of assets that
    have no diagnosis left go. Every kept condition filter goes too (``condition_filters``): a node on a code
    before them, or a hand, may have changed evidence without dropping them, so each asset's next record fuses
    its history again. ``assets``: how many had diagnoses; ``removed``: rows that went."""
    from app.persistence.db import ConditionFilterRow

    with sessions() as session:
        session.execute(delete(ConditionFilterRow))
        session.commit()
    with sessions() as session:
        ids = set(session.scalars(select(DiagnosisRow.asset_id).distinct()))
        stale = set(session.scalars(select(AssetRow.asset_id))) - ids
    every = sorted(ids | stale)
    for start in range(0, len(every), REFRESH_CHUNK):
        with sessions() as session:
            refresh_assets(session, every[start : start + REFRESH_CHUNK])
            session.commit()
    return {"assets": len(ids), "removed": len(stale)}


def _noted(session: Session) -> set[str]:
    noted: set[str] = session.info.setdefault(_NOTED, set())
    return noted


def _note_assets(session: Session, _flush_context: Any) -> None:
    """After each flush: the assets whose diagnoses it inserted, changed or deleted (an asset id changed: both)."""
    from sqlalchemy import inspect

    from app.persistence import conditions, outbox

    conditions.note_changes(session)
    outbox.note_changes(session)
    noted = _noted(session)
    for obj in (*session.new, *session.dirty, *session.deleted):
        if isinstance(obj, DiagnosisRow):
            noted.add(obj.asset_id)
            noted.update(a for a in inspect(obj).attrs.asset_id.history.deleted if a)


def _refresh_noted(session: Session) -> None:
    """Before a commit: flush what is left, then refresh the rows of the assets the transaction changed.

    Not at the release of a savepoint (``begin_nested``, which fires this event too): the outermost commit does
    it, so that a savepoint rolled back cannot take with it the refresh of what the transaction wrote before
    it. Nor is anything forgotten at a rollback: an asset noted in vain is only recomputed as it is."""
    from app.persistence import conditions, outbox

    if session.in_nested_transaction():
        return
    session.flush()
    assets = session.info.pop(_NOTED, None) or set()
    # the evidence first (rows of its own diagnoses), then every lock-taking refresh last
    changed = conditions.write_noted(session)
    if assets or changed:
        refresh_assets(session, assets | changed)
    if changed:
        conditions.refresh_conditions(session, changed)
    # last: the notifications of what the transaction changed (app.persistence.outbox), committed with it
    outbox.write_noted(session)


def _forget_noted(session: Session, previous_transaction: Any) -> None:
    """At a rollback of the whole transaction: what it noted for the outbox is not notified. A savepoint's
    rollback forgets nothing: a notification noted on a row is decided at the commit on what the row is then
    (:func:`app.persistence.outbox.write_noted`), so one of a row the savepoint took back is dropped there."""
    from app.persistence import outbox

    if previous_transaction.parent is not None:  # a savepoint, or a flush's own transaction inside one
        return
    outbox.forget_noted(session)


def keep_assets(maker: sessionmaker[Session]) -> sessionmaker[Session]:
    """Make every session of ``maker`` keep the ``assets`` table in step with the diagnoses it writes through
    the ORM (each route, job and command writes diagnoses so). A bulk Core statement on ``diagnoses`` is not
    seen: call :func:`refresh_assets` for its assets in its transaction."""
    event.listen(maker, "after_flush", _note_assets)
    event.listen(maker, "before_commit", _refresh_noted)
    event.listen(maker, "after_soft_rollback", _forget_noted)
    return maker
