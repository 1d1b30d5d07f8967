"""The one signal writer (model/io/writers.py): the files the command line, the worker and the streamed download
write are the same bytes, and the readers take them back."""

from __future__ import annotations

import io

import numpy as np
import pytest
from scipy.io import wavfile

from model.io.records import read_record
from model.io.writers import signal_bytes, signal_pieces, signal_size, write_signal

FS_HZ = 5120.0


@pytest.fixture(scope="module")
def samples() -> np.ndarray:
    return np.random.default_rng(7).normal(0.0, 2.0, 10_001)  # an odd count: the last piece is short


def test_the_wav_is_the_bytes_scipy_writes(samples):
    expected = io.BytesIO()
    wavfile.write(expected, int(FS_HZ), samples.astype(np.float32))
    assert signal_bytes(samples, FS_HZ, "wav") == expected.getvalue()


def test_the_npy_is_the_bytes_numpy_saves(samples):
    expected = io.BytesIO()
    np.save(expected, samples, allow_pickle=False)
    assert signal_bytes(samples, FS_HZ, "npy") == expected.getvalue()


@pytest.mark.parametrize("fmt", ["csv", "wav"])
def test_streamed_in_small_pieces_is_the_whole_file(samples, fmt):
    whole = signal_bytes(samples, FS_HZ, fmt)
    assert b"".join(signal_pieces(samples, FS_HZ, fmt, piece=999)) == whole
    size = signal_size(samples.size, fmt)
    assert size is None if fmt == "csv" else size == len(whole)


def test_the_npy_size_is_known_before_writing(samples):
    assert signal_size(samples.size, "npy") == len(signal_bytes(samples, FS_HZ, "npy"))


@pytest.mark.parametrize("suffix", [".npy", ".csv", ".wav"])
def test_every_written_file_reads_back(tmp_path, samples, suffix):
    path = tmp_path / f"signal{suffix}"
    write_signal(path, samples, FS_HZ)
    record = read_record(path.read_bytes(), filename=path.name, fs_hz=None if suffix != ".npy" else FS_HZ)
    assert record.fs_hz == pytest.approx(FS_HZ)
    # npy keeps float64; wav is float32; csv prints 10 significant digits
    rtol = {".npy": 0.0, ".csv": 1e-9, ".wav": 1e-7}[suffix]
    np.testing.assert_allclose(record.samples, samples, rtol=rtol, atol=rtol * 10)


def test_a_wav_needs_a_whole_rate_and_an_unknown_suffix_is_refused(tmp_path, samples):
    with pytest.raises(ValueError, match="whole-number"):
        write_signal(tmp_path / "x.wav", samples, 5120.5)
    assert not (tmp_path / "x.wav").exists()
    with pytest.raises(ValueError, match="unknown output format"):
        write_signal(tmp_path / "x.mat", samples, FS_HZ)
