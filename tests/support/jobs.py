"""Job rows written straight into a database for the dispatch's tests (no route, no runner)."""

from __future__ import annotations

from typing import Any

from app.persistence.db import JobRow
from app.persistence.jobrows import JobStatus, new_id


def add_job(sessions: Any, kind: str, **fields: Any) -> str:
    """A job row of ``kind`` (queued, owner ``key-1``, no attempt yet unless ``fields`` say otherwise); its id."""
    job_id = new_id("job")
    with sessions() as session:
        session.add(
            JobRow(
                id=job_id,
                kind=kind,
                status=fields.pop("status", JobStatus.QUEUED),
                progress=0.0,
                params=fields.pop("params", {}),
                owner=fields.pop("owner", "key-1"),
                attempts=fields.pop("attempts", 0),
                **fields,
            )
        )
        session.commit()
    return job_id


def job_row(sessions: Any, job_id: str) -> JobRow:
    """The job row as it stands (a fresh session)."""
    with sessions() as session:
        return session.get_one(JobRow, job_id)
