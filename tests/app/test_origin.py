"""Issue #26, item 3: an open service on loopback is reached through the engineer's browser.

A page of another origin can post a multipart form (a CORS simple request, no preflight) to the open service,
and a page that rebinds its own DNS name to 127.0.0.1 reads it as same-origin. ``app/web/origin.py`` refuses
unsafe requests from another site (403 ``cross-site``) and a Host the service is not reached by (421
``misdirected``) on every route. Each test here failed on the code before it: the cross-site post made a
diagnosis (201), the foreign Host was answered 200.
"""

from __future__ import annotations

import json
import os
import shutil

import httpx
import pytest

from tests.support.process import Server
from tests.support.service import post_record

EVIL = "http://attacker.example"
CROSS_SITE = {"Origin": EVIL, "Sec-Fetch-Site": "cross-site"}


def _diagnoses(client) -> int:
    return len(client.get("/v1/diagnoses").json()["items"])


def test_a_cross_site_form_post_to_the_open_service_is_refused_and_stores_nothing(make_service, record_bytes):
    """The probe's page: a form post from another origin to the open service (no keys, loopback). Every
    browser form of a cross-site page carries Sec-Fetch-Site: cross-site (and an Origin); older ones only
    the Origin; a sandboxed frame sends Origin: null; a sibling site on the same host (another port of
    localhost) is same-site, not same-origin."""
    with make_service() as client:
        for headers in (
            {"Origin": EVIL, "Sec-Fetch-Site": "cross-site"},
            {"Origin": EVIL},
            {"Origin": "null"},
            {"Origin": "http://localhost:3000", "Sec-Fetch-Site": "same-site"},
            {"Origin": "http://testserver:8080"},  # the same name on another port is another origin
        ):
            answer = post_record(client, record_bytes["npy_loose"], headers=headers)
            assert answer.status_code == 403, (headers, answer.status_code, answer.text[:200])
            problem = answer.json()
            assert answer.headers["content-type"] == "application/problem+json"
            assert problem["type"] == "/problems/cross-site" and problem["instance"] == "/v1/diagnoses"
        assert _diagnoses(client) == 0
        # every unsafe method on every route, before its key, body or route is looked at
        for method, path in (
            ("PUT", "/v1/assets/WTG-01/baseline"),
            ("DELETE", "/v1/assets/WTG-01/baseline"),
            ("DELETE", "/v1/jobs/job_0"),
            ("POST", "/v1/simulations"),
            ("POST", "/v1/templates"),
            ("POST", "/v1/kinematics"),
            ("POST", "/no/such/route"),
            ("PATCH", "/v1/diagnoses"),
        ):
            answer = client.request(method, path, content=b"{}", headers=CROSS_SITE)
            assert answer.status_code == 403 and answer.json()["type"] == "/problems/cross-site", (method, path)
        # the console's own requests (same origin), a typed URL, and clients that are no browser still pass
        for headers in (
            {"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"},
            {"Sec-Fetch-Site": "none"},
            {"Origin": "http://testserver"},
            {},
        ):
            answer = post_record(client, record_bytes["npy_loose"], headers=headers)
            assert answer.status_code in (200, 201, 202), (headers, answer.status_code, answer.text[:200])
        assert _diagnoses(client) == 1  # one record, posted four times: one diagnosis
        # reading stays open to links from elsewhere (a browser shows no other origin what it reads: no CORS)
        listed = client.get("/v1/diagnoses", headers={"Origin": EVIL, "Sec-Fetch-Site": "cross-site"})
        assert listed.status_code == 200 and "access-control-allow-origin" not in listed.headers


@pytest.mark.parametrize(
    ("host", "served"),
    [
        ("attacker.example", False),  # DNS rebinding: the attacker's name, resolved to 127.0.0.1
        ("attacker.example:8000", False),
        ("localhost.attacker.example", False),
        ("127.0.0.1.nip.io", False),
        ("", False),
        ("a b", False),
        ("testserver", True),  # PLANETSCOPE_ALLOWED_HOSTS of these tests
        ("TestServer:80", True),
        ("127.0.0.1:8000", True),
        ("[::1]:8000", True),
        ("localhost:8000", True),
        ("console.localhost", True),  # RFC 6761: a browser resolves *.localhost to loopback itself
        ("10.1.2.3", True),
    ],
)
def test_a_host_the_service_is_not_reached_by_is_misdirected(make_service, host, served):
    with make_service(warm=False, workers=1) as client:
        for method, path in (("GET", "/healthz"), ("GET", "/v1/diagnoses"), ("OPTIONS", "/v1/diagnoses")):
            answer = client.request(method, path, headers={"Host": host})
            if served:
                assert answer.status_code in (200, 204), (host, method, path, answer.status_code)
            else:
                assert answer.status_code == 421, (host, method, path, answer.status_code)
                assert answer.json()["type"] == "/problems/misdirected"


@pytest.mark.slow  # a real server process; CI runs it
def test_the_served_process_checks_host_and_origin(tmp_path, warm_data_dir, record_bytes):
    """``planetscope serve`` (no keys, loopback, no PLANETSCOPE_ALLOWED_HOSTS): a rebinding Host is 421, a
    cross-site post 403 with nothing stored; the same post from a script, and the console's same-origin one,
    are served."""
    data_dir = tmp_path / "data"
    shutil.copytree(warm_data_dir / "templates", data_dir / "templates")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env.update(PLANETSCOPE_DATA_DIR=str(data_dir), PLANETSCOPE_WORKERS="1", PLANETSCOPE_SYNC_BUDGET_S="0")
    server = Server(env, tmp_path / "serve.log")
    try:
        with httpx.Client(timeout=30) as client:
            server.wait_ready(client)
            base = server.base_url
            rebound = client.get(f"{base}/v1/diagnoses", headers={"Host": f"attacker.example:{server.port}"})
            assert rebound.status_code == 421 and rebound.json()["type"] == "/problems/misdirected"
            form = {
                "files": {"record": ("r.npy", record_bytes["npy_loose"])},
                "data": {
                    "metadata": json.dumps(
                        {"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120, "speed_rpm": 12}
                    )
                },
            }
            refused = client.post(f"{base}/v1/diagnoses", headers=CROSS_SITE, **form)
            assert refused.status_code == 403 and refused.json()["type"] == "/problems/cross-site"
            assert client.get(f"{base}/v1/diagnoses").json()["items"] == []
            own = {"Origin": base, "Sec-Fetch-Site": "same-origin"}
            assert client.post(f"{base}/v1/diagnoses", headers=own, **form).status_code in (201, 202)
            assert client.post(f"{base}/v1/diagnoses", **form).status_code in (200, 202)
            assert len(client.get(f"{base}/v1/diagnoses").json()["items"]) == 1
    finally:
        server.close()
