"""Notifications (``/v1/notifications``) and the webhooks that deliver them (``/v1/webhooks``), scope ``admin``;
an asset's expected interval between records (``PATCH /v1/assets/{asset_id}``)."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query
from fastapi.responses import Response

from app.access.auth import Principal, require
from app.core import netguard
from app.core.problems import Problem, field_problem
from app.core.times import ServiceTime
from app.persistence import outbox
from app.persistence.db import DeliveryRow, NotificationRow, WebhookRow
from app.web.deps import AnyKey, DatabaseDep, SettingsDep
from app.web.routes.assets import _may_change_asset
from app.web.routes.common import PROBLEM_RESPONSES, list_limit
from app.web.schemas import (
    ASSET_PATTERN,
    DELIVERY_ID_PATTERN,
    WEBHOOK_ID_PATTERN,
    AssetSettings,
    Delivery,
    DeliveryList,
    ExpectedInterval,
    Notification,
    NotificationList,
    NotificationType,
    Webhook,
    WebhookChange,
    WebhookList,
    WebhookRequest,
)

router = APIRouter(prefix="/v1", tags=["notifications"])
AdminKey = Annotated[Principal, Depends(require("admin"))]
WebhookId = Annotated[str, Path(pattern=WEBHOOK_ID_PATTERN)]


def webhook_document(row: WebhookRow, *, secret: bool = False, deliveries: dict[str, int] | None = None) -> Webhook:
    return Webhook(
        id=row.id,
        url=row.url,
        events=list(row.events or []),
        asset_ids=row.asset_ids,
        min_state=row.min_state,
        enabled=row.enabled,
        description=row.description,
        created_at=row.created_at,
        created_by=row.created_by,
        updated_at=row.updated_at,
        secret=row.secret if secret else None,
        deliveries=deliveries,
    )


def notification_document(row: NotificationRow) -> Notification:
    return Notification(id=row.id, type=row.type, asset_id=row.asset_id, timestamp=row.created_at, data=row.data)


def delivery_document(row: DeliveryRow, note: NotificationRow) -> Delivery:
    return Delivery(
        id=row.id,
        webhook_id=row.webhook_id,
        status=row.status,
        attempts=row.attempts,
        next_attempt_at=row.next_attempt_at if row.status == "pending" else None,
        last_attempt_at=row.last_attempt_at,
        last_status_code=row.last_status_code,
        last_error=row.last_error,
        delivered_at=row.delivered_at,
        notification=notification_document(note),
    )


async def checked_url(url: str, settings: Any) -> str:
    """The URL, if the service may call it (:mod:`app.core.netguard`); else a 422 naming ``url`` and why."""
    try:
        await asyncio.to_thread(netguard.resolve, url, settings.webhook_networks)
    except netguard.UnsafeURL as exc:
        raise field_problem("url", str(exc), prefix=("body",)) from None
    return url


def _missing(webhook_id: str) -> Problem:
    return Problem(404, f"no webhook {webhook_id!r}")


@router.post(
    "/webhooks",
    status_code=201,
    response_model=Webhook,
    summary="subscribe a URL to notifications; answers the signing secret, once (admin)",
    responses=PROBLEM_RESPONSES,
)
async def post_webhook(
    response: Response, db: DatabaseDep, settings: SettingsDep, body: WebhookRequest, principal: AdminKey
) -> Webhook:
    """Make a webhook. Its deliveries follow the Standard Webhooks specification, signed with the ``secret`` of
    this answer (not shown again: keep it)."""
    await checked_url(body.url, settings)
    row = await db.write(
        outbox.create_webhook, body.url, body.events, body.asset_ids, body.min_state, body.description, principal.name
    )
    response.headers["Location"] = f"/v1/webhooks/{row.id}"
    return webhook_document(row, secret=True)


@router.get("/webhooks", response_model=WebhookList, summary="the webhooks (admin)", responses=PROBLEM_RESPONSES)
async def list_webhooks(db: DatabaseDep, principal: AdminKey) -> WebhookList:
    def read(session: Any) -> list[Webhook]:
        return [
            webhook_document(r, deliveries=outbox.delivery_counts(session, r.id)) for r in outbox.list_webhooks(session)
        ]

    return WebhookList(items=await db.read(read))


@router.get(
    "/webhooks/{webhook_id}", response_model=Webhook, summary="one webhook (admin)", responses=PROBLEM_RESPONSES
)
async def get_webhook(db: DatabaseDep, webhook_id: WebhookId, principal: AdminKey) -> Webhook:
    def read(session: Any) -> Webhook | None:
        row = outbox.get_webhook(session, webhook_id)
        return None if row is None else webhook_document(row, deliveries=outbox.delivery_counts(session, row.id))

    found = await db.read(read)
    if found is None:
        raise _missing(webhook_id)
    return found


@router.patch(
    "/webhooks/{webhook_id}",
    response_model=Webhook,
    summary="change a webhook, or rotate its secret (admin)",
    responses=PROBLEM_RESPONSES,
)
async def patch_webhook(
    db: DatabaseDep, settings: SettingsDep, webhook_id: WebhookId, body: WebhookChange, principal: AdminKey
) -> Webhook:
    changes = body.model_dump(exclude_unset=True)
    for name in ("url", "events", "enabled"):
        if name in changes and changes[name] is None:
            raise field_problem(name, "may be changed but not cleared", prefix=("body",))
    if "url" in changes:
        await checked_url(changes["url"], settings)
    row = await db.write(outbox.update_webhook, webhook_id, changes)
    if row is None:
        raise _missing(webhook_id)
    return webhook_document(row, secret=bool(changes.get("rotate_secret")))


@router.delete(
    "/webhooks/{webhook_id}",
    status_code=204,
    summary="delete a webhook and its deliveries (admin)",
    responses=PROBLEM_RESPONSES,
)
async def delete_webhook(db: DatabaseDep, webhook_id: WebhookId, principal: AdminKey) -> Response:
    if not await db.write(outbox.delete_webhook, webhook_id):
        raise _missing(webhook_id)
    return Response(status_code=204)


@router.get(
    "/webhooks/{webhook_id}/deliveries",
    response_model=DeliveryList,
    summary="a webhook's deliveries, newest first; status=dead lists its dead letters (admin)",
    responses=PROBLEM_RESPONSES,
)
async def list_deliveries(
    db: DatabaseDep,
    settings: SettingsDep,
    webhook_id: WebhookId,
    principal: AdminKey,
    status: Annotated[str | None, Query(pattern="^(pending|delivered|dead)$")] = None,
    limit: Annotated[int, Query(ge=1, description="at most this many (at most PLANETSCOPE_MAX_LIST_LIMIT)")] = 100,
) -> DeliveryList:
    list_limit(limit, settings)

    def read(session: Any) -> list[Delivery] | None:
        if outbox.get_webhook(session, webhook_id) is None:
            return None
        return [delivery_document(d, n) for d, n in outbox.list_deliveries(session, webhook_id, status, limit)]

    found = await db.read(read)
    if found is None:
        raise _missing(webhook_id)
    return DeliveryList(items=found)


@router.post(
    "/webhooks/{webhook_id}/deliveries/{delivery_id}/redeliver",
    status_code=202,
    response_model=Delivery,
    summary="deliver a dead (or delivered) notification again, with a new retry window (admin)",
    responses=PROBLEM_RESPONSES,
)
async def redeliver(
    db: DatabaseDep,
    webhook_id: WebhookId,
    delivery_id: Annotated[str, Path(pattern=DELIVERY_ID_PATTERN)],
    principal: AdminKey,
) -> Delivery:
    def write(session: Any) -> Delivery | None:
        row = outbox.redeliver(session, webhook_id, delivery_id)
        if row is None:
            return None
        note = session.get(NotificationRow, row.notification_id)
        return delivery_document(row, note)

    found = await db.write(write)
    if found is None:
        raise Problem(404, f"no delivery {delivery_id!r} of webhook {webhook_id!r}")
    return found


@router.get(
    "/notifications",
    response_model=NotificationList,
    summary="what was notified, newest first: the outbox, for integrations that read rather than receive (admin)",
    responses=PROBLEM_RESPONSES,
)
async def list_notifications(
    db: DatabaseDep,
    settings: SettingsDep,
    principal: AdminKey,
    type: Annotated[NotificationType | None, Query(description="only this type")] = None,  # noqa: A002
    asset_id: Annotated[str | None, Query(pattern=ASSET_PATTERN)] = None,
    since: Annotated[ServiceTime | None, Query(description="written at or after (ISO 8601 with zone)")] = None,
    limit: Annotated[int, Query(ge=1, description="at most this many (at most PLANETSCOPE_MAX_LIST_LIMIT)")] = 100,
) -> NotificationList:
    list_limit(limit, settings)
    rows = await db.read(outbox.list_notifications, type, asset_id, since, limit)
    return NotificationList(items=[notification_document(r) for r in rows])


@router.patch(
    "/assets/{asset_id}",
    response_model=AssetSettings,
    summary="set how long the asset may go without a record before it is silent (admin, or ingest on it)",
    responses=PROBLEM_RESPONSES,
)
async def patch_asset(
    db: DatabaseDep,
    asset_id: Annotated[str, Path(pattern=ASSET_PATTERN)],
    body: ExpectedInterval,
    principal: AnyKey,
) -> AssetSettings:
    _may_change_asset(principal, asset_id, "set its expected interval")

    def write(session: Any) -> AssetSettings | None:
        row = outbox.set_expected_interval(session, asset_id, body.expected_interval_s)
        if row is None:
            return None
        learned = outbox.expected_interval(session, asset_id, None)
        return AssetSettings(
            asset_id=asset_id,
            expected_interval_s=row.expected_interval_s,
            learned_interval_s=learned,
            silent_since=row.silent_since,
        )

    found = await db.write(write)
    if found is None:
        raise Problem(404, f"no diagnoses of asset {asset_id!r}")
    return found
