"""Persistence of the service on both databases (SQLite in the data dir, PostgreSQL by URL).

Migrations from an empty database (up, down, up, and a no-op repeat), the ORM
schema against the migrated one, a restart on the same data that keeps the
diagnosis and its raw record, idempotent posts (repeats, a reused
Idempotency-Key, concurrent repeats), and a job left ``running`` by a crash
that is run again after the restart. For SQLite: WAL mode and a clean
``PRAGMA integrity_check`` afterwards.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import sqlite3
import threading
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, inspect, select, text, update

from app.persistence.db import Base, DiagnosisRow, JobRow, RecordRow, alembic_config, migrate
from tests.support.service import poll_job, post_record, wait_ready

TABLES = {
    "records",
    "diagnoses",
    "assets",
    "jobs",
    "simulations",
    "template_sets",
    "baselines",
    "retired_baselines",
    "rate_buckets",
    "asset_events",
    "condition_evidence",
    "condition_filters",
    "webhooks",
    "notifications",
    "webhook_deliveries",
}


# ------------------------------------------------------------------ fixtures and helpers
@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    """A URL of an empty database: a SQLite file under tmp_path, or a fresh PostgreSQL database."""
    if request.param == "sqlite":
        path = tmp_path / "db" / "planetscope.db"
        path.parent.mkdir(parents=True, exist_ok=True)
        url = f"sqlite:///{path}"
        yield url
        if path.exists():
            check_sqlite_file(path)
    else:
        yield request.getfixturevalue("fresh_postgres_url")


@pytest.fixture
def engine_of():
    """``engine_of(url)``: a plain engine for looking at the database behind the service's back."""
    engines = []

    def factory(url: str):
        engine = create_engine(url)
        engines.append(engine)
        return engine

    yield factory
    for engine in engines:
        engine.dispose()


def check_sqlite_file(path: Path) -> None:
    """The SQLite file is in WAL mode and passes PRAGMA integrity_check."""
    conn = sqlite3.connect(str(path))
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0].lower() == "wal"
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    finally:
        conn.close()


def head_revision(url: str) -> str:
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config(url)).get_current_head()


def schema_snapshot(engine) -> dict:
    """Tables, columns (name, type, nullable), indexes and unique constraints, for comparing two states."""
    insp = inspect(engine)
    snap = {}
    for table in sorted(insp.get_table_names()):
        snap[table] = {
            "columns": [(c["name"], str(c["type"]), c["nullable"]) for c in insp.get_columns(table)],
            "indexes": sorted(
                (i["name"], tuple(i["column_names"]), bool(i["unique"])) for i in insp.get_indexes(table)
            ),
            "unique": sorted(tuple(u["column_names"]) for u in insp.get_unique_constraints(table)),
            "pk": tuple(insp.get_pk_constraint(table)["constrained_columns"]),
        }
    return snap


def versions(engine) -> list[str]:
    with engine.connect() as conn:
        return [r[0] for r in conn.execute(text("select version_num from alembic_version"))]


def count(engine, model) -> int:
    with engine.connect() as conn:
        return conn.execute(select(func.count()).select_from(model)).scalar_one()


# ------------------------------------------------------------------ migrations
def test_migrations_up_down_up_and_repeat(db_url, engine_of):
    from alembic import command

    engine = engine_of(db_url)
    assert set(inspect(engine).get_table_names()) == set()

    migrate(db_url)
    tables = set(inspect(engine).get_table_names())
    assert tables == TABLES | {"alembic_version"}
    assert versions(engine) == [head_revision(db_url)]
    first = schema_snapshot(engine)

    command.downgrade(alembic_config(db_url), "base")
    # alembic keeps its (now empty) version table; every table of the service is gone
    assert set(inspect(engine).get_table_names()) - {"alembic_version"} == set()
    assert versions(engine) == []

    migrate(db_url)
    assert set(inspect(engine).get_table_names()) == TABLES | {"alembic_version"}
    assert versions(engine) == [head_revision(db_url)]
    assert schema_snapshot(engine) == first

    migrate(db_url)  # a second upgrade to head changes nothing
    assert versions(engine) == [head_revision(db_url)]
    assert schema_snapshot(engine) == first


def test_orm_schema_matches_migrations(db_url, engine_of):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    migrate(db_url)
    engine = engine_of(db_url)
    with engine.connect() as conn:
        context = MigrationContext.configure(conn, opts={"compare_type": True, "compare_server_default": True})
        diffs = compare_metadata(context, Base.metadata)
    assert diffs == [], f"the ORM (app/persistence/db.py) and app/persistence/migrations differ: {diffs}"


# ------------------------------------------------------------------ restart keeps the data
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_diagnosis_and_record_survive_a_restart(db_url, make_service, record_bytes, tmp_path):
    data_dir = tmp_path / "data"
    with make_service(database_url=db_url) as client:
        assert wait_ready(client)["status"] == "ready"
        answer = post_record(client, record_bytes["npy_loose"])
        assert answer.status_code == 201, answer.text
        first = answer.json()
        assert first["status"] == "done"
        stored = client.get(f"/v1/diagnoses/{first['id']}")
        assert stored.status_code == 200
        before = stored.json()
    assert before["id"] == first["id"]

    with make_service(database_url=db_url, data_dir=data_dir) as client:
        after = client.get(f"/v1/diagnoses/{first['id']}")
        assert after.status_code == 200, after.text
        assert after.json() == before

    sha = before["record"]["sha256"]
    path = data_dir / "records" / sha[:2] / sha
    assert path.is_file()
    assert hashlib.sha256(path.read_bytes()).hexdigest() == sha
    assert path.read_bytes() == record_bytes["npy_loose"]


# ------------------------------------------------------------------ idempotency
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_idempotent_posts(db_url, make_service, record_bytes, engine_of):
    engine = engine_of(db_url)
    with make_service(database_url=db_url) as client:
        assert wait_ready(client)["status"] == "ready"

        # the same post twice: 201, then 200 with the first diagnosis
        first = post_record(client, record_bytes["npy_loose"], headers={"Idempotency-Key": "key-A"})
        assert first.status_code == 201, first.text
        again = post_record(client, record_bytes["npy_loose"], headers={"Idempotency-Key": "key-A"})
        assert again.status_code == 200, again.text
        assert again.json()["id"] == first.json()["id"]
        plain = post_record(client, record_bytes["npy_loose"])  # same asset, measured_at, content, no key
        assert plain.status_code == 200, plain.text
        assert plain.json()["id"] == first.json()["id"]

        # the same Idempotency-Key with another record: 409, nothing stored
        counts = (count(engine, DiagnosisRow), count(engine, JobRow), count(engine, RecordRow))
        assert counts == (1, 1, 1)
        conflict = post_record(client, record_bytes["npy_0"], headers={"Idempotency-Key": "key-A"})
        assert conflict.status_code == 409, conflict.text
        assert conflict.headers["content-type"].startswith("application/problem+json")
        problem = conflict.json()
        assert problem["status"] == 409 and problem["title"] and problem["detail"] and problem["type"]
        other_time = post_record(
            client, record_bytes["npy_loose"], headers={"Idempotency-Key": "key-A"}, measured_at="2026-12-01T11:00:00Z"
        )
        assert other_time.status_code == 409, other_time.text
        assert (count(engine, DiagnosisRow), count(engine, JobRow), count(engine, RecordRow)) == counts

        assert client.get(f"/v1/diagnoses/{first.json()['id']}").json() == first.json()


def _post_concurrently(client, n: int, data: bytes, **kwargs) -> list:
    answers: list = [None] * n
    barrier = threading.Barrier(n)

    def post(i: int) -> None:
        barrier.wait()
        answers[i] = post_record(client, data, **kwargs)

    threads = [threading.Thread(target=post, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return answers


def _check_one_diagnosis(answers: list, engine, sha: str, measured_at: str) -> None:
    statuses = sorted(a.status_code for a in answers)
    assert all(s in (200, 201) for s in statuses), [(a.status_code, a.text[:300]) for a in answers]
    assert statuses.count(201) == 1, statuses
    ids = {a.json()["id"] for a in answers}
    assert len(ids) == 1, ids
    at = dt.datetime.fromisoformat(measured_at.replace("Z", "+00:00"))
    with engine.connect() as conn:
        rows = (
            conn.execute(
                select(DiagnosisRow.id).where(
                    DiagnosisRow.record_sha256 == sha, DiagnosisRow.asset_id == "WTG-01", DiagnosisRow.measured_at == at
                )
            )
            .scalars()
            .all()
        )
    assert rows == list(ids)


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_concurrent_identical_posts(db_url, make_service, record_bytes, engine_of):
    """Four threads post the same record at once: one diagnosis row, one id, answers 201 + 200s.

    Twice: a record whose content the service already holds (the race is on the diagnosis), then
    a record never seen (the race is also on the records row of its content).
    """
    engine = engine_of(db_url)
    with make_service(database_url=db_url) as client:
        assert wait_ready(client)["status"] == "ready"
        assert post_record(client, record_bytes["npy_loose"]).status_code == 201

        known = _post_concurrently(client, 4, record_bytes["npy_loose"], measured_at="2026-12-02T10:00:00Z")
        _check_one_diagnosis(
            known, engine, hashlib.sha256(record_bytes["npy_loose"]).hexdigest(), "2026-12-02T10:00:00Z"
        )
        assert count(engine, DiagnosisRow) == 2
        assert count(engine, RecordRow) == 1

        # three rounds, each with content never seen, so that the race is met more than once
        for n, (name, filename) in enumerate([("f32le_loose", "r.f32le"), ("npy_0", "r.npy"), ("wav_loose", "r.wav")]):
            at = f"2026-12-0{3 + n}T10:00:00Z"
            new = _post_concurrently(client, 4, record_bytes[name], filename=filename, measured_at=at)
            _check_one_diagnosis(new, engine, hashlib.sha256(record_bytes[name]).hexdigest(), at)
            assert count(engine, DiagnosisRow) == 3 + n
            assert count(engine, RecordRow) == 2 + n


# ------------------------------------------------------------------ a crash leaves a job running
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_running_job_is_requeued_after_a_crash(db_url, make_service, record_bytes, engine_of, tmp_path):
    data_dir = tmp_path / "data"
    with make_service(database_url=db_url, sync_budget_s=0) as client:
        answer = post_record(client, record_bytes["npy_loose"])
        assert answer.status_code == 202, answer.text
        accepted = answer.json()
        assert set(accepted) >= {"job_id", "diagnosis_id", "status_url"}

    # what a killed process leaves behind: the job claimed (running), its diagnosis pending
    engine = engine_of(db_url)
    from app.persistence.db import utcnow

    with engine.connect() as conn:
        attempts_before = conn.execute(select(JobRow.attempts).where(JobRow.id == accepted["job_id"])).scalar_one()
    with engine.begin() as conn:
        conn.execute(
            update(JobRow)
            .where(JobRow.id == accepted["job_id"])
            .values(status="running", started_at=utcnow(), finished_at=None, progress=0.0)
        )
        conn.execute(
            update(DiagnosisRow)
            .where(DiagnosisRow.id == accepted["diagnosis_id"])
            .values(status="pending", state=None, degree_percent=None, result=None)
        )

    with make_service(database_url=db_url, data_dir=data_dir) as client:
        job = poll_job(client, accepted["job_id"], timeout_s=120)
        assert job["status"] == "done", job
        diagnosis = client.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()
        assert diagnosis["status"] == "done", diagnosis
        assert 45.0 <= diagnosis["severity"]["degree_percent"] <= 75.0
    with engine.connect() as conn:
        attempts = conn.execute(select(JobRow.attempts).where(JobRow.id == accepted["job_id"])).scalar_one()
    assert attempts == attempts_before + 1  # claimed and run once more after the restart
    assert count(engine, DiagnosisRow) == 1


# ------------------------------------------------------------------ SQLite specifics
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_sqlite_default_database_is_wal_and_intact(make_service, record_bytes, tmp_path):
    """The service's default database (SQLite in the data dir) after a post and a restart."""
    data_dir = tmp_path / "data"
    with make_service() as client:
        assert wait_ready(client)["status"] == "ready"
        assert post_record(client, record_bytes["npy_loose"]).status_code == 201
        with sqlite3.connect(str(data_dir / "planetscope.db")) as conn:
            assert conn.execute("PRAGMA journal_mode").fetchone()[0].lower() == "wal"
    check_sqlite_file(data_dir / "planetscope.db")


def test_the_learning_scan_resolves_each_gearbox_once_and_keeps_the_first_records_one(monkeypatch):
    """The learned baseline's scan (app/persistence/learning.py) resolves each distinct gearbox of an asset's
    records once, and still takes the first resolvable record's gearbox and leaves out the others' records and
    those whose gearbox does not resolve."""
    import types

    import model.physics.parameters as parameters
    from app.persistence import learning
    from model.diagnosis.templates import gearbox_hash
    from model.physics.parameters import Gearbox

    nominal = {**Gearbox().to_dict(), "preset": "paper-2mw"}
    other = {"preset": "paper-2mw", "gears": {"planets": 4}}
    calls = []
    original = parameters.resolve_gearbox

    def counting(spec):
        calls.append(spec.get("preset"))
        return original(spec)

    monkeypatch.setattr(parameters, "resolve_gearbox", counting)  # the scan imports it at each call

    def row(i, spec):
        return types.SimpleNamespace(id=f"d{i}", result={}, request_metadata={"gearbox_resolved": spec})

    unknown = {"preset": "no-such-preset"}
    rows = [row(0, unknown), row(1, nominal), row(2, other), *(row(i, dict(nominal)) for i in range(3, 40))]
    _, chosen, planets, rated = learning._readings_rated(rows)
    assert chosen == gearbox_hash(original(nominal)) and planets == 3 and rated is not None
    assert len(calls) == 3  # the unknown preset, the nominal gearbox and the four-planet one: once each
