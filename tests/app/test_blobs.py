"""The blob store (app/persistence/blobs.py): a local folder as today, and S3 against moto's server on loopback;
the service keeping records, simulations and banks in S3 with an empty data directory."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from app.persistence.blobs import (
    BlobMissing,
    BlobTemplateCache,
    LocalBlobStore,
    RecordStore,
    S3BlobStore,
    open_blob_store,
    template_cache,
)
from tests.support.s3 import s3_bucket, s3_server  # noqa: F401
from tests.support.service import post_record, wait_ready


def exercise(store) -> None:
    """What every backend must do alike."""
    store.put("records/ab/abc", b"one")
    store.put("records/ab/abc", b"two")  # a whole replacement
    store.put("templates/k.json", b"{}")
    assert store.get("records/ab/abc") == b"two" and store.size("records/ab/abc") == 3
    assert store.size("records/zz/none") is None
    with pytest.raises(BlobMissing):
        store.get("records/zz/none")
    with pytest.raises(KeyError):  # BlobMissing is a KeyError
        list(store.stream("records/zz/none"))
    assert store.keys("records/") == ["records/ab/abc"]
    assert store.keys("templates/") == ["templates/k.json"]
    assert b"".join(store.stream("records/ab/abc", chunk_bytes=1)) == b"two"
    for bad in ("../etc/passwd", "/abs", "a//b", "a/./b", ""):
        with pytest.raises(ValueError):
            store.put(bad, b"x")
    assert store.problem() is None


def test_local_store_keeps_todays_layout(tmp_path):
    store = LocalBlobStore(tmp_path)
    exercise(store)
    assert (tmp_path / "records" / "ab" / "abc").read_bytes() == b"two"
    # an interrupted write's temporary is no blob
    (tmp_path / "records" / "ab" / ".tmp-123").write_bytes(b"half")
    assert store.keys("records/") == ["records/ab/abc"]
    records = RecordStore(store, "records/")
    sha = records.put(b"record bytes")
    assert records.path(sha) == tmp_path / "records" / sha[:2] / sha
    assert RecordStore(tmp_path / "records").get(sha) == b"record bytes"  # the folder form, as before


def test_s3_store_round_trip(s3_server, s3_bucket):  # noqa: F811
    store = open_blob_store(s3_bucket, "unused", s3_server.endpoint_url)
    assert isinstance(store, S3BlobStore) and store.prefix == "planetscope"
    exercise(store)
    names = [o["Key"] for o in s3_server.client().list_objects_v2(Bucket=store.bucket)["Contents"]]
    assert sorted(names) == ["planetscope/records/ab/abc", "planetscope/templates/k.json"]
    assert store.local_path("records/ab/abc") is None
    missing = S3BlobStore("no-such-bucket", "", s3_server.endpoint_url)
    assert missing.problem() is not None


def test_blob_urls(tmp_path):
    assert isinstance(open_blob_store(None, tmp_path), LocalBlobStore)
    assert open_blob_store(f"file://{tmp_path}/blobs", "x").root == tmp_path / "blobs"
    for bad in ("ftp://host/x", "s3:///prefix", "file://otherhost/x"):
        with pytest.raises(ValueError):
            open_blob_store(bad, tmp_path)


def test_banks_through_s3(s3_server, s3_bucket, bank_12rpm):  # noqa: F811
    store = open_blob_store(s3_bucket, "unused", s3_server.endpoint_url)
    cache = template_cache(store)
    assert isinstance(cache, BlobTemplateCache)
    assert cache.load(bank_12rpm.key) is None
    cache.store(bank_12rpm)
    fresh = template_cache(store)  # another node
    assert fresh.keys() == [bank_12rpm.key]
    bank = fresh.load(bank_12rpm.key)
    assert (
        bank is not None and bank.key == bank_12rpm.key and bank.features == json.loads(json.dumps(bank_12rpm.features))
    )
    store.put("templates/broken.json", b"{not json")
    assert fresh.load("broken") is None


@pytest.mark.service
def test_service_keeps_everything_in_s3(tmp_path, s3_server, s3_bucket, record_bytes, bank_12rpm):  # noqa: F811
    """A service with PLANETSCOPE_BLOB_URL=s3://...: the bank put in the bucket by another node is indexed at
    start-up, a posted record is stored as an object and diagnosed by a worker that reads it from there, the
    download, the spectrum and a reference simulation are served from the bucket; the data directory keeps
    only the SQLite database."""
    from tests.support.service import start_service

    store = open_blob_store(s3_bucket, "unused", s3_server.endpoint_url)
    template_cache(store).store(bank_12rpm)
    data = tmp_path / "data"
    with start_service(data, blob_url=s3_bucket, s3_endpoint_url=s3_server.endpoint_url, sync_budget_s=60) as client:
        ready = wait_ready(client)
        assert ready["checks"]["record_store"] == "ok" and ready["checks"]["template_cache"] == "ok", ready
        answer = post_record(client, record_bytes["npy_loose"])
        assert answer.status_code == 201, answer.text
        diagnosis = answer.json()
        assert diagnosis["severity"]["state"] == "alarm"
        sha = diagnosis["record"]["sha256"]
        assert store.get(f"records/{sha[:2]}/{sha}") == record_bytes["npy_loose"]
        download = client.get(f"/v1/diagnoses/{diagnosis['id']}/record")
        assert download.status_code == 200 and download.content == record_bytes["npy_loose"]
        spectrum = client.get(f"/v1/diagnoses/{diagnosis['id']}/envelope")
        assert spectrum.status_code == 200 and len(spectrum.json()["frequency_hz"]) > 100

        body = {"speed_rpm": 12, "fs_hz": 2048, "duration_s": 1, "outputs": ["signal", "spectrum"]}
        sim = client.post("/v1/simulations", json=body)
        assert sim.status_code == 201, sim.text
        sim = sim.json()
        assert len(sim["spectrum"]["amplitude"]) > 0
        npy = client.get(sim["signal_url"], params={"format": "npy"})
        assert npy.status_code == 200
        samples = np.load(io.BytesIO(npy.content), allow_pickle=False)
        assert samples.shape == (2048,)
        assert client.get(sim["signal_url"], params={"format": "csv"}).text.startswith("time_s,")
        assert store.size(f"simulations/{sim['id']}.json") is not None
    on_disk = sorted(p.relative_to(data).as_posix() for p in data.rglob("*") if p.is_file())
    assert all(p.startswith("planetscope.db") for p in on_disk), on_disk
