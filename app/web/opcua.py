"""The fleet as an OPC UA address space, for SCADA (``PLANETSCOPE_OPCUA_URL``; the ``opcua`` extra, asyncua).

``serve`` also serves, on that endpoint::

    Objects/Planetscope/Assets/<asset_id>/State                  String: learning, normal, watch, alarm (the fused
                                                                 condition; the latest diagnosis's state before
                                                                 it is computed), or pending, failed, no_verdict
                                         /DegreePercent          Double [%]
                                         /LoosenessProbability   Double
                                         /Quality                StatusCode: Good, Uncertain (pending, learning)
                                                                 or Bad (the latest record failed or had no
                                                                 verdict); the degree and P(looseness) carry it
                                                                 as their status too
                                         /LastMeasurement        DateTime (UTC)
                                         /Baseline               String: set, learning

Each asset's object is added when it first has a diagnosis, and the values change as the service learns: the
fleet table is read every ``PLANETSCOPE_OPCUA_POLL_S`` and only what changed is written, so a client's
subscription sees a data change.

Security. Only Basic256Sha256 endpoints (Sign, SignAndEncrypt): the channel is signed with certificates, the
server's own (``PLANETSCOPE_OPCUA_CERTIFICATE`` / ``_PRIVATE_KEY``, else a self-signed one made once in the data
directory). A user signs in with an API key's name as user name and the key as password; it needs the ``read``
scope, and reads, browses below, registers and monitors only its granted assets (any other is
``BadUserAccessDenied``; the ``Assets`` folder's listing names every asset's node); the key is looked up again
at every request, so a revoked key or a changed grant applies at once. A session acts only on its own
subscriptions, and none changes hands (TransferSubscriptions is refused: asyncua does not check who owns a
subscription). Nothing is writable, and no method may be called. Anonymous sessions are refused unless
``PLANETSCOPE_OPCUA_ALLOW_ANONYMOUS`` is true: then they read every asset.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import logging
import socket
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from sqlalchemy import select

from app.access.auth import Authenticator
from app.access.keys import KeyStoreError, match
from app.core.aio import cancel_and_wait
from app.core.settings import Settings
from app.persistence.db import AssetRow, BaselineRow

log = logging.getLogger("planetscope.opcua")

NAMESPACE = "urn:planetscope:fleet"
APPLICATION_URI = "urn:planetscope:server"
#: the variables of an asset, and their OPC UA types (by VariantType name)
VARIABLES = (
    ("State", "String"),
    ("DegreePercent", "Double"),
    ("LoosenessProbability", "Double"),
    ("Quality", "StatusCode"),
    ("LastMeasurement", "DateTime"),
    ("Baseline", "String"),
)
QUALITY_OF_STATE = {"pending": "Uncertain", "learning": "Uncertain", "failed": "Bad", "no_verdict": "Bad"}


def _ua() -> Any:
    """asyncua's ``ua`` module, untyped here: its NewType integers (Int16, UInt32) would have every literal cast."""
    import importlib

    return importlib.import_module("asyncua.ua")


def asset_of(node_id: Any, ns: int) -> str | None:
    """The asset a node of our namespace belongs to (``asset/<id>`` or ``asset/<id>/<Variable>``), else None."""
    if getattr(node_id, "NamespaceIndex", None) != ns or not isinstance(node_id.Identifier, str):
        return None
    parts = node_id.Identifier.split("/")
    return parts[1] if len(parts) >= 2 and parts[0] == "asset" else None


def readings(row: Any, has_baseline: bool) -> dict[str, Any]:
    """An asset's values as the address space serves them, from its fleet row."""
    state = row.condition_state or row.state or "no_verdict"
    condition = row.condition if row.condition_state in ("normal", "watch", "alarm") else None
    degree = (condition or {}).get("degree_percent", row.degree_percent)
    probability = (condition or {}).get("looseness_probability", row.looseness_probability)
    return {
        "State": state,
        "DegreePercent": None if degree is None else float(degree),
        "LoosenessProbability": None if probability is None else float(probability),
        # the latest record's standing first (failed, no verdict: Bad; pending: Uncertain), then the condition's
        "Quality": QUALITY_OF_STATE.get(row.state or "no_verdict") or QUALITY_OF_STATE.get(state, "Good"),
        "LastMeasurement": row.latest_measured_at,
        "Baseline": "set" if has_baseline else "learning",
    }


class FleetServer:
    """The OPC UA server of one service process (started and stopped by the application's lifespan)."""

    def __init__(self, settings: Settings, sessionmaker: Any, auth: Authenticator):
        self.settings, self.sessionmaker, self.auth = settings, sessionmaker, auth
        self.server: Any = None
        self.ns = 0
        self._assets_node: Any = None
        self._nodes: dict[str, dict[str, Any]] = {}
        self._seen: dict[str, tuple[Any, ...]] = {}
        self._task: asyncio.Task[Any] | None = None

    # -------------------------------------------------------------- access
    def user_manager(self) -> Any:
        from asyncua.crypto.permission_rules import User, UserRole

        outer = self

        class KeyUsers:
            def get_user(
                self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None
            ) -> Any:
                if not username and not password:
                    return User(role=UserRole.Anonymous) if outer.settings.opcua_allow_anonymous else None
                if outer.auth.store is None or not username or not password:
                    return None
                try:
                    found = match(outer.auth._keys(), password)
                except KeyStoreError:
                    return None
                if found is None or found.name != username or not ({"read", "admin"} & set(found.scopes)):
                    return None
                # the key's id, not its grants: each request looks the key up again (revoked: refused)
                return User(role=UserRole.User, name=found.id)

        return KeyUsers()

    def _key_assets(self, key_id: str) -> tuple[Any, ...] | None:
        """The assets the key ``key_id`` is granted now, or None when it is gone (revoked) or lost ``read``."""
        try:
            keys = self.auth._keys()
        except KeyStoreError:
            return None
        for key in keys:
            if key.id == key_id and {"read", "admin"} & set(key.scopes):
                return tuple(key.assets)
        return None

    def _owned_subscriptions(self, user: Any) -> set[int]:
        """The ids of the subscriptions made by the sessions of ``user`` (this very sign-in)."""
        iserver = self.server.iserver
        sessions = {s.session_id for s in iserver._external_sessions.values() if s.user is user}
        return {i for i, sub in iserver.subscription_service.subscriptions.items() if sub.session_id in sessions}

    def ruleset(self) -> Any:
        ua = _ua()
        from asyncua.crypto.permission_rules import PermissionRuleset, UserRole
        from asyncua.ua.ua_binary import struct_from_binary

        outer = self
        ids = ua.ObjectIds

        def request(name: str) -> Any:
            return ua.NodeId(getattr(ids, f"{name}Request_Encoding_DefaultBinary"))

        #: the requests that name nodes, and how to find them
        reads_nodes = {
            request("Read"): (ua.ReadParameters, lambda p: [n.NodeId for n in p.NodesToRead]),
            request("Browse"): (ua.BrowseParameters, lambda p: [n.NodeId for n in p.NodesToBrowse]),
            request("HistoryRead"): (ua.HistoryReadParameters, lambda p: [n.NodeId for n in p.NodesToRead]),
            request("RegisterNodes"): (ua.RegisterNodesParameters, lambda p: list(p.NodesToRegister)),
            request("CreateMonitoredItems"): (
                ua.CreateMonitoredItemsParameters,
                lambda p: [i.ItemToMonitor.NodeId for i in p.ItemsToCreate],
            ),
        }
        #: the requests that name subscriptions: only the caller's own (asyncua does not check who owns one)
        names_subscriptions = {
            request("CreateMonitoredItems"): (ua.CreateMonitoredItemsParameters, lambda p: [p.SubscriptionId]),
            request("ModifyMonitoredItems"): (ua.ModifyMonitoredItemsParameters, lambda p: [p.SubscriptionId]),
            request("DeleteMonitoredItems"): (ua.DeleteMonitoredItemsParameters, lambda p: [p.SubscriptionId]),
            request("SetMonitoringMode"): (ua.SetMonitoringModeParameters, lambda p: [p.SubscriptionId]),
            request("SetTriggering"): (ua.SetTriggeringParameters, lambda p: [p.SubscriptionId]),
            request("ModifySubscription"): (ua.ModifySubscriptionParameters, lambda p: [p.SubscriptionId]),
            request("SetPublishingMode"): (ua.SetPublishingModeParameters, lambda p: list(p.SubscriptionIds)),
            request("DeleteSubscriptions"): (ua.DeleteSubscriptionsParameters, lambda p: list(p.SubscriptionIds)),
            request("Republish"): (ua.RepublishParameters, lambda p: [p.SubscriptionId]),
        }
        #: nothing is written, called or changed, and no subscription changes hands
        refused = {
            request(name)
            for name in (
                "Write",
                "Call",
                "AddNodes",
                "DeleteNodes",
                "AddReferences",
                "DeleteReferences",
                "RegisterServer",
                "RegisterServer2",
                "TransferSubscriptions",
                "HistoryUpdate",
            )
        }

        #: what a connection asks before it has a signed-in session
        session_requests = {
            request(name)
            for name in ("CreateSession", "ActivateSession", "CloseSession", "GetEndpoints", "FindServers")
        }

        def decoded(kind: Any, body: Any) -> Any:
            return struct_from_binary(kind, body.copy())

        class Grants(PermissionRuleset):
            """Read-only; a key's own assets and its own subscriptions only; a revoked key at once."""

            def check_validity(self, user: Any, action_type: Any, body: Any) -> bool:
                if action_type in refused:
                    return False
                if user is None:  # the session's creation and activation (the user manager decides), only
                    return action_type in session_requests
                if user.role == UserRole.Anonymous:
                    granted: tuple[Any, ...] | None = ("*",) if outer.settings.opcua_allow_anonymous else None
                else:
                    granted = outer._key_assets(user.name or "")
                if granted is None:
                    return False
                try:
                    if action_type in names_subscriptions:
                        kind, subscriptions = names_subscriptions[action_type]
                        if not set(subscriptions(decoded(kind, body))) <= outer._owned_subscriptions(user):
                            return False
                    if action_type in reads_nodes and "*" not in granted:
                        kind, nodes = reads_nodes[action_type]
                        for node in nodes(decoded(kind, body)):
                            asset = asset_of(node, outer.ns)
                            if asset is not None and asset not in granted:
                                return False
                except Exception:  # noqa: BLE001 - a request that cannot be read is refused
                    return False
                return True

        return Grants()

    # -------------------------------------------------------------- life
    async def _certificate(self) -> tuple[Path, Path]:
        from asyncua.crypto.cert_gen import setup_self_signed_certificate
        from cryptography.x509.oid import ExtendedKeyUsageOID

        if self.settings.opcua_certificate and self.settings.opcua_private_key:
            return Path(self.settings.opcua_certificate), Path(self.settings.opcua_private_key)
        folder = self.settings.data_dir / "opcua"
        folder.mkdir(parents=True, exist_ok=True)
        cert, key = folder / "server-certificate.der", folder / "server-private-key.pem"
        host = urlsplit(self.settings.opcua_url or "").hostname or socket.gethostname()
        await setup_self_signed_certificate(
            key,
            cert,
            APPLICATION_URI,
            socket.gethostname() if host in ("0.0.0.0", "::") else host,
            [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
            {"countryName": "DE", "organizationName": "planetscope", "commonName": "planetscope OPC UA"},
        )
        key.chmod(0o600)
        return cert, key

    async def start(self) -> None:
        try:
            from asyncua import Server
        except ImportError:
            raise RuntimeError(
                "PLANETSCOPE_OPCUA_URL is set but the OPC UA server is not installed: pip install 'planetscope[opcua]'"
            ) from None

        ua = _ua()

        server = Server(user_manager=self.user_manager())
        await server.init()
        server.set_endpoint(self.settings.opcua_url or "")
        server.set_server_name("planetscope")
        await server.set_application_uri(APPLICATION_URI)
        cert, key = await self._certificate()
        await server.load_certificate(str(cert))
        await server.load_private_key(str(key))
        server.set_security_policy(
            [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt, ua.SecurityPolicyType.Basic256Sha256_Sign],
            permission_ruleset=self.ruleset(),
        )
        tokens: list[type] = [ua.UserNameIdentityToken]
        if self.settings.opcua_allow_anonymous:
            tokens.append(ua.AnonymousIdentityToken)
        server.set_identity_tokens(tokens)
        self.ns = await server.register_namespace(NAMESPACE)
        top = await server.nodes.objects.add_object(
            ua.NodeId("planetscope", self.ns), ua.QualifiedName("Planetscope", self.ns)
        )
        self._assets_node = await top.add_object(ua.NodeId("assets", self.ns), ua.QualifiedName("Assets", self.ns))
        await server.start()
        self.server = server
        await self.refresh()
        self._task = asyncio.create_task(self._follow(), name="opcua-fleet")
        log.info("serving the fleet over OPC UA", extra={"endpoint": self.settings.opcua_url})

    async def stop(self) -> None:
        await cancel_and_wait(self._task)
        self._task = None
        if self.server is not None:
            await self.server.stop()
            self.server = None

    async def _follow(self) -> None:
        while True:
            await asyncio.sleep(self.settings.opcua_poll_s)
            try:
                await self.refresh()
            except Exception:  # noqa: BLE001 - the next poll tries again
                log.exception("the OPC UA address space could not be refreshed")

    # -------------------------------------------------------------- the address space
    def _read(self) -> list[tuple[str, tuple[Any, ...], dict[str, Any]]]:
        """(asset, its signature, its readings) for every asset of the fleet table whose signature moved."""
        changed: list[tuple[str, tuple[Any, ...], dict[str, Any]]] = []
        with self.sessionmaker() as session:
            base = set(session.scalars(select(BaselineRow.asset_id)))
            rows = session.execute(
                select(
                    AssetRow.asset_id,
                    AssetRow.latest_diagnosis_id,
                    AssetRow.diagnoses,
                    AssetRow.state,
                    AssetRow.condition_state,
                    AssetRow.degree_percent,
                    AssetRow.looseness_probability,
                    AssetRow.latest_measured_at,
                )
            ).all()
            for row in rows:
                signature = (*row[1:], row.asset_id in base)
                if self._seen.get(row.asset_id) == signature:
                    continue
                full = session.get(AssetRow, row.asset_id)
                if full is not None:
                    changed.append((row.asset_id, signature, readings(full, row.asset_id in base)))
        return changed

    async def refresh(self) -> int:
        """Write what changed in the fleet table since the last refresh; how many assets changed."""
        ua = _ua()

        changed = await asyncio.to_thread(self._read)
        for asset_id, signature, values in changed:
            nodes = self._nodes.get(asset_id) or await self._add_asset(asset_id)
            quality = ua.StatusCode(getattr(ua.StatusCodes, values["Quality"]))
            for name, kind in VARIABLES:
                value = values[name]
                if name == "Quality":
                    variant = ua.Variant(quality, ua.VariantType.StatusCode)
                    status = ua.StatusCode(ua.StatusCodes.Good)
                elif value is None:  # e.g. no degree while pending: a null value, BadNoData
                    variant, status = ua.Variant(), ua.StatusCode(ua.StatusCodes.BadNoData)
                else:
                    if isinstance(value, dt.datetime) and value.tzinfo is None:
                        value = value.replace(tzinfo=dt.UTC)
                    variant = ua.Variant(value, getattr(ua.VariantType, kind))
                    status = (
                        quality
                        if name in ("DegreePercent", "LoosenessProbability")
                        else ua.StatusCode(ua.StatusCodes.Good)
                    )
                await nodes[name].write_value(ua.DataValue(variant, status))
            self._seen[asset_id] = signature
        return len(changed)

    async def _add_asset(self, asset_id: str) -> dict[str, Any]:
        ua = _ua()

        obj = await self._assets_node.add_object(
            ua.NodeId(f"asset/{asset_id}", self.ns), ua.QualifiedName(asset_id, self.ns)
        )
        nodes = {}
        for name, kind in VARIABLES:
            nodes[name] = await obj.add_variable(
                ua.NodeId(f"asset/{asset_id}/{name}", self.ns),
                ua.QualifiedName(name, self.ns),
                ua.Variant(),
                datatype=ua.NodeId(getattr(ua.ObjectIds, kind)),
            )
        self._nodes[asset_id] = nodes
        return nodes
