"""The fleet over OPC UA (app/web/opcua.py), read by a real asyncua client over TCP on loopback: a service with a
keys file serves ``Objects/Planetscope/Assets/<asset_id>/…`` on Basic256Sha256 endpoints only. A key's name and
the key sign in; the client browses, reads, and sees a data change when the fleet table moves; it is refused an
asset its key is not granted, a wrong key, a key without ``read``, and an anonymous session; nothing is
writable."""

from __future__ import annotations

import asyncio
import datetime as dt
from pathlib import Path

import pytest

from tests.app.test_service_auth import KeyRing
from tests.support.fleet import LATEST, Asset, seed_fleet
from tests.support.service import free_port, start_service

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

pytest.importorskip("asyncua", reason="the opcua extra is part of the test extra")

from asyncua import Client, ua  # noqa: E402
from asyncua.crypto.cert_gen import setup_self_signed_certificate  # noqa: E402
from cryptography.x509.oid import ExtendedKeyUsageOID  # noqa: E402

CLIENT_URI = "urn:planetscope:test-client"
FLEET = [
    Asset("WTG-01", "alarm", 62.0, "looseness", 0.97),
    Asset("WTG-02", "normal", 3.0, "healthy", 0.9),
    Asset("FARM2-07", "failed", None, None),
]


@pytest.fixture(scope="module")
def fleet_ua(tmp_path_factory):
    """(service, endpoint, keys, client certificate and key): the fleet seeded, OPC UA polled every 0.2 s."""
    root = tmp_path_factory.mktemp("opcua")
    ring = KeyRing(root / "keys.json")
    keys = {
        "scada": ring.create("scada", ["read"], ["WTG-01", "WTG-02"]),
        "ops": ring.create("ops", ["read"]),
        "ingest": ring.create("ingest", ["ingest"]),
    }
    names = {k: ring.name_of(h) for k, h in keys.items()}
    clear = {k: h["Authorization"].split(" ", 1)[1] for k, h in keys.items()}
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/planetscope"
    cert, key = root / "client-cert.der", root / "client-key.pem"
    asyncio.run(
        setup_self_signed_certificate(
            key, cert, CLIENT_URI, "localhost", [ExtendedKeyUsageOID.CLIENT_AUTH], {"commonName": "test client"}
        )
    )
    with start_service(root / "data", api_keys_file=ring.path, opcua_url=endpoint, opcua_poll_s=0.2) as service:
        seed_fleet(service.app.state.writer, FLEET)
        yield {"service": service, "endpoint": endpoint, "names": names, "keys": clear, "cert": cert, "key": key}


def _client(ctx, who: str | None, mode: str = "SignAndEncrypt") -> Client:
    client = Client(ctx["endpoint"], timeout=10)
    client.application_uri = CLIENT_URI
    if who is not None:
        client.set_user(ctx["names"][who])
        client.set_password(ctx["keys"][who])
    return client


async def _secure(ctx, client: Client, mode: str = "SignAndEncrypt") -> None:
    await client.set_security_string(f"Basic256Sha256,{mode},{ctx['cert']},{ctx['key']}")


async def _asset_node(client: Client, asset: str, name: str):
    ns = await client.get_namespace_index("urn:planetscope:fleet")
    return client.get_node(ua.NodeId(f"asset/{asset}/{name}", ns))


async def _wait_until(predicate, timeout_s: float = 10.0) -> bool:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not predicate():
        if asyncio.get_running_loop().time() > deadline:
            return False
        await asyncio.sleep(0.1)
    return True


def test_a_granted_key_browses_reads_and_sees_a_change(fleet_ua):
    async def go():
        client = _client(fleet_ua, "scada")
        await _secure(fleet_ua, client)
        async with client:
            ns = await client.get_namespace_index("urn:planetscope:fleet")
            top = await client.nodes.objects.get_child([f"{ns}:Planetscope", f"{ns}:Assets"])
            children: list = []
            for _ in range(50):  # the fleet was seeded after the service started: the next poll adds it
                children = [c.nodeid.Identifier for c in await top.get_children()]
                if len(children) >= 3:
                    break
                await asyncio.sleep(0.2)
            assert {"asset/WTG-01", "asset/WTG-02", "asset/FARM2-07"} <= set(children)
            granted = [c for c in await top.get_children() if c.nodeid.Identifier != "asset/FARM2-07"]
            assert {(await c.read_browse_name()).Name for c in granted} >= {"WTG-01", "WTG-02"}
            state = await _asset_node(client, "WTG-01", "State")
            value = await state.read_data_value()
            assert value.Value.Value == "alarm" and value.StatusCode.is_good()
            degree = await (await _asset_node(client, "WTG-01", "DegreePercent")).read_value()
            assert degree == pytest.approx(62.0)
            when = await (await _asset_node(client, "WTG-01", "LastMeasurement")).read_value()
            assert when.replace(tzinfo=dt.UTC) == LATEST
            assert await (await _asset_node(client, "WTG-01", "Baseline")).read_value() == "learning"
            quality = await (await _asset_node(client, "WTG-02", "Quality")).read_value()
            assert quality.is_good()
            # a subscription to WTG-02's state sees it go to watch when a newer diagnosis says so
            seen: list[str] = []

            class Handler:
                def datachange_notification(self, node, val, data):
                    seen.append(val)

            subscription = await client.create_subscription(100, Handler())
            await subscription.subscribe_data_change(await _asset_node(client, "WTG-02", "State"))
            assert await _wait_until(lambda: bool(seen))
            later = Asset("WTG-02", "watch", 24.0, "looseness", 0.7, latest=LATEST + dt.timedelta(days=1))
            await asyncio.to_thread(seed_fleet, fleet_ua["service"].app.state.writer, [later])
            assert await _wait_until(lambda: "watch" in seen), seen
            # nothing is writable
            with pytest.raises(ua.UaError):
                await state.write_value("normal")

    asyncio.run(go())


def test_an_asset_not_granted_is_refused(fleet_ua):
    async def go():
        client = _client(fleet_ua, "scada")
        await _secure(fleet_ua, client, "Sign")
        async with client:
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await (await _asset_node(client, "FARM2-07", "State")).read_value()
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                await _subscribe(client, "FARM2-07")
        # a key granted every asset reads it: failed, so its quality is Bad and it has no degree
        everyone = _client(fleet_ua, "ops")
        await _secure(fleet_ua, everyone)
        async with everyone:
            state = await (await _asset_node(everyone, "FARM2-07", "State")).read_data_value()
            assert state.Value.Value == "failed" and state.StatusCode.is_good()
            quality = await (await _asset_node(everyone, "FARM2-07", "Quality")).read_value()
            assert quality.is_bad()
            node = await _asset_node(everyone, "FARM2-07", "DegreePercent")
            degree = await node.read_data_value(raise_on_bad_status=False)
            assert degree.StatusCode.value == ua.StatusCodes.BadNoData

    asyncio.run(go())


async def _subscribe(client: Client, asset: str) -> None:
    subscription = await client.create_subscription(100, None)
    await subscription.subscribe_data_change(await _asset_node(client, asset, "State"))


@pytest.mark.parametrize("who", ["wrong-key", "ingest", "anonymous"])
def test_who_may_not_sign_in_is_refused(fleet_ua, who):
    async def go():
        if who == "anonymous":
            client = _client(fleet_ua, None)
        else:
            client = _client(fleet_ua, "ingest")
            if who == "wrong-key":
                client.set_user(fleet_ua["names"]["scada"])
                client.set_password("ps_not_a_key")
        await _secure(fleet_ua, client)
        with pytest.raises((ua.UaError, ConnectionError, asyncio.TimeoutError)):
            async with client:
                await (await _asset_node(client, "WTG-01", "State")).read_value()

    asyncio.run(go())


def test_there_is_no_endpoint_without_security(fleet_ua):
    async def go():
        client = Client(fleet_ua["endpoint"], timeout=10)
        endpoints = await client.connect_and_get_server_endpoints()
        policies = {e.SecurityPolicyUri.rsplit("#", 1)[-1] for e in endpoints}
        assert policies == {"Basic256Sha256"}, policies
        tokens = {t.TokenType for e in endpoints for t in e.UserIdentityTokens}
        assert ua.UserTokenType.Anonymous not in tokens

    asyncio.run(go())


def test_the_server_certificate_is_kept_in_the_data_dir(fleet_ua):
    folder = Path(fleet_ua["service"].settings.data_dir) / "opcua"
    assert (folder / "server-certificate.der").stat().st_size > 0
    assert (folder / "server-private-key.pem").stat().st_mode & 0o077 == 0


def test_a_session_acts_only_on_its_own_subscriptions(fleet_ua):
    """asyncua does not check who owns a subscription: another key may neither take over (TransferSubscriptions)
    nor delete, change or republish a subscription it did not make."""

    async def go():
        owner, other = _client(fleet_ua, "ops"), _client(fleet_ua, "scada")
        await _secure(fleet_ua, owner)
        await _secure(fleet_ua, other)
        async with owner, other:
            mine = await other.create_subscription(100, None)  # its own: allowed
            subscription = await owner.create_subscription(100, None)
            await subscription.subscribe_data_change(await _asset_node(owner, "WTG-02", "State"))
            sid = subscription.subscription_id
            for call in (
                lambda: other.uaclient.transfer_subscriptions(
                    ua.TransferSubscriptionsParameters(SubscriptionIds=[sid])
                ),
                lambda: other.uaclient.delete_subscriptions([sid]),
                lambda: other.uaclient.set_publishing_mode(
                    ua.SetPublishingModeParameters(PublishingEnabled=False, SubscriptionIds=[sid])
                ),
            ):
                with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                    await call()
            await mine.delete()
            await subscription.delete()  # the owner may

    asyncio.run(go())


def test_a_revoked_key_is_refused_at_its_next_request(fleet_ua):
    from app.access.keys import KeyStore

    async def go():
        ring = KeyStore(fleet_ua["service"].settings.api_keys_file)
        name = "short-lived"
        key = ring.create(name, ("read",), ("WTG-01",))
        client = Client(fleet_ua["endpoint"], timeout=10)
        client.application_uri = CLIENT_URI
        client.set_user(name)
        client.set_password(key)
        await _secure(fleet_ua, client)
        async with client:
            state = await _asset_node(client, "WTG-01", "State")
            assert await state.read_value() == "alarm"
            await asyncio.to_thread(ring.revoke, name)
            with pytest.raises(ua.uaerrors.BadUserAccessDenied):
                for _ in range(50):  # the keys file is re-read when it changes (its mtime)
                    await state.read_value()
                    await asyncio.sleep(0.1)

    asyncio.run(go())
