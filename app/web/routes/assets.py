"""The fleet (``/v1/assets``), the recent trends of many turbines at once (``/v1/assets/trends``), one turbine's
trend (``/v1/assets/{asset_id}/trend``) and its baseline."""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import re
from typing import Annotated, Any, get_args

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import Response
from pydantic import StringConstraints

from app.access.auth import Principal
from app.core.problems import Problem, field_problem
from app.core.times import ServiceTime, in_the_future, in_utc
from app.jobs.baselines import BaselineProblem, baseline_document, make_baseline
from app.persistence import conditions
from app.persistence import repository as repo
from app.web.deps import AnyKey, DatabaseDep, ReadKey, SettingsDep
from app.web.documents import (
    asset_summary,
    condition_document,
    event_document,
    recent_point,
    trend_condition,
    trend_point,
)
from app.web.routes.common import (
    PNG_RESPONSE,
    PROBLEM_RESPONSES,
    decode_cursor,
    encode_cursor,
    list_limit,
    wants_png,
)
from app.web.schemas import (
    ASSET_PATTERN,
    AssetCondition,
    AssetEvent,
    AssetEventList,
    AssetEventRequest,
    AssetList,
    Baseline,
    BaselineRequest,
    CauseName,
    FleetSort,
    FleetState,
    RecentTrends,
    Trend,
)

router = APIRouter(prefix="/v1", tags=["assets"])


@router.get(
    "/assets/{asset_id}/trend",
    response_model=Trend,
    summary="severity and key features of one turbine over time (oldest first)",
    responses={
        **PNG_RESPONSE,
        406: PROBLEM_RESPONSES[422] | {"description": "neither JSON nor PNG accepted"},
        **PROBLEM_RESPONSES,
    },
)
async def get_trend(
    request: Request,
    db: DatabaseDep,
    asset_id: str,
    principal: ReadKey,
    since: Annotated[ServiceTime | None, Query()] = None,
    until: Annotated[ServiceTime | None, Query()] = None,
    limit: Annotated[int, Query(ge=1, le=5000, description="the newest this many points")] = 500,
) -> Any:
    principal.check_asset(asset_id)
    png = wants_png(request)
    rows = await db.read(repo.trend_rows, asset_id, since, until, limit)
    base = await db.read(repo.get_baseline, asset_id)
    asset = await db.read(repo.get_asset, asset_id)
    events = await db.read(repo.list_events, asset_id, since, until, 1000)
    points = [trend_point(row) for row in rows]
    if not points and not png:
        raise Problem(404, f"no diagnoses of asset {asset_id!r}")
    baseline = (
        {"id": base.id, "created_at": base.created_at, "classes": sorted(base.classes)} if base is not None else None
    )
    condition = trend_condition(asset.condition if asset is not None else None)
    marks = [{"type": e.type, "at": e.at} for e in sorted(events, key=lambda e: e.at)]
    if png:
        from app.web.plots import render_trend_png

        image = await asyncio.to_thread(
            render_trend_png, points, asset_id=asset_id, baseline=baseline, condition=condition, events=marks
        )
        return Response(image, media_type="image/png")
    return Trend.model_validate(
        {"asset_id": asset_id, "points": points, "baseline": baseline, "condition": condition, "events": marks}
    )


#: the most assets of one ``GET /v1/assets/trends`` (its URL stays under 8 KiB: 100 ids of 64 characters)
MAX_TREND_ASSETS = 100
#: the cursor's value types, by sort key (a datetime travels as its ISO form)
_CURSOR_TYPES: dict[str, tuple[type, ...]] = {
    "state": (int,),
    "degree": (int, float),
    "asset_id": (str,),
    "latest_measured_at": (str,),
    "diagnoses": (int,),
    "cause": (str,),
    "condition": (int,),
}


def _fleet_after(cursor: str, sort: str) -> list[Any]:
    """The sort values a ``GET /v1/assets`` cursor carries; a 422 naming ``cursor`` unless this service gave it
    for the same sort."""
    raw = decode_cursor(cursor)
    names = list(dict.fromkeys([sort.lstrip("-"), "state", "degree", "asset_id"]))
    values: Any = raw.get("k")
    if raw.get("s") != sort:
        given = raw.get("s")
        raise field_problem("cursor", f"given for the sort {given!r}, not {sort!r}; start again", prefix=("query",))
    not_ours = field_problem("cursor", "not a cursor this service gave; pass next_cursor unchanged", prefix=("query",))
    if not isinstance(values, list) or len(values) != len(names):
        raise not_ours
    out: list[Any] = []
    for name, given in zip(names, values, strict=True):
        if isinstance(given, bool) or not isinstance(given, _CURSOR_TYPES[name]):
            raise not_ours
        value: Any = given  # one of the sort's JSON types
        if isinstance(value, (int, float)) and not (math.isfinite(value) and abs(value) <= 2**53):
            raise not_ours
        if (name == "asset_id" and not re.fullmatch(ASSET_PATTERN, value)) or (
            name == "cause" and value not in ("", *get_args(CauseName))
        ):
            raise not_ours
        if name == "latest_measured_at":
            try:
                value = in_utc(dt.datetime.fromisoformat(value))
            except ValueError:
                value = None
            if value is None:
                raise not_ours
        out.append(float(value) if name == "degree" else value)
    return out


@router.get(
    "/assets",
    summary="the fleet: each asset's latest state, degree and cause; filtered, sorted and paged, with counts per state",
    responses=PROBLEM_RESPONSES,
)
async def list_assets(
    db: DatabaseDep,
    settings: SettingsDep,
    principal: ReadKey,
    state: Annotated[
        list[FleetState] | None,
        Query(max_length=6, description="only assets in these states (repeat for several)"),
    ] = None,
    cause: Annotated[
        list[CauseName] | None,
        Query(max_length=5, description="only assets whose latest diagnosis has this most probable cause"),
    ] = None,
    min_degree_percent: Annotated[
        float | None,
        Query(ge=-100, le=100, allow_inf_nan=False, description="only assets with a degree at or above this [%]"),
    ] = None,
    asset_prefix: Annotated[
        str | None,
        Query(
            min_length=1,
            max_length=64,
            pattern=r"^[A-Za-z0-9._-]+$",
            description="only assets whose id begins with this, in any letter case",
        ),
    ] = None,
    sort: Annotated[
        FleetSort,
        Query(
            description="the order: a key, ascending, or `-` and the key, descending; ties go to the most severe "
            "state, the highest degree, then the asset id. The default puts an alarm on top"
        ),
    ] = "-state",
    limit: Annotated[int, Query(ge=1)] = 100,
    cursor: Annotated[str | None, Query(max_length=512)] = None,
) -> AssetList:
    list_limit(limit, settings)
    after = _fleet_after(cursor, sort) if cursor else None
    where = repo.FleetFilter(
        assets=principal.assets,
        states=tuple(dict.fromkeys(state)) if state else None,
        causes=tuple(dict.fromkeys(cause)) if cause else None,
        min_degree_percent=min_degree_percent,
        asset_prefix=asset_prefix,
    )
    rows, next_cursor, counts = await db.read(repo.fleet_with_counts, where, sort, limit, after)
    total = sum(n for name, n in counts.items() if where.states is None or name in where.states)
    return AssetList.model_validate(
        {
            "items": [asset_summary(row, baseline) for row, baseline in rows],
            "next_cursor": encode_cursor(next_cursor) if next_cursor else None,
            "total": total,
            "counts": counts,
        }
    )


@router.get(
    "/assets/trends",
    response_model=RecentTrends,
    summary="the newest points of several assets' trends in one request (the fleet's sparklines)",
    responses=PROBLEM_RESPONSES,
)
async def get_recent_trends(
    db: DatabaseDep,
    principal: ReadKey,
    asset_id: Annotated[
        list[Annotated[str, StringConstraints(pattern=ASSET_PATTERN)]],
        Query(min_length=1, max_length=MAX_TREND_ASSETS, description="the assets (repeat: `asset_id=A&asset_id=B`)"),
    ],
    limit: Annotated[int, Query(ge=1, le=100, description="the newest this many points of each asset")] = 30,
) -> Any:
    assets = list(dict.fromkeys(asset_id))
    for asset in assets:
        principal.check_asset(asset)
    trends = await db.read(repo.recent_trends, assets, limit)
    return RecentTrends.model_validate(
        {"items": [{"asset_id": asset, "points": [recent_point(row) for row in trends[asset]]} for asset in assets]}
    )


# ------------------------------------------------------------------ baselines
def _may_change_asset(principal: Principal, asset_id: str, what: str) -> None:
    """Setting or clearing a baseline, recording an event: an admin key, or an ingest key granted the asset."""
    principal.check_asset(asset_id)
    if not (principal.has_scope("admin") or principal.has_scope("ingest")):
        raise Problem(
            403, f"the key {principal.name!r} needs the 'ingest' scope on {asset_id!r} (or 'admin') to {what}"
        )


def _baseline_problem(exc: BaselineProblem) -> Problem:
    errors = [{"loc": ["body", "diagnosis_ids"], "msg": exc.message}]
    errors += [{"loc": ["body", "diagnosis_ids", d], "msg": "cannot serve in this baseline"} for d in exc.diagnosis_ids]
    return Problem(422, f"diagnosis_ids: {exc.message}", errors=errors)


@router.put(
    "/assets/{asset_id}/baseline",
    status_code=201,
    response_model=Baseline,
    summary="set the asset's own healthy baseline from its done diagnoses (admin, or ingest on the asset)",
    responses=PROBLEM_RESPONSES,
)
async def put_baseline(db: DatabaseDep, asset_id: str, body: BaselineRequest, principal: AnyKey) -> Any:
    _may_change_asset(principal, asset_id, "set its baseline")
    by_ids = body.diagnosis_ids is not None
    if by_ids == (body.since is not None or body.until is not None):
        raise field_problem(
            "diagnosis_ids",
            "give either diagnosis_ids or a period (since, until), not both or neither",
            prefix=("body",),
        )
    selection = (
        {"diagnosis_ids": body.diagnosis_ids}
        if by_ids
        else {
            "since": body.since.isoformat() if body.since else None,
            "until": body.until.isoformat() if body.until else None,
        }
    )
    rows = await db.read(repo.baseline_candidates, asset_id, body.diagnosis_ids, body.since, body.until)
    try:
        row = await asyncio.to_thread(make_baseline, rows, asset_id, selection, principal.name, body.diagnosis_ids)
    except BaselineProblem as exc:
        raise _baseline_problem(exc) from None
    row = await db.write(repo.put_baseline, row)
    return Baseline.model_validate(baseline_document(row, rows))


@router.get(
    "/assets/{asset_id}/baseline",
    summary="the asset's baseline and the records it rests on",
    responses=PROBLEM_RESPONSES,
)
async def get_baseline(db: DatabaseDep, asset_id: str, principal: ReadKey) -> Baseline:
    principal.check_asset(asset_id)
    row = await db.read(repo.get_baseline, asset_id)
    if row is None:
        raise Problem(404, f"asset {asset_id!r} has no baseline")
    records = await db.read(repo.baseline_candidates, asset_id, list(row.diagnosis_ids), None, None)
    return Baseline.model_validate(baseline_document(row, records))


@router.delete(
    "/assets/{asset_id}/baseline",
    status_code=204,
    response_class=Response,
    summary="remove the asset's baseline (admin, or ingest on the asset)",
    responses=PROBLEM_RESPONSES,
)
async def delete_baseline(db: DatabaseDep, asset_id: str, principal: AnyKey) -> Response:
    _may_change_asset(principal, asset_id, "set its baseline")
    if not await db.write(repo.delete_baseline, asset_id):
        raise Problem(404, f"asset {asset_id!r} has no baseline")
    return Response(status_code=204)


# ------------------------------------------------------------------ condition
@router.get(
    "/assets/{asset_id}/condition",
    response_model=AssetCondition,
    summary="the asset's condition fused over its records: state, degree and interval, growth, projected alarm",
    responses=PROBLEM_RESPONSES,
)
async def get_condition(db: DatabaseDep, asset_id: str, principal: ReadKey) -> Any:
    principal.check_asset(asset_id)
    row = await db.read(repo.get_asset, asset_id)
    if row is None:
        raise Problem(404, f"no diagnoses of asset {asset_id!r}")
    doc = row.condition
    pending = await db.read(conditions.reanalyses_pending, asset_id)
    if doc is None or (doc.get("reanalysis_pending") and not pending):
        # never computed, or left waiting for re-analyses that have all ended without computing it (one ended on
        # a node of a version before the deferral): computed from what is stored now
        doc = await db.read(conditions.compute, asset_id)
    return AssetCondition.model_validate(condition_document(asset_id, {**doc, "reanalysis_pending": pending}))


# ------------------------------------------------------------------ events
@router.post(
    "/assets/{asset_id}/events",
    status_code=201,
    response_model=AssetEvent,
    summary="record what was done to the asset: maintenance, a replaced bearing or sensor (admin, or ingest on it)",
    responses={
        200: {"model": AssetEvent, "description": "the same event, recorded before"},
        409: PROBLEM_RESPONSES[422] | {"description": "the same event is recorded with another note"},
        **PROBLEM_RESPONSES,
    },
)
async def post_event(
    response: Response,
    db: DatabaseDep,
    settings: SettingsDep,
    asset_id: Annotated[str, Path(pattern=ASSET_PATTERN)],
    body: AssetEventRequest,
    principal: AnyKey,
) -> AssetEvent:
    """Record an event of the asset; the same asset, type and time is the same event (200 when repeated)."""
    _may_change_asset(principal, asset_id, "record its events")
    late = in_the_future(body.at, settings.clock_skew_s)
    if late is not None:
        raise field_problem("at", late, prefix=("body",))
    try:
        row, created = await db.write(repo.add_event, asset_id, body.type, body.at, body.note, principal.name)
    except repo.EventConflict as exc:
        raise Problem(
            409,
            f"a {body.type} event of {asset_id!r} at {body.at.isoformat()} is recorded already ({exc.existing.id}) "
            "with another note; an event is its asset, type and time",
            slug="conflict",
        ) from None
    if not created:
        response.status_code = 200
    response.headers["Location"] = f"/v1/assets/{asset_id}/events"
    return AssetEvent.model_validate(event_document(row))


@router.get(
    "/assets/{asset_id}/events",
    summary="the asset's events, newest first",
    response_model=AssetEventList,
    responses=PROBLEM_RESPONSES,
)
async def list_events(
    db: DatabaseDep,
    settings: SettingsDep,
    asset_id: Annotated[str, Path(pattern=ASSET_PATTERN)],
    principal: ReadKey,
    since: Annotated[ServiceTime | None, Query(description="at or after (ISO 8601 with zone)")] = None,
    until: Annotated[ServiceTime | None, Query(description="before (ISO 8601 with zone)")] = None,
    limit: Annotated[int, Query(ge=1, description="at most this many (at most PLANETSCOPE_MAX_LIST_LIMIT)")] = 100,
) -> AssetEventList:
    principal.check_asset(asset_id)
    list_limit(limit, settings)
    rows = await db.read(repo.list_events, asset_id, since, until, limit)
    return AssetEventList(items=[AssetEvent.model_validate(event_document(r)) for r in rows])
