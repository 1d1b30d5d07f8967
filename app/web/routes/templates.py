"""Template sets of the simulator: ``/v1/templates``."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse

from app.core.problems import Problem, field_problem, input_problem
from app.persistence import repository as repo
from app.web.checks import check_budget, resolve_gearbox_field
from app.web.deps import DatabaseDep, ReadKey, RunnerDep, SettingsDep, SimulateKey
from app.web.documents import template_document
from app.web.routes.common import (
    ACCEPTED,
    PROBLEM_RESPONSES,
    decode_cursor,
    encode_cursor,
    quota_check,
    raise_failed,
)
from app.web.schemas import Accepted, TemplateRequest, TemplateSet, TemplateSetList
from model.errors import InputError

router = APIRouter(prefix="/v1", tags=["templates"])


@router.post(
    "/templates",
    status_code=201,
    response_model=TemplateSet,
    summary="build (or find) the template set of an operating point",
    responses={
        200: {"model": TemplateSet, "description": "the set existed"},
        **ACCEPTED,
        409: PROBLEM_RESPONSES[422] | {"description": "cancelled while the request waited"},
        **PROBLEM_RESPONSES,
    },
)
async def post_templates(
    request: Request,
    db: DatabaseDep,
    body: TemplateRequest,
    settings: SettingsDep,
    runner: RunnerDep,
    principal: SimulateKey,
) -> Any:
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TEMPLATE_TURNS, BankSpec

    gearbox = resolve_gearbox_field(body.gearbox, ("body",))
    duration = body.duration_s if body.duration_s is not None else template_duration(body.speed_rpm)
    if duration > settings.max_simulation_s:
        raise field_problem("duration_s", f"at most {settings.max_simulation_s:g} s", prefix=("body",))
    if duration * body.speed_rpm / 60.0 < TEMPLATE_TURNS - 1e-9:
        raise field_problem(
            "duration_s",
            f"the templates need at least {TEMPLATE_TURNS} carrier turns: "
            f"{60.0 * TEMPLATE_TURNS / body.speed_rpm:.1f} s at {body.speed_rpm:g} rpm",
            prefix=("body",),
        )
    try:
        spec = BankSpec.make(gearbox, body.speed_rpm, body.power_kw, body.fs_hz, duration, body.degrees_percent)
    except InputError as exc:
        raise input_problem(exc, prefix=("body",)) from None
    check_budget(
        gearbox, body.fs_hz, duration, settings, samples_field="duration_s", gearbox_field="gearbox", prefix=("body",)
    )
    existing, job = await db.write(
        repo.request_templates,
        principal.id,
        spec.key,
        spec.to_params(),
        quota_check(principal, settings.job_quota_per_key),
    )
    location = {"Location": f"/v1/templates/{spec.key}"}
    if existing is not None:
        return JSONResponse(
            TemplateSet.model_validate(template_document(existing)).model_dump(mode="json"), 200, location
        )
    if job is None:
        raise RuntimeError(f"request_templates gave neither the set {spec.key!r} nor its build")
    runner.wake()
    await runner.wait(job.id, settings.sync_budget_s)
    row = await db.read(repo.get_template_set, spec.key)
    if row is None:
        job_now, _ = await db.read(repo.get_job, job.id)
        if job_now is None:
            raise Problem(404, f"the build of template set {spec.key!r} was removed meanwhile; post again")
        if job_now.status in ("failed", "cancelled"):
            raise_failed(job_now.error)
        accepted = Accepted(job_id=job.id, template_set_id=spec.key, status_url=f"/v1/jobs/{job.id}")
        return JSONResponse(accepted.model_dump(exclude_none=True), 202, location)
    document = await asyncio.to_thread(template_document, row, request.app.state.template_cache)
    return JSONResponse(TemplateSet.model_validate(document).model_dump(mode="json"), 201, location)


@router.get(
    "/templates/{template_set_id}",
    summary="one template set with its features at each degree",
    responses=PROBLEM_RESPONSES,
)
async def get_template(
    request: Request, db: DatabaseDep, template_set_id: str, settings: SettingsDep, principal: ReadKey
) -> TemplateSet:
    row = await db.read(repo.get_template_set, template_set_id)
    if row is None:
        raise Problem(404, f"no template set {template_set_id!r}")
    document = await asyncio.to_thread(template_document, row, request.app.state.template_cache)
    return TemplateSet.model_validate(document)


@router.get(
    "/templates",
    summary="template sets, by gearbox (preset name or parameter hash) and speed",
    responses=PROBLEM_RESPONSES,
)
async def list_templates(
    db: DatabaseDep,
    principal: ReadKey,
    gearbox: Annotated[str | None, Query(max_length=64)] = None,
    speed_rpm: Annotated[
        float | None, Query(gt=0, le=200, description="within the reuse tolerance (±0.5 %) [rpm]")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    cursor: Annotated[str | None, Query(max_length=512)] = None,
) -> TemplateSetList:
    from model.diagnosis.templates import SPEED_REUSE_TOLERANCE

    after = decode_cursor(cursor).get("t") if cursor else None
    if cursor and not isinstance(after, str):
        raise field_problem("cursor", "not a cursor this service gave", prefix=("query",))
    speed_range = None
    if speed_rpm is not None:
        tolerance = 0.5 * SPEED_REUSE_TOLERANCE * speed_rpm
        speed_range = (speed_rpm - tolerance, speed_rpm + tolerance)
    rows, next_cursor = await db.read(repo.list_template_sets, gearbox, speed_range, limit, after)
    return TemplateSetList.model_validate(
        {
            "items": [template_document(r) for r in rows],
            "next_cursor": encode_cursor(next_cursor) if next_cursor else None,
        }
    )
