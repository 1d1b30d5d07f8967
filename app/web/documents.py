"""Stored rows as the documents the API serves (validated by the response models of :mod:`app.web.schemas`)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from app.persistence.db import AssetEventRow, AssetRow, DiagnosisRow, JobRow, SimulationRow, TemplateSetRow


def diagnosis_document(row: DiagnosisRow) -> dict[str, Any]:
    """A diagnosis (docs/api.md) from its row."""
    doc: dict[str, Any] = {
        "id": row.id,
        "asset_id": row.asset_id,
        "measured_at": row.measured_at,
        "received_at": row.received_at,
        "status": row.status,
        "record": row.record_info,
        "job_id": row.job_id,
        "evidence": [],
    }
    if row.result:
        features = dict(row.result.get("features") or {})
        doc["iso_10816_21"] = features.pop("iso_10816_21", None)
        doc["operating_point"] = row.result.get("operating_point")
        doc["features"] = features
        severity = dict(row.result.get("severity") or {})
        severity["template_set_id"] = row.template_set_id
        doc["severity"] = severity
        doc["evidence"] = list(row.result.get("evidence") or [])
        doc["quality"] = row.result.get("quality") or severity.get("quality")
    if row.error:
        doc["error"] = row.error
    doc["history"] = [
        {k: entry.get(k) for k in ("replaced_at", "template_set_id", "model_version", "state", "degree_percent")}
        for entry in row.history or []
    ]
    doc["supersedes"] = row.supersedes
    doc["superseded_by"] = row.superseded_by
    doc["corrected_fields"] = list(row.corrected_fields or [])
    return doc


def trend_point(row: DiagnosisRow) -> dict[str, Any]:
    """One diagnosis as a point of an asset's trend."""
    result = row.result or {}
    severity = result.get("severity") or {}
    features = result.get("features") or {}
    base = severity.get("baseline") or {}
    change = base.get("change") or {}
    causes = severity.get("causes") or []
    return {
        "diagnosis_id": row.id,
        "measured_at": row.measured_at,
        "status": row.status,
        "state": row.state,
        "degree_percent": row.degree_percent,
        "interval_percent": severity.get("interval_percent"),
        "speed_rpm": (result.get("operating_point") or {}).get("speed_rpm"),
        "rms": features.get("rms"),
        "kurtosis": features.get("kurtosis"),
        "fault_to_path_ratio": features.get("fault_to_path_ratio"),
        "cause": causes[0]["cause"] if causes else None,
        "baseline_change_percent": change.get("degree_percent"),
        "baseline_change_interval_percent": change.get("interval_percent"),
        "baseline_significant": base.get("significant") if base.get("covered") else None,
        "baseline_id": base.get("baseline_id") if base.get("covered") else None,
    }


def asset_summary(row: AssetRow, baseline_id: str | None = None) -> dict[str, Any]:
    """An asset of the fleet from its ``assets`` row (app/jobs/fleet.py keeps it)."""
    return {
        "asset_id": row.asset_id,
        "diagnoses": row.diagnoses,
        "latest_measured_at": row.latest_measured_at,
        "latest_diagnosis_id": row.latest_diagnosis_id,
        "state": row.state,
        "degree_percent": row.degree_percent,
        "interval_percent": row.interval_percent,
        "cause": row.cause,
        "cause_probability": row.cause_probability,
        "baseline_id": baseline_id,
        "condition": condition_summary(row.condition),
    }


def condition_summary(doc: dict[str, Any] | None) -> dict[str, Any] | None:
    """The fleet's view of an asset's fused condition (``assets.condition``)."""
    if not doc:
        return None
    keys = ("state", "degree_percent", "interval_percent", "looseness_probability", "since", "records")
    return {k: doc.get(k) for k in keys}


def trend_condition(doc: dict[str, Any] | None) -> dict[str, Any] | None:
    """What the trend draws of an asset's fused condition: its band over time, onset and projected alarm."""
    if not doc or doc.get("state") == "learning":
        return None
    keys = ("state", "path", "onset_at", "projected_alarm_at", "projected_alarm_interval")
    return {k: doc.get(k) for k in keys}


def condition_document(asset_id: str, doc: dict[str, Any]) -> dict[str, Any]:
    """``GET /v1/assets/{asset_id}/condition`` from the fleet row's ``condition``."""
    from model.diagnosis.condition import RULE

    return {"asset_id": asset_id, **doc, "rule": RULE}


def recent_point(row: Any) -> dict[str, Any]:
    """One point of an asset's recent trend (``GET /v1/assets/trends``): a diagnosis's id, time, status, state
    and degree."""
    return {
        "diagnosis_id": row.id,
        "measured_at": row.measured_at,
        "status": row.status,
        "state": row.state,
        "degree_percent": row.degree_percent,
    }


def spectrum_lines(doc: dict[str, Any], which: str) -> list[dict[str, Any]]:
    """The kinematic lines to mark: envelope (k f_c, m N f_c) or spectrum (f_m and f_m + k f_c)."""
    features = doc.get("features") or {}
    op = doc.get("operating_point") or {}
    lines: list[dict[str, Any]] = []
    if which == "envelope":
        for line in features.get("carrier_harmonics") or []:
            lines.append(
                {
                    "kind": "carrier_harmonic",
                    "order": line["order"],
                    "hz": line["hz"],
                    "label": f"{line['order']} f_c",
                    "amplitude": line.get("amplitude"),
                }
            )
        for line in features.get("planet_pass_harmonics") or []:
            lines.append(
                {
                    "kind": "planet_pass",
                    "order": line["order"],
                    "hz": line["hz"],
                    "label": f"{line['order']} N f_c",
                    "amplitude": line.get("amplitude"),
                }
            )
    else:
        if op.get("mesh_hz"):
            lines.append({"kind": "mesh", "order": 1, "hz": op["mesh_hz"], "label": "f_m", "amplitude": None})
        for line in features.get("mesh_sidebands") or []:
            k = line["order"]
            lines.append(
                {
                    "kind": "mesh_sideband",
                    "order": k,
                    "hz": line["hz"],
                    "label": f"f_m{'+' if k > 0 else '-'}{abs(k)}f_c",
                    "amplitude": line.get("amplitude"),
                }
            )
    return [line for line in lines if line["hz"] is not None and math.isfinite(line["hz"])]


def job_document(job: JobRow, waiting_on: JobRow | None) -> dict[str, Any]:
    progress = job.progress
    if waiting_on is not None and job.status == "running":
        # a diagnosis waiting on its templates advances with them
        progress = 0.05 + 0.9 * waiting_on.progress
    if job.status == "done":
        progress = 1.0
    return {
        "id": job.id,
        "kind": job.kind,
        "status": job.status,
        "progress": round(min(max(progress, 0.0), 1.0), 4),
        "result_url": job.result_url,
        "error": job.error,
        "created_at": job.created_at,
        "started_at": job.started_at,
        "finished_at": job.finished_at,
        "attempts": job.attempts,
        "waiting_for": waiting_on.id if waiting_on is not None else None,
    }


def simulation_document(row: SimulationRow, blobs: Any) -> dict[str, Any]:
    """A simulation; when done, with the outputs stored beside its signal (``simulations/<id>.json`` of the
    blob store, :mod:`app.persistence.blobs`; a folder is taken as the simulations folder, as before)."""
    doc: dict[str, Any] = {
        "id": row.id,
        "status": row.status,
        "created_at": row.created_at,
        "request": {k: v for k, v in row.params.items() if k not in ("gearbox_resolved", "simulation_id")},
        "summary": row.summary,
        "job_id": row.job_id,
        "error": row.error,
    }
    if row.status == "done":
        try:
            if isinstance(blobs, Path):
                stored = json.loads((blobs / f"{row.id}.json").read_text())
            else:
                stored = json.loads(blobs.get(f"simulations/{row.id}.json"))
        except (OSError, ValueError, KeyError):
            stored = {}
        for name in ("spectrum", "envelope", "support_stiffness", "features"):
            if name in stored:
                doc[name] = stored[name]
        doc["signal_url"] = f"/v1/simulations/{row.id}/signal"
    return doc


def template_document(row: TemplateSetRow, cache: Any = None) -> dict[str, Any]:
    """A template set from its index row; with ``cache``, the features at each degree too."""
    doc: dict[str, Any] = {
        "id": row.id,
        "gearbox": row.gearbox_name,
        "gearbox_hash": row.gearbox_hash,
        "speed_rpm": row.speed_rpm,
        "power_kw": row.power_kw,
        "fs_hz": row.fs_hz,
        "duration_s": row.duration_s,
        "degrees_percent": row.degrees,
        "model_version": row.model_version,
        "analysis_version": row.analysis_version,
        "build_seconds": row.build_seconds,
        "created_at": row.created_at,
    }
    if cache is not None:
        bank = cache.load(row.id)
        doc["features"] = bank.features if bank is not None else None
    return doc


def event_document(row: AssetEventRow) -> dict[str, Any]:
    """An asset event as ``GET /v1/assets/{asset_id}/events`` serves it."""
    return {
        "id": row.id,
        "asset_id": row.asset_id,
        "type": row.type,
        "at": row.at,
        "note": row.note,
        "created_at": row.created_at,
        "created_by": row.created_by,
    }
