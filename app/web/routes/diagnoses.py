"""Records in, diagnoses out: ``POST /v1/diagnoses``, reading them, and their spectra."""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import re
import unicodedata
from concurrent.futures.process import BrokenProcessPool
from typing import Annotated, Any, cast
from urllib.parse import quote

from fastapi import APIRouter, Depends, File, Form, Header, Query, Request, UploadFile
from fastapi.responses import FileResponse, Response, StreamingResponse

from app.access.auth import Principal
from app.core.problems import Problem, field_problem, input_problem
from app.core.times import ServiceTime, in_utc
from app.jobs import tasks
from app.persistence import repository as repo
from app.persistence.db import DiagnosisRow
from app.web import corrections, ingest
from app.web.answers import accept_correction, diagnosis_answer
from app.web.database import Database
from app.web.deps import AnswersDep, DatabaseDep, IngestKey, ReadKey, RecordsDep, RunnerDep, SettingsDep
from app.web.documents import diagnosis_document, spectrum_lines
from app.web.routes.common import (
    ASSET_QUERY,
    PNG_RESPONSE,
    PROBLEM_RESPONSES,
    decode_cursor,
    encode_cursor,
    list_limit,
    wants_png,
)
from app.web.schemas import Accepted, Diagnosis, DiagnosisCorrection, DiagnosisList, DiagnosisMetadata, Spectrum, Strict
from model.errors import InputError

router = APIRouter(prefix="/v1", tags=["diagnoses"])

IDEMPOTENCY_KEY_MAX = 255
MAX_ACCELERATION_M_S2 = ingest.MAX_ACCELERATION_M_S2
SPECTRUM_MAX_POINTS = 20000


def _parse_metadata(
    raw: str, format_field: str | None, channel_field: str | None, clock_skew_s: float
) -> DiagnosisMetadata:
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
    return ingest.validate_metadata(value, clock_skew_s)


async def upload_metadata(
    settings: SettingsDep,
    principal: IngestKey,
    metadata: Annotated[
        str,
        Form(
            description="JSON object: asset_id, measured_at, fs_hz, units, speed_rpm, "
            "power_kw, gearbox, sensor_angle_deg (see DiagnosisMetadata)",
            examples=['{"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120}'],
        ),
    ],
    format: Annotated[
        str | None, Form(description="the record's format (csv, npy, wav, f32le, json, uff, tdms, hdf5, mat, mdf)")
    ] = None,
    channel: Annotated[str | None, Form(description="csv column or TDMS group/channel")] = None,
) -> DiagnosisMetadata:
    """The upload's ``metadata`` form field as the schema reads it (the form's ``format`` and ``channel`` as
    defaults), for a key granted its asset; a 422 naming the field, a 403 for another asset."""
    meta = _parse_metadata(metadata, format, channel, settings.clock_skew_s)
    principal.check_asset(meta.asset_id)
    return meta


def idempotency_key_header(
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            max_length=IDEMPOTENCY_KEY_MAX,
            description="repeat a post safely: the same key returns the first answer",
        ),
    ] = None,
) -> str | None:
    if idempotency_key is not None and (not idempotency_key.strip() or not idempotency_key.isprintable()):
        raise field_problem("Idempotency-Key", "must be 1-255 printable characters", prefix=("header",))
    return idempotency_key


async def load_visible(db: Database, principal: Principal, diagnosis_id: str) -> DiagnosisRow:
    """The diagnosis, for a key granted its asset; 404 / 403 otherwise."""
    row = await db.read(repo.get_diagnosis, diagnosis_id)
    if row is None:
        raise Problem(404, f"no diagnosis {diagnosis_id!r}")
    principal.check_asset(row.asset_id)
    return row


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
    response: Response,
    settings: SettingsDep,
    db: DatabaseDep,
    records: RecordsDep,
    runner: RunnerDep,
    answers: AnswersDep,
    principal: IngestKey,
    meta: Annotated[DiagnosisMetadata, Depends(upload_metadata)],
    record: Annotated[
        UploadFile, File(description="the record file: csv, npy, wav, f32le, json, uff, tdms, hdf5, mat or mdf")
    ],
    idempotency_key: Annotated[str | None, Depends(idempotency_key_header)],
) -> Any:
    """Store a ring-gear record and diagnose it. The metadata and the record are checked before anything is
    stored; a repeat of an earlier post (the same record, or the same Idempotency-Key) gets the first post's
    answer."""
    data = await record.read()
    if not data:
        raise field_problem("record", "the file is empty", prefix=("body",), slug="invalid-record")
    checked = await asyncio.to_thread(
        ingest.check_record, data, meta, record.filename, settings, ingest.gearbox_of(meta), settings.max_upload_bytes
    )
    return await answers.post(db, records, runner, settings, principal, response, checked, data, idempotency_key)


# ------------------------------------------------------------------ POST /v1/diagnoses/{diagnosis_id}/corrections
def _stored_bytes(records: Any, sha: str) -> bytes | None:
    from app.persistence.blobs import BlobMissing

    try:
        stored: bytes = records.get(sha)
        return stored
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
    response: Response,
    diagnosis_id: str,
    body: DiagnosisCorrection,
    settings: SettingsDep,
    db: DatabaseDep,
    records: RecordsDep,
    runner: RunnerDep,
    answers: AnswersDep,
    principal: IngestKey,
) -> Any:
    """A new diagnosis of the diagnosis's stored record with the corrected metadata; the old one stays readable,
    marked superseded by it."""
    old = await load_visible(db, principal, diagnosis_id)
    changes = cast(Strict, body.metadata).model_dump(exclude_unset=True)  # a model made at import (schemas)
    data = await asyncio.to_thread(_stored_bytes, records, old.record_sha256)
    if data is None:
        corrections.merged_metadata(old, changes)  # a bad field is named first, as for an upload
        raise corrections.gone_problem(old)
    checked, fields = await asyncio.to_thread(corrections.check_correction, old, changes, data, settings)
    row: DiagnosisRow | None = None
    created = False
    if old.superseded_by is None:
        if not fields:
            raise corrections.nothing_to_correct()
        row, created = await accept_correction(db, records, principal, old, checked, fields)
    else:
        row = await db.read(repo.get_diagnosis, old.superseded_by)
    if row is None:
        raise Problem(404, f"no diagnosis {diagnosis_id!r}")
    if not created:
        # superseded already: a retry of the same correction gets it; another correction is a conflict
        if not corrections.same_correction(row, checked.stored_meta):
            raise corrections.superseded_conflict(old, row)
        response.headers["Location"] = f"/v1/diagnoses/{row.id}"
        return await answers.repeat(db, runner, settings, response, row, row.dedup_key)
    response.headers["Location"] = f"/v1/diagnoses/{row.id}"
    return await answers.first(db, records, runner, settings, row, row.dedup_key)


# ------------------------------------------------------------------ reading
@router.get("/diagnoses/{diagnosis_id}", summary="one diagnosis", responses=PROBLEM_RESPONSES)
async def get_diagnosis(diagnosis_id: str, db: DatabaseDep, principal: ReadKey) -> Diagnosis:
    return diagnosis_answer(await load_visible(db, principal, diagnosis_id))


@router.get("/diagnoses", summary="diagnoses, newest first (cursor pagination)", responses=PROBLEM_RESPONSES)
async def list_diagnoses(
    settings: SettingsDep,
    db: DatabaseDep,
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
    rows, next_cursor = await db.read(
        repo.list_diagnoses, principal.assets, asset_id, since, until, state, limit, after
    )
    return DiagnosisList(
        items=[diagnosis_answer(r) for r in rows], next_cursor=encode_cursor(next_cursor) if next_cursor else None
    )


# ------------------------------------------------------------------ spectra
async def _spectrum(
    request: Request,
    db: Database,
    runner: Any,
    diagnosis_id: str,
    which: str,
    fmax_hz: float | None,
    principal: Principal,
) -> Response | Spectrum:
    row = await load_visible(db, principal, diagnosis_id)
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


SPECTRUM_RESPONSES: dict[int | str, dict[str, Any]] = {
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
    db: DatabaseDep,
    runner: RunnerDep,
    principal: ReadKey,
    fmax_hz: Annotated[float | None, FMAX] = None,
) -> Any:
    return await _spectrum(request, db, runner, diagnosis_id, "spectrum", fmax_hz, principal)


@router.get(
    "/diagnoses/{diagnosis_id}/envelope",
    response_model=Spectrum,
    summary="envelope spectrum of the record",
    responses=SPECTRUM_RESPONSES,
)
async def get_envelope(
    request: Request,
    diagnosis_id: str,
    db: DatabaseDep,
    runner: RunnerDep,
    principal: ReadKey,
    fmax_hz: Annotated[float | None, FMAX] = None,
) -> Any:
    return await _spectrum(request, db, runner, diagnosis_id, "envelope", fmax_hz, principal)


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
async def get_record(diagnosis_id: str, db: DatabaseDep, store: RecordsDep, principal: ReadKey) -> Response:
    row = await load_visible(db, principal, diagnosis_id)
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
