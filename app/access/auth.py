"""Access: Bearer API keys with scopes and asset grants, and a per-key request rate (docs/api.md, "Access").

With ``PLANETSCOPE_API_KEYS_FILE`` unset the service is open, and then it
answers only clients on a loopback address (``planetscope serve`` also refuses
to bind elsewhere). With the variable set, every ``/v1`` route needs a key
from that file; a file with no keys admits nobody (revoking the last key
never opens the service). The file is re-read when it changes, so a revoked
key stops working at once, without a restart.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import Depends, Request

from app.access.keys import SCOPES, ApiKey, KeyStore, KeyStoreError, match
from app.core.problems import Problem

log = logging.getLogger("planetscope.auth")


@dataclass(frozen=True)
class Principal:
    """Who is asking: a key's id, name, scopes and assets, or the anonymous local user of an open service.

    ``id`` is the identity the service keeps (job owners, idempotency scope, rate); ``name`` is for messages.
    """

    name: str
    scopes: tuple[str, ...]
    assets: tuple[str, ...]
    anonymous: bool = False
    id: str = ""

    def __post_init__(self) -> None:
        if not self.id:
            object.__setattr__(self, "id", self.name)

    def allows_asset(self, asset_id: str | None) -> bool:
        return asset_id is None or "*" in self.assets or asset_id in self.assets

    def check_asset(self, asset_id: str | None) -> None:
        if not self.allows_asset(asset_id):
            raise Problem(403, f"the key {self.name!r} is not granted the asset {asset_id!r}")

    def has_scope(self, scope: str) -> bool:
        return scope in self.scopes or "admin" in self.scopes


ANONYMOUS = Principal(name="local", scopes=SCOPES, assets=("*",), anonymous=True)


def is_loopback(host: str | None) -> bool:
    if not host:
        return False
    if host in ("localhost", "testclient"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class TokenBucket:
    """``rate`` tokens per second up to ``burst``; thread-safe."""

    def __init__(self, rate_per_s: float, burst: float):
        self.rate, self.burst = rate_per_s, burst
        self._state: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def take(self, who: str) -> float:
        """0 when a request may go, else the seconds until it may."""
        now = time.monotonic()
        with self._lock:
            tokens, last = self._state.get(who, (self.burst, now))
            tokens = min(self.burst, tokens + (now - last) * self.rate)
            if tokens >= 1.0:
                self._state[who] = (tokens - 1.0, now)
                return 0.0
            self._state[who] = (tokens, now)
            return (1.0 - tokens) / self.rate


class SharedTokenBucket:
    """The :class:`TokenBucket` of every node at once: one row per key in PostgreSQL's ``rate_buckets``,
    refilled and taken in one atomic statement on the server's clock, so N API nodes allow a key its rate
    once, not N times (PLANETSCOPE_QUEUE=procrastinate). One round trip per request."""

    TAKE = """
        INSERT INTO rate_buckets AS b (key_id, tokens, updated_s, admitted)
        VALUES (:who, :burst - 1, EXTRACT(EPOCH FROM clock_timestamp()), true)
        ON CONFLICT (key_id) DO UPDATE SET
            tokens = LEAST(:burst, b.tokens + (EXTRACT(EPOCH FROM clock_timestamp()) - b.updated_s) * :rate)
                     - CASE WHEN LEAST(:burst, b.tokens + (EXTRACT(EPOCH FROM clock_timestamp()) - b.updated_s)
                                       * :rate) >= 1 THEN 1 ELSE 0 END,
            admitted = LEAST(:burst, b.tokens + (EXTRACT(EPOCH FROM clock_timestamp()) - b.updated_s) * :rate) >= 1,
            updated_s = EXTRACT(EPOCH FROM clock_timestamp())
        RETURNING tokens, admitted
    """

    def __init__(self, engine: Any, rate_per_s: float, burst: float):
        self.engine, self.rate, self.burst = engine, rate_per_s, burst

    def take(self, who: str) -> float:
        """0 when a request may go, else the seconds until it may."""
        from sqlalchemy import text

        with self.engine.begin() as conn:
            tokens, admitted = conn.execute(text(self.TAKE), {"who": who, "burst": self.burst, "rate": self.rate}).one()
        return 0.0 if admitted else (1.0 - float(tokens)) / self.rate


class Authenticator:
    def __init__(self, keys_file: Path | None, rate_per_minute: float, burst: float):
        self.store = KeyStore(keys_file) if keys_file else None
        self._cache: tuple[Any, list[ApiKey]] | None = None
        self._lock = threading.Lock()
        self.bucket = TokenBucket(rate_per_minute / 60.0, burst)
        #: set by the service when the rate is shared by every node (SharedTokenBucket)
        self.shared: SharedTokenBucket | None = None

    @property
    def open(self) -> bool:
        return self.store is None

    def _keys(self) -> list[ApiKey]:
        assert self.store is not None
        try:
            stat = self.store.path.stat()
            stamp = (stat.st_mtime_ns, stat.st_size, stat.st_ino)
        except FileNotFoundError:
            return []
        with self._lock:
            if self._cache is None or self._cache[0] != stamp:
                self._cache = (stamp, self.store.load())
            return self._cache[1]

    def usable(self) -> str | None:
        """None when keys can be read, else why not (for /readyz)."""
        if self.store is None:
            return None
        try:
            self._keys()
            return None
        except KeyStoreError as exc:
            log.error("the keys file cannot be read", extra={"reason": exc.message})
            return "unreadable (the service log says why)"

    def admit(self, request: Request, rate: bool = True) -> Principal:
        """Authenticate and take one request from the key's rate (this process's bucket; ``rate=False``: the
        caller takes it from the shared one, :meth:`take_shared`); the caller, or a Problem (401/403/429)."""
        principal = self.authenticate(request)
        request.state.principal = principal
        if rate:
            self.refuse_if(self.bucket.take(principal.id))
        return principal

    async def take_shared(self, principal: Principal) -> None:
        """Take one request from the key's rate shared by every node (a Problem 429 when it is spent)."""
        import asyncio

        assert self.shared is not None
        self.refuse_if(await asyncio.to_thread(self.shared.take, principal.id))

    @staticmethod
    def refuse_if(wait: float) -> None:
        if wait > 0:
            raise Problem(
                429,
                f"more than the key's rate of requests; retry in {wait:.2f} s",
                headers={"Retry-After": str(max(1, math.ceil(wait)))},
            )

    def authenticate(self, request: Request) -> Principal:
        if self.store is None:
            client = request.client.host if request.client else None
            if not is_loopback(client):
                raise Problem(
                    403,
                    "this service has no API keys configured and answers only loopback clients; "
                    "set PLANETSCOPE_API_KEYS_FILE to serve other hosts",
                )
            return ANONYMOUS
        header = request.headers.get("authorization", "")
        scheme, _, token = header.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise Problem(
                401,
                "send the API key as 'Authorization: Bearer <key>'",
                headers={"WWW-Authenticate": 'Bearer realm="planetscope"'},
            )
        try:
            keys = self._keys()
        except KeyStoreError:
            raise Problem(503, "the keys file cannot be read; tell the operator", slug="unavailable") from None
        found = match(keys, token.strip())
        if found is None:
            raise Problem(
                401,
                "the API key is not valid (unknown or revoked)",
                headers={"WWW-Authenticate": 'Bearer realm="planetscope", error="invalid_token"'},
            )
        return Principal(name=found.name, scopes=tuple(found.scopes), assets=tuple(found.assets), id=found.id)


def require(scope: str | None) -> Callable[..., Principal]:
    """A dependency: the caller, who must hold ``scope`` (admin holds every scope; None: any valid key).

    The caller was authenticated, and its rate taken, by :class:`AccessMiddleware` before the body
    was read; this only checks the scope.
    """

    def dependency(request: Request) -> Principal:
        principal: Principal | None = getattr(request.state, "principal", None)
        if principal is None:  # an app mounted without the middleware
            admitted: Principal = request.app.state.auth.admit(request)
            principal = admitted
        if scope is not None and not principal.has_scope(scope):
            raise Problem(403, f"the key {principal.name!r} lacks the {scope!r} scope this route needs")
        return principal

    dependency.__name__ = f"require_{scope or 'key'}"
    return dependency


def scope(name: str | None) -> Any:
    return Depends(require(name))
