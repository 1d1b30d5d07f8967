"""Writing a ring-gear signal in the formats the readers take back, whole or piece by piece.

Three formats, one writer for all (the command line's ``simulate --out``, the worker that stores a simulation's
downloads, and the route that streams an older simulation's):

- ``npy``: the 1-D acceleration [m/s²] as float64 (``np.save``, no pickle);
- ``csv``: two columns ``time_s`` (``%.9f``, t = i / f_s) and ``acceleration_m_s2`` (``%.9e``);
- ``wav``: mono IEEE float32 at a whole-number f_s, laid out as ``scipy.io.wavfile`` writes it (a ``fmt``
  chunk of 18 bytes, a ``fact`` chunk with the sample count, then ``data``), so that a streamed file and a
  written one are the same bytes.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

SIGNAL_FORMATS = ("npy", "csv", "wav")
#: samples per piece of a streamed signal (about 1 MiB of csv text)
PIECE_SAMPLES = 2**15
CSV_HEADER = b"time_s,acceleration_m_s2\n"
_WAV_FLOAT = 3  # WAVE_FORMAT_IEEE_FLOAT


def wav_header(n_samples: int, fs_hz: int) -> bytes:
    """The 58-byte header of a mono float32 WAVE file of ``n_samples`` at ``fs_hz`` [Hz]."""
    data_bytes = 4 * n_samples
    return (
        b"RIFF"
        + struct.pack("<I", 4 + (8 + 18) + (8 + 4) + (8 + data_bytes))
        + b"WAVE"
        + b"fmt "
        + struct.pack("<IHHIIHHH", 18, _WAV_FLOAT, 1, fs_hz, 4 * fs_hz, 4, 32, 0)
        + b"fact"
        + struct.pack("<II", 4, n_samples)
        + b"data"
        + struct.pack("<I", data_bytes)
    )


def whole_rate(fs_hz: float) -> int:
    """``fs_hz`` as the whole number a .wav needs; ValueError otherwise."""
    if fs_hz != int(fs_hz) or fs_hz <= 0:
        raise ValueError("a .wav file needs a whole-number sampling rate")
    return int(fs_hz)


def signal_size(n_samples: int, fmt: str) -> int | None:
    """The byte size of the signal file, where it is known before writing (npy and wav; csv: None)."""
    if fmt == "wav":
        return len(wav_header(0, 1)) + 4 * n_samples
    if fmt == "npy":
        return len(signal_bytes(np.zeros(0), 1.0, "npy")) + 8 * n_samples
    return None


def signal_pieces(samples: np.ndarray, fs_hz: float, fmt: str, piece: int = PIECE_SAMPLES) -> Iterator[bytes]:
    """The signal file of ``samples`` [m/s²] at ``fs_hz`` [Hz] in ``fmt``, in pieces of ``piece`` samples (a
    memory-mapped array is read a piece at a time)."""
    if fmt == "npy":
        yield signal_bytes(samples, fs_hz, "npy")
        return
    if fmt == "wav":
        yield wav_header(int(samples.size), whole_rate(fs_hz))
        for start in range(0, samples.size, piece):
            yield np.asarray(samples[start : start + piece], dtype="<f4").tobytes()
        return
    if fmt != "csv":
        raise ValueError(f"unknown signal format {fmt!r}; use one of {', '.join(SIGNAL_FORMATS)}")
    yield CSV_HEADER
    for start in range(0, samples.size, piece):
        values = np.asarray(samples[start : start + piece], dtype=float)
        text = io.StringIO()
        time_s = (start + np.arange(values.size)) / fs_hz
        np.savetxt(text, np.column_stack([time_s, values]), delimiter=",", fmt=["%.9f", "%.9e"])
        yield text.getvalue().encode()


def signal_bytes(samples: np.ndarray, fs_hz: float, fmt: str) -> bytes:
    """The whole signal file in ``fmt`` (see :func:`signal_pieces`)."""
    if fmt == "npy":
        buf = io.BytesIO()
        np.save(buf, np.asarray(samples, dtype=np.float64), allow_pickle=False)
        return buf.getvalue()
    return b"".join(signal_pieces(samples, fs_hz, fmt))


def write_signal(path: Path, samples: np.ndarray, fs_hz: float) -> None:
    """Write ``samples`` [m/s²] at ``fs_hz`` [Hz] to ``path`` in the format its suffix names (.npy, .csv, .wav)."""
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in SIGNAL_FORMATS:
        raise ValueError(f"unknown output format {path.suffix!r}; use one of .npy, .csv, .wav")
    if fmt == "wav":
        whole_rate(fs_hz)  # refused before the file is opened
    with path.open("wb") as fh:
        for part in signal_pieces(samples, fs_hz, fmt):
            fh.write(part)
