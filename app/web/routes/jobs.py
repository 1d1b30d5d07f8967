"""``/v1/jobs``: progress of the long work, and cancellation."""

from __future__ import annotations

from fastapi import APIRouter, Request

from app.access.auth import Principal
from app.core.problems import Problem
from app.persistence import repository as repo
from app.persistence.db import JobRow
from app.web.database import Database
from app.web.deps import AnyKey, DatabaseDep, RunnerDep
from app.web.documents import job_document
from app.web.routes.common import PROBLEM_RESPONSES
from app.web.schemas import Job

router = APIRouter(prefix="/v1", tags=["jobs"])


def _creator(principal: Principal, job: JobRow) -> bool:
    return principal.anonymous or principal.has_scope("admin") or job.owner == principal.id


def _may_cancel(principal: Principal, job: JobRow) -> bool:
    """Its creator or an admin; a build started for diagnoses (which others' diagnoses may share) only an admin."""
    if (job.params or {}).get("for_diagnosis"):
        return principal.anonymous or principal.has_scope("admin")
    return _creator(principal, job)


async def _visible(db: Database, principal: Principal, job_id: str) -> tuple[JobRow, JobRow | None]:
    """The job, for a key that may read it: ``read`` within its assets, or the key that created it."""
    job, waiting_on = await db.read(repo.get_job, job_id)
    if job is None:
        raise Problem(404, f"no job {job_id!r}")
    if not (principal.has_scope("read") or _creator(principal, job)):
        raise Problem(403, f"the key {principal.name!r} needs the 'read' scope, or to have started the job")
    principal.check_asset(job.asset_id)
    return job, waiting_on


@router.get(
    "/jobs/{job_id}", summary="a job's status and progress (read scope, or its creator)", responses=PROBLEM_RESPONSES
)
async def get_job(job_id: str, db: DatabaseDep, principal: AnyKey) -> Job:
    job, waiting_on = await _visible(db, principal, job_id)
    return Job.model_validate(job_document(job, waiting_on))


@router.delete("/jobs/{job_id}", summary="cancel a job (its creator or an admin key)", responses=PROBLEM_RESPONSES)
async def cancel_job(request: Request, db: DatabaseDep, job_id: str, runner: RunnerDep, principal: AnyKey) -> Job:
    job, _ = await _visible(db, principal, job_id)
    if not _may_cancel(principal, job):
        raise Problem(
            403,
            f"only the key that started job {job_id!r}, or an admin key, may cancel it (a template "
            "build started for diagnoses: an admin key)",
        )
    await runner.cancel(job_id)
    job, waiting_on = await _visible(db, principal, job_id)
    return Job.model_validate(job_document(job, waiting_on))
