"""Records in, diagnoses out: ``POST /v1/diagnoses``, reading them, and their spectra."""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import re
import time
import unicodedata
from concurrent.futures.process import BrokenProcessPool
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, File, Form, Header, Query, Request, UploadFile
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse

from app.access.auth import Principal
from app.core.problems import Problem, field_problem, input_problem
from app.core.times import ServiceTime
from app.jobs import tasks
from app.persistence import repository as repo
from app.persistence.db import DiagnosisRow
from app.web import corrections, ingest
from app.web.deps import IngestKey, ReadKey, RunnerDep, SettingsDep
from app.web.documents import diagnosis_document, spectrum_lines
from app.web.routes.common import (
    ASSET_QUERY,
    PNG_RESPONSE,
    PROBLEM_RESPONSES,
    decode_cursor,
    encode_cursor,
    in_db,
    in_utc,
    list_limit,
    wants_png,
)
from app.web.schemas import Accepted, Diagnosis, DiagnosisCorrection, DiagnosisList, DiagnosisMetadata, Spectrum
from model.errors import InputError

router = APIRouter(prefix="/v1", tags=["diagnoses"])

IDEMPOTENCY_KEY_MAX = 255
MAX_ACCELERATION_M_S2 = ingest.MAX_ACCELERATION_M_S2
SPECTRUM_MAX_POINTS = 20000


def _parse_metadata(raw: str, format_field: str | None, channel_field: str | None) -> DiagnosisMetadata:
    try:
        value = json.loads(raw)
    except RecursionError:
        raise field_problem("metadata", "the JSON is nested too deeply", prefix=("body",)) from None
    except (ValueError, TypeError) as exc:
        raise field_problem("metadata", f"must be a JSON object: {exc}", prefix=("body",)) from None
    if not isinstance(value, dict):
        raise field_problem("metadata", "must be a JSON object with asset_id and measured_at", prefix=("body",))
    if format_field:
        value.setdefault("format", format_field)
    if channel_field:
        value.setdefault("channel", channel_field)
    return ingest.validate_metadata(value)


async def load_visible(request: Request, principal: Principal, diagnosis_id: str) -> DiagnosisRow:
    """The diagnosis, for a key granted its asset; 404 / 403 otherwise."""
    row = await in_db(request, repo.get_diagnosis, diagnosis_id)
    if row is None:
        raise Problem(404, f"no diagnosis {diagnosis_id!r}")
    principal.check_asset(row.asset_id)
    return row


def _repeat_or_conflict(session: Any, owner: str, idempotency_key: str | None, dedup: str) -> DiagnosisRow | None:
    try:
        return repo.find_repeat(session, owner, idempotency_key, dedup)
    except repo.IdempotencyConflict:
        raise Problem(
            409,
            "this Idempotency-Key was used for another record (asset, measured_at or content differ); "
            "use a new key for a new record",
            slug="conflict",
        ) from None


def _same_request(row: DiagnosisRow, owner: str, idempotency_key: str | None, stored_meta: dict[str, Any]) -> None:
    """A post under an Idempotency-Key that an earlier post used is a retry of it: the same record (checked by
    the dedup key) and the same metadata. Other metadata under the same key is the IETF Idempotency-Key
    draft's 422 (the key reused with another payload), never the first post's answer to other metadata."""
    if idempotency_key is None or row.idempotency_key != idempotency_key or row.idempotency_owner != owner:
        return
    first = row.request_metadata or {}
    fresh = json.loads(json.dumps(stored_meta))
    differ = sorted(k for k, v in fresh.items() if k != "filename" and first.get(k) != v)
    if differ:
        named = ", ".join(f"metadata.{k}" for k in differ[:6])
        raise Problem(
            422,
            f"this Idempotency-Key was used for the same record with other metadata ({named} differ): a retry "
            "must repeat its request exactly. Use a new Idempotency-Key for a new request",
            slug="idempotency-key-reused",
            errors=[{"loc": ["header", "Idempotency-Key"], "msg": f"first used with other {named}"}],
        )


def _accept(session: Any, **kwargs: Any) -> tuple[DiagnosisRow, bool]:
    try:
        return repo.accept_diagnosis(session, **kwargs)
    except repo.IdempotencyConflict:
        raise Problem(
            409, "this Idempotency-Key was used for another record; use a new key for a new record", slug="conflict"
        ) from None


def _diagnosis(row: DiagnosisRow) -> Diagnosis:
    return Diagnosis.model_validate(diagnosis_document(row))


# ------------------------------------------------------------------ POST /v1/diagnoses
@router.post(
    "/diagnoses",
    status_code=201,
    response_model=Diagnosis,
    summary="post a ring-gear record for diagnosis",
    responses={
        200: {"model": Diagnosis, "description": "a repeat of an earlier post: the first diagnosis"},
        202: {"model": Accepted, "description": "accepted; the templates are being made in a job"},
        409: PROBLEM_RESPONSES[422] | {"description": "Idempotency-Key reused with another record"},
        **PROBLEM_RESPONSES,
    },
)
async def post_diagnosis(
    request: Request,
    response: Response,
    settings: SettingsDep,
    runner: RunnerDep,
    principal: IngestKey,
    record: Annotated[UploadFile, File(description="the record file: csv, npy, wav, f32le, json, uff or tdms")],
    metadata: Annotated[
        str,
        Form(
            description="JSON object: asset_id, measured_at, fs_hz, units, speed_rpm, "
            "power_kw, gearbox, sensor_angle_deg (see DiagnosisMetadata)",
            examples=['{"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120}'],
        ),
    ],
    format: Annotated[
        str | None, Form(description="the record's format (csv, npy, wav, f32le, json, uff, tdms)")
    ] = None,
    channel: Annotated[str | None, Form(description="csv column or TDMS group/channel")] = None,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            max_length=IDEMPOTENCY_KEY_MAX,
            description="repeat a post safely: the same key returns the first answer",
        ),
    ] = None,
) -> Any:
    meta = _parse_metadata(metadata, format, channel)
    principal.check_asset(meta.asset_id)
    ingest.check_metadata(meta, settings.clock_skew_s)
    if idempotency_key is not None and (not idempotency_key.strip() or not idempotency_key.isprintable()):
        raise field_problem("Idempotency-Key", "must be 1-255 printable characters", prefix=("header",))
    gearbox = ingest.gearbox_of(meta)
    data = await record.read()
    if not data:
        raise field_problem("record", "the file is empty", prefix=("body",), slug="invalid-record")
    checked = await asyncio.to_thread(
        ingest.check_record, data, meta, record.filename, settings, gearbox, settings.max_upload_bytes
    )
    sha = checked.parsed.sha256  # read_record hashed the raw bytes
    dedup = repo.dedup_key(meta.asset_id, meta.measured_at, sha)
    stored_meta = checked.stored_meta
    # a repeat, or a 409/422, is answered before anything is written
    row = await in_db(request, _repeat_or_conflict, principal.id, idempotency_key, dedup)
    if row is not None:
        _same_request(row, principal.id, idempotency_key, stored_meta)
        fields = _correcting_a_refusal(row, principal.id, idempotency_key, stored_meta)
        if fields:
            return await _correct_refusal(request, response, runner, settings, principal, row, checked, fields, data)
    created = False
    if row is None:
        await asyncio.to_thread(request.app.state.records.put, data)
        record_info = checked.record_info
        exempt = principal.anonymous or principal.has_scope("admin")
        row, created = await in_db(
            request,
            lambda s: _accept(
                s,
                owner=principal.id,
                idempotency_key=idempotency_key,
                dedup=dedup,
                sha=sha,
                size=len(data),
                meta=stored_meta,
                record_info=record_info,
                asset_id=meta.asset_id,
                measured_at=meta.measured_at,
                quota_exempt=exempt,
            ),
            write=True,
        )
        if created:  # a refusal of the same content may have released the file since it was written
            await in_db(request, repo.ensure_record, sha, data, request.app.state.records)
        else:  # a concurrent post under the same key got there first
            _same_request(row, principal.id, idempotency_key, stored_meta)
    if not created and repo.rerunnable(row):
        # a repost of a diagnosis that failed on the service's side (cancelled, interrupted, its build failed):
        # run it again, under its own id, and answer as a first post
        rerun = await in_db(request, repo.rerun_diagnosis, row.id, write=True)
        if rerun is not None:
            row, created = rerun, True
    response.headers["Location"] = f"/v1/diagnoses/{row.id}"
    if not created:
        return await _answer_repeat(request, response, runner, settings, row, dedup)
    return await _run_and_answer(request, runner, settings, row, dedup)


def _correcting_a_refusal(
    row: DiagnosisRow, owner: str, idempotency_key: str | None, stored_meta: dict[str, Any]
) -> list[str]:
    """The fields a repost changes of a diagnosis the analysis refused after its 202 (found by its record, not by
    this post's Idempotency-Key): such a record's bytes are not kept, so a correction of it can only come with
    them, as a repost; [] when the post is a plain repeat."""
    by_key = idempotency_key is not None and row.idempotency_key == idempotency_key and row.idempotency_owner == owner
    if by_key or not repo.refused(row.status, row.error):
        return []
    return corrections.changed_fields(row.request_metadata, stored_meta)


async def _correct_refusal(
    request: Request,
    response: Response,
    runner: Any,
    settings: Any,
    principal: Principal,
    row: DiagnosisRow,
    checked: Any,
    fields: list[str],
    data: bytes,
) -> Any:
    """A repost with other metadata of a record the analysis refused after its 202: a correction of the refused
    diagnosis (it supersedes it), with the bytes this post brings stored again."""
    records = request.app.state.records
    await asyncio.to_thread(records.put, data)
    exempt = principal.anonymous or principal.has_scope("admin")

    def accept(session: Any) -> tuple[DiagnosisRow | None, bool]:
        try:
            return repo.accept_correction(
                session,
                diagnosis_id=row.id,
                owner=principal.id,
                meta=checked.stored_meta,
                record_info=checked.record_info,
                corrected_fields=fields,
                records=records,
                quota_exempt=exempt,
            )
        except repo.RecordGone:  # the sweep took the bytes between the write and the commit: refused as gone
            raise corrections.gone_problem(row) from None

    new, created = await in_db(request, accept, write=True)
    if new is None:
        raise Problem(409, "the diagnosis this post repeats was discarded meanwhile; post again", slug="conflict")
    response.headers["Location"] = f"/v1/diagnoses/{new.id}"
    dedup = repo.dedup_key(row.asset_id, row.measured_at, row.record_sha256)
    if not created:  # a concurrent repost corrected it first: the record's current diagnosis
        return await _answer_repeat(request, response, runner, settings, new, dedup)
    # a refusal of the same content (the sweep) may have released the file since it was written
    await in_db(request, repo.ensure_record, new.record_sha256, data, records)
    return await _run_and_answer(request, runner, settings, new, dedup)


async def _run_and_answer(request: Request, runner: Any, settings: Any, row: DiagnosisRow, dedup: str) -> Any:
    """The answer to a request that created diagnosis ``row`` (a post, or a correction): wait for its job for the
    synchronous budget; 201 with the diagnosis when it ended, 202 with an ``Accepted`` while it runs, the
    refusal's 422 (and nothing kept) when the analysis refused it, 409 when it was cancelled."""
    # concurrent repeats of this request wait until it has decided its answer (they get the same)
    deciding = request.app.state.creating.setdefault(row.id, asyncio.Event())
    try:
        runner.wake()
        finished = await runner.wait(row.job_id, settings.sync_budget_s)
        row = await in_db(request, repo.get_diagnosis, row.id)
        if finished and row.status == "failed" and (row.error or {}).get("field"):
            # refused by the analysis while the client waited: a 4xx, and nothing kept
            _remember_refusal(request, dedup, row.error)
            await in_db(request, repo.discard_diagnosis, row.id, request.app.state.records, write=True)
            raise _refusal_problem(row.error)
    finally:
        request.app.state.creating.pop(row.id, None)
        deciding.set()
    if row.status == "failed" and _cancelled(row.error):
        # cancelled while the client waited: 409, as for simulations; the failed diagnosis stays, and posting
        # the record again runs it again
        raise Problem(
            409,
            "the diagnosis was cancelled while the request waited; post the record again to run it again",
            slug="conflict",
        )
    if row.status == "pending":
        accepted = Accepted(job_id=row.job_id, diagnosis_id=row.id, status_url=f"/v1/jobs/{row.job_id}")
        return JSONResponse(
            accepted.model_dump(exclude_none=True), 202, headers={"Location": f"/v1/diagnoses/{row.id}"}
        )
    return _diagnosis(row)


#: how long the refusal of a record is kept for the concurrent repeats of its post [s]
REFUSAL_MEMORY_S = 600.0


def _cancelled(error: dict[str, Any] | None) -> bool:
    return (error or {}).get("title") in ("cancelled", "templates cancelled")


def _refusal_problem(error: dict[str, Any]) -> Problem:
    field = error["field"]
    field = field if field.startswith(("record", "metadata")) else f"record.{field}"
    return field_problem(field, error["detail"], prefix=("body",), slug="invalid-record")


def _remember_refusal(request: Request, dedup: str, error: dict[str, Any]) -> None:
    refusals: dict[str, tuple[float, dict]] = request.app.state.refusals
    now = time.monotonic()
    for key in [k for k, (at, _) in refusals.items() if now - at > REFUSAL_MEMORY_S]:
        refusals.pop(key, None)
    refusals[dedup] = (now, dict(error))


async def _answer_repeat(
    request: Request, response: Response, runner: Any, settings: Any, row: DiagnosisRow, dedup: str
) -> Any:
    """The answer to a repeat of an earlier post: the first post's answer.

    A repeat of a diagnosis still pending waits on the same job, for the same budget, so that concurrent
    repeats get what the first gets: 200 with the diagnosis, 202 while it is still pending, or the refusal's
    422 when the analysis refused the record (the first post then discarded it)."""
    creating: dict[str, asyncio.Event] = request.app.state.creating
    waited = False
    for _ in range(4):  # bounded: a first post that hangs cannot hold its repeats
        if not (row.status == "pending" or row.id in creating):
            break
        deciding = creating.get(row.id)
        if deciding is not None:  # its first post still waits: its answer is this one's
            try:
                await asyncio.wait_for(deciding.wait(), settings.sync_budget_s + 10.0)
            except TimeoutError:
                pass
        elif not waited:
            await runner.wait(row.job_id, settings.sync_budget_s)
            waited = True
        fresh = await in_db(request, repo.get_diagnosis, row.id)
        if fresh is None:
            remembered = request.app.state.refusals.get(dedup)
            if remembered is not None:
                raise _refusal_problem(remembered[1])
            raise Problem(
                409,
                "the diagnosis this post repeats was refused and discarded meanwhile; post the record again to see why",
                slug="conflict",
            )
        row = fresh
        if row.id not in creating and (row.status != "pending" or waited):
            break
    if row.status == "pending":
        accepted = Accepted(job_id=row.job_id, diagnosis_id=row.id, status_url=f"/v1/jobs/{row.job_id}")
        return JSONResponse(
            accepted.model_dump(exclude_none=True), 202, headers={"Location": f"/v1/diagnoses/{row.id}"}
        )
    if (row.error or {}).get("field"):
        # a refusal read just before its first post discarded it: look again
        if await in_db(request, repo.get_diagnosis, row.id) is None:
            remembered = request.app.state.refusals.get(dedup)
            if remembered is not None:
                raise _refusal_problem(remembered[1])
    response.status_code = 200
    return _diagnosis(row)


# ------------------------------------------------------------------ POST /v1/diagnoses/{diagnosis_id}/corrections
def _stored_bytes(records: Any, sha: str) -> bytes | None:
    from app.persistence.blobs import BlobMissing

    try:
        return records.get(sha)
    except (BlobMissing, ValueError):
        return None


@router.post(
    "/diagnoses/{diagnosis_id}/corrections",
    status_code=201,
    response_model=Diagnosis,
    summary="diagnose a stored record again with corrected metadata; the new diagnosis supersedes this one",
    responses={
        200: {"model": Diagnosis, "description": "a retry of a correction already made: that correction"},
        202: {"model": Accepted, "description": "accepted; the diagnosis (and the templates it needs) in a job"},
        409: PROBLEM_RESPONSES[422]
        | {"description": "already superseded by another correction, or the record is not stored"},
        **PROBLEM_RESPONSES,
    },
)
async def correct_diagnosis(
    request: Request,
    response: Response,
    diagnosis_id: str,
    body: DiagnosisCorrection,
    settings: SettingsDep,
    runner: RunnerDep,
    principal: IngestKey,
) -> Any:
    """A new diagnosis of the diagnosis's stored record with the corrected metadata; the old one stays readable,
    marked superseded by it."""
    old = await load_visible(request, principal, diagnosis_id)
    changes = body.metadata.model_dump(exclude_unset=True)
    data = await asyncio.to_thread(_stored_bytes, request.app.state.records, old.record_sha256)
    if data is None:
        corrections.merged_metadata(old, changes)  # a bad field is named first, as for an upload
        raise corrections.gone_problem(old)
    checked, fields = await asyncio.to_thread(corrections.check_correction, old, changes, data, settings)
    exempt = principal.anonymous or principal.has_scope("admin")
    row: DiagnosisRow | None = None
    created = False
    if old.superseded_by is None:
        if not fields:
            raise corrections.nothing_to_correct()

        def accept(session: Any) -> tuple[DiagnosisRow | None, bool]:
            try:
                return repo.accept_correction(
                    session,
                    diagnosis_id=old.id,
                    owner=principal.id,
                    meta=checked.stored_meta,
                    record_info=checked.record_info,
                    corrected_fields=fields,
                    records=request.app.state.records,
                    quota_exempt=exempt,
                )
            except repo.RecordGone:
                raise corrections.gone_problem(old) from None

        row, created = await in_db(request, accept, write=True)
    else:
        row = await in_db(request, repo.get_diagnosis, old.superseded_by)
    if row is None:
        raise Problem(404, f"no diagnosis {diagnosis_id!r}")
    if not created:
        # superseded already: a retry of the same correction gets it; another correction is a conflict
        if not corrections.same_correction(row, checked.stored_meta):
            raise corrections.superseded_conflict(old, row)
        response.headers["Location"] = f"/v1/diagnoses/{row.id}"
        return await _answer_repeat(request, response, runner, settings, row, row.dedup_key)
    response.headers["Location"] = f"/v1/diagnoses/{row.id}"
    return await _run_and_answer(request, runner, settings, row, row.dedup_key)


# ------------------------------------------------------------------ reading
@router.get("/diagnoses/{diagnosis_id}", summary="one diagnosis", responses=PROBLEM_RESPONSES)
async def get_diagnosis(request: Request, diagnosis_id: str, principal: ReadKey) -> Diagnosis:
    return _diagnosis(await load_visible(request, principal, diagnosis_id))


@router.get("/diagnoses", summary="diagnoses, newest first (cursor pagination)", responses=PROBLEM_RESPONSES)
async def list_diagnoses(
    request: Request,
    settings: SettingsDep,
    principal: ReadKey,
    asset_id: Annotated[str | None, ASSET_QUERY] = None,
    since: Annotated[ServiceTime | None, Query(description="measured at or after (ISO 8601 with zone)")] = None,
    until: Annotated[ServiceTime | None, Query(description="measured before (ISO 8601 with zone)")] = None,
    state: Annotated[str | None, Query(pattern="^(normal|watch|alarm)$")] = None,
    limit: Annotated[int, Query(ge=1, description="page size (at most PLANETSCOPE_MAX_LIST_LIMIT)")] = 50,
    cursor: Annotated[str | None, Query(max_length=512)] = None,
) -> DiagnosisList:
    list_limit(limit, settings)
    if asset_id is not None:
        principal.check_asset(asset_id)
    after = None
    if cursor:
        decoded = decode_cursor(cursor)
        try:
            at = in_utc(dt.datetime.fromisoformat(decoded["m"]))
            if at is None or not isinstance(decoded["i"], str):
                raise ValueError("a zone-less or out-of-range time")
            after = (at, decoded["i"])
        except (KeyError, TypeError, ValueError):
            raise field_problem("cursor", "not a cursor this service gave", prefix=("query",)) from None
    rows, next_cursor = await in_db(
        request, repo.list_diagnoses, principal.assets, asset_id, since, until, state, limit, after
    )
    return DiagnosisList(
        items=[_diagnosis(r) for r in rows], next_cursor=encode_cursor(next_cursor) if next_cursor else None
    )


# ------------------------------------------------------------------ spectra
async def _spectrum(
    request: Request, runner: Any, diagnosis_id: str, which: str, fmax_hz: float | None, principal: Principal
) -> Response | Spectrum:
    row = await load_visible(request, principal, diagnosis_id)
    if row.status != "done":
        raise Problem(409, f"the diagnosis is {row.status}; its spectra come when it is done", slug="conflict")
    png = wants_png(request)
    doc = diagnosis_document(row)
    window = None
    if png and fmax_hz is None:  # a picture opens on the evidence (app.web.plots.evidence_window)
        from app.web.plots import evidence_window

        window = evidence_window(which, doc.get("operating_point"))
        fmax_hz = window[1] if window else None
    try:
        spectrum = await runner.pool.submit(
            "spectrum",
            tasks.record_spectrum,
            row.record_sha256,
            row.request_metadata,
            which,
            fmax_hz,
            SPECTRUM_MAX_POINTS,
        )
    except InputError as exc:
        raise input_problem(exc, prefix=("query",)) from None
    except BrokenProcessPool:
        raise Problem(503, "a worker process died while computing the spectrum; retry", slug="unavailable") from None
    except OSError:
        raise Problem(404, f"the stored record of diagnosis {diagnosis_id!r} is gone") from None
    lines = spectrum_lines(doc, which)
    top = spectrum["frequency_hz"][-1] if len(spectrum["frequency_hz"]) else 0.0
    lines = [line for line in lines if line["hz"] <= top]
    if png:
        from app.web.plots import render_spectrum_png

        title = (
            f"{row.asset_id} {row.measured_at.isoformat(timespec='seconds')}: "
            f"{'envelope spectrum' if which == 'envelope' else 'amplitude spectrum'}"
        )
        image = await asyncio.to_thread(
            render_spectrum_png, spectrum["frequency_hz"], spectrum["amplitude"], lines, title=title, xlim_hz=window
        )
        return Response(image, media_type="image/png")
    return Spectrum(
        frequency_hz=spectrum["frequency_hz"].tolist(), amplitude=spectrum["amplitude"].tolist(), lines=lines
    )


SPECTRUM_RESPONSES = {
    **PNG_RESPONSE,
    406: PROBLEM_RESPONSES[422] | {"description": "neither JSON nor PNG accepted"},
    409: PROBLEM_RESPONSES[422] | {"description": "the diagnosis is not done"},
    **PROBLEM_RESPONSES,
}
FMAX = Query(gt=0, description="cut at this frequency [Hz]")


@router.get(
    "/diagnoses/{diagnosis_id}/spectrum",
    response_model=Spectrum,
    summary="amplitude spectrum of the record",
    responses=SPECTRUM_RESPONSES,
)
async def get_spectrum(
    request: Request,
    diagnosis_id: str,
    runner: RunnerDep,
    principal: ReadKey,
    fmax_hz: Annotated[float | None, FMAX] = None,
) -> Any:
    return await _spectrum(request, runner, diagnosis_id, "spectrum", fmax_hz, principal)


@router.get(
    "/diagnoses/{diagnosis_id}/envelope",
    response_model=Spectrum,
    summary="envelope spectrum of the record",
    responses=SPECTRUM_RESPONSES,
)
async def get_envelope(
    request: Request,
    diagnosis_id: str,
    runner: RunnerDep,
    principal: ReadKey,
    fmax_hz: Annotated[float | None, FMAX] = None,
) -> Any:
    return await _spectrum(request, runner, diagnosis_id, "envelope", fmax_hz, principal)


# ------------------------------------------------------------------ the stored record
#: the characters a plain ``filename="..."`` keeps; the rest become ``_`` (the full name is in ``filename*``)
_ASCII_SAFE = re.compile(r"[^A-Za-z0-9._ -]")
FILENAME_MAX = 200


def safe_filename(name: str | None, fallback: str) -> str:
    """The base name of an uploaded file, without folders, control characters or a leading dot."""
    name = (name or "").replace("\\", "/").rsplit("/", 1)[-1]
    name = "".join(c for c in unicodedata.normalize("NFC", name) if unicodedata.category(c)[0] != "C")
    name = name.strip().lstrip(".").strip()[:FILENAME_MAX]
    return name or fallback


def content_disposition(filename: str) -> str:
    """``attachment`` with an ASCII ``filename`` (quotes, backslashes and non-ASCII replaced) and the exact
    name as RFC 5987 ``filename*`` (percent-encoded UTF-8): nothing in it can end the header or the value."""
    ascii_name = _ASCII_SAFE.sub("_", filename) or "record"
    return f"attachment; filename=\"{ascii_name}\"; filename*=UTF-8''{quote(filename, safe='')}"


@router.get(
    "/diagnoses/{diagnosis_id}/record",
    summary="the stored record file as uploaded, under its original name (read scope)",
    response_class=Response,
    responses={
        200: {
            "content": {"application/octet-stream": {}},
            "description": "the record's bytes; Content-Disposition names the original file",
        },
        **PROBLEM_RESPONSES,
    },
)
async def get_record(request: Request, diagnosis_id: str, principal: ReadKey) -> Response:
    row = await load_visible(request, principal, diagnosis_id)
    store = request.app.state.records
    try:
        key = store.key(row.record_sha256)
    except ValueError:
        raise Problem(404, f"diagnosis {diagnosis_id!r} has no stored record") from None
    size = await asyncio.to_thread(store.blobs.size, key)
    if size is None:
        raise Problem(404, f"the stored record of diagnosis {diagnosis_id!r} is gone")
    meta: dict[str, Any] = row.request_metadata or {}
    info: dict[str, Any] = row.record_info or {}
    filename = safe_filename(meta.get("filename"), f"{row.id}.{info.get('format') or 'bin'}")
    headers = {
        "Content-Disposition": content_disposition(filename),
        "X-Content-Type-Options": "nosniff",
        "Cache-Control": "private, no-store",
    }
    path = store.blobs.local_path(key)
    if path is not None:
        # FileResponse streams the file in chunks (and answers Range requests)
        return FileResponse(path, media_type="application/octet-stream", headers=headers)
    # from an object store: the object streamed through in pieces
    headers["Content-Length"] = str(size)
    return StreamingResponse(store.blobs.stream(key), media_type="application/octet-stream", headers=headers)
