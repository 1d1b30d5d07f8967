"""Outbound URLs the service calls (webhooks), guarded against server-side request forgery (OWASP API7).

A webhook's URL is given by a client, and the service then makes requests to it from inside the operator's
network. So a URL is refused unless every address its host resolves to is a public one: not loopback,
private (RFC 1918, RFC 4193), link-local (where the cloud metadata services answer, 169.254.169.254),
carrier-grade NAT, multicast, reserved or unspecified, also when written as an IPv4-mapped IPv6 address. An
operator whose receivers live on the plant network lists those networks in
``PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS`` (CIDRs; none by default).

The check is made when a URL is given and again at every delivery, and a delivery connects to the very address
it checked (:func:`resolve`), so a name that resolves to a public address at the check and to a private one a
moment later (DNS rebinding) cannot redirect it. Redirects are never followed.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Iterable
from dataclasses import dataclass
from urllib.parse import urlsplit

Network = ipaddress.IPv4Network | ipaddress.IPv6Network
Address = ipaddress.IPv4Address | ipaddress.IPv6Address

#: the longest URL accepted [characters]
MAX_URL_LENGTH = 2048


class UnsafeURL(ValueError):
    """A URL the service will not call; the message says why and what to do."""


def parse_networks(text: str | Iterable[str] | None) -> tuple[Network, ...]:
    """The networks of a comma-separated list of CIDRs (``"10.20.0.0/16, fd00::/8"``); ValueError naming a bad
    one."""
    items = text.split(",") if isinstance(text, str) else list(text or [])
    out = []
    for item in (i.strip() for i in items):
        if not item:
            continue
        try:
            out.append(ipaddress.ip_network(item, strict=False))
        except ValueError:
            raise ValueError(f"{item!r} is not a network in CIDR notation (e.g. 10.20.0.0/16)") from None
    return tuple(out)


def _plain(address: Address) -> Address:
    """The IPv4 address an IPv6 one carries and reaches (IPv4-mapped ``::ffff:127.0.0.1`` is 127.0.0.1; 6to4
    ``2002:7f00:1::`` and Teredo carry one too), else ``address``."""
    if isinstance(address, ipaddress.IPv6Address):
        for carried in (address.ipv4_mapped, address.sixtofour, address.teredo[1] if address.teredo else None):
            if carried is not None:
                return carried
    return address


def refusal(address: Address, allowed: tuple[Network, ...] = ()) -> str | None:
    """Why the service will not connect to ``address`` (None: it may)."""
    plain = _plain(address)
    if any(plain in net for net in allowed if net.version == plain.version):
        return None
    for test, name in (
        ("is_loopback", "a loopback"),
        ("is_link_local", "a link-local"),
        ("is_multicast", "a multicast"),
        ("is_unspecified", "an unspecified"),
        ("is_private", "a private"),
        ("is_reserved", "a reserved"),
        ("is_site_local", "a site-local"),
    ):
        if getattr(plain, test, False):
            return f"{plain} is {name} address"
    if not plain.is_global:  # e.g. 100.64.0.0/10, carrier-grade NAT
        return f"{plain} is not a public address"
    return None


@dataclass(frozen=True)
class Target:
    """A checked URL: its scheme, host (in ASCII: an internationalised name in its IDNA form), port, the
    ``Host`` header it is called with, and the addresses it resolved to, all allowed."""

    url: str
    scheme: str
    host: str
    port: int
    addresses: tuple[str, ...]
    netloc: str = ""


def check_syntax(url: str) -> tuple[str, str, int]:
    """(scheme, host, port) of an http(s) URL without credentials; :class:`UnsafeURL` otherwise."""
    if len(url) > MAX_URL_LENGTH:
        raise UnsafeURL(f"the URL is longer than {MAX_URL_LENGTH} characters")
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise UnsafeURL(f"the URL cannot be read ({exc})") from None
    if parts.scheme not in ("http", "https"):
        raise UnsafeURL("give an http:// or https:// URL")
    if parts.username is not None or parts.password is not None:
        raise UnsafeURL("a URL may not carry credentials; the deliveries are signed (webhook-signature)")
    if not parts.hostname:
        raise UnsafeURL("the URL names no host")
    if parts.fragment:
        raise UnsafeURL("a URL may not have a fragment (#...)")
    if port == 0:
        raise UnsafeURL("port 0 is no port to call")
    if any(ord(c) < 33 or ord(c) == 127 for c in url):
        raise UnsafeURL("a URL may not hold spaces or control characters (percent-encode them)")
    try:
        host = parts.hostname.encode("idna").decode("ascii") if not parts.hostname.isascii() else parts.hostname
    except UnicodeError:
        raise UnsafeURL(f"the host {parts.hostname!r} is not a valid internationalised name") from None
    return parts.scheme, host, port or (443 if parts.scheme == "https" else 80)


def resolve(url: str, allowed: tuple[Network, ...] = ()) -> Target:
    """Check ``url`` and resolve its host: a :class:`Target` whose every address may be called, or
    :class:`UnsafeURL` saying which address may not and how to allow it. Blocks for the DNS lookup."""
    scheme, host, port = check_syntax(url)
    try:
        literal: Address | None = ipaddress.ip_address(host)
    except ValueError:
        literal = None
    if literal is not None:
        found = [literal]
    else:
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        except (socket.gaierror, UnicodeError) as exc:
            raise UnsafeURL(f"the host {host!r} does not resolve ({exc})") from None
        found = [ipaddress.ip_address(str(info[4][0]).split("%", 1)[0]) for info in infos]
    if not found:
        raise UnsafeURL(f"the host {host!r} resolves to no address")
    for address in found:
        why = refusal(address, allowed)
        if why is not None:
            raise UnsafeURL(
                f"the host {host!r} resolves to {address}: {why}; the service calls public addresses only, "
                "unless its operator lists the network in PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS"
            )
    unique = tuple(dict.fromkeys(str(_plain(a)) for a in found))
    default = 443 if scheme == "https" else 80
    shown = f"[{host}]" if ":" in host else host
    netloc = shown if port == default and urlsplit(url).port is None else f"{shown}:{port}"
    return Target(url=url, scheme=scheme, host=host, port=port, addresses=unique, netloc=netloc)
