"""An asset's condition, fused over its records (:mod:`model.diagnosis.condition`), kept in step with them.

Two derived things, both written in the transaction that changes what they derive from, as the fleet table is
(:mod:`app.persistence.assets`):

- ``condition_evidence``: one row per done diagnosis that a baseline judged (its ``severity.baseline.likelihood``):
  written, replaced or removed whenever a diagnosis's result or status changes (a job finishing, a correction
  superseding it, a re-analysis).
- ``assets.condition``: the condition fused from the asset's evidence against its current baseline, since its
  last maintenance or bearing replacement. It is a function of the set of records: arrival order, repeats and
  which node wrote what do not change it.
- ``condition_filters``: the asset's filter (:class:`model.diagnosis.condition.PathFilter`) kept after its
  newest record, so that a record arriving after it costs one step of the filter, not the whole history. A kept
  filter given the records after it answers what fusing all of them answers, to the last digit; it is used only
  while nothing it took has changed: it is dropped in the transaction that writes or removes evidence at or
  before its newest record (a record arriving out of order, a re-analysis, a correction), it is not used when the
  baseline's references, the episode or the model's constants differ from the ones it was built under, nor when
  the evidence rows up to it are not the count it took. Then the whole history is fused again.

A re-analysis changes records anywhere in an asset's history, so each one drops the filter, and fusing the
whole history again at each of an asset's n re-analyses would cost n fuses of it (a year at 8 records a day:
about 1.2 s each). Instead the asset's condition waits for its last re-analysis (:func:`defer_to_reanalysis`):
while others of its re-analyses are queued or running, a re-analysis's transaction drops the filter and marks
the condition it leaves with ``reanalysis_pending`` (how many are left); the transaction that ends the last
one, done, failed or cancelled, fuses the history once. A new record meanwhile computes the condition as ever.

Which records count. A diagnosis counts when it is done, not superseded by a correction, judged against the
asset's current baseline (a hand-set one), in an operating class the baseline covers, with a quality that is not
``bad``. Records judged against an earlier baseline do not: their change is from another reference.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from sqlalchemy import and_, delete, false, func, insert, or_, select, text, update
from sqlalchemy.orm import Session

from app.core.times import iso_utc
from app.persistence import outbox
from app.persistence.db import (
    ACTIVE_REANALYSIS,
    AssetEventRow,
    AssetRow,
    BaselineRow,
    ConditionEvidenceRow,
    ConditionFilterRow,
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
_FILTERS = "planetscope.condition_filters"
_DEFERRED = "planetscope.condition_deferred"
log = logging.getLogger("planetscope.conditions")
#: a kept filter is written again once this many records have been given to it since it was kept: the records
#: after it are read and stepped through at each recompute, and a year's filter is some 0.6 MB to write
KEEP_EVERY_RECORDS = 8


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
        ids = list(evidence)
        # the rows replaced or removed, as the delete found them
        touched = [
            (str(a), t)
            for a, t in session.execute(
                delete(ConditionEvidenceRow)
                .where(ConditionEvidenceRow.diagnosis_id.in_(ids))
                .returning(ConditionEvidenceRow.asset_id, ConditionEvidenceRow.measured_at)
            )
        ]
        rows = [v for v in (evidence_values(r) for r in evidence.values() if r is not None) if v is not None]
        if rows:
            session.execute(insert(ConditionEvidenceRow), rows)
        touched += [(r["asset_id"], r["measured_at"]) for r in rows]
        earliest: dict[str, float] = session.info.setdefault(_FILTERS, {})
        for asset_id, at in touched:
            t = _epoch(at)
            earliest[asset_id] = min(t, earliest.get(asset_id, t))
            assets.add(asset_id)
    return assets


def defer_to_reanalysis(session: Session, asset_id: str) -> None:
    """In a re-analysis job's transaction (it ended: done, failed or cancelled): the asset's condition is
    recomputed at its commit only when no other re-analysis of the asset is queued or running then; else the
    condition stays as it was, marked ``reanalysis_pending`` (:func:`refresh_conditions` decides, under the
    asset's lock, so that of two re-analyses ending together the later one computes it)."""
    session.info.setdefault(_DEFERRED, set()).add(asset_id)
    session.info.setdefault(_CONDITIONS, set()).add(asset_id)


#: the predicate of the partial index ix_jobs_active_reanalysis, as literals: a planner uses a partial index only
#: for a query whose terms imply its own, and bound parameters imply nothing (SQLite matches them never, PostgreSQL
#: not in a generic plan)
_ACTIVE_REANALYSIS = text(ACTIVE_REANALYSIS)


def reanalyses_pending(session: Session, asset_id: str) -> int:
    """The asset's re-analysis jobs queued or running, as this transaction sees them."""
    from app.persistence.db import JobRow

    return int(
        session.scalar(select(func.count()).select_from(JobRow).where(JobRow.asset_id == asset_id, _ACTIVE_REANALYSIS))
        or 0
    )


def _mark_pending(session: Session, asset_id: str, pending: int) -> None:
    """The condition as it was computed last, with how many of the asset's re-analyses are still to end."""
    doc = session.scalar(select(AssetRow.condition).where(AssetRow.asset_id == asset_id))
    if doc is None:
        return  # never computed: a read computes it (GET /v1/assets/{asset_id}/condition)
    session.execute(
        update(AssetRow)
        .where(AssetRow.asset_id == asset_id)
        .values(condition={**doc, "reanalysis_pending": pending})
        .execution_options(synchronize_session=False)
    )


def _drop_filter_after(session: Session, asset_id: str, t: float) -> None:
    """Drop the asset's kept filter when its evidence changed at or before the filter's newest record (``t`` [s
    since the epoch]: the earliest change): what it took is no longer the evidence. A record after it is only the
    filter's next step. Under the asset's lock (:func:`refresh_conditions`), so that a transaction stepping the
    filter and one dropping it take their turns."""
    session.execute(
        delete(ConditionFilterRow).where(ConditionFilterRow.asset_id == asset_id, ConditionFilterRow.last_at >= t)
    )


def _epoch(t: dt.datetime) -> float:
    return (t if t.tzinfo else t.replace(tzinfo=dt.UTC)).timestamp()


def episode_start(session: Session, asset_id: str) -> dt.datetime | None:
    """The time of the asset's last maintenance or bearing replacement (the fit is new from then), or None."""
    return session.scalar(
        select(func.max(AssetEventRow.at)).where(
            AssetEventRow.asset_id == asset_id, AssetEventRow.type.in_(cond.RESET_EVENTS)
        )
    )


def filter_key(baseline_id: str, references: dict[str, tuple[str, float]], start_s: float | None) -> str:
    """What an asset's filter is built under: its baseline's classes (their references and windows), its episode's
    start and the model's constants (:func:`model.diagnosis.condition.fingerprint`)."""
    import hashlib

    parts = (baseline_id, sorted(references.items()), start_s, cond.fingerprint())
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:40]


def _datetime(t: float) -> dt.datetime:
    """A time [s since the epoch] taken from a stored one (:func:`_epoch`) as that stored time again: to the
    microsecond, which a double keeps for these dates."""
    return dt.datetime.fromtimestamp(t, dt.UTC)


def _counting(asset_id: str, references: dict[str, tuple[str, float]], start: dt.datetime | None) -> list[Any]:
    """The conditions of the asset's evidence rows that count against ``references`` since ``start``: a record
    counts when its class's reference is the baseline's and it is newer than every record that class rests on
    (those are the reference, and a record among them that the baseline refused is not a change since it)."""
    classes = [
        and_(
            ConditionEvidenceRow.operating_class == name,
            ConditionEvidenceRow.reference == ref,
            *([ConditionEvidenceRow.measured_at > _datetime(after)] if math.isfinite(after) else []),
        )
        for name, (ref, after) in sorted(references.items())
    ]
    where = [ConditionEvidenceRow.asset_id == asset_id, or_(*classes) if classes else false()]
    if start is not None:
        where.append(ConditionEvidenceRow.measured_at >= start)
    return where


def _counted(
    session: Session,
    asset_id: str,
    references: dict[str, tuple[str, float]],
    start: dt.datetime | None,
    since: dt.datetime | None = None,
) -> list[ConditionEvidenceRow]:
    """The asset's evidence rows that count (:func:`_counting`), from ``since`` on when given, in time order."""
    query = select(ConditionEvidenceRow).where(*_counting(asset_id, references, start))
    if since is not None:
        query = query.where(ConditionEvidenceRow.measured_at >= since)
    return list(session.scalars(query.order_by(ConditionEvidenceRow.measured_at, ConditionEvidenceRow.diagnosis_id)))


def _evidence(rows: Iterable[ConditionEvidenceRow]) -> list[cond.Evidence]:
    return [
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


def _kept_filter(
    session: Session, asset_id: str, key: str, references: dict[str, tuple[str, float]], start: dt.datetime | None
) -> tuple[cond.PathFilter, ConditionFilterRow] | None:
    """The asset's kept filter when it was built under ``key`` and the evidence up to it is still what it took."""
    row = session.get(ConditionFilterRow, asset_id, populate_existing=True)
    if row is None or row.key != key:
        return None
    try:
        kept = cond.PathFilter.from_bytes(row.state)
    except ValueError as exc:
        log.info("asset %s: its kept condition filter is not used (%s); fusing its history again", asset_id, exc)
        return None
    if kept.last_key is None or kept.last_key[0] != row.last_at:
        return None
    upto = session.scalar(
        select(func.count())
        .select_from(ConditionEvidenceRow)
        .where(*_counting(asset_id, references, start), ConditionEvidenceRow.measured_at <= _datetime(row.last_at))
    )
    return (kept, row) if upto == row.rows else None


def compute(session: Session, asset_id: str, keep: bool = False) -> dict[str, Any]:
    """The asset's condition now, from its evidence against its current baseline since its episode began: its kept
    filter stepped through the records after it, or else all of them. ``keep``: write the filter back (the
    recompute in a diagnosis's transaction does; a read does not)."""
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
    start_s = _epoch(start) if start else None
    key = filter_key(baseline.id, references, start_s)
    found = _kept_filter(session, asset_id, key, references, start)
    filt: cond.PathFilter | None = None
    taken = 0
    if found is not None:
        filt, kept_row = found
        since = _datetime(kept_row.last_at - 1.0)
        assert filt.last_key is not None
        last_key = filt.last_key
        rows = [
            r
            for r in _counted(session, asset_id, references, start, since)
            if (_epoch(r.measured_at), r.diagnosis_id) > last_key
        ]
        evidence = sorted(_evidence(rows), key=lambda e: (e.at_s, e.diagnosis_id))
        taken = kept_row.rows
        counted = [e for e in evidence if e.quality != "bad"]
        if counted and cond.onset_step_days((counted[-1].at_s - filt.start) / cond.DAY_S) != filt.step:
            filt = None  # the episode has outgrown the filter's onset grid: a coarser one, from the start
    fresh = filt is None
    if fresh:
        rows = _counted(session, asset_id, references, start)
        evidence = _evidence(rows)
        filt = cond.start_filter(evidence, episode_start_s=start_s)
        taken = 0
        evidence = sorted(evidence, key=lambda e: (e.at_s, e.diagnosis_id))  # ids are the rows' key: no repeats
    learning = {"baseline": baseline.id, "learned": is_learned(baseline)}
    if taken + len(evidence) == 0:
        # nothing counts yet: which classes the baseline covers, and (learned) what the others still need
        learning.update(learning_status(session, asset_id) if is_learned(baseline) else {})
        learning["covered"] = sorted(baseline.classes or {})
    if filt is None:
        result = cond.fuse([], learning=learning)
    else:
        for e in evidence:
            filt.add(e)
        result = filt.condition(learning=learning)
        if keep and filt.last_key is not None and (fresh or len(evidence) >= KEEP_EVERY_RECORDS):
            _keep(session, asset_id, key, filt, taken + len(evidence))
    out = dict(result.as_dict())
    out.update(baseline_id=baseline.id, episode_start=iso_utc(start), history=result.history)
    return out


def _keep(session: Session, asset_id: str, key: str, filt: cond.PathFilter, rows: int) -> None:
    """Write the asset's filter (replacing any kept before)."""
    assert filt.last_key is not None
    session.execute(delete(ConditionFilterRow).where(ConditionFilterRow.asset_id == asset_id))
    session.execute(
        insert(ConditionFilterRow).values(
            asset_id=asset_id,
            key=key,
            last_at=filt.last_key[0],
            rows=rows,
            state=filt.to_bytes(),
            updated_at=dt.datetime.now(dt.UTC),
        )
    )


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
    changed: dict[str, float] = session.info.pop(_FILTERS, None) or {}
    deferred: set[str] = session.info.pop(_DEFERRED, None) or set()
    for asset_id in sorted(set(asset_ids) | set(changed) | deferred):
        if asset_id in changed:
            _drop_filter_after(session, asset_id, changed[asset_id])
        found = session.execute(select(AssetRow.condition_state).where(AssetRow.asset_id == asset_id)).one_or_none()
        if found is None:
            continue
        if asset_id in deferred:
            pending = reanalyses_pending(session, asset_id)
            if pending:
                _mark_pending(session, asset_id, pending)
                continue
        before = found[0]
        doc = compute(session, asset_id, keep=True)
        outbox.state_changed(session, asset_id, before, doc)
        session.execute(
            update(AssetRow)
            .where(AssetRow.asset_id == asset_id)
            .values(condition=doc, condition_state=doc["state"], condition_rank=CONDITION_RANK.get(doc["state"], 0))
            .execution_options(synchronize_session=False)
        )
