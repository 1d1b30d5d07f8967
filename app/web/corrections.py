"""Correcting a stored record's metadata: a new diagnosis of the same stored bytes with the corrected metadata,
which supersedes the old diagnosis (``POST /v1/diagnoses/{diagnosis_id}/corrections``, ``planetscope correct``).

A record posted with wrong metadata (samples in g without ``units: "g"``, a wrong ``fs_hz``, speed, power,
gearbox, thresholds …) cannot be corrected by a repost: a repost is recognised by the record's asset, time and
content, and a reused Idempotency-Key with other metadata is refused (docs/api.md, "Durability and
idempotency"). A correction is the explicit way:

- the corrected metadata is the old diagnosis's with the fields given replaced (``null``: the upload's default),
  and is checked exactly as an upload of the same bytes with it would be (:mod:`app.web.ingest`);
- the new diagnosis names the record's stored bytes (``record_sha256``: shared, never copied) and is diagnosed
  by an ordinary diagnosis job (the job path of every upload: the worker reads the stored bytes with the job's
  metadata, builds or waits for the templates it needs, and the waiting request answers 201 or 202);
- in the transaction that stores it, the old diagnosis is marked ``superseded_by`` the new one (under a row
  lock, and a unique index on ``supersedes``: one correction per diagnosis, however many nodes try at once).
  The superseded diagnosis stays readable, listed, and in the asset's history; the asset's fleet entry, its
  trend and its baselines take the correction.

A retry of a correction (the same corrected metadata for a diagnosis its correction already superseded)
answers that correction; another correction of a superseded diagnosis is a conflict: correct the current one.

A record the analysis refused after its 202 is not kept (its bytes are released with the refusal), so it cannot
be corrected here: posting it again with other metadata (found by its content, not by its first
Idempotency-Key) is its correction, made by the same path with the bytes that post brings.
"""

from __future__ import annotations

from typing import Any

from app.core.problems import Problem, field_problem
from app.persistence.db import DiagnosisRow
from app.web.ingest import CheckedRecord, check_record, gearbox_of, validate_metadata
from app.web.schemas import CorrectedMetadata, DiagnosisMetadata

#: the metadata fields a correction may change: the upload's, but the record's identity
CORRECTABLE: tuple[str, ...] = tuple(CorrectedMetadata.model_fields)
#: what a correction compares of the stored metadata: the fields, and the gearbox they resolve to
COMPARED: tuple[str, ...] = (*CORRECTABLE, "gearbox_resolved")


def merged_metadata(row: DiagnosisRow, changes: dict[str, Any], clock_skew_s: float | None = None) -> DiagnosisMetadata:
    """The diagnosis's metadata with ``changes`` applied: a field given replaces the old value (a gearbox whole),
    None restores the upload's default, a field left out keeps its value. Validated by the upload's schema (a 422
    naming ``metadata.<field>``). ``changes`` holds fields of :data:`CORRECTABLE` only (the request's schema, a
    :class:`app.web.schemas.CorrectedMetadata`, refuses the identity fields and unknown ones, naming them)."""
    unknown = sorted(set(changes) - set(CORRECTABLE))
    if unknown:
        raise field_problem(f"metadata.{unknown[0]}", "not a correctable metadata field", prefix=("body",))
    old = row.request_metadata or {}
    value: dict[str, Any] = {k: old[k] for k in CORRECTABLE if old.get(k) is not None}
    for name, given in changes.items():
        if given is None:
            value.pop(name, None)
        else:
            value[name] = given
    value["asset_id"], value["measured_at"] = row.asset_id, row.measured_at
    return validate_metadata(value, clock_skew_s)


def changed_fields(old: dict[str, Any] | None, new: dict[str, Any]) -> list[str]:
    """The metadata fields whose stored value differs between ``old`` and ``new`` (a gearbox that resolves to other
    parameters counts as ``gearbox``)."""
    old = old or {}
    fields = [k for k in CORRECTABLE if old.get(k) != new.get(k)]
    if "gearbox" not in fields and old.get("gearbox_resolved") != new.get("gearbox_resolved"):
        fields.append("gearbox")
    return fields


def same_correction(row: DiagnosisRow, stored_meta: dict[str, Any]) -> bool:
    """Whether diagnosis ``row`` was made with this metadata (a correction's retry finds its answer)."""
    meta = row.request_metadata or {}
    return all(meta.get(k) == stored_meta.get(k) for k in COMPARED)


def check_correction(
    row: DiagnosisRow, changes: dict[str, Any], data: bytes, settings: Any
) -> tuple[CheckedRecord, list[str]]:
    """The corrected metadata of diagnosis ``row`` checked against its stored bytes ``data`` as an upload of them
    would be; (what the new diagnosis stores, the fields it changes). Blocking: run it off the event loop."""
    meta = merged_metadata(row, changes, settings.clock_skew_s)
    gearbox = gearbox_of(meta)
    checked = check_record(data, meta, (row.request_metadata or {}).get("filename"), settings, gearbox, None)
    return checked, changed_fields(row.request_metadata, checked.stored_meta)


def nothing_to_correct() -> Problem:
    return field_problem(
        "metadata",
        "every field given equals the diagnosis's own: nothing to correct (a re-analysis under the current model "
        "is `planetscope reanalyze`)",
        prefix=("body",),
    )


def superseded_conflict(row: DiagnosisRow, head: DiagnosisRow) -> Problem:
    fields = ", ".join(head.corrected_fields or []) or "its metadata"
    return Problem(
        409,
        f"diagnosis {row.id} is superseded by {head.id} (which corrected {fields}) with other metadata than this "
        f"correction's: correct {head.id}, the current one",
        slug="conflict",
    )


def gone_problem(row: DiagnosisRow) -> Problem:
    return Problem(
        409,
        f"the record of diagnosis {row.id} is not stored (a record the analysis refused is not kept): post the "
        "record again with the corrected metadata (without its first Idempotency-Key); that post corrects it",
        slug="conflict",
    )
