"""Route tests of the service (docs/api.md) on one warm service: fields, status codes, errors as problem documents.

The data directory holds the paper-2mw bank at 12 rpm, so a 30 s record at
12 rpm is diagnosed in about a second, synchronously (201).
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from matplotlib import image as mpimg

from model.diagnosis.templates import DEFAULT_DEGREES
from tests.support.service import FS_HZ, post_record, start_service, wait_ready


@pytest.fixture(scope="module")
def client(tmp_path_factory, warm_data_dir):
    with start_service(
        tmp_path_factory.mktemp("svc") / "data", warm_from=warm_data_dir, max_upload_mb=8, sync_budget_s=60
    ) as c:
        assert wait_ready(c)["status"] == "ready"
        yield c


@pytest.fixture(scope="module")
def posted(client, record_bytes):
    """Three diagnoses of WTG-01 (40 % loose at 10:00 and 12:00, healthy at 11:00) and one of WTG-02."""
    out = {}
    for name, data, asset, at in (
        ("loose", record_bytes["npy_loose"], "WTG-01", "2026-12-01T10:00:00Z"),
        ("healthy", record_bytes["npy_0"], "WTG-01", "2026-12-01T11:00:00Z"),
        ("loose_f32", record_bytes["f32le_loose"], "WTG-01", "2026-12-01T12:00:00Z"),
        ("other", record_bytes["npy_0"], "WTG-02", "2026-12-01T09:00:00Z"),
    ):
        answer = post_record(
            client, data, filename="r.f32le" if name == "loose_f32" else "r.npy", asset_id=asset, measured_at=at
        )
        assert answer.status_code == 201, answer.text
        out[name] = answer.json()
    return out


def assert_problem(answer, status, field=None):
    assert answer.status_code == status, answer.text
    assert answer.headers["content-type"].startswith("application/problem+json")
    doc = answer.json()
    assert {"type", "title", "status", "detail"} <= set(doc) and doc["status"] == status
    assert doc["type"].startswith("/problems/")
    assert "Traceback" not in answer.text
    if field is not None:
        locs = [".".join(str(p) for p in e["loc"]) for e in doc.get("errors") or []]
        assert any(field in loc for loc in locs), (field, locs)
    return doc


# ------------------------------------------------------------------ operations
def test_health_ready_and_metrics(client, posted):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200
    assert set(ready.json()["checks"]) >= {"database", "template_cache", "workers"}
    metrics = client.get("/metrics")
    assert metrics.headers["content-type"].startswith("text/plain")
    text = metrics.text
    assert 'planetscope_http_requests_total{method="POST",route="/v1/diagnoses",status="201"}' in text
    assert "planetscope_http_request_duration_seconds_bucket" in text
    assert 'planetscope_diagnoses{state="alarm"}' in text
    assert 'planetscope_template_cache_total{result="hit"}' in text
    assert "planetscope_jobs{" in text and "planetscope_simulation_seconds_total" in text
    # the posted loose record: its asset's gauges, and its time from acceptance to outcome
    assert 'planetscope_asset_state{asset_id="WTG-01"} 2.0' in text
    assert 'planetscope_asset_looseness_probability{asset_id="WTG-01"}' in text
    for phase in ("total", "queue", "compute"):
        assert f'planetscope_diagnosis_duration_seconds_count{{outcome="done",phase="{phase}"}}' in text, phase


def test_request_id_is_echoed_or_made(client):
    assert client.get("/healthz", headers={"X-Request-ID": "abc-123"}).headers["x-request-id"] == "abc-123"
    made = client.get("/healthz", headers={"X-Request-ID": "bad id with spaces"}).headers["x-request-id"]
    assert made != "bad id with spaces" and len(made) == 32


# ------------------------------------------------------------------ diagnoses
def test_diagnosis_has_every_api_field(posted):
    doc = posted["loose"]
    assert doc["id"].startswith("dg_") and doc["status"] == "done" and doc["asset_id"] == "WTG-01"
    assert doc["measured_at"] == "2026-12-01T10:00:00Z" and doc["received_at"].endswith("Z")
    assert doc["record"]["samples"] == 153600 and doc["record"]["fs_hz"] == FS_HZ
    assert doc["record"]["duration_s"] == pytest.approx(30.0) and len(doc["record"]["sha256"]) == 64
    assert doc["record"]["format"] == "npy"
    op = doc["operating_point"]
    # the told 12 rpm refined from the record's lines (the simulated record is at exactly 12 rpm)
    assert op["speed_source"] == "refined" and op["speed_told_rpm"] == 12.0 and not op["speed_contradicted"]
    assert op["speed_rpm"] == pytest.approx(12.0, rel=1e-6) and op["speed_uncertainty_rpm"] < 1e-4
    # the told power a measurement too: the default, 5 % of rated (docs/model.md Eq. 118)
    assert op["power_kw"] == 2000.0 and op["power_uncertainty_kw"] == pytest.approx(100.0)
    assert doc["quality"]["level"] == "good" and doc["severity"]["quality"] == doc["quality"]
    assert doc["severity"]["looseness"]["probability"] == next(
        c["probability"] for c in doc["severity"]["causes"] if c["cause"] == "looseness"
    )
    assert op["carrier_hz"] == pytest.approx(0.2) and op["mesh_hz"] == pytest.approx(17.2)
    assert op["planet_pass_hz"] == pytest.approx(0.6) and op["power_kw"] == 2000.0
    f = doc["features"]
    for key in ("rms", "peak", "crest_factor", "kurtosis", "envelope_band_hz", "fault_to_path_ratio"):
        assert f[key] is not None, key
    assert [h["order"] for h in f["carrier_harmonics"]] == list(range(1, 11))
    assert f["planet_pass_harmonics"][0]["hz"] == pytest.approx(0.6, rel=1e-3)
    assert f["mesh_sidebands"]
    # docs/model.md V6 at 60 %: the fault-to-path ratio of the 60 % record (docs/validation.md: 0.865)
    assert f["fault_to_path_ratio"] == pytest.approx(0.865, rel=0.05)
    s = doc["severity"]
    assert 45 <= s["degree_percent"] <= 75 and s["state"] == "alarm"
    causes = {c["cause"]: c for c in s["causes"]}
    assert s["causes"][0]["cause"] == "looseness" and causes["looseness"]["probability"] > 0.7
    assert causes["looseness"]["parameter"]["loose_planets"] == "1"
    lo, hi = s["interval_percent"]
    assert lo <= s["degree_percent"] <= hi
    assert s["eccentric_distance_mm"] == pytest.approx(s["degree_percent"] / 10, rel=1e-6)
    assert 0 < s["confidence"] <= 1 and s["method"] and len(s["template_set_id"]) == 64
    assert doc["evidence"] and all(isinstance(e, str) for e in doc["evidence"])
    assert doc["iso_10816_21"]["zone"] in ("A/B", "C", "D")


def test_healthy_record_is_normal(posted):
    assert posted["healthy"]["severity"]["state"] == "normal"
    assert posted["healthy"]["severity"]["degree_percent"] < 20


def test_f32le_record_gives_the_same_severity(posted):
    a, b = posted["loose"]["severity"], posted["loose_f32"]["severity"]
    assert posted["loose_f32"]["record"]["format"] == "f32le"
    # float32 rounding of the samples (1e-7 relative) must not move the estimate
    assert b["degree_percent"] == pytest.approx(a["degree_percent"], abs=0.5)


@pytest.mark.parametrize("key, filename", [("csv_loose", "r.csv"), ("wav_loose", "r.wav")])
def test_csv_and_wav_records(client, record_bytes, key, filename):
    answer = post_record(
        client,
        record_bytes[key],
        filename=filename,
        measured_at="2026-11-30T08:00:00Z",
        asset_id=f"WTG-{key}".replace("_", "-"),
        fs_hz=None if key == "wav_loose" else FS_HZ,
    )
    assert answer.status_code == 201, answer.text
    assert answer.json()["record"]["format"] == key.split("_")[0]
    assert answer.json()["severity"]["state"] == "alarm"


def test_a_told_power_uncertainty_is_the_one_weighed(client, record_bytes, posted):
    """A post's own power uncertainty replaces the default and is reported; 0 takes the power as exact."""
    for sigma in (40.0, 0.0):
        answer = post_record(
            client, record_bytes["npy_loose"], asset_id=f"WTG-PU-{sigma:.0f}", power_uncertainty_kw=sigma
        )
        assert answer.status_code == 201, answer.text
        assert answer.json()["operating_point"]["power_uncertainty_kw"] == sigma


def test_speed_estimated_when_absent(client, record_bytes):
    answer = post_record(client, record_bytes["npy_loose"], asset_id="WTG-EST", speed_rpm=None)
    assert answer.status_code == 201, answer.text
    op = answer.json()["operating_point"]
    assert op["speed_source"] == "estimated"
    assert op["speed_rpm"] == pytest.approx(12.0, rel=5e-3)
    assert op["speed_uncertainty_rpm"] > 0


def test_repeat_returns_the_first_diagnosis(client, record_bytes, posted):
    again = post_record(client, record_bytes["npy_loose"])
    assert again.status_code == 200 and again.json()["id"] == posted["loose"]["id"]
    assert again.headers["location"] == f"/v1/diagnoses/{posted['loose']['id']}"


def test_idempotency_key(client, record_bytes):
    headers = {"Idempotency-Key": "scada-batch-7"}
    first = post_record(client, record_bytes["npy_loose"], headers=headers, asset_id="WTG-IDEM")
    assert first.status_code == 201
    same = post_record(client, record_bytes["npy_loose"], headers=headers, asset_id="WTG-IDEM")
    assert same.status_code == 200 and same.json()["id"] == first.json()["id"]
    before = client.get("/v1/diagnoses", params={"asset_id": "WTG-IDEM"}).json()["items"]
    other = post_record(client, record_bytes["npy_0"], headers=headers, asset_id="WTG-IDEM")
    assert_problem(other, 409)
    assert client.get("/v1/diagnoses", params={"asset_id": "WTG-IDEM"}).json()["items"] == before


def test_get_and_404(client, posted):
    doc = client.get(f"/v1/diagnoses/{posted['loose']['id']}").json()
    assert doc == posted["loose"]
    assert_problem(client.get("/v1/diagnoses/dg_nope"), 404)
    assert_problem(client.get("/v1/nothing-here"), 404)
    assert_problem(client.delete("/v1/diagnoses"), 405)


def test_list_newest_first_with_cursor(client, posted):
    page = client.get("/v1/diagnoses", params={"asset_id": "WTG-01", "limit": 2}).json()
    assert [d["measured_at"] for d in page["items"]] == ["2026-12-01T12:00:00Z", "2026-12-01T11:00:00Z"]
    assert page["next_cursor"]
    rest = client.get("/v1/diagnoses", params={"asset_id": "WTG-01", "limit": 2, "cursor": page["next_cursor"]}).json()
    assert [d["id"] for d in rest["items"]] == [posted["loose"]["id"]] and rest["next_cursor"] is None
    normal = client.get("/v1/diagnoses", params={"asset_id": "WTG-01", "state": "normal"}).json()["items"]
    assert [d["id"] for d in normal] == [posted["healthy"]["id"]]
    window = client.get(
        "/v1/diagnoses", params={"asset_id": "WTG-01", "since": "2026-12-01T10:30:00Z", "until": "2026-12-01T11:30:00Z"}
    ).json()["items"]
    assert [d["id"] for d in window] == [posted["healthy"]["id"]]
    assert_problem(client.get("/v1/diagnoses", params={"cursor": "not-a-cursor"}), 422, "cursor")
    assert_problem(client.get("/v1/diagnoses", params={"limit": 0}), 422, "limit")
    assert_problem(client.get("/v1/diagnoses", params={"limit": 100000}), 422, "limit")
    assert_problem(client.get("/v1/diagnoses", params={"state": "broken"}), 422, "state")


def test_assets_and_trend(client, posted):
    assets = {a["asset_id"]: a for a in client.get("/v1/assets").json()["items"]}
    assert assets["WTG-01"]["latest_measured_at"] == "2026-12-01T12:00:00Z"
    assert assets["WTG-01"]["state"] == "alarm" and assets["WTG-01"]["diagnoses"] >= 3
    assert assets["WTG-02"]["state"] == "normal"
    page = client.get("/v1/assets", params={"limit": 1}).json()
    assert len(page["items"]) == 1 and page["next_cursor"]
    trend = client.get("/v1/assets/WTG-01/trend").json()
    times = [p["measured_at"] for p in trend["points"]]
    assert times == sorted(times) and len(times) >= 3
    point = trend["points"][0]
    assert point["degree_percent"] == posted["loose"]["severity"]["degree_percent"]
    assert point["interval_percent"] == posted["loose"]["severity"]["interval_percent"]
    assert_problem(client.get("/v1/assets/WTG-NONE/trend"), 404)
    png = client.get("/v1/assets/WTG-01/trend", headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert mpimg.imread(io.BytesIO(png.content), format="png").shape[:2] == (500, 1200)


def test_envelope_json_has_the_carrier_lines(client, posted):
    doc = client.get(f"/v1/diagnoses/{posted['loose']['id']}/envelope", params={"fmax_hz": 5}).json()
    freqs, amp = np.array(doc["frequency_hz"]), np.array(doc["amplitude"])
    assert freqs.size == amp.size and freqs.max() <= 5.0
    kinds = {line["kind"] for line in doc["lines"]}
    assert kinds == {"carrier_harmonic", "planet_pass"}
    # the envelope peaks where the analysis read its 2 f_c line
    two = next(line for line in doc["lines"] if line["kind"] == "carrier_harmonic" and line["order"] == 2)
    near = np.abs(freqs - two["hz"]) < 0.05
    assert amp[near].max() == pytest.approx(two["amplitude"], rel=0.2)


def test_spectrum_json_and_png(client, posted):
    doc = client.get(f"/v1/diagnoses/{posted['loose']['id']}/spectrum", params={"fmax_hz": 40}).json()
    assert max(doc["frequency_hz"]) <= 40
    assert {"mesh", "mesh_sideband"} <= {line["kind"] for line in doc["lines"]}
    full = client.get(f"/v1/diagnoses/{posted['loose']['id']}/spectrum").json()
    assert len(full["frequency_hz"]) <= 20000
    png = client.get(f"/v1/diagnoses/{posted['loose']['id']}/spectrum", headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.content.startswith(b"\x89PNG\r\n\x1a\n")
    assert_problem(client.get(f"/v1/diagnoses/{posted['loose']['id']}/spectrum", headers={"Accept": "text/html"}), 406)


# ------------------------------------------------------------------ bad input
def test_bad_metadata_and_records(client, record_bytes):
    good = record_bytes["npy_loose"]
    meta = {"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": FS_HZ}
    cases = [
        (dict(files={"record": ("r.npy", good)}, data={"metadata": "{not json"}), 422, "metadata"),
        (dict(files={"record": ("r.npy", good)}, data={"metadata": "[1, 2]"}), 422, "metadata"),
        (dict(files={"record": ("r.npy", good)}), 422, "metadata"),
        (dict(data={"metadata": json.dumps(meta)}, files={"x": ("x", b"1")}), 422, "record"),
        (dict(files={"record": ("r.npy", good)}, data={"metadata": json.dumps({**meta, "fs_hz": -5})}), 422, "fs_hz"),
        (
            dict(files={"record": ("r.npy", good)}, data={"metadata": json.dumps({**meta, "speed_rpm": 1e9})}),
            422,
            "speed_rpm",
        ),
        (
            dict(files={"record": ("r.npy", good)}, data={"metadata": json.dumps({**meta, "power_kw": -1})}),
            422,
            "power_kw",
        ),
        (
            dict(files={"record": ("r.npy", good)}, data={"metadata": json.dumps({**meta, "asset_id": "../etc"})}),
            422,
            "asset_id",
        ),
        (
            dict(
                files={"record": ("r.npy", good)},
                data={"metadata": json.dumps({**meta, "measured_at": "2026-12-01T10:00:00"})},
            ),
            422,
            "measured_at",
        ),
        (
            dict(
                files={"record": ("r.npy", good)},
                data={"metadata": json.dumps({**meta, "measured_at": "2999-01-01T00:00:00Z"})},
            ),
            422,
            "measured_at",
        ),
        (
            dict(
                files={"record": ("r.npy", good)},
                data={"metadata": json.dumps({**meta, "gearbox": {"preset": "no-such"}})},
            ),
            422,
            "gearbox.preset",
        ),
        (
            dict(
                files={"record": ("r.npy", good)},
                data={"metadata": json.dumps({**meta, "gearbox": {"preset": "paper-2mw", "gears": {"sun_teeth": 20}}})},
            ),
            422,
            "gearbox",
        ),
        (
            dict(files={"record": ("r.npy", good)}, data={"metadata": json.dumps({**meta, "colour": "red"})}),
            422,
            "colour",
        ),
        (dict(files={"record": ("r.npy", b"")}, data={"metadata": json.dumps(meta)}), 422, "record"),
        (dict(files={"record": ("r.npy", b"\x93NUMPY garbage")}, data={"metadata": json.dumps(meta)}), 422, "record"),
        (
            dict(
                files={"record": ("r.f32le", np.full(1000, np.nan, "<f4").tobytes())},
                data={"metadata": json.dumps(meta)},
            ),
            422,
            "record",
        ),
        (
            dict(files={"record": ("r.f32le", np.zeros(1, "<f4").tobytes())}, data={"metadata": json.dumps(meta)}),
            422,
            "record",
        ),
        # 5 s at 12 rpm is one carrier turn: the fault lines need five
        (
            dict(
                files={"record": ("r.f32le", np.random.default_rng(1).normal(size=25600).astype("<f4").tobytes())},
                data={"metadata": json.dumps({**meta, "speed_rpm": 12})},
            ),
            422,
            "record",
        ),
        # two columns and no channel named: the answer names the metadata field to set
        (dict(files={"record": ("r.csv", b"a,b\n1,2\n")}, data={"metadata": json.dumps(meta)}), 422, "channel"),
    ]
    before = client.get("/v1/diagnoses", params={"limit": 500}).json()["items"]
    for kwargs, status, field in cases:
        assert_problem(client.post("/v1/diagnoses", **kwargs), status, field)
    assert client.get("/v1/diagnoses", params={"limit": 500}).json()["items"] == before


def test_the_analysis_refusal_is_a_4xx_and_stores_nothing(client):
    """A record the readers accept but the analysis refuses (white noise: no line structure to find the speed)."""
    noise = np.random.default_rng(7).normal(size=int(30 * FS_HZ)).astype("<f4").tobytes()
    before = client.get("/v1/diagnoses", params={"limit": 500}).json()["items"]
    answer = post_record(client, noise, filename="r.f32le", speed_rpm=None, asset_id="WTG-NOISE")
    # this seed's noise has no line structure the speed estimator accepts (seen: "give speed_rpm")
    assert "speed_rpm" in assert_problem(answer, 422, "record")["detail"]
    assert client.get("/v1/diagnoses", params={"limit": 500}).json()["items"] == before


def test_wrong_content_type_size_and_encoding(client, record_bytes):
    assert_problem(client.post("/v1/diagnoses", json={"samples": [1, 2]}), 415)
    assert_problem(
        client.post(
            "/v1/kinematics", content=b"speed_rpm=12", headers={"content-type": "application/x-www-form-urlencoded"}
        ),
        415,
    )
    assert_problem(
        client.post(
            "/v1/diagnoses",
            content=b"x",
            headers={"content-type": "multipart/form-data; boundary=b", "content-encoding": "gzip"},
        ),
        415,
    )
    big = np.zeros(9 * 2**20 // 4, "<f4").tobytes()  # 9 MiB against this service's 8 MiB
    assert_problem(post_record(client, big, filename="r.f32le"), 413)
    assert_problem(client.post("/v1/kinematics", json={"speed_rpm": 12, "pad": "x" * (2 * 2**20)}), 413)


def test_deeply_nested_json_is_a_4xx(client):
    deep = "[" * 100000 + "]" * 100000
    answer = client.post("/v1/kinematics", content=deep.encode(), headers={"content-type": "application/json"})
    assert 400 <= answer.status_code < 500 and "Traceback" not in answer.text
    meta = '{"asset_id": "A", "measured_at": "2026-12-01T10:00:00Z", "x": ' + "[" * 100000 + "]" * 100000 + "}"
    answer = client.post("/v1/diagnoses", files={"record": ("r.npy", b"1")}, data={"metadata": meta})
    assert 400 <= answer.status_code < 500


# ------------------------------------------------------------------ reference data
def test_presets_and_kinematics(client):
    presets = client.get("/v1/gearboxes/presets").json()["items"]
    assert [p["name"] for p in presets] == ["paper-2mw"]
    assert presets[0]["parameters"]["gears"]["ring_teeth"] == 86
    table = client.post("/v1/kinematics", json={"speed_rpm": 12}).json()
    f = table["frequencies_hz"]
    assert f["carrier"] == pytest.approx(0.2) and f["mesh"] == pytest.approx(17.2)
    assert f["planet_pass"] == pytest.approx(0.6) and f["planet_spin"] == pytest.approx(17.2 / 33)
    assert f["sun"] == pytest.approx(0.2 * (1 + 86 / 19))
    for key in ("cage", "roller_pass_outer", "roller_pass_inner", "roller_spin"):
        assert f[key] > 0 and table["frames"][key]
    lo, hi = table["ring_sensor_sidebands_hz"]["outer_race_seen_hz"]
    assert hi - lo == pytest.approx(0.4)
    assert_problem(client.post("/v1/kinematics", json={"speed_rpm": -1}), 422, "speed_rpm")
    assert_problem(
        client.post("/v1/kinematics", json={"speed_rpm": 12, "gearbox": {"gears": {"planets": 0}}}), 422, "gearbox"
    )


def test_templates_index(client, posted):
    items = client.get("/v1/templates", params={"gearbox": "paper-2mw", "speed_rpm": 12}).json()["items"]
    assert len(items) == 1 and items[0]["id"] == posted["loose"]["severity"]["template_set_id"]
    assert items[0]["degrees_percent"] == list(DEFAULT_DEGREES)
    assert client.get("/v1/templates", params={"speed_rpm": 15}).json()["items"] == []
    one = client.get(f"/v1/templates/{items[0]['id']}").json()
    assert len(one["features"]) == len(DEFAULT_DEGREES) and one["features"][8]["degree_percent"] == 40.0
    assert_problem(client.get("/v1/templates/nope"), 404)
    # asking for the same set finds it: 200, no job
    found = client.post(
        "/v1/templates", json={"speed_rpm": 12, "power_kw": 2000, "fs_hz": 5120, "duration_s": items[0]["duration_s"]}
    )
    assert found.status_code == 200 and found.json()["id"] == items[0]["id"]
    assert_problem(
        client.post("/v1/templates", json={"speed_rpm": 12, "degrees_percent": [10, 20]}), 422, "degrees_percent"
    )
    assert_problem(client.post("/v1/templates", json={"speed_rpm": 12, "duration_s": 10}), 422, "duration_s")


def test_problem_types_are_served(client):
    doc = client.get("/problems/invalid-record").json()
    assert doc["type"] == "/problems/invalid-record" and doc["description"]
    assert_problem(client.get("/problems/unknown"), 404)


def test_a_body_without_length_is_cut_at_the_limit(client):
    """A streamed (chunked) upload is counted as it arrives: 413 once past the limit, whatever it claims."""

    def body():
        yield (
            b'--b\r\nContent-Disposition: form-data; name="metadata"\r\n\r\n{}\r\n--b\r\n'
            b'Content-Disposition: form-data; name="record"; filename="r.f32le"\r\n\r\n'
        )
        for _ in range(12):  # 12 MiB against the 8 MiB (+1 MiB framing) limit
            yield b"\0" * 2**20
        yield b"\r\n--b--\r\n"

    answer = client.post("/v1/diagnoses", content=body(), headers={"content-type": "multipart/form-data; boundary=b"})
    doc = assert_problem(answer, 413)
    assert doc["request_id"] == answer.headers["x-request-id"]
