"""The service's middleware: the caller's key, rate and body limits before any body is read; request logs,
metrics and ids around every request."""

from __future__ import annotations

import asyncio
import logging
import re
import time
import uuid
from typing import Any

from fastapi import HTTPException, Request
from fastapi.responses import Response

from app.access.auth import Authenticator
from app.core import logs
from app.core.problems import Problem, problem_response
from app.core.settings import Settings

log = logging.getLogger("planetscope.http")

_REQUEST_ID = re.compile(r"^[A-Za-z0-9._:-]{1,128}$")
JSON_CONTENT = ("application/json", "application/problem+json")
#: the routes that read a body (POST); a POST elsewhere is left to the router's 405
BODY_ROUTES = ("/v1/diagnoses", "/v1/simulations", "/v1/templates", "/v1/kinematics")
#: POST routes with a path parameter that read a JSON body
JSON_BODY_ROUTE = re.compile(r"^/v1/diagnoses/[^/]+/corrections$")


class BodyTooLarge(HTTPException):
    """Raised from inside the body stream; FastAPI passes HTTPException through its body parsing untouched."""

    def __init__(self, limit: int):
        super().__init__(
            413,
            f"the body is over the limit of {limit} bytes "
            f"({limit / 2**20:.3g} MiB); see PLANETSCOPE_MAX_UPLOAD_MB / PLANETSCOPE_MAX_JSON_KB",
        )


class BodyTimeout(HTTPException):
    def __init__(self, idle_s: float):
        super().__init__(
            408,
            f"no part of the body arrived for {idle_s:g} s (PLANETSCOPE_BODY_IDLE_TIMEOUT_S); send it at a steady rate",
        )


def _upload_route(method: str, path: str) -> bool:
    return method == "POST" and path.rstrip("/") == "/v1/diagnoses"


class AccessMiddleware:
    """Pure ASGI, before any body is read: the caller's key and rate (``/v1``), then the body's size (by
    Content-Length, and while streaming) and content type."""

    def __init__(self, app: Any, settings: Settings, auth: Authenticator):
        self.app = app
        self.settings = settings
        self.auth = auth

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        method, path = scope["method"], scope["path"]
        upload = _upload_route(method, path)
        limit = self.settings.max_upload_bytes + 2**20 if upload else self.settings.max_json_bytes
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        problem = None
        if path.startswith("/v1/") or path == "/v1":
            # who asks is settled before the body is read: an unknown client cannot make us parse an upload
            try:
                principal = self.auth.admit(Request(scope), rate=self.auth.shared is None)
                if self.auth.shared is not None:  # several API nodes: the rate is the database's
                    await self.auth.take_shared(principal)
            except Problem as refused:
                problem = refused
        length = headers.get("content-length")
        if problem is None and length is not None:
            if not length.isdigit():
                problem = Problem(400, "Content-Length is not a number")
            elif int(length) > limit:
                problem = Problem(
                    413, f"the body is {int(length)} bytes, over the limit of {limit} bytes ({limit / 2**20:.3g} MiB)"
                )
        encoding = headers.get("content-encoding", "identity").strip().lower()
        if problem is None and method in ("POST", "PUT", "PATCH") and encoding not in ("", "identity"):
            # no compressed body on any route (a PUT's was read as it came, unzipped by nobody)
            problem = Problem(415, f"Content-Encoding {encoding!r} is not accepted; send the body uncompressed")
        if problem is None and method == "POST" and (path.rstrip("/") in BODY_ROUTES or JSON_BODY_ROUTE.match(path)):
            ctype = headers.get("content-type", "").split(";")[0].strip().lower()
            if upload and ctype != "multipart/form-data":
                problem = Problem(
                    415,
                    "POST /v1/diagnoses takes multipart/form-data with the fields record and "
                    f"metadata, not {ctype or 'no content type'}",
                )
            elif not upload and ctype not in JSON_CONTENT:
                problem = Problem(415, f"send application/json, not {ctype or 'no content type'}")
        if problem is not None:
            response = problem_response(Request(scope), problem)
            await response(scope, receive, send)
            return
        received = 0
        idle = self.settings.body_idle_timeout_s

        async def limited_receive() -> dict[str, Any]:
            nonlocal received
            try:
                # a client that trickles its body (slowloris) is cut off, not waited for
                message: dict[str, Any] = await asyncio.wait_for(receive(), idle)
            except TimeoutError:
                raise BodyTimeout(idle) from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, limited_receive, send)


def _route_template(request: Request) -> str:
    route = request.scope.get("route")
    return getattr(route, "path", None) or "unmatched"


async def observe(request: Request, call_next: Any) -> Response:
    incoming = request.headers.get("x-request-id", "")
    request_id = incoming if _REQUEST_ID.match(incoming) else uuid.uuid4().hex
    request.state.request_id = request_id
    token = logs.request_id.set(request_id)
    started = time.perf_counter()
    try:
        response: Response = await call_next(request)
    except Exception as exc:  # noqa: BLE001 - last line: never a stack trace to the client
        from app.core.diskspace import insufficient_storage, is_disk_full

        if is_disk_full(exc):  # a full disk is the operator's to fix, and the client's to retry: 507, not 500
            log.error("a write met a full disk")
            response = problem_response(request, insufficient_storage("a write met a full disk"))
        else:
            log.exception("unhandled error")
            response = problem_response(
                request, Problem(500, "the service failed on its side; quote the request id", slug="internal")
            )
    elapsed = time.perf_counter() - started
    route = _route_template(request)
    metrics = request.app.state.metrics
    metrics.requests.labels(route=route, method=request.method, status=str(response.status_code)).inc()
    metrics.latency.labels(route=route, method=request.method).observe(elapsed)
    response.headers["X-Request-ID"] = request_id
    principal = getattr(request.state, "principal", None)
    log.info(
        "request",
        extra={
            "method": request.method,
            "route": route,
            "status": response.status_code,
            "duration_ms": round(elapsed * 1e3, 2),
            "key": principal.name if principal else None,
            "key_id": principal.id if principal else None,
            "client": request.client.host if request.client else None,
        },
    )
    logs.request_id.reset(token)
    return response


class MethodsMiddleware:
    """HEAD on every GET route, OPTIONS on every route, and trailing-slash redirects that never name a host.

    - ``HEAD``: served as the GET (same status and headers, Content-Length included), the body dropped.
    - ``OPTIONS``: 204 with ``Allow`` listing the route's methods (HEAD and OPTIONS included); an unknown
      path is the router's 404.
    - A path with a trailing slash that only exists without it gets a 308 whose ``Location`` is the path alone
      (relative), never built from the ``Host`` header (Starlette's own redirect is turned off: it is).
    """

    def __init__(self, app: Any, routes: Any):
        self.app = app
        self.routes = routes  # a callable: the application's routes now

    def _allowed(self, scope: dict[str, Any], path: str) -> set[str] | None:
        from starlette.routing import Match

        methods: set[str] = set()
        found = False
        for route in _flat(self.routes()):
            probe = {**scope, "path": path, "method": "GET"}
            match, _ = route.matches(probe)
            if match == Match.NONE:
                probe["method"] = "POST"
                match, _ = route.matches(probe)
            if match != Match.NONE:
                found = True
                route_methods = getattr(route, "methods", None)
                methods |= set(route_methods) if route_methods else {"GET"}
        if not found:
            return None
        if "GET" in methods:
            methods.add("HEAD")
        return methods | {"OPTIONS"}

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path, method = scope["path"], scope["method"]
        if path != "/" and path.endswith("/") and self._allowed(scope, path) is None:
            bare = path.rstrip("/") or "/"
            if self._allowed(scope, bare) is not None:
                query = scope.get("query_string", b"").decode("latin-1")
                location = bare + (f"?{query}" if query else "")
                await send(
                    {
                        "type": "http.response.start",
                        "status": 308,
                        "headers": [(b"location", location.encode("latin-1")), (b"content-length", b"0")],
                    }
                )
                await send({"type": "http.response.body", "body": b""})
                return
        if method == "OPTIONS":
            allowed = self._allowed(scope, path)
            if allowed is not None:
                order = ["GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"]
                allow = ", ".join(sorted(allowed, key=lambda m: order.index(m) if m in order else 99))
                await send(
                    {
                        "type": "http.response.start",
                        "status": 204,
                        "headers": [(b"allow", allow.encode()), (b"cache-control", b"max-age=3600")],
                    }
                )
                await send({"type": "http.response.body", "body": b""})
                return
        if method == "HEAD":
            scope = {**scope, "method": "GET"}

            async def headless(message: dict[str, Any]) -> None:
                if message["type"] == "http.response.body":
                    if message.get("more_body", False):
                        return
                    message = {"type": "http.response.body", "body": b"", "more_body": False}
                await send(message)

            await self.app(scope, receive, headless)
            return
        await self.app(scope, receive, send)


def _flat(routes: Any) -> Any:
    """Every route, those of included routers too (FastAPI wraps them; ours are included without a prefix)."""
    for route in routes:
        inner = getattr(route, "original_router", None)
        if inner is not None:
            yield from _flat(inner.routes)
        else:
            yield route
