"""Every change of a job row, in one place: claiming, progress, completion, failure, cancellation.

The rows are the truth the API serves (``GET /v1/jobs/{id}``). Each method is
one transaction. A completion is fenced by the attempt that claimed the job
(``status = 'running' AND attempts = <the claim's>``), so a run that was
interrupted, requeued and claimed again can never overwrite its successor's
outcome. Methods return the ids of the jobs whose waiters must be woken.
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, cast

from sqlalchemy import and_, or_, select, update
from sqlalchemy.engine import CursorResult
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.persistence import conditions, learning
from app.persistence.db import DiagnosisRow, JobRow, SimulationRow, TemplateSetRow, utcnow
from app.persistence.jobrows import (
    ACTIVE,
    MAX_INTERRUPTIONS,
    PRIORITY,
    TERMINAL,
    JobKind,
    JobStatus,
    active_template_job,
    new_template_job,
    quota_used,
)

Sessions = Callable[[], AbstractContextManager[Session]]


def _changed(session: Session, statement: Any) -> int:
    """How many rows an UPDATE changed (its cursor's rowcount)."""
    return cast(CursorResult[Any], session.execute(statement)).rowcount or 0


log = logging.getLogger("planetscope.jobs")


@dataclass(frozen=True)
class Claim:
    """A job as one attempt claimed it."""

    id: str
    kind: str
    params: dict[str, Any]
    owner: str
    asset_id: str | None
    attempts: int
    #: when the job was accepted (its row's creation)
    created_at: dt.datetime | None = None


def _give_up_if_interrupted_too_often(session: Session, row: JobRow) -> bool:
    """Fail a queued job that was running each time its node died, :data:`MAX_INTERRUPTIONS` times, instead of
    claiming it again (in ``session``, not committed); whether it was."""
    if row.attempts < MAX_INTERRUPTIONS:
        return False
    error = {
        "title": "interrupted too often",
        "detail": f"the job was interrupted {row.attempts} times; it is not tried again",
    }
    row.status, row.error, row.finished_at = JobStatus.FAILED, error, utcnow()
    # not the condition a re-analysis waited for: that is settled after the claim's commit (JobStore._settle)
    fail_subject(session, row, error, settle=False)
    return True


class JobStore:
    """Job transitions over a session factory (the service's writer sessions)."""

    def __init__(self, sessions: Sessions, records: Any = None):
        self.sessions = sessions
        #: the record store (app.persistence.blobs.RecordStore): a refused record's file is deleted with its refusal
        self.records = records

    # ------------------------------------------------------------ reading
    def status(self, job_id: str) -> str | None:
        with self.sessions() as session:
            job = session.get(JobRow, job_id)
            return job.status if job else None

    def diagnosis_input(self, diagnosis_id: str) -> tuple[str, dict[str, Any], dict[str, Any]] | None:
        """The stored record's sha256, the metadata of a diagnosis and its context (asset, measured_at; for a
        re-analysis of a done diagnosis, the baseline its outcome was judged against), or None when it is gone."""
        with self.sessions() as session:
            row = session.get(DiagnosisRow, diagnosis_id)
            if row is None:
                return None
            context: dict[str, Any] = {
                "diagnosis_id": row.id,
                "asset_id": row.asset_id,
                "measured_at": row.measured_at.isoformat(),
            }
            if row.status == "done" and row.result:
                # a re-analysis: judged against what the outcome it replaces was judged against (app.jobs.tasks)
                base = (row.result.get("severity") or {}).get("baseline") or {}
                context["judged_against"] = {"baseline_id": base.get("baseline_id")}
            return row.record_sha256, row.request_metadata, context

    # ------------------------------------------------------------ claiming
    def requeue_running(self, node: str | None = None) -> int:
        """Queue again jobs left running; how many.

        ``node`` None: every running job (one node on SQLite: the process that ran them is gone). With a node:
        only the jobs that node's attempts hold, and not the diagnoses that wait on a build (they are woken by
        the build's end, whichever node runs it), so that a node stopping or restarting never takes back the
        jobs other nodes are running.
        """
        query = update(JobRow).where(JobRow.status == JobStatus.RUNNING)
        if node is not None:
            query = query.where(JobRow.node_id == node, JobRow.depends_on.is_(None))
        with self.sessions() as session:
            count = _changed(
                session,
                query.values(
                    status=JobStatus.QUEUED, depends_on=None, started_at=None, node_id=None, heartbeat_at=None
                ),
            )
            session.commit()
        return count or 0

    def heartbeat(self, node: str, claims: list[Claim]) -> list[str]:
        """Renew the lease of each claim this node's attempts still hold; the ids of those no longer held (run by
        another attempt after this node's lease ran out, cancelled, or finished): their work should stop."""
        lost = []
        now = utcnow()
        with self.sessions() as session:
            for claim in claims:
                held = _changed(
                    session,
                    update(JobRow)
                    .where(
                        JobRow.id == claim.id,
                        JobRow.status == JobStatus.RUNNING,
                        JobRow.attempts == claim.attempts,
                        JobRow.node_id == node,
                    )
                    .values(heartbeat_at=now)
                    .execution_options(synchronize_session=False),
                )
                if not held:
                    lost.append(claim.id)
            session.commit()
        return lost

    def reclaim_expired(self, lease_s: float) -> int:
        """Queue again the running jobs whose node's heartbeat is older than ``lease_s`` [s] (a dead, hung or
        partitioned node); how many. A diagnosis that waits on a build holds no worker and is left waiting."""
        cutoff = utcnow() - dt.timedelta(seconds=lease_s)
        with self.sessions() as session:
            count = _changed(
                session,
                update(JobRow)
                .where(
                    JobRow.status == JobStatus.RUNNING,
                    JobRow.depends_on.is_(None),
                    or_(
                        JobRow.heartbeat_at < cutoff,
                        and_(
                            JobRow.heartbeat_at.is_(None), or_(JobRow.started_at.is_(None), JobRow.started_at < cutoff)
                        ),
                    ),
                )
                .values(status=JobStatus.QUEUED, started_at=None, node_id=None, heartbeat_at=None)
                .execution_options(synchronize_session=False),
            )
            session.commit()
        return count or 0

    def claim(
        self,
        limit: int,
        room: dict[str, int] | None = None,
        node: str | None = None,
        background: int | None = None,
    ) -> tuple[list[Claim], list[str]]:
        """Mark up to ``limit`` queued jobs running (diagnoses first, oldest first), at most ``room[kind]`` of
        each kind and at most ``background`` simulations and builds together: the claims, and the ids of jobs
        that failed instead because they were interrupted too often. The claims are this ``node``'s, their
        heartbeat starts now.

        Each kind is read by its own query, so a backlog of one kind (30 queued builds) never hides the
        queued jobs of another from the claim. On PostgreSQL the candidate rows are locked with SKIP LOCKED, so
        nodes claiming at once take different jobs instead of queueing on each other's rows."""
        claimed: list[Claim] = []
        failed: list[str] = []
        room = room if room is not None else {kind: limit for kind in JobKind}
        with self.sessions() as session:
            rows: list[JobRow] = []
            for kind in JobKind:
                take = min(limit, room.get(kind, 0))
                if take > 0:
                    rows += session.scalars(
                        select(JobRow)
                        .where(JobRow.status == JobStatus.QUEUED, JobRow.kind == kind)
                        .order_by(JobRow.created_at)
                        .limit(take)
                        .with_for_update(skip_locked=True)
                    ).all()
            rows = sorted(rows, key=lambda r: (PRIORITY.get(r.kind, 9), r.created_at))
            chosen, others = [], 0
            for row in rows:
                if row.kind != JobKind.DIAGNOSIS:
                    if background is not None and others >= background:
                        continue
                    others += 1
                chosen.append(row)
            given_up: list[str | None] = []
            for row in chosen[:limit]:
                if _give_up_if_interrupted_too_often(session, row):
                    failed.append(row.id)
                    if row.kind == JobKind.REANALYSIS:
                        given_up.append(row.asset_id)
                    continue
                attempt = row.attempts + 1
                now = utcnow()
                done = _changed(
                    session,
                    update(JobRow)
                    .where(JobRow.id == row.id, JobRow.status == JobStatus.QUEUED, JobRow.attempts == row.attempts)
                    .values(status=JobStatus.RUNNING, started_at=now, attempts=attempt, node_id=node, heartbeat_at=now)
                    .execution_options(synchronize_session=False),
                )
                if done:
                    claimed.append(
                        Claim(row.id, row.kind, row.params, row.owner, row.asset_id, attempt, row.created_at)
                    )
            session.commit()
        self._settle(given_up)
        return claimed, failed

    def claim_id(self, job_id: str, node: str) -> tuple[Claim | None, list[str]]:
        """Claim the job ``job_id`` for ``node`` if it is queued (a delivery of the procrastinate queue): the claim
        (None when the row is not queued: already run, running elsewhere, cancelled), and the ids of jobs that
        failed instead because they were interrupted too often."""
        with self.sessions() as session:
            row = session.scalars(
                select(JobRow).where(JobRow.id == job_id).with_for_update(skip_locked=True)
            ).one_or_none()
            if row is None or row.status != JobStatus.QUEUED:
                return None, []
            if _give_up_if_interrupted_too_often(session, row):
                session.commit()
                self._settle([row.asset_id] if row.kind == JobKind.REANALYSIS else [])
                return None, [row.id]
            now = utcnow()
            row.status, row.started_at, row.attempts = JobStatus.RUNNING, now, row.attempts + 1
            row.node_id, row.heartbeat_at = node, now
            claim = Claim(row.id, row.kind, row.params, row.owner, row.asset_id, row.attempts, row.created_at)
            session.commit()
        return claim, []

    def _settle(self, assets: list[str | None]) -> None:
        """The conditions that re-analyses given up by a claim may have left waiting (their last one ended so),
        each in a transaction of its own after the claim's: a whole history's fuse is not the claim's to pay, and
        a failure of it leaves the condition waiting (a read computes it) rather than failing the claim."""
        for asset_id in sorted({a for a in assets if a is not None}):
            try:
                with self.sessions() as session:
                    conditions.defer_to_reanalysis(session, asset_id)
                    session.commit()
            except Exception:  # noqa: BLE001 - logged; the claim is made
                log.exception("asset %s: its condition after a re-analysis given up was not computed", asset_id)

    def _held(self, session: Session, claim: Claim, lock: bool = False) -> JobRow | None:
        """The job row if ``claim`` still holds it (running, same attempt), else None."""
        query = select(JobRow).where(JobRow.id == claim.id)
        job = session.scalars(query.with_for_update() if lock else query).one_or_none()
        if job is None or job.status != JobStatus.RUNNING or job.attempts != claim.attempts:
            return None
        return job

    def progress(self, claim: Claim, fraction: float) -> str | None:
        """Record progress (capped below 1 until done); the job's status now."""
        with self.sessions() as session:
            session.execute(
                update(JobRow)
                .where(JobRow.id == claim.id, JobRow.status == JobStatus.RUNNING, JobRow.attempts == claim.attempts)
                .values(progress=min(fraction, 0.99))
            )
            session.commit()
            job = session.get(JobRow, claim.id)
            return job.status if job else None

    def requeue(self, claim: Claim) -> None:
        with self.sessions() as session:
            session.execute(
                update(JobRow)
                .where(JobRow.id == claim.id, JobRow.status == JobStatus.RUNNING, JobRow.attempts == claim.attempts)
                .values(status=JobStatus.QUEUED, depends_on=None, node_id=None, heartbeat_at=None)
            )
            session.commit()

    # ------------------------------------------------------------ outcomes
    def diagnosis_done(
        self, claim: Claim, diagnosis_id: str, result: dict[str, Any], template_set_id: str
    ) -> list[str]:
        """Record a diagnosis's outcome (fenced by the claim's attempt). A re-analysis keeps the outcome it
        replaces in the row's ``history`` (its template set, state, degree and result)."""
        severity = result["severity"]
        with self.sessions() as session:
            job = self._held(session, claim)
            if job is None:  # cancelled meanwhile, or another attempt holds it
                return []
            row = session.get_one(DiagnosisRow, diagnosis_id)  # the job's own diagnosis: deleted with it
            if claim.kind == JobKind.REANALYSIS:
                conditions.defer_to_reanalysis(session, row.asset_id)  # fused once, at the asset's last one
            if claim.kind == JobKind.REANALYSIS and row.result is not None:
                bank = session.get(TemplateSetRow, row.template_set_id) if row.template_set_id else None
                previous = {
                    "replaced_at": utcnow().isoformat().replace("+00:00", "Z"),
                    "template_set_id": row.template_set_id,
                    "model_version": bank.model_version if bank is not None else None,
                    "state": row.state,
                    "degree_percent": row.degree_percent,
                    "result": row.result,
                }
                row.history = [*(row.history or []), previous]
            meta = dict(row.request_metadata)
            meta["speed_rpm_used"] = result["operating_point"]["speed_rpm"]
            row.request_metadata = meta
            row.result = result
            row.status = "done"
            row.state = severity["state"]
            # the degree the state follows: the change since the baseline when there is one
            base = severity.get("baseline") or {}
            row.degree_percent = base["change"]["degree_percent"] if base.get("covered") else severity["degree_percent"]
            row.template_set_id = template_set_id
            job.status, job.progress, job.finished_at = JobStatus.DONE, 1.0, utcnow()
            session.flush()
            # the asset's learned baseline may now have a class more (or a backfilled record in its window)
            learning.learn_after(session, row)
            session.commit()
        return [claim.id]

    def diagnosis_failed(self, claim: Claim, diagnosis_id: str, error: dict[str, Any]) -> list[str]:
        """Fail a diagnosis job and its diagnosis; a failed re-analysis fails its job only, the diagnosis keeps
        the outcome it had."""
        with self.sessions() as session:
            job = self._held(session, claim)
            if job is None:
                return []
            row = session.get(DiagnosisRow, diagnosis_id)
            if row is not None and claim.kind != JobKind.REANALYSIS:
                row.status, row.error = "failed", error
            if claim.kind == JobKind.REANALYSIS and job.asset_id is not None:
                conditions.defer_to_reanalysis(session, job.asset_id)  # the last one to end fuses the history
            job.status, job.error, job.finished_at = JobStatus.FAILED, error, utcnow()
            if row is not None and claim.kind != JobKind.REANALYSIS and error.get("field"):
                # refused by the analysis: the refusal stays on the diagnosis, the record's bytes do not
                from app.persistence.repository import release_record

                session.flush()
                release_record(session, row.record_sha256, self.records)
            session.commit()
        return [claim.id]

    def wait_for_templates(self, claim: Claim, key: str, params: dict[str, Any], quota: int) -> str:
        """Make a diagnosis job wait on the template job of bank ``key`` (an existing one, or a new one).

        Returns ``"waiting"`` (it waits on a job), ``"again"`` (match it again at once: the build finished
        meanwhile) or ``"missing"`` (no build is under way and two finished builds of ``key`` left no bank:
        the diagnosis should fail rather than build for ever).

        An interrupted wait is not a failure: after a restart the diagnosis (requeued) finds the build still
        queued or running and waits on it again. A new build is charged to the key whose diagnosis needs it
        (its owner: the per-key job quota applies) and serves the diagnosis's asset; a key at its quota
        waits on its own oldest job instead, and is matched again when that ends.
        """
        with self.sessions() as session:
            row = self._held(session, claim)
            if row is None:  # cancelled meanwhile: start no build for it
                return "waiting"
            waited = list(row.params.get("waited_for", []))
            template = active_template_job(session, key)
            if template is None:
                if waited.count(key) >= 2:
                    return "missing"
                exempt = bool(row.params.get("quota_exempt"))
                if not exempt and quota_used(session, claim.owner) >= quota:
                    oldest = session.scalars(
                        select(JobRow)
                        .where(
                            JobRow.owner == claim.owner,
                            JobRow.kind.in_((JobKind.SIMULATION, JobKind.TEMPLATE)),
                            JobRow.status.in_(ACTIVE),
                        )
                        .order_by(JobRow.created_at)
                        .limit(1)
                    ).first()
                    if oldest is not None:
                        row.params = {**row.params, "quota_wait": True}
                        row.depends_on = oldest.id
                        session.commit()
                        return "waiting"
                template = new_template_job(
                    session, key, {**params, "for_diagnosis": True}, owner=claim.owner, asset_id=claim.asset_id
                )
            # locked, so that the build cannot finish between this read and the commit below unseen
            # (PostgreSQL; SQLite's writers are serialised by WriteSessions already)
            template = session.scalars(select(JobRow).where(JobRow.id == template.id).with_for_update()).one()
            row.params = {**row.params, "waited_for": waited + [key], "quota_wait": False}
            if template.status in TERMINAL:
                # it finished just now: match again at once (a failed build fails this diagnosis next time)
                row.status, row.depends_on, row.progress = JobStatus.QUEUED, None, 0.95
                session.commit()
                return "again"
            row.depends_on = template.id
            session.commit()
        return "waiting"

    def template_done(self, claim: Claim, bank: Any) -> list[str]:
        index_bank(self.sessions, bank)
        with self.sessions() as session:
            job = self._held(session, claim, lock=True)
            if job is not None:
                job.status, job.progress, job.finished_at = JobStatus.DONE, 1.0, utcnow()
            # the diagnoses that waited on this bank are matched again; their progress stays where the
            # templates took it (0.05 + 0.9 x 1), so that it never goes back
            session.execute(
                update(JobRow)
                .where(JobRow.depends_on == claim.id, JobRow.status == JobStatus.RUNNING)
                .values(status=JobStatus.QUEUED, depends_on=None, progress=0.95)
            )
            session.commit()
        return [claim.id]

    def simulation_done(self, claim: Claim, simulation_id: str, summary: dict[str, Any]) -> list[str]:
        with self.sessions() as session:
            release_quota_waiters(session, claim.id)
            job = session.get_one(JobRow, claim.id)
            sim = session.get_one(SimulationRow, simulation_id)
            if summary.get("cancelled") or job.status == JobStatus.CANCELLED:
                sim.status, sim.error = "failed", {"title": "cancelled"}
            elif self._held(session, claim) is not None:
                sim.status, sim.summary = "done", summary
                job.status, job.progress, job.finished_at = JobStatus.DONE, 1.0, utcnow()
            session.commit()
        return [claim.id]

    def fail(self, job_id: str, error: dict[str, Any], attempts: int | None = None) -> list[str]:
        """Fail an active job, its subject and the diagnoses waiting on it; with ``attempts``, only while that
        attempt still runs it (an attempt whose lease ran out must not fail its successor's run)."""
        with self.sessions() as session:
            job = session.scalars(select(JobRow).where(JobRow.id == job_id).with_for_update()).one_or_none()
            if job is None or job.status not in ACTIVE:
                return []
            if attempts is not None and (job.status != JobStatus.RUNNING or job.attempts != attempts):
                return []
            job.status, job.error, job.finished_at = JobStatus.FAILED, error, utcnow()
            fail_subject(session, job, error)
            dependants = fail_dependants(session, job_id, error)
            session.commit()
        return [*dependants, job_id]

    def cancel(self, job_id: str) -> tuple[str | None, str | None, list[str]]:
        """Cancel an active job: (its status now, its kind, the ids to wake); (None, None, []) when there is none."""
        with self.sessions() as session:
            job = session.get(JobRow, job_id)
            if job is None:
                return None, None, []
            woken: list[str] = []
            if job.status in ACTIVE:
                error = {"title": "cancelled", "detail": "the job was cancelled by a client"}
                job.status, job.finished_at, job.error = JobStatus.CANCELLED, utcnow(), error
                fail_subject(session, job, error)
                # diagnoses waiting on a cancelled template job fail with it, rather than wait for ever
                woken = fail_dependants(
                    session, job_id, {"title": "templates cancelled", "detail": "the template job was cancelled"}
                )
                session.commit()
                woken.append(job_id)
            return job.status, job.kind, woken


def release_quota_waiters(session: Session, job_id: str) -> list[str]:
    """Queue again the diagnoses that waited for their key's job ``job_id`` to end (their quota); their ids."""
    released = []
    for waiting in session.scalars(
        select(JobRow).where(JobRow.depends_on == job_id, JobRow.status == JobStatus.RUNNING)
    ).all():
        if (waiting.params or {}).get("quota_wait"):
            waiting.status, waiting.depends_on = JobStatus.QUEUED, None
            released.append(waiting.id)
    return released


def fail_dependants(session: Session, job_id: str, error: dict[str, Any]) -> list[str]:
    """Fail the diagnosis jobs waiting on template job ``job_id``, with their diagnoses; their ids. Those that
    only waited for their key's quota are queued again instead."""
    release_quota_waiters(session, job_id)
    failed = []
    for waiting in session.scalars(
        select(JobRow).where(JobRow.depends_on == job_id, JobRow.status == JobStatus.RUNNING)
    ).all():
        waiting.status, waiting.error, waiting.finished_at = JobStatus.FAILED, error, utcnow()
        fail_subject(session, waiting, error)
        failed.append(waiting.id)
    return failed


def fail_subject(session: Session, job: JobRow, error: dict[str, Any], settle: bool = True) -> None:
    """Mark the diagnosis or simulation a job was making as failed (if it is still pending). A re-analysis that
    ends so may be its asset's last: the condition it waited for is then computed (at the commit; ``settle``
    False: by the caller, later)."""
    if job.kind == JobKind.REANALYSIS:
        if settle and job.asset_id is not None:
            conditions.defer_to_reanalysis(session, job.asset_id)
        return
    if job.kind == JobKind.DIAGNOSIS:
        subject: Any = session.get(DiagnosisRow, job.params.get("diagnosis_id"))
    elif job.kind == JobKind.SIMULATION:
        subject = session.get(SimulationRow, job.params.get("simulation_id"))
    else:
        return
    if subject is not None and subject.status == "pending":
        subject.status, subject.error = "failed", error


def index_bank(sessions: Sessions, bank: Any) -> None:
    """Add a bank to the template index (idempotent)."""
    from model.diagnosis.templates import degrees_key, gearbox_hash
    from model.physics.parameters import PRESETS

    name = next((n for n, box in PRESETS.items() if box == bank.gearbox), None)
    with sessions() as session:
        if session.get(TemplateSetRow, bank.key) is not None:
            return
        session.add(
            TemplateSetRow(
                id=bank.key,
                gearbox_hash=gearbox_hash(bank.gearbox),
                gearbox_name=name,
                speed_rpm=bank.speed_rpm,
                power_kw=bank.power_kw,
                fs_hz=bank.fs_hz,
                duration_s=bank.duration_s,
                degrees=list(bank.degrees),
                degrees_key=degrees_key(bank.degrees),
                model_version=bank.model_version,
                analysis_version=bank.analysis_version,
                build_seconds=bank.build_seconds,
                created_at=dt.datetime.strptime(bank.created_at, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=dt.UTC),
            )
        )
        try:
            session.commit()
        except IntegrityError:
            session.rollback()


def reindex_cache(sessions: Sessions, cache: Any) -> int:
    """Index the banks already in the cache (once, at start-up: e.g. banks built by the CLI). ``cache`` is a
    template cache (:func:`app.persistence.blobs.template_cache`) or, as before, the folder of one."""
    from model.diagnosis.templates import TemplateCache

    if not hasattr(cache, "load"):
        cache = TemplateCache(cache)
    with sessions() as session:
        known = set(session.scalars(select(TemplateSetRow.id)).all())
    if hasattr(cache, "keys"):
        keys = cache.keys()
    else:
        keys = [path.stem for path in sorted(cache.root.glob("*.json"))] if cache.root.is_dir() else []
    added = 0
    for key in keys:
        if key in known:
            continue
        bank = cache.load(key)
        if bank is not None:
            index_bank(sessions, bank)
            added += 1
    return added
