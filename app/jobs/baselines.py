"""Setting an asset's baseline from its own diagnoses: shared by ``PUT /v1/assets/{id}/baseline`` and
``planetscope baseline set``. The numbers are :mod:`model.diagnosis.baseline`'s; this module checks the
records, names the ones that cannot serve, and makes the row."""

from __future__ import annotations

import datetime as dt
from typing import Any

from app.persistence.db import BaselineRow, DiagnosisRow
from app.persistence.jobrows import new_id
from model.diagnosis import baseline as bl
from model.errors import InputError


class BaselineProblem(InputError):
    """The chosen records cannot make a baseline: ``message`` says why, ``diagnosis_ids`` names them."""

    def __init__(self, message: str, diagnosis_ids: list[str] | None = None):
        super().__init__("diagnosis_ids", message)
        self.diagnosis_ids = list(diagnosis_ids or [])

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.message, self.diagnosis_ids))


def make_baseline(
    rows: list[DiagnosisRow],
    asset_id: str,
    selection: dict[str, Any],
    created_by: str,
    asked_ids: list[str] | None = None,
) -> BaselineRow:
    """A baseline row for ``asset_id`` from its diagnoses ``rows``; a BaselineProblem naming the records that
    are not the asset's, not done, of another gearbox, too few in a class, or that disagree with the rest.

    ``asked_ids``: the ids asked for (``rows`` are the asset's diagnoses among them); an id that is not one of
    the asset's diagnoses is named the same whether it exists on another asset or not at all, so that the
    answer tells a key granted this asset nothing about others. Without ids (a period), the period's done
    diagnoses are taken and the others (failed, pending) are left out: one failed record does not block it.
    A diagnosis superseded by a correction of its metadata is not a reading of the asset: named when asked for
    by id (its correction is the one to rest on), left out of a period (the caller's query leaves it out)."""
    from model.diagnosis.templates import gearbox_hash
    from model.physics.parameters import resolve_gearbox

    if asked_ids is not None:
        mine = {r.id for r in rows if r.asset_id == asset_id}
        missing = [d for d in asked_ids if d not in mine]
        if missing:
            raise BaselineProblem(f"these are not diagnoses of asset {asset_id}: {', '.join(missing)}", missing)
    else:
        rows = [r for r in rows if r.asset_id == asset_id and r.status == "done" and r.result]
    if not rows:
        raise BaselineProblem(f"asset {asset_id} has no diagnoses done in the period asked")
    superseded = [r.id for r in rows if r.superseded_by is not None]
    if superseded:
        named = ", ".join(f"{r.id} (by {r.superseded_by})" for r in rows if r.superseded_by is not None)
        raise BaselineProblem(
            f"these diagnoses are superseded by corrections of their metadata; rest on the corrections: {named}",
            superseded,
        )
    not_done = [r.id for r in rows if r.status != "done" or not r.result]
    if not_done:
        raise BaselineProblem(
            f"these diagnoses are not done (a baseline rests on finished diagnoses): {', '.join(not_done)}", not_done
        )
    boxes = {r.id: resolve_gearbox(r.request_metadata["gearbox_resolved"]) for r in rows}
    hashes = {gearbox_hash(b) for b in boxes.values()}
    if len(hashes) > 1:
        raise BaselineProblem(
            "the diagnoses are of different gearbox parameters; a baseline is one gearbox's", [r.id for r in rows]
        )
    box = next(iter(boxes.values()))
    planets = box.gears.planets
    try:
        readings = [
            bl.reading(r.id, r.result or {}, planets, box.rated_speed_rpm, box.rated_power_w / 1e3) for r in rows
        ]
        classes = bl.build(readings, planets)
    except bl.BaselineRefused as exc:
        raise BaselineProblem(exc.message, exc.diagnosis_ids) from None
    used = [d for c in classes.values() for d in c.diagnosis_ids]
    return BaselineRow(
        id=new_id("bl"),
        asset_id=asset_id,
        created_at=dt.datetime.now(dt.UTC),
        created_by=created_by,
        gearbox_hash=next(iter(hashes)),
        selection=selection,
        classes={k: v.to_json() for k, v in classes.items()},
        diagnosis_ids=used,
    )


def baseline_document(row: BaselineRow, records: list[DiagnosisRow]) -> dict[str, Any]:
    """The baseline as ``GET /v1/assets/{id}/baseline`` serves it: its classes and the records it rests on."""
    by_id = {r.id: r for r in records}
    classes = []
    for name, doc in sorted(row.classes.items()):
        classes.append(
            {
                "operating_class": name,
                "records": len(doc["diagnosis_ids"]),
                "diagnosis_ids": doc["diagnosis_ids"],
                "speed_rpm": doc["speed_rpm"],
                "power_kw": doc["power_kw"],
                "fault_lines": [abs(complex(*z)) for z in doc["mean"]],
                "scatter": doc["scatter"],
                "bands": doc["bands_mean"],
            }
        )
    return {
        "id": row.id,
        "asset_id": row.asset_id,
        "created_at": row.created_at,
        "created_by": row.created_by,
        "selection": row.selection,
        "classes": classes,
        "min_records_per_class": bl.MIN_RECORDS,
        "records": [
            {"diagnosis_id": d, "measured_at": by_id[d].measured_at if d in by_id else None} for d in row.diagnosis_ids
        ],
    }
