"""The worker processes: a process pool behind a priority gate, started, warmed, stopped; a cancelled or
runaway task's worker is terminated and replaced.

The numerical work (analyses, simulations) runs in a spawn-context :class:`pebble.ProcessPool` of
``PLANETSCOPE_WORKERS`` processes, never on the event loop. pebble rather than the standard
``ProcessPoolExecutor``: cancelling a running pebble future terminates the worker that runs it (and a task
past its timeout is stopped the same way), and a worker that dies is replaced without breaking the pool, so
``DELETE /v1/jobs/{id}`` frees the worker at once and one crash fails one task, not every task in flight.

Work reaches the pool through a :class:`PriorityGate` with one slot per worker, lowest priority number
first; ``PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS`` slots take diagnoses and spectra only, so a backlog of
simulations and template builds never stands between a warm diagnosis and a worker.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import logging
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from pebble import ProcessExpired, ProcessPool

from app.core.settings import Settings
from app.jobs import tasks
from app.persistence.jobrows import PRIORITY

log = logging.getLogger("planetscope.jobs")

#: priorities at or below this may use the reserved slots (diagnoses and spectra)
URGENT = 0


class TaskTimeout(Exception):
    """A task ran past its timeout and its worker was stopped."""


class PriorityGate:
    """``slots`` places on the pool, handed to waiters lowest priority number first (FIFO within one).

    ``reserved`` of them go only to work of priority ``URGENT`` (diagnoses, spectra): other work may hold at
    most ``slots - reserved`` at once.
    """

    def __init__(self, slots: int, reserved: int = 0):
        self.slots = slots
        self.reserved = max(0, min(reserved, slots - 1))
        self.busy = 0  # slots held
        self.busy_other = 0  # slots held by non-urgent work
        self._waiting: list[tuple[int, int, float, asyncio.Future[Any]]] = []
        self._seq = itertools.count()

    @property
    def free(self) -> int:
        return self.slots - self.busy

    def _fits(self, priority: int) -> bool:
        if self.busy >= self.slots:
            return False
        return priority <= URGENT or self.busy_other < self.slots - self.reserved

    def _take(self, priority: int) -> None:
        self.busy += 1
        if priority > URGENT:
            self.busy_other += 1

    async def acquire(self, priority: int) -> None:
        if self._fits(priority) and not any(p <= priority and not f.done() for p, _, _, f in self._waiting):
            self._take(priority)
            return
        future = asyncio.get_running_loop().create_future()
        heapq.heappush(self._waiting, (priority, next(self._seq), time.monotonic(), future))
        try:
            await future
        except asyncio.CancelledError:
            if future.done() and not future.cancelled():
                self.release(priority)  # the slot was handed over just as we were cancelled
            raise

    def release(self, priority: int) -> None:
        self.busy -= 1
        if priority > URGENT:
            self.busy_other -= 1
        self._hand_over()

    def _hand_over(self) -> None:
        kept = []
        while self._waiting and self.busy < self.slots:
            entry = heapq.heappop(self._waiting)
            priority, _, _, future = entry
            if future.done():
                continue
            if self._fits(priority):
                self._take(priority)
                future.set_result(None)
            else:
                kept.append(entry)  # non-urgent work while only reserved slots are free
        for entry in kept:
            heapq.heappush(self._waiting, entry)

    @property
    def waiting(self) -> int:
        return sum(1 for *_, f in self._waiting if not f.done())

    def oldest_wait_s(self, max_priority: int = URGENT) -> float:
        """How long the oldest waiter of priority <= ``max_priority`` has waited [s] (0 when none waits)."""
        now = time.monotonic()
        waits = [now - since for p, _, since, f in self._waiting if p <= max_priority and not f.done()]
        return max(waits, default=0.0)


class WorkerPool:
    """The pool of worker processes and its gate."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.workers = settings.worker_count
        self.gate = PriorityGate(self.workers, settings.reserved_diagnosis_workers)
        self.executor: ProcessPool | None = None
        self.ready = False
        self.replaced = 0  # workers stopped on purpose (cancelled or timed out tasks)
        self._warm: asyncio.Task[Any] | None = None

    def _new_executor(self) -> ProcessPool:
        # spawn, not fork: the server process has threads (the event loop's executor, database pools)
        return ProcessPool(
            max_workers=self.workers,
            context=multiprocessing.get_context("spawn"),
            initializer=tasks.init_worker,
            initargs=(
                self.settings.sqlalchemy_url,
                str(self.settings.data_dir),
                self.settings.blob_url,
                self.settings.s3_endpoint_url,
            ),
        )

    def start(self) -> None:
        self.executor = self._new_executor()
        self._warm = asyncio.create_task(self._warm_up(self.executor, time.monotonic()), name="pool-warm-up")

    async def _warm_up(self, executor: ProcessPool, started: float) -> None:
        """Load the compiled model in every worker before the first request (readiness waits for it)."""
        try:
            # each worker warms in its initializer, before its first task (so does one started in place of a
            # terminated one): the warm-up task itself takes milliseconds
            await asyncio.gather(*[asyncio.wrap_future(executor.schedule(tasks.warm_up)) for _ in range(self.workers)])
            # so the time is the pool's since its start, what readiness waited
            log.info("worker pool warm", extra={"workers": self.workers, "seconds": time.monotonic() - started})
        except Exception:  # noqa: BLE001 - reported by /readyz
            log.exception("worker pool failed to warm up")
            return
        self.ready = True

    async def wait_warm(self) -> bool:
        """Wait for the warm-up that :meth:`start` began; whether the pool is ready."""
        if self._warm is not None:
            await asyncio.shield(self._warm)
        return self.ready

    @property
    def broken(self) -> bool:
        return self.executor is None or not self.executor.active

    @property
    def waiting(self) -> int:
        return self.gate.waiting

    def saturated(self) -> float | None:
        """How long the oldest diagnosis has waited for a worker, when longer than PLANETSCOPE_READY_QUEUE_S."""
        waited = self.gate.oldest_wait_s(URGENT)
        return waited if waited > self.settings.ready_queue_s else None

    async def submit(self, kind: str, fn: Callable[..., Any], *args: Any, timeout: float | None = None) -> Any:
        """Run ``fn(*args)`` in a worker when a slot is free for work of ``kind``.

        Cancelling the awaiting task terminates the worker that runs ``fn`` (pebble replaces it). A worker that
        dies raises :class:`BrokenProcessPool` (the runner's rule for crashes); a task past ``timeout`` [s]
        raises :class:`TaskTimeout`.
        """
        priority = PRIORITY.get(kind, 9)
        await self.gate.acquire(priority)
        try:
            if self.executor is None:
                raise BrokenProcessPool("the worker pool is stopped")
            future = self.executor.schedule(fn, args=args, timeout=timeout)
            try:
                return await asyncio.shield(asyncio.wrap_future(future))
            except asyncio.CancelledError:
                if future.cancel():  # running: pebble terminates its worker
                    self.replaced += 1
                raise
            except ProcessExpired as exc:
                log.error("a worker process died; pebble starts another", extra={"exit_code": exc.exitcode})
                raise BrokenProcessPool(f"worker exited with {exc.exitcode}") from None
            except TimeoutError:
                self.replaced += 1
                raise TaskTimeout(f"the task ran past its timeout of {timeout:g} s") from None
        finally:
            self.gate.release(priority)

    async def stop(self) -> None:
        if self._warm is not None:
            self._warm.cancel()
            await asyncio.gather(self._warm, return_exceptions=True)
        if self.executor is not None:
            executor, self.executor = self.executor, None
            executor.stop()
            await asyncio.to_thread(executor.join, 10)
