"""Notifications and their webhooks: a durable outbox, written in the transaction of the change that causes it.

What is notified (docs/api.md § Notifications and webhooks):

- ``asset.state_changed``: an asset's fused condition (:mod:`app.persistence.conditions`) went from one state to
  another (learning, normal, watch, alarm);
- ``record.quality_bad``: a record was analysed and its quality is ``bad`` (it has no verdict; the reasons say
  what to fix);
- ``asset.silent``: an asset sent no record for longer than its expected interval;
- ``diagnosis.failed``: a diagnosis failed (the analysis refused its record, or its job failed);
- ``job.failed``: any job failed (a diagnosis, a re-analysis, a template build, a simulation).

How it is kept. The sessions note the changes after each flush (:func:`note_changes`, hooked in
:mod:`app.persistence.assets` beside the fleet table's), and before the commit write one ``notifications`` row
per notification and one ``webhook_deliveries`` row per webhook it matches (:func:`write_noted`): the
notification commits with its cause or not at all. Delivering it is :mod:`app.jobs.delivery`'s, at least once,
under a lease, so one node delivers each delivery.

May import :mod:`app.core` and the rest of :mod:`app.persistence`.
"""

from __future__ import annotations

import datetime as dt
import json
import secrets
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, cast

from sqlalchemy import CursorResult, delete, func, insert, or_, select, update
from sqlalchemy.orm import Session

from app.core.times import iso_utc
from app.persistence.db import (
    AssetRow,
    DeliveryRow,
    DiagnosisRow,
    JobRow,
    NotificationRow,
    WebhookRow,
    utcnow,
)
from app.persistence.jobrows import new_id

TYPES = ("asset.state_changed", "record.quality_bad", "asset.silent", "diagnosis.failed", "job.failed")
#: the order of the states a subscription's ``min_state`` compares with
STATE_ORDER = {"learning": 0, "normal": 1, "watch": 2, "alarm": 3}
DELIVERY_STATUSES = ("pending", "delivered", "dead")
_NOTED = "planetscope.outbox"


# ------------------------------------------------------------------ noting and writing
def notify(session: Session, kind: str, asset_id: str | None, data: dict[str, Any]) -> None:
    """Note a notification, to be written with the session's next commit (:func:`write_noted`)."""
    session.info.setdefault(_NOTED, []).append((kind, asset_id, data))


def _quality(result: Any) -> dict[str, Any]:
    return ((result or {}).get("severity") or {}).get("quality") or {}


def note_changes(session: Session) -> None:
    """After a flush: a diagnosis that became failed, or done with a ``bad`` quality it had not had, and a job
    that became failed, are noted (their notification is decided at the commit, on what they are then)."""
    from sqlalchemy import inspect

    noted: list[Any] = session.info.setdefault(_NOTED, [])
    for obj in (*session.new, *session.dirty):
        if isinstance(obj, DiagnosisRow):
            status = inspect(obj).attrs.status.history
            if obj.status == "failed" and (obj in session.new or status.has_changes()):
                noted.append(("diagnosis.failed", obj, None))
            elif obj.status == "done" and _quality(obj.result).get("level") == "bad":
                before = inspect(obj).attrs.result.history.deleted
                if obj in session.new or status.has_changes() or (before and _quality(before[0]).get("level") != "bad"):
                    noted.append(("record.quality_bad", obj, None))
        elif isinstance(obj, JobRow) and obj.status == "failed":
            if obj in session.new or inspect(obj).attrs.status.history.has_changes():
                noted.append(("job.failed", obj, None))


def _from_row(kind: str, obj: Any) -> tuple[str | None, dict[str, Any]] | None:
    """(asset, data) of a notification noted on a row, or None when the row is no longer what was noted (its
    transaction rolled back, or a later flush changed it again)."""
    from sqlalchemy import inspect

    if not inspect(obj).persistent:
        return None
    if kind == "diagnosis.failed" and obj.status == "failed":
        error = obj.error or {}
        return obj.asset_id, {
            "asset_id": obj.asset_id,
            "diagnosis_id": obj.id,
            "measured_at": iso_utc(obj.measured_at),
            "refused": bool(error.get("field")),
            "error": error,
        }
    if kind == "record.quality_bad" and obj.status == "done" and _quality(obj.result).get("level") == "bad":
        quality = _quality(obj.result)
        return obj.asset_id, {
            "asset_id": obj.asset_id,
            "diagnosis_id": obj.id,
            "measured_at": iso_utc(obj.measured_at),
            "reasons": [
                {k: r.get(k) for k in ("code", "message", "fix")}
                for r in quality.get("reasons") or []
                if r.get("level") == "bad"
            ],
        }
    if kind == "job.failed" and obj.status == "failed":
        return obj.asset_id, {"job_id": obj.id, "kind": obj.kind, "asset_id": obj.asset_id, "error": obj.error or {}}
    return None


def write_noted(session: Session) -> list[str]:
    """Before a commit (the last thing written): the noted notifications as rows, and a delivery of each to every
    enabled webhook it matches; the notifications' ids."""
    noted = session.info.pop(_NOTED, None) or []
    if not noted:
        return []
    rows: list[dict[str, Any]] = []
    seen: set[tuple[str, int]] = set()
    now = utcnow()
    for kind, subject, data in noted:
        if data is None:  # noted on a row: what it is now
            if (kind, id(subject)) in seen:
                continue
            seen.add((kind, id(subject)))
            found = _from_row(kind, subject)
            if found is None:
                continue
            asset_id, data = found
        else:
            asset_id = subject
        rows.append({"id": new_id("msg"), "type": kind, "asset_id": asset_id, "created_at": now, "data": data})
    if not rows:
        return []
    session.execute(insert(NotificationRow), rows)
    hooks = list(session.scalars(select(WebhookRow).where(WebhookRow.enabled.is_(True))))
    deliveries = [
        {
            "id": new_id("dl"),
            "webhook_id": hook.id,
            "notification_id": row["id"],
            "status": "pending",
            "attempts": 0,
            "window_start": now,
            "next_attempt_at": now,
            "created_at": now,
        }
        for row in rows
        for hook in hooks
        if matches(hook, row["type"], row["asset_id"], row["data"])
    ]
    if deliveries:
        session.execute(insert(DeliveryRow), deliveries)
    return [row["id"] for row in rows]


def forget_noted(session: Session) -> None:
    """At a rollback: what the transaction noted is not notified."""
    session.info.pop(_NOTED, None)


def matches(hook: WebhookRow, kind: str, asset_id: str | None, data: dict[str, Any]) -> bool:
    """Whether webhook ``hook`` receives a notification: of one of its types; of one of its assets (an id, or a
    prefix ending in ``*``; a notification of no asset reaches only webhooks of every asset); and for a state
    change, one that leaves or enters a state at least its ``min_state``."""
    if kind not in (hook.events or []):
        return False
    if hook.asset_ids:
        if asset_id is None:
            return False
        if not any(asset_id.startswith(p[:-1]) if p.endswith("*") else asset_id == p for p in hook.asset_ids):
            return False
    if kind == "asset.state_changed" and hook.min_state:
        least = STATE_ORDER[hook.min_state]
        reached = max(STATE_ORDER.get(data.get("from") or "", -1), STATE_ORDER.get(data.get("to") or "", -1))
        if reached < least:
            return False
    return True


def state_changed(session: Session, asset_id: str, before: str | None, doc: dict[str, Any]) -> None:
    """Note an ``asset.state_changed`` when the asset's condition state moved (not the first ``learning`` of a
    new asset: nothing was known before it)."""
    after = doc.get("state")
    if after == before or (before is None and after == "learning"):
        return
    notify(
        session,
        "asset.state_changed",
        asset_id,
        {
            "asset_id": asset_id,
            "from": before,
            "to": after,
            "degree_percent": doc.get("degree_percent"),
            "interval_percent": doc.get("interval_percent"),
            "looseness_probability": doc.get("looseness_probability"),
            "since": doc.get("since"),
            "records": doc.get("records"),
        },
    )


# ------------------------------------------------------------------ webhooks
def new_secret() -> str:
    """A Standard Webhooks secret: ``whsec_`` and 32 random bytes, base64."""
    import base64

    return "whsec_" + base64.b64encode(secrets.token_bytes(32)).decode()


def create_webhook(
    session: Session,
    url: str,
    events: Sequence[str],
    asset_ids: Sequence[str] | None,
    min_state: str | None,
    description: str | None,
    created_by: str,
) -> WebhookRow:
    now = utcnow()
    row = WebhookRow(
        id=new_id("wh"),
        url=url,
        events=list(dict.fromkeys(events)),
        asset_ids=list(dict.fromkeys(asset_ids)) if asset_ids else None,
        min_state=min_state,
        secret=new_secret(),
        enabled=True,
        description=description,
        created_at=now,
        created_by=created_by,
        updated_at=now,
    )
    session.add(row)
    session.commit()
    return row


def list_webhooks(session: Session) -> list[WebhookRow]:
    return list(session.scalars(select(WebhookRow).order_by(WebhookRow.created_at, WebhookRow.id)))


def get_webhook(session: Session, webhook_id: str) -> WebhookRow | None:
    return session.get(WebhookRow, webhook_id)


def update_webhook(session: Session, webhook_id: str, changes: dict[str, Any]) -> WebhookRow | None:
    """Change a webhook's fields (``url``, ``events``, ``asset_ids``, ``min_state``, ``enabled``,
    ``description``; ``rotate_secret``: a new secret). Deliveries already written keep going to it."""
    row = session.get(WebhookRow, webhook_id)
    if row is None:
        return None
    for name in ("url", "events", "asset_ids", "min_state", "enabled", "description"):
        if name in changes:
            setattr(row, name, changes[name])
    if changes.get("rotate_secret"):
        row.secret = new_secret()
    row.updated_at = utcnow()
    session.commit()
    return row


def delete_webhook(session: Session, webhook_id: str) -> bool:
    """Delete a webhook and its deliveries (its notifications stay: other webhooks may have them)."""
    row = session.get(WebhookRow, webhook_id)
    if row is None:
        return False
    session.execute(delete(DeliveryRow).where(DeliveryRow.webhook_id == webhook_id))
    session.delete(row)
    session.commit()
    return True


# ------------------------------------------------------------------ reading notifications and deliveries
def list_notifications(
    session: Session, kind: str | None, asset_id: str | None, since: dt.datetime | None, limit: int
) -> list[NotificationRow]:
    """Notifications, newest first."""
    query = select(NotificationRow)
    if kind is not None:
        query = query.where(NotificationRow.type == kind)
    if asset_id is not None:
        query = query.where(NotificationRow.asset_id == asset_id)
    if since is not None:
        query = query.where(NotificationRow.created_at >= since)
    order = (NotificationRow.created_at.desc(), NotificationRow.id.desc())
    return list(session.scalars(query.order_by(*order).limit(limit)))


def list_deliveries(
    session: Session, webhook_id: str, status: str | None, limit: int
) -> list[tuple[DeliveryRow, NotificationRow]]:
    """A webhook's deliveries with their notifications, newest first."""
    query = (
        select(DeliveryRow, NotificationRow)
        .join(NotificationRow, NotificationRow.id == DeliveryRow.notification_id)
        .where(DeliveryRow.webhook_id == webhook_id)
    )
    if status is not None:
        query = query.where(DeliveryRow.status == status)
    order = (DeliveryRow.created_at.desc(), DeliveryRow.id.desc())
    return [(d, n) for d, n in session.execute(query.order_by(*order).limit(limit)).all()]


def delivery_counts(session: Session, webhook_id: str | None = None) -> dict[str, int]:
    """How many deliveries (of ``webhook_id``; None: of every webhook, the ``/metrics`` gauge) are pending,
    delivered and dead."""
    query = select(DeliveryRow.status, func.count()).group_by(DeliveryRow.status)
    if webhook_id is not None:
        query = query.where(DeliveryRow.webhook_id == webhook_id)
    counts = dict(session.execute(query).all())
    return {s: int(counts.get(s, 0)) for s in DELIVERY_STATUSES}


def redeliver(session: Session, webhook_id: str, delivery_id: str) -> DeliveryRow | None:
    """Deliver a dead or delivered notification again, now, with a new retry window; None when there is no such
    delivery of that webhook."""
    row = session.get(DeliveryRow, delivery_id)
    if row is None or row.webhook_id != webhook_id:
        return None
    if row.status != "pending" or row.lease_until is None:
        now = utcnow()
        row.status, row.window_start, row.next_attempt_at = "pending", now, now
        row.node_id, row.lease_until = None, None
        session.commit()
    return row


# ------------------------------------------------------------------ delivering (app.jobs.delivery)
@dataclass(frozen=True)
class Due:
    """A delivery one node holds: what to send, where, signed with what."""

    id: str
    attempts: int
    url: str
    secret: str
    notification_id: str
    body: bytes
    window_start: dt.datetime
    webhook_id: str


def body_of(row: NotificationRow) -> bytes:
    """The JSON body of a notification as delivered: ``{"type", "timestamp", "data"}`` (the Standard Webhooks
    payload), the same bytes at every attempt."""
    doc = {"type": row.type, "timestamp": iso_utc(row.created_at), "data": row.data}
    return json.dumps(doc, separators=(",", ":"), sort_keys=True).encode()


def _changed(session: Session, statement: Any) -> int:
    return cast(CursorResult[Any], session.execute(statement)).rowcount or 0


def claim_due(session: Session, node: str, now: dt.datetime, lease_s: float, limit: int) -> list[Due]:
    """Claim up to ``limit`` deliveries due at ``now`` for ``node``, each for ``lease_s``: a conditional update,
    so of several nodes claiming at once one gets each (a lapsed lease is claimed again: at least once)."""
    candidates = session.scalars(
        select(DeliveryRow.id)
        .where(
            DeliveryRow.status == "pending",
            DeliveryRow.next_attempt_at <= now,
            or_(DeliveryRow.lease_until.is_(None), DeliveryRow.lease_until < now),
        )
        .order_by(DeliveryRow.next_attempt_at, DeliveryRow.id)
        .limit(limit)
    ).all()
    claimed: list[Due] = []
    until = now + dt.timedelta(seconds=lease_s)
    for delivery_id in candidates:
        won = _changed(
            session,
            update(DeliveryRow)
            .where(
                DeliveryRow.id == delivery_id,
                DeliveryRow.status == "pending",
                or_(DeliveryRow.lease_until.is_(None), DeliveryRow.lease_until < now),
            )
            .values(node_id=node, lease_until=until, attempts=DeliveryRow.attempts + 1, last_attempt_at=now)
            .execution_options(synchronize_session=False),
        )
        session.commit()
        if not won:
            continue
        found = session.execute(
            select(DeliveryRow, NotificationRow, WebhookRow)
            .join(NotificationRow, NotificationRow.id == DeliveryRow.notification_id)
            .join(WebhookRow, WebhookRow.id == DeliveryRow.webhook_id)
            .where(DeliveryRow.id == delivery_id)
        ).one_or_none()
        if found is None:  # its webhook went meanwhile (deleted while this notification was written): no receiver
            session.execute(delete(DeliveryRow).where(DeliveryRow.id == delivery_id))
            session.commit()
            continue
        delivery, note, hook = found
        claimed.append(
            Due(
                id=delivery.id,
                attempts=delivery.attempts,
                url=hook.url,
                secret=hook.secret,
                notification_id=note.id,
                body=body_of(note),
                window_start=delivery.window_start,
                webhook_id=hook.id,
            )
        )
    return claimed


def record_outcome(
    session: Session,
    due: Due,
    node: str,
    now: dt.datetime,
    *,
    delivered: bool,
    status_code: int | None,
    error: str | None,
    next_attempt_at: dt.datetime | None,
) -> bool:
    """Record an attempt's outcome, fenced by its lease (this node, this attempt): delivered; or pending again at
    ``next_attempt_at``; or dead when that is None. A delivered one brings the webhook's other pending deliveries
    forward to now (its receiver is back). Whether the outcome was this attempt's to record."""
    if delivered:
        values: dict[str, Any] = {"status": "delivered", "delivered_at": now}
    elif next_attempt_at is None:
        values = {"status": "dead"}
    else:
        values = {"status": "pending", "next_attempt_at": next_attempt_at}
    held = _changed(
        session,
        update(DeliveryRow)
        .where(DeliveryRow.id == due.id, DeliveryRow.node_id == node, DeliveryRow.attempts == due.attempts)
        .values(
            **values,
            lease_until=None,
            last_status_code=status_code,
            last_error=(error or None) and error[:300],
        )
        .execution_options(synchronize_session=False),
    )
    if held and delivered:
        session.execute(
            update(DeliveryRow)
            .where(
                DeliveryRow.webhook_id == due.webhook_id,
                DeliveryRow.status == "pending",
                DeliveryRow.next_attempt_at > now,
                DeliveryRow.lease_until.is_(None),
            )
            .values(next_attempt_at=now)
            .execution_options(synchronize_session=False)
        )
    session.commit()
    return bool(held)


# ------------------------------------------------------------------ silent assets
#: a learned expected interval is this many times the asset's median interval between records
SILENCE_FACTOR = 3.0
#: and never shorter than this [s]
MIN_SILENCE_S = 3600.0
#: the records whose intervals the cadence is learned from
CADENCE_RECORDS = 21


def expected_interval(session: Session, asset_id: str, set_by_hand: float | None) -> float | None:
    """How long the asset may go without a record [s]: the hand-set interval, else :data:`SILENCE_FACTOR` times
    the median interval between its newest :data:`CADENCE_RECORDS` measurements (at least
    :data:`MIN_SILENCE_S`); None when it has fewer than three records (no cadence yet)."""
    if set_by_hand is not None:
        return float(set_by_hand)
    times = list(
        session.scalars(
            select(DiagnosisRow.measured_at)
            .where(DiagnosisRow.asset_id == asset_id, DiagnosisRow.superseded_by.is_(None))
            .order_by(DiagnosisRow.measured_at.desc())
            .limit(CADENCE_RECORDS)
        )
    )
    gaps = [(a - b).total_seconds() for a, b in zip(times, times[1:], strict=False)]
    gaps = [g for g in gaps if g > 0]
    if len(gaps) < 2:
        return None
    return max(SILENCE_FACTOR * statistics.median(gaps), MIN_SILENCE_S)


def sweep_silent(
    session: Session, now: dt.datetime, cadences: dict[tuple[str, dt.datetime], float | None]
) -> list[str]:
    """Find the assets silent at ``now`` and notify each once (an ``asset.silent`` per silence: a conditional
    update decides, so of several nodes sweeping at once one does); clear the silence of those that sent a newer
    record. ``cadences`` memoises the learned intervals per (asset, newest measurement). Each asset is its own
    short transaction (one row lock at a time: it never waits in a circle with a refresh of the fleet table).
    The assets found."""
    session.execute(
        update(AssetRow)
        .where(AssetRow.silent_since.is_not(None), AssetRow.latest_measured_at > AssetRow.silent_latest)
        .values(silent_since=None, silent_latest=None)
        .execution_options(synchronize_session=False)
    )
    session.commit()
    floor = min(MIN_SILENCE_S, session.scalar(select(func.min(AssetRow.expected_interval_s))) or MIN_SILENCE_S)
    candidates = session.execute(
        select(AssetRow.asset_id, AssetRow.latest_measured_at, AssetRow.expected_interval_s)
        .where(AssetRow.silent_since.is_(None), AssetRow.latest_measured_at < now - dt.timedelta(seconds=floor))
        .order_by(AssetRow.latest_measured_at)
    ).all()
    session.commit()
    found = []
    for asset_id, latest, by_hand in candidates:
        key = (asset_id, latest)
        if key not in cadences or by_hand is not None:
            cadences[key] = expected_interval(session, asset_id, by_hand)
            session.commit()
        interval = cadences[key]
        silent_s = (now - latest).total_seconds()
        if interval is None or silent_s <= interval:
            continue
        won = _changed(
            session,
            update(AssetRow)
            .where(
                AssetRow.asset_id == asset_id, AssetRow.silent_since.is_(None), AssetRow.latest_measured_at == latest
            )
            .values(silent_since=now, silent_latest=latest)
            .execution_options(synchronize_session=False),
        )
        if won:
            notify(
                session,
                "asset.silent",
                asset_id,
                {
                    "asset_id": asset_id,
                    "latest_measured_at": iso_utc(latest),
                    "silent_s": round(silent_s, 1),
                    "expected_interval_s": round(interval, 1),
                    "learned": by_hand is None,
                },
            )
            found.append(asset_id)
        session.commit()
    return found


def set_expected_interval(session: Session, asset_id: str, seconds: float | None) -> AssetRow | None:
    """Set (None: learn again) the asset's expected interval between records; None when it has no fleet row."""
    row = session.get(AssetRow, asset_id)
    if row is None:
        return None
    row.expected_interval_s = seconds
    session.commit()
    return row


def prune(session: Session, before: dt.datetime, statuses: Iterable[str] = ("delivered",)) -> int:
    """Delete the deliveries of ``statuses`` created before ``before``, and the notifications none refers to any
    more that are older too; how many deliveries went."""
    gone = _changed(
        session,
        delete(DeliveryRow).where(DeliveryRow.status.in_(list(statuses)), DeliveryRow.created_at < before),
    )
    referenced = select(DeliveryRow.notification_id)
    session.execute(
        delete(NotificationRow).where(NotificationRow.created_at < before, NotificationRow.id.not_in(referenced))
    )
    session.commit()
    return gone
