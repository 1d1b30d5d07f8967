"""An asset's condition, fused over its records (:mod:`model.diagnosis.condition`), kept in step with them.

Two derived things, both written in the transaction that changes what they derive from, as the fleet table is
(:mod:`app.persistence.assets`):

- ``condition_evidence``: one row per done diagnosis that a baseline judged (its ``severity.baseline.likelihood``):
  written, replaced or removed whenever a diagnosis's result or status changes (a job finishing, a correction
  superseding it, a re-analysis).
- ``assets.condition``: the condition fused from the asset's evidence against its current baseline, since its
  last maintenance or bearing replacement. Recomputed from all of that evidence, never updated by a delta, so
  it is a function of the set of records: arrival order, repeats and which node wrote what do not change it.

Which records count. A diagnosis counts when it is done, not superseded by a correction, judged against the
asset's current baseline (a hand-set one), in an operating class the baseline covers, with a quality that is not
``bad``. Records judged against an earlier baseline do not: their change is from another reference.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable
from typing import Any

import numpy as np
from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.orm import Session

from app.core.times import iso_utc
from app.persistence import outbox
from app.persistence.db import (
    AssetEventRow,
    AssetRow,
    BaselineRow,
    ConditionEvidenceRow,
    DiagnosisRow,
    RetiredBaselineRow,
)
from app.persistence.learning import LEARN_RECORDS, is_learned, learning_status
from model.diagnosis import condition as cond
from model.diagnosis.baseline import MIN_RECORDS

#: The order of a condition's state, most severe first (the fleet's ``sort=-condition``); 0: not computed
CONDITION_RANK: dict[str, int] = {"alarm": 4, "watch": 3, "normal": 2, "learning": 1}
_EVIDENCE = "planetscope.evidence"
_CONDITIONS = "planetscope.conditions"


def evidence_values(row: DiagnosisRow) -> dict[str, Any] | None:
    """The ``condition_evidence`` row of a diagnosis, or None when it tells the condition nothing (not done,
    superseded, not judged against a baseline, or its class not covered)."""
    if row.status != "done" or row.superseded_by is not None or not row.result:
        return None
    severity = row.result.get("severity") or {}
    base = severity.get("baseline") or {}
    likelihood = base.get("likelihood") if base.get("covered") else None
    if not likelihood or not likelihood.get("log") or not base.get("baseline_id") or not base.get("reference"):
        return None
    grid = likelihood.get("degree_percent") or []
    step = float(grid[1] - grid[0]) if len(grid) > 1 else 1.0
    return {
        "diagnosis_id": row.id,
        "asset_id": row.asset_id,
        "measured_at": row.measured_at,
        "baseline_id": str(base["baseline_id"]),
        "operating_class": str(base["operating_class"]),
        "reference": str(base["reference"]),
        "quality": str((severity.get("quality") or {}).get("level") or "good"),
        "degree_step": step,
        "log_likelihood": list(likelihood.get("log") or []),
        "unexplained_log": float(likelihood.get("unexplained_log", -np.inf)),
    }


#: the diagnosis attributes the evidence derives from
_SOURCES = ("status", "result", "superseded_by", "measured_at", "asset_id")


def note_changes(session: Session) -> None:
    """After a flush: the diagnoses whose evidence may have changed (a new done one; one whose status, result,
    supersession, time or asset changed; one deleted), and the assets whose condition may have (those, and the
    assets whose events or baseline changed). A new pending diagnosis changes nothing: no recompute."""
    from sqlalchemy import inspect

    evidence: dict[str, DiagnosisRow | None] = session.info.setdefault(_EVIDENCE, {})
    assets: set[str] = session.info.setdefault(_CONDITIONS, set())
    for obj in session.new:
        if isinstance(obj, DiagnosisRow) and obj.status == "done":
            evidence[obj.id] = obj
            assets.add(obj.asset_id)
        elif isinstance(obj, AssetEventRow | BaselineRow | RetiredBaselineRow):
            assets.add(obj.asset_id)
    for obj in session.dirty:
        if isinstance(obj, DiagnosisRow):
            state = inspect(obj)
            if any(state.attrs[name].history.has_changes() for name in _SOURCES):
                evidence[obj.id] = obj
                assets.add(obj.asset_id)
                assets.update(a for a in state.attrs.asset_id.history.deleted if a)
        elif isinstance(obj, AssetEventRow | BaselineRow | RetiredBaselineRow):
            assets.add(obj.asset_id)
    for obj in session.deleted:
        if isinstance(obj, DiagnosisRow):
            evidence[obj.id] = None
            assets.add(obj.asset_id)
        elif isinstance(obj, AssetEventRow | BaselineRow | RetiredBaselineRow):
            assets.add(obj.asset_id)


def write_noted(session: Session) -> set[str]:
    """Before a commit: write the noted diagnoses' evidence; return the assets whose condition to recompute."""
    evidence = session.info.pop(_EVIDENCE, None) or {}
    assets = session.info.pop(_CONDITIONS, None) or set()
    if evidence:
        session.execute(delete(ConditionEvidenceRow).where(ConditionEvidenceRow.diagnosis_id.in_(list(evidence))))
        rows = [v for v in (evidence_values(r) for r in evidence.values() if r is not None) if v is not None]
        if rows:
            session.execute(insert(ConditionEvidenceRow), rows)
    return assets


def _epoch(t: dt.datetime) -> float:
    return (t if t.tzinfo else t.replace(tzinfo=dt.UTC)).timestamp()


def episode_start(session: Session, asset_id: str) -> dt.datetime | None:
    """The time of the asset's last maintenance or bearing replacement (the fit is new from then), or None."""
    return session.scalar(
        select(func.max(AssetEventRow.at)).where(
            AssetEventRow.asset_id == asset_id, AssetEventRow.type.in_(cond.RESET_EVENTS)
        )
    )


def compute(session: Session, asset_id: str) -> dict[str, Any]:
    """The asset's condition now, from its evidence against its current baseline since its episode began."""
    baseline = session.scalar(select(BaselineRow).where(BaselineRow.asset_id == asset_id))
    start = episode_start(session, asset_id)
    if baseline is None:
        learning: dict[str, Any] = {
            "baseline": None,
            **learning_status(session, asset_id),
            "how": f"the asset learns its baseline from its first {LEARN_RECORDS} healthy records in each "
            f"operating class, or one is set by hand from at least {MIN_RECORDS} "
            "(PUT /v1/assets/{asset_id}/baseline)",
        }
        out: dict[str, Any] = cond.fuse([], learning=learning).as_dict()
        out.update(baseline_id=None, episode_start=iso_utc(start))
        return out
    references = class_windows(session, baseline)
    query = select(ConditionEvidenceRow).where(
        ConditionEvidenceRow.asset_id == asset_id,
        ConditionEvidenceRow.reference.in_([ref for ref, _ in references.values()]),
    )
    if start is not None:
        query = query.where(ConditionEvidenceRow.measured_at >= start)
    found = session.scalars(query.order_by(ConditionEvidenceRow.measured_at, ConditionEvidenceRow.diagnosis_id))
    # a record counts when it is newer than every record its class's baseline rests on (those are the reference,
    # and a record among them that the baseline refused is not a change since it)
    rows = [
        r
        for r in found
        if r.operating_class in references
        and references[r.operating_class][0] == r.reference
        and _epoch(r.measured_at) > references[r.operating_class][1]
    ]
    evidence = [
        cond.Evidence(
            at_s=_epoch(r.measured_at),
            diagnosis_id=r.diagnosis_id,
            degree_percent=r.degree_step * np.arange(len(r.log_likelihood)),
            log_likelihood=np.array([-np.inf if v is None else float(v) for v in r.log_likelihood]),
            unexplained_log_evidence=float(r.unexplained_log),
            quality=r.quality,
        )
        for r in rows
    ]
    learning = {"baseline": baseline.id, "learned": is_learned(baseline)}
    if not evidence:
        # nothing counts yet: which classes the baseline covers, and (learned) what the others still need
        learning.update(learning_status(session, asset_id) if is_learned(baseline) else {})
        learning["covered"] = sorted(baseline.classes or {})
    result = cond.fuse(evidence, episode_start_s=_epoch(start) if start else None, learning=learning)
    out = dict(result.as_dict())
    out.update(baseline_id=baseline.id, episode_start=iso_utc(start), history=result.history)
    return out


def class_windows(session: Session, baseline: BaselineRow) -> dict[str, tuple[str, float]]:
    """Each class of ``baseline``: its reference (:func:`model.diagnosis.baseline.class_reference`) and the time
    of the newest record it rests on [s since the epoch]."""
    from model.diagnosis import baseline as bl

    classes = {name: bl.ClassBaseline.from_json(doc) for name, doc in (baseline.classes or {}).items()}
    ids = sorted({d for c in classes.values() for d in c.diagnosis_ids})
    times = dict(
        session.execute(select(DiagnosisRow.id, DiagnosisRow.measured_at).where(DiagnosisRow.id.in_(ids))).all()
    )
    return {
        name: (
            bl.class_reference(c),
            max((_epoch(times[d]) for d in c.diagnosis_ids if d in times), default=float("-inf")),
        )
        for name, c in classes.items()
    }


def refresh_conditions(session: Session, asset_ids: Iterable[str]) -> None:
    """Recompute the condition of each asset that has a fleet row, in the session's transaction (after
    :func:`app.persistence.assets.refresh_assets`, which took each asset's advisory lock on PostgreSQL: two
    transactions that change one asset's records compute its condition one after the other, the second from
    both)."""
    for asset_id in sorted(set(asset_ids)):
        found = session.execute(select(AssetRow.condition_state).where(AssetRow.asset_id == asset_id)).one_or_none()
        if found is None:
            continue
        before = found[0]
        doc = compute(session, asset_id)
        outbox.state_changed(session, asset_id, before, doc)
        session.execute(
            update(AssetRow)
            .where(AssetRow.asset_id == asset_id)
            .values(condition=doc, condition_state=doc["state"], condition_rank=CONDITION_RANK.get(doc["state"], 0))
            .execution_options(synchronize_session=False)
        )
