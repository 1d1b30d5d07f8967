"""Key verification does the same work whichever key is presented: timing-safe by construction."""

import hmac

import pytest
from starlette.requests import Request

from app.access.auth import Authenticator
from app.access.keys import KeyStore
from app.core.problems import Problem


def _request(token: str | None) -> Request:
    headers = [] if token is None else [(b"authorization", f"Bearer {token}".encode())]
    return Request(
        {
            "type": "http",
            "method": "GET",
            "path": "/v1/assets",
            "headers": headers,
            "client": ("127.0.0.1", 1),
            "query_string": b"",
        }
    )


def test_every_stored_digest_is_compared_in_constant_time(tmp_path, monkeypatch):
    store = KeyStore(tmp_path / "keys.json")
    keys = [store.create(f"k{i}", ["read"], ["*"]) for i in range(5)]
    auth = Authenticator(tmp_path / "keys.json", rate_per_minute=1e6, burst=1e6)
    calls = []
    real = hmac.compare_digest

    def counting(a, b):
        calls.append((len(a), len(b)))
        return real(a, b)

    monkeypatch.setattr(hmac, "compare_digest", counting)
    for presented in (keys[0], keys[4], "ps_" + "x" * 43, "short"):
        calls.clear()
        try:
            principal = auth.authenticate(_request(presented))
            assert principal.name in ("k0", "k4")
        except Problem as refused:
            assert refused.status == 401
        # one comparison per stored key, all of equal-length digests, whether or not (and where) it matched
        assert len(calls) == 5
        assert {a for a, _ in calls} == {b for _, b in calls} == {len("sha256:") + 64}


def test_the_stored_file_holds_no_key(tmp_path):
    store = KeyStore(tmp_path / "keys.json")
    key = store.create("scada", ["ingest"], ["WTG-01"])
    text = (tmp_path / "keys.json").read_text()
    assert key not in text and key[3:] not in text
    assert (tmp_path / "keys.json").stat().st_mode & 0o777 == 0o600


@pytest.mark.parametrize("header", [None, "Basic abc", "Bearer "])
def test_malformed_authorization_is_401(tmp_path, header):
    KeyStore(tmp_path / "keys.json").create("k", ["read"], ["*"])
    auth = Authenticator(tmp_path / "keys.json", rate_per_minute=60, burst=5)
    headers = [] if header is None else [(b"authorization", header.encode())]
    request = Request(
        {
            "type": "http",
            "method": "GET",
            "path": "/v1/assets",
            "headers": headers,
            "client": ("127.0.0.1", 1),
            "query_string": b"",
        }
    )
    with pytest.raises(Problem) as refused:
        auth.authenticate(request)
    assert refused.value.status == 401 and "WWW-Authenticate" in refused.value.headers
