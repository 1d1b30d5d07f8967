"""The multi-node proofs of issue 14: two ``serve`` (API) and three ``worker`` processes on loopback with
PLANETSCOPE_QUEUE=procrastinate, the suite's PostgreSQL server (a fresh database) and moto's S3 server, each
node with its own empty data directory (tests/support/cluster.py).

One cluster serves the whole module; the tests that kill, pause or restart a node start it again. They are
marked slow (real processes, about two minutes in all); CI runs them.
"""

from __future__ import annotations

import datetime as dt
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
from sqlalchemy import create_engine, text

from tests.support.cluster import Cluster
from tests.support.s3 import s3_server  # noqa: F401
from tests.support.service import FS_HZ, SPEED_RPM

pytestmark = pytest.mark.slow

WORKERS = ("w1", "w2", "w3")
#: a reference simulation that runs for a few seconds on one worker process (60 s of signal at 5120 Hz)
LONG_SIMULATION = {"speed_rpm": 12, "fs_hz": 5120, "duration_s": 60, "outputs": ["spectrum"]}
#: One that outlasts a few heartbeats (the longest record the service simulates, PLANETSCOPE_MAX_SIMULATION_S,
#: about 2.5 s of work on an idle core): on an idle machine the 60 s one can end before the worker's next
#: heartbeat, and its completion is then refused without the stop being logged.
LONGER_SIMULATION = {**LONG_SIMULATION, "duration_s": 120}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory, postgres_url, s3_server, bank_12rpm):  # noqa: F811
    """Five nodes started at once on an empty database (five cold starts racing to migrate it) and an empty
    bucket that holds only the session's bank, put there as another node would."""
    from app.persistence.blobs import S3BlobStore, template_cache
    from tests.support.postgres import drop_database, fresh_database

    url = fresh_database(postgres_url)
    bucket = s3_server.new_bucket()
    blob_url = f"s3://{bucket}/planetscope"
    template_cache(S3BlobStore(bucket, "planetscope", client=s3_server.client())).store(bank_12rpm)
    nodes = Cluster(tmp_path_factory.mktemp("cluster"), url, blob_url, s3_server.env)
    engine = create_engine(url)
    try:
        for name in ("api-a", "api-b"):
            nodes.start_server(name)
        for name in WORKERS:
            nodes.start_worker(name)
        nodes.wait_ready()
        nodes.engine = engine
        nodes.bucket = bucket
        nodes.s3 = s3_server
        yield nodes
    finally:
        nodes.close()
        engine.dispose()
        drop_database(url, via=postgres_url)


def rows(cluster: Cluster, sql: str, **params: Any) -> list[Any]:
    with cluster.engine.connect() as conn:
        return list(conn.execute(text(sql), params).all())


def job_row(cluster: Cluster, job_id: str) -> Any:
    (row,) = rows(
        cluster, "select status, attempts, node_id, finished_at, kind, progress from jobs where id = :id", id=job_id
    )
    return row


def post(cluster: Cluster, node: str, data: bytes, **meta: Any) -> Any:
    import json

    metadata = {
        "asset_id": "WTG-01",
        "measured_at": "2026-12-01T10:00:00Z",
        "fs_hz": FS_HZ,
        "speed_rpm": SPEED_RPM,
        "power_kw": 2000.0,
        **meta,
    }
    return cluster.client.post(
        f"{cluster.url(node)}/v1/diagnoses",
        files={"record": ("record.npy", data)},
        data={"metadata": json.dumps(metadata)},
    )


def test_cold_starts_migrated_once(cluster):
    """Five nodes started at once on an empty database: all came up, the schema is at its head once, and the
    queue's tables exist once."""
    from alembic.script import ScriptDirectory

    from app.persistence.db import alembic_config

    head = ScriptDirectory.from_config(alembic_config(cluster.database_url)).get_current_head()
    assert [r[0] for r in rows(cluster, "select version_num from alembic_version")] == [head]
    assert rows(cluster, "select to_regclass('procrastinate_jobs') is not null")[0][0]
    assert rows(cluster, "select count(*) from template_sets")[0][0] == 1  # indexed once, by both API nodes


def test_posted_to_a_diagnosed_on_a_worker_served_by_b(cluster, record_bytes):
    """A record posted to node A is diagnosed on a worker (A runs no jobs), and node B, whose data directory
    is empty, serves its spectrum and its record; the POST is answered within 2 s of its job ending."""
    answer = post(cluster, "api-a", record_bytes["npy_loose"], asset_id="WTG-AB")
    answered = dt.datetime.now(dt.UTC)
    assert answer.status_code == 201, answer.text
    diagnosis = answer.json()
    assert diagnosis["severity"]["state"] == "alarm"
    job = job_row(cluster, diagnosis["job_id"])
    assert job.status == "done" and job.node_id in WORKERS
    assert (answered - job.finished_at.replace(tzinfo=dt.UTC)).total_seconds() < 2.0
    envelope = cluster.client.get(f"{cluster.url('api-b')}/v1/diagnoses/{diagnosis['id']}/envelope")
    assert envelope.status_code == 200 and len(envelope.json()["frequency_hz"]) > 100
    record = cluster.client.get(f"{cluster.url('api-b')}/v1/diagnoses/{diagnosis['id']}/record")
    assert record.status_code == 200 and record.content == record_bytes["npy_loose"]
    for name in ("api-a", "api-b", *WORKERS):  # nothing of it on any node's disk
        assert not list((cluster.root / name / "data").rglob("records/*")), name


def test_300_jobs_each_run_exactly_once(cluster, record_bytes):
    """300 diagnoses posted through both API nodes by 8 clients: each is done, by one attempt, and the three
    workers all took part."""
    base = dt.datetime(2026, 6, 1, tzinfo=dt.UTC)

    def one(i: int) -> Any:
        at = (base + dt.timedelta(minutes=i)).isoformat().replace("+00:00", "Z")
        return post(cluster, ("api-a", "api-b")[i % 2], record_bytes["npy_loose"], asset_id="WTG-300", measured_at=at)

    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(one, range(300)))
    assert [a.status_code for a in answers if a.status_code not in (201, 202)] == []
    ids = [a.json()["job_id"] for a in answers]
    assert len(set(ids)) == 300
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        found = rows(
            cluster,
            "select status, attempts, node_id from jobs where id = any(:ids)",
            ids=ids,
        )
        if all(r.status == "done" for r in found):
            break
        time.sleep(0.5)
    assert len(found) == 300
    assert {r.status for r in found} == {"done"}
    assert {r.attempts for r in found} == {1}, "a job ran more than once"
    assert {r.node_id for r in found} == set(WORKERS)
    started = rows(
        cluster,
        "select count(*) from procrastinate_jobs where queueing_lock = any(:ids) and status <> 'succeeded'",
        ids=ids,
    )
    assert started[0][0] == 0  # every delivery succeeded (and was deleted), none is left waiting


def start_long_job(
    cluster: Cluster, node: str = "api-a", body: dict = LONG_SIMULATION
) -> tuple[str, threading.Thread, dict]:
    """POST a simulation of a few seconds (``body``) through ``node`` in a thread; (job id, thread, answer
    holder) once a worker runs it."""
    holder: dict = {}

    def go() -> None:
        holder["answer"] = cluster.client.post(f"{cluster.url(node)}/v1/simulations", json=body)
        holder["at"] = time.monotonic()

    before = {r[0] for r in rows(cluster, "select id from jobs where kind = 'simulation'")}
    thread = threading.Thread(target=go)
    thread.start()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        new = rows(
            cluster, "select id, status from jobs where kind = 'simulation' and not (id = any(:old))", old=list(before)
        )
        if new and new[0].status == "running":
            return new[0].id, thread, holder
        time.sleep(0.05)
    raise AssertionError(f"the simulation did not start:\n{cluster.logs()}")


def test_a_worker_killed_mid_job_its_job_finishes_on_another(cluster):
    """SIGKILL of the worker (and its pool) running a job: the lease runs out, another worker runs it as
    attempt 2; the killed worker's delivery, left 'doing', is marked failed and its worker row pruned
    (procrastinate's stalled and orphaned deliveries)."""
    job_id, thread, _ = start_long_job(cluster)
    victim = job_row(cluster, job_id).node_id
    cluster.workers[victim].signal_group(signal.SIGKILL)
    try:
        thread.join(90)
        job = cluster.wait_job("api-b", job_id)
        row = job_row(cluster, job_id)
        assert job["status"] == "done", (job, cluster.logs())
        assert row.attempts == 2 and row.node_id != victim and row.node_id in WORKERS
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            left = rows(
                cluster,
                "select count(*) from procrastinate_jobs where queueing_lock = :id and status = 'doing'",
                id=job_id,
            )[0][0]
            if left == 0:
                break
            time.sleep(0.5)
        assert left == 0, "the killed worker's delivery stayed 'doing'"
        failed = rows(
            cluster,
            "select worker_id from procrastinate_jobs where queueing_lock = :id and status = 'failed'",
            id=job_id,
        )
        assert len(failed) == 1 and failed[0].worker_id is None  # its worker was pruned: an orphan, handled
    finally:
        cluster.workers[victim].close()
        cluster.start_worker(victim)
        cluster.wait_ready()


def test_a_paused_worker_resumed_late_has_its_completion_refused(cluster):
    """SIGSTOP of the worker running a job until another worker has taken it (attempt 2), then SIGCONT: the
    resumed worker learns at its next heartbeat that it lost the job and stops; the outcome is attempt 2's."""
    job_id, thread, _ = start_long_job(cluster)
    paused = job_row(cluster, job_id).node_id
    cluster.workers[paused].signal_group(signal.SIGSTOP)
    try:
        deadline = time.monotonic() + 60
        while job_row(cluster, job_id).attempts < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        row = job_row(cluster, job_id)
        # what holds the job when no other worker took it within 60 s (ten leases): the row, the queue's own
        # deliveries of it and the transactions the paused node keeps open (every node's log comes with any
        # failure of this module: tests/conftest.py)
        assert row.attempts == 2, (
            row,
            rows(cluster, "select status, worker_id from procrastinate_jobs where queueing_lock = :id", id=job_id),
            rows(
                cluster,
                "select state, now() - xact_start, left(query, 200) from pg_stat_activity "
                "where datname = current_database() and xact_start is not null",
            ),
        )
    finally:
        cluster.workers[paused].signal_group(signal.SIGCONT)
    thread.join(90)
    job = cluster.wait_job("api-a", job_id)
    assert job["status"] == "done"
    time.sleep(3)  # the resumed worker's heartbeat runs
    row = job_row(cluster, job_id)
    assert row.attempts == 2 and row.node_id != paused
    log = cluster.workers[paused].log()
    assert "job no longer held by this node" in log, log


def test_restarting_an_api_node_steals_nothing(cluster):
    """An API node stopped and started again while a worker runs a job: the job keeps its attempt and
    finishes there."""
    job_id, thread, _ = start_long_job(cluster)
    runner = job_row(cluster, job_id).node_id
    assert cluster.servers["api-b"].terminate() == 0
    cluster.servers["api-b"].close()
    cluster.start_server("api-b")
    cluster.wait_ready()
    thread.join(90)
    row = job_row(cluster, job_id)
    assert cluster.wait_job("api-b", job_id)["status"] == "done"
    row = job_row(cluster, job_id)
    assert (row.attempts, row.node_id) == (1, runner)


def test_cancel_through_the_other_node(cluster):
    """A simulation posted to A, cancelled through B: it ends cancelled, the worker stops it within seconds,
    and A's waiting POST answers at once (409, cancelled)."""
    job_id, thread, holder = start_long_job(cluster, body=LONGER_SIMULATION)
    worker = job_row(cluster, job_id).node_id
    # the row is running from its claim; wait for the work itself (its first progress), so that the cancel
    # finds a task to stop rather than a claim whose task has not begun
    deadline = time.monotonic() + 30
    while not job_row(cluster, job_id).progress and time.monotonic() < deadline:
        time.sleep(0.05)
    assert job_row(cluster, job_id).progress, "the simulation reported no progress"
    cancelled = cluster.client.delete(f"{cluster.url('api-b')}/v1/jobs/{job_id}")
    at = time.monotonic()
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    thread.join(30)
    assert holder["answer"].status_code == 409, holder["answer"].text
    assert holder["at"] - at < 3.0
    # the worker stops the work, whichever sees the cancel first: its heartbeat (the lease on the row is gone:
    # "job no longer held by this node", the pool worker is terminated) or the work itself (its next progress
    # reads the row: "job cancelled while it ran"). The work did not reach its end (its outputs are written
    # there), no outcome is recorded after the cancel and the row is not run again (3 s: several heartbeats)
    time.sleep(3)
    row = job_row(cluster, job_id)
    assert row.status == "cancelled" and row.attempts == 1 and row.node_id == worker, row
    assert cluster.wait_job("api-a", job_id)["status"] == "cancelled"
    log = cluster.workers[worker].log()
    stopped = ("job no longer held by this node", "job cancelled while it ran")
    assert any(job_id in line and any(s in line for s in stopped) for line in log.splitlines()), log
    (params,) = rows(cluster, "select params from jobs where id = :id", id=job_id)[0]
    outputs = cluster.s3.client().list_objects_v2(
        Bucket=cluster.bucket, Prefix=f"planetscope/simulations/{params['simulation_id']}"
    )
    assert outputs["KeyCount"] == 0, [o["Key"] for o in outputs.get("Contents", [])]


def test_concurrent_bank_requests_to_both_nodes_build_one_bank(cluster):
    """The same bank asked of both API nodes at once, four times each: one build, one bank."""
    body = {"speed_rpm": 13.0, "power_kw": 1500, "fs_hz": 2048, "degrees_percent": [0, 40]}

    def ask(i: int) -> Any:
        return cluster.client.post(f"{cluster.url(('api-a', 'api-b')[i % 2])}/v1/templates", json=body)

    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(ask, range(8)))
    assert {a.status_code for a in answers} <= {200, 201, 202}, [a.text for a in answers]
    keys = {a.headers["Location"] for a in answers}
    assert len(keys) == 1
    key = keys.pop().rsplit("/", 1)[1]
    builds = rows(cluster, "select id, status from jobs where kind = 'template' and dedup_key = :k", k=key)
    assert len(builds) == 1
    assert cluster.wait_job("api-a", builds[0].id)["status"] == "done"
    assert rows(cluster, "select count(*) from template_sets where id = :k", k=key)[0][0] == 1
    objects = cluster.s3.client().list_objects_v2(Bucket=cluster.bucket, Prefix=f"planetscope/templates/{key}")
    assert objects["KeyCount"] == 1
