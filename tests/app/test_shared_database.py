"""Several nodes on one PostgreSQL: what each node may do to the job rows (issue 14, "What breaks today").

Every test here runs against the suite's real PostgreSQL server, each on a fresh database: completions and
failures fenced by the attempt that claimed the job, leases and heartbeats instead of requeueing every running
job at start-up, claims bounded by what a node's workers can run, one active build per bank key (a partial
unique index), migrations under an advisory lock, and worker processes that end with their parent.
"""

from __future__ import annotations

import datetime as dt
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError

from app.jobs.store import JobStore
from app.persistence.db import JobRow, SimulationRow, make_engine, migrate, utcnow
from app.persistence.jobrows import JobKind, JobStatus, new_id, new_template_job
from app.persistence.sessions import WriteSessions
from tests.support import PROJECT_ROOT
from tests.support.jobs import add_job

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service


@pytest.fixture
def shared(fresh_postgres_url):
    """(url, sessions, store) on a fresh, migrated PostgreSQL database."""
    migrate(fresh_postgres_url)
    engine = make_engine(fresh_postgres_url)
    sessions = WriteSessions(engine)
    yield fresh_postgres_url, sessions, JobStore(sessions)
    engine.dispose()


def row(sessions, job_id: str) -> JobRow:
    with sessions() as session:
        return session.get(JobRow, job_id)


def age_heartbeat(sessions, job_id: str, seconds: float) -> None:
    with sessions() as session:
        session.execute(
            update(JobRow).where(JobRow.id == job_id).values(heartbeat_at=utcnow() - dt.timedelta(seconds=seconds))
        )
        session.commit()


def test_a_stalled_attempt_loses_its_job_and_its_completion_is_refused(shared):
    """Node A claims a simulation and stalls (paused, partitioned): its lease runs out, node B claims the job
    (attempt 2); A's late completion, failure, progress and heartbeat change nothing."""
    _, sessions, store = shared
    sim_id = new_id("sim")
    with sessions() as session:
        session.add(SimulationRow(id=sim_id, status="pending", params={}, owner="key-1"))
        session.commit()
    job_id = add_job(sessions, JobKind.SIMULATION, params={"simulation_id": sim_id})
    (a,), _ = store.claim(4, node="node-a")
    assert (a.id, a.attempts) == (job_id, 1) and row(sessions, job_id).node_id == "node-a"
    assert store.reclaim_expired(lease_s=30) == 0  # a fresh heartbeat: A still holds it
    age_heartbeat(sessions, job_id, 31)
    assert store.reclaim_expired(lease_s=30) == 1
    (b,), _ = store.claim(4, node="node-b")
    assert b.attempts == 2 and row(sessions, job_id).node_id == "node-b"

    # A wakes up: everything it says about the job is refused
    assert store.heartbeat("node-a", [a]) == [job_id]
    assert store.fail(job_id, {"title": "internal error"}, attempts=a.attempts) == []
    store.simulation_done(a, sim_id, {"from": "a"})
    store.progress(a, 0.5)
    store.requeue(a)
    job = row(sessions, job_id)
    assert (job.status, job.attempts, job.node_id, job.progress) == (JobStatus.RUNNING, 2, "node-b", 0.0)
    with sessions() as session:
        assert session.get(SimulationRow, sim_id).status == "pending"

    # B's heartbeat holds, and its completion is the one recorded
    assert store.heartbeat("node-b", [b]) == []
    store.simulation_done(b, sim_id, {"from": "b"})
    with sessions() as session:
        assert session.get(SimulationRow, sim_id).summary == {"from": "b"}
        assert session.get(JobRow, job_id).status == JobStatus.DONE


def test_a_restarting_node_takes_back_only_its_own_jobs(shared):
    """Start-up and shutdown of one node requeue its own running jobs, never another live node's; a dead
    node's jobs are queued again by whoever sees its lease expire."""
    _, sessions, store = shared
    mine = add_job(sessions, JobKind.TEMPLATE, dedup_key="bank-1")
    theirs = add_job(sessions, JobKind.TEMPLATE, dedup_key="bank-2")
    store.claim(1, node="node-a")
    store.claim(1, node="node-b")
    assert {row(sessions, mine).node_id, row(sessions, theirs).node_id} == {"node-a", "node-b"}
    mine, theirs = (mine, theirs) if row(sessions, mine).node_id == "node-a" else (theirs, mine)

    assert store.requeue_running("node-a") == 1
    assert row(sessions, mine).status == JobStatus.QUEUED and row(sessions, mine).node_id is None
    assert row(sessions, theirs).status == JobStatus.RUNNING  # B's live job is left alone
    assert store.reclaim_expired(lease_s=30) == 0
    age_heartbeat(sessions, theirs, 60)  # B died
    assert store.reclaim_expired(lease_s=30) == 1
    assert row(sessions, theirs).status == JobStatus.QUEUED


def test_a_diagnosis_waiting_on_a_build_is_not_reclaimed(shared):
    """A diagnosis that waits on another job holds no worker and renews no lease: it is not queued again when
    its lease runs out, nor by its node's shutdown (the build's end wakes it)."""
    _, sessions, store = shared
    build = add_job(sessions, JobKind.TEMPLATE, dedup_key="bank-1")
    waiting = add_job(sessions, JobKind.DIAGNOSIS, params={"diagnosis_id": "dia_x"})
    claims, _ = store.claim(4, node="node-a")
    assert len(claims) == 2
    with sessions() as session:
        session.execute(update(JobRow).where(JobRow.id == waiting).values(depends_on=build))
        session.commit()
    age_heartbeat(sessions, waiting, 600)
    assert store.reclaim_expired(lease_s=30) == 0
    assert store.requeue_running("node-a") == 1  # the build only
    assert row(sessions, waiting).status == JobStatus.RUNNING and row(sessions, waiting).depends_on == build


def test_a_node_claims_only_what_its_workers_can_run(shared):
    """A claim takes at most the room per kind and at most ``background`` builds and simulations together;
    on a shared database the runner sizes those to its workers (not 8 x workers as before: two diagnoses per
    worker, the one it runs and the next); on SQLite, one node, it keeps its old bounds."""
    url, sessions, store = shared
    for i in range(5):
        add_job(sessions, JobKind.TEMPLATE, dedup_key=f"bank-{i}")
        add_job(sessions, JobKind.SIMULATION)
        add_job(sessions, JobKind.DIAGNOSIS)
    room = {JobKind.DIAGNOSIS: 2, JobKind.TEMPLATE: 1, JobKind.SIMULATION: 1}
    claims, _ = store.claim(3, room, node="node-a", background=1)
    kinds = sorted(c.kind for c in claims)
    assert kinds == [JobKind.DIAGNOSIS, JobKind.DIAGNOSIS, JobKind.SIMULATION]
    with sessions() as session:
        running = session.scalars(select(JobRow).where(JobRow.status == JobStatus.RUNNING)).all()
    assert len(running) == 3

    from app.core.metrics import Metrics
    from app.core.settings import Settings
    from app.jobs.runner import JobRunner

    runner = JobRunner(Settings(workers=4, reserved_diagnosis_workers=1, database_url=url), sessions, Metrics())
    assert runner.max_inflight_by_kind[JobKind.DIAGNOSIS] == 8
    assert runner.background_slots == 3 and runner.max_inflight == 11
    alone = JobRunner(Settings(workers=4, reserved_diagnosis_workers=1), sessions, Metrics())
    assert alone.max_inflight_by_kind[JobKind.DIAGNOSIS] == 24 and alone.max_inflight == 32


def test_one_active_template_job_per_bank_key(shared):
    """The partial unique index refuses a second queued or running build of one bank; new_template_job then
    returns the build another node inserted first; a finished build does not block a new one."""
    _, sessions, _ = shared
    with sessions() as session:
        first = new_template_job(session, "bank-k", {}, owner="key-1")
        session.commit()
    with sessions() as session:
        again = new_template_job(session, "bank-k", {}, owner="key-2")
        session.commit()
        assert again.id == first.id
    with pytest.raises(IntegrityError):
        add_job(sessions, JobKind.TEMPLATE, dedup_key="bank-k", status=JobStatus.RUNNING)
    with sessions() as session:
        session.execute(update(JobRow).where(JobRow.id == first.id).values(status=JobStatus.DONE))
        session.commit()
    with sessions() as session:
        later = new_template_job(session, "bank-k", {}, owner="key-1")
        session.commit()
        assert later.id != first.id


def test_concurrent_bank_requests_make_one_job(shared):
    """Eight requests for one bank at once, each on its own connection (as from several nodes): one job."""
    from app.persistence import repository as repo

    _, sessions, _ = shared
    barrier = threading.Barrier(8)
    ids: list[str] = []
    errors: list[BaseException] = []

    def request() -> None:
        try:
            barrier.wait()
            with sessions() as session:
                _, job = repo.request_templates(session, "key-1", "bank-race", {}, lambda _s: None)
                ids.append(job.id)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=request) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not errors, errors
    assert len(ids) == 8 and len(set(ids)) == 1
    with sessions() as session:
        assert len(session.scalars(select(JobRow).where(JobRow.dedup_key == "bank-race")).all()) == 1


def test_three_cold_starts_migrate_one_empty_database(fresh_postgres_url):
    """Three nodes starting at once on an empty database: the advisory lock lets one migrate, the others
    then find the schema at its head; none fails."""
    from alembic.script import ScriptDirectory
    from sqlalchemy import text

    from app.persistence.db import alembic_config

    barrier = threading.Barrier(3)
    errors: list[BaseException] = []

    def start() -> None:
        try:
            barrier.wait()
            migrate(fresh_postgres_url)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=start) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not errors, errors
    head = ScriptDirectory.from_config(alembic_config(fresh_postgres_url)).get_current_head()
    engine = make_engine(fresh_postgres_url)
    try:
        with engine.connect() as conn:
            assert conn.execute(text("select version_num from alembic_version")).scalars().all() == [head]
    finally:
        engine.dispose()


PARENT = textwrap.dedent(
    """
    import multiprocessing, sys, time

    def child(use_prctl):
        from app.jobs.tasks import exit_with_parent
        print(exit_with_parent(poll_s=0.2, use_prctl=use_prctl), flush=True)
        while True:
            time.sleep(0.1)

    if __name__ == "__main__":
        ctx = multiprocessing.get_context("spawn")
        proc = ctx.Process(target=child, args=(sys.argv[1] == "prctl",))
        proc.start()
        print(proc.pid, flush=True)
        proc.join()
    """
)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("how", ["prctl", "watchdog"])
def test_a_worker_ends_when_its_parent_is_killed(tmp_path, how):
    """A worker started like the pool's (spawn) dies within seconds of its parent's SIGKILL, by the kernel's
    death signal or, where that is unavailable, by the watchdog thread."""
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    parent = subprocess.Popen(
        [sys.executable, str(script), how], stdout=subprocess.PIPE, text=True, env=env, cwd=PROJECT_ROOT
    )
    try:
        child = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == how
        assert _alive(child)
        parent.kill()
        parent.wait(10)
        deadline = time.monotonic() + 10
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child), f"the worker {child} outlived its parent"
    finally:
        parent.kill()
        parent.wait()
        try:
            os.kill(child, signal.SIGKILL)
        except (ProcessLookupError, UnboundLocalError):
            pass


@pytest.mark.slow  # a real server and its worker pool (about 10 s)
def test_serve_killed_leaves_no_worker_behind(tmp_path):
    """``planetscope serve`` killed by SIGKILL alone (as the OOM killer does, its workers untouched): its
    worker processes end within seconds instead of living on as orphans."""
    import httpx

    from tests.support.crash import server_env
    from tests.support.process import Server

    server = Server(server_env(tmp_path / "data", workers=2), tmp_path / "serve.log")
    try:
        with httpx.Client() as client:
            server.wait_ready(client)
        workers = server.worker_pids()
        assert len(workers) >= 2, workers
        os.kill(server.proc.pid, signal.SIGKILL)
        server.proc.wait(10)
        deadline = time.monotonic() + 10
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in workers if _alive(pid)], "worker processes outlived serve"
    finally:
        server.close()


def test_the_rate_is_one_bucket_for_every_node(shared):
    """Two nodes' shared buckets on one database: a key's burst of 3 is 3 requests in all, not 3 per node;
    the refusal says how long to wait, and a refused request takes nothing."""
    from app.access.auth import SharedTokenBucket

    url, _, _ = shared
    engines = [make_engine(url), make_engine(url)]
    try:
        a, b = (SharedTokenBucket(e, rate_per_s=1 / 60.0, burst=3) for e in engines)
        waits = [bucket.take("key-1") for bucket in (a, b, a, b, a)]
        assert waits[:3] == [0.0, 0.0, 0.0]
        assert 59.0 < waits[3] <= 60.0 and 59.0 < waits[4] <= 60.0  # the refusals took no token
        assert b.take("key-2") == 0.0  # another key has its own bucket
    finally:
        for engine in engines:
            engine.dispose()


@pytest.mark.slow  # two services with their worker pools (about 15 s)
def test_two_api_nodes_share_a_key_rate(tmp_path, fresh_postgres_url):
    """Two API nodes (PLANETSCOPE_QUEUE=procrastinate) on one database: requests alternating between them
    get the key's burst once in all, then 429 from both."""
    from tests.support.service import start_service

    common = {
        "database_url": fresh_postgres_url,
        "queue": "procrastinate",
        "rate_burst": 3,
        "rate_limit_per_minute": 1,
        "workers": 1,
    }
    with (
        start_service(tmp_path / "a", **common) as a,
        start_service(tmp_path / "b", **common) as b,
    ):
        codes = [client.get("/v1/assets").status_code for client in (a, b, a, b, a)]
        assert codes == [200, 200, 200, 429, 429]
        refused = b.get("/v1/assets")
        assert refused.status_code == 429 and int(refused.headers["Retry-After"]) >= 1


def test_worker_needs_the_procrastinate_queue_and_postgresql(tmp_path):
    """`planetscope worker` refuses to start without PLANETSCOPE_QUEUE=procrastinate, or on SQLite."""
    base = {"PLANETSCOPE_DATA_DIR": str(tmp_path), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(PROJECT_ROOT)}
    for extra, says in (({}, "PLANETSCOPE_QUEUE"), ({"PLANETSCOPE_QUEUE": "procrastinate"}, "PostgreSQL")):
        done = subprocess.run(
            [sys.executable, "-m", "app.cli", "worker"], env={**base, **extra}, capture_output=True, text=True
        )
        assert done.returncode == 2 and says in done.stderr, done.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "app.cli", "worker"],
        env={**base, "PLANETSCOPE_QUEUE": "kafka"},
        capture_output=True,
        text=True,
    )
    assert bad.returncode != 0 and "PLANETSCOPE_QUEUE" in bad.stderr, bad.stderr


def test_the_dispatcher_claims_again_as_soon_as_a_job_ends(shared, tmp_path):
    """With claims sized to the workers (a shared database: 4 diagnoses for 2 workers), a slot freed by a
    finished job is claimed again at once, not at the dispatcher's next 1 s round: 12 short jobs end well
    within a second."""
    import asyncio

    from app.core.metrics import Metrics
    from app.core.settings import Settings
    from app.jobs.runner import JobRunner

    url, sessions, _ = shared
    ids = [add_job(sessions, JobKind.DIAGNOSIS, params={"diagnosis_id": f"dg_{i}"}) for i in range(12)]

    async def scenario() -> float:
        runner = JobRunner(Settings(data_dir=tmp_path, workers=2, database_url=url), sessions, Metrics())
        assert runner.max_inflight_by_kind[JobKind.DIAGNOSIS] == 4
        runner.pool.start = lambda: None  # no worker processes: the jobs below do no numerical work

        async def quick(claim) -> None:
            await asyncio.sleep(0.01)
            runner._notify(await asyncio.to_thread(runner.store.fail, claim.id, {"title": "stub"}, claim.attempts))

        runner._run_diagnosis = quick
        started = time.monotonic()
        await runner.start()
        try:
            while time.monotonic() - started < 20:
                with sessions() as session:
                    left = session.scalar(
                        select(func.count()).select_from(JobRow).where(JobRow.status != JobStatus.FAILED)
                    )
                if left == 0:
                    return time.monotonic() - started
                await asyncio.sleep(0.02)
            return float("inf")
        finally:
            runner._stopping = True
            for task in (runner._dispatcher, runner._heartbeat):
                if task is not None:
                    task.cancel()

    elapsed = asyncio.run(scenario())
    assert elapsed < 1.5, f"12 jobs on 2 workers took {elapsed:.1f} s"
    assert len(ids) == 12


@pytest.mark.parametrize("how", ["claim", "claim_id"])
def test_a_job_interrupted_too_often_fails_instead_of_running_again(shared, how):
    """A job that was running each time its node died MAX_INTERRUPTIONS times is failed with the reason, by the
    batch claim and by the claim of one delivery alike, and is not handed out."""
    from app.persistence.jobrows import MAX_INTERRUPTIONS

    _, sessions, store = shared
    job_id = add_job(sessions, JobKind.SIMULATION, params={"simulation_id": "none"})
    with sessions() as session:
        session.execute(update(JobRow).where(JobRow.id == job_id).values(attempts=MAX_INTERRUPTIONS))
        session.commit()
    if how == "claim":
        claimed, failed = store.claim(4, node="node-a")
        assert claimed == []
    else:
        claim, failed = store.claim_id(job_id, "node-a")
        assert claim is None
    assert failed == [job_id]
    ended = row(sessions, job_id)
    assert ended.status == JobStatus.FAILED and ended.error["title"] == "interrupted too often"
    # one attempt fewer is still claimed
    again = add_job(sessions, JobKind.SIMULATION, params={"simulation_id": "none"})
    with sessions() as session:
        session.execute(update(JobRow).where(JobRow.id == again).values(attempts=MAX_INTERRUPTIONS - 1))
        session.commit()
    if how == "claim":
        claimed, failed = store.claim(4, node="node-a")
        assert [c.id for c in claimed] == [again] and failed == []
    else:
        claim, failed = store.claim_id(again, "node-a")
        assert claim is not None and claim.attempts == MAX_INTERRUPTIONS and failed == []
