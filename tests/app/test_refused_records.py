"""Issue #26, item 4: records the analysis refuses (422) were kept for ever.

Five white-noise uploads refused by the analysis left five files (24 MB) and five ``records`` rows with no
diagnosis: any ingest key could fill the disk 64 MiB per 422. Now a refusal releases its record (the file, and
the row when no diagnosis is left; app.persistence.repository.release_record) in the transaction that refuses it, and a
sweep at start and every 10 minutes deletes what a crash left. Each test failed on the code before: the
files and rows stayed.

White noise is refused (no planet-pass line stands out of it). A csv of two columns, the session's loose
record and white noise, is one content refused for one post (``channel: noise``) and kept for another
(``channel: loose``).
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import shutil
import signal
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.support.process import Server
from tests.support.service import FS_HZ, npy_bytes, poll_job, post_record


def noise(seed: int, seconds: float = 30.0) -> bytes:
    return npy_bytes(np.random.default_rng(seed).normal(size=int(seconds * FS_HZ)))


def stored_files(data_dir: Path) -> set[str]:
    """The record files in the data directory (temporary ones aside)."""
    return {p.name for p in (data_dir / "records").glob("??/*") if not p.name.startswith(".")}


def query(url: str, sql: str) -> list:
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            return list(connection.execute(text(sql)).all())
    finally:
        engine.dispose()


def kept_records(url: str) -> set[str]:
    return {sha for (sha,) in query(url, "select sha256 from records")}


@pytest.fixture(params=["sqlite", "postgresql"])
def backend(request) -> dict:
    if request.param == "sqlite":
        return {}
    return {"database_url": request.getfixturevalue("fresh_postgres_url")}


@pytest.mark.slow  # eight posts at once (seven refused, one kept) through a warm service, per backend (~7 s each)
def test_refused_records_keep_nothing_under_concurrency(make_service, tmp_path, backend, record_bytes):
    """Three distinct noise records and one repeated three times, posted at once: all 422, and no file, no
    ``records`` row, no diagnosis and no job of theirs stay. The loose record posted at the same time for
    one asset by its noise column (refused) and for another by its loose column (kept) is kept whole: its
    file survives the refusal of its content."""
    data_dir = tmp_path / "data"
    loose, hiss = (
        record_bytes["samples_loose"],
        np.random.default_rng(5).normal(size=record_bytes["samples_loose"].size),
    )
    shared = ("loose,noise\n" + "\n".join(f"{a:.9e},{b:.9e}" for a, b in zip(loose, hiss, strict=True))).encode()
    # a budget long enough for every analysis to end while its client waits (the 422 path), on a loaded machine
    with make_service(data_dir=data_dir, workers=2, sync_budget_s=300, **backend) as client:
        url = client.settings.sqlalchemy_url
        refused = [(noise(seed), f"WTG-N{seed}", {}) for seed in range(3)] + [(noise(100), "WTG-NS", {})] * 3
        refused.append((shared, "WTG-HISS", {"channel": "noise", "format": "csv", "filename": "r.csv"}))
        with concurrent.futures.ThreadPoolExecutor(8) as pool:
            kept = pool.submit(
                post_record, client, shared, asset_id="WTG-KEEP", filename="r.csv", channel="loose", format="csv"
            )
            answers = list(pool.map(lambda job: post_record(client, job[0], asset_id=job[1], **job[2]), refused))
            kept_answer = kept.result()
        assert [a.status_code for a in answers] == [422] * len(refused), [a.text[:200] for a in answers]
        assert kept_answer.status_code == 201, kept_answer.text[:300]
        diagnosis = kept_answer.json()
        sha = diagnosis["record"]["sha256"]
        assert stored_files(data_dir) == {sha}
        assert kept_records(url) == {sha}
        assert query(url, "select asset_id from diagnoses") == [("WTG-KEEP",)]
        assert len(query(url, "select id from jobs where kind = 'diagnosis'")) == 1
        record = client.get(f"/v1/diagnoses/{diagnosis['id']}/record")
        assert record.status_code == 200 and record.content == shared


def test_a_refusal_after_202_keeps_the_refusal_and_not_the_bytes(make_service, tmp_path):
    """A refusal that comes after the 202 stays on the diagnosis (the client polls for it), but the record's
    bytes go with it: its /record is 404, and the file is gone."""
    data_dir = tmp_path / "data"
    with make_service(data_dir=data_dir, workers=1, sync_budget_s=0) as client:
        accepted = post_record(client, noise(7), asset_id="WTG-LATE", speed_rpm=None)
        assert accepted.status_code == 202, accepted.text
        job = poll_job(client, accepted.json()["job_id"], timeout_s=120)
        assert job["status"] == "failed" and job["error"]["field"], job
        diagnosis = client.get(f"/v1/diagnoses/{accepted.json()['diagnosis_id']}").json()
        assert diagnosis["status"] == "failed" and diagnosis["error"]["field"]
        assert client.get(f"/v1/diagnoses/{diagnosis['id']}/record").status_code == 404
        assert stored_files(data_dir) == set()


@pytest.mark.slow  # two real server processes and a kill; CI runs it
def test_kill_9_during_refusals_leaves_nothing_after_a_restart(tmp_path, warm_data_dir, record_bytes):
    """A real ``planetscope serve``: twelve refused posts at once, SIGKILL half-way through; leftovers of the
    old code planted too (a ``records`` row and file without a diagnosis, and a file without a row). After a
    restart (PLANETSCOPE_ORPHAN_GRACE_S=0: no other process writes here) the start-up sweep leaves exactly
    the files and rows of the records a kept diagnosis references."""
    data_dir = tmp_path / "data"
    shutil.copytree(warm_data_dir / "templates", data_dir / "templates")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env.update(PLANETSCOPE_DATA_DIR=str(data_dir), PLANETSCOPE_WORKERS="2", PLANETSCOPE_SYNC_BUDGET_S="60")
    url = f"sqlite:///{(data_dir / 'planetscope.db').resolve()}"
    # the operating point of the warm bank (12 rpm, 2000 kW): no template build
    meta = {
        "asset_id": "WTG-K",
        "measured_at": "2026-12-01T10:00:00Z",
        "fs_hz": FS_HZ,
        "speed_rpm": 12.0,
        "power_kw": 2000.0,
    }

    def post(client: httpx.Client, base: str, data: bytes, **extra) -> int:
        form = {"metadata": json.dumps({**meta, **extra})}
        try:
            return client.post(f"{base}/v1/diagnoses", files={"record": ("r.npy", data)}, data=form).status_code
        except httpx.TransportError:
            return 0  # killed under it

    server = Server(env, tmp_path / "serve1.log")
    try:
        with httpx.Client(timeout=120) as client:
            server.wait_ready(client)
            assert post(client, server.base_url, record_bytes["npy_loose"]) in (201, 202)  # a kept record
            with concurrent.futures.ThreadPoolExecutor(12) as pool:
                futures = [
                    pool.submit(post, client, server.base_url, noise(60 + i), asset_id=f"WTG-R{i}", speed_rpm=None)
                    for i in range(12)
                ]
                time.sleep(4.0)  # some refused, some analysing, some being written
                os.killpg(server.proc.pid, signal.SIGKILL)
                statuses = [f.result() for f in futures]
        assert 0 in statuses or 422 in statuses, statuses
    finally:
        server.close()
    # the old code's leftovers: a record row and file without a diagnosis, and a file without a row
    from app.persistence.blobs import RecordStore

    store = RecordStore(data_dir / "records")
    stray = [store.put(noise(90, 2.0)), store.put(noise(91, 2.0))]
    engine = create_engine(url)
    with engine.begin() as connection:
        connection.execute(
            text("insert into records (sha256, size_bytes, created_at) values (:s, 1, '2026-12-01 00:00:00')"),
            {"s": stray[0]},
        )
    engine.dispose()
    assert set(stray) <= stored_files(data_dir)
    server = Server({**env, "PLANETSCOPE_ORPHAN_GRACE_S": "0"}, tmp_path / "serve2.log")
    try:
        with httpx.Client(timeout=60) as client:
            server.wait_ready(client)
            kept = {
                sha
                for (sha, status, error) in query(url, "select record_sha256, status, error from diagnoses")
                if not (status == "failed" and error and json.loads(error).get("field"))
            }
            assert len(kept) >= 1
            # the requeued posts may still be analysed (and refused) after the restart: wait for the queue
            deadline = time.monotonic() + 300
            while active := query(url, "select id, kind, status from jobs where status in ('queued', 'running')"):
                assert time.monotonic() < deadline, f"jobs did not finish after the restart: {active}"
                time.sleep(0.5)
            kept = {
                sha
                for (sha, status, error) in query(url, "select record_sha256, status, error from diagnoses")
                if not (status == "failed" and error and json.loads(error).get("field"))
            }
            assert stored_files(data_dir) == kept, server.log()
            referenced = {sha for (sha,) in query(url, "select record_sha256 from diagnoses")}
            assert kept_records(url) == referenced
    finally:
        server.close()
