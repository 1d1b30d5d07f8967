"""Every query the routes make, in one place: the routes hold no SQL.

Each function takes a SQLAlchemy session first and is run off the event loop
by :func:`app.web.routes.common.in_db`. Functions that write commit their own
transaction.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, delete, func, or_, select, update
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.persistence import learning
from app.persistence.assets import STATE_RANK, TREND_COLUMNS, newest_per_asset
from app.persistence.baserows import lock_baseline, retire
from app.persistence.db import (
    AssetEventRow,
    AssetRow,
    BaselineRow,
    DiagnosisRow,
    JobRow,
    RecordRow,
    RetiredBaselineRow,
    SimulationRow,
    TemplateSetRow,
    utcnow,
)
from app.persistence.jobrows import ACTIVE, JobKind, JobStatus, active_template_job, new_id, new_template_job

#: A cursor: the sort values of the last row of a page.
Cursor = dict[str, Any]


def page(rows: list[Any], limit: int, cursor_of: Callable[[Any], Cursor]) -> tuple[list[Any], Cursor | None]:
    """The first ``limit`` of ``limit + 1`` fetched rows, and the cursor of the next page (None on the last)."""
    if len(rows) > limit:
        rows = rows[:limit]
        return rows, cursor_of(rows[-1])
    return rows, None


# ------------------------------------------------------------------ diagnoses
def dedup_key(asset_id: str, measured_at: dt.datetime, sha256: str) -> str:
    """sha256 of (asset, measured_at in UTC, content): the same record posted twice is one diagnosis."""
    stamp = measured_at.astimezone(dt.UTC).isoformat(timespec="microseconds")
    return hashlib.sha256(f"{asset_id}\n{stamp}\n{sha256}".encode()).hexdigest()


class IdempotencyConflict(Exception):
    """An Idempotency-Key was used before for another record."""


def find_repeat(session: Session, owner: str, idempotency_key: str | None, dedup: str) -> DiagnosisRow | None:
    """The earlier diagnosis this post repeats; :class:`IdempotencyConflict` when its key names another record."""
    if idempotency_key is not None:
        row = session.scalars(
            select(DiagnosisRow).where(
                DiagnosisRow.idempotency_owner == owner, DiagnosisRow.idempotency_key == idempotency_key
            )
        ).first()
        if row is not None:
            if row.dedup_key != dedup:
                raise IdempotencyConflict()
            return row
    row = session.scalars(select(DiagnosisRow).where(DiagnosisRow.dedup_key == dedup)).first()
    return current(session, row) if row is not None else None


#: the longest chain of corrections followed to a record's current diagnosis (a guard, never reached in use)
MAX_CORRECTIONS = 1000


def current(session: Session, row: DiagnosisRow) -> DiagnosisRow:
    """The diagnosis that is the record's reading now: ``row``, or the last of the corrections that superseded it
    (a repost without an Idempotency-Key finds the record's current diagnosis)."""
    for _ in range(MAX_CORRECTIONS):
        if row.superseded_by is None:
            return row
        after = session.get(DiagnosisRow, row.superseded_by)
        if after is None:
            return row
        row = after
    return row


def _diagnosis_job(job_id: str, diagnosis_id: str, owner: str, asset_id: str, quota_exempt: bool) -> JobRow:
    """The queued job that runs diagnosis ``diagnosis_id`` (an upload's or a correction's)."""
    return JobRow(
        id=job_id,
        kind=JobKind.DIAGNOSIS,
        status=JobStatus.QUEUED,
        progress=0.0,
        params={"diagnosis_id": diagnosis_id, "quota_exempt": quota_exempt},
        owner=owner,
        asset_id=asset_id,
        result_url=f"/v1/diagnoses/{diagnosis_id}",
        attempts=0,
    )


def accept_diagnosis(
    session: Session,
    *,
    owner: str,
    idempotency_key: str | None,
    dedup: str,
    sha: str,
    size: int,
    meta: dict[str, Any],
    record_info: dict[str, Any],
    asset_id: str,
    measured_at: dt.datetime,
    quota_exempt: bool = False,
) -> tuple[DiagnosisRow, bool]:
    """Store the diagnosis and its job in one transaction; (row, created)."""
    found = find_repeat(session, owner, idempotency_key, dedup)
    if found is not None:
        return found, False
    # inserted unless it is there, in one statement: a concurrent post of the same content may insert it first,
    # and a refusal of that content may be deleting it (PostgreSQL then waits for that transaction, and inserts)
    insert = sqlite_insert if session.get_bind().dialect.name == "sqlite" else postgresql_insert
    session.execute(
        insert(RecordRow)
        .values(sha256=sha, size_bytes=size, created_at=utcnow())
        .on_conflict_do_nothing(index_elements=["sha256"])
    )
    diagnosis_id, job_id = new_id("dg"), new_id("job")
    row = DiagnosisRow(
        id=diagnosis_id,
        asset_id=asset_id,
        measured_at=measured_at,
        received_at=utcnow(),
        status="pending",
        record_sha256=sha,
        record_info=record_info,
        request_metadata=meta,
        dedup_key=dedup,
        idempotency_owner=owner,
        idempotency_key=idempotency_key,
        job_id=job_id,
        owner=owner,
    )
    session.add(row)
    session.add(_diagnosis_job(job_id, diagnosis_id, owner, asset_id, quota_exempt))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        found = find_repeat(session, owner, idempotency_key, dedup)
        if found is None:
            raise
        return found, False
    return row, True


def correction_dedup(dedup: str, diagnosis_id: str) -> str:
    """The dedup key of a correction (unique, like every diagnosis's): the record's, with the correction's id. A
    repost of the record finds the diagnosis that holds the record's own key and follows it to its correction."""
    return hashlib.sha256(f"{dedup}\ncorrection\n{diagnosis_id}".encode()).hexdigest()


class RecordGone(Exception):
    """The record of the diagnosis to correct is not stored (refused by the analysis, its bytes released)."""


def accept_correction(
    session: Session,
    *,
    diagnosis_id: str,
    owner: str,
    meta: dict[str, Any],
    record_info: dict[str, Any],
    corrected_fields: list[str],
    records: Any,
    quota_exempt: bool = False,
) -> tuple[DiagnosisRow | None, bool]:
    """Store a correction of diagnosis ``diagnosis_id`` in one transaction: a new pending diagnosis of the same
    stored record (its ``record_sha256``: the bytes are shared, not copied) with ``meta``, its queued diagnosis job,
    and the old diagnosis marked ``superseded_by`` it. (the new row, True); (the diagnosis that superseded it
    already, False) when another correction got there first; (None, False) when the diagnosis is gone.
    :class:`RecordGone` when its record's bytes are not stored.

    The old row is locked (PostgreSQL; SQLite has one writer), and the unique index on ``supersedes`` refuses a
    second correction of one diagnosis from another node; the record's row is locked too, so that a refusal of
    the same content cannot release the bytes while this commits."""
    old = session.scalars(select(DiagnosisRow).where(DiagnosisRow.id == diagnosis_id).with_for_update()).first()
    if old is None:
        return None, False
    if old.superseded_by is not None:
        return session.get(DiagnosisRow, old.superseded_by), False
    sha = old.record_sha256
    record = session.scalars(select(RecordRow).where(RecordRow.sha256 == sha).with_for_update()).first()
    if record is None or (records is not None and not records.exists(sha)):
        session.rollback()
        raise RecordGone(sha)
    new_diagnosis, job_id = new_id("dg"), new_id("job")
    row = DiagnosisRow(
        id=new_diagnosis,
        asset_id=old.asset_id,
        measured_at=old.measured_at,
        received_at=utcnow(),
        status="pending",
        record_sha256=sha,
        record_info=record_info,
        request_metadata=meta,
        dedup_key=correction_dedup(old.dedup_key, new_diagnosis),
        idempotency_owner=owner,
        idempotency_key=None,
        job_id=job_id,
        owner=owner,
        supersedes=old.id,
        corrected_fields=list(corrected_fields),
    )
    session.add(row)
    session.add(_diagnosis_job(job_id, new_diagnosis, owner, old.asset_id, quota_exempt))
    old.superseded_by = new_diagnosis
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        old = session.get(DiagnosisRow, diagnosis_id)
        if old is None or old.superseded_by is None:
            raise
        return session.get(DiagnosisRow, old.superseded_by), False
    return row, True


def rerunnable(row: DiagnosisRow) -> bool:
    """A failed diagnosis that a repost runs again: one that failed for a reason of the service's (cancelled,
    interrupted, a build that failed or was cancelled, a worker that died), not one the analysis refused
    (its error names a field: the same record would be refused again)."""
    return row.status == "failed" and not (row.error or {}).get("field")


def rerun_diagnosis(session: Session, diagnosis_id: str) -> DiagnosisRow | None:
    """Queue a failed diagnosis again under its own id (a repost of it): pending, its job queued afresh.

    None when it is not :func:`rerunnable` any more (another repost got there first, or it is done)."""
    row = session.scalars(select(DiagnosisRow).where(DiagnosisRow.id == diagnosis_id).with_for_update()).first()
    if row is None or not rerunnable(row):
        return None
    job = session.get(JobRow, row.job_id)
    if job is None or job.status in ACTIVE:
        return None
    row.status, row.error, row.result, row.state, row.degree_percent = "pending", None, None, None, None
    job.status, job.error, job.progress, job.attempts = JobStatus.QUEUED, None, 0.0, 0
    job.started_at = job.finished_at = job.depends_on = None
    job.params = {"diagnosis_id": row.id, "quota_exempt": bool((job.params or {}).get("quota_exempt"))}
    session.commit()
    return row


def refused(status: str | None, error: dict[str, Any] | None) -> bool:
    """A diagnosis the analysis refused (its error names a field): its record is not kept."""
    return status == "failed" and bool((error or {}).get("field"))


def release_record(session: Session, sha: str, records: Any) -> bool:
    """Delete the stored record ``sha`` when no diagnosis that keeps it is left: only refused ones, or none
    (its ``records`` row goes too when none). Inside the caller's write transaction, before its commit.

    The row is locked first (PostgreSQL; SQLite has one writer), and the file goes before the commit, so a post
    of the same content that commits its diagnosis after this transaction finds the row gone or held, and its
    :func:`ensure_record` afterwards finds the file gone and writes it again. True when the file was deleted."""
    record = session.scalars(select(RecordRow).where(RecordRow.sha256 == sha).with_for_update()).first()
    users = session.execute(
        select(DiagnosisRow.status, DiagnosisRow.error).where(DiagnosisRow.record_sha256 == sha)
    ).all()
    if any(not refused(status, error) for status, error in users):
        return False
    if record is not None and not users:
        session.delete(record)
    session.flush()  # the FK check of PostgreSQL: a diagnosis committed meanwhile fails this, not the file
    if records is None:
        return False
    records.delete(sha)
    return True


def ensure_record(session: Session, sha: str, data: bytes, records: Any) -> None:
    """After a diagnosis referencing ``sha`` is committed: its file is there (a refusal of the same content
    may have released it between the post's write and its commit)."""
    if not records.exists(sha):
        records.put(data)


def discard_diagnosis(session: Session, diagnosis_id: str, records: Any = None) -> None:
    """Forget a diagnosis refused while the client waited (its 4xx says why): its rows, and its record's file
    and row unless another diagnosis keeps them."""
    row = session.get(DiagnosisRow, diagnosis_id)
    if row is None:
        return
    if row.supersedes is not None:
        # a refused correction: the diagnosis it would have superseded is the record's reading again
        session.execute(
            update(DiagnosisRow)
            .where(DiagnosisRow.id == row.supersedes, DiagnosisRow.superseded_by == row.id)
            .values(superseded_by=None)
        )
    session.execute(delete(JobRow).where(JobRow.id == row.job_id))
    session.delete(row)
    session.flush()
    release_record(session, row.record_sha256, records)
    session.commit()


def _no_row(session: Session, sha: str) -> bool:
    session.rollback()  # a fresh snapshot: a post's commit since the listing is seen
    return session.get(RecordRow, sha) is None


def sweep_refused_records(session: Session, records: Any, grace_s: float) -> tuple[int, int]:
    """Delete what refusals and crashes left behind: the files (and, when unreferenced, the ``records`` rows)
    of records that no diagnosis keeps (none, or only refused ones), and record files without a row whose
    last write is older than ``grace_s`` [s] (a post in flight writes its file, then commits its row).
    Returns (records released, orphan files deleted)."""
    field = DiagnosisRow.error["field"].as_string()
    kept = select(DiagnosisRow.record_sha256).where(
        or_(DiagnosisRow.status != "failed", DiagnosisRow.error.is_(None), field.is_(None))
    )
    released = 0
    for sha in session.scalars(select(RecordRow.sha256).where(RecordRow.sha256.not_in(kept))).all():
        released += bool(release_record(session, sha, records))
        session.commit()
    orphans = 0
    for sha in records.stale(grace_s):
        if session.get(RecordRow, sha) is not None:
            continue
        # set aside, then looked up again: a post that committed its row meanwhile has it put back, and one
        # that commits later finds the file gone and writes it again (ensure_record)
        if records.set_aside(sha, lambda sha=sha: _no_row(session, sha)):
            orphans += 1
    session.commit()
    return released, orphans


def get_diagnosis(session: Session, diagnosis_id: str) -> DiagnosisRow | None:
    return session.get(DiagnosisRow, diagnosis_id)


def list_diagnoses(
    session: Session,
    assets: tuple[str, ...],
    asset_id: str | None,
    since: dt.datetime | None,
    until: dt.datetime | None,
    state: str | None,
    limit: int,
    after: tuple[dt.datetime, str] | None,
) -> tuple[list[DiagnosisRow], Cursor | None]:
    """Newest first; ``assets`` the caller's grants (``("*",)``: all); ``after`` (measured_at, id) of the last seen."""
    query = select(DiagnosisRow)
    if asset_id is not None:
        query = query.where(DiagnosisRow.asset_id == asset_id)
    elif "*" not in assets:
        query = query.where(DiagnosisRow.asset_id.in_(assets))
    if since is not None:
        query = query.where(DiagnosisRow.measured_at >= since)
    if until is not None:
        query = query.where(DiagnosisRow.measured_at < until)
    if state is not None:
        query = query.where(DiagnosisRow.state == state)
    if after is not None:
        at, last = after
        query = query.where(
            or_(DiagnosisRow.measured_at < at, and_(DiagnosisRow.measured_at == at, DiagnosisRow.id < last))
        )
    rows = session.scalars(
        query.order_by(DiagnosisRow.measured_at.desc(), DiagnosisRow.id.desc()).limit(limit + 1)
    ).all()
    return page(list(rows), limit, lambda r: {"m": r.measured_at.isoformat(), "i": r.id})


# ------------------------------------------------------------------ assets
def trend_rows(
    session: Session, asset_id: str, since: dt.datetime | None, until: dt.datetime | None, limit: int
) -> list[DiagnosisRow]:
    """The newest ``limit`` diagnoses of one asset, oldest first; a diagnosis superseded by a correction is not
    one of its readings."""
    query = select(DiagnosisRow).where(DiagnosisRow.asset_id == asset_id, DiagnosisRow.superseded_by.is_(None))
    if since is not None:
        query = query.where(DiagnosisRow.measured_at >= since)
    if until is not None:
        query = query.where(DiagnosisRow.measured_at < until)
    rows = session.scalars(query.order_by(DiagnosisRow.measured_at.desc(), DiagnosisRow.id.desc()).limit(limit)).all()
    return list(reversed(rows))


@dataclass(frozen=True)
class FleetFilter:
    """What ``GET /v1/assets`` selects: the caller's grants (``("*",)``: all) and the filters (None: any)."""

    assets: tuple[str, ...] = ("*",)
    states: tuple[str, ...] | None = None  # fleet states (app.persistence.assets.STATE_RANK), no_verdict among them
    causes: tuple[str, ...] | None = None  # the most probable cause of the latest diagnosis
    min_degree_percent: float | None = None  # a degree at or above (assets without one are left out)
    asset_prefix: str | None = None  # the asset id begins with it, in any letter case


#: The orders of ``GET /v1/assets``: each sort's key; ``-`` before it reverses it. Ties go to the most severe
#: state, then the highest degree, then the asset id (A to Z): the default, ``-state``, puts an alarm on top.
SORT_KEYS: dict[str, Any] = {
    "state": AssetRow.state_rank,
    "degree": AssetRow.degree_rank,
    "asset_id": AssetRow.asset_id,
    "latest_measured_at": AssetRow.latest_measured_at,
    "diagnoses": AssetRow.diagnoses,
    "cause": func.coalesce(AssetRow.cause, ""),
    "condition": AssetRow.condition_rank,
}
_TIES = ((AssetRow.state_rank, True), (AssetRow.degree_rank, True), (AssetRow.asset_id, False))


def fleet_order(sort: str) -> list[tuple[Any, bool]]:
    """The (key, descending) pairs of a sort, its tie-breakers after it."""
    name = sort.lstrip("-")
    key = SORT_KEYS[name]
    return [(key, sort.startswith("-")), *((k, d) for k, d in _TIES if k is not key)]


def _fleet_where(query: Any, where: FleetFilter, *, states: bool = True) -> Any:
    if "*" not in where.assets:
        query = query.where(AssetRow.asset_id.in_(where.assets))
    if states and where.states is not None:
        query = query.where(AssetRow.state_rank.in_([STATE_RANK[s] for s in where.states]))
    if where.causes is not None:
        query = query.where(AssetRow.cause.in_(where.causes))
    if where.min_degree_percent is not None:
        query = query.where(AssetRow.degree_percent.is_not(None), AssetRow.degree_percent >= where.min_degree_percent)
    if where.asset_prefix:
        query = query.where(func.lower(AssetRow.asset_id).startswith(where.asset_prefix.lower(), autoescape=True))
    return query


def _after(order: list[tuple[Any, bool]], values: list[Any]) -> Any:
    """Rows after the cursor's ``values`` in ``order`` (keyset paging over keys of either direction)."""
    terms = []
    for i, (key, descending) in enumerate(order):
        step = key < values[i] if descending else key > values[i]
        terms.append(and_(*[k == v for (k, _), v in zip(order[:i], values[:i], strict=True)], step))
    return or_(*terms)


def fleet(
    session: Session, where: FleetFilter, sort: str, limit: int, after: list[Any] | None
) -> tuple[list[tuple[AssetRow, str | None]], Cursor | None]:
    """One page of the fleet in one query: (asset row, its baseline id) of the assets ``where`` selects, in the
    ``sort`` order, after the cursor values ``after`` (those of the last row of the page before)."""
    order = fleet_order(sort)
    query = _fleet_where(
        select(AssetRow, BaselineRow.id).outerjoin(BaselineRow, BaselineRow.asset_id == AssetRow.asset_id), where
    )
    if after is not None:
        query = query.where(_after(order, after))
    query = query.order_by(*[k.desc() if d else k.asc() for k, d in order]).limit(limit + 1)
    rows = [(asset, baseline) for asset, baseline in session.execute(query).all()]

    def cursor_of(row: tuple[AssetRow, str | None]) -> Cursor:
        asset = row[0]
        values = {
            "state": asset.state_rank,
            "degree": asset.degree_rank,
            "asset_id": asset.asset_id,
            "latest_measured_at": asset.latest_measured_at.isoformat(),
            "diagnoses": asset.diagnoses,
            "cause": asset.cause or "",
            "condition": asset.condition_rank,
        }
        names = [sort.lstrip("-"), *("state", "degree", "asset_id")]
        return {"s": sort, "k": [values[n] for n in dict.fromkeys(names)]}

    return page(rows, limit, cursor_of)


def fleet_counts(session: Session, where: FleetFilter) -> dict[str, int]:
    """How many assets are in each state among those ``where`` selects, its state filter left out (so that each
    count is what that state's filter would list); every state is there, 0 when none."""
    rows = session.execute(
        _fleet_where(select(AssetRow.state_rank, func.count()), where, states=False).group_by(AssetRow.state_rank)
    ).all()
    by_rank = dict(rows)
    return {name: int(by_rank.get(rank, 0)) for name, rank in STATE_RANK.items()}


def fleet_with_counts(
    session: Session, where: FleetFilter, sort: str, limit: int, after: list[Any] | None
) -> tuple[list[tuple[AssetRow, str | None]], Cursor | None, dict[str, int]]:
    """``GET /v1/assets``: a page of the fleet (:func:`fleet`), its cursor, and the counts (:func:`fleet_counts`);
    two queries in one session."""
    rows, next_cursor = fleet(session, where, sort, limit, after)
    return rows, next_cursor, fleet_counts(session, where)


def recent_trends(session: Session, asset_ids: list[str], limit: int) -> dict[str, list[Any]]:
    """asset → its newest ``limit`` diagnoses (id, measured_at, status, state, degree_percent), oldest first;
    one query for every asset (an asset without diagnoses: an empty list)."""
    columns = TREND_COLUMNS
    out: dict[str, list[Any]] = {a: [] for a in asset_ids}
    if asset_ids:
        dialect = session.get_bind().dialect.name
        for row in session.execute(newest_per_asset(columns, asset_ids, limit, dialect)).all():
            out[row.asset_id].append(row)
    for points in out.values():
        points.sort(key=lambda r: (r.measured_at, r.id))
    return out


# ------------------------------------------------------------------ jobs


def get_job(session: Session, job_id: str) -> tuple[JobRow | None, JobRow | None]:
    """The job and the job it waits on (a diagnosis's template job), if any."""
    job = session.get(JobRow, job_id)
    waiting_on = session.get(JobRow, job.depends_on) if job is not None and job.depends_on else None
    return job, waiting_on


# ------------------------------------------------------------------ simulations
def create_simulation(
    session: Session, owner: str, params: dict[str, Any], check: Callable[[Session], None]
) -> SimulationRow:
    """A pending simulation and its queued job; ``check(session)`` runs first in the same transaction (the quota)."""
    check(session)
    simulation_id, job_id = new_id("sim"), new_id("job")
    params = {**params, "simulation_id": simulation_id}
    row = SimulationRow(id=simulation_id, status="pending", params=params, owner=owner, job_id=job_id)
    session.add(row)
    session.add(
        JobRow(
            id=job_id,
            kind=JobKind.SIMULATION,
            status=JobStatus.QUEUED,
            progress=0.0,
            params=params,
            owner=owner,
            result_url=f"/v1/simulations/{simulation_id}",
            attempts=0,
        )
    )
    session.commit()
    return row


def get_simulation(session: Session, simulation_id: str) -> SimulationRow | None:
    return session.get(SimulationRow, simulation_id)


# ------------------------------------------------------------------ templates
def request_templates(
    session: Session, owner: str, key: str, params: dict[str, Any], check: Callable[[Session], None]
) -> tuple[TemplateSetRow | None, JobRow | None]:
    """The template set ``key`` if it exists, else its active job, else a new job (``check`` first: the quota)."""
    existing = session.get(TemplateSetRow, key)
    if existing is not None:
        return existing, None
    job = active_template_job(session, key)
    if job is None:
        check(session)
        job = new_template_job(session, key, params, owner=owner)
        session.commit()
    return None, job


def get_template_set(session: Session, key: str) -> TemplateSetRow | None:
    return session.get(TemplateSetRow, key)


def list_template_sets(
    session: Session, gearbox: str | None, speed_range: tuple[float, float] | None, limit: int, after: str | None
) -> tuple[list[TemplateSetRow], Cursor | None]:
    query = select(TemplateSetRow)
    if gearbox is not None:
        query = query.where((TemplateSetRow.gearbox_name == gearbox) | (TemplateSetRow.gearbox_hash == gearbox))
    if speed_range is not None:
        query = query.where(TemplateSetRow.speed_rpm.between(*speed_range))
    if after is not None:
        query = query.where(TemplateSetRow.id > after)
    rows = session.scalars(query.order_by(TemplateSetRow.id).limit(limit + 1)).all()
    return page(list(rows), limit, lambda r: {"t": r.id})


def get_asset(session: Session, asset_id: str) -> AssetRow | None:
    """The asset's fleet row (its latest diagnosis's summary and its fused condition), or None."""
    return session.get(AssetRow, asset_id)


# ------------------------------------------------------------------ baselines
def get_baseline(session: Session, asset_id: str) -> BaselineRow | None:
    return session.scalars(select(BaselineRow).where(BaselineRow.asset_id == asset_id)).first()


def baseline_candidates(
    session: Session,
    asset_id: str,
    diagnosis_ids: list[str] | None,
    since: dt.datetime | None,
    until: dt.datetime | None,
) -> list[DiagnosisRow]:
    """The asset's diagnoses a baseline is asked to rest on: those among the ids given (another asset's are not
    read: :func:`app.jobs.baselines.make_baseline` names them as absent), or its diagnoses measured in
    [since, until)."""
    if diagnosis_ids is not None:
        rows = session.scalars(
            select(DiagnosisRow).where(DiagnosisRow.id.in_(diagnosis_ids), DiagnosisRow.asset_id == asset_id)
        ).all()
        order = {d: i for i, d in enumerate(diagnosis_ids)}
        return sorted(rows, key=lambda r: order[r.id])
    # a period takes the asset's readings: a diagnosis superseded by a correction is not one
    query = select(DiagnosisRow).where(DiagnosisRow.asset_id == asset_id, DiagnosisRow.superseded_by.is_(None))
    if since is not None:
        query = query.where(DiagnosisRow.measured_at >= since)
    if until is not None:
        query = query.where(DiagnosisRow.measured_at < until)
    return list(session.scalars(query.order_by(DiagnosisRow.measured_at, DiagnosisRow.id)).all())


def put_baseline(session: Session, row: BaselineRow) -> BaselineRow:
    """Replace the asset's baseline with ``row`` (one transaction, under the asset's baseline lock); the one it
    replaces is retired, not lost. A baseline set so stops the asset's learning (app.persistence.learning)."""
    current = lock_baseline(session, row.asset_id)
    if current is not None:
        retire(session, current)
    session.add(row)
    session.commit()
    return row


def delete_baseline(session: Session, asset_id: str) -> bool:
    """Remove the asset's baseline (retired, kept for re-analyses); False when it had none."""
    current = lock_baseline(session, asset_id)
    if current is None:
        session.rollback()
        return False
    retire(session, current)
    session.flush()
    # without a baseline set by hand the asset learns its own again, from its records since its last event
    learning.learn(session, asset_id)
    session.commit()
    return True


def baseline_by_id(session: Session, baseline_id: str) -> BaselineRow | RetiredBaselineRow | None:
    """A baseline by its id, the asset's current one or a retired one."""
    return session.get(BaselineRow, baseline_id) or session.get(RetiredBaselineRow, baseline_id)


# ------------------------------------------------------------------ asset events
class EventConflict(Exception):
    """An event of this asset, type and time is recorded with another note."""

    def __init__(self, existing: AssetEventRow):
        super().__init__(existing.id)
        self.existing = existing


def _event(session: Session, asset_id: str, kind: str, at: dt.datetime) -> AssetEventRow | None:
    return session.scalars(
        select(AssetEventRow).where(
            AssetEventRow.asset_id == asset_id, AssetEventRow.type == kind, AssetEventRow.at == at
        )
    ).first()


def add_event(
    session: Session, asset_id: str, kind: str, at: dt.datetime, note: str | None, created_by: str
) -> tuple[AssetEventRow, bool]:
    """Record an asset event once: (the event, whether this call recorded it). The same asset, type and time is
    the same event, also between concurrent posts (the unique index decides); with another note it is
    :class:`EventConflict`."""
    existing = _event(session, asset_id, kind, at)
    if existing is None:
        row = AssetEventRow(id=new_id("ev"), asset_id=asset_id, type=kind, at=at, note=note, created_by=created_by)
        try:
            with session.begin_nested():
                session.add(row)
            # a maintenance or a replaced part starts the learned baseline again from this event
            learning.learn(session, asset_id)
            session.commit()
            return row, True
        except IntegrityError:
            session.rollback()
            existing = _event(session, asset_id, kind, at)
            if existing is None:
                raise
    if (existing.note or None) != (note or None):
        raise EventConflict(existing)
    return existing, False


def list_events(
    session: Session, asset_id: str, since: dt.datetime | None, until: dt.datetime | None, limit: int
) -> list[AssetEventRow]:
    """The asset's events in [since, until), newest first."""
    query = select(AssetEventRow).where(AssetEventRow.asset_id == asset_id)
    if since is not None:
        query = query.where(AssetEventRow.at >= since)
    if until is not None:
        query = query.where(AssetEventRow.at < until)
    return list(session.scalars(query.order_by(AssetEventRow.at.desc(), AssetEventRow.id).limit(limit)).all())


# ------------------------------------------------------------------ per-asset metrics
@dataclass(frozen=True)
class AssetGauge:
    """What ``/metrics`` says of one asset (its fleet row and whether it has a baseline)."""

    asset_id: str
    state: str | None
    degree_percent: float | None
    looseness_probability: float | None
    latest_measured_at: dt.datetime
    has_baseline: bool
    #: the fused condition's state (learning, normal, watch, alarm; None: not computed)
    condition_state: str | None = None


def asset_gauges(session: Session) -> list[AssetGauge]:
    """Every asset's gauges, in one query of the fleet table (outer-joined to the baselines)."""
    rows = session.execute(
        select(
            AssetRow.asset_id,
            AssetRow.state,
            AssetRow.degree_percent,
            AssetRow.looseness_probability,
            AssetRow.latest_measured_at,
            BaselineRow.id.is_not(None),
            AssetRow.condition_state,
        )
        .outerjoin(BaselineRow, BaselineRow.asset_id == AssetRow.asset_id)
        .order_by(AssetRow.asset_id)
    ).all()
    return [AssetGauge(*row) for row in rows]
