"""Issue #26, item 6: a full disk gave 500s, and /readyz stayed ready.

On a 40 MiB data disk uploads and baseline PUT/DELETE answered 500 (ENOSPC, "database or disk is full") and
``/readyz`` said ready with 412 kB free. Now (app/core/diskspace.py) every storing request is 507 with
``Retry-After`` below ``PLANETSCOPE_MIN_FREE_MB``, ``/readyz`` is 503 naming ``disk``, and both recover by
themselves once there is space; a write that meets a full disk anyway is 507. The floor is simulated by
setting it above the disk's free space, as the test cannot fill the machine's disk. Each test failed on the
code before: the posts were 201/422/500 and /readyz 200.
"""

from __future__ import annotations

import errno
import shutil
import sqlite3

import pytest
from sqlalchemy.exc import OperationalError

from tests.support.service import post_record, wait_ready


def _floor_above_free(path) -> float:
    """A floor [MiB] twice the free space of ``path``'s file system: below it whatever happens meanwhile."""
    return 2 * shutil.disk_usage(path).free / 2**20 + 1024


def test_below_the_floor_writes_are_507_readyz_503_and_both_recover(make_service, tmp_path, record_bytes):
    data_dir = tmp_path / "data"
    with make_service(data_dir=data_dir, workers=1) as client:
        assert wait_ready(client)["status"] == "ready"
        client.settings.min_free_mb = _floor_above_free(data_dir)  # the disk is "full" from now on
        storing = [
            lambda: post_record(client, record_bytes["npy_loose"]),
            lambda: client.put("/v1/assets/WTG-01/baseline", json={"since": "2026-01-01T00:00:00Z"}),
            lambda: client.post("/v1/simulations", json={"gearbox": "paper-2mw", "speed_rpm": 12, "duration_s": 2}),
            lambda: client.post("/v1/templates", json={"gearbox": "paper-2mw", "speed_rpm": 12, "fs_hz": 5120}),
        ]
        for request in storing:
            answer = request()
            assert answer.status_code == 507, (answer.request.url, answer.status_code, answer.text[:200])
            problem = answer.json()
            assert (
                problem["type"] == "/problems/insufficient-storage" and "PLANETSCOPE_MIN_FREE_MB" in problem["detail"]
            )
            assert int(answer.headers["Retry-After"]) > 0
        ready = client.get("/readyz")
        assert ready.status_code == 503 and ready.json()["checks"]["disk"].startswith("low:")
        # reads and computations go on
        assert client.get("/v1/diagnoses").status_code == 200
        assert client.post("/v1/kinematics", json={"gearbox": "paper-2mw", "speed_rpm": 12}).status_code != 507
        assert client.get("/v1/diagnoses").json()["items"] == []
        assert not list((data_dir / "records").glob("??/*"))
        # space freed: ready again and storing again, without a restart
        client.settings.min_free_mb = 0
        assert client.get("/readyz").json()["checks"]["disk"] == "ok"
        assert post_record(client, record_bytes["npy_loose"]).status_code == 201


@pytest.mark.parametrize(
    "error",
    [
        OSError(errno.ENOSPC, "No space left on device"),
        OperationalError("INSERT INTO records ...", {}, sqlite3.OperationalError("database or disk is full")),
    ],
    ids=["enospc", "sqlite-full"],
)
def test_a_write_that_meets_a_full_disk_is_507_not_500(make_service, record_bytes, monkeypatch, error):
    """Above the floor, the disk may still fill under a write (another process, a large upload): the record
    store's ENOSPC, or SQLite's "database or disk is full" on commit, is 507 with Retry-After."""
    from app.persistence import repository

    with make_service(workers=1, min_free_mb=0) as client:
        if isinstance(error, OSError):
            monkeypatch.setattr(client.app.state.records, "put", lambda data: (_ for _ in ()).throw(error))
        else:

            def full(*args, **kwargs):
                raise error

            monkeypatch.setattr(repository, "accept_diagnosis", full)
        answer = post_record(client, record_bytes["npy_loose"])
        assert answer.status_code == 507, answer.text[:300]
        assert answer.json()["type"] == "/problems/insufficient-storage"
        assert answer.headers["Retry-After"]
