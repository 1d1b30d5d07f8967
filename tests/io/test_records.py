"""Tests of model.io.records: reading uploaded acceleration records.

Every file is built here with the format's own writer (numpy, scipy.io.wavfile,
pyuff, npTDMS, json, csv text), read back with :func:`read_record` and
compared with what was written; then a catalogue of malformed inputs, each of
which must raise :class:`RecordError` naming the field at fault.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import tracemalloc

import numpy as np
import pytest
import pyuff
from nptdms import ChannelObject, TdmsWriter
from scipy.io import wavfile

from model.io.records import (
    G0,
    SUPPORTED_FORMATS,
    Record,
    RecordError,
    detect_format,
    read_record,
)

FS = 2560.0  # [Hz] a whole number, as sampling rates usually are
N = 512


@pytest.fixture
def signal() -> np.ndarray:
    """A deterministic test signal [m/s²]: two tones and a little noise."""
    t = np.arange(N) / FS
    rng = np.random.default_rng(7)
    return 3.0 * np.sin(2 * np.pi * 50 * t) + 0.5 * np.sin(2 * np.pi * 377 * t) + 0.1 * rng.standard_normal(N)


# --------------------------------------------------------------------------
# Builders


def npy_bytes(array: np.ndarray, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def wav_bytes(array: np.ndarray, rate: int = int(FS)) -> bytes:
    buffer = io.BytesIO()
    wavfile.write(buffer, rate, array)
    return buffer.getvalue()


def tdms_bytes(channels: list[tuple[str, str, np.ndarray, dict]]) -> bytes:
    buffer = io.BytesIO()
    with TdmsWriter(buffer) as writer:
        writer.write_segment(
            [ChannelObject(group, name, data, properties=props) for group, name, data, props in channels]
        )
    return buffer.getvalue()


def uff_bytes(tmp_path, datasets: list[dict], binary: bool) -> bytes:
    path = tmp_path / ("b.uff" if binary else "a.uff")
    if path.exists():
        path.unlink()
    # pyuff's 'overwrite' mode truncates binary headers; 'add' to a new file works for both
    pyuff.UFF(str(path)).write_sets(datasets, mode="add")
    return path.read_bytes()


def dataset_58(name: str, data: np.ndarray, fs: float, binary: bool) -> dict:
    return pyuff.prepare_58(
        binary=int(binary),
        id1=name,
        func_type=1,
        rsp_node=1,
        rsp_dir=3,
        ref_node=0,
        ref_dir=0,
        data=np.asarray(data, dtype=float),
        x=np.arange(len(data)) / fs,
        abscissa_spacing=1,
        abscissa_min=0.0,
        abscissa_inc=1.0 / fs,
        abscissa_spec_data_type=17,
        ordinate_spec_data_type=12,
        orddenom_spec_data_type=0,
        z_axis_spec_data_type=0,
    )


def csv_text(columns: dict[str, np.ndarray], delimiter: str = ",", header: bool = True) -> str:
    names = list(columns)
    rows = zip(*(columns[n] for n in names), strict=True)
    lines = [delimiter.join(names)] if header else []
    lines += [delimiter.join(repr(float(v)) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------
# Round trips


def test_csv_single_column_without_header(signal):
    data = "".join(f"{float(v)!r}\n" for v in signal).encode()
    record = read_record(data, filename="r.csv", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, signal)  # repr() round-trips float64 exactly
    assert (record.fs_hz, record.format, record.channel, record.units) == (FS, "csv", None, "m/s2")
    assert record.sha256 == hashlib.sha256(data).hexdigest()
    assert record.duration_s == pytest.approx(N / FS)
    assert record.speed_rpm is None and record.tacho is None


def test_csv_time_speed_tacho_columns(signal):
    speed = np.linspace(14.0, 16.0, N)
    tacho = (np.arange(N) % 64 == 0).astype(float)
    text = csv_text({"time_s": np.arange(N) / FS, "accel_ring": signal, "speed_rpm": speed, "tacho": tacho})
    record = read_record(text.encode(), filename="r.csv")
    assert record.fs_hz == FS  # from the time_s column
    assert record.channel == "accel_ring"
    np.testing.assert_array_equal(record.samples, signal)
    np.testing.assert_array_equal(record.speed_rpm, speed)
    np.testing.assert_array_equal(record.tacho, tacho)


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_csv_multichannel_by_name(signal, delimiter):
    text = csv_text({"time_s": np.arange(N) / FS, "a1": signal, "a2": -2 * signal}, delimiter)
    record = read_record(text.encode(), filename="r.csv", channel="a2", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, -2 * signal)
    assert record.channel == "a2" and record.fs_hz == FS


def test_csv_decimal_comma_and_savetxt_header(signal):
    text = csv_text({"time_s": np.arange(N) / FS, "acc": signal}, ";").replace(".", ",")
    record = read_record(text.encode(), format="csv")
    np.testing.assert_array_equal(record.samples, signal)
    buffer = io.BytesIO()
    np.savetxt(buffer, np.column_stack([np.arange(N) / FS, signal]), delimiter=",", header="time_s,acc", fmt="%.17g")
    record = read_record(buffer.getvalue(), filename="saved.csv")
    np.testing.assert_array_equal(record.samples, signal)
    assert record.channel == "acc" and record.fs_hz == FS


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int16])
def test_npy_1d(signal, dtype):
    array = (signal * 1000).astype(dtype)
    record = read_record(npy_bytes(array), filename="r.npy", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, array.astype(np.float64))  # exact widening
    assert record.samples.dtype == np.float64 and record.channel is None


def test_npy_columns(signal):
    array = np.column_stack([signal, 2 * signal, 3 * signal])
    record = read_record(npy_bytes(array), filename="r.npy", channel="2", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, 3 * signal)
    assert record.channel == "2"
    single = read_record(npy_bytes(signal[:, None]), filename="r.npy", fs_hz=FS)
    np.testing.assert_array_equal(single.samples, signal)


def test_wav_int16_full_scale(signal):
    pcm = np.round(signal / 4 * 32767).astype(np.int16)
    record = read_record(wav_bytes(pcm), filename="r.wav")
    assert record.fs_hz == FS and record.format == "wav"
    np.testing.assert_array_equal(record.samples, pcm / 32768.0)  # full scale = 1 unit


def test_wav_float_stereo_channel(signal):
    stereo = np.column_stack([signal, -signal]).astype(np.float32)
    record = read_record(wav_bytes(stereo), filename="r.wav", channel="1", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, -signal.astype(np.float32))  # taken as is
    assert record.channel == "1"


def test_f32le_exact_and_g_units(signal):
    data = signal.astype("<f4").tobytes()
    record = read_record(data, filename="r.f32le", fs_hz=FS)
    np.testing.assert_array_equal(record.samples, signal.astype(np.float32))
    in_g = read_record(data, format="f32le", fs_hz=FS, units="g")
    np.testing.assert_array_equal(in_g.samples, signal.astype(np.float32).astype(np.float64) * G0)
    assert in_g.units == "g" and in_g.sha256 == record.sha256 == hashlib.sha256(data).hexdigest()


def test_json_with_and_without_fs(signal):
    body = json.dumps({"samples": signal.tolist(), "fs_hz": FS}).encode()
    record = read_record(body, filename="r.json")
    np.testing.assert_array_equal(record.samples, signal)
    assert record.fs_hz == FS
    ints = read_record(json.dumps({"samples": list(range(N))}).encode(), format="json", fs_hz=100)
    np.testing.assert_array_equal(ints.samples, np.arange(N))


@pytest.mark.parametrize("binary", [False, True])
def test_uff_dataset_58(tmp_path, signal, binary):
    fs = 3000.0  # 1/fs is not exact in the header's E13.5: the rate is snapped back
    data = uff_bytes(
        tmp_path, [dataset_58("ring_accel", signal, fs, binary), dataset_58("other", 2 * signal, fs, binary)], binary
    )
    by_name = read_record(data, filename="r.uff", channel="other")
    by_index = read_record(data, filename="r.unv", channel="0", fs_hz=fs)
    assert by_name.fs_hz == fs and by_name.channel == "other" and by_index.channel == "ring_accel"
    if binary:  # binary 58 holds float64 exactly
        np.testing.assert_array_equal(by_index.samples, signal)
    else:  # ASCII writes %20.11e: 12 significant digits
        np.testing.assert_allclose(by_index.samples, signal, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(by_name.samples, 2 * signal, rtol=1e-11, atol=1e-11)
    single = uff_bytes(tmp_path, [dataset_58("only", signal, FS, binary)], binary)
    assert read_record(single, filename="r.uff").fs_hz == FS


def test_tdms_group_channel_with_speed_and_tacho(signal):
    speed = np.full(N, 15.5)
    tacho = (np.arange(N) % 100 == 0).astype(np.float64)
    data = tdms_bytes(
        [
            ("gearbox", "ring_accel", signal, {"wf_increment": 1 / FS}),
            ("gearbox", "speed_rpm", speed, {"wf_increment": 1 / FS}),
            ("gearbox", "tacho", tacho, {}),
            ("other", "ring_accel", signal.astype(np.float32), {"wf_increment": 1 / FS}),
        ]
    )
    record = read_record(data, filename="r.tdms", channel="gearbox/ring_accel")
    assert record.fs_hz == FS and record.channel == "gearbox/ring_accel"
    np.testing.assert_array_equal(record.samples, signal)
    np.testing.assert_array_equal(record.speed_rpm, speed)
    np.testing.assert_array_equal(record.tacho, tacho)
    other = read_record(data, format="tdms", channel="other/ring_accel")
    np.testing.assert_array_equal(other.samples, signal.astype(np.float32))
    assert other.speed_rpm is None


def test_tdms_single_channel_without_increment(signal):
    data = tdms_bytes([("g", "acc", signal, {})])
    record = read_record(data, filename="r.tdms", fs_hz=FS)
    assert record.channel == "g/acc" and record.fs_hz == FS


def _hdf5_bytes(signal) -> bytes:
    import io

    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        f["a"] = signal
    return buf.getvalue()


def _mat_bytes(signal) -> bytes:
    import io

    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, {"a": signal})
    return buf.getvalue()


def _mdf_bytes(signal) -> bytes:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.append([Signal(signal, np.arange(signal.size) / FS, name="acc", unit="m/s^2")])
    buf = io.BytesIO()
    mdf.save(buf)
    return buf.getvalue()


def test_detect_format_by_content(tmp_path, signal):
    samples = {
        "npy": npy_bytes(signal),
        "wav": wav_bytes(signal.astype(np.float32)),
        "tdms": tdms_bytes([("g", "a", signal, {})]),
        "uff": uff_bytes(tmp_path, [dataset_58("a", signal, FS, False)], False),
        "json": json.dumps({"samples": [1.0, 2.0]}).encode(),
        "csv": b"time_s;acc\n0;1.5\n",
        "hdf5": _hdf5_bytes(signal),
        "mat": _mat_bytes(signal),
        "mdf": _mdf_bytes(signal),
    }
    for fmt, data in samples.items():
        assert detect_format(data) == fmt
        assert detect_format(data, filename="upload.bin") == fmt  # unknown extension: sniffed
    assert detect_format(b"\x00\x01", filename="REC.F32LE") == "f32le"
    assert set(samples) | {"f32le"} == set(SUPPORTED_FORMATS)


def test_record_is_read_only_and_frozen(signal):
    record = read_record(npy_bytes(signal), format="npy", fs_hz=FS)
    assert isinstance(record, Record)
    with pytest.raises(ValueError):
        record.samples[0] = 1.0
    with pytest.raises(AttributeError):
        record.fs_hz = 1.0


def test_fs_agreement_within_tolerance(signal):
    record = read_record(wav_bytes(signal.astype(np.float32)), filename="r.wav", fs_hz=FS * (1 + 5e-7))
    assert record.fs_hz == pytest.approx(FS, rel=1e-6)


def test_f32le_64mb_memory():
    """Extra memory stays within ~4 x the input: float64 result (2 x) + a finiteness mask."""
    data = np.linspace(-1.0, 1.0, 16 * 2**20, dtype=np.float32).tobytes()  # 64 MiB
    tracemalloc.start()
    try:
        record = read_record(data, format="f32le", fs_hz=25600.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert record.samples.size == 16 * 2**20
    assert peak < 4 * len(data), f"peak {peak / 2**20:.0f} MiB for a {len(data) / 2**20:.0f} MiB record"


# --------------------------------------------------------------------------
# Malformed inputs


UNPICKLED: list[str] = []


def _record_unpickling(tag: str) -> str:
    UNPICKLED.append(tag)
    return tag


class _Trap:
    """Unpickling this calls _record_unpickling: it must never happen."""

    def __reduce__(self):
        return (_record_unpickling, ("trap",))


def _pickled_npy() -> bytes:
    array = np.empty(3, dtype=object)
    array[:] = [_Trap(), _Trap(), 1.0]
    return npy_bytes(array, allow_pickle=True)


def _uff_without_58(tmp_path) -> bytes:
    path = tmp_path / "nodes.uff"
    pyuff.UFF(str(path)).write_sets(
        pyuff.prepare_15(
            node_nums=[1, 2], def_cs=[0, 0], disp_cs=[0, 0], color=[1, 1], x=[0.0, 1.0], y=[0.0, 0.0], z=[0.0, 0.0]
        ),
        mode="add",
    )
    return path.read_bytes()


def _column(n: int = 64, scale: float = 1.0) -> np.ndarray:
    return scale * np.sin(np.arange(n) * 0.3)


def _f32(values) -> bytes:
    return np.asarray(values, dtype="<f4").tobytes()


PNG = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR" + bytes(range(64))
CSV = csv_text({"acc": _column()}).encode()
TIME = np.arange(64) / 1000.0

# (id, build(tmp_path) -> bytes, keyword arguments, expected field)
MALFORMED = [
    ("empty", lambda p: b"", {"format": "csv", "fs_hz": FS}, "record"),
    ("too-short", lambda p: _f32(_column(8)), {"format": "f32le", "fs_hz": FS}, "record"),
    ("nan-csv", lambda p: b"1.0\n2.0\nnan\n" + CSV.split(b"\n", 1)[1], {"format": "csv", "fs_hz": FS}, "record"),
    ("inf-f32le", lambda p: _f32(np.r_[_column(), np.inf]), {"format": "f32le", "fs_hz": FS}, "record"),
    (
        "nonuniform-time",
        lambda p: csv_text({"time_s": np.r_[TIME[:30], TIME[30:] + 2e-4], "acc": _column()}).encode(),
        {"filename": "r.csv"},
        "time_s",
    ),
    (
        "decreasing-time",
        lambda p: csv_text({"time_s": TIME[::-1], "acc": _column()}).encode(),
        {"filename": "r.csv"},
        "time_s",
    ),
    (
        "nan-time",
        lambda p: csv_text({"time_s": np.r_[TIME[:-1], np.nan], "acc": _column()}).encode(),
        {"filename": "r.csv"},
        "time_s",
    ),
    (
        "csv-multichannel-no-channel",
        lambda p: csv_text({"a1": _column(), "a2": _column()}).encode(),
        {"filename": "r.csv", "fs_hz": FS},
        "channel",
    ),
    (
        "csv-unknown-channel",
        lambda p: csv_text({"a1": _column(), "a2": _column()}).encode(),
        {"filename": "r.csv", "fs_hz": FS, "channel": "a3"},
        "channel",
    ),
    (
        "csv-speed-as-channel",
        lambda p: csv_text({"acc": _column(), "speed_rpm": _column()}).encode(),
        {"filename": "r.csv", "fs_hz": FS, "channel": "speed_rpm"},
        "channel",
    ),
    (
        "csv-speed-nan",
        lambda p: csv_text({"acc": _column(), "speed_rpm": np.r_[_column(63), np.nan]}).encode(),
        {"filename": "r.csv", "fs_hz": FS},
        "record",
    ),
    ("csv-header-only", lambda p: b"time_s,acc\n", {"filename": "r.csv", "fs_hz": FS}, "record"),
    ("csv-ragged", lambda p: b"a,b\n1,2\n3\n", {"filename": "r.csv", "fs_hz": FS, "channel": "b"}, "record"),
    ("csv-binary", lambda p: PNG, {"filename": "r.csv", "fs_hz": FS}, "record"),
    ("csv-no-fs", lambda p: CSV, {"filename": "r.csv"}, "fs_hz"),
    ("f32le-no-fs", lambda p: _f32(_column()), {"format": "f32le"}, "fs_hz"),
    ("f32le-length", lambda p: _f32(_column()) + b"\x00", {"format": "f32le", "fs_hz": FS}, "record"),
    ("f32le-channel", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": FS, "channel": "x"}, "channel"),
    (
        "fs-disagrees-wav",
        lambda p: wav_bytes(_column(scale=0.5).astype(np.float32)),
        {"filename": "r.wav", "fs_hz": FS + 1},
        "fs_hz",
    ),
    # TIME is written to 1 ms over 63 ms: it knows its rate to ±3 %, so 1001 Hz would agree; 1100 Hz does not
    (
        "fs-disagrees-time",
        lambda p: csv_text({"time_s": TIME, "acc": _column()}).encode(),
        {"filename": "r.csv", "fs_hz": 1100.0},
        "fs_hz",
    ),
    ("fs-zero", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": 0.0}, "fs_hz"),
    ("fs-negative", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": -FS}, "fs_hz"),
    ("fs-nan", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": float("nan")}, "fs_hz"),
    ("fs-too-high", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": 2e6}, "fs_hz"),
    ("fs-string", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": "25600"}, "fs_hz"),
    ("png-named-npy", lambda p: PNG, {"filename": "r.npy", "fs_hz": FS}, "record"),
    ("json-named-npy", lambda p: b'{"samples": [1, 2, 3]}', {"filename": "r.npy", "fs_hz": FS}, "record"),
    ("csv-named-wav", lambda p: CSV, {"filename": "r.wav"}, "record"),
    ("json-named-tdms", lambda p: b'{"samples": [1, 2, 3]}', {"filename": "r.tdms", "fs_hz": FS}, "record"),
    ("csv-named-uff", lambda p: CSV, {"filename": "r.uff", "fs_hz": FS}, "record"),
    ("npy-pickled-objects", lambda p: _pickled_npy(), {"filename": "r.npy", "fs_hz": FS}, "record"),
    ("npy-complex", lambda p: npy_bytes(_column().astype(complex)), {"filename": "r.npy", "fs_hz": FS}, "record"),
    (
        "npy-structured",
        lambda p: npy_bytes(np.zeros(64, dtype=[("a", "f8"), ("b", "f8")])),
        {"filename": "r.npy", "fs_hz": FS},
        "record",
    ),
    ("npy-3d", lambda p: npy_bytes(np.zeros((4, 4, 4))), {"filename": "r.npy", "fs_hz": FS}, "record"),
    ("npy-columns-no-channel", lambda p: npy_bytes(np.zeros((64, 2))), {"filename": "r.npy", "fs_hz": FS}, "channel"),
    (
        "npy-column-out-of-range",
        lambda p: npy_bytes(np.zeros((64, 2))),
        {"filename": "r.npy", "fs_hz": FS, "channel": "2"},
        "channel",
    ),
    (
        "npz-named-npy",
        lambda p: (lambda b: (np.savez(b, a=_column()), b.getvalue())[1])(io.BytesIO()),
        {"filename": "r.npy", "fs_hz": FS},
        "record",
    ),
    ("wav-stereo-no-channel", lambda p: wav_bytes(np.zeros((64, 2), dtype=np.int16)), {"filename": "r.wav"}, "channel"),
    ("wav-truncated", lambda p: wav_bytes(np.zeros(64, dtype=np.int16))[:30], {"filename": "r.wav"}, "record"),
    ("json-not-object", lambda p: b"[1, 2, 3]", {"format": "json", "fs_hz": FS}, "record"),
    ("json-no-samples", lambda p: b'{"fs_hz": 100}', {"format": "json"}, "record"),
    (
        "json-string-samples",
        lambda p: json.dumps({"samples": ["1.0"] * 64}).encode(),
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    (
        "json-bool-samples",
        lambda p: json.dumps({"samples": [True] * 64}).encode(),
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    (
        "json-nested-samples",
        lambda p: json.dumps({"samples": [[1.0, 2.0]] * 64}).encode(),
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    (
        "json-deep-recursion",
        lambda p: b'{"samples": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    (
        "json-deep-other-key",
        lambda p: b'{"samples": [' + b"1," * 63 + b'1], "meta": [[[[[1]]]]]}',
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    (
        "json-bad-fs",
        lambda p: json.dumps({"samples": [1.0] * 64, "fs_hz": "fast"}).encode(),
        {"format": "json"},
        "fs_hz",
    ),
    ("json-syntax", lambda p: b'{"samples": [1, 2,', {"format": "json", "fs_hz": FS}, "record"),
    (
        "json-nan",
        lambda p: b'{"samples": [' + b"1," * 40 + b"NaN," * 3 + b"1]}",
        {"format": "json", "fs_hz": FS},
        "record",
    ),
    ("too-big", lambda p: _f32(_column(1024)), {"format": "f32le", "fs_hz": FS, "max_bytes": 1000}, "record"),
    ("unknown-units", lambda p: _f32(_column()), {"format": "f32le", "fs_hz": FS, "units": "mm/s"}, "units"),
    ("unknown-format", lambda p: _f32(_column()), {"format": "xlsx", "fs_hz": FS}, "format"),
    ("uff-without-58", _uff_without_58, {"filename": "r.uff", "fs_hz": FS}, "record"),
    (
        "uff-several-no-channel",
        lambda p: uff_bytes(p, [dataset_58("a", _column(), FS, False), dataset_58("b", _column(), FS, False)], False),
        {"filename": "r.uff"},
        "channel",
    ),
    (
        "uff-fs-disagrees",
        lambda p: uff_bytes(p, [dataset_58("a", _column(), FS, True)], True),
        {"filename": "r.uff", "fs_hz": 2 * FS},
        "fs_hz",
    ),
    (
        "tdms-several-no-channel",
        lambda p: tdms_bytes([("g", "a", _column(), {}), ("g", "b", _column(), {})]),
        {"filename": "r.tdms", "fs_hz": FS},
        "channel",
    ),
    (
        "tdms-unknown-channel",
        lambda p: tdms_bytes([("g", "a", _column(), {})]),
        {"filename": "r.tdms", "fs_hz": FS, "channel": "g/z"},
        "channel",
    ),
    ("tdms-no-fs", lambda p: tdms_bytes([("g", "a", _column(), {})]), {"filename": "r.tdms"}, "fs_hz"),
    (
        "tdms-truncated",
        lambda p: tdms_bytes([("g", "a", _column(), {})])[:40],
        {"filename": "r.tdms", "fs_hz": FS},
        "record",
    ),
    (
        "tdms-speed-length",
        lambda p: tdms_bytes([("g", "a", _column(), {}), ("g", "speed_rpm", _column(10), {})]),
        {"filename": "r.tdms", "fs_hz": FS},
        "record",
    ),
    (
        "garbage-no-name",
        lambda p: bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8)),
        {"fs_hz": FS},
        "format",
    ),
    ("garbage-unknown-extension", lambda p: PNG, {"filename": "photo.png", "fs_hz": FS}, "format"),
]


@pytest.mark.parametrize("build, kwargs, field", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_input(tmp_path, build, kwargs, field):
    data = build(tmp_path)
    with pytest.raises(RecordError) as caught:
        read_record(data, **kwargs)
    assert caught.value.field == field, caught.value.message
    assert caught.value.message and str(caught.value).startswith(f"{field}: ")


def test_pickled_npy_is_never_unpickled():
    UNPICKLED.clear()
    with pytest.raises(RecordError, match="pickle"):
        read_record(_pickled_npy(), filename="r.npy", fs_hz=FS)
    assert UNPICKLED == []
    assert pickle.loads(pickle.dumps(_Trap())) == "trap" and UNPICKLED == ["trap"]  # the trap works


def test_messages_say_what_and_where():
    nan = _f32(np.r_[_column(20), np.nan, 1.0, np.inf, _column(5)])
    with pytest.raises(RecordError, match=r"2 NaN or infinite value\(s\), the first at index 20"):
        read_record(nan, format="f32le", fs_hz=FS)
    with pytest.raises(RecordError, match=r"\['a1', 'a2'\]"):
        read_record(csv_text({"time_s": TIME, "a1": _column(), "a2": _column()}).encode(), filename="r.csv")
    with pytest.raises(RecordError, match=r"index 29 to 30"):
        read_record(
            csv_text({"time_s": np.r_[TIME[:30], TIME[30:] + 2e-4], "acc": _column()}).encode(), filename="r.csv"
        )
    with pytest.raises(RecordError, match="pass format=f32le"):
        read_record(os.urandom(256) + b"\x00", fs_hz=FS)
    with pytest.raises(RecordError, match="looks like csv"):
        read_record(CSV, filename="r.wav")
    with pytest.raises(RecordError, match=r"'g/a', 'g/b'"):
        read_record(tdms_bytes([("g", "a", _column(), {}), ("g", "b", _column(), {})]), format="tdms", fs_hz=FS)


def test_catalogue_is_large_enough():
    assert len(MALFORMED) >= 25
