"""Operations: ``/healthz``, ``/readyz``, ``/metrics`` and ``/problems/{slug}``."""

from __future__ import annotations

import asyncio
import json
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from sqlalchemy import text

from app.core.problems import PROBLEM_TYPES, Problem, problem_response
from app.persistence.blobs import LocalBlobStore, writable
from app.web.schemas import Health, ProblemDetail, ProblemType, Readiness

router = APIRouter(tags=["operations"])
_READINESS = ThreadPoolExecutor(max_workers=2, thread_name_prefix="readyz")


@router.get("/healthz", summary="the process serves")
async def healthz() -> Health:
    # on the event loop itself: no thread to wait for, whatever else runs
    return Health()


@router.get(
    "/readyz",
    response_model=Readiness,
    responses={
        503: {"model": ProblemDetail, "description": "a part is not usable: a problem document with `checks` naming it"}
    },
    summary="the database, template cache, record store, disk space and worker pool are usable",
)
async def readyz(request: Request) -> Any:
    # its own thread, so that the checks never queue behind request work on the shared executor
    loop = asyncio.get_running_loop()
    checks = await loop.run_in_executor(_READINESS, readiness, request.app)
    if all(v == "ok" for v in checks.values()):
        return Readiness(status="ready", checks=checks)
    failing = ", ".join(f"{k}: {v}" for k, v in checks.items() if v != "ok")
    response = problem_response(request, Problem(503, f"not ready: {failing}", slug="unavailable"))
    body = json.loads(bytes(response.body))
    body["checks"] = checks
    return JSONResponse(body, status_code=503, media_type="application/problem+json")


@router.get(
    "/metrics",
    summary="Prometheus text format",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}}},
)
def get_metrics(request: Request) -> Response:
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)


@router.get(
    "/problems/{slug}",
    summary="what a problem type means",
    responses={404: {"model": ProblemDetail, "description": "no such problem type"}},
)
def get_problem_type(slug: str) -> ProblemType:
    if slug not in PROBLEM_TYPES:
        raise Problem(404, f"no problem type {slug!r}")
    return ProblemType(type=f"/problems/{slug}", description=PROBLEM_TYPES[slug])


def readiness(app: FastAPI) -> dict[str, str]:
    """``ok`` or why not, for each part the service needs."""
    checks: dict[str, str] = {}
    try:
        with app.state.engine.connect() as connection:
            connection.execute(text("select 1"))
        checks["database"] = "ok"
    except Exception as exc:  # noqa: BLE001 - reported, not raised
        checks["database"] = f"unusable: {type(exc).__name__}"
    blobs = app.state.blobs
    if isinstance(blobs, LocalBlobStore):
        checks["template_cache"] = writable(blobs.root / "templates") or "ok"
        checks["record_store"] = writable(blobs.root / "records") or "ok"
    else:
        # records and banks in an object store: reachable, and the bucket there
        checks["template_cache"] = checks["record_store"] = blobs.problem() or "ok"
    runner = app.state.runner
    broken = runner.pool.broken
    saturated = runner.pool.saturated()
    checks["workers"] = (
        "broken"
        if broken
        else "starting (loading the compiled model)"
        if not runner.ready
        else f"saturated (a diagnosis has waited {saturated:.0f} s for a worker)"
        if saturated
        else "ok"
    )
    from app.core.diskspace import floor_problem

    low = floor_problem(app.state.settings, app.state.blobs)
    checks["disk"] = "ok" if low is None else f"low: {low}"
    keys = app.state.auth.usable()
    checks["keys"] = "ok" if keys is None else keys
    return checks
