"""Learned baselines: an asset with no baseline set by hand learns one from its own first records in each
operating class (docs/api.md § Condition).

Per operating class, the first :data:`LEARN_RECORDS` done records (by measured_at, then id) since the asset's
last maintenance, bearing or sensor replacement, of a quality that is not ``bad`` and not superseded by a
correction, make the class's baseline (:func:`model.diagnosis.baseline.build_class`: the aligned mean and the
scatter). A record that disagrees with the others beyond their scatter and noise is refused, and the next record
of the class takes its place. Until a class has that many, it is learning, and the condition says how many it
still needs.

The learned baseline is a function of the set of records, not of their arrival: it is recomputed under the
asset's baseline lock in the transaction that finishes one of its diagnoses, and a record posted late (a SCADA
backfill) that changes a class's first records changes its baseline. The records of that class measured after
its new window, which were judged against another reference or none, are then judged again (a re-analysis
against the asset's current baseline), so that the condition ends where records in order would have led it.

A baseline set by hand (``PUT /v1/assets/{asset_id}/baseline``) overrides learning; removing it resumes it.
Slow benign drift: a learned baseline is not moved by later records (a fault's growth would be absorbed with the
drift); it is learned again after a maintenance event. What a seasonal drift of the lines does to the condition
is not yet measured: the fleet validation's year has none (docs/validation-fleet.md, "What is not simulated").
"""

from __future__ import annotations

import datetime as dt
import json
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.core.times import iso_utc
from app.persistence.baserows import lock_baseline, retire
from app.persistence.db import AssetEventRow, BaselineRow, ConditionEvidenceRow, DiagnosisRow, JobRow
from app.persistence.jobrows import ACTIVE, JobKind, JobStatus, new_id
from model.diagnosis import baseline as bl
from model.diagnosis import condition as cond
from model.errors import InputError

#: Records per operating class a learned baseline rests on: the hand-set minimum (5) leaves four to judge each
#: record by; eight give the mean to 0.35 σ and keep learning robust to one refused record
LEARN_RECORDS = 8
#: The earliest records of an episode read to learn from (the classes a turbine visits in its first weeks)
LEARN_SCAN = 400
#: ``created_by`` of a learned baseline
LEARNED = "learned"


def is_learned(row: BaselineRow) -> bool:
    """Whether the asset's baseline was learned (not set by hand): its selection says so."""
    return bool((row.selection or {}).get("learned"))


def relearn_start(session: Session, asset_id: str) -> dt.datetime | None:
    """The asset's last maintenance, bearing or sensor replacement: learning starts again from it."""
    return session.scalar(
        select(func.max(AssetEventRow.at)).where(
            AssetEventRow.asset_id == asset_id, AssetEventRow.type.in_(cond.RELEARN_EVENTS)
        )
    )


def _readings_rated(
    rows: list[DiagnosisRow],
) -> tuple[dict[str, list[bl.Reading]], str | None, int, tuple[float, float] | None]:
    """The records' readings by operating class (those of the first record's gearbox; records that cannot serve
    left out), the gearbox hash, its planet count, and its rated speed [rpm] and power [kW]."""
    from model.diagnosis.templates import gearbox_hash
    from model.physics.parameters import resolve_gearbox

    classes: dict[str, list[bl.Reading]] = {}
    chosen: str | None = None
    planets = 0
    rated: tuple[float, float] | None = None
    # an asset's records name one gearbox, hundreds of times: each distinct one resolved and hashed once (0.4 ms a
    # record otherwise, 170 ms for the LEARN_SCAN records a diagnosis's learning reads)
    resolved: dict[str, tuple[Any, str] | None] = {}
    for r in rows:
        severity = (r.result or {}).get("severity") or {}
        if (severity.get("quality") or {}).get("level") == "bad":
            continue
        try:
            spec = r.request_metadata["gearbox_resolved"]
            known = json.dumps(spec, sort_keys=True, default=str)
        except (KeyError, TypeError, ValueError):
            continue
        if known not in resolved:
            try:
                found = resolve_gearbox(spec)
                resolved[known] = (found, gearbox_hash(found))
            except (KeyError, InputError, TypeError, ValueError):
                resolved[known] = None
        entry = resolved[known]
        if entry is None:
            continue
        box, key = entry
        if chosen is None:
            chosen, planets = key, box.gears.planets
            rated = (float(box.rated_speed_rpm), float(box.rated_power_w) / 1e3)
        if key != chosen:
            continue
        try:
            reading = bl.reading(r.id, r.result or {}, planets, box.rated_speed_rpm, box.rated_power_w / 1e3)
        except (InputError, KeyError, TypeError, ValueError):
            continue
        classes.setdefault(reading.operating_class, []).append(reading)
    return classes, chosen, planets, rated


def learn_classes(
    by_class: dict[str, list[bl.Reading]], planets: int
) -> tuple[dict[str, bl.ClassBaseline], dict[str, int]]:
    """Each class with LEARN_RECORDS records that agree: its baseline; the others: how many they still need."""
    learned: dict[str, bl.ClassBaseline] = {}
    needed: dict[str, int] = {}
    for name, members in sorted(by_class.items()):
        refused: set[str] = set()
        while True:
            chosen = [m for m in members if m.diagnosis_id not in refused][:LEARN_RECORDS]
            if len(chosen) < LEARN_RECORDS:
                needed[name] = LEARN_RECORDS - len(chosen)
                break
            try:
                learned[name] = bl.build_class(chosen, planets)
                break
            except bl.BaselineRefused as exc:
                bad = set(exc.diagnosis_ids) & {m.diagnosis_id for m in chosen}
                if not bad or len(bad) == len(chosen):
                    needed[name] = LEARN_RECORDS
                    break
                refused |= bad
    return learned, needed


def learning_status(session: Session, asset_id: str) -> dict[str, Any]:
    """What learning still needs, per class the asset's records have visited: ``{"records_per_class",
    "classes": {class: records still needed}}`` (a learned class: 0)."""
    start = relearn_start(session, asset_id)
    by_class, _, planets, _ = _readings_rated(_episode_rows(session, asset_id, start))
    learned, needed = learn_classes(by_class, planets) if by_class else ({}, {})
    return {
        "records_per_class": LEARN_RECORDS,
        "since": iso_utc(start),
        "classes": {**{k: 0 for k in learned}, **needed},
    }


def _episode_rows(session: Session, asset_id: str, start: dt.datetime | None) -> list[DiagnosisRow]:
    query = select(DiagnosisRow).where(
        DiagnosisRow.asset_id == asset_id, DiagnosisRow.status == "done", DiagnosisRow.superseded_by.is_(None)
    )
    if start is not None:
        query = query.where(DiagnosisRow.measured_at >= start)
    return list(session.scalars(query.order_by(DiagnosisRow.measured_at, DiagnosisRow.id).limit(LEARN_SCAN)))


def learn(session: Session, asset_id: str) -> list[str]:
    """Bring the asset's learned baseline in step with its records, in the caller's transaction (under the
    asset's baseline lock); the ids of the diagnoses queued to be judged again. Nothing when a baseline set by
    hand stands."""
    current = lock_baseline(session, asset_id)
    if current is not None and not is_learned(current):
        return []
    start = relearn_start(session, asset_id)
    by_class, box_hash, planets, rated = _readings_rated(_episode_rows(session, asset_id, start))
    learned, _ = learn_classes(by_class, planets) if by_class else ({}, {})
    wanted = {name: sorted(c.diagnosis_ids) for name, c in learned.items()}
    have = {name: sorted(doc["diagnosis_ids"]) for name, doc in (current.classes or {}).items()} if current else {}
    if wanted == have and (current is not None or not learned):
        return []
    if current is not None:
        retire(session, current)
    if not learned or box_hash is None:
        return []
    row = BaselineRow(
        id=new_id("bl"),
        asset_id=asset_id,
        created_by=LEARNED,
        gearbox_hash=box_hash,
        selection={
            "learned": True,
            "since": iso_utc(start),
            "records_per_class": LEARN_RECORDS,
        },
        classes={name: c.to_json() for name, c in learned.items()},
        diagnosis_ids=sorted({d for c in learned.values() for d in c.diagnosis_ids}),
    )
    session.add(row)
    session.flush()
    changed = {name for name in learned if wanted[name] != have.get(name)}
    return _queue_rejudging(session, asset_id, {name: learned[name] for name in changed}, by_class, rated)


def _queue_rejudging(
    session: Session,
    asset_id: str,
    changed: dict[str, bl.ClassBaseline],
    by_class: dict[str, list[bl.Reading]],
    rated: tuple[float, float] | None,
) -> list[str]:
    """Queue a re-analysis against the asset's baseline for each done record of a ``changed`` class measured
    after its window that is not judged against the class's new reference."""
    if not changed:
        return []
    times = dict(
        session.execute(
            select(DiagnosisRow.id, DiagnosisRow.measured_at).where(
                DiagnosisRow.id.in_(sorted({d for c in changed.values() for d in c.diagnosis_ids}))
            )
        ).all()
    )
    ends = {name: max(times[d] for d in c.diagnosis_ids) for name, c in changed.items()}
    references = {name: bl.class_reference(c) for name, c in changed.items()}
    # the class of each record: its evidence says it; a record without evidence (judged alone, its class not yet
    # learned) is known from the readings of the scan, and a later one from its result
    evidence = dict(
        session.execute(
            select(ConditionEvidenceRow.diagnosis_id, ConditionEvidenceRow.reference).where(
                ConditionEvidenceRow.asset_id == asset_id
            )
        ).all()
    )
    scanned = {r.diagnosis_id: name for name, members in by_class.items() for r in members}
    later = session.execute(
        select(DiagnosisRow.id, DiagnosisRow.measured_at, DiagnosisRow.result).where(
            DiagnosisRow.asset_id == asset_id,
            DiagnosisRow.status == "done",
            DiagnosisRow.superseded_by.is_(None),
            DiagnosisRow.measured_at > min(ends.values()),
        )
    ).all()
    todo = []
    for diagnosis_id, measured_at, result in later:
        ref = evidence.get(diagnosis_id)
        name = ref.split(":")[0] if ref else scanned.get(diagnosis_id) or _class_of(result, rated)
        if name in changed and measured_at > ends[name] and ref != references[name]:
            todo.append(diagnosis_id)
    return _queue(session, asset_id, todo)


def _queue(session: Session, asset_id: str, todo: list[str]) -> list[str]:
    """Queue a re-analysis against the asset's current baseline for each of ``todo`` that has none queued or
    running; the ids queued."""
    if not todo:
        return []
    active = set(
        session.scalars(
            select(JobRow.dedup_key).where(
                JobRow.kind == JobKind.REANALYSIS,
                JobRow.status.in_(ACTIVE),
                JobRow.dedup_key.in_([f"re:{d}" for d in todo]),
            )
        )
    )
    queued = []
    for diagnosis_id in todo:
        if f"re:{diagnosis_id}" in active:
            continue
        queued.append(diagnosis_id)
        session.add(
            JobRow(
                id=new_id("job"),
                kind=JobKind.REANALYSIS,
                status=JobStatus.QUEUED,
                progress=0.0,
                params={"diagnosis_id": diagnosis_id, "rejudge": True},
                dedup_key=f"re:{diagnosis_id}",
                owner="learned-baseline",
                asset_id=asset_id,
                result_url=f"/v1/diagnoses/{diagnosis_id}",
                attempts=0,
            )
        )
    return queued


def _class_of(result: dict[str, Any] | None, rated: tuple[float, float] | None) -> str | None:
    """The operating class of a stored result (its speed and power, on the gearbox's rated ones)."""
    op = (result or {}).get("operating_point") or {}
    if rated is None or op.get("speed_rpm") is None or op.get("power_kw") is None:
        return None
    return bl.operating_class(float(op["speed_rpm"]), float(op["power_kw"]), rated[0], rated[1])


def learn_after(session: Session, row: DiagnosisRow) -> list[str]:
    """:func:`learn` after ``row`` (a diagnosis of the asset) finished; the ids queued to be judged again.

    Learning is skipped when the record cannot change the learned baseline: one stands, covers the record's
    class, and the record is newer than that class's window. Either way, a record newer than its class's
    window that was judged against another reference (its job started before the baseline it now has was
    committed) is queued to be judged again: so the last of concurrent jobs leaves no record judged against a
    baseline that is gone."""
    # under the baseline's lock, always: a concurrent transaction that is replacing the baseline commits first,
    # so this record is checked against the baseline that stands (read without it, a record judged against the
    # one replaced stayed so on PostgreSQL: the other transaction skipped it while its job still ran)
    current = lock_baseline(session, row.asset_id)
    if current is not None and not is_learned(current):
        return []
    queued: list[str] = []
    window = _window_of(session, current, row)
    if window is None or row.measured_at <= window[1]:
        queued = learn(session, row.asset_id)
        current = session.scalar(select(BaselineRow).where(BaselineRow.asset_id == row.asset_id))
    window = _window_of(session, current, row)
    if window is not None and row.id not in queued:
        reference, end = window
        base = ((row.result or {}).get("severity") or {}).get("baseline") or {}
        if row.measured_at > end and base.get("reference") != reference:
            queued += _queue(session, row.asset_id, [row.id])
    return queued


def _window_of(session: Session, current: BaselineRow | None, row: DiagnosisRow) -> tuple[str, dt.datetime] | None:
    """The reference and window end of the learned class ``row`` falls in, or None (no baseline, or its class
    not learned)."""
    if current is None:
        return None
    name = _class_of(row.result, _rated(row))
    doc = (current.classes or {}).get(name or "")
    if doc is None:
        return None
    newest = select(func.max(DiagnosisRow.measured_at)).where(DiagnosisRow.id.in_(doc["diagnosis_ids"]))
    end = session.scalar(newest)
    if end is None:
        return None
    return bl.class_reference(bl.ClassBaseline.from_json(doc)), end


def _rated(row: DiagnosisRow) -> tuple[float, float] | None:
    from model.physics.parameters import resolve_gearbox

    try:
        box = resolve_gearbox(row.request_metadata["gearbox_resolved"])
    except (KeyError, InputError, TypeError, ValueError):
        return None
    return float(box.rated_speed_rpm), float(box.rated_power_w) / 1e3
