"""``PLANETSCOPE_QUEUE=procrastinate``: the job rows delivered to ``planetscope worker`` processes through
procrastinate, a PostgreSQL task queue (SKIP LOCKED fetching, LISTEN/NOTIFY wake-ups, worker heartbeats).

The job rows (:mod:`app.jobs.store`) stay the truth the API serves, with their attempts, leases and fenced
completions. A procrastinate job is only the *delivery* of one queued row to some worker: task
``planetscope.run_job(job_id)`` on the queue of the row's kind (``diagnosis``, ``simulation``, ``template``)
with the row's id as its queueing lock, so a row has at most one delivery waiting. Whoever makes a row queued
(an API node creating a job, a worker whose diagnosis needs a bank, a build that ends and requeues the
diagnoses waiting on it, a lease that ran out) need not defer it: every node's dispatcher *publishes* the queued
rows that have no live delivery, at once when woken and every second otherwise. A worker that receives a
delivery claims its row (queued → running, its attempt), and a row that is no longer queued makes the delivery
a no-op, so a duplicate delivery costs a query, never a second run.

The known pitfalls of procrastinate's own bookkeeping are covered here rather than trusted:

- a worker killed mid-job leaves its delivery ``doing`` for ever (procrastinate issues 307, 1408): the row's
  lease runs out and any node queues it again, and only a *waiting* delivery keeps a queued row from being
  published, so the row gets a new one; the stalled delivery is marked failed once its worker has not beaten
  for PLANETSCOPE_LEASE_S (the workers beat every third of it);
- a pruned worker's deliveries lose their worker (issue 1518): they count as stalled too (``worker_id`` NULL,
  the schema's ``ON DELETE SET NULL``), and are marked failed the same way;
- a worker pruned while alive (paused or partitioned for PLANETSCOPE_LEASE_S) is never told: its next fetch
  fails on its missing row and stops it. :mod:`app.jobs.registration` registers it again under its own id.

Completion is told to the API nodes by ``NOTIFY planetscope_jobs, '<job ids>'`` after the outcome commits;
each API node LISTENs on one connection and still re-reads the rows it waits on every
``PLANETSCOPE_JOB_POLL_S`` (the fallback when a notification is lost with a dropped connection).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

log = logging.getLogger("planetscope.jobs")

#: the queue of each job kind; diagnoses run first (higher procrastinate priority), then simulations, then builds,
#: then re-analyses (on the builds' queue: the workers' background slots)
QUEUE_OF = {"diagnosis": "diagnosis", "simulation": "simulation", "template": "template", "reanalysis": "template"}
PRIORITY_OF = {"diagnosis": 20, "simulation": 10, "template": 0, "reanalysis": -10}
TASK_NAME = "planetscope.run_job"
CHANNEL = "planetscope_jobs"


def conninfo(sqlalchemy_url: str) -> str:
    """The libpq URI of a SQLAlchemy PostgreSQL URL (``postgresql+psycopg://`` → ``postgresql://``)."""
    from sqlalchemy.engine import make_url

    url = make_url(sqlalchemy_url)
    if url.get_backend_name() != "postgresql":
        raise ValueError("PLANETSCOPE_QUEUE=procrastinate needs PostgreSQL (PLANETSCOPE_DATABASE_URL)")
    return url.set(drivername="postgresql").render_as_string(hide_password=False)


def ensure_schema(sqlalchemy_url: str) -> bool:
    """Create procrastinate's tables once, under the migrations' advisory lock (nodes starting at once on an
    empty database: one creates them, the others find them); whether it did."""
    import psycopg
    from procrastinate.schema import SchemaManager

    from app.persistence.db import MIGRATION_LOCK

    with psycopg.connect(conninfo(sqlalchemy_url)) as conn:
        with conn.transaction():
            conn.execute(f"SELECT pg_advisory_xact_lock({MIGRATION_LOCK})")
            exists = conn.execute("SELECT to_regclass('procrastinate_jobs')").fetchone()
            if exists is not None and exists[0] is not None:
                return False
            conn.execute(SchemaManager.get_schema())
    return True


#: the runner whose pool runs the deliveries of this worker process (set by ``planetscope worker``)
_RUNNER: Any = None


def make_app(sqlalchemy_url: str) -> Any:
    """The procrastinate app on the service's database, with the one task."""
    from procrastinate import App, PsycopgConnector

    from app.jobs.registration import JobManager

    app = App(connector=PsycopgConnector(conninfo=conninfo(sqlalchemy_url), min_size=1, max_size=4))
    # before the task is made (it keeps the manager it is made with): a worker pruned while alive registers again
    app.job_manager = JobManager(connector=app.connector)

    @app.task(name=TASK_NAME, queue="diagnosis")
    async def run_job(job_id: str) -> None:
        if _RUNNER is None:
            raise RuntimeError("no job runner in this process (run `planetscope worker`)")
        await _RUNNER.run_one(job_id)

    return app


class Queue:
    """One node's side of the procrastinate queue: publishing queued rows, stalled deliveries, completion
    notifications, and (API nodes) listening for them."""

    def __init__(self, sqlalchemy_url: str, lease_s: float = 30.0):
        self.url = sqlalchemy_url
        #: a worker that has not beaten for this long is dead [s]
        self.stalled_s = lease_s
        self.app = make_app(sqlalchemy_url)
        self._opened = False
        self._listener: asyncio.Task[Any] | None = None

    async def open(self) -> None:
        await asyncio.to_thread(ensure_schema, self.url)
        await self.app.open_async()
        self._opened = True

    async def close(self) -> None:
        if self._listener is not None:
            self._listener.cancel()
            await asyncio.gather(self._listener, return_exceptions=True)
        if self._opened:
            await self.app.close_async()
            self._opened = False

    # ------------------------------------------------------------ deliveries
    async def publish(self, limit: int = 500) -> int:
        """Defer a delivery for each queued row that has none waiting; how many were deferred.

        A delivery being run does not count: its row is queued again only when that run ended without an
        outcome (a lost lease, a worker process that died), and then it needs a new one. A row fetched but not
        yet claimed may get a second delivery: its run finds the row running and returns."""
        from procrastinate.exceptions import AlreadyEnqueued

        rows = await self.app.connector.execute_query_all_async(
            """
            SELECT j.id, j.kind FROM jobs j
             WHERE j.status = 'queued'
               AND NOT EXISTS (
                   SELECT 1 FROM procrastinate_jobs p WHERE p.queueing_lock = j.id AND p.status = 'todo')
             ORDER BY j.created_at
             LIMIT %(limit)s
            """,
            limit=limit,
        )
        task = self.app.tasks[TASK_NAME]
        deferred = 0
        for row in rows:
            kind = row["kind"]
            try:
                await task.configure(
                    queue=QUEUE_OF.get(kind, "template"),
                    priority=PRIORITY_OF.get(kind, 0),
                    queueing_lock=row["id"],
                ).defer_async(job_id=row["id"])
                deferred += 1
            except AlreadyEnqueued:
                pass
        return deferred

    async def fail_stalled(self) -> int:
        """Mark failed the deliveries left ``doing`` by workers that stopped beating (killed) or were pruned
        (their worker gone); their rows are queued again by the lease. How many."""
        from procrastinate.jobs import Status

        manager = self.app.job_manager
        await manager.prune_stalled_workers(self.stalled_s)
        stalled = list(await manager.get_stalled_jobs(seconds_since_heartbeat=self.stalled_s))
        for job in stalled:
            try:
                await manager.finish_job_by_id_async(job.id, Status.FAILED, delete_job=False)
            except Exception:  # noqa: BLE001 - another node finished it first
                log.debug("stalled delivery already finished", extra={"delivery": job.id})
        return len(stalled)

    # ------------------------------------------------------------ completion
    async def notify(self, job_ids: list[str]) -> None:
        if job_ids:
            await self.app.connector.execute_query_async(
                "SELECT pg_notify(%(channel)s, %(ids)s)", channel=CHANNEL, ids=",".join(job_ids)
            )

    def listen(self, on_ended: Callable[[list[str]], None]) -> None:
        """LISTEN for ended jobs on a connection of its own (reconnecting), calling ``on_ended(ids)``."""
        self._listener = asyncio.create_task(self._listen(on_ended), name="job-listener")

    async def _listen(self, on_ended: Callable[[list[str]], None]) -> None:
        import psycopg

        while True:
            try:
                async with await psycopg.AsyncConnection.connect(conninfo(self.url), autocommit=True) as conn:
                    await conn.execute(f"LISTEN {CHANNEL}")
                    async for note in conn.notifies():
                        on_ended([i for i in note.payload.split(",") if i])
            except asyncio.CancelledError:
                raise
            except Exception:  # noqa: BLE001 - the poll covers the gap; listen again
                log.warning("job notifications interrupted; listening again", exc_info=True)
                await asyncio.sleep(1.0)
