"""RFC 9457 problem documents for every error the service answers.

Each problem has a ``type`` URI under ``/problems/<slug>`` (served, with its
description, by ``GET /problems/{slug}``), a ``title``, the HTTP ``status``, a
``detail`` that says what to change, and for validation failures ``errors``: a
list of ``{loc, msg}``. No stack trace or exception text of the server's ever
reaches a client.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterable
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from model.errors import InputError

log = logging.getLogger("planetscope.http")

PROBLEM_TYPES: dict[str, str] = {
    "invalid-request": "A field of the request is missing or out of its range; `errors` names each one.",
    "invalid-record": "The uploaded record cannot be read or analysed; `errors` names the field to fix.",
    "unauthorized": "The request has no API key, or one that is not valid. Send `Authorization: Bearer <key>`.",
    "forbidden": "The key is valid but lacks the scope the route needs, or is not granted the asset.",
    "cross-site": "A browser sent a request that changes something from a page of another site; only the "
    "service's own pages (and clients that are not browsers) may.",
    "misdirected": "The request's Host is not a name this service is reached by (PLANETSCOPE_ALLOWED_HOSTS).",
    "not-found": "No such resource (or route).",
    "method-not-allowed": "The route exists but not with this method.",
    "conflict": "The request conflicts with what is stored, e.g. an Idempotency-Key reused with another record.",
    "idempotency-key-reused": "An Idempotency-Key was sent again with another request (the same record with other "
    "metadata): a retry must repeat its first request exactly; use a new key for a new request.",
    "request-timeout": "The request body stopped arriving; send it at a steady rate.",
    "payload-too-large": "The body is larger than the service accepts; the limit is in `detail`.",
    "unsupported-media-type": "The body's content type is not one this route reads.",
    "not-acceptable": "The route cannot answer in the media type the Accept header asks for.",
    "too-many-requests": "The key sent more requests, or started more jobs, than its quota; wait `Retry-After` s.",
    "unavailable": "A part of the service the route needs is not usable now; retry later.",
    "insufficient-storage": "The service's disk is below its free-space floor (PLANETSCOPE_MIN_FREE_MB) or full: "
    "nothing was stored; retry after `Retry-After` s.",
    "internal": "The service failed on its side; the request id identifies it in the logs.",
}

_SLUG_BY_STATUS = {
    400: "invalid-request",
    401: "unauthorized",
    403: "forbidden",
    404: "not-found",
    405: "method-not-allowed",
    406: "not-acceptable",
    408: "request-timeout",
    409: "conflict",
    413: "payload-too-large",
    415: "unsupported-media-type",
    422: "invalid-request",
    429: "too-many-requests",
    503: "unavailable",
    507: "insufficient-storage",
}
_TITLES = {
    400: "Bad request",
    401: "Unauthorized",
    403: "Forbidden",
    404: "Not found",
    405: "Method not allowed",
    406: "Not acceptable",
    408: "Request timeout",
    409: "Conflict",
    413: "Payload too large",
    415: "Unsupported media type",
    421: "Misdirected request",
    422: "Invalid request",
    429: "Too many requests",
    500: "Internal error",
    503: "Service unavailable",
    507: "Insufficient storage",
}


class Problem(Exception):
    """Raise to answer with a problem document."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        slug: str | None = None,
        title: str | None = None,
        errors: Iterable[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
    ):
        super().__init__(detail)
        self.status = status
        self.detail = detail
        self.slug = slug or _SLUG_BY_STATUS.get(status, "internal")
        self.title = title or _TITLES.get(status, "Error")
        self.errors = list(errors) if errors is not None else None
        self.headers = headers or {}


def field_problem(
    field: str, message: str, *, status: int = 422, slug: str = "invalid-request", prefix: tuple[Any, ...] = ()
) -> Problem:
    """A validation problem naming one field (dotted names become a loc list)."""
    loc = [*prefix, *[int(p) if p.isdigit() else p for p in str(field).split(".")]]
    return Problem(status, f"{field}: {message}", slug=slug, errors=[{"loc": loc, "msg": message}])


def input_problem(exc: InputError, *, prefix: tuple[Any, ...] = (), slug: str = "invalid-request") -> Problem:
    return field_problem(exc.field, exc.message, prefix=prefix, slug=slug)


def problem_response(request: Request | None, problem: Problem) -> JSONResponse:
    body: dict[str, Any] = {
        "type": f"/problems/{problem.slug}",
        "title": problem.title,
        "status": problem.status,
        "detail": problem.detail,
    }
    if problem.errors is not None:
        body["errors"] = problem.errors
    if request is not None:
        body["instance"] = request.url.path
        request_id = getattr(request.state, "request_id", None)
        if request_id:
            body["request_id"] = request_id
    return JSONResponse(
        body, status_code=problem.status, headers=problem.headers, media_type="application/problem+json"
    )


#: the multipart parser's answer to a text part over its limit (a record sent without a filename is a text part)
_PART_TOO_LARGE = "Part exceeded maximum size"
FILE_PART_HINT = (
    'send the record as a file part, with a filename (Content-Disposition: form-data; name="record"; '
    'filename="r.npy"); a part without a filename is a text field'
)


def _message(error: dict[str, Any]) -> str:
    loc = tuple(error.get("loc", ()))
    if loc[-1:] == ("record",) and "UploadFile" in str(error.get("msg", "")):
        return FILE_PART_HINT
    return str(error.get("msg", "invalid"))


def _loc(item: Any) -> list[Any]:
    return [p if isinstance(p, (int, str)) else str(p) for p in item]


def install(app: Any, known_failures: Iterable[Callable[[BaseException], Problem | None]] = ()) -> None:
    """Answer every error with a problem document. ``known_failures`` turn an unhandled exception they recognise
    into its problem (a full disk is 507: :func:`app.core.diskspace.full_disk_problem`), logged as an error
    without a traceback; any other is a 500 with the traceback in the log."""
    known_failures = tuple(known_failures)

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return problem_response(request, exc)

    @app.exception_handler(InputError)
    async def _input(request: Request, exc: InputError) -> JSONResponse:
        return problem_response(request, input_problem(exc, prefix=("body",)))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"loc": _loc(e.get("loc", ())), "msg": _message(e)} for e in exc.errors()]
        named = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors[:5])
        return problem_response(request, Problem(422, named or "the request is not valid", errors=errors))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no route {request.url.path}; see /openapi.json"
        if exc.status_code == 405:
            detail = f"{request.method} is not allowed on {request.url.path}"
        if exc.status_code == 400 and detail.startswith(_PART_TOO_LARGE):
            return problem_response(
                request,
                Problem(
                    400,
                    f"a form field is over 1 MiB: the metadata is at most 1 MiB, "
                    f"and the record must be a file part; {FILE_PART_HINT}",
                    errors=[{"loc": ["body"], "msg": FILE_PART_HINT}],
                ),
            )
        return problem_response(request, Problem(exc.status_code, detail, headers=getattr(exc, "headers", None)))

    @app.exception_handler(RecursionError)
    async def _deep(request: Request, exc: RecursionError) -> JSONResponse:
        return problem_response(request, Problem(400, "the JSON is nested too deeply"))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        for known in known_failures:
            problem = known(exc)
            if problem is not None:
                log.error(problem.detail, extra={"path": request.url.path})
                return problem_response(request, problem)
        log.exception("unhandled error", extra={"path": request.url.path})
        return problem_response(
            request, Problem(500, "the service failed on its side; quote the request id", slug="internal")
        )
