"""The job runner of one service process: claims queued jobs, runs them on the worker pool, records outcomes.

Every diagnosis, template bank and reference simulation is a job row first,
committed before the service answers, so a restart loses nothing: at start-up
the jobs that were running are queued again, and the dispatcher runs the
queued ones.

A diagnosis whose bank is not cached waits on a template job; concurrent
diagnoses that need the same bank wait on the same job (found by its bank
key), and when it finishes they are queued again and matched.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
import uuid
from collections.abc import Awaitable, Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from app.core.metrics import Metrics
from app.core.settings import Settings
from app.jobs import tasks
from app.jobs.cost import simulation_cost, task_timeout
from app.jobs.pool import TaskTimeout, WorkerPool
from app.jobs.store import Claim, JobStore, Sessions
from app.persistence.db import utcnow
from app.persistence.jobrows import MAX_ATTEMPTS, TERMINAL, JobKind, JobStatus
from model.errors import InputError

log = logging.getLogger("planetscope.jobs")

#: on a shared database, diagnoses a node claims per worker process: the one it runs and the next
PIPELINE = 2


class JobRunner:
    """Claims queued jobs, runs them on the pool, records their outcome, wakes whoever waits on them."""

    def __init__(
        self,
        settings: Settings,
        sessions: Sessions,
        metrics: Metrics,
        cache: Any = None,
        role: str = "local",
    ):
        """``role``: ``local`` (this process claims and runs the queued jobs: PLANETSCOPE_QUEUE=local), ``api``
        (an API node of the procrastinate queue: it publishes the jobs it creates and waits on them, its pool
        only computes spectra) or ``worker`` (``planetscope worker``: runs the deliveries it receives)."""
        from app.persistence.blobs import blob_store, template_cache

        self.settings = settings
        self.role = role
        self.queue: Any = None
        if role != "local":
            from app.jobs.queue import Queue

            self.queue = Queue(settings.sqlalchemy_url, settings.lease_s)
        #: the template banks (the data directory's cache, or the blob store's): one instance, its parsed banks kept
        self.cache = cache if cache is not None else template_cache(blob_store(settings))
        from app.persistence.blobs import RecordStore

        self.store = JobStore(sessions, RecordStore(blob_store(settings), "records/"))
        self.metrics = metrics
        self.pool = WorkerPool(settings)
        self.workers = self.pool.workers
        #: this node's name in the rows its attempts hold (PLANETSCOPE_NODE_ID, else host, pid and a random tag)
        self.node = settings.node_id or f"{socket.gethostname()[:40]}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
        #: SQLite is one node by construction: no other process can hold a lease, end a job or cancel one, so
        #: the single-machine default neither beats nor polls (each would take the writers' lock)
        self.shared = not settings.sqlalchemy_url.startswith("sqlite")
        self.background_slots = max(1, self.workers - settings.reserved_diagnosis_workers)
        if self.shared:
            #: several nodes share the queue: claim only what this node's workers can run, since a job claimed
            #: here but waiting for a worker is one another node's idle worker cannot take. Diagnoses: one
            #: running and one next per worker (the next is claimed while the first computes, so the worker
            #: does not wait for a claim's round trip between two diagnoses); simulations, builds and
            #: re-analyses together up to the workers not reserved for diagnoses, so a warm diagnosis queued
            #: behind 30 builds is still claimed at once (each build holds its claim until done)
            self.max_inflight_by_kind: dict[str, int] = {
                JobKind.DIAGNOSIS: PIPELINE * self.workers,
                JobKind.TEMPLATE: self.background_slots,
                JobKind.SIMULATION: self.background_slots,
                JobKind.REANALYSIS: self.background_slots,
            }
            self.max_inflight = PIPELINE * self.workers + self.background_slots
        else:
            #: one node: nothing to take from another, so claims run ahead of the pool (they wait at its gate,
            #: not for a SQLite write between two diagnoses); builds and simulations are still bounded so that
            #: a backlog of them never takes every claim
            self.max_inflight_by_kind = {
                JobKind.DIAGNOSIS: 6 * self.workers,
                JobKind.TEMPLATE: self.workers,
                JobKind.SIMULATION: self.workers,
                JobKind.REANALYSIS: self.background_slots,
            }
            self.max_inflight = 8 * self.workers
        #: heartbeats: every lease / 6, at most every 2 s (so that a cancel from another node stops the work here
        #: within about 2 s)
        self.heartbeat_s = min(settings.lease_s / 6.0, 2.0)
        self._claims: dict[str, Claim] = {}
        self._heartbeat: asyncio.Task[Any] | None = None
        self._wakeup = asyncio.Event()
        self._finished: dict[str, asyncio.Event] = {}
        self._tasks: dict[str, asyncio.Task[Any]] = {}
        self._kinds: dict[str, str] = {}
        self._dispatcher: asyncio.Task[Any] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stopping = False

    @property
    def ready(self) -> bool:
        return self.pool.ready

    # ------------------------------------------------------------ life
    async def start(self) -> None:
        """Take back the jobs this node left running, start the workers, the dispatcher and the heartbeats.

        On SQLite (one node by construction) every running job was this node's: all are queued again. On a
        shared database only this node's own (a stable PLANETSCOPE_NODE_ID) and those whose lease ran out are:
        a restarting node never takes the live jobs of another."""
        if self.settings.sqlalchemy_url.startswith("sqlite"):
            requeued = await asyncio.to_thread(self.store.requeue_running)
        else:
            requeued = await asyncio.to_thread(self.store.requeue_running, self.node) if self.settings.node_id else 0
            requeued += await asyncio.to_thread(self.store.reclaim_expired, self.settings.lease_s)
        if requeued:
            log.info("requeued jobs interrupted by the last shutdown", extra={"jobs": requeued})
        if self.queue is not None:
            await self.queue.open()
            if self.role == "api":
                self.queue.listen(self._notify_now)
        self.pool.start()
        self._loop = asyncio.get_running_loop()
        self._dispatcher = asyncio.create_task(self._dispatch_loop(), name="job-dispatcher")
        if self.shared:
            self._heartbeat = asyncio.create_task(self._heartbeat_loop(), name="job-heartbeat")

    async def stop(self) -> None:
        """Stop dispatching, put this node's running jobs back in the queue, stop the workers."""
        self._stopping = True
        self._wakeup.set()
        running = [t for t in (self._dispatcher, self._heartbeat, *self._tasks.values()) if t is not None]
        for task in running:
            task.cancel()
        await asyncio.gather(*running, return_exceptions=True)
        await asyncio.to_thread(self.store.requeue_running, self.node)
        await self.pool.stop()
        if self.queue is not None:
            await self.queue.close()

    async def _heartbeat_loop(self) -> None:
        """Renew the leases of this node's claims; stop the work of claims it lost (cancelled elsewhere, or run
        by another attempt after this node stalled); queue again the jobs of nodes whose lease ran out."""
        beats = 0
        while not self._stopping:
            await asyncio.sleep(self.heartbeat_s)
            beats += 1
            try:
                if self.queue is not None and beats % 5 == 0:
                    await self.queue.fail_stalled()
                claims = list(self._claims.values())
                lost = await asyncio.to_thread(self.store.heartbeat, self.node, claims) if claims else []
                for job_id in lost:
                    task = self._tasks.get(job_id)
                    if task is not None and self._claims.get(job_id) in claims:
                        log.warning("job no longer held by this node; its work stops", extra={"job_id": job_id})
                        task.cancel()
                if lost:
                    self._notify(lost)
                if await asyncio.to_thread(self.store.reclaim_expired, self.settings.lease_s):
                    log.warning("requeued running jobs whose node stopped renewing its lease")
                    self.wake()
            except asyncio.CancelledError:
                raise
            except Exception:  # noqa: BLE001 - the heartbeat must survive a database hiccup
                log.exception("job heartbeat failed; retrying")

    # ------------------------------------------------------------ waiting
    def wake(self) -> None:
        self._wakeup.set()

    async def wait(self, job_id: str, timeout: float) -> bool:
        """Whether job ``job_id`` reached a terminal state within ``timeout`` [s]."""
        event = self._finished.setdefault(job_id, asyncio.Event())
        if await asyncio.to_thread(self.store.status, job_id) in TERMINAL:
            return True
        # woken at once by a job this process ends; a job ended by another node is seen by re-reading its row
        # every PLANETSCOPE_JOB_POLL_S (on SQLite, one node, the event alone)
        poll = self.settings.job_poll_s if self.shared else timeout
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            try:
                await asyncio.wait_for(event.wait(), max(0.0, min(poll, remaining)))
                return True
            except TimeoutError:
                if await asyncio.to_thread(self.store.status, job_id) in TERMINAL:
                    return True
                if remaining <= poll:
                    return False

    def _notify(self, job_ids: list[str]) -> None:
        """Wake whoever waits on ``job_ids``; callable from the event loop or from a worker thread. With the
        procrastinate queue, the API nodes are told too (NOTIFY)."""
        loop = self._loop
        if loop is None or not job_ids:
            return
        if self.queue is not None:
            asyncio.run_coroutine_threadsafe(self._tell(list(job_ids)), loop)
        try:
            on_loop = asyncio.get_running_loop() is loop
        except RuntimeError:
            on_loop = False
        if on_loop:
            self._notify_now(job_ids)
        else:
            loop.call_soon_threadsafe(self._notify_now, job_ids)

    async def _tell(self, job_ids: list[str]) -> None:
        try:
            await self.queue.notify(job_ids)
        except Exception:  # noqa: BLE001 - the waiters' poll covers a lost notification
            log.warning("could not notify the API nodes", exc_info=True)

    def _notify_now(self, job_ids: list[str]) -> None:
        for job_id in job_ids:
            event = self._finished.pop(job_id, None)
            if event is not None:
                event.set()

    # ------------------------------------------------------------ dispatch
    async def _dispatch_loop(self) -> None:
        while not self._stopping:
            # cleared before the claim, so a wake() that arrives during it is not lost
            self._wakeup.clear()
            if self.queue is not None:
                # the procrastinate queue delivers the jobs: this node publishes the queued rows
                try:
                    await self.queue.publish()
                except asyncio.CancelledError:
                    raise
                except Exception:  # noqa: BLE001 - the loop must survive a database hiccup
                    log.exception("job publishing failed; retrying")
                try:
                    await asyncio.wait_for(self._wakeup.wait(), 1.0)
                except TimeoutError:
                    pass
                continue
            try:
                free = self.max_inflight - len(self._tasks)
                running = {kind: 0 for kind in self.max_inflight_by_kind}
                for kind in self._kinds.values():
                    running[kind] = running.get(kind, 0) + 1
                room = {kind: cap - running.get(kind, 0) for kind, cap in self.max_inflight_by_kind.items()}
                background = (
                    self.background_slots - sum(1 for kind in self._kinds.values() if kind != JobKind.DIAGNOSIS)
                    if self.shared
                    else None  # one node: each kind's own bound, as ever
                )
                claimed, failed = (
                    await asyncio.to_thread(self.store.claim, free, room, self.node, background)
                    if free > 0
                    else ([], [])
                )
                self._notify(failed)
                for claim in claimed:
                    task = asyncio.create_task(self._run(claim), name=f"job-{claim.id}")
                    self._tasks[claim.id] = task
                    self._kinds[claim.id] = claim.kind
                    self._claims[claim.id] = claim
                    task.add_done_callback(self._forget(claim.id))
                self.metrics.queue_depth_hint(self.pool.waiting)
            except asyncio.CancelledError:
                raise
            except Exception:  # noqa: BLE001 - the loop must survive a database hiccup
                log.exception("job dispatch failed; retrying")
            try:
                await asyncio.wait_for(self._wakeup.wait(), 1.0)
            except TimeoutError:
                pass

    async def run_one(self, job_id: str) -> None:
        """Run the job ``job_id`` if it is queued (a delivery of the procrastinate queue; ``planetscope worker``).

        The work runs in a task of its own, registered like a claimed job's, so that the heartbeats renew its
        lease and a cancel (from any node) or a lost lease stops it without failing the delivery."""
        claim, failed = await asyncio.to_thread(self.store.claim_id, job_id, self.node)
        self._notify(failed)
        if claim is None:
            return
        task = asyncio.create_task(self._run(claim), name=f"job-{claim.id}")
        self._tasks[claim.id], self._kinds[claim.id], self._claims[claim.id] = task, claim.kind, claim
        try:
            await asyncio.wait([task])
        finally:
            if not task.done():  # the delivery itself was cancelled (the worker stops): so is the work
                task.cancel()
            self._tasks.pop(claim.id, None)
            self._kinds.pop(claim.id, None)
            self._claims.pop(claim.id, None)
            self.wake()

    def _forget(self, job_id: str) -> Callable[[asyncio.Task[Any]], None]:
        """The done-callback of a claimed job's task: this node no longer runs it."""

        def forget(_task: asyncio.Task[Any]) -> None:
            self._tasks.pop(job_id, None)
            self._kinds.pop(job_id, None)
            self._claims.pop(job_id, None)

        return forget

    async def _run(self, claim: Claim) -> None:
        handlers: dict[str, Callable[[Claim], Awaitable[None]]] = {
            JobKind.DIAGNOSIS: self._run_diagnosis,
            JobKind.TEMPLATE: self._run_template,
            JobKind.SIMULATION: self._run_simulation,
            JobKind.REANALYSIS: self._run_diagnosis,
        }
        try:
            handler = handlers.get(claim.kind)
            if handler is None:
                await self._fail(claim, {"title": "unknown job kind", "detail": claim.kind})
            else:
                await handler(claim)
        except asyncio.CancelledError:
            raise
        except BrokenProcessPool:
            if claim.attempts >= MAX_ATTEMPTS:
                await self._fail(
                    claim,
                    {
                        "title": "worker process died",
                        "detail": f"the {claim.kind} job stopped a worker process "
                        f"{MAX_ATTEMPTS} times; it is not tried again",
                    },
                )
            else:
                await asyncio.to_thread(self.store.requeue, claim)
        except TaskTimeout as exc:
            await self._fail(claim, {"title": "took too long", "detail": f"{exc}; the worker was stopped"})
        except InputError as exc:
            # the model refused the job's parameters: the client's to fix, named
            await self._fail(claim, {"title": "invalid parameters", "field": exc.field, "detail": exc.message})
        except Exception as exc:  # noqa: BLE001 - a job failure is recorded, never fatal
            log.exception("job failed", extra={"job_id": claim.id, "kind": claim.kind})
            await self._fail(
                claim, {"title": "internal error", "detail": f"{type(exc).__name__} in the {claim.kind} job"}
            )
        finally:
            # out of the books before the dispatcher wakes: it counts these to size its next claim, and a done
            # callback would run only after it (the slot would stay taken until its next 1 s round)
            self._tasks.pop(claim.id, None)
            self._kinds.pop(claim.id, None)
            self._claims.pop(claim.id, None)
            self.wake()

    async def _fail(self, claim: Claim, error: dict[str, Any]) -> None:
        """Fail the job while ``claim``'s attempt still holds it (fenced: a stale attempt fails nothing)."""
        self._notify(await asyncio.to_thread(self.store.fail, claim.id, error, claim.attempts))

    # ------------------------------------------------------------ diagnosis
    async def _run_diagnosis(self, claim: Claim) -> None:
        diagnosis_id = claim.params["diagnosis_id"]
        found = await asyncio.to_thread(self.store.diagnosis_input, diagnosis_id)
        if found is None:
            await self._fail(claim, {"title": "diagnosis missing", "detail": diagnosis_id})
            return
        sha, meta, context = found
        if claim.params.get("rejudge"):
            # judged again against the asset's current baseline (a learned class changed), not the one before
            context.pop("judged_against", None)
        # a re-analysis reaches the pool behind every other kind and never takes a reserved diagnosis slot
        started = time.monotonic()
        outcome = await self.pool.submit(claim.kind, tasks.run_diagnosis, sha, meta, context)
        self._observe_diagnosis(claim, outcome["status"], time.monotonic() - started)
        if outcome["status"] == "done":
            self.metrics.template_cache.labels(result="hit").inc()
            self._notify(
                await asyncio.to_thread(
                    self.store.diagnosis_done, claim, diagnosis_id, outcome["result"], outcome["template_set_id"]
                )
            )
        elif outcome["status"] == "failed":
            error = {
                "title": "record cannot be analysed",
                "field": outcome["error"]["field"],
                "detail": outcome["error"]["message"],
            }
            self._notify(await asyncio.to_thread(self.store.diagnosis_failed, claim, diagnosis_id, error))
        else:
            self.metrics.template_cache.labels(result="miss").inc()
            key = outcome["bank_key"]
            refusal = self._template_refusal(outcome["template"])
            if refusal is not None:
                self._notify(await asyncio.to_thread(self.store.diagnosis_failed, claim, diagnosis_id, refusal))
            else:
                waiting = await asyncio.to_thread(
                    self.store.wait_for_templates, claim, key, outcome["template"], self.settings.job_quota_per_key
                )
                if waiting == "again":
                    self.wake()
                elif waiting == "missing":
                    error = {
                        "title": "template bank unavailable",
                        "detail": "the template bank was built twice but could not be found; post again",
                    }
                    self._notify(await asyncio.to_thread(self.store.diagnosis_failed, claim, diagnosis_id, error))
        self.metrics.diagnoses.labels(outcome=outcome["status"]).inc()

    def _observe_diagnosis(self, claim: Claim, status: str, compute_s: float) -> None:
        """A diagnosis that reached its outcome (done, or refused by the analysis): its time since acceptance,
        split into the wait (for a worker, and for its templates) and the analysis that decided it."""
        if status not in ("done", "failed") or claim.kind != JobKind.DIAGNOSIS or claim.created_at is None:
            return
        outcome = "done" if status == "done" else "refused"
        total = max((utcnow() - claim.created_at).total_seconds(), compute_s)
        histogram = self.metrics.diagnosis_duration
        histogram.labels(phase="total", outcome=outcome).observe(total)
        histogram.labels(phase="compute", outcome=outcome).observe(compute_s)
        histogram.labels(phase="queue", outcome=outcome).observe(total - compute_s)

    def _template_refusal(self, template: dict[str, Any]) -> dict[str, Any] | None:
        """The error that refuses the build a diagnosis needs when one of its simulations is over the budget."""
        from app.jobs.cost import check_cost
        from model.physics.parameters import resolve_gearbox

        box = resolve_gearbox(template["gearbox"])
        cost = simulation_cost(box, template["fs_hz"], template["duration_s"])
        try:
            check_cost(
                cost,
                box,
                max_seconds=self.settings.max_job_seconds,
                max_memory_bytes=int(self.settings.worker_memory_mb * 2**20),
                samples_field="metadata.fs_hz",
                gearbox_field="metadata.gearbox",
            )
        except InputError as exc:
            return {"title": "record cannot be analysed", "field": exc.field, "detail": exc.message}
        return None

    # ------------------------------------------------------------ templates
    async def _run_template(self, claim: Claim) -> None:
        from model.diagnosis.templates import BankSpec

        spec = BankSpec.from_params(claim.params)
        cache = self.cache
        bank = await asyncio.to_thread(cache.load, spec.key)
        if bank is None:
            started = time.perf_counter()
            members = spec.member_args()
            timeout = task_timeout(simulation_cost(spec.gearbox, spec.fs_hz, spec.duration_s))
            pending = [
                asyncio.ensure_future(self.pool.submit(JobKind.TEMPLATE, tasks.template_degree, args, timeout=timeout))
                for args in members
            ]
            results: dict[str, dict[str, Any]] = {}
            try:
                for future in asyncio.as_completed(pending):
                    member = await future
                    results[member["name"]] = member
                    status = await asyncio.to_thread(self.store.progress, claim, len(results) / len(members))
                    if status == JobStatus.CANCELLED:
                        return
            finally:
                for future in pending:
                    future.cancel()
                # a cancelled build returns at once; its running members stop (their workers are terminated)
                await asyncio.gather(*pending, return_exceptions=True)
            seconds = time.perf_counter() - started
            self.metrics.simulation_seconds.inc(seconds)
            bank = spec.assemble(results, seconds)
            await asyncio.to_thread(cache.store, bank)
        self._notify(await asyncio.to_thread(self.store.template_done, claim, bank))

    # ------------------------------------------------------------ simulations
    async def _run_simulation(self, claim: Claim) -> None:
        params = claim.params
        started = time.perf_counter()
        from model.physics.parameters import resolve_gearbox

        cost = simulation_cost(
            resolve_gearbox(params["gearbox_resolved"]),
            params["fs_hz"],
            params["duration_s"],
            params.get("outputs") or (),
        )
        summary = await self.pool.submit(
            JobKind.SIMULATION,
            tasks.run_simulation,
            params["simulation_id"],
            claim.id,
            params,
            timeout=task_timeout(cost),
        )
        self.metrics.simulation_seconds.inc(time.perf_counter() - started)
        if summary.get("cancelled"):
            # the work found the cancel itself (its progress reads the row), before a heartbeat did
            log.info("job cancelled while it ran; its work stopped", extra={"job_id": claim.id})
        self._notify(await asyncio.to_thread(self.store.simulation_done, claim, params["simulation_id"], summary))

    # ------------------------------------------------------------ cancel
    async def cancel(self, job_id: str) -> str | None:
        """Cancel a job; the status it ends in (a finished job keeps its own), or None if there is none."""
        status, kind, woken = await asyncio.to_thread(self.store.cancel, job_id)
        if status == JobStatus.CANCELLED:
            # stop the work itself: the task's running worker is terminated (pebble) and replaced
            task = self._tasks.get(job_id)
            if task is not None:
                task.cancel()
            self._notify(woken)
            self.wake()
        return status
