"""HDF5 and MATLAB records (model/io/hdf.py), each written by the format's own library: h5py for HDF5, scipy.io
for MATLAB v5, hdf5storage for MATLAB v7.3 (the layout MATLAB writes). The channel is chosen by name; the rate
and the units come from the file where it carries them."""

from __future__ import annotations

import io

import h5py
import numpy as np
import pytest
from scipy.io import savemat

from model.io.records import G0, RecordError, read_record

FS_HZ = 5120.0
RNG = np.random.default_rng(11)
SIGNAL = RNG.normal(0.0, 1.5, 4096)
OTHER = RNG.normal(0.0, 0.2, 4096)


def _h5(build) -> bytes:
    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        build(f)
    return buf.getvalue()


def test_hdf5_channel_by_path_or_name_with_its_rate_and_units():
    def build(f):
        ring = f.create_dataset("cms/ring_accel", data=SIGNAL)
        ring.attrs["fs_hz"] = FS_HZ
        ring.attrs["units"] = "g"
        f.create_dataset("cms/tower_accel", data=OTHER).attrs["wf_increment"] = 1 / FS_HZ

    data = _h5(build)
    record = read_record(data, filename="r.h5", channel="cms/ring_accel")
    assert record.format == "hdf5" and record.channel == "cms/ring_accel" and record.fs_hz == FS_HZ
    assert record.units == "g"
    np.testing.assert_allclose(record.samples, SIGNAL * G0)
    by_name = read_record(data, channel="tower_accel")  # the bare name, unique; the format from the content
    assert by_name.fs_hz == pytest.approx(FS_HZ) and by_name.units == "m/s2"
    np.testing.assert_array_equal(by_name.samples, OTHER)
    with pytest.raises(RecordError) as exc:
        read_record(data)
    assert exc.value.field == "channel" and "cms/ring_accel" in exc.value.message
    with pytest.raises(RecordError) as exc:
        read_record(data, channel="cms/nacelle")
    assert exc.value.field == "channel" and "not a numeric 1-D channel" in exc.value.message


def test_hdf5_rate_from_a_time_column_and_speed_beside_it():
    t = np.arange(SIGNAL.size) / FS_HZ
    speed = np.full(SIGNAL.size, 12.0)

    def build(f):
        f["accel"] = SIGNAL.reshape(-1, 1)  # an N×1 matrix is a channel too
        f["time_s"] = t
        f["speed_rpm"] = speed

    record = read_record(_h5(build))
    assert record.channel == "accel" and record.fs_hz == FS_HZ
    np.testing.assert_array_equal(record.speed_rpm, speed)


@pytest.mark.parametrize(
    ("build", "field", "words"),
    [
        (lambda f: f.create_dataset("a", data=SIGNAL).attrs.update({"units": "mm/s"}), "units", "'mm/s'"),
        (lambda f: f.create_dataset("a", data=SIGNAL).attrs.update({"fs_hz": -5.0}), "record", "rate > 0"),
        (lambda f: f.create_dataset("a", data=SIGNAL), "fs_hz", "fs_hz is required"),
        (lambda f: f.create_dataset("names", data=np.array([b"x", b"y"])), "record", "no numeric 1-D channel"),
    ],
)
def test_a_bad_hdf5_is_refused_naming_the_field(build, field, words):
    with pytest.raises(RecordError) as exc:
        read_record(_h5(build), format="hdf5")
    assert exc.value.field == field and words in exc.value.message, exc.value.message


def test_units_the_file_names_stand_and_a_contradiction_is_refused():
    def build(f):
        f.create_dataset("a", data=SIGNAL).attrs.update({"fs_hz": FS_HZ, "units": "m/s^2"})

    data = _h5(build)
    assert read_record(data, units="m/s2").units == "m/s2"
    with pytest.raises(RecordError) as exc:
        read_record(data, units="g")
    assert exc.value.field == "units" and "disagrees" in exc.value.message


def test_a_truncated_hdf5_is_not_valid():
    data = _h5(lambda f: f.create_dataset("a", data=SIGNAL).attrs.update({"fs_hz": FS_HZ}))
    with pytest.raises(RecordError) as exc:
        read_record(data[: len(data) // 2], format="hdf5")
    assert exc.value.field == "record" and "not a valid hdf5 file" in exc.value.message


def test_matlab_v5_written_by_scipy():
    buf = io.BytesIO()
    savemat(buf, {"ring": SIGNAL, "tower": OTHER, "fs": FS_HZ, "ring_units": "g"})
    data = buf.getvalue()
    assert data.startswith(b"MATLAB 5.0 MAT-file")
    record = read_record(data, filename="daq.mat", channel="ring")
    assert record.format == "mat" and record.fs_hz == FS_HZ and record.units == "g"
    np.testing.assert_allclose(record.samples, SIGNAL * G0)
    tower = read_record(data, channel="tower")
    assert tower.units == "m/s2"  # ring_units names the ring only
    with pytest.raises(RecordError) as exc:
        read_record(data)
    assert exc.value.field == "channel" and "'ring'" in exc.value.message


def test_matlab_v73_written_as_matlab_does(tmp_path):
    import hdf5storage

    path = tmp_path / "daq.mat"
    hdf5storage.savemat(str(path), {"ring": SIGNAL, "dt": 1 / FS_HZ, "units": "m/s^2"}, format="7.3")
    data = path.read_bytes()
    assert data.startswith(b"MATLAB 7.3 MAT-file")
    record = read_record(data, filename="daq.mat")
    assert record.format == "mat" and record.channel == "ring"
    assert record.fs_hz == pytest.approx(FS_HZ) and record.units == "m/s2"
    np.testing.assert_array_equal(record.samples, SIGNAL)
