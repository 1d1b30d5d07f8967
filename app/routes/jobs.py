"""``/v1/jobs``: progress of the long work, and cancellation."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response

from app.auth import Principal, scope
from app.db import JobRow
from app.problems import Problem
from app.routes.common import PROBLEM_RESPONSES, in_db, json_response
from app.schemas import Job

router = APIRouter(prefix="/v1", tags=["jobs"])


def job_document(job: JobRow, waiting_on: JobRow | None) -> dict[str, Any]:
    progress = job.progress
    if waiting_on is not None and job.status == "running":
        # a diagnosis waiting on its templates advances with them
        progress = 0.05 + 0.9 * waiting_on.progress
    if job.status == "done":
        progress = 1.0
    return {"id": job.id, "kind": job.kind, "status": job.status, "progress": round(min(max(progress, 0.0), 1.0), 4),
            "result_url": job.result_url, "error": job.error, "created_at": job.created_at,
            "started_at": job.started_at, "finished_at": job.finished_at, "attempts": job.attempts,
            "waiting_for": waiting_on.id if waiting_on is not None else None}


def _load(session: Any, job_id: str) -> tuple[JobRow | None, JobRow | None]:
    job = session.get(JobRow, job_id)
    waiting_on = session.get(JobRow, job.depends_on) if job is not None and job.depends_on else None
    return job, waiting_on


def _creator(principal: Principal, job: JobRow) -> bool:
    return principal.anonymous or principal.has_scope("admin") or job.owner == principal.name


async def _visible(request: Request, principal: Principal, job_id: str) -> tuple[JobRow, JobRow | None]:
    """The job, for a key that may read it: ``read`` within its assets, or the key that created it."""
    job, waiting_on = await in_db(request, _load, job_id)
    if job is None:
        raise Problem(404, f"no job {job_id!r}")
    if not (principal.has_scope("read") or _creator(principal, job)):
        raise Problem(403, f"the key {principal.name!r} needs the 'read' scope, or to have started the job")
    principal.check_asset(job.asset_id)
    return job, waiting_on


@router.get("/jobs/{job_id}", response_model=Job, summary="a job's status and progress (read scope, or its creator)",
            responses=PROBLEM_RESPONSES)
async def get_job(request: Request, job_id: str, principal: Principal = scope(None)) -> Response:
    job, waiting_on = await _visible(request, principal, job_id)
    return json_response(job_document(job, waiting_on))


@router.delete("/jobs/{job_id}", response_model=Job, summary="cancel a job (its creator or an admin key)",
               responses=PROBLEM_RESPONSES)
async def cancel_job(request: Request, job_id: str, principal: Principal = scope(None)) -> Response:
    job, _ = await _visible(request, principal, job_id)
    if not _creator(principal, job):
        raise Problem(403, f"only the key that started job {job_id!r}, or an admin key, may cancel it")
    await request.app.state.runner.cancel(job_id)
    job, waiting_on = await in_db(request, _load, job_id)
    return json_response(job_document(job, waiting_on))
