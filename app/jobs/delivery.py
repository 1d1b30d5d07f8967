"""Webhook delivery: the outbox's notifications (:mod:`app.persistence.outbox`) to their receivers, at least once.

Each service node runs one :class:`Deliverer`. Every ``PLANETSCOPE_WEBHOOK_POLL_S`` it claims the deliveries
that are due under a lease (one node gets each), posts each notification, signed by the Standard Webhooks
specification (``webhook-id``: the notification's id, the same at every attempt, so a receiver drops a repeat;
``webhook-timestamp``; ``webhook-signature``: ``v1,`` and the HMAC-SHA256 of id, timestamp and body under the
webhook's secret, made by the ``standardwebhooks`` library), and records the outcome under the same lease.

- A 2xx answer is delivered, and brings the webhook's other pending deliveries forward (its receiver is back).
- Anything else (an error status, a timeout, a refused connection, a redirect: none is followed) is tried again
  after an exponential backoff with jitter, :func:`retry_delay_s`, honouring a ``Retry-After``, until the
  retry window (``PLANETSCOPE_WEBHOOK_RETRY_S``, a day) ends: then the delivery is dead, listed by
  ``GET /v1/webhooks/{id}/deliveries?status=dead`` and redeliverable.
- A node killed between its claim and its record leaves a lease that lapses: another attempt sends the same
  notification again (at least once; the receiver's ``webhook-id`` makes it once).

The URL is checked against server-side request forgery at every attempt, and the connection goes to the very
address checked (:mod:`app.core.netguard`). The same loop sweeps for silent assets
(:func:`app.persistence.outbox.sweep_silent`) and prunes delivered notifications past their retention.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import email.utils
import logging
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit, urlunsplit

import httpx

from app.core import netguard
from app.core.aio import cancel_and_wait
from app.core.settings import Settings
from app.persistence import outbox
from app.persistence.db import utcnow

log = logging.getLogger("planetscope.webhooks")

#: the first retry's delay [s]; each further one doubles it, up to RETRY_CAP_S
RETRY_BASE_S = 5.0
RETRY_CAP_S = 3600.0
#: each delay is drawn uniformly within ± this fraction of itself (receivers that came back are not all hit at
#: once by every node's retries)
RETRY_JITTER = 0.25
#: deliveries one node claims at a time, and sends at once
BATCH = 32
#: how often silent assets are looked for, and delivered notifications pruned [s]
SWEEP_S = 60.0


def retry_delay_s(attempts: int, rng: random.Random) -> float:
    """The wait before the next attempt after ``attempts`` failed ones [s]: 5 s · 2^(attempts − 1), at most an
    hour, ± 25 % jitter. A receiver down for an hour is tried about a dozen times and reached within the hour
    after it is back."""
    base = min(RETRY_BASE_S * 2.0 ** max(attempts - 1, 0), RETRY_CAP_S)
    return base * rng.uniform(1.0 - RETRY_JITTER, 1.0 + RETRY_JITTER)


def _retry_after_s(value: str | None) -> float | None:
    """A ``Retry-After`` header's wait [s] (seconds or an HTTP date), or None."""
    if not value:
        return None
    try:
        return max(float(value), 0.0)
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError, IndexError):
        return None
    if when.tzinfo is None:  # "-0000": a time in UTC whose zone is not known (RFC 5322)
        when = when.replace(tzinfo=dt.UTC)
    return max((when - dt.datetime.now(dt.UTC)).total_seconds(), 0.0)


@dataclass(frozen=True)
class Outcome:
    """What one attempt got: delivered (a 2xx), the status code if any answer came, the error, a Retry-After."""

    delivered: bool
    status_code: int | None = None
    error: str | None = None
    retry_after_s: float | None = None


def signed_headers(due: outbox.Due, now_s: float) -> dict[str, str]:
    """The Standard Webhooks headers of an attempt at ``now_s`` [Unix s]."""
    from standardwebhooks import Webhook

    stamp = dt.datetime.fromtimestamp(int(now_s), dt.UTC)
    return {
        "content-type": "application/json",
        "webhook-id": due.notification_id,
        "webhook-timestamp": str(int(now_s)),
        "webhook-signature": Webhook(due.secret).sign(due.notification_id, stamp, due.body),
    }


class Deliverer:
    """One node's delivery loop (see the module's docstring). ``clock`` gives the time the schedule is kept in
    (the tests run a day in seconds with it); signatures always carry the real time."""

    def __init__(
        self,
        settings: Settings,
        writer: Callable[[], Any],
        node: str,
        *,
        metrics: Any = None,
        clock: Callable[[], dt.datetime] = utcnow,
        rng: random.Random | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ):
        self.settings, self.writer, self.node, self.metrics = settings, writer, node, metrics
        self.clock, self.rng = clock, rng or random.Random()
        self.allowed = settings.webhook_networks
        self.lease_s = settings.webhook_timeout_s + 30.0
        self._transport = transport
        self._client: httpx.AsyncClient | None = None
        self._task: asyncio.Task[Any] | None = None
        self._cadences: dict[Any, float | None] = {}
        self._last_sweep = float("-inf")

    # -------------------------------------------------------------- life
    async def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name="webhook-delivery")

    async def stop(self) -> None:
        await cancel_and_wait(self._task)
        self._task = None
        if self._client is not None:
            await self._client.aclose()
            self._client = None

    async def _run(self) -> None:
        while True:
            try:
                sent = await self.step()
            except Exception:  # noqa: BLE001 - the loop never dies; the next step tries again
                log.exception("webhook delivery step failed")
                sent = 0
            if sent < BATCH:
                await asyncio.sleep(self.settings.webhook_poll_s)

    def client(self) -> httpx.AsyncClient:
        if self._client is None:
            self._client = httpx.AsyncClient(
                timeout=self.settings.webhook_timeout_s,
                follow_redirects=False,
                # no proxy from the environment: a proxy would connect to what the guard did not check
                trust_env=False,
                transport=self._transport,
                headers={"user-agent": "planetscope-webhooks/1"},
                # a new connection per attempt: a pooled one is keyed by the pinned address alone, so two hosts on
                # one address would share a TLS session whose certificate was checked for the first only
                limits=httpx.Limits(max_keepalive_connections=0),
            )
        return self._client

    # -------------------------------------------------------------- one step
    async def step(self) -> int:
        """Claim what is due now, send it, record the outcomes; sweep when it is time. How many were sent."""
        now = self.clock()
        if time.monotonic() - self._last_sweep >= SWEEP_S:
            self._last_sweep = time.monotonic()
            await asyncio.to_thread(self._sweep, now)
        dues = await asyncio.to_thread(self._claim, now)
        if not dues:
            return 0
        outcomes = await asyncio.gather(*(self.send(due) for due in dues))
        await asyncio.to_thread(self._record, dues, outcomes)
        return len(dues)

    def _claim(self, now: dt.datetime) -> list[outbox.Due]:
        with self.writer() as session:
            return outbox.claim_due(session, self.node, now, self.lease_s, BATCH)

    def _sweep(self, now: dt.datetime) -> None:
        with self.writer() as session:
            silent = outbox.sweep_silent(session, now, self._cadences)
        if silent:
            log.info("assets went silent", extra={"assets": silent[:20], "count": len(silent)})
        if len(self._cadences) > 100_000:
            self._cadences.clear()
        with self.writer() as session:
            outbox.prune(session, now - dt.timedelta(days=self.settings.notification_retention_days))

    def _record(self, dues: list[outbox.Due], outcomes: list[Outcome]) -> None:
        now = self.clock()
        window = dt.timedelta(seconds=self.settings.webhook_retry_s)
        with self.writer() as session:
            for due, got in zip(dues, outcomes, strict=True):
                following: dt.datetime | None = None
                if not got.delivered:
                    delay = retry_delay_s(due.attempts, self.rng)
                    if got.retry_after_s is not None:
                        delay = max(delay, min(got.retry_after_s, RETRY_CAP_S))
                    following = now + dt.timedelta(seconds=delay)
                    if following > due.window_start + window:
                        following = None  # the window is over: dead
                held = outbox.record_outcome(
                    session,
                    due,
                    self.node,
                    now,
                    delivered=got.delivered,
                    status_code=got.status_code,
                    error=got.error,
                    next_attempt_at=following,
                )
                outcome = "delivered" if got.delivered else ("retry" if following is not None else "dead")
                if self.metrics is not None and held:
                    self.metrics.webhook_deliveries.labels(outcome).inc()
                if outcome == "dead" and held:
                    log.warning(
                        "a webhook delivery is dead-lettered",
                        extra={"delivery": due.id, "webhook": due.webhook_id, "error": got.error},
                    )

    async def send(self, due: outbox.Due) -> Outcome:
        """One attempt, within ``PLANETSCOPE_WEBHOOK_TIMEOUT_S`` in all (a receiver that trickles its answer is
        cut off): check the URL, connect to the address checked, post the signed notification. Whatever goes
        wrong is the attempt's outcome, never the batch's."""
        try:
            async with asyncio.timeout(self.settings.webhook_timeout_s):
                return await self._attempt(due)
        except TimeoutError:
            return Outcome(False, error=f"no answer within {self.settings.webhook_timeout_s:g} s")
        except Exception as exc:  # noqa: BLE001 - a URL or an answer no rule foresaw fails this attempt only
            return Outcome(False, error=f"{type(exc).__name__}: {exc}"[:300])

    async def _attempt(self, due: outbox.Due) -> Outcome:
        try:
            target = await asyncio.to_thread(netguard.resolve, due.url, self.allowed)
        except netguard.UnsafeURL as exc:
            return Outcome(False, error=f"refused: {exc}")
        parts = urlsplit(due.url)
        address = target.addresses[0]
        pinned_host = f"[{address}]" if ":" in address else address
        pinned = urlunsplit((parts.scheme, f"{pinned_host}:{target.port}", parts.path or "/", parts.query, ""))
        headers = signed_headers(due, time.time())
        headers["host"] = target.netloc
        extensions = {"sni_hostname": target.host} if target.scheme == "https" else {}
        try:
            async with self.client().stream(
                "POST", pinned, content=due.body, headers=headers, extensions=extensions
            ) as answer:
                code = answer.status_code
                retry_after = _retry_after_s(answer.headers.get("retry-after"))
        except httpx.HTTPError as exc:
            return Outcome(False, error=f"{type(exc).__name__}: {exc}"[:300] or type(exc).__name__)
        if 200 <= code < 300:
            return Outcome(True, status_code=code)
        why = "a redirect (not followed)" if 300 <= code < 400 else f"HTTP {code}"
        return Outcome(False, status_code=code, error=why, retry_after_s=retry_after)
