"""Regression tests of the adversarial probe (each finding in docs/notes/reliability-history.md, "The adversarial
probe, 2026-12-16"; what they hold in docs/reliability.md, "The adversarial probes"): each test is one finding,
and failed on the code the probe broke.

One service (TestClient, warm bank, 2 workers, keys) serves most tests; the restart test starts its own
service twice on one data directory. Builds started here are cancelled (by an admin key) as soon as a test
has seen what it needs, so the workers are free for the next test. The HTTP-layer findings (slow headers,
the connection limit, uvicorn's own answers) need a real server: ``tests/app/test_resource_limits.py``.
"""

from __future__ import annotations

import concurrent.futures
import json
import time
from typing import Any

import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.app.test_service_auth import KeyRing, started_service
from tests.support.service import FS_HZ, npy_bytes, poll_job, post_record, start_service, wait_ready

META = {"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": FS_HZ, "speed_rpm": 12.0}


@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    return KeyRing(tmp_path_factory.mktemp("hkeys") / "keys.json")


@pytest.fixture(scope="module")
def service(tmp_path_factory, warm_data_dir, keys):
    keys.admin = keys.create("admin", ["admin"])
    root = tmp_path_factory.mktemp("hardening")
    with started_service(
        root,
        warm_from=warm_data_dir,
        api_keys_file=keys.path,
        sync_budget_s=5,
        job_quota_per_key=2,
        # a second name the service is reached by (a Host it is not reached by is 421: tests/app/test_origin.py)
        allowed_hosts="testserver,turbines.example",
    ) as client:
        assert wait_ready(client)["status"] == "ready"
        yield client


def db(client: Any, sql: str, **params: Any) -> list:
    engine = create_engine(client.settings.sqlalchemy_url)
    try:
        with engine.connect() as connection:
            return list(connection.execute(text(sql), params).all())
    finally:
        engine.dispose()


def upload(data: bytes, headers: dict, **meta: Any) -> dict:
    merged = {k: v for k, v in {**META, **meta}.items() if v is not None}
    return {"files": {"record": ("r.npy", data)}, "data": {"metadata": json.dumps(merged)}, "headers": headers}


def cancel_builds(client: Any, admin: dict) -> None:
    """Cancel every active diagnosis and template job (admin), so the workers are free for the next test (the
    diagnoses first: a diagnosis waiting for its key's quota would start a build when the build ends)."""
    for kind in ("diagnosis", "template", "diagnosis", "template"):
        for (job_id,) in db(client, "select id from jobs where kind = :k and status in ('queued', 'running')", k=kind):
            client.delete(f"/v1/jobs/{job_id}", headers=admin)


def wait_until(predicate: Any, timeout_s: float, step_s: float = 0.1) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return bool(predicate())


# ------------------------------------------------------------------ 1. a restart and a waiting diagnosis
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_a_restart_keeps_a_diagnosis_that_waits_on_its_build(tmp_path, warm_data_dir, record_bytes):
    """SIGTERM-like stop 3 s into a build, restart: the requeued diagnosis waits on the build again and is done
    (it failed "template bank unavailable ... retry the post"); posting it again answers the same diagnosis."""
    data_dir = tmp_path / "data"
    # both workers build (no slot kept for diagnoses): this test is about the restart, and builds twice as fast
    with start_service(data_dir, warm_from=warm_data_dir, sync_budget_s=1, reserved_diagnosis_workers=0) as client:
        wait_ready(client)
        first = post_record(client, record_bytes["npy_loose"], power_kw=1500.0)  # a new operating point
        assert first.status_code == 202, first.text
        accepted = first.json()
        time.sleep(3.0)
    with start_service(data_dir, sync_budget_s=1, reserved_diagnosis_workers=0) as client:
        wait_ready(client)
        job = poll_job(client, accepted["job_id"], timeout_s=240)
        diagnosis = client.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()
        assert job["status"] == "done" and diagnosis["status"] == "done", (job, diagnosis.get("error"))
        again = post_record(client, record_bytes["npy_loose"], power_kw=1500.0)
        assert again.status_code == 200 and again.json()["id"] == accepted["diagnosis_id"]


# ------------------------------------------------------------------ 2. one read stalls the service
def test_a_maximal_simulation_is_refused_by_its_cost(service, keys):
    """120 s at 100 kHz with spectrum and envelope peaked a worker at 6.4 GB: refused before it starts."""
    sim = keys.create("sim", ["simulate", "read"])
    answer = service.post(
        "/v1/simulations", headers=sim, json={"duration_s": 120, "fs_hz": 100000, "outputs": ["spectrum", "envelope"]}
    )
    assert answer.status_code == 422, answer.text
    assert answer.json()["errors"][0]["loc"] == ["body", "duration_s"] and "MiB" in answer.json()["detail"]


def test_a_simulation_document_is_bounded_and_its_signal_streams(service, keys):
    """The stored spectra are reduced (the document of a long record was 467 MB); the downloads stream."""
    sim = keys.create("sim", ["simulate", "read"])
    answer = service.post(
        "/v1/simulations",
        headers=sim,
        json={"duration_s": 1.0, "fs_hz": 60000, "outputs": ["spectrum", "envelope", "signal"]},
    )
    assert answer.status_code == 201, answer.text
    doc = service.get(f"/v1/simulations/{answer.json()['id']}", headers=sim).json()
    assert 1000 < len(doc["spectrum"]["frequency_hz"]) <= 20001, len(doc["spectrum"]["frequency_hz"])
    csv = service.get(doc["signal_url"], params={"format": "csv"}, headers=sim)
    assert csv.status_code == 200 and csv.text.count("\n") == 60000 + 1
    wav = service.get(doc["signal_url"], params={"format": "wav"}, headers=sim)
    import io

    from scipy.io import wavfile

    rate, samples = wavfile.read(io.BytesIO(wav.content))
    assert rate == 60000 and samples.size == 60000 and samples.dtype == np.float32


def test_health_routes_do_not_wait_for_a_thread(service):
    import inspect

    from app.web.routes.operations import healthz

    assert inspect.iscoroutinefunction(healthz)  # served on the loop, never queued behind in_db threads
    started = time.perf_counter()
    assert service.head("/healthz").status_code == 200
    assert time.perf_counter() - started < 1.0


# ------------------------------------------------------------------ 3. cost, cancel, saturation
@pytest.mark.parametrize(
    "override, field",
    [
        ({"bearing": {"rollers": 24000}}, "gearbox.bearing.rollers"),
        ({"gears": {"planets": 5}}, "gearbox.gears.planets"),  # assembles (105/5), but neighbours overlap
        ({"planet_mass": 1e-300}, "gearbox.planet_mass"),
        ({"gears": {"fourier_terms": 10**400}}, "gearbox.gears.fourier_terms"),
    ],
)
def test_gearbox_parameters_have_physical_ranges(service, keys, override, field):
    sim = keys.create("sim", ["simulate", "read"])
    body = json.dumps({"speed_rpm": 12, "gearbox": {"preset": "paper-2mw", **override}})
    answer = service.post("/v1/templates", headers={**sim, "content-type": "application/json"}, content=body)
    assert answer.status_code == 422, answer.text
    assert field in ".".join(str(p) for p in answer.json()["errors"][0]["loc"]), answer.json()


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_cancelling_a_build_frees_its_workers(service, keys):
    """The template job was cancelled, but both workers kept simulating its members for a minute."""
    sim = keys.create("sim", ["simulate", "read"])
    answer = service.post("/v1/templates", headers=sim, json={"speed_rpm": 13.0})
    assert answer.status_code in (201, 202), answer.text
    if answer.status_code == 201:
        pytest.skip("the build finished within the budget")
    job_id = answer.json()["job_id"]
    pool = service.app.state.runner.pool
    assert wait_until(lambda: pool.gate.busy > 0, 30)
    assert service.delete(f"/v1/jobs/{job_id}", headers=sim).json()["status"] == "cancelled"
    assert wait_until(lambda: pool.gate.busy == 0, 5), f"{pool.gate.busy} workers still busy after the cancel"


def test_readiness_reports_a_saturated_pool():
    """/readyz said 200 while a warm diagnosis had waited 91 s for a worker."""
    import asyncio

    from app.jobs.pool import PriorityGate

    async def scenario() -> float:
        gate = PriorityGate(1)
        await gate.acquire(2)  # a build holds the only worker
        waiter = asyncio.ensure_future(gate.acquire(0))
        await asyncio.sleep(0.3)
        waited = gate.oldest_wait_s(0)
        gate.release(2)
        await waiter
        return waited

    assert asyncio.run(scenario()) >= 0.25


def test_a_reserved_slot_keeps_diagnoses_ahead_of_builds():
    import asyncio

    from app.jobs.pool import PriorityGate

    async def scenario() -> list[str]:
        gate = PriorityGate(2, reserved=1)
        order = []
        await gate.acquire(2)  # one build member runs
        other = asyncio.ensure_future(gate.acquire(2))  # the second must wait: the last slot is reserved
        await asyncio.sleep(0.05)
        order.append("build waits" if not other.done() else "build ran")
        await asyncio.wait_for(gate.acquire(0), 1)  # a diagnosis gets the reserved slot at once
        order.append("diagnosis ran")
        other.cancel()
        return order

    assert asyncio.run(scenario()) == ["build waits", "diagnosis ran"]


# ------------------------------------------------------------------ 4. quota and the bank key
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_builds_are_charged_to_the_key_whose_diagnoses_need_them(service, keys, record_bytes):
    """A key with ingest and read started 6 builds at once (owner 'system': no quota applied)."""
    ingest = keys.create("ingest", ["ingest", "read"], ["WTG-Q"])
    for n in range(4):
        answer = service.post(
            "/v1/diagnoses",
            **upload(
                record_bytes["npy_loose"],
                ingest,
                asset_id="WTG-Q",
                power_kw=1000.0 + 100 * n,
                measured_at=f"2026-11-0{n + 1}T00:00:00Z",
            ),
        )
        assert answer.status_code in (201, 202), answer.text
    try:
        time.sleep(1.0)
        builds = db(service, "select owner from jobs where kind = 'template' and status in ('queued', 'running')")
        assert 0 < len(builds) <= service.settings.job_quota_per_key, builds
        assert all(owner.startswith("key_") for (owner,) in builds), builds
    finally:
        cancel_builds(service, keys.admin)


def test_a_renamed_gearbox_shares_its_bank(service, keys, record_bytes):
    """gearbox.name was part of the bank key: a name-only change started an 18 s build."""
    ingest = keys.create("ingest", ["ingest", "read"])
    # the banks there before the post (the session's warm one, and any another test of this worker left in the
    # session's cache): the renamed gearbox's diagnosis must use one of them and add none
    before = {t["id"] for t in service.get("/v1/templates", headers=keys.admin).json()["items"]}
    answer = service.post(
        "/v1/diagnoses",
        **upload(
            record_bytes["npy_loose"],
            ingest,
            asset_id="WTG-NAME",
            power_kw=2000.0,  # the warm bank's point: no other bank needed
            gearbox={"preset": "paper-2mw", "name": "WTG-NAME's gearbox"},
        ),
    )
    assert answer.status_code in (201, 202), answer.text
    if answer.status_code == 202:  # workers restarting after an earlier test's cancel
        poll_job(service, answer.json()["job_id"], headers=ingest, timeout_s=60)
    diagnosis = service.get(answer.headers["location"], headers=ingest).json()
    after = {t["id"] for t in service.get("/v1/templates", headers=keys.admin).json()["items"]}
    assert diagnosis["status"] == "done" and diagnosis["severity"]["template_set_id"] in before, diagnosis
    assert after == before
    assert not db(service, "select id from jobs where kind = 'template' and asset_id = 'WTG-NAME'")


# ------------------------------------------------------------------ 7. identity is a key id
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_a_key_named_like_the_internal_owner_cannot_cancel_a_build(service, keys, record_bytes):
    owner = keys.create("wtg01", ["ingest", "read"], ["WTG-01"])
    system = {"Authorization": f"Bearer {keys.store.create('system', ('ingest', 'read'), ('WTG-02',))}"}
    posted = service.post(
        "/v1/diagnoses", **upload(record_bytes["npy_loose"], owner, power_kw=1700.0, measured_at="2026-10-01T00:00:00Z")
    )
    assert posted.status_code == 202 or posted.json()["status"] == "done", posted.text
    try:
        if posted.status_code == 202:
            job = service.get(f"/v1/jobs/{posted.json()['job_id']}", headers=owner).json()
            assert wait_until(
                lambda: service.get(f"/v1/jobs/{posted.json()['job_id']}", headers=owner).json()["waiting_for"], 10
            )
            build = service.get(f"/v1/jobs/{posted.json()['job_id']}", headers=owner).json()["waiting_for"]
            assert service.delete(f"/v1/jobs/{build}", headers=system).status_code == 403
            assert service.delete(f"/v1/jobs/{build}", headers=owner).status_code == 403  # shared: admin only
            assert job["status"] in ("queued", "running")
    finally:
        cancel_builds(service, keys.admin)


def test_a_key_recreated_under_a_revoked_name_inherits_nothing(service, keys):
    first = {"Authorization": f"Bearer {keys.store.create('ops', ('simulate', 'read'), ('*',))}"}
    answer = service.post("/v1/simulations", headers=first, json={"duration_s": 0.5})
    assert answer.status_code in (201, 202), answer.text
    job_id = answer.json()["job_id"]
    keys.store.revoke("ops")
    second = {"Authorization": f"Bearer {keys.store.create('ops', ('simulate',), ('*',))}"}
    assert service.get(f"/v1/jobs/{job_id}", headers=second).status_code == 403
    assert service.delete(f"/v1/jobs/{job_id}", headers=second).status_code == 403


def test_a_keys_file_without_ids_loads_with_stable_ids(tmp_path):
    from app.access.keys import KeyStore, key_digest

    path = tmp_path / "keys.json"
    path.write_text(
        json.dumps(
            {
                "keys": [
                    {"name": "old", "hash": key_digest("ps_x"), "scopes": ["read"], "assets": ["*"], "created_at": ""}
                ]
            }
        )
    )
    ids = {KeyStore(path).load()[0].id for _ in range(2)}
    assert len(ids) == 1 and next(iter(ids)).startswith("key_")
    assert KeyStore(path).verify("ps_x").id in ids


# ------------------------------------------------------------------ 8. concurrent repeats of a refused record
def test_concurrent_repeats_of_a_refused_record_all_get_its_422(service, keys):
    """Ten identical posts of white noise: one 422 and nine 200 with a pending id that then answered 404."""
    ingest = keys.create("ingest", ["ingest", "read"])
    noise = npy_bytes(np.random.default_rng(8).normal(size=int(30 * FS_HZ)))
    request = upload(noise, ingest, asset_id="WTG-NOISE", speed_rpm=None)
    with concurrent.futures.ThreadPoolExecutor(10) as pool:
        answers = list(pool.map(lambda _: service.post("/v1/diagnoses", **request), range(10)))
    statuses = sorted(a.status_code for a in answers)
    assert statuses == [422] * 10, [(a.status_code, a.text[:200]) for a in answers]


# ------------------------------------------------------------------ 9. cancelled during its own POST
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_a_diagnosis_cancelled_during_its_post_is_409_and_a_repost_runs_it_again(service, keys, record_bytes):
    ingest = keys.create("ingest", ["ingest", "read"])
    request = upload(record_bytes["npy_loose"], ingest, asset_id="WTG-C", power_kw=1900.0)
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        pending = pool.submit(service.post, "/v1/diagnoses", **request)
        found = wait_until(
            lambda: db(
                service,
                "select j.id from jobs j join diagnoses d on d.job_id = j.id "
                "where d.asset_id = 'WTG-C' and j.status = 'running'",
            ),
            20,
        )
        assert found
        job_id = db(service, "select j.id from jobs j join diagnoses d on d.job_id = j.id where d.asset_id = 'WTG-C'")[
            0
        ][0]
        assert service.delete(f"/v1/jobs/{job_id}", headers=ingest).json()["status"] == "cancelled"
        answer = pending.result(60)
    try:
        assert answer.status_code == 409, answer.text
        assert answer.headers["content-type"].startswith("application/problem+json")
        again = service.post("/v1/diagnoses", **{**request, "headers": ingest})
        assert again.status_code in (201, 202), again.text  # run again, not the failed one
        assert db(service, "select status from jobs where id = :j", j=job_id)[0][0] in ("queued", "running", "done")
    finally:
        cancel_builds(service, keys.admin)


# ------------------------------------------------------------------ minor
def test_head_and_options_answer_everywhere(service, keys):
    reader = keys.create("reader", ["read"])
    for path in ("/healthz", "/readyz", "/v1/assets", "/v1/gearboxes/presets"):
        get, head = service.get(path, headers=reader), service.head(path, headers=reader)
        assert head.status_code == get.status_code and head.content == b"", path
        options = service.options(path)
        assert options.status_code == 204 and "GET" in options.headers["allow"], path
    assert "POST" in service.options("/v1/diagnoses").headers["allow"]


def test_a_trailing_slash_redirect_never_names_the_host(service, keys):
    reader = keys.create("reader", ["read"])
    answer = service.get("/v1/assets/?limit=5", headers={**reader, "host": "turbines.example"}, follow_redirects=False)
    assert answer.status_code in (307, 308) and answer.headers["location"] == "/v1/assets?limit=5"


def test_a_record_part_without_a_filename_is_told_to_be_a_file(service, keys, record_bytes):
    """It got "Expected UploadFile" or "Part exceeded maximum size of 1024KB"."""
    ingest = keys.create("ingest", ["ingest", "read"])
    for data, status in ((record_bytes["f32le_loose"][:40000], 422), (record_bytes["npy_loose"], 400)):
        answer = service.post(
            "/v1/diagnoses", headers=ingest, data={"metadata": json.dumps(META)}, files={"record": (None, data)}
        )
        assert answer.status_code == status, answer.text
        assert "file part" in answer.json()["detail"] + json.dumps(answer.json().get("errors")), answer.text


def test_watch_not_below_alarm_is_refused_at_the_door(service, keys, record_bytes):
    """The check ran after the analysis and named record.thresholds."""
    ingest = keys.create("ingest", ["ingest", "read"])
    answer = service.post(
        "/v1/diagnoses",
        **upload(record_bytes["npy_loose"], ingest, asset_id="WTG-T", watch_percent=60, alarm_percent=50),
    )
    assert answer.status_code == 422 and answer.json()["errors"][0]["loc"] == ["body", "metadata", "alarm_percent"]
    assert not db(service, "select id from diagnoses where asset_id = 'WTG-T'")
