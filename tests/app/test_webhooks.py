"""Webhooks and notifications through the service (docs/api.md § Notifications and webhooks), with a real
receiver process on loopback: the routes and their scope, the SSRF guard at subscription, a refused record's
notifications delivered signed to the webhooks that chose them, an asset's expected interval, and a service
killed between the commit of a notification and its delivery that delivers it once after its restart."""

from __future__ import annotations

import time
from collections import Counter

import httpx
import numpy as np
import pytest
from standardwebhooks import Webhook

from tests.app.test_service_auth import KeyRing, assert_problem
from tests.support.process import Server, node_env
from tests.support.receiver import Receiver
from tests.support.service import FS_HZ, npy_bytes, poll_job, post_record, start_service

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

#: white noise: the analysis refuses it (no planet-pass line), after its 202, in well under a second
NOISE = npy_bytes(np.random.default_rng(20261224).normal(size=int(30 * FS_HZ)))


@pytest.fixture(scope="module")
def hooked(tmp_path_factory):
    """A service with keys that allows loopback receivers, and a receiver process; (client, receiver, keys)."""
    root = tmp_path_factory.mktemp("webhooks")
    ring = KeyRing(root / "keys.json")
    admin = ring.create("admin", ["admin"])
    receiver = Receiver(root).start()
    try:
        with start_service(
            root / "data", api_keys_file=ring.path, webhook_allowed_networks="127.0.0.0/8", webhook_poll_s=0.2
        ) as client:
            client.headers.update(admin)
            client.ring = ring
            yield client, receiver
    finally:
        receiver.stop()


def test_a_webhook_is_made_with_its_secret_once_and_managed_by_admins_only(hooked):
    client, receiver = hooked
    made = client.post(
        "/v1/webhooks", json={"url": receiver.url, "events": ["job.failed"], "description": "SCADA gateway"}
    )
    assert made.status_code == 201, made.text
    hook = made.json()
    assert hook["secret"].startswith("whsec_") and made.headers["location"] == f"/v1/webhooks/{hook['id']}"
    assert hook["enabled"] and hook["asset_ids"] is None and hook["created_by"].startswith("admin")
    # read back: never the secret, and its deliveries counted
    listed = {h["id"]: h for h in client.get("/v1/webhooks").json()["items"]}
    assert listed[hook["id"]]["secret"] is None and listed[hook["id"]]["deliveries"] == {
        "pending": 0,
        "delivered": 0,
        "dead": 0,
    }
    one = client.get(f"/v1/webhooks/{hook['id']}").json()
    assert one["secret"] is None and one["description"] == "SCADA gateway"
    changed = client.patch(f"/v1/webhooks/{hook['id']}", json={"events": ["job.failed", "asset.silent"]}).json()
    assert changed["events"] == ["job.failed", "asset.silent"] and changed["secret"] is None
    rotated = client.patch(f"/v1/webhooks/{hook['id']}", json={"rotate_secret": True}).json()
    assert rotated["secret"].startswith("whsec_") and rotated["secret"] != hook["secret"]
    assert_problem(client.patch(f"/v1/webhooks/{hook['id']}", json={"url": None}), 422)
    assert_problem(client.patch(f"/v1/webhooks/{hook['id']}", json={"min_state": "panic"}), 422)
    # a read or ingest key may not see or change webhooks (they hold the secrets of other systems)
    for scopes in (["read"], ["ingest", "read", "simulate"]):
        other = client.ring.create("other", scopes)
        assert_problem(client.get("/v1/webhooks", headers=other), 403)
        assert_problem(
            client.post("/v1/webhooks", json={"url": receiver.url, "events": ["job.failed"]}, headers=other), 403
        )
        assert_problem(client.get("/v1/notifications", headers=other), 403)
    assert client.delete(f"/v1/webhooks/{hook['id']}").status_code == 204
    assert_problem(client.get(f"/v1/webhooks/{hook['id']}"), 404)
    assert_problem(client.delete(f"/v1/webhooks/{hook['id']}"), 404)
    assert_problem(client.get("/v1/webhooks/wh_" + "0" * 24 + "/deliveries"), 404)


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("http://10.0.0.7/hook", "private"),
        ("http://169.254.169.254/latest/meta-data/", "link-local"),
        ("http://[::1]:8080/", "loopback"),
        ("file:///etc/passwd", "http:// or https://"),
        ("https://user:secret@93.184.216.34/hook", "credentials"),
        ("https://no-such-receiver.invalid/hook", "does not resolve"),
    ],
)
def test_a_url_the_service_may_not_call_is_refused_naming_the_field(hooked, url, why):
    """127.0.0.0/8 is allowed here, and nothing else inside the network: the problem names `url` and why."""
    client, _ = hooked
    doc = assert_problem(client.post("/v1/webhooks", json={"url": url, "events": ["job.failed"]}), 422)
    assert doc["errors"][0]["loc"] == ["body", "url"] and why in doc["detail"], doc
    hooks = client.get("/v1/webhooks").json()["items"]
    assert all(h["url"] != url for h in hooks)


def test_loopback_is_refused_where_the_operator_did_not_allow_it(tmp_path):
    with start_service(tmp_path / "data") as client:
        doc = assert_problem(
            client.post("/v1/webhooks", json={"url": "http://127.0.0.1:9/hook", "events": ["job.failed"]}), 422
        )
        assert "loopback" in doc["detail"] and "PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS" in doc["detail"]


def test_a_refused_record_is_notified_signed_to_the_webhooks_that_chose_it(hooked, monkeypatch):
    client, receiver = hooked
    before = len(receiver.accepted())
    chosen = client.post(
        "/v1/webhooks",
        json={"url": receiver.url, "events": ["diagnosis.failed", "job.failed"], "asset_ids": ["WTG-N*"]},
    ).json()
    elsewhere = client.post(
        "/v1/webhooks", json={"url": receiver.url, "events": ["diagnosis.failed"], "asset_ids": ["FARM2-*", "WTG-7"]}
    ).json()
    quality = client.post("/v1/webhooks", json={"url": receiver.url, "events": ["record.quality_bad"]}).json()
    monkeypatch.setattr(client.settings, "sync_budget_s", 0.0)
    accepted = post_record(client, NOISE, asset_id="WTG-N1")
    assert accepted.status_code == 202, accepted.text
    assert poll_job(client, accepted.json()["job_id"])["status"] == "failed"
    got = receiver.wait_for(before + 2, timeout_s=30)[before:]
    time.sleep(1.0)  # nothing more comes: one delivery per notification and webhook that chose it
    assert len(receiver.accepted()) == before + 2
    bodies = [Webhook(chosen["secret"]).verify(g["body"], g["headers"]) for g in got]
    assert sorted(b["type"] for b in bodies) == ["diagnosis.failed", "job.failed"]
    failed = next(b for b in bodies if b["type"] == "diagnosis.failed")["data"]
    assert failed["asset_id"] == "WTG-N1" and failed["refused"] and failed["error"]["field"] == "record"
    assert failed["diagnosis_id"] == accepted.json()["diagnosis_id"]
    notes = client.get("/v1/notifications", params={"asset_id": "WTG-N1"}).json()["items"]
    assert sorted(g["headers"]["webhook-id"] for g in got) == sorted(n["id"] for n in notes)
    deliveries = client.get(f"/v1/webhooks/{chosen['id']}/deliveries").json()["items"]
    assert [d["status"] for d in deliveries] == ["delivered", "delivered"] and all(
        d["attempts"] == 1 for d in deliveries
    )
    for other in (elsewhere, quality):
        assert client.get(f"/v1/webhooks/{other['id']}/deliveries").json()["items"] == []
    # a delivered notification may be delivered again on request, with the same id
    first = deliveries[0]
    again = client.post(f"/v1/webhooks/{chosen['id']}/deliveries/{first['id']}/redeliver")
    assert again.status_code == 202 and again.json()["status"] == "pending", again.text
    repeat = receiver.wait_for(before + 3, timeout_s=30)[-1]
    assert repeat["headers"]["webhook-id"] == first["notification"]["id"]
    for hook in (chosen, elsewhere, quality):
        client.delete(f"/v1/webhooks/{hook['id']}")


def test_an_assets_expected_interval_is_set_and_cleared(hooked, monkeypatch):
    client, _ = hooked
    monkeypatch.setattr(client.settings, "sync_budget_s", 0.0)
    accepted = post_record(client, NOISE, asset_id="WTG-Q1")
    poll_job(client, accepted.json()["job_id"])
    set_ = client.patch("/v1/assets/WTG-Q1", json={"expected_interval_s": 1800})
    assert set_.status_code == 200, set_.text
    assert set_.json()["expected_interval_s"] == 1800 and set_.json()["learned_interval_s"] is None  # one record
    cleared = client.patch("/v1/assets/WTG-Q1", json={"expected_interval_s": None}).json()
    assert cleared["expected_interval_s"] is None
    assert_problem(client.patch("/v1/assets/WTG-Q1", json={"expected_interval_s": 5}), 422)
    assert_problem(client.patch("/v1/assets/NO-SUCH", json={"expected_interval_s": 600}), 404)
    reader = client.ring.create("reader", ["read"])
    assert_problem(client.patch("/v1/assets/WTG-Q1", json={"expected_interval_s": 600}, headers=reader), 403)


@pytest.mark.slow  # a real server killed and started again (about 25 s); CI runs it
def test_a_notification_committed_before_a_kill_is_delivered_once_after_the_restart(tmp_path):
    """The receiver is down; a refused record's two notifications are committed and tried; the service is
    killed (SIGKILL, its workers with it); the receiver comes up; the restarted service delivers each once,
    with the id it had before the kill."""
    receiver = Receiver(tmp_path)
    env = node_env(
        tmp_path / "data", workers=1, sync_budget_s=0, webhook_allowed_networks="127.0.0.0/8", webhook_poll_s=0.2
    )
    log = tmp_path / "serve.log"
    first = Server(env, log)
    try:
        first.wait_ready()
        with httpx.Client(base_url=first.base_url, timeout=30) as http:
            hook = http.post("/v1/webhooks", json={"url": receiver.url, "events": ["diagnosis.failed", "job.failed"]})
            assert hook.status_code == 201, hook.text
            hook_id, secret = hook.json()["id"], hook.json()["secret"]
            meta = (
                '{"asset_id": "WTG-K1", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120, "speed_rpm": 12,'
                ' "power_kw": 2000}'
            )
            posted = http.post(
                "/v1/diagnoses", files={"record": ("r.npy", NOISE, "application/octet-stream")}, data={"metadata": meta}
            )
            assert posted.status_code in (200, 202), posted.text
            deadline = time.monotonic() + 120
            while True:
                pending = http.get(f"/v1/webhooks/{hook_id}/deliveries").json()["items"]
                if len(pending) == 2 and all(d["last_error"] for d in pending) or time.monotonic() > deadline:
                    break
                time.sleep(0.2)
        assert len(pending) == 2 and {d["status"] for d in pending} == {"pending"}, pending
        assert all("ConnectError" in (d["last_error"] or "") for d in pending), pending  # its port is closed
        ids = sorted(d["notification"]["id"] for d in pending)
        assert first.sigkill_group() == []
    finally:
        first.close()
    receiver.start()
    second = Server(env, log)
    try:
        second.wait_ready()
        got = receiver.wait_for(2, timeout_s=120)
        time.sleep(1.0)
        counts = Counter(g["headers"]["webhook-id"] for g in receiver.accepted())
        assert sorted(counts) == ids and set(counts.values()) == {1}, (counts, second.log())
        assert all(Webhook(secret).verify(g["body"], g["headers"]) for g in got)
        with httpx.Client(base_url=second.base_url, timeout=30) as http:
            hook = http.get(f"/v1/webhooks/{hook_id}").json()
        assert hook["deliveries"] == {"pending": 0, "delivered": 2, "dead": 0}
    finally:
        second.close()
        receiver.stop()


def test_planetscope_webhooks(hooked, monkeypatch, capsys):
    """The command makes, lists and removes webhooks in the service's database; the service delivers to them.
    Bad input is exit 2 naming the flag, a URL the service may not call too."""
    import json

    from app.cli import main

    client, receiver = hooked
    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(client.settings.data_dir))
    monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", client.settings.sqlalchemy_url)
    assert main(["webhooks", "add", receiver.url, "--events", "asset.silent,job.fail"]) == 2
    assert "--events" in capsys.readouterr().err
    assert main(["webhooks", "add", receiver.url, "--events", "job.failed"]) == 2  # loopback is not allowed here
    err = capsys.readouterr().err
    assert err.startswith("error: URL:") and "loopback" in err and "Traceback" not in err
    monkeypatch.setenv("PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS", "127.0.0.0/8")
    args = ["webhooks", "add", receiver.url, "--events", "job.failed", "--assets", "WTG-C*", "--min-state", "watch"]
    assert main(args) == 0
    made = json.loads(capsys.readouterr().out)
    assert made["secret"].startswith("whsec_") and made["asset_ids"] == ["WTG-C*"] and made["min_state"] == "watch"
    served = client.get(f"/v1/webhooks/{made['id']}").json()
    assert served["url"] == receiver.url and served["created_by"] == "command line"
    assert main(["webhooks", "list"]) == 0
    listed = {h["id"]: h for h in json.loads(capsys.readouterr().out)}
    assert listed[made["id"]]["secret"] is None
    assert main(["webhooks", "deliveries", made["id"], "--status", "dead"]) == 0
    assert json.loads(capsys.readouterr().out) == []
    assert main(["webhooks", "redeliver", made["id"], "dl_" + "0" * 24]) == 2
    assert "DELIVERY" in capsys.readouterr().err
    assert main(["webhooks", "rm", made["id"]]) == 0
    assert client.get(f"/v1/webhooks/{made['id']}").status_code == 404
    assert main(["webhooks", "rm", made["id"]]) == 2
