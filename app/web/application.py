"""The FastAPI application: lifespan (migrations, template index, worker pool), middleware, routers.

``create_app(settings)`` builds an app; ``app.web.application:app`` is one built from the
environment, for ``uvicorn app.web.application:app`` (``planetscope serve`` is the usual
way, and adds the loopback rule for a service without keys).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from typing import Any

from fastapi import FastAPI
from fastapi.routing import APIRoute
from sqlalchemy import func, select

from app.access.auth import Authenticator
from app.core import diskspace, logs, problems
from app.core.diskspace import DiskFloorMiddleware
from app.core.metrics import Metrics
from app.core.settings import Settings
from app.jobs import JobRunner, reindex_cache
from app.jobs.delivery import Deliverer
from app.persistence.blobs import RecordStore, blob_store, sweep_temporary, template_cache
from app.persistence.db import DiagnosisRow, JobRow, make_engine, migrate
from app.persistence.sessions import WriteSessions, make_sessionmaker
from app.web import console, openapi
from app.web.answers import PostAnswers
from app.web.middleware import AccessMiddleware, MethodsMiddleware, observe
from app.web.origin import OriginMiddleware
from app.web.routes import access, assets, diagnoses, gearboxes, jobs, operations, simulations, templates, webhooks
from app.web.schemas import ProblemDetail

log = logging.getLogger("planetscope.http")

API_VERSION = "1.0.0"
DESCRIPTION = """\
Planet-bearing outer-ring looseness diagnosis for wind-turbine planetary gearboxes, from a ring-gear
accelerometer record, matched against templates of an embedded joint dynamic simulator (planetary gear
train plus planet bearings with the looseness fault).

Post a record to `POST /v1/diagnoses`; read spectra, trends and the fleet; ask the simulator for
reference spectra and template sets. Errors are RFC 9457 problem documents. Every `/v1` route needs
`Authorization: Bearer <key>` unless the service runs without keys (loopback only).
"""
ROUTERS = (
    operations.router,
    access.router,
    diagnoses.router,
    assets.router,
    simulations.router,
    templates.router,
    gearboxes.router,
    jobs.router,
    webhooks.router,
)


def operation_id(route: APIRoute) -> str:
    """An operation's id is its function's name: ``post_diagnosis``, ``get_trend``, ``cancel_job``."""
    return route.name


@contextlib.asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Open the database (migrated), sweep interrupted writes, index the template cache, start the workers."""
    settings: Settings = app.state.settings
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    await asyncio.to_thread(migrate, settings.sqlalchemy_url)
    engine = make_engine(settings.sqlalchemy_url, idle_in_transaction_s=2 * settings.lease_s)
    sessionmaker = make_sessionmaker(engine)
    writer = WriteSessions(engine)
    app.state.engine, app.state.sessionmaker, app.state.writer = engine, sessionmaker, writer
    swept = await asyncio.to_thread(sweep_temporary, settings.data_dir)
    if swept:
        log.info("removed temporary files left by an interrupted write", extra={"files": swept})
    await asyncio.to_thread(sweep_records, writer, app.state.records, settings.orphan_grace_s)
    sweeper = asyncio.create_task(_sweep_records_every(writer, app.state.records, settings.orphan_grace_s))
    added = await asyncio.to_thread(reindex_cache, sessionmaker, app.state.template_cache)
    if added:
        log.info("indexed template banks found in the cache", extra={"banks": added})
    app.state.metrics.add_database_gauges(lambda: _counts(sessionmaker))
    app.state.metrics.add_asset_gauges(lambda: _asset_gauges(sessionmaker))
    app.state.metrics.add_delivery_gauges(lambda: _delivery_counts(sessionmaker))
    if settings.queue == "procrastinate":
        # several API nodes: each key's rate is one bucket in the database, not one per node
        from app.access.auth import SharedTokenBucket

        app.state.auth.shared = SharedTokenBucket(engine, settings.rate_limit_per_minute / 60.0, settings.rate_burst)
    # PLANETSCOPE_QUEUE=procrastinate: this node answers the API, `planetscope worker` processes run the jobs
    role = "api" if settings.queue == "procrastinate" else "local"
    runner = JobRunner(settings, writer, app.state.metrics, app.state.template_cache, role=role)
    app.state.runner = runner
    await runner.start()
    # notifications to their webhooks (app/jobs/delivery.py): every API node runs one; a lease gives each
    # delivery to one of them
    deliverer = Deliverer(settings, writer, runner.node, metrics=app.state.metrics)
    app.state.deliverer = deliverer
    await deliverer.start()
    fleet_ua = None
    if settings.opcua_url:
        # the fleet as an OPC UA address space for SCADA (app/web/opcua.py; the opcua extra)
        from app.web.opcua import FleetServer

        fleet_ua = FleetServer(settings, sessionmaker, app.state.auth)
        await fleet_ua.start()
    if app.state.auth.open:
        log.warning(
            "no API keys configured (PLANETSCOPE_API_KEYS_FILE unset): the /v1 routes are open and "
            "answer loopback clients only"
        )
    log.info(
        "service started",
        extra={
            "database": engine.url.render_as_string(hide_password=True),
            "data_dir": str(settings.data_dir),
            "workers": runner.workers,
            "queue": settings.queue,
            "node": runner.node,
        },
    )
    try:
        yield
    finally:
        sweeper.cancel()
        if fleet_ua is not None:
            await fleet_ua.stop()
        await deliverer.stop()
        await runner.stop()
        engine.dispose()
        log.info("service stopped; running jobs were put back in the queue")


#: how often the refused and orphan records are swept while the service runs [s]
RECORD_SWEEP_S = 600.0


def sweep_records(writer: Any, records: RecordStore, grace_s: float) -> None:
    """Delete the records no diagnosis keeps (app.persistence.repository.sweep_refused_records); logged, never
    raised."""
    from app.persistence.repository import sweep_refused_records

    try:
        with writer() as session:
            released, orphans = sweep_refused_records(session, records, grace_s)
    except Exception:  # noqa: BLE001 - a sweep that fails is tried again at the next one
        log.exception("the sweep of refused and orphan records failed")
        return
    if released or orphans:
        log.info("deleted records no diagnosis keeps", extra={"records": released, "files": orphans})


async def _sweep_records_every(writer: Any, records: RecordStore, grace_s: float) -> None:
    while True:
        await asyncio.sleep(RECORD_SWEEP_S)
        await asyncio.to_thread(sweep_records, writer, records, grace_s)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    app = FastAPI(
        title="planetscope",
        version=API_VERSION,
        description=DESCRIPTION,
        lifespan=lifespan,
        generate_unique_id_function=operation_id,
        # no Swagger UI or ReDoc page: FastAPI's load their scripts from a CDN (a floating version, no SRI, an
        # inline script, no CSP, frameable: in the console's origin they could read its key, and they break on
        # an offline plant network); the OpenAPI document itself is served at /openapi.json (docs/api.md)
        docs_url=None,
        redoc_url=None,
        responses={422: {"model": ProblemDetail, "description": "invalid request (problem document)"}},
    )
    app.state.settings = settings
    app.state.metrics = Metrics()
    app.state.auth = Authenticator(settings.api_keys_file, settings.rate_limit_per_minute, settings.rate_burst)
    # records, simulation outputs and template banks: the data directory, or the object store of
    # PLANETSCOPE_BLOB_URL (app/persistence/blobs.py)
    app.state.blobs = blob_store(settings)
    app.state.records = RecordStore(app.state.blobs, "records/")
    app.state.template_cache = template_cache(app.state.blobs)
    app.state.answers = PostAnswers()  # the repeat and refusal protocol's memories (app/web/answers.py)
    problems.install(app, known_failures=[diskspace.full_disk_problem])
    # innermost: after the key, a storing request is refused while the disk is below its floor (app/core/diskspace.py)
    app.add_middleware(DiskFloorMiddleware, settings=settings, blobs=app.state.blobs)
    # added first, so it runs inside `observe`: its 401/413/415 answers are logged and counted too
    app.add_middleware(AccessMiddleware, settings=settings, auth=app.state.auth)
    app.middleware("http")(observe)
    # outermost: HEAD is a GET to everything inside (the key, the logs), OPTIONS and slash redirects answer here
    app.add_middleware(MethodsMiddleware, routes=lambda: app.routes)
    # outermost of all: a Host the service is not reached by (DNS rebinding), and unsafe cross-site requests,
    # are refused on every route before anything else answers (app/web/origin.py)
    app.add_middleware(OriginMiddleware, settings=settings)
    app.router.redirect_slashes = False  # MethodsMiddleware redirects, without trusting the Host header
    for router in ROUTERS:
        app.include_router(router)
    console.install(app)  # the engineers' console (/console; / redirects there)
    app.openapi = lambda: openapi.customise(app)  # type: ignore[method-assign]
    return app


def _asset_gauges(sessionmaker: Any) -> list[Any]:
    from app.persistence.repository import asset_gauges

    try:
        with sessionmaker() as session:
            return asset_gauges(session)
    except Exception:  # noqa: BLE001 - a scrape never fails the service
        log.warning("the per-asset gauges could not be read", exc_info=True)
        return []


def _delivery_counts(sessionmaker: Any) -> dict[str, int]:
    from app.persistence.outbox import delivery_counts

    try:
        with sessionmaker() as session:
            return delivery_counts(session)
    except Exception:  # noqa: BLE001 - a scrape never fails the service
        return {}


def _counts(sessionmaker: Any) -> tuple[dict[str, int], dict[str, int]]:
    try:
        with sessionmaker() as session:
            diagnoses = {
                (state or status): n
                for status, state, n in session.execute(
                    select(DiagnosisRow.status, DiagnosisRow.state, func.count())
                    .where(DiagnosisRow.superseded_by.is_(None))  # a superseded diagnosis is no reading
                    .group_by(DiagnosisRow.status, DiagnosisRow.state)
                ).all()
            }
            jobs = dict(session.execute(select(JobRow.status, func.count()).group_by(JobRow.status)).all())
    except Exception:  # noqa: BLE001 - a scrape never fails the service
        return {}, {}
    return diagnoses, jobs


def _app_from_environment() -> FastAPI:
    settings = Settings()
    logs.configure(settings.log_level)
    return create_app(settings)


def __getattr__(name: str) -> Any:
    # ``uvicorn app.web.application:app``: built on first access, so importing this module has no side effects
    if name == "app":
        return _app_from_environment()
    raise AttributeError(name)
