"""The bad-input catalogue: each hostile or broken request gets its 4xx problem document, and nothing stored changes.

"Nothing stored" is checked by a snapshot before and after every case: the
row counts of every table and the list of files under the data directory
(stored records, simulations). A case that wrote a record file and then
refused the post would change the snapshot and fail.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile

import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.support.service import FS_HZ, start_service, wait_ready

META = {
    "asset_id": "WTG-01",
    "measured_at": "2026-12-01T10:00:00Z",
    "fs_hz": FS_HZ,
    "speed_rpm": 12.0,
    "power_kw": 2000.0,
}
UPLOAD_MB = 4


@pytest.fixture(scope="module")
def service(tmp_path_factory, warm_data_dir):
    data_dir = tmp_path_factory.mktemp("bad") / "data"
    with start_service(data_dir, warm_from=warm_data_dir, max_upload_mb=UPLOAD_MB, sync_budget_s=60) as client:
        assert wait_ready(client)["status"] == "ready"
        yield client


def snapshot(client) -> tuple:
    settings = client.settings
    engine = create_engine(settings.sqlalchemy_url)
    with engine.connect() as connection:
        counts = tuple(
            connection.execute(text(f"select count(*) from {table}")).scalar()
            for table in ("records", "diagnoses", "jobs", "simulations", "template_sets")
        )
    engine.dispose()
    files = tuple(
        sorted(
            str(p.relative_to(settings.data_dir))
            for p in settings.data_dir.rglob("*")
            if p.is_file() and not p.name.startswith("planetscope.db") and ".ready-probe" not in p.name
        )
    )
    return counts, files


# ------------------------------------------------------------------ broken files
def _npy(array: np.ndarray, **kw) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, **kw)
    return buf.getvalue()


def _npz(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, a=array)
    return buf.getvalue()


def _npy_header_only(shape: tuple) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue() + b"\0" * 16


def _wav(samples: np.ndarray) -> bytes:
    from scipy.io import wavfile

    buf = io.BytesIO()
    wavfile.write(buf, int(FS_HZ), samples.astype(np.float32))
    return buf.getvalue()


def _wav_claiming(n_bytes: int) -> bytes:
    """A float32 wav header whose data chunk claims ``n_bytes`` but carries 64."""
    fmt = struct.pack("<HHIIHH", 3, 1, int(FS_HZ), int(FS_HZ) * 4, 4, 32)
    body = b"\0" * 64
    return (
        b"RIFF"
        + struct.pack("<I", 36 + n_bytes)
        + b"WAVE"
        + b"fmt "
        + struct.pack("<I", 16)
        + fmt
        + b"data"
        + struct.pack("<I", n_bytes)
        + body
    )


def _tdms() -> bytes:
    from nptdms import ChannelObject, TdmsWriter

    buf = io.BytesIO()
    with TdmsWriter(buf) as writer:
        writer.write_segment(
            [
                ChannelObject(
                    "g", "c", np.random.default_rng(0).normal(size=200000), properties={"wf_increment": 1 / FS_HZ}
                )
            ]
        )
    return buf.getvalue()


def _zip_bomb() -> bytes:
    """A 1 GiB entry of zeros compressed to about 1 MB (compression is never undone: refused as a zip)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as archive:
        with archive.open("arr_0.npy", "w", force_zip64=True) as entry:
            chunk = b"\0" * 2**24
            for _ in range(64):
                entry.write(chunk)
    return buf.getvalue()


RNG = np.random.default_rng(3)
GOOD = RNG.normal(size=int(30 * FS_HZ))
GOOD_NPY = _npy(GOOD)
GOOD_F32 = GOOD.astype("<f4").tobytes()


def _hdf5(**attrs) -> bytes:
    """An HDF5 record as h5py writes it: dataset ``cms/ring`` of the good samples, with ``attrs``."""
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.create_dataset("cms/ring", data=GOOD).attrs.update(attrs)
    return buf.getvalue()


def _mdf(unit: str = "m/s^2", fs_hz: float = FS_HZ) -> bytes:
    """An MDF 4 record as asammdf writes it: channel ``ring`` of the good samples, its master at ``fs_hz``."""
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.append([Signal(GOOD, np.arange(GOOD.size) / fs_hz, name="ring", unit=unit)])
    buf = io.BytesIO()
    mdf.save(buf)
    return buf.getvalue()


def _mat(**variables) -> bytes:
    """A MATLAB v5 record as scipy.io writes it."""
    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, {"ring": GOOD, **variables})
    return buf.getvalue()


def upload(data: bytes, filename: str = "r.npy", **meta) -> dict:
    merged = {**META, **meta}
    return {
        "files": {"record": (filename, data)},
        "data": {"metadata": json.dumps({k: v for k, v in merged.items() if v is not None})},
    }


def raw_meta(metadata: str, data: bytes = GOOD_NPY) -> dict:
    return {"files": {"record": ("r.npy", data)}, "data": {"metadata": metadata}}


# (id, request kwargs for POST /v1/diagnoses, status, a field the problem must name or None)
UPLOADS = [
    ("csv-text", upload(b"hello\nworld\n", "r.csv"), 422, "record"),
    ("csv-ragged", upload(b"a,b\n1,2\n3\n4,5\n", "r.csv", channel="a"), 422, "record"),
    ("csv-time-not-uniform", upload(b"time_s,a\n0,1\n0.1,2\n0.5,3\n" * 1, "r.csv", channel="a", fs_hz=None), 422, None),
    ("csv-missing-channel", upload(b"a,b\n1,2\n3,4\n", "r.csv", channel="z"), 422, "channel"),
    ("npy-truncated", upload(GOOD_NPY[:100]), 422, "record"),
    ("npy-object-pickle", upload(_npy(np.array([{"a": 1}], dtype=object), allow_pickle=True)), 422, "record"),
    ("npy-3d", upload(_npy(np.zeros((4, 4, 4))), channel=None), 422, "record"),
    ("npy-header-claims-1e8-samples", upload(_npy_header_only((100_000_000,))), 422, "record"),
    ("npz-archive", upload(_npz(GOOD)), 422, "record"),
    ("zip-bomb-as-npy", upload(_zip_bomb()), 422, "record"),
    ("wav-truncated-header", upload(_wav(GOOD)[:20], "r.wav", fs_hz=None), 422, "record"),
    ("wav-claims-400MB", upload(_wav_claiming(400 * 2**20), "r.wav", fs_hz=None), 422, "record"),
    ("f32le-odd-bytes", upload(GOOD_F32[:-3], "r.f32le"), 422, "record"),
    (
        "f32le-nan",
        upload(np.where(np.arange(GOOD.size) == 500, np.nan, GOOD).astype("<f4").tobytes(), "r.f32le"),
        422,
        "record",
    ),
    (
        "f32le-inf",
        upload(np.where(np.arange(GOOD.size) == 9, np.inf, GOOD).astype("<f4").tobytes(), "r.f32le"),
        422,
        "record",
    ),
    ("f32le-one-sample", upload(GOOD_F32[:4], "r.f32le"), 422, "record"),
    ("json-samples-text", upload(b'{"samples": "abc"}', "r.json"), 422, "record"),
    ("json-samples-mixed", upload(b'{"samples": [1, "x", 3]}', "r.json"), 422, "record"),
    ("json-truncated", upload(b'{"samples": [1, 2', "r.json"), 422, "record"),
    ("uff-garbage", upload(b"    -1\n    58\n this is not a dataset\n    -1\n", "r.uff"), 422, "record"),
    ("tdms-garbage", upload(b"TDSm" + b"\xff" * 200, "r.tdms"), 422, "record"),
    ("hdf5-truncated", upload(_hdf5(fs_hz=FS_HZ)[:400], "r.h5", fs_hz=None), 422, "record"),
    ("hdf5-no-such-channel", upload(_hdf5(fs_hz=FS_HZ), "r.h5", fs_hz=None, channel="cms/tower"), 422, "channel"),
    ("hdf5-velocity", upload(_hdf5(fs_hz=FS_HZ, units="mm/s"), "r.h5", fs_hz=None), 422, "units"),
    ("hdf5-rate-disagrees", upload(_hdf5(fs_hz=2560.0), "r.h5"), 422, "fs_hz"),
    ("mdf-truncated", upload(_mdf()[:600], "r.mf4", fs_hz=None), 422, "record"),
    ("mdf-garbage", upload(b"MDF     4.10    " + b"\xff" * 200, "r.mf4", fs_hz=None), 422, "record"),
    ("mdf-no-such-channel", upload(_mdf(), "r.mf4", fs_hz=None, channel="tower"), 422, "channel"),
    ("mdf-velocity", upload(_mdf(unit="mm/s"), "r.mf4", fs_hz=None), 422, "units"),
    ("mdf-rate-disagrees", upload(_mdf(fs_hz=2560.0), "r.mf4"), 422, "fs_hz"),
    ("mat-garbage", upload(b"MATLAB 5.0 MAT-file" + b"\xff" * 200, "r.mat"), 422, "record"),
    ("mat-no-rate", upload(_mat(), "r.mat", fs_hz=None), 422, "fs_hz"),
    ("mat-g-told-m-s2-file", upload(_mat(fs=FS_HZ, ring_units="m/s^2"), "r.mat", fs_hz=None, units="g"), 422, "units"),
    ("tdms-truncated", upload(_tdms()[:300], "r.tdms", fs_hz=None), 422, "record"),
    ("zero-length", upload(b""), 422, "record"),
    ("unknown-format-name", upload(GOOD_NPY, format="mat"), 422, "format"),
    ("too-few-turns", upload(GOOD_F32[: 4 * int(5 * FS_HZ)], "r.f32le"), 422, "record"),
    ("over-the-upload-limit", upload(b"\0" * ((UPLOAD_MB + 2) * 2**20), "r.f32le"), 413, None),
    # metadata
    ("metadata-not-json", raw_meta("{asset_id: WTG-01"), 422, "metadata"),
    ("metadata-array", raw_meta("[1, 2, 3]"), 422, "metadata"),
    (
        "metadata-missing-asset",
        raw_meta(json.dumps({"measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120})),
        422,
        "asset_id",
    ),
    ("fs-negative", upload(GOOD_NPY, fs_hz=-5120), 422, "fs_hz"),
    ("fs-zero", upload(GOOD_NPY, fs_hz=0), 422, "fs_hz"),
    ("fs-absurd", upload(GOOD_NPY, fs_hz=1e12), 422, "fs_hz"),
    ("speed-negative", upload(GOOD_NPY, speed_rpm=-12), 422, "speed_rpm"),
    ("speed-absurd", upload(GOOD_NPY, speed_rpm=1e6), 422, "speed_rpm"),
    ("power-negative", upload(GOOD_NPY, power_kw=-1), 422, "power_kw"),
    ("power-absurd", upload(GOOD_NPY, power_kw=1e12), 422, "power_kw"),
    ("power-uncertainty-negative", upload(GOOD_NPY, power_uncertainty_kw=-10), 422, "power_uncertainty_kw"),
    (
        "power-uncertainty-without-power",
        upload(GOOD_NPY, power_kw=None, power_uncertainty_kw=50),
        422,
        "power_uncertainty_kw",
    ),
    ("units-unknown", upload(GOOD_NPY, units="furlongs"), 422, "units"),
    ("preset-unknown", upload(GOOD_NPY, gearbox={"preset": "no-such-gearbox"}), 422, "gearbox.preset"),
    (
        "gearbox-assembly-condition",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "gears": {"sun_teeth": 20}}),
        422,
        "gearbox",
    ),
    (
        "gearbox-unknown-field",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "gears": {"colour": 1}}),
        422,
        "gearbox",
    ),
    ("gearbox-not-object", upload(GOOD_NPY, gearbox="paper-2mw"), 422, "gearbox"),
    ("measured-at-future", upload(GOOD_NPY, measured_at="2999-01-01T00:00:00Z"), 422, "measured_at"),
    ("measured-at-no-zone", upload(GOOD_NPY, measured_at="2026-12-01T10:00:00"), 422, "measured_at"),
    ("measured-at-garbage", upload(GOOD_NPY, measured_at="yesterday"), 422, "measured_at"),
    ("asset-path-traversal", upload(GOOD_NPY, asset_id="../../etc/passwd"), 422, "asset_id"),
    ("asset-slash", upload(GOOD_NPY, asset_id="WTG/01"), 422, "asset_id"),
    ("asset-too-long", upload(GOOD_NPY, asset_id="W" * 65), 422, "asset_id"),
    ("asset-nul", upload(GOOD_NPY, asset_id="WTG\x0001"), 422, "asset_id"),
    ("metadata-unknown-field", upload(GOOD_NPY, colour="red"), 422, "colour"),
    ("metadata-huge", raw_meta(json.dumps({**META, "pad": "x" * (2 * 2**20)})), 400, None),
    ("metadata-deeply-nested", raw_meta('{"asset_id": "A", "x": ' + "[" * 50000 + "]" * 50000 + "}"), 422, "metadata"),
    ("no-record-part", {"data": {"metadata": json.dumps(META)}, "files": {"other": ("x", b"1")}}, 422, "record"),
    # the adversarial probe's classes (docs/reliability.md): times whose UTC form overflows, integers beyond a
    # float, unphysical gearboxes, samples that overflow the analysis, parts without a filename
    ("measured-at-year-1-east-of-utc", upload(GOOD_NPY, measured_at="0001-01-01T00:00:00+01:00"), 422, "measured_at"),
    (
        "gearbox-integer-beyond-float",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "planet_mass": 10**400}),
        422,
        "planet_mass",
    ),
    (
        "gearbox-fourier-terms-1e400",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "gears": {"fourier_terms": 10**400}}),
        422,
        "fourier_terms",
    ),
    (
        "gearbox-rollers-24000",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "bearing": {"rollers": 24000}}),
        422,
        "rollers",
    ),
    (
        "gearbox-planets-overlap",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "gears": {"planets": 5}}),
        422,
        "planets",
    ),
    (
        "gearbox-planet-mass-1e-300",
        upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "planet_mass": 1e-300}),
        422,
        "planet_mass",
    ),
    ("gearbox-name-500kB", upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "name": "x" * 500_000}), 422, "name"),
    ("gearbox-name-object", upload(GOOD_NPY, gearbox={"preset": "paper-2mw", "name": {"a": 1}}), 422, "name"),
    ("record-values-near-1e300", upload(_npy(GOOD * 1e300)), 422, "record"),
    ("watch-not-below-alarm", upload(GOOD_NPY, watch_percent=60, alarm_percent=50), 422, "alarm_percent"),
    (
        "record-part-without-filename",
        {"data": {"metadata": json.dumps(META)}, "files": {"record": (None, GOOD_F32[:40000])}},
        422,
        "record",
    ),
    (
        "record-part-without-filename-large",
        {"data": {"metadata": json.dumps(META)}, "files": {"record": (None, GOOD_NPY)}},
        400,
        None,
    ),
    ("no-metadata-part", {"files": {"record": ("r.npy", GOOD_NPY)}}, 422, "metadata"),
]


def assert_problem(answer, status: int, field: str | None) -> dict:
    assert answer.status_code == status, answer.text[:500]
    assert answer.headers["content-type"].startswith("application/problem+json"), answer.headers
    doc = answer.json()
    assert doc["status"] == status and doc["type"].startswith("/problems/") and doc["title"] and doc["detail"]
    assert "Traceback" not in answer.text and 'File "' not in answer.text
    if field is not None:
        locs = [".".join(str(p) for p in e["loc"]) for e in doc.get("errors") or []]
        assert any(field in loc for loc in locs) or field in doc["detail"], (field, locs, doc["detail"])
    return doc


def test_the_catalogue_is_long_enough():
    assert len(UPLOADS) + len(OTHER) >= 40


@pytest.mark.parametrize("case, kwargs, status, field", UPLOADS, ids=[c[0] for c in UPLOADS])
def test_bad_upload(service, case, kwargs, status, field):
    before = snapshot(service)
    assert_problem(service.post("/v1/diagnoses", **kwargs), status, field)
    assert snapshot(service) == before


def _json(body: bytes, content_type: str = "application/json", **headers) -> dict:
    return {"content": body, "headers": {"content-type": content_type, **headers}}


def _cursor(values: dict) -> str:
    import base64

    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode().rstrip("=")


# (id, method, path, request kwargs, status)
OTHER = [
    ("diagnoses-as-json", "POST", "/v1/diagnoses", _json(b'{"samples": [1, 2, 3]}'), 415),
    ("diagnoses-as-text", "POST", "/v1/diagnoses", _json(b"1\n2\n3\n", "text/plain"), 415),
    (
        "diagnoses-gzip",
        "POST",
        "/v1/diagnoses",
        _json(b"\x1f\x8b" + b"\0" * 20, "multipart/form-data; boundary=x", **{"content-encoding": "gzip"}),
        415,
    ),
    ("multipart-broken", "POST", "/v1/diagnoses", _json(b"--x\r\nnonsense", "multipart/form-data; boundary=x"), 422),
    (
        "kinematics-huge-json",
        "POST",
        "/v1/kinematics",
        _json(json.dumps({"speed_rpm": 12, "p": "x" * 2**21}).encode()),
        413,
    ),
    ("kinematics-deep-json", "POST", "/v1/kinematics", _json(b"[" * 100000 + b"]" * 100000), 400),
    ("kinematics-not-json", "POST", "/v1/kinematics", _json(b"{speed_rpm: 12"), 422),
    ("simulation-nan", "POST", "/v1/simulations", _json(b'{"speed_rpm": NaN}'), 422),
    ("simulation-too-long", "POST", "/v1/simulations", _json(b'{"duration_s": 1e9}'), 422),
    ("simulation-fs-too-low", "POST", "/v1/simulations", _json(b'{"fs_hz": 50}'), 422),
    (
        "simulation-planet-absent",
        "POST",
        "/v1/simulations",
        _json(b'{"fault": {"planet": 9, "degree_percent": 10}}'),
        422,
    ),
    (
        "simulation-degree-100",
        "POST",
        "/v1/simulations",
        _json(b'{"fault": {"planet": 1, "degree_percent": 100}}'),
        422,
    ),
    ("templates-no-healthy", "POST", "/v1/templates", _json(b'{"speed_rpm": 12, "degrees_percent": [10, 20]}'), 422),
    (
        "templates-duplicate-degrees",
        "POST",
        "/v1/templates",
        _json(b'{"speed_rpm": 12, "degrees_percent": [0, 10, 10]}'),
        422,
    ),
    ("list-bad-cursor", "GET", "/v1/diagnoses?cursor=%%%", {}, 422),
    ("list-since-no-zone", "GET", "/v1/diagnoses?since=2026-12-01T00:00:00", {}, 422),
    ("trend-bad-since", "GET", "/v1/assets/WTG-01/trend?since=never", {}, 422),
    ("signal-bad-format", "GET", "/v1/simulations/sim_x/signal?format=exe", {}, 422),
    ("list-since-year-1-east", "GET", "/v1/diagnoses?since=0001-01-01T00:00:00%2B01:00", {}, 422),
    ("list-until-year-9999-west", "GET", "/v1/diagnoses?until=9999-12-31T23:59:59-01:00", {}, 422),
    ("trend-since-year-1-east", "GET", "/v1/assets/WTG-01/trend?since=0001-01-01T00:00:00%2B01:00", {}, 422),
    ("trend-until-year-9999-west", "GET", "/v1/assets/WTG-01/trend?until=9999-12-31T23:59:59-01:00", {}, 422),
    # the same times in a baseline's period (issue #26, round two: OverflowError, a 500)
    (
        "baseline-since-year-1-east",
        "PUT",
        "/v1/assets/WTG-01/baseline",
        _json(b'{"since": "0001-01-01T00:00:00+01:00"}'),
        422,
    ),
    (
        "baseline-until-year-9999-west",
        "PUT",
        "/v1/assets/WTG-01/baseline",
        _json(b'{"until": "9999-12-31T23:59:59-01:00"}'),
        422,
    ),
    ("cursor-zone-less", "GET", "/v1/diagnoses?cursor=" + _cursor({"m": "2026-12-01T00:00:00", "i": "dg_x"}), {}, 422),
    (
        "cursor-out-of-range",
        "GET",
        "/v1/diagnoses?cursor=" + _cursor({"m": "0001-01-01T00:00:00+01:00", "i": "x"}),
        {},
        422,
    ),
    (
        "simulation-maximal",
        "POST",
        "/v1/simulations",
        _json(b'{"duration_s": 120, "fs_hz": 100000, "outputs": ["spectrum", "envelope"]}'),
        422,
    ),
    (
        "simulation-rollers-24000",
        "POST",
        "/v1/simulations",
        _json(b'{"gearbox": {"preset": "paper-2mw", "bearing": {"rollers": 24000}}}'),
        422,
    ),
    ("simulation-planets-50", "POST", "/v1/simulations", _json(b'{"gearbox": {"gears": {"planets": 50}}}'), 422),
    ("simulation-planets-overlap", "POST", "/v1/simulations", _json(b'{"gearbox": {"gears": {"planets": 5}}}'), 422),
    ("simulation-planet-mass-1e-300", "POST", "/v1/simulations", _json(b'{"gearbox": {"planet_mass": 1e-300}}'), 422),
    (
        "kinematics-int-beyond-float",
        "POST",
        "/v1/kinematics",
        _json(b'{"speed_rpm": 12, "gearbox": {"planet_mass": 1' + b"0" * 400 + b"}}"),
        422,
    ),
    ("templates-name-object", "POST", "/v1/templates", _json(b'{"speed_rpm": 12, "gearbox": {"name": {"a": 1}}}'), 422),
]


@pytest.mark.parametrize("case, method, path, kwargs, status", OTHER, ids=[c[0] for c in OTHER])
def test_bad_request(service, case, method, path, kwargs, status):
    before = snapshot(service)
    assert_problem(service.request(method, path, **kwargs), status, None)
    assert snapshot(service) == before


def test_idempotency_key_reused_with_another_record_is_409(service, record_bytes):
    headers = {"Idempotency-Key": "catalogue-1"}
    empty = snapshot(service)
    first = service.post("/v1/diagnoses", headers=headers, **upload(record_bytes["npy_loose"], asset_id="WTG-CAT"))
    assert first.status_code == 201, first.text
    before = snapshot(service)
    # the snapshot sees a stored post (a row in each table and the record file), so it can tell
    assert before[0][:3] == tuple(n + 1 for n in empty[0][:3]) and len(before[1]) == len(empty[1]) + 1
    other = service.post("/v1/diagnoses", headers=headers, **upload(record_bytes["npy_0"], asset_id="WTG-CAT"))
    assert_problem(other, 409, None)
    assert snapshot(service) == before
    long_key = service.post(
        "/v1/diagnoses", headers={"Idempotency-Key": "k" * 300}, **upload(record_bytes["npy_0"], asset_id="WTG-CAT")
    )
    assert_problem(long_key, 422, "Idempotency-Key")
    assert snapshot(service) == before


def test_a_post_to_a_read_route_is_405_whatever_its_body(service):
    """Found by the long fuzz run: the content-type rule answered 415 before the router could say 405."""
    for path in ("/v1/assets", "/v1/gearboxes/presets", "/v1/jobs/job_x"):
        answer = service.post(path, content=b"x", headers={"content-type": "text/plain"})
        assert_problem(answer, 405, None)


def test_an_mdf_record_with_its_rate_and_units_is_diagnosed(service, record_bytes):
    """The good side of the catalogue's MDF rows: a simulated 60 % loose record written by asammdf, whose
    master channel gives the rate and whose unit stands (no fs_hz in the metadata)."""
    from asammdf import MDF, Signal

    samples = record_bytes["samples_loose"]
    mdf = MDF(version="4.10")
    mdf.append([Signal(samples, np.arange(samples.size) / FS_HZ, name="ring_accel", unit="m/s^2")])
    buf = io.BytesIO()
    mdf.save(buf)
    answer = service.post("/v1/diagnoses", **upload(buf.getvalue(), "run-0412.mf4", fs_hz=None))
    assert answer.status_code in (201, 202), answer.text
    doc = service.get(f"/v1/diagnoses/{answer.json().get('diagnosis_id') or answer.json()['id']}").json()
    assert doc["record"]["format"] == "mdf" and doc["record"]["channel"] == "ring_accel"
    assert doc["record"]["fs_hz"] == FS_HZ


def test_an_hdf5_record_with_its_rate_and_units_is_diagnosed(service, record_bytes):
    """The good side of the catalogue's HDF5 rows: a simulated 60 % loose record written by h5py, whose fs_hz
    and units attributes stand (no fs_hz in the metadata)."""
    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f.create_dataset("cms/ring", data=record_bytes["samples_loose"]).attrs.update(
            {"fs_hz": FS_HZ, "units": "m/s^2"}
        )
    answer = service.post("/v1/diagnoses", **upload(buf.getvalue(), "r.h5", fs_hz=None))
    assert answer.status_code in (201, 202), answer.text
    doc = service.get(f"/v1/diagnoses/{answer.json().get('diagnosis_id') or answer.json()['id']}").json()
    assert doc["record"]["format"] == "hdf5" and doc["record"]["channel"] == "cms/ring"
    assert doc["record"]["fs_hz"] == FS_HZ
