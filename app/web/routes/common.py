"""What the routers share: content negotiation, cursors, list limits, the
job quota, and the documented error answers (a request's gearbox and cost checks: :mod:`app.web.checks`)."""

from __future__ import annotations

import base64
import json
from collections.abc import Callable
from typing import Any

from fastapi import Query, Request
from sqlalchemy.orm import Session

from app.access.auth import Principal
from app.core.problems import Problem, field_problem
from app.core.settings import Settings
from app.persistence.jobrows import quota_used
from app.web.schemas import ASSET_PATTERN, Accepted, ProblemDetail

PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": ProblemDetail, "description": text, "content": {"application/problem+json": {}}}
    for code, text in (
        (400, "malformed request"),
        (401, "no valid API key"),
        (403, "outside the key's scopes or assets"),
        (404, "not found"),
        (413, "body too large"),
        (415, "wrong content type"),
        (422, "invalid field (problem document naming it)"),
        (429, "over the key's rate or quota"),
        (503, "a part of the service is not usable now (e.g. the keys file)"),
    )
}
ACCEPTED: dict[int | str, dict[str, Any]] = {
    202: {"model": Accepted, "description": "accepted; the work goes on in a job"}
}
PNG_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {}}, "description": "JSON, or a PNG plot with Accept: image/png"}
}
ASSET_QUERY = Query(pattern=ASSET_PATTERN)


def _quality(accept: str, media: str) -> float:
    """The q of ``media`` in an Accept header: its exact entry, else ``type/*``, else ``*/*``, else 0."""
    kind = media.split("/")[0] + "/*"
    found: dict[str, float] = {}
    for part in accept.split(","):
        name, *params = part.strip().split(";")
        q = 1.0
        for param in params:
            key, _, value = param.strip().partition("=")
            if key.strip() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        found[name.strip().lower()] = q
    for candidate in (media, kind, "*/*"):
        if candidate in found:
            return found[candidate]
    return 0.0


def wants_png(request: Request) -> bool:
    """Content negotiation: a PNG plot when the Accept header prefers ``image/png``, JSON otherwise."""
    accept = request.headers.get("accept", "").strip()
    if not accept:
        return False
    q_json, q_png = _quality(accept, "application/json"), _quality(accept, "image/png")
    if q_json <= 0 and q_png <= 0:
        raise Problem(406, "this route answers application/json or image/png")
    return q_png > q_json


def encode_cursor(values: dict[str, Any]) -> str:
    return base64.urlsafe_b64encode(json.dumps(values, separators=(",", ":")).encode()).decode().rstrip("=")


def decode_cursor(cursor: str) -> dict[str, Any]:
    try:
        padded = cursor + "=" * (-len(cursor) % 4)
        value = json.loads(base64.urlsafe_b64decode(padded.encode()).decode())
        if not isinstance(value, dict):
            raise ValueError
        return value
    except (ValueError, UnicodeDecodeError):
        raise field_problem(
            "cursor", "not a cursor this service gave; pass next_cursor unchanged", prefix=("query",)
        ) from None


def list_limit(limit: int, settings: Settings) -> None:
    if limit > settings.max_list_limit:
        raise field_problem("limit", f"at most {settings.max_list_limit}", prefix=("query",))


def quota_check(principal: Principal, quota: int) -> Callable[[Session], None]:
    """A check, run in the transaction that creates a simulation or template job: a 429 over the key's quota."""

    def check(session: Session) -> None:
        if principal.anonymous or "admin" in principal.scopes:
            return
        active = quota_used(session, principal.id)
        if active >= quota:
            raise Problem(
                429,
                f"the key {principal.name!r} has {active} simulation/template jobs queued or running, "
                f"its quota (PLANETSCOPE_JOB_QUOTA_PER_KEY = {quota}); wait for one to finish",
                headers={"Retry-After": "10"},
            )

    return check


def raise_failed(error: dict[str, Any] | None, *, serve_other: bool = False) -> None:
    """A job that ended while the client waited, but not done (the rule of every POST that waits on a job):
    409 when it was cancelled; 422 naming the field when the model refused a parameter; otherwise (a worker
    died, an internal error) a 422 with its reason, or nothing when ``serve_other`` (the caller then serves the
    failed document with 201, as ``POST /v1/diagnoses`` does)."""
    error = error or {}
    if error.get("title") in ("cancelled", "templates cancelled"):
        raise Problem(409, "the job was cancelled while the request waited", slug="conflict")
    if error.get("field"):
        raise field_problem(str(error["field"]), str(error.get("detail") or error.get("title")), prefix=("body",))
    if not serve_other:
        raise Problem(422, f"the job failed: {error.get('detail') or error.get('title') or 'unknown reason'}")
