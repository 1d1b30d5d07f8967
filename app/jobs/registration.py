"""procrastinate's job manager with a worker registration that survives being pruned (imported by
:func:`app.jobs.queue.make_app`, so only with the ``distributed`` extra).

procrastinate (3.x) registers each worker in ``procrastinate_workers`` and deletes the rows whose heartbeat is
older than the stalled timeout (PLANETSCOPE_LEASE_S): every worker does at its start and :meth:`Queue.fail_stalled`
every few seconds. A worker that is alive but could not beat for that long (a SIGSTOP, a VM frozen for a
migration, a network partition) loses its row, and procrastinate never notices: its heartbeat is an UPDATE of
the row that is gone (nothing happens), and its next fetch of a delivery fails with a foreign-key violation
(``procrastinate_jobs.worker_id``) that stops the consumer, so the whole ``planetscope worker`` stopped (seen in
the multi-node proof: the worker paused and resumed by the SIGSTOP test exited at its next delivery).

Here a pruned worker registers again under its own id (the ids come from an identity column, so a pruned one is
never handed out again): at its next heartbeat, or at once when a fetch finds the row gone. And the end of a
delivery that another node had already marked failed as stalled meanwhile is not an error of this worker's:
a delivery only carries a job row, whose own lease and attempt decide whose outcome counts. A heartbeat
that fails (the database unreachable for a moment) is tried again at the next beat instead of ending the beats.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Iterable
from typing import Any

import psycopg
from procrastinate import exceptions, jobs, manager

log = logging.getLogger("planetscope.jobs")

#: re-create a worker's row under its own id, or renew its heartbeat; whether the row had to be made again
_REGISTER_AGAIN = """
INSERT INTO procrastinate_workers (id, last_heartbeat) OVERRIDING SYSTEM VALUE
VALUES (%(worker_id)s, NOW())
ON CONFLICT (id) DO UPDATE SET last_heartbeat = EXCLUDED.last_heartbeat
RETURNING (xmax = 0) AS inserted
"""

#: procrastinate_finish_job's refusal of a delivery that is no longer todo or doing
_ALREADY_FINISHED = 'not in "doing" or "todo" status'


class JobManager(manager.JobManager):
    """procrastinate's manager, except that a live worker whose row was pruned is registered again; it keeps
    the ids of the workers of this process that are registered (:meth:`wait_registered`)."""

    def __init__(self, connector: Any):
        super().__init__(connector=connector)
        self.registered: set[int] = set()
        self._registrations = asyncio.Condition()

    async def register_worker(self) -> int:
        worker_id = await super().register_worker()
        async with self._registrations:
            self.registered.add(worker_id)
            self._registrations.notify_all()
        return worker_id

    async def unregister_worker(self, worker_id: int) -> None:
        self.registered.discard(worker_id)
        await super().unregister_worker(worker_id)

    async def wait_registered(self, count: int) -> list[int]:
        """Wait until ``count`` workers of this process have registered; their ids."""
        async with self._registrations:
            await self._registrations.wait_for(lambda: len(self.registered) >= count)
            return sorted(self.registered)

    async def register_again(self, worker_id: int) -> bool:
        """Renew ``worker_id``'s heartbeat, making its row again if it was pruned; whether it was."""
        row = await self.connector.execute_query_one_async(query=_REGISTER_AGAIN, worker_id=worker_id)
        if row["inserted"]:
            log.warning(
                "this worker's queue registration was pruned (it did not beat for PLANETSCOPE_LEASE_S); "
                "registered again",
                extra={"queue_worker_id": worker_id},
            )
        return bool(row["inserted"])

    async def update_heartbeat(self, worker_id: int) -> None:
        try:
            await self.register_again(worker_id)
        except Exception:  # noqa: BLE001 - the next beat tries again
            # procrastinate's beat is a side task that ends at its first error, and nothing watches it once
            # the periodic deferrer (no periodic tasks here) has ended: one database hiccup would stop the beats
            # for good, and the worker be pruned again and again while it runs its deliveries
            log.warning("queue heartbeat failed; trying again at the next beat", exc_info=True)

    async def fetch_job(self, queues: Iterable[str] | None, worker_id: int) -> jobs.Job | None:
        try:
            return await super().fetch_job(queues=queues, worker_id=worker_id)
        except exceptions.ConnectorException as exc:
            if not isinstance(exc.__cause__, psycopg.errors.ForeignKeyViolation):
                raise
        # pruned since its last beat: the delivery it was fetching names a worker that is gone
        await self.register_again(worker_id)
        return await super().fetch_job(queues=queues, worker_id=worker_id)

    async def finish_job(self, job: jobs.Job, status: jobs.Status, delete_job: bool) -> None:
        try:
            await super().finish_job(job=job, status=status, delete_job=delete_job)
        except exceptions.ConnectorException as exc:
            cause = exc.__cause__
            if not (isinstance(cause, psycopg.errors.RaiseException) and _ALREADY_FINISHED in str(cause)):
                raise
            log.info(
                "delivery already ended by another node (failed as stalled while this worker did not beat)",
                extra={"delivery": job.id, "status": status.value},
            )
