"""Who may reach the service from a browser: the ``Host`` it answers, and no unsafe request from another site.

Two attacks reach a service on loopback through the engineer's own browser, without any key when the service
is open (the quickstart default):

- **Cross-site writes.** A page of another origin posts a multipart form to ``http://127.0.0.1:8000/v1/...``;
  a form POST is a CORS *simple request*, sent without a preflight, so the browser delivers it. Every request
  with an unsafe method (anything but GET, HEAD, OPTIONS) from another site is refused here with 403: by
  ``Sec-Fetch-Site`` (sent by every current browser; only ``same-origin`` and ``none``, a request the user
  typed, pass), else by ``Origin`` (its host must be the request's ``Host``, or a name of
  ``PLANETSCOPE_ALLOWED_HOSTS``). A request with neither header comes from no browser (curl, scripts, the
  SCADA bridge) and passes: it can carry no one else's ambient authority.
- **DNS rebinding.** A page of ``attacker.example`` re-resolves its own name to 127.0.0.1 and then reads the
  service as *same-origin*. The browser still sends ``Host: attacker.example``, so a request whose Host is
  not one the service is reached by is refused with 421 (Misdirected Request) on every route. The names
  answered: any IP literal (a browser on an IP literal is on that address's own origin), ``localhost`` and
  ``*.localhost`` (RFC 6761: resolved to loopback by the browser itself), the bound name
  (``PLANETSCOPE_BIND_HOST``, set by ``planetscope serve --host``), and ``PLANETSCOPE_ALLOWED_HOSTS``.

Pure ASGI and outermost, so that it holds on every route, OPTIONS and redirects included.
"""

from __future__ import annotations

import ipaddress
import logging
from typing import Any
from urllib.parse import urlsplit

from fastapi import Request

from app.core.problems import Problem, problem_response
from app.core.settings import Settings

log = logging.getLogger("planetscope.http")

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
#: ``Sec-Fetch-Site`` values of a request the service's own pages (or the user) made
SAME_ORIGIN_SITES = frozenset({"same-origin", "none"})
_DEFAULT_PORTS = {"http": "80", "https": "443"}


def split_host(value: str) -> tuple[str, str | None] | None:
    """``(name, port)`` of a Host header value (``name`` lower case, IPv6 without brackets); None when it is
    not one (an empty name, a bad port, a path)."""
    value = value.strip().lower()
    if not value or any(c in value for c in "/\\@?# \t"):
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[1:end], value[end + 1 :]
        if rest and not rest.startswith(":"):
            return None
        port = rest[1:] if rest else None
    elif value.count(":") == 1:
        name, port = value.split(":")
    else:
        name, port = value, None
    if port is not None and not (port.isdigit() and len(port) <= 5):
        return None
    name = name.rstrip(".")
    return (name, port) if name else None


def is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def host_allowed(name: str, settings: Settings) -> bool:
    """Whether the service answers a request whose Host names ``name`` (lower case, no port)."""
    names = settings.host_names
    return "*" in names or is_ip(name) or name == "localhost" or name.endswith(".localhost") or name in names


def _origin_host(origin: str) -> tuple[str, str | None, str] | None:
    """``(name, port, scheme)`` of an ``Origin`` header; None for ``null`` or anything that is not one."""
    try:
        parts = urlsplit(origin.strip())
        name, port = parts.hostname, parts.port
    except ValueError:
        return None
    if parts.scheme not in ("http", "https") or not name:
        return None
    return name.lower().rstrip("."), str(port) if port is not None else None, parts.scheme


class OriginMiddleware:
    """Refuse a Host the service is not reached by (421), and unsafe requests from another site (403)."""

    def __init__(self, app: Any, settings: Settings):
        self.app = app
        self.settings = settings

    def _problem(self, scope: dict[str, Any]) -> Problem | None:
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        raw_host = headers.get("host")
        host = split_host(raw_host) if raw_host is not None else None
        if raw_host is not None and (host is None or not host_allowed(host[0], self.settings)):
            # a browser always sends Host; a client without one (HTTP/1.0) is no browser and passes
            return Problem(
                421,
                f"this service is not reached by the Host {raw_host[:100]!r}; the names it answers are IP "
                "addresses, localhost and PLANETSCOPE_ALLOWED_HOSTS (a deployment behind a proxy or DNS name "
                "lists its names there)",
                slug="misdirected",
            )
        if scope["method"] in SAFE_METHODS:
            return None
        site = headers.get("sec-fetch-site")
        if site is not None:
            if site.strip().lower() in SAME_ORIGIN_SITES:
                return None
            return Problem(
                403,
                f"a {scope['method']} from another site (Sec-Fetch-Site: {site[:40]}) is refused: only the "
                "service's own pages, and clients that are not browsers, may change anything",
                slug="cross-site",
            )
        origin = headers.get("origin")
        if origin is None:
            return None  # no browser sends an unsafe cross-origin request without Origin
        parsed = _origin_host(origin)
        if parsed is not None:
            name, port, scheme = parsed
            if host is not None and name == host[0]:
                default = _DEFAULT_PORTS[scheme]
                if (port or default) == (host[1] or default):
                    return None
            elif name in self.settings.proxied_names:
                return None  # a name the deployment is reached by, whose proxy rewrote the Host
        return Problem(
            403,
            f"a {scope['method']} from the origin {origin[:100]!r}, not this service's own, is refused: only the "
            "service's own pages, and clients that are not browsers, may change anything",
            slug="cross-site",
        )

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        problem = self._problem(scope)
        if problem is None:
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        log.warning(
            "refused a request from a browser context",
            extra={
                "method": scope["method"],
                "route": scope["path"][:200],
                "status": problem.status,
                "client": client[0] if client else None,
            },
        )
        # the document's instance is the path alone: the refused Host is not parsed into a URL
        hostless = {**scope, "headers": [(k, v) for k, v in scope.get("headers", []) if k.lower() != b"host"]}
        await problem_response(Request(hostless), problem)(scope, receive, send)
