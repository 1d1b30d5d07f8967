"""What any job dispatch must keep, proved on today's (docs/notes/job-dispatch.md, "Gaps seen while reading").

Two properties the suite did not prove: a job that kills its worker process is tried :data:`MAX_ATTEMPTS` times
and then fails, with the pool working on; and a diagnosis whose key is at its job quota waits on the key's own
job and is queued again, not failed, when that job ends, then attaches to a build of its own.
"""

from __future__ import annotations

import asyncio
import os
import time

import pytest
from sqlalchemy import select

from app.jobs.store import JobStore
from app.persistence.db import JobRow, make_engine, migrate
from app.persistence.jobrows import MAX_ATTEMPTS, JobKind, JobStatus
from app.persistence.sessions import WriteSessions
from tests.support.jobs import add_job, job_row


def _sessions(url: str):
    migrate(url)
    engine = make_engine(url)
    return engine, WriteSessions(engine)


@pytest.mark.service
def test_a_job_that_kills_its_worker_process_fails_after_its_attempts(tmp_path):
    """The runner's rule for a crash, through a real worker pool on SQLite: a job whose work ends its worker
    process (os._exit in the worker) is queued again while it has attempts left, fails "worker process died"
    at the third, and the pool (pebble starts another process) runs the next job."""
    from app.core.metrics import Metrics
    from app.core.settings import Settings
    from app.jobs.runner import JobRunner

    url = f"sqlite:///{tmp_path}/jobs.db"
    engine, sessions = _sessions(url)
    crash = add_job(sessions, JobKind.DIAGNOSIS, params={"diagnosis_id": "dg_crash"})

    async def scenario() -> tuple[JobRow, int]:
        runner = JobRunner(Settings(data_dir=tmp_path, workers=1, database_url=url), sessions, Metrics())

        async def end_the_worker(claim) -> None:
            await runner.pool.submit(claim.kind, os._exit, 7)

        runner._run_diagnosis = end_the_worker
        await runner.start()
        try:
            deadline = time.monotonic() + 120
            while job_row(sessions, crash).status != JobStatus.FAILED and time.monotonic() < deadline:
                await asyncio.sleep(0.1)
            return job_row(sessions, crash), await runner.pool.submit(JobKind.DIAGNOSIS, abs, -3)
        finally:
            await runner.stop()

    try:
        job, after = asyncio.run(scenario())
    finally:
        engine.dispose()
    assert job.status == JobStatus.FAILED, (job.status, job.attempts, job.error)
    assert job.attempts == MAX_ATTEMPTS == 3
    assert job.error["title"] == "worker process died" and str(MAX_ATTEMPTS) in job.error["detail"]
    assert after == 3  # the pool replaced its dead worker and works on


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_a_diagnosis_at_its_keys_quota_is_released_when_the_keys_job_ends(backend, request, tmp_path):
    """Key 1 has one build under way (another bank) and a quota of one. Its diagnosis that needs a new bank
    waits on that build instead of starting one; when the build fails, the diagnosis is queued again, not
    failed with it; claimed again (attempt 2) it starts its own build, charged to key 1, and waits on that."""
    url = request.getfixturevalue("fresh_postgres_url") if backend == "postgresql" else f"sqlite:///{tmp_path}/q.db"
    engine, sessions = _sessions(url)
    store = JobStore(sessions)
    try:
        build = add_job(sessions, JobKind.TEMPLATE, status=JobStatus.RUNNING, dedup_key="bank-a", attempts=1)
        diagnosis = add_job(sessions, JobKind.DIAGNOSIS, params={"diagnosis_id": "dg_q"})
        (claim,), _ = store.claim(1, room={JobKind.DIAGNOSIS: 1})
        assert store.wait_for_templates(claim, "bank-b", {"speed_rpm": 12.0}, quota=1) == "waiting"
        waiting = job_row(sessions, diagnosis)
        assert waiting.status == JobStatus.RUNNING and waiting.depends_on == build and waiting.params["quota_wait"]
        with sessions() as session:  # no build of bank-b was started: the key was at its quota
            assert session.scalars(select(JobRow).where(JobRow.dedup_key == "bank-b")).first() is None

        store.fail(build, {"title": "boom"})
        released = job_row(sessions, diagnosis)
        assert released.status == JobStatus.QUEUED and released.depends_on is None and released.error is None

        (again,), _ = store.claim(1, room={JobKind.DIAGNOSIS: 1})
        assert again.id == diagnosis and again.attempts == 2
        assert store.wait_for_templates(again, "bank-b", {"speed_rpm": 12.0}, quota=1) == "waiting"
        with sessions() as session:
            own = session.scalars(select(JobRow).where(JobRow.dedup_key == "bank-b")).one()
        assert own.owner == "key-1" and own.status == JobStatus.QUEUED
        attached = job_row(sessions, diagnosis)
        assert attached.depends_on == own.id and not attached.params["quota_wait"]
    finally:
        engine.dispose()
