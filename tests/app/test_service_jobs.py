"""Jobs: 202 and polling, one template job shared by concurrent posts, progress, cancellation, simulations."""

from __future__ import annotations

import io
import threading
import time

import numpy as np
import pytest

from tests.support.service import FS_HZ, poll_job, post_record, start_service, wait_ready


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_budget_zero_answers_202_then_the_job_finishes(make_service, record_bytes):
    with make_service(sync_budget_s=0) as client:
        answer = post_record(client, record_bytes["npy_loose"])
        assert answer.status_code == 202, answer.text
        accepted = answer.json()
        assert set(accepted) >= {"job_id", "diagnosis_id", "status_url"}
        assert accepted["status_url"] == f"/v1/jobs/{accepted['job_id']}"
        pending = client.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()
        assert pending["status"] in ("pending", "done")
        job = poll_job(client, accepted["job_id"])
        assert job["status"] == "done" and job["progress"] == 1.0 and job["kind"] == "diagnosis"
        assert job["result_url"] == f"/v1/diagnoses/{accepted['diagnosis_id']}"
        done = client.get(job["result_url"]).json()
        assert done["status"] == "done" and done["severity"]["state"] == "alarm"
        # the repeat of a post that was answered 202 returns the (now done) diagnosis
        again = post_record(client, record_bytes["npy_loose"])
        assert again.status_code == 200 and again.json()["id"] == accepted["diagnosis_id"]


@pytest.fixture(scope="module")
def records_13rpm():
    """Two 30 s records at 12.6 rpm (off the warm bank's speed by 5 %: a cold bank), 30 % and 60 % loose."""
    from model.physics.simulation import simulate
    from tests.support.service import npy_bytes

    return [
        npy_bytes(
            simulate("paper-2mw", speed_rpm=12.6, faults={2: d}, fs_hz=FS_HZ, duration_s=30.0).sensor_acceleration
        )
        for d in (30.0, 60.0)
    ]


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_concurrent_posts_share_one_template_job(make_service, records_13rpm):
    """Two records at a speed with no bank: one template job, both diagnoses wait on it and finish."""
    with make_service(sync_budget_s=0) as client:
        wait_ready(client)
        answers = [
            post_record(client, data, asset_id=f"WTG-{i}", speed_rpm=12.6) for i, data in enumerate(records_13rpm)
        ]
        assert [a.status_code for a in answers] == [202, 202]
        jobs = [a.json()["job_id"] for a in answers]
        # both diagnosis jobs come to wait on the same template job
        deadline, waiting = time.monotonic() + 30, set()
        progress_seen = []
        while time.monotonic() < deadline:
            docs = [client.get(f"/v1/jobs/{j}").json() for j in jobs]
            waiting = {d["waiting_for"] for d in docs if d["waiting_for"]}
            if len(waiting) == 1 and all(d["waiting_for"] for d in docs):
                break
            time.sleep(0.1)
        assert len(waiting) == 1, docs
        template_job = client.get(f"/v1/jobs/{waiting.pop()}").json()
        assert template_job["kind"] == "template" and template_job["result_url"].startswith("/v1/templates/")
        while True:
            doc = client.get(f"/v1/jobs/{jobs[0]}").json()
            progress_seen.append(doc["progress"])
            if doc["status"] != "running" and doc["status"] != "queued":
                break
            time.sleep(0.3)
        finals = [poll_job(client, j) for j in jobs]
        assert [f["status"] for f in finals] == ["done", "done"], finals
        # progress rises monotonically to 1 through the template build
        assert progress_seen == sorted(progress_seen) and progress_seen[-1] == 1.0
        assert any(0 < p < 1 for p in progress_seen)
        # each record's looseness estimate (the looseness cause's own degree, whatever its probability)
        degrees = [
            next(
                c
                for c in client.get(f"/v1/diagnoses/{a.json()['diagnosis_id']}").json()["severity"]["causes"]
                if c["cause"] == "looseness"
            )["parameter"]["degree_percent"]
            for a in answers
        ]
        assert 20 <= degrees[0] <= 42 and 45 <= degrees[1] <= 80, degrees
        sets = client.get("/v1/templates", params={"speed_rpm": 12.6}).json()["items"]
        assert len(sets) == 1
        template = client.get(template_job["result_url"]).json()
        assert template["speed_rpm"] == pytest.approx(12.6, rel=0.006)


def test_simulation_sync_outputs_and_signal_formats(make_service):
    with make_service(sync_budget_s=60) as client:
        body = {
            "speed_rpm": 12,
            "fault": {"planet": 1, "degree_percent": 40},
            "fs_hz": 2048,
            "duration_s": 2,
            "outputs": ["signal", "spectrum", "envelope", "support_stiffness"],
            "fmax_hz": 100,
        }
        answer = client.post("/v1/simulations", json=body)
        assert answer.status_code == 201, answer.text
        sim = answer.json()
        assert sim["status"] == "done" and sim["summary"]["samples"] == 4096
        assert max(sim["spectrum"]["frequency_hz"]) <= 100 and len(sim["envelope"]["amplitude"]) > 0
        stiffness = sim["support_stiffness"]
        # docs/model.md: the loose planet's support is softer than the healthy ones
        assert stiffness["static_n_per_m"][0] < min(stiffness["static_n_per_m"][1:])
        assert client.get(f"/v1/simulations/{sim['id']}").json()["summary"] == sim["summary"]
        npy = client.get(sim["signal_url"], params={"format": "npy"})
        samples = np.load(io.BytesIO(npy.content), allow_pickle=False)
        assert samples.shape == (4096,)
        assert np.sqrt(np.mean(samples**2)) == pytest.approx(sim["summary"]["rms_m_s2"], rel=1e-9)
        csv = client.get(sim["signal_url"], params={"format": "csv"})
        assert csv.headers["content-type"].startswith("text/csv") and csv.text.startswith("time_s,")
        assert len(csv.text.strip().splitlines()) == 4097
        wav = client.get(sim["signal_url"], params={"format": "wav"})
        assert wav.content[:4] == b"RIFF"
        assert client.get(sim["signal_url"], params={"format": "mat"}).status_code == 422
        bad = client.post("/v1/simulations", json={**body, "fault": {"planet": 7, "degree_percent": 40}})
        assert bad.status_code == 422 and "fault.planet" in bad.json()["detail"]
        bad = client.post("/v1/simulations", json={**body, "fs_hz": 100})
        assert bad.status_code == 422 and "fs_hz" in bad.json()["detail"]
        bad = client.post("/v1/simulations", json={**body, "duration_s": 1e6})
        assert bad.status_code == 422
        assert client.get("/v1/simulations/sim_nope").status_code == 404


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_cancel_a_running_simulation(make_service):
    with make_service(sync_budget_s=0) as client:
        wait_ready(client)
        answer = client.post("/v1/simulations", json={"speed_rpm": 12, "fs_hz": 5120, "duration_s": 60})
        assert answer.status_code == 202
        job_id = answer.json()["job_id"]
        deadline = time.monotonic() + 30
        while client.get(f"/v1/jobs/{job_id}").json()["progress"] <= 0 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert 0 < client.get(f"/v1/jobs/{job_id}").json()["progress"] < 1
        cancelled = client.delete(f"/v1/jobs/{job_id}").json()
        assert cancelled["status"] == "cancelled"
        time.sleep(1.5)
        assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "cancelled"
        sim = client.get(f"/v1/simulations/{answer.json()['simulation_id']}").json()
        assert sim["status"] == "failed" and sim["error"]["title"] == "cancelled"
        # the worker stopped: a new short simulation runs at once
        quick = client.post("/v1/simulations", json={"speed_rpm": 12, "fs_hz": 2048, "duration_s": 0.5})
        assert poll_job(client, quick.json()["job_id"], timeout_s=30)["status"] == "done"
        assert client.get("/v1/jobs/job_nope").status_code == 404


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_interrupted_jobs_run_again_after_a_restart(tmp_path, warm_data_dir, record_bytes):
    """A job left 'running' by a dead process is queued again at start-up and finishes."""
    from sqlalchemy import update

    from app.persistence.db import JobRow, make_engine
    from app.persistence.sessions import make_sessionmaker

    data_dir = tmp_path / "data"
    with start_service(data_dir, warm_from=warm_data_dir, sync_budget_s=0) as client:
        accepted = post_record(client, record_bytes["npy_loose"]).json()
    engine = make_engine(f"sqlite:///{data_dir / 'planetscope.db'}")
    with make_sessionmaker(engine)() as session:
        session.execute(update(JobRow).where(JobRow.id == accepted["job_id"]).values(status="running"))
        session.commit()
    engine.dispose()
    with start_service(data_dir, sync_budget_s=0) as client:
        job = poll_job(client, accepted["job_id"])
        assert job["status"] == "done" and job["attempts"] >= 1
        assert client.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()["status"] == "done"


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_warm_posts_from_threads_are_each_stored_once(make_service, record_bytes):
    with make_service(sync_budget_s=60) as client:
        wait_ready(client)
        base = record_bytes["samples_loose"]
        results, lock = [], threading.Lock()

        def post(i: int) -> None:
            # distinct content per post: a tiny offset keeps the physics and changes the hash
            data = (base + 1e-9 * (i + 1)).astype("<f4").tobytes()
            answer = post_record(client, data, filename="r.f32le", measured_at=f"2026-12-02T{i:02d}:00:00Z")
            with lock:
                results.append(answer)

        threads = [threading.Thread(target=post, args=(i,)) for i in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert sorted(a.status_code for a in results) == [201] * 8
        ids = {a.json()["id"] for a in results}
        items = client.get("/v1/diagnoses", params={"asset_id": "WTG-01", "limit": 100}).json()["items"]
        assert ids == {d["id"] for d in items} and len(items) == 8


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_cancelling_a_template_job_fails_the_diagnoses_waiting_on_it(make_service, records_13rpm):
    """Found in review: they stayed 'running' for ever. They fail with it, and a new post can try again."""
    with make_service(sync_budget_s=0) as client:
        wait_ready(client)
        accepted = post_record(client, records_13rpm[0], asset_id="WTG-C", speed_rpm=12.6).json()
        deadline, waiting = time.monotonic() + 30, None
        while waiting is None and time.monotonic() < deadline:
            waiting = client.get(f"/v1/jobs/{accepted['job_id']}").json()["waiting_for"]
            time.sleep(0.1)
        assert waiting is not None
        assert client.delete(f"/v1/jobs/{waiting}").json()["status"] == "cancelled"
        job = poll_job(client, accepted["job_id"], timeout_s=10)
        assert job["status"] == "failed" and job["error"]["title"] == "templates cancelled"
        diagnosis = client.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()
        assert diagnosis["status"] == "failed" and diagnosis["error"]["title"] == "templates cancelled"
