"""``planetscope worker``: one worker node of the procrastinate queue (:mod:`app.jobs.queue`).

It migrates the database (under the advisory lock), starts a :class:`~app.jobs.runner.JobRunner` in the
``worker`` role (its local process pool, heartbeats, publishing) and two procrastinate workers in its event
loop: one on the ``diagnosis`` queue with two slots per worker process (the diagnosis it runs and the next, so
the worker does not wait for the queue's round trip between two), one on ``simulation`` and ``template``
with the slots not reserved for diagnoses (PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS), so a backlog of builds
never stands between a diagnosis and a worker. The numerical work runs in the pool's processes, never on the
event loop, so heartbeats keep beating through a long build.

It takes deliveries once its pool is warm, and logs "worker started" when both consumers are registered in
the queue. SIGTERM or SIGINT: the running jobs are stopped and queued again (their next attempt runs
elsewhere), the pool stops, the process exits 0. A pool that does not warm up or a consumer that stops (its
database gone, say) stops the node the same way, with exit status 1 for its supervisor.

With ``PLANETSCOPE_METRICS_PORT`` the node serves ``/metrics`` (prometheus-client's own server) with the
durations and outcomes of the jobs it ran.
"""

from __future__ import annotations

import asyncio
import logging
import signal
from typing import Any

from app.core.settings import Settings

log = logging.getLogger("planetscope.worker")


def consumer_options(lease_s: float) -> dict[str, Any]:
    """The options of this node's procrastinate consumers (``App.run_worker_async``) for PLANETSCOPE_LEASE_S."""
    return {
        "install_signal_handlers": False,
        "listen_notify": True,
        "fetch_job_polling_interval": 1.0,
        "delete_jobs": "successful",
        # a worker is dead after PLANETSCOPE_LEASE_S without a beat, as a job row's lease (app/jobs/queue.py)
        "update_heartbeat_interval": lease_s / 3.0,
        "stalled_worker_timeout": lease_s,
    }


async def run_worker(settings: Settings) -> int:
    """Run the worker node until SIGTERM or SIGINT (0) or until it cannot go on (1: its pool did not warm up, or
    a queue consumer stopped), so that a supervisor restarts it."""
    from app.core.metrics import Metrics
    from app.jobs import queue as queue_module
    from app.jobs.runner import PIPELINE, JobRunner
    from app.persistence import db
    from app.persistence.sessions import WriteSessions

    await asyncio.to_thread(db.migrate, settings.sqlalchemy_url)
    engine = db.make_engine(settings.sqlalchemy_url, idle_in_transaction_s=2 * settings.lease_s)
    metrics = Metrics()
    exporter = None
    if settings.metrics_port is not None:
        # what this node's jobs did (planetscope_diagnosis_duration_seconds, planetscope_diagnosis_runs_total, ...)
        # for Prometheus to scrape: the service's own /metrics sees only the jobs the service ran itself
        from prometheus_client import start_http_server

        exporter, _ = start_http_server(settings.metrics_port, addr=settings.metrics_host, registry=metrics.registry)
        log.info("serving /metrics", extra={"host": settings.metrics_host, "port": settings.metrics_port})
    runner = JobRunner(settings, WriteSessions(engine), metrics, role="worker")
    await runner.start()
    queue_module._RUNNER = runner
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    app = runner.queue.app
    common = consumer_options(settings.lease_s)
    stopper = asyncio.create_task(stop.wait())
    consumers: list[asyncio.Task[Any]] = []
    code = 0
    try:
        # deliveries only once the pool is warm: a delivery fetched by a cold worker waits for its warm-up (seconds)
        # while the warm workers of other nodes could run it
        warm = asyncio.create_task(runner.pool.wait_warm())
        await asyncio.wait([stopper, warm], return_when=asyncio.FIRST_COMPLETED)
        if not warm.done():
            warm.cancel()
            return 0
        if not warm.result():
            log.error("the worker pool did not warm up; the worker stops", extra={"node": runner.node})
            return 1
        consumers = [
            asyncio.create_task(
                app.run_worker_async(
                    queues=["diagnosis"],
                    concurrency=PIPELINE * runner.workers,
                    name=f"{runner.node}-diagnosis",
                    **common,
                ),
                name="procrastinate-diagnosis",
            ),
            asyncio.create_task(
                app.run_worker_async(
                    queues=["simulation", "template"],
                    concurrency=runner.background_slots,
                    name=f"{runner.node}-background",
                    **common,
                ),
                name="procrastinate-background",
            ),
        ]
        # started: warm, and both consumers registered in the queue (they take deliveries from now on)
        registered = asyncio.create_task(app.job_manager.wait_registered(len(consumers)))
        done, _ = await asyncio.wait([stopper, registered, *consumers], return_when=asyncio.FIRST_COMPLETED)
        if registered in done:
            log.info(
                "worker started",
                extra={
                    "node": runner.node,
                    "workers": runner.workers,
                    "background_slots": runner.background_slots,
                    "queue_worker_ids": registered.result(),
                },
            )
            done, _ = await asyncio.wait([stopper, *consumers], return_when=asyncio.FIRST_COMPLETED)
        else:
            registered.cancel()
        for task in done:
            if task is not stopper:
                code = 1
                error = task.exception()
                log.error("a queue consumer stopped; the worker stops", exc_info=error, extra={"node": runner.node})
    finally:
        # the work first (its rows go back to the queue, for other workers), then the consumers
        await runner.stop()
        for task in (stopper, *consumers):
            task.cancel()
        await asyncio.gather(stopper, *consumers, return_exceptions=True)
        queue_module._RUNNER = None
        if exporter is not None:
            exporter.shutdown()
        engine.dispose()
        log.info("worker stopped; its running jobs were put back in the queue", extra={"node": runner.node})
    return code
