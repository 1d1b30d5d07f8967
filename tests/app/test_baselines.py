"""An asset's baseline through the service (docs/api.md, "Baselines"): set, read, clear, refusals naming the
records, who may set it, what a diagnosis after it says, the fleet and the trend, the command line, and the
baseline kept across a restart on SQLite and PostgreSQL.

The turbine is not ideal: one planet carries 25 % more than its share (K_γ = 1.25, pin and tooth errors), and
the gearbox posted is the nominal design, as an operator knows it. Its records differ in power and noise.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.support import PROJECT_ROOT
from tests.support.service import npy_bytes, poll_job, post_record, start_service

SPREAD_125 = {
    "pin_tangential_error_m": [0.000242, -0.000726, 0.000484],
    "mesh_error_offset_m": [0.000242, -0.000726, 0.000484],
}


def _noisy(x: np.ndarray, seed: int, snr_db: float = 20.0) -> bytes:
    rms = np.sqrt(np.mean(x**2))
    return npy_bytes(x + np.random.default_rng(seed).normal(size=x.size) * rms / 10 ** (snr_db / 20))


@pytest.fixture(scope="module")
def turbine_records():
    """(bytes, power_kw) of five baseline records, a later healthy one and one with planet 2 20 % loose; all at
    rated power, so that the session's one bank serves them (records between grid points wait for the
    neighbouring bank, a minute's build; tests/diagnosis/test_baseline.py varies the power)."""
    from model import Gearbox, ManufacturingErrors, simulate

    box = Gearbox(errors=ManufacturingErrors(**SPREAD_125))
    healthy = simulate(box, power_kw=2000.0, duration_s=30.0).sensor_acceleration
    loose = simulate(box, power_kw=2000.0, faults={2: 20.0}, duration_s=30.0).sensor_acceleration
    return {
        "base": [(_noisy(healthy, 10 + i), 2000.0) for i in range(5)],
        "later": (_noisy(healthy, 30), 2000.0),
        "loose20": (_noisy(loose, 31), 2000.0),
    }


def _diagnose(client, data: bytes, power_kw: float, day: int, asset: str = "WTG-07", headers=None) -> dict:
    answer = post_record(
        client, data, asset_id=asset, power_kw=power_kw, headers=headers, measured_at=f"2026-11-{day:02d}T10:00:00Z"
    )
    assert answer.status_code in (200, 201, 202), answer.text
    doc = answer.json()
    if answer.status_code == 202:
        job = poll_job(client, doc["job_id"], headers=headers)
        assert job["status"] == "done", job
        doc = client.get(f"/v1/diagnoses/{doc['diagnosis_id']}", headers=headers or {}).json()
    assert doc["status"] == "done", doc
    return doc


def _problem(answer, status: int) -> dict:
    assert answer.status_code == status, answer.text
    assert answer.headers["content-type"].startswith("application/problem+json")
    return answer.json()


@pytest.fixture(scope="module")
def keyed(tmp_path_factory, warm_data_dir, turbine_records):
    """One keyed service with WTG-07's five baseline diagnoses done (posted by its SCADA key; ids in
    ``client.base_ids``) and the keys: ``admin``, ``ingest`` (ingest+read on WTG-07), ``other`` (ingest+read on
    WTG-08 only), ``reader`` (read on WTG-07)."""
    from tests.app.test_service_auth import KeyRing

    root = tmp_path_factory.mktemp("baselines")
    ring = KeyRing(root / "keys.json")
    keys = {
        "admin": ring.create("admin", ["admin"]),
        "ingest": ring.create("scada-07", ["ingest", "read"], ["WTG-07", "WTG-07b"]),
        "other": ring.create("scada-08", ["ingest", "read"], ["WTG-08"]),
        "reader": ring.create("viewer", ["read"], ["WTG-07"]),
    }
    with start_service(root / "data", warm_from=warm_data_dir, api_keys_file=ring.path) as client:
        client.keys = keys
        client.base_ids = [
            _diagnose(client, data, power, day=1 + i, headers=keys["ingest"])["id"]
            for i, (data, power) in enumerate(turbine_records["base"])
        ]
        yield client


def test_baseline_refusals_name_the_field_and_the_records(keyed):
    client, admin = keyed, keyed.keys["admin"]
    ids = client.base_ids
    # too few: the class needs five
    doc = _problem(client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": ids[:4]}, headers=admin), 422)
    assert "diagnosis_ids" in doc["detail"] and "at least 5" in doc["detail"]
    assert {tuple(e["loc"][:2]) for e in doc["errors"]} == {("body", "diagnosis_ids")}
    assert {e["loc"][2] for e in doc["errors"] if len(e["loc"]) > 2} == set(ids[:4])
    # an id that does not exist is named
    doc = _problem(
        client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": ids + ["dg_nope"]}, headers=admin), 422
    )
    assert "dg_nope" in doc["detail"]
    # both a list and a period, or neither
    for body in ({"diagnosis_ids": ids, "since": "2026-11-01T00:00:00Z"}, {}):
        doc = _problem(client.put("/v1/assets/WTG-07/baseline", json=body, headers=admin), 422)
        assert "diagnosis_ids" in doc["detail"]
    # a period with nothing in it, and a period without a zone
    doc = _problem(client.put("/v1/assets/WTG-07/baseline", json={"since": "2027-01-01T00:00:00Z"}, headers=admin), 422)
    assert "no diagnoses" in doc["detail"]
    _problem(client.put("/v1/assets/WTG-07/baseline", json={"since": "2026-11-01T00:00:00"}, headers=admin), 422)
    # another asset's diagnoses cannot be this one's baseline
    doc = _problem(client.put("/v1/assets/WTG-99/baseline", json={"diagnosis_ids": ids}, headers=admin), 422)
    assert "not diagnoses of asset WTG-99" in doc["detail"]
    # no baseline yet: 404 to read or clear; nothing was stored by the refusals
    _problem(client.get("/v1/assets/WTG-07/baseline", headers=admin), 404)
    _problem(client.delete("/v1/assets/WTG-07/baseline", headers=admin), 404)


def test_a_baseline_judges_later_diagnoses_by_their_change(keyed, turbine_records):
    client, scada = keyed, keyed.keys["ingest"]
    ids = client.base_ids
    # without a baseline, 20 % looseness on this turbine hides behind its asymmetry (a single record's verdict)
    before = _diagnose(client, *turbine_records["loose20"], day=20, asset="WTG-07b", headers=scada)
    assert before["severity"]["baseline"] is None
    # the SCADA key (ingest on WTG-07) sets it by period: all five; read it back
    answer = client.put(
        "/v1/assets/WTG-07/baseline",
        json={"since": "2026-11-01T00:00:00Z", "until": "2026-11-10T00:00:00Z"},
        headers=scada,
    )
    assert answer.status_code == 201, answer.text
    base = answer.json()
    assert sorted(r["diagnosis_id"] for r in base["records"]) == sorted(ids)
    assert [c["records"] for c in base["classes"]] == [5]
    assert client.get("/v1/assets/WTG-07/baseline", headers=scada).json()["id"] == base["id"]
    fleet = {a["asset_id"]: a for a in client.get("/v1/assets", headers=scada).json()["items"]}
    assert fleet["WTG-07"]["baseline_id"] == base["id"] and fleet["WTG-07b"]["baseline_id"] is None

    later = _diagnose(client, *turbine_records["later"], day=15, headers=scada)
    comparison = later["severity"]["baseline"]
    assert comparison["baseline_id"] == base["id"] and comparison["covered"]
    assert not comparison["significant"] and later["severity"]["state"] == "normal"

    loose = _diagnose(client, *turbine_records["loose20"], day=20, headers=scada)
    comparison = loose["severity"]["baseline"]
    assert comparison["significant"]
    assert comparison["change"]["degree_percent"] == pytest.approx(20.0, abs=8.0)
    assert loose["severity"]["state"] != "normal", comparison
    assert any("baseline" in sentence for sentence in loose["evidence"])

    trend = client.get("/v1/assets/WTG-07/trend", headers=scada).json()
    assert trend["baseline"]["id"] == base["id"]
    changes = {p["diagnosis_id"]: p.get("baseline_change_percent") for p in trend["points"]}
    assert changes[loose["id"]] == pytest.approx(comparison["change"]["degree_percent"])
    png = client.get("/v1/assets/WTG-07/trend", headers={"Accept": "image/png", **scada})
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"

    # clear it: none to read
    assert client.delete("/v1/assets/WTG-07/baseline", headers=scada).status_code == 204
    _problem(client.get("/v1/assets/WTG-07/baseline", headers=scada), 404)


def test_who_may_set_a_baseline(keyed):
    """Setting and clearing: admin, or ingest granted the asset. Reading: any key granted the asset."""
    client, keys = keyed, keyed.keys
    body = {"diagnosis_ids": client.base_ids}
    _problem(client.put("/v1/assets/WTG-07/baseline", json=body), 401)
    _problem(client.put("/v1/assets/WTG-07/baseline", json=body, headers=keys["reader"]), 403)
    _problem(client.put("/v1/assets/WTG-07/baseline", json=body, headers=keys["other"]), 403)
    assert client.put("/v1/assets/WTG-07/baseline", json=body, headers=keys["ingest"]).status_code == 201
    _problem(client.get("/v1/assets/WTG-07/baseline", headers=keys["other"]), 403)
    assert client.get("/v1/assets/WTG-07/baseline", headers=keys["reader"]).status_code == 200
    _problem(client.delete("/v1/assets/WTG-07/baseline", headers=keys["reader"]), 403)
    _problem(client.delete("/v1/assets/WTG-07/baseline", headers=keys["other"]), 403)
    assert client.delete("/v1/assets/WTG-07/baseline", headers=keys["admin"]).status_code == 204


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_baseline_survives_a_restart_and_the_command_line_reads_it(
    backend, request, tmp_path, warm_data_dir, turbine_records
):
    """Set over HTTP, restart, still there; `planetscope baseline show|clear|set` on the same database."""
    overrides = {} if backend == "sqlite" else {"database_url": request.getfixturevalue("fresh_postgres_url")}
    data_dir = tmp_path / "data"
    with start_service(data_dir, warm_from=warm_data_dir, **overrides) as client:
        ids = [
            _diagnose(client, data, power, day=1 + i)["id"] for i, (data, power) in enumerate(turbine_records["base"])
        ]
        base = client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": ids}).json()
    with start_service(data_dir, **overrides) as client:
        assert client.get("/v1/assets/WTG-07/baseline").json()["id"] == base["id"]

    env = {**os.environ, "PLANETSCOPE_DATA_DIR": str(data_dir)}
    if "database_url" in overrides:
        env["PLANETSCOPE_DATABASE_URL"] = overrides["database_url"]

    def cli(*args):
        return subprocess.run(
            [sys.executable, "-m", "app.cli", "baseline", *args],
            env=env,
            cwd=PROJECT_ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )

    shown = cli("show", "WTG-07")
    assert shown.returncode == 0, shown.stderr
    assert json.loads(shown.stdout)["id"] == base["id"]
    assert cli("clear", "WTG-07").returncode == 0
    missing = cli("show", "WTG-07")
    assert missing.returncode == 2 and "no baseline" in missing.stderr
    few = cli("set", "WTG-07", "--diagnosis-ids", *ids[:3])
    assert few.returncode == 2 and "diagnosis_ids" in few.stderr and "at least 5" in few.stderr
    again = cli("set", "WTG-07", "--diagnosis-ids", *ids)
    assert again.returncode == 0, again.stderr
    assert sorted(r["diagnosis_id"] for r in json.loads(again.stdout)["records"]) == sorted(ids)


def test_a_record_outside_the_baselines_classes_is_served():
    """A record of an operating class the baseline has no records of: the model's comparison says so with a null
    change; the response model serves it (a required change made that diagnosis a 500)."""
    from app.web.schemas import SeverityOut

    uncovered = {
        "baseline_id": "bl_x",
        "operating_class": "s+0p2",
        "covered": False,
        "change": None,
        "significant": False,
        "reason": "the baseline has no records of operating class s+0p2; it covers s+0p4",
    }
    served = SeverityOut.model_validate({"state": "normal", "baseline": uncovered}).model_dump()
    assert served["baseline"]["covered"] is False and served["baseline"]["change"] is None
    assert "s+0p4" in served["baseline"]["reason"]
