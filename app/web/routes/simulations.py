"""Reference spectra from the simulator: ``/v1/simulations`` and their signals."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse

from app.core.problems import Problem, field_problem, input_problem
from app.persistence import repository as repo
from app.persistence.db import SimulationRow
from app.web.checks import check_budget, resolve_gearbox_field
from app.web.database import Database
from app.web.deps import BlobsDep, DatabaseDep, ReadKey, RunnerDep, SettingsDep, SimulateKey
from app.web.documents import simulation_document
from app.web.routes.common import (
    ACCEPTED,
    PROBLEM_RESPONSES,
    quota_check,
    raise_failed,
)
from app.web.schemas import Accepted, Simulation, SimulationRequest
from model.errors import InputError
from model.io.writers import signal_pieces, signal_size

router = APIRouter(prefix="/v1", tags=["simulations"])


def _simulation(row: SimulationRow, blobs: Any) -> Simulation:
    return Simulation.model_validate(simulation_document(row, blobs))


@router.post(
    "/simulations",
    status_code=201,
    response_model=Simulation,
    summary="simulate a reference record with the joint model",
    responses={
        **ACCEPTED,
        409: PROBLEM_RESPONSES[422] | {"description": "cancelled while the request waited"},
        **PROBLEM_RESPONSES,
    },
)
async def post_simulation(
    request: Request,
    db: DatabaseDep,
    body: SimulationRequest,
    settings: SettingsDep,
    runner: RunnerDep,
    principal: SimulateKey,
) -> Any:
    from model.physics.simulation import check_sampling

    gearbox = resolve_gearbox_field(body.gearbox, ("body",))
    if body.duration_s > settings.max_simulation_s:
        raise field_problem(
            "duration_s", f"at most {settings.max_simulation_s:g} s (PLANETSCOPE_MAX_SIMULATION_S)", prefix=("body",)
        )
    if body.fault.planet > gearbox.gears.planets:
        raise field_problem("fault.planet", f"the gearbox has {gearbox.gears.planets} planets", prefix=("body",))
    try:
        check_sampling(gearbox, body.speed_rpm, body.fs_hz, body.duration_s)
    except InputError as exc:
        raise input_problem(exc, prefix=("body",)) from None
    # the cost is bounded before the job exists: samples x outputs (memory), steps x planets x rollers (time)
    check_budget(
        gearbox,
        body.fs_hz,
        body.duration_s,
        settings,
        samples_field="duration_s",
        gearbox_field="gearbox",
        prefix=("body",),
        outputs=body.outputs,
    )
    params = {**body.model_dump(mode="json"), "gearbox_resolved": gearbox.to_dict()}
    row = await db.write(
        repo.create_simulation,
        principal.id,
        params,
        quota_check(principal, settings.job_quota_per_key),
    )
    runner.wake()
    if row.job_id is not None:
        await runner.wait(row.job_id, settings.sync_budget_s)
    row = await _visible(db, row.id)
    location = {"Location": f"/v1/simulations/{row.id}"}
    if row.status == "pending":
        accepted = Accepted(job_id=row.job_id, simulation_id=row.id, status_url=f"/v1/jobs/{row.job_id}")
        return JSONResponse(accepted.model_dump(exclude_none=True), 202, location)
    if row.status == "failed":
        raise_failed(row.error, serve_other=True)
    simulation = await asyncio.to_thread(_simulation, row, request.app.state.blobs)
    return JSONResponse(simulation.model_dump(mode="json"), 201, location)


async def _visible(db: Database, simulation_id: str) -> SimulationRow:
    row = await db.read(repo.get_simulation, simulation_id)
    if row is None:
        raise Problem(404, f"no simulation {simulation_id!r}")
    return row


@router.get(
    "/simulations/{simulation_id}", summary="one simulation", response_model=Simulation, responses=PROBLEM_RESPONSES
)
async def get_simulation(
    simulation_id: str, settings: SettingsDep, db: DatabaseDep, blobs: BlobsDep, principal: ReadKey
) -> Response:
    row = await _visible(db, simulation_id)
    # read, validated and serialised in a thread: the event loop never holds a document
    return await asyncio.to_thread(_simulation_response, row, blobs)


def _simulation_response(row: SimulationRow, blobs: Any) -> Response:
    body = _simulation(row, blobs).model_dump_json().encode()
    return Response(body, media_type="application/json")


@router.get(
    "/simulations/{simulation_id}/signal",
    summary="the simulated ring-gear acceleration [m/s²] as csv (time_s, acceleration_m_s2), npy or wav",
    responses={
        200: {"content": {"text/csv": {}, "application/octet-stream": {}, "audio/wav": {}}},
        409: PROBLEM_RESPONSES[422] | {"description": "not done yet"},
        **PROBLEM_RESPONSES,
    },
)
async def get_signal(
    simulation_id: str,
    settings: SettingsDep,
    db: DatabaseDep,
    blobs: BlobsDep,
    principal: ReadKey,
    format: Annotated[str, Query(pattern="^(csv|npy|wav)$")] = "npy",
) -> Response:
    row = await _visible(db, simulation_id)
    if row.status != "done":
        raise Problem(409, f"the simulation is {row.status}", slug="conflict")
    return await asyncio.to_thread(_signal_response, row, blobs, format)


def _signal_response(row: SimulationRow, blobs: Any, format: str) -> Response:
    """The signal as a download: a file the worker wrote with the signal (npy, csv, wav), streamed; for a
    simulation stored before the worker wrote them, converted piece by piece from the memory-mapped .npy.
    Neither the event loop nor the server's memory holds a whole record. From an object store, the
    worker's object is streamed in pieces the same way."""
    name = f"{row.id}.{format}"
    headers = {"Content-Disposition": f'attachment; filename="{name}"'}
    media = {"npy": "application/octet-stream", "wav": "audio/wav", "csv": "text/csv"}[format]
    folder = blobs.local_path("simulations")
    if folder is None:
        size = blobs.size(f"simulations/{name}")
        if size is None:
            if format == "wav" and float(row.params["fs_hz"]) != int(float(row.params["fs_hz"])):
                raise field_problem("format", "a .wav needs a whole-number sampling rate", prefix=("query",))
            raise Problem(404, "the stored signal is gone")
        headers["Content-Length"] = str(size)
        return StreamingResponse(blobs.stream(f"simulations/{name}"), media_type=media, headers=headers)
    path = folder / f"{row.id}.npy"
    try:
        samples = np.load(path, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError):
        raise Problem(404, "the stored signal is gone") from None
    fs = float(row.params["fs_hz"])
    if format == "npy":
        return FileResponse(path, media_type="application/octet-stream", headers=headers)
    if format == "wav" and fs != int(fs):
        raise field_problem("format", "a .wav needs a whole-number sampling rate", prefix=("query",))
    made = folder / name  # written by the worker with the signal
    if made.is_file():
        return FileResponse(made, media_type="audio/wav" if format == "wav" else "text/csv", headers=headers)
    # a simulation stored before the worker wrote its downloads: converted piece by piece
    size = signal_size(int(samples.size), format)
    if size is not None:
        headers["Content-Length"] = str(size)
    media = "audio/wav" if format == "wav" else "text/csv"
    return StreamingResponse(signal_pieces(samples, fs, format), media_type=media, headers=headers)
