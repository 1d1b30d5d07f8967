"""Job rows' vocabulary and the row helpers every layer above shares: a job's states and kinds, the order in
which kinds reach the worker pool, ids, the one active build of a bank, and a key's job quota.

The job store that claims, leases and completes rows (:mod:`app.jobs.store`) builds on these."""

from __future__ import annotations

import enum
import uuid
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.persistence.db import JobRow


class JobStatus(enum.StrEnum):
    """A job's life: queued → running → done | failed | cancelled (running → queued again after a restart)."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class JobKind(enum.StrEnum):
    DIAGNOSIS = "diagnosis"
    TEMPLATE = "template"
    SIMULATION = "simulation"
    #: a stored diagnosis run again under the current model (planetscope reanalyze): after every other kind
    REANALYSIS = "reanalysis"


ACTIVE = (JobStatus.QUEUED, JobStatus.RUNNING)
TERMINAL = (JobStatus.DONE, JobStatus.FAILED, JobStatus.CANCELLED)

#: Work reaches the pool lowest number first: diagnoses and spectra, then reference simulations, then
#: template simulations, so that a cold bank being built never holds up the warm diagnoses behind it.
PRIORITY = {JobKind.DIAGNOSIS: 0, "spectrum": 0, JobKind.SIMULATION: 1, JobKind.TEMPLATE: 2, JobKind.REANALYSIS: 3}

#: A job whose run kills a worker process this many times fails instead of being queued again.
MAX_ATTEMPTS = 3
#: A job claimed this many times (each restart after a crash claims it again) fails instead.
MAX_INTERRUPTIONS = 6


def new_id(prefix: str) -> str:
    return f"{prefix}_{uuid.uuid4().hex[:24]}"


def active_template_job(session: Session, key: str) -> JobRow | None:
    """The queued or running template job of bank ``key``, if there is one."""
    return session.scalars(
        select(JobRow).where(JobRow.kind == JobKind.TEMPLATE, JobRow.dedup_key == key, JobRow.status.in_(ACTIVE))
    ).first()


def new_template_job(
    session: Session, key: str, params: dict[str, Any], *, owner: str, asset_id: str | None = None
) -> JobRow:
    """A new queued template job for bank ``key`` (flushed, not committed)."""
    job = JobRow(
        id=new_id("job"),
        kind=JobKind.TEMPLATE,
        status=JobStatus.QUEUED,
        progress=0.0,
        params=params,
        dedup_key=key,
        owner=owner,
        asset_id=asset_id,
        result_url=f"/v1/templates/{key}",
        attempts=0,
    )
    if session.get_bind().dialect.name == "sqlite":
        # one writer at a time (WriteSessions, SQLite's own lock): the caller's check-then-insert cannot race
        session.add(job)
        session.flush()
        return job
    try:
        # the partial unique index uq_jobs_active_template refuses a second active build of one bank: another
        # node inserted it between our check and this insert, so its job is the one to wait on
        with session.begin_nested():
            session.add(job)
    except IntegrityError:
        existing = active_template_job(session, key)
        if existing is None:
            raise
        return existing
    return job


def quota_used(session: Session, owner: str) -> int:
    """Simulation and template jobs the key ``owner`` has queued or running (its job quota's count)."""
    count = session.scalar(
        select(func.count())
        .select_from(JobRow)
        .where(
            JobRow.owner == owner, JobRow.kind.in_((JobKind.SIMULATION, JobKind.TEMPLATE)), JobRow.status.in_(ACTIVE)
        )
    )
    return count or 0
