"""The outbound URL guard (app/core/netguard.py): a webhook is refused when its host is, or resolves to, an
address inside the operator's network (server-side request forgery, OWASP API7), unless the operator lists
that network; only http(s) URLs without credentials are called."""

from __future__ import annotations

import ipaddress
import socket

import pytest

from app.core.netguard import UnsafeURL, parse_networks, refusal, resolve

INSIDE = [
    ("http://127.0.0.1/x", "loopback"),
    ("http://127.5.6.7:8080/", "loopback"),
    ("http://[::1]/", "loopback"),
    ("http://10.1.2.3/", "private"),
    ("http://172.16.0.9/", "private"),
    ("http://192.168.1.20/", "private"),
    ("http://169.254.169.254/latest/meta-data/", "link-local"),  # the cloud metadata service
    ("http://[fe80::1]/", "link-local"),
    ("http://[fd12:3456::1]/", "private"),
    ("http://0.0.0.0/", "unspecified"),
    ("http://[::ffff:127.0.0.1]/", "loopback"),  # IPv4-mapped: the IPv4 address it carries is checked
    ("http://100.64.0.1/", "not a public"),  # carrier-grade NAT
    ("http://224.0.0.1/", "multicast"),
    ("http://[fec0::1]/", "site-local"),
    ("http://[2002:7f00:1::1]/", "loopback"),  # 6to4: the IPv4 address it carries
    ("http://[2001:0:4136:e378:8000:63bf:80ff:fffe]/", "loopback"),  # Teredo: its client, 127.0.0.1
]


@pytest.mark.parametrize(("url", "why"), INSIDE)
def test_an_address_inside_the_network_is_refused_and_says_why(url, why):
    with pytest.raises(UnsafeURL) as refused:
        resolve(url)
    assert why in str(refused.value) and "PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS" in str(refused.value)


def test_a_listed_network_is_allowed_and_only_it():
    allowed = parse_networks("10.20.0.0/16, 127.0.0.0/8")
    assert resolve("http://10.20.3.4:9000/hook", allowed).addresses == ("10.20.3.4",)
    assert resolve("http://[::ffff:127.0.0.1]/", allowed).addresses == ("127.0.0.1",)
    with pytest.raises(UnsafeURL, match="private"):
        resolve("http://10.21.0.1/", allowed)


def test_a_name_is_judged_by_every_address_it_resolves_to(monkeypatch):
    """A name with one public and one private address is refused: the delivery could reach either."""

    def addresses(*names):
        return lambda host, port, **kw: [(socket.AF_INET, socket.SOCK_STREAM, 6, "", (a, port)) for a in names]

    monkeypatch.setattr(socket, "getaddrinfo", addresses("93.184.216.34"))
    assert resolve("https://receiver.example.com/hook").addresses == ("93.184.216.34",)
    assert resolve("https://receiver.example.com/hook").port == 443
    monkeypatch.setattr(socket, "getaddrinfo", addresses("93.184.216.34", "10.0.0.5"))
    with pytest.raises(UnsafeURL, match="10.0.0.5"):
        resolve("https://receiver.example.com/hook")


def test_an_internationalised_name_is_called_by_its_idna_form(monkeypatch):
    seen = []

    def addresses(host, port, **kw):
        seen.append(host)
        return [(socket.AF_INET, socket.SOCK_STREAM, 6, "", ("93.184.216.34", port))]

    monkeypatch.setattr(socket, "getaddrinfo", addresses)
    target = resolve("https://exämple.com:8443/hook")
    assert seen == ["xn--exmple-cua.com"] and target.host == "xn--exmple-cua.com"
    assert target.netloc == "xn--exmple-cua.com:8443"
    assert resolve("https://exämple.com/hook").netloc == "xn--exmple-cua.com"


def test_a_name_that_does_not_resolve_is_refused():
    with pytest.raises(UnsafeURL, match="does not resolve"):
        resolve("https://no-such-host.invalid/hook")


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("ftp://93.184.216.34/x", "http:// or https://"),
        ("file:///etc/passwd", "http:// or https://"),
        ("gopher://93.184.216.34/", "http:// or https://"),
        ("https://user:pw@93.184.216.34/", "credentials"),
        ("https:///path-only", "no host"),
        ("https://93.184.216.34/#frag", "fragment"),
        ("https://93.184.216.34:99999/", "cannot be read"),
        ("https://93.184.216.34/" + "a" * 2100, "longer"),
        ("https://93.184.216.34:0/", "port 0"),
        ("https://93.184.216.34/a b", "spaces or control"),
        ("https://93.184.216.34/?q=\x7f", "spaces or control"),
    ],
)
def test_only_plain_http_urls_are_called(url, why):
    with pytest.raises(UnsafeURL, match=why):
        resolve(url)


def test_a_public_literal_is_allowed():
    assert resolve("https://93.184.216.34:8443/h?x=1").addresses == ("93.184.216.34",)
    assert refusal(ipaddress.ip_address("2606:4700::1111")) is None


def test_a_bad_cidr_is_named():
    with pytest.raises(ValueError, match="10.0.0.300/8"):
        parse_networks("10.0.0.0/8,10.0.0.300/8")
