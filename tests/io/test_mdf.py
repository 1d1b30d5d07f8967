"""ASAM MDF 4 records (model/io/mdf.py), each written by asammdf, the format's own library: the channel chosen
by name, its rate from its group's master channel and its units from the channel; a truncated or foreign file,
a velocity, an unevenly sampled channel and an unknown channel refused naming the field, without noise."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

asammdf = pytest.importorskip("asammdf", reason="the daq extra is part of the test extra")

from model.io.records import G0, RecordError, read_record  # noqa: E402
from model.io.sniff import sniff  # noqa: E402

FS_HZ = 5120.0
RNG = np.random.default_rng(23)
SIGNAL = RNG.normal(0.0, 1.5, 4096)
OTHER = RNG.normal(0.0, 0.2, 4096)


def _mdf(*groups, version: str = "4.10") -> bytes:
    """An MDF file with one channel group per list of (name, samples, unit[, timestamps])."""
    from asammdf import MDF, Signal

    mdf = MDF(version=version)
    for group in groups:
        signals = []
        for name, samples, unit, *stamps in group:
            t = stamps[0] if stamps else np.arange(samples.size) / FS_HZ
            signals.append(Signal(samples, t, name=name, unit=unit))
        mdf.append(signals)
    buf = io.BytesIO()
    mdf.save(buf)
    mdf.close()
    return buf.getvalue()


def test_an_mdf_channel_by_name_with_its_rate_units_and_speed():
    data = _mdf(
        [("ring_accel", SIGNAL, "g"), ("speed_rpm", np.full(SIGNAL.size, 12.0), "rpm")],
        [("tower_accel", OTHER, "m/s^2")],
    )
    assert sniff(data) == "mdf"
    record = read_record(data, filename="run-0412.mf4", channel="ring_accel")
    assert record.format == "mdf" and record.channel == "ring_accel" and record.fs_hz == FS_HZ
    assert record.units == "g" and record.speed_rpm is not None
    np.testing.assert_allclose(record.samples, SIGNAL * G0)
    np.testing.assert_allclose(record.speed_rpm, 12.0)
    tower = read_record(data, channel="tower_accel")  # the format from the content
    assert tower.units == "m/s2" and tower.fs_hz == FS_HZ
    np.testing.assert_array_equal(tower.samples, OTHER)
    with pytest.raises(RecordError) as exc:
        read_record(data)
    assert exc.value.field == "channel" and "ring_accel" in exc.value.message and "tower_accel" in exc.value.message


def test_a_name_in_two_groups_is_told_apart_by_the_group():
    data = _mdf([("accel", SIGNAL, "m/s^2")], [("accel", OTHER, "m/s^2")])
    with pytest.raises(RecordError) as exc:
        read_record(data, channel="accel")
    assert exc.value.field == "channel" and "0/accel" in exc.value.message
    np.testing.assert_array_equal(read_record(data, channel="1/accel").samples, OTHER)


@pytest.mark.parametrize(
    ("build", "kwargs", "field", "words"),
    [
        (lambda: _mdf([("ring", SIGNAL, "mm/s")]), {}, "units", "'mm/s'"),
        (lambda: _mdf([("ring", SIGNAL, "m/s^2")]), {"channel": "nacelle"}, "channel", "not a numeric 1-D channel"),
        (lambda: _mdf([("ring", SIGNAL, "m/s^2")]), {"fs_hz": 2560.0}, "fs_hz", "2560"),
        (lambda: _mdf([("ring", SIGNAL, "m/s^2")]), {"units": "g"}, "units", "m/s"),
        (
            lambda: _mdf([("ring", SIGNAL, "m/s^2", np.cumsum(RNG.uniform(0.5, 1.5, SIGNAL.size)) / FS_HZ)]),
            {},
            "time_s",
            "not sampled uniformly",
        ),
    ],
)
def test_a_bad_mdf_is_refused_naming_the_field(build, kwargs, field, words):
    with pytest.raises(RecordError) as exc:
        read_record(build(), format="mdf", **kwargs)
    assert exc.value.field == field and words in exc.value.message, exc.value.message


def test_a_truncated_or_foreign_file_is_not_valid_and_leaves_no_noise(capfd):
    data = _mdf([("ring", SIGNAL, "m/s^2")])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an "exception ignored" of a half-built reader would be a warning here
        for broken in (data[: len(data) // 2], data[:200], b"MDF     4.10    " + b"\x00" * 64):
            with pytest.raises(RecordError) as exc:
                read_record(broken, format="mdf")
            assert exc.value.field == "record" and "not a valid mdf file" in exc.value.message
        with pytest.raises(RecordError) as exc:
            read_record(b"\x89HDF\r\n\x1a\n" + b"\x00" * 64, format="mdf")
        assert "looks like hdf5" in exc.value.message
    assert "Exception ignored" not in capfd.readouterr().err


def test_a_group_larger_than_the_cap_is_refused_before_it_is_decoded(monkeypatch):
    """A compressed block of a few MB can decode to GB: the size is read from the block headers first."""
    import model.io.mdf as mdf_module

    data = _mdf([("ring", SIGNAL, "m/s^2"), ("other", OTHER, "m/s^2")])
    monkeypatch.setattr(mdf_module, "MAX_GROUP_BYTES", SIGNAL.size * 8)  # one float64 channel's worth: two are more
    decoded = []
    monkeypatch.setattr(asammdf.MDF, "get", lambda self, *a, **k: decoded.append(a) or None)
    with pytest.raises(RecordError) as exc:
        read_record(data, format="mdf", channel="ring")
    assert exc.value.field == "record" and "MiB are read" in exc.value.message and decoded == []
