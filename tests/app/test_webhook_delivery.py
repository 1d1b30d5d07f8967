"""Webhook delivery (app/jobs/delivery.py) over the outbox (app/persistence/outbox.py), against a real receiver
process on loopback, with the schedule's clock in the test's hand: a day of retries runs in seconds.

What must hold: a notification written with its cause is delivered once per receiver that accepts it, signed by
the Standard Webhooks specification; a receiver down for an hour gets everything once it is back; one that
never comes back within the retry window leaves dead letters that can be redelivered; two nodes deliver each
delivery once; a node that dies holding a delivery leaves it to another; the SSRF guard holds at delivery too.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import random
from collections import Counter

import pytest
from sqlalchemy import select
from standardwebhooks import Webhook

from app.core.settings import Settings
from app.jobs.delivery import RETRY_CAP_S, RETRY_JITTER, Deliverer, retry_delay_s
from app.persistence import outbox
from app.persistence.db import AssetRow, DeliveryRow, make_engine, migrate
from app.persistence.sessions import WriteSessions
from tests.support.receiver import Receiver

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

T0 = dt.datetime(2026, 12, 1, 10, 0, tzinfo=dt.UTC)


class Clock:
    """The schedule's time: starts now (the outbox stamps its rows with the real time), moved by the test."""

    def __init__(self) -> None:
        self.now = self.start = dt.datetime.now(dt.UTC)

    def __call__(self) -> dt.datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += dt.timedelta(seconds=seconds)


@pytest.fixture(params=["sqlite", "postgresql"])
def world(request, tmp_path):
    """A migrated database (SQLite, or a fresh PostgreSQL one), its writer sessions, settings that allow
    loopback, and a receiver (not started)."""
    from tests.support.postgres import drop_database, fresh_database

    server = None
    if request.param == "postgresql":
        server = request.getfixturevalue("postgres_url")
        url = fresh_database(server)
    else:
        url = f"sqlite:///{tmp_path / 'outbox.db'}"
    migrate(url)
    engine = make_engine(url)
    writer = WriteSessions(engine)
    settings = Settings(data_dir=tmp_path, webhook_allowed_networks="127.0.0.0/8", webhook_timeout_s=5.0)
    receiver = Receiver(tmp_path)
    try:
        yield writer, settings, receiver
    finally:
        receiver.stop()
        engine.dispose()
        if server is not None:
            drop_database(url, via=server)


def _webhook(writer, url, events=("asset.silent",), asset_ids=None, min_state=None):
    with writer() as session:
        return outbox.create_webhook(session, url, list(events), asset_ids, min_state, None, "test")


def _notify(writer, n, kind="asset.silent", asset="WTG-01"):
    """``n`` notifications, each written by a commit of its own (as its cause would write it)."""
    for i in range(n):
        with writer() as session:
            outbox.notify(session, kind, asset, {"asset_id": asset, "serial": i})
            session.commit()


def _deliveries(writer):
    with writer() as session:
        return list(session.scalars(select(DeliveryRow).order_by(DeliveryRow.created_at, DeliveryRow.id)))


def _run(deliverer, clock, seconds, step_s):
    """Step ``deliverer`` every ``step_s`` of schedule time for ``seconds``."""

    async def go():
        for _ in range(int(seconds / step_s)):
            await deliverer.step()
            clock.advance(step_s)

    asyncio.run(go())


def _stop(deliverer):
    asyncio.run(deliverer.stop())


def test_the_backoff_doubles_to_its_cap_with_bounded_jitter():
    rng = random.Random(5)
    for attempts in range(1, 20):
        base = min(5.0 * 2 ** (attempts - 1), RETRY_CAP_S)
        draws = [retry_delay_s(attempts, rng) for _ in range(200)]
        assert base * (1 - RETRY_JITTER) <= min(draws) and max(draws) <= base * (1 + RETRY_JITTER)
        assert max(draws) - min(draws) > 0.2 * base  # jittered, not one value


def test_a_delivery_is_signed_by_the_standard_and_carries_its_notification(world):
    writer, settings, receiver = world
    receiver.start()
    hook = _webhook(writer, receiver.url, events=("asset.silent", "job.failed"), asset_ids=["WTG-*"])
    other = _webhook(writer, receiver.url, events=("job.failed",))
    _notify(writer, 1)
    _notify(writer, 1, asset="FARM2-01")  # not of hook's assets, nor of other's types
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock)
    _run(deliverer, clock, 2, 1)
    _stop(deliverer)
    (got,) = receiver.accepted()
    body = Webhook(hook.secret).verify(got["body"], got["headers"])
    assert body["type"] == "asset.silent" and body["data"] == {"asset_id": "WTG-01", "serial": 0}
    with pytest.raises(Exception, match="signature"):
        Webhook(other.secret).verify(got["body"], got["headers"])
    (row,) = [d for d in _deliveries(writer) if d.webhook_id == hook.id]
    assert got["headers"]["webhook-id"] == row.notification_id and row.status == "delivered"
    assert got["headers"]["content-type"] == "application/json" and got["path"] == "/hooks/planetscope"


def test_a_receiver_down_for_an_hour_gets_everything_once_after(world):
    writer, settings, receiver = world
    hook = _webhook(writer, receiver.url)
    _notify(writer, 12)
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock, rng=random.Random(1))
    # the receiver's port is closed for an hour: every attempt is a refused connection
    _run(deliverer, clock, 3600, 5)
    rows = _deliveries(writer)
    assert {r.status for r in rows} == {"pending"} and not receiver.got()
    # about a dozen attempts each in the hour (5 s, doubling), not one a poll
    assert all(8 <= r.attempts <= 12 for r in rows), [r.attempts for r in rows]
    assert all("ConnectError" in (r.last_error or "") for r in rows)
    receiver.start()
    back = clock.now
    _run(deliverer, clock, RETRY_CAP_S * (1 + RETRY_JITTER) + 60, 5)
    _stop(deliverer)
    accepted = receiver.accepted()
    ids = Counter(g["headers"]["webhook-id"] for g in accepted)
    assert sorted(ids) == sorted(r.notification_id for r in rows) and set(ids.values()) == {1}
    serials = sorted(json.loads(g["body"])["data"]["serial"] for g in accepted)
    assert serials == list(range(12))
    done = _deliveries(writer)
    assert {r.status for r in done} == {"delivered"}
    # the first success brought the rest forward: all within a few polls of each other, not each on its backoff
    times = sorted(r.delivered_at for r in done)
    assert times[0] >= back and (times[-1] - times[0]).total_seconds() <= 10, (times[0], times[-1])
    assert all(Webhook(hook.secret).verify(g["body"], g["headers"]) for g in accepted)


def test_past_its_window_a_delivery_is_dead_and_can_be_redelivered(world):
    writer, settings, receiver = world
    settings = settings.model_copy(update={"webhook_retry_s": 6 * 3600.0})
    hook = _webhook(writer, receiver.url)
    _notify(writer, 2)
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock, rng=random.Random(2))
    _run(deliverer, clock, 7 * 3600, 60)
    rows = _deliveries(writer)
    assert {r.status for r in rows} == {"dead"}
    # the attempts stop at the window's end
    assert all(r.last_attempt_at <= clock.start + dt.timedelta(hours=6) for r in rows)
    with writer() as session:
        dead = outbox.list_deliveries(session, hook.id, "dead", 10)
        assert len(dead) == 2 and outbox.delivery_counts(session)["dead"] == 2
        again = outbox.redeliver(session, hook.id, dead[0][0].id)
        assert again is not None and again.status == "pending"
        assert outbox.redeliver(session, "wh_" + "0" * 24, dead[1][0].id) is None  # not that webhook's
    receiver.start()
    _run(deliverer, clock, 5, 1)
    _stop(deliverer)
    (got,) = receiver.accepted()
    assert got["headers"]["webhook-id"] == dead[0][1].id
    assert Counter(r.status for r in _deliveries(writer)) == {"delivered": 1, "dead": 1}


def test_two_nodes_deliver_each_once_and_a_dead_nodes_lease_lapses_to_another(world):
    writer, settings, receiver = world
    receiver.start()
    _webhook(writer, receiver.url)
    _webhook(writer, receiver.url)
    _notify(writer, 20)
    clock = Clock()
    a = Deliverer(settings, writer, "node-a", clock=clock)
    b = Deliverer(settings, writer, "node-b", clock=clock)

    async def both():
        for _ in range(5):
            await asyncio.gather(a.step(), b.step())
            clock.advance(1)

    asyncio.run(both())
    rows = _deliveries(writer)
    assert len(rows) == 40 and {r.status for r in rows} == {"delivered"}
    assert {r.node_id for r in rows} <= {"node-a", "node-b"}
    pairs = Counter((g["headers"]["webhook-id"], g["headers"]["webhook-signature"]) for g in receiver.accepted())
    assert len(pairs) == 40 and set(pairs.values()) == {1}
    # a node claims a delivery and dies before it sends it: its lease lapses, and the other node sends it
    _notify(writer, 1)
    with writer() as session:
        (held,) = outbox.claim_due(session, "node-dead", clock.now, a.lease_s, 1)
    _run(b, clock, 5, 1)
    (row,) = [r for r in _deliveries(writer) if r.id == held.id]
    assert (row.status, row.node_id) == ("pending", "node-dead")  # the lease still holds
    clock.advance(a.lease_s)
    _run(b, clock, 2, 1)
    _stop(a)
    _stop(b)
    (row,) = [r for r in _deliveries(writer) if r.id == held.id]
    assert (row.status, row.node_id, row.attempts) == ("delivered", "node-b", 2)
    # the notification reached each of the two webhooks once
    last = [g for g in receiver.accepted() if g["headers"]["webhook-id"] == held.notification_id]
    assert len(receiver.accepted()) == 42 and len({g["headers"]["webhook-signature"] for g in last}) == 2 == len(last)
    # the dead node's late outcome is not recorded over the live one's (the lease fences it)
    with writer() as session:
        assert not outbox.record_outcome(
            session, held, "node-dead", clock.now, delivered=False, status_code=None, error="x", next_attempt_at=None
        )
    (row,) = [r for r in _deliveries(writer) if r.id == held.id]
    assert row.status == "delivered"


def test_the_guard_holds_at_delivery_too(world):
    """A webhook stored while its network was allowed is not called once the operator no longer allows it."""
    writer, settings, receiver = world
    receiver.start()
    _webhook(writer, receiver.url)
    _notify(writer, 1)
    clock = Clock()
    closed = Deliverer(settings.model_copy(update={"webhook_allowed_networks": ""}), writer, "node-a", clock=clock)
    closed.allowed = ()
    _run(closed, clock, 2, 1)
    _stop(closed)
    (row,) = _deliveries(writer)
    assert row.status == "pending" and "loopback" in row.last_error and not receiver.got()


def _failed_diagnosis(session, serial: int, at: dt.datetime):
    """A failed diagnosis of WTG-S measured ``at`` (its fleet row follows, as any diagnosis's does)."""
    from app.persistence.db import DiagnosisRow, RecordRow

    sha = f"{serial:064x}"
    session.add(RecordRow(sha256=sha, size_bytes=1))
    session.flush()  # the record before the diagnosis that names it
    session.add(
        DiagnosisRow(
            id=f"dg_{serial:024x}",
            asset_id="WTG-S",
            measured_at=at,
            status="failed",
            record_sha256=sha,
            record_info={},
            request_metadata={},
            dedup_key=sha,
            idempotency_owner="test",
            owner="test",
        )
    )


def test_a_silent_asset_is_notified_once_per_silence(world):
    writer, settings, receiver = world
    with writer() as session:
        for i in range(6):  # a record every 10 minutes: the learned interval is the floor, an hour
            _failed_diagnosis(session, i, T0 + dt.timedelta(minutes=10 * i))
        session.commit()
        assert outbox.expected_interval(session, "WTG-S", None) == outbox.MIN_SILENCE_S
    latest = T0 + dt.timedelta(minutes=50)
    cadences: dict = {}
    with writer() as session:
        assert outbox.sweep_silent(session, latest + dt.timedelta(minutes=59), cadences) == []
        assert outbox.sweep_silent(session, latest + dt.timedelta(minutes=61), cadences) == ["WTG-S"]
        assert outbox.sweep_silent(session, latest + dt.timedelta(minutes=90), cadences) == []  # once
        (note,) = outbox.list_notifications(session, "asset.silent", "WTG-S", None, 10)
        assert note.data["learned"] and note.data["expected_interval_s"] == outbox.MIN_SILENCE_S
        # set by hand to two hours: the next silence waits for it
        outbox.set_expected_interval(session, "WTG-S", 7200.0)
        _failed_diagnosis(session, 99, latest + dt.timedelta(minutes=100))
        session.commit()
    newest = latest + dt.timedelta(minutes=100)
    with writer() as session:
        assert outbox.sweep_silent(session, newest + dt.timedelta(minutes=90), cadences) == []
        assert session.get(AssetRow, "WTG-S").silent_since is None  # the newer record ended the silence
        assert outbox.sweep_silent(session, newest + dt.timedelta(minutes=121), cadences) == ["WTG-S"]
        assert len(outbox.list_notifications(session, "asset.silent", "WTG-S", None, 10)) == 2


def test_an_attempt_that_raises_fails_that_delivery_alone(world):
    """Whatever an attempt meets (here a transport that raises what no rule foresaw) is its own failed attempt:
    the other deliveries of the batch are recorded as they went."""
    import httpx

    writer, settings, _ = world

    def handler(request):
        if request.url.path == "/broken":
            raise RuntimeError("a receiver no rule foresaw")
        return httpx.Response(204)

    broken = _webhook(writer, "http://127.0.0.1:1/broken")
    fine = _webhook(writer, "http://127.0.0.1:2/fine")
    _notify(writer, 1)
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock, transport=httpx.MockTransport(handler))
    _run(deliverer, clock, 1, 1)
    _stop(deliverer)
    rows = {r.webhook_id: r for r in _deliveries(writer)}
    assert rows[fine.id].status == "delivered"
    assert rows[broken.id].status == "pending" and "RuntimeError" in rows[broken.id].last_error
    assert rows[broken.id].next_attempt_at > clock.start  # retried on its backoff, not at once


def test_a_receiver_that_does_not_finish_its_answer_is_cut_off(world):
    import httpx

    writer, settings, _ = world
    settings = settings.model_copy(update={"webhook_timeout_s": 0.3})

    async def trickle(request):
        await asyncio.sleep(30)  # a byte now and then would hold a per-read timeout for ever
        return httpx.Response(204)

    _webhook(writer, "http://127.0.0.1:1/slow")
    _notify(writer, 1)
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock, transport=httpx.MockTransport(trickle))
    _run(deliverer, clock, 1, 1)
    _stop(deliverer)
    (row,) = _deliveries(writer)
    assert row.status == "pending" and row.last_error == "no answer within 0.3 s"


def test_the_attempt_connects_to_the_address_it_checked(world, monkeypatch):
    """DNS rebinding: the name resolves to an allowed address when it is checked and to another one after. The
    attempt goes to the address checked, with the name in its Host header."""
    import socket

    writer, settings, receiver = world
    receiver.start()
    real = socket.getaddrinfo
    answers = {"n": 0}

    def rebinding(host, port, *args, **kwargs):
        if host != "receiver.test":
            return real(host, port, *args, **kwargs)
        answers["n"] += 1
        address = "127.0.0.1" if answers["n"] == 1 else "10.255.255.1"  # first the check, then anyone else
        return [(socket.AF_INET, socket.SOCK_STREAM, 6, "", (address, port))]

    monkeypatch.setattr(socket, "getaddrinfo", rebinding)
    _webhook(writer, f"http://receiver.test:{receiver.port}/hooks/pinned")
    _notify(writer, 1)
    clock = Clock()
    deliverer = Deliverer(settings, writer, "node-a", clock=clock)
    _run(deliverer, clock, 1, 1)
    _stop(deliverer)
    (got,) = receiver.accepted()
    assert got["headers"]["host"] == f"receiver.test:{receiver.port}" and got["path"] == "/hooks/pinned"
    assert answers["n"] == 1  # resolved once, by the guard
