"""A large fleet written straight into the database: thousands of assets in seconds, not thousands of diagnoses.

``seed_fleet(sessions, assets)`` inserts, for each :class:`Asset`, ``history`` done diagnoses (a day apart, the
newest carrying the asset's state, degree and most probable cause) with bulk INSERTs, then refreshes the fleet
table in the same transaction with the service's own :func:`app.persistence.assets.refresh_assets`, as a commit
through the ORM does. Every diagnosis names one stored record row (no file: the fleet routes never read it).

``fleet_server(root, assets)`` serves such a fleet from a real ``planetscope serve`` (its own process, SQLite in
``root/data`` or a PostgreSQL URL) with one read key on every asset.

Used by tests/app/test_fleet_view.py, the console's browser test and ``benchmarks/fleet_console.py``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: the time of every asset's newest diagnosis (older ones a day apart before it)
LATEST = dt.datetime(2026, 12, 1, 10, 0, tzinfo=dt.UTC)
SHA = hashlib.sha256(b"planetscope seeded fleet").hexdigest()


@dataclass(frozen=True)
class Asset:
    asset_id: str
    state: str | None = "normal"  # a done diagnosis's state (None: no verdict); or status "pending"/"failed"
    degree_percent: float | None = 2.0
    cause: str | None = "healthy"
    probability: float = 0.9
    history: int = 1  # diagnoses of the asset
    latest: dt.datetime = LATEST


def _result(asset: Asset, degree: float | None) -> dict[str, Any]:
    causes = []
    if asset.cause is not None:
        causes = [
            {"cause": asset.cause, "probability": asset.probability, "parameter": {}},
            {
                "cause": "unexplained" if asset.cause != "unexplained" else "healthy",
                "probability": 1 - asset.probability,
            },
        ]
    lo = max(0.0, (degree or 0.0) - 5.0)
    return {
        "severity": {
            "state": asset.state,
            "degree_percent": degree,
            "interval_percent": [lo, (degree or 0.0) + 5.0],
            "causes": causes,
            "baseline": None,
            "looseness": {"probability": asset.probability if asset.cause == "looseness" else 1 - asset.probability},
        },
        "features": {"rms": 1.0},
        "operating_point": {"speed_rpm": 12.0},
    }


def diagnosis_rows(asset: Asset, owner: str = "seed") -> list[dict[str, Any]]:
    """The asset's diagnoses as rows of ``diagnoses``, oldest first; the newest carries its state and degree."""
    rows = []
    for back in range(asset.history - 1, -1, -1):
        newest = back == 0
        at = asset.latest - dt.timedelta(days=back)
        status = asset.state if newest and asset.state in ("pending", "failed") else "done"
        state = (asset.state if newest else "normal") if status == "done" else None
        degree = (asset.degree_percent if newest else 1.0) if status == "done" else None
        done = status == "done"
        key = hashlib.sha256(f"{asset.asset_id}\n{at.isoformat()}".encode()).hexdigest()
        rows.append(
            {
                "id": f"dg_{key[:24]}",
                "asset_id": asset.asset_id,
                "measured_at": at,
                "received_at": at,
                "status": status,
                "state": state,
                "degree_percent": degree,
                "record_sha256": SHA,
                "record_info": {"format": "npy", "samples": 153600},
                "request_metadata": {"asset_id": asset.asset_id, "fs_hz": 5120.0, "speed_rpm": 12.0},
                "result": _result(asset if newest else Asset(asset.asset_id), degree) if done else None,
                "error": {"title": "internal error", "detail": "seeded"} if status == "failed" else None,
                "dedup_key": key,
                "idempotency_owner": owner,
                "idempotency_key": None,
                "job_id": None,
                "template_set_id": None,
                "owner": owner,
                "history": None,
            }
        )
    return rows


def seed_fleet(sessions: Any, assets: Sequence[Asset], chunk: int = 2000) -> None:
    """Insert the assets' diagnoses in one transaction of ``sessions`` (a writer) and refresh their fleet rows."""
    from app.persistence.assets import refresh_assets
    from app.persistence.db import DiagnosisRow, RecordRow, utcnow

    rows = [row for asset in assets for row in diagnosis_rows(asset)]
    with sessions() as session:
        if session.get(RecordRow, SHA) is None:
            session.add(RecordRow(sha256=SHA, size_bytes=1, created_at=utcnow()))
            session.flush()
        for start in range(0, len(rows), chunk):
            session.execute(DiagnosisRow.__table__.insert(), rows[start : start + chunk])
        refresh_assets(session, [a.asset_id for a in assets])
        session.commit()


def big_fleet(count: int, alarm_at: int | None = None, prefix: str = "WTG-") -> list[Asset]:
    """``count`` healthy assets ``WTG-00000``… with a spread of small degrees; the one at ``alarm_at`` (if any) in
    alarm at 62 %, loose."""
    width = max(5, len(str(count - 1)))
    fleet = []
    for i in range(count):
        name = f"{prefix}{i:0{width}d}"
        if i == alarm_at:
            fleet.append(Asset(name, "alarm", 62.0, "looseness", 0.97, history=3))
        else:
            fleet.append(Asset(name, "normal", float(i % 17), "healthy", 0.8 + (i % 7) / 50))
    return fleet


@contextlib.contextmanager
def fleet_server(
    root: Path,
    assets: Sequence[Asset],
    *,
    database_url: str | None = None,
    rate_per_minute: float | None = None,
    rate_burst: float | None = None,
) -> Iterator[dict[str, Any]]:
    """A ``planetscope serve`` on a database seeded with ``assets`` before it starts, keyed (one key, ``fleet``:
    read on every asset), 1 worker: ``{"base", "key", "server", "seed_s"}``. The rate settings, when given, are
    the key's (PLANETSCOPE_RATE_LIMIT_PER_MINUTE, PLANETSCOPE_RATE_BURST)."""
    import time

    import httpx

    from app.access.keys import KeyStore
    from app.persistence.db import make_engine, migrate
    from app.persistence.sessions import WriteSessions
    from tests.support.crash import server_env
    from tests.support.process import Server

    data = Path(root) / "data"
    data.mkdir(parents=True, exist_ok=True)
    url = database_url or f"sqlite:///{data / 'planetscope.db'}"
    migrate(url)
    engine = make_engine(url)
    started = time.perf_counter()
    try:
        seed_fleet(WriteSessions(engine), assets)
    finally:
        engine.dispose()
    seed_s = time.perf_counter() - started
    key = KeyStore(Path(root) / "keys.json").create("fleet", ["read"], ["*"])
    env = server_env(data, workers=1, log_level="WARNING")
    env["PLANETSCOPE_API_KEYS_FILE"] = str(Path(root) / "keys.json")
    if database_url:
        env["PLANETSCOPE_DATABASE_URL"] = database_url
    if rate_per_minute is not None:
        env["PLANETSCOPE_RATE_LIMIT_PER_MINUTE"] = str(rate_per_minute)
    if rate_burst is not None:
        env["PLANETSCOPE_RATE_BURST"] = str(rate_burst)
    server = Server(env, Path(root) / "serve.log")
    try:
        with httpx.Client(timeout=30) as client:
            server.wait_ready(client)
        yield {"base": server.base_url, "key": key, "server": server, "seed_s": seed_s}
    finally:
        server.close()
