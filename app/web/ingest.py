"""What a record's metadata must satisfy before anything is stored: one set of checks for an upload
(``POST /v1/diagnoses``) and for a correction of a stored record's metadata
(``POST /v1/diagnoses/{diagnosis_id}/corrections``, ``planetscope correct``).

Every refusal is a :class:`app.core.problems.Problem` naming the field as the upload's form has it
(``["body", "metadata", "fs_hz"]``, ``["body", "record"]``), so that a correction is refused exactly as the
upload of the same record with the same metadata would be.
"""

from __future__ import annotations

import datetime as dt
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from app.core.problems import Problem, field_problem
from app.web.checks import check_budget, resolve_gearbox_field
from app.web.schemas import DiagnosisMetadata
from model.errors import InputError

#: Largest |sample| accepted [m/s²]: ~100 000 g, past the range of any industrial accelerometer.
MAX_ACCELERATION_M_S2 = 1.0e6
PREFIX = ("body",)


def validate_metadata(value: dict[str, Any], clock_skew_s: float | None = None) -> DiagnosisMetadata:
    """The metadata object as the upload's schema reads it, with its rules between fields (watch below alarm) and,
    given ``clock_skew_s`` [s], against the clock (not in the future); a 422 naming each field
    (``metadata.<field>``)."""
    context = None if clock_skew_s is None else {"clock_skew_s": clock_skew_s}
    try:
        return DiagnosisMetadata.model_validate(value, context=context)
    except ValidationError as exc:
        errors = [{"loc": ["body", "metadata", *[str(p) for p in e["loc"]]], "msg": e["msg"]} for e in exc.errors()]
        detail = "; ".join(f"metadata.{'.'.join(str(p) for p in e['loc'][2:])}: {e['msg']}" for e in errors[:5])
        raise Problem(422, detail, errors=errors) from None


def gearbox_of(meta: DiagnosisMetadata) -> Any:
    """The metadata's gearbox, resolved (the sensor angle put in its path); a 422 naming ``metadata.gearbox...``."""
    return resolve_gearbox_field(meta.gearbox, ("body", "metadata"), meta.sensor_angle_deg)


def read_upload(data: bytes, meta: DiagnosisMetadata, filename: str | None, max_bytes: int | None) -> Any:
    """The record read with the metadata's format, channel, f_s and units; a 422 ``invalid-record`` naming the
    field (``metadata.fs_hz`` for a rate the file contradicts, ``record`` for a file that cannot be read)."""
    from model.io.records import read_record

    try:
        return read_record(
            data,
            format=meta.format,
            filename=filename,
            channel=meta.channel,
            fs_hz=meta.fs_hz,
            units=meta.units,
            max_bytes=max_bytes,
        )
    except InputError as exc:
        field = exc.field
        if field in ("fs_hz", "units", "channel", "format"):
            field = f"metadata.{field}"
        elif not field.startswith("record") and not field.startswith("metadata"):
            field = f"record.{field}"
        raise field_problem(field, exc.message, prefix=PREFIX, slug="invalid-record") from None


def check_record_limits(record: Any, settings: Any) -> None:
    """The sample, magnitude, f_s and duration limits of the settings (413 or 422 naming the field)."""
    n = int(record.samples.size)
    if n > settings.max_samples:
        raise field_problem(
            "record",
            f"{n} samples, over the limit of {settings.max_samples} (PLANETSCOPE_MAX_SAMPLES)",
            prefix=PREFIX,
            status=413,
            slug="payload-too-large",
        )
    peak = float(np.max(np.abs(record.samples))) if n else 0.0
    if not peak <= MAX_ACCELERATION_M_S2:
        # a physical bound on the samples: values near 1e300 overflow the analysis (squares, sums)
        raise field_problem(
            "record",
            f"a sample of {peak:.3g} m/s² exceeds {MAX_ACCELERATION_M_S2:g} m/s² "
            f"(about {MAX_ACCELERATION_M_S2 / 9.80665:.0f} g), beyond any accelerometer; "
            "check the units and the sensitivity",
            prefix=PREFIX,
            slug="invalid-record",
        )
    if not (settings.min_fs_hz <= record.fs_hz <= settings.max_fs_hz):
        raise field_problem(
            "metadata.fs_hz",
            f"{record.fs_hz:g} Hz is outside [{settings.min_fs_hz:g}, {settings.max_fs_hz:g}] Hz",
            prefix=PREFIX,
        )
    if record.duration_s > settings.max_duration_s:
        raise field_problem(
            "record",
            f"{record.duration_s:.1f} s, longer than {settings.max_duration_s:g} s (PLANETSCOPE_MAX_DURATION_S)",
            prefix=PREFIX,
        )


def check_turns(record: Any, meta: DiagnosisMetadata) -> None:
    """With a told speed, the record spans the carrier turns the fault lines need (422 ``invalid-record``)."""
    if meta.speed_rpm is None:
        return
    from model.diagnosis.analysis import MIN_CARRIER_REVOLUTIONS

    turns = record.duration_s * meta.speed_rpm / 60.0
    if turns < MIN_CARRIER_REVOLUTIONS - 1e-9:
        raise field_problem(
            "record",
            f"the record spans {turns:.2f} carrier revolutions ({record.duration_s:.2f} s"
            f" at {meta.speed_rpm:g} rpm); the fault lines need at least {MIN_CARRIER_REVOLUTIONS:g} whole "
            f"turns: record at least {60.0 * MIN_CARRIER_REVOLUTIONS / meta.speed_rpm:.1f} s",
            prefix=PREFIX,
            slug="invalid-record",
        )


@dataclass(frozen=True)
class CheckedRecord:
    """A record that passed every check: its reading, its gearbox, and what is stored of it."""

    parsed: Any
    gearbox: Any
    #: the metadata as stored on the diagnosis (the job's input): the fields as read, with the file's own f_s,
    #: format and channel, the file name and the resolved gearbox
    stored_meta: dict[str, Any]
    record_info: dict[str, Any]
    #: the record's identity with its content: the turbine and when it was measured (UTC)
    asset_id: str
    measured_at: dt.datetime


def check_record(
    data: bytes, meta: DiagnosisMetadata, filename: str | None, settings: Any, gearbox: Any, max_bytes: int | None
) -> CheckedRecord:
    """Read ``data`` with ``meta`` and check it as an upload is checked (limits, turns, the cost of its
    templates); what would be stored of it. Blocking (it parses the record): run it off the event loop."""
    parsed = read_upload(data, meta, filename, max_bytes)
    check_record_limits(parsed, settings)
    check_turns(parsed, meta)
    # the templates this record may need are bounded before it is stored (their simulations run at its f_s)
    from model.diagnosis.chain import template_duration

    check_budget(
        gearbox,
        parsed.fs_hz,
        template_duration(meta.speed_rpm or gearbox.rated_speed_rpm),
        settings,
        samples_field="metadata.fs_hz",
        gearbox_field="metadata.gearbox",
        prefix=PREFIX,
    )
    stored_meta = {
        **meta.model_dump(mode="json", exclude={"asset_id", "measured_at"}),
        "filename": filename,
        "format": parsed.format,
        "channel": parsed.channel,
        "fs_hz": parsed.fs_hz,
        "gearbox_resolved": gearbox.to_dict(),
    }
    record_info = {
        "samples": int(parsed.samples.size),
        "fs_hz": parsed.fs_hz,
        "duration_s": parsed.duration_s,
        "sha256": parsed.sha256,
        "format": parsed.format,
        "channel": parsed.channel,
    }
    # as it reads back from the database (JSON): compared with stored metadata as is
    return CheckedRecord(
        parsed, gearbox, json.loads(json.dumps(stored_meta)), record_info, meta.asset_id, meta.measured_at
    )
