"""The procrastinate queue's consumers on the suite's PostgreSQL (app/jobs/queue.py, app/jobs/registration.py):
a consumer of ``planetscope worker`` in this process, with its options, on a fresh database; the deliveries run
a stand-in for the job runner.

A worker that was alive but could not beat for PLANETSCOPE_LEASE_S (paused, partitioned) has its row pruned by
the other nodes; procrastinate then failed its next fetch (a foreign-key violation on the missing worker) and
stopped the consumer, and so the worker (seen in tests/app/test_cluster.py after the SIGSTOP test).
"""

from __future__ import annotations

import asyncio
import gc
import inspect
import logging
import shutil
import subprocess
import time
from collections.abc import Awaitable, Callable
from typing import Any

import httpx
import pytest

from app.jobs import queue as queue_module
from app.jobs.worker import consumer_options

LEASE_S = 3.0


class Deliveries:
    """The stand-in runner: records each delivery's job id; a delivery waits for ``release`` when asked to."""

    def __init__(self) -> None:
        self.ran: list[str] = []
        self.hold: set[str] = set()
        self.started = asyncio.Event()
        self.release = asyncio.Event()

    async def run_one(self, job_id: str) -> None:
        self.ran.append(job_id)
        if job_id in self.hold:
            self.started.set()
            await self.release.wait()


async def until(check: Callable[[], Any], consumer: asyncio.Task, what: str, timeout_s: float = 15.0) -> Any:
    """Poll ``check`` (a function, or a coroutine function) until it returns something true; that value. Fails
    at once when ``consumer`` stops."""
    deadline = time.monotonic() + timeout_s
    while True:
        if consumer.done():
            raise AssertionError(f"the consumer stopped ({what}): {consumer.exception()!r}")
        value = check()
        if inspect.isawaitable(value):
            value = await value
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        await asyncio.sleep(0.05)


def run_consumer(url: str, scenario: Callable[..., Awaitable[None]], **options: Any) -> list[dict]:
    """Open the queue on ``url``, run one diagnosis consumer with the worker's options (``options`` override
    them) and ``scenario(queue, runner, consumer)``; the event loop's unhandled errors (an exception no task
    retrieved, as procrastinate's failed end of a delivery)."""
    errors: list[dict] = []

    async def main() -> None:
        asyncio.get_running_loop().set_exception_handler(lambda _loop, context: errors.append(context))
        queue = queue_module.Queue(url, LEASE_S)
        await queue.open()
        runner = Deliveries()
        queue_module._RUNNER = runner
        consumer = asyncio.create_task(
            queue.app.run_worker_async(
                queues=["diagnosis"], concurrency=2, name="test-diagnosis", **{**consumer_options(LEASE_S), **options}
            )
        )
        try:
            await queue.app.job_manager.wait_registered(1)
            await scenario(queue, runner, consumer)
            assert not consumer.done(), consumer.exception()
        finally:
            consumer.cancel()
            await asyncio.gather(consumer, return_exceptions=True)
            queue_module._RUNNER = None
            await queue.close()

    asyncio.run(main())
    return errors


async def deliver(queue: queue_module.Queue, job_id: str) -> None:
    await (
        queue.app.tasks[queue_module.TASK_NAME]
        .configure(queue="diagnosis", queueing_lock=job_id)
        .defer_async(job_id=job_id)
    )


async def worker_ids(queue: queue_module.Queue) -> list[int]:
    rows = await queue.app.connector.execute_query_all_async("SELECT id FROM procrastinate_workers ORDER BY id")
    return [r["id"] for r in rows]


async def prune_everyone(queue: queue_module.Queue) -> None:
    """What every other node does to a worker that did not beat for the lease: delete its row."""
    await queue.app.connector.execute_query_async("DELETE FROM procrastinate_workers")


def test_a_worker_pruned_while_alive_fetches_its_next_delivery(fresh_postgres_url):
    """The row of a live consumer deleted (pruned after a pause) before its next beat: its next fetch
    registers it again under its own id and runs the delivery; the consumer goes on."""

    async def scenario(queue, runner, consumer):
        (mine,) = await worker_ids(queue)
        await prune_everyone(queue)
        await deliver(queue, "job_after_prune")
        await until(lambda: runner.ran == ["job_after_prune"], consumer, "the delivery ran")
        assert await worker_ids(queue) == [mine]
        await deliver(queue, "job_next")
        await until(lambda: len(runner.ran) == 2, consumer, "the next delivery ran")

    # no beat during the test: the fetch alone must find the missing row
    assert run_consumer(fresh_postgres_url, scenario, update_heartbeat_interval=3600) == []


def test_a_worker_pruned_while_alive_registers_again_at_its_next_beat(fresh_postgres_url):
    """The row of a live consumer deleted: its next heartbeat makes it again, under the same id."""

    async def scenario(queue, runner, consumer):
        (mine,) = await worker_ids(queue)
        await prune_everyone(queue)
        assert await until(lambda: worker_ids(queue), consumer, "registered again") == [mine]

    assert run_consumer(fresh_postgres_url, scenario, update_heartbeat_interval=0.2) == []


def test_a_delivery_failed_as_stalled_ends_quietly_on_the_worker_that_ran_it(fresh_postgres_url):
    """A consumer pruned mid-delivery and its delivery marked failed by another node (Queue.fail_stalled): when
    the run ends there, its end is not an error (procrastinate raised "Job was not found or not in doing"
    from a task nobody awaited) and the consumer takes the next delivery."""

    async def scenario(queue, runner, consumer):
        runner.hold.add("job_held")
        await deliver(queue, "job_held")
        await asyncio.wait_for(runner.started.wait(), 15)
        await prune_everyone(queue)
        assert await queue.fail_stalled() == 1  # worker_id NULL: stalled, failed
        runner.release.set()
        await deliver(queue, "job_next")

        async def ended() -> bool:
            rows = await queue.app.connector.execute_query_all_async(
                "SELECT queueing_lock, status FROM procrastinate_jobs ORDER BY id"
            )
            # the next one succeeded (and was deleted); the held one stays as the other node ended it
            return [(r["queueing_lock"], r["status"]) for r in rows] == [("job_held", "failed")]

        await until(ended, consumer, "the next delivery succeeded")
        gc.collect()  # a task that ended with an exception nobody retrieved reports it when it is collected

    errors = run_consumer(fresh_postgres_url, scenario, update_heartbeat_interval=3600)
    assert errors == [], [e.get("message") for e in errors]


def test_wait_registered_counts_this_process_consumers(fresh_postgres_url):
    """``wait_registered`` returns once the consumers of this process are registered, with their ids."""

    count = 2

    async def main() -> None:
        queue = queue_module.Queue(fresh_postgres_url, LEASE_S)
        await queue.open()
        consumers = [
            asyncio.create_task(queue.app.run_worker_async(queues=[f"q{i}"], name=f"c{i}", **consumer_options(LEASE_S)))
            for i in range(count)
        ]
        try:
            ids = await asyncio.wait_for(queue.app.job_manager.wait_registered(count), 15)
            assert ids == await worker_ids(queue) and len(ids) == count
        finally:
            for consumer in consumers:
                consumer.cancel()
            await asyncio.gather(*consumers, return_exceptions=True)
            await queue.close()
        # unregistered at their stop
        assert queue.app.job_manager.registered == set()

    asyncio.run(main())


@pytest.mark.slow  # a real worker node and its pool (about 15 s)
def test_a_worker_node_starts_warm_and_registered_and_exits_1_when_a_consumer_stops(tmp_path, fresh_postgres_url):
    """``planetscope worker`` logs "worker started" once its pool is warm and both consumers are registered (the
    ids it names are the queue's rows); when a consumer stops (here its fetch fails: the deliveries' table is
    gone) the node stops with exit status 1 for its supervisor — it exited 0, as after SIGTERM."""
    import json

    import psycopg

    from tests.support.crash import server_env
    from tests.support.process import Worker
    from tests.support.service import free_port

    env = server_env(tmp_path / "data", workers=1)
    metrics_port = free_port()
    env.update(
        {
            "PLANETSCOPE_DATABASE_URL": fresh_postgres_url,
            "PLANETSCOPE_QUEUE": "procrastinate",
            "PLANETSCOPE_NODE_ID": "w-test",
            "PLANETSCOPE_LEASE_S": str(LEASE_S),
            "PLANETSCOPE_METRICS_PORT": str(metrics_port),
        }
    )
    worker = Worker("w-test", env, tmp_path / "w-test.log")
    try:
        deadline = time.monotonic() + 120
        while '"message": "worker started"' not in worker.log():
            assert worker.alive() and time.monotonic() < deadline, worker.log()
            time.sleep(0.2)
        lines = [json.loads(line) for line in worker.log().splitlines() if line.startswith("{")]
        messages = [line["message"] for line in lines]
        assert messages.index("worker pool warm") < messages.index("worker started"), messages
        (started,) = [line for line in lines if line["message"] == "worker started"]
        with psycopg.connect(queue_module.conninfo(fresh_postgres_url), autocommit=True) as conn:
            registered = [r[0] for r in conn.execute("SELECT id FROM procrastinate_workers ORDER BY id")]
            assert len(started["queue_worker_ids"]) == 2 and started["queue_worker_ids"] == registered
            # the node serves its own /metrics (PLANETSCOPE_METRICS_PORT), in the text format promtool accepts
            scrape = httpx.get(f"http://127.0.0.1:{metrics_port}/metrics", timeout=10)
            assert scrape.status_code == 200 and "planetscope_diagnosis_duration_seconds" in scrape.text
            checked = subprocess.run(
                [shutil.which("promtool") or "promtool", "check", "metrics"], input=scrape.content, capture_output=True
            )
            assert checked.returncode == 0, checked.stdout + checked.stderr
            conn.execute("ALTER TABLE procrastinate_jobs RENAME TO procrastinate_jobs_gone")
        assert worker.proc.wait(60) == 1, worker.log()
        assert "a queue consumer stopped" in worker.log()
    finally:
        worker.close()


def test_a_failed_heartbeat_does_not_stop_the_beats(fresh_postgres_url):
    """A heartbeat that fails (the workers' table unreachable for a moment) is tried again at the next beat:
    procrastinate's beat is a side task that ended at its first error, unwatched, so the worker never beat
    again and was pruned while it ran."""

    failures: list[logging.LogRecord] = []
    handler = logging.Handler(logging.WARNING)
    handler.emit = failures.append  # type: ignore[method-assign]

    async def scenario(queue, runner, consumer):
        (mine,) = await worker_ids(queue)
        conn = queue.app.connector
        await conn.execute_query_async("ALTER TABLE procrastinate_workers RENAME TO procrastinate_workers_away")
        await until(lambda: any("heartbeat failed" in r.getMessage() for r in failures), consumer, "a beat failed")
        await conn.execute_query_async("ALTER TABLE procrastinate_workers_away RENAME TO procrastinate_workers")
        await conn.execute_query_async("UPDATE procrastinate_workers SET last_heartbeat = NOW() - INTERVAL '1 hour'")

        async def beating() -> bool:
            rows = await conn.execute_query_all_async(
                "SELECT id FROM procrastinate_workers WHERE last_heartbeat > NOW() - INTERVAL '1 minute'"
            )
            return [r["id"] for r in rows] == [mine]

        await until(beating, consumer, "beating again")

    logger = logging.getLogger("planetscope.jobs")
    logger.addHandler(handler)
    try:
        assert run_consumer(fresh_postgres_url, scenario, update_heartbeat_interval=0.1) == []
    finally:
        logger.removeHandler(handler)
