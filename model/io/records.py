"""Vibration records: reading an uploaded acceleration record into samples.

One function, :func:`read_record`, turns the raw bytes of a record (as
received, e.g. the ``record`` part of ``POST /v1/diagnoses``) into a
:class:`Record`: a 1-D float64 array of acceleration in m/s², its sampling
rate [Hz], the channel used, and the SHA-256 of the bytes. Nine formats are
read (:data:`SUPPORTED_FORMATS`):

``csv``
    Text, one column or several with a header row; delimiter comma, semicolon,
    tab or whitespace (a decimal comma is accepted with semicolon or tab). A
    ``time_s`` column gives the sampling rate; ``speed_rpm`` and ``tacho``
    columns are read beside the acceleration.
``npy``
    A NumPy array file, loaded with ``allow_pickle=False`` (object arrays are
    refused, never unpickled).
``wav``
    RIFF/WAVE, PCM or IEEE float; the sampling rate comes from the header.
``f32le``
    Raw little-endian float32 samples, no header; ``fs_hz`` is required.
``json``
    ``{"samples": [...], "fs_hz": ...}`` (``fs_hz`` optional).
``uff``
    Universal file, dataset 58 (function at nodal DOF), ASCII or binary.
``tdms``
    NI TDMS; a channel is named ``"group/channel"``.
``hdf5``
    HDF5; a channel is a dataset's path (``"group/name"``), its rate and units from its attributes
    (:mod:`model.io.hdf`).
``mat``
    MATLAB v5 (scipy.io) or v7.3 (HDF5); a channel is a variable, the rate a scalar ``fs_hz`` or ``dt``
    beside it, the units a string ``<channel>_units``.
``mdf``
    ASAM MDF 4 (or 3), through asammdf (the ``daq`` extra); a channel is a channel's name, the rate its group's
    master channel, the units its own (:mod:`model.io.mdf`).

Every invalid input raises :class:`RecordError`, a :class:`ValueError` that
names the offending field and says how to fix it. Nothing from a file is ever
executed or unpickled.

Units: the samples of a record are acceleration in m/s² (SI) after reading;
an input in units of standard gravity (``units="g"``) is multiplied by
:data:`G0`.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .binary import read_f32le, read_npy, read_wav
from .checks import FS_RTOL, MAX_FS_HZ, TIME_STEP_RTOL, Parsed, RecordError, check_finite, check_fs_value
from .hdf import read_hdf5, read_mat
from .mdf import read_mdf
from .sniff import EXTENSIONS, SUPPORTED_FORMATS, detect_format
from .tdms import read_tdms
from .text import read_csv, read_json
from .uff import read_uff

__all__ = [
    "EXTENSIONS",
    "FS_RTOL",
    "G0",
    "MAX_FS_HZ",
    "SUPPORTED_FORMATS",
    "SUPPORTED_UNITS",
    "TIME_STEP_RTOL",
    "Record",
    "RecordError",
    "detect_format",
    "read_record",
]

G0 = 9.80665
"""Standard gravity [m/s²] (CGPM 1901), the factor from ``g`` to m/s²."""

SUPPORTED_UNITS = ("m/s2", "g")
"""Units of the input samples: m/s² or standard gravity."""


@dataclass(frozen=True, eq=False)
class Record:
    """An acceleration record, as read by :func:`read_record`.

    The arrays are read-only. Records compare by identity (arrays have no
    single truth value); compare ``sha256`` to tell whether two came from the
    same bytes.

    Attributes
    ----------
    samples : numpy.ndarray
        Acceleration [m/s²], float64, 1-D (converted from g when
        ``units == "g"``).
    fs_hz : float
        Sampling rate [Hz].
    format : str
        One of :data:`SUPPORTED_FORMATS`.
    channel : str or None
        The channel used: the csv column name, ``"group/channel"`` for tdms,
        the dataset name (id1) for uff, the column index (as a string) for a
        multichannel npy or wav; None when the file has a single unnamed one.
    sha256 : str
        Hex digest of the raw bytes as received.
    units : str
        Units of the input: ``"m/s2"`` or ``"g"``.
    speed_rpm : numpy.ndarray or None
        Per-sample carrier speed [rpm] (csv column or tdms channel
        ``speed_rpm``), same length as ``samples``.
    tacho : numpy.ndarray or None
        Per-sample tacho / keyphasor signal [as recorded] (csv column or tdms
        channel ``tacho``), same length as ``samples``.
    """

    samples: np.ndarray
    fs_hz: float
    format: str
    channel: str | None
    sha256: str
    units: str
    speed_rpm: np.ndarray | None = None
    tacho: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        """Length of the record [s]: number of samples / ``fs_hz``."""
        return self.samples.size / self.fs_hz


_READERS: dict[str, Callable[[bytes, str | None], Parsed]] = {
    "csv": read_csv,
    "npy": read_npy,
    "wav": read_wav,
    "f32le": read_f32le,
    "json": read_json,
    "uff": read_uff,
    "tdms": read_tdms,
    "hdf5": read_hdf5,
    "mat": read_mat,
    "mdf": read_mdf,
}


def read_record(
    data: bytes,
    *,
    format: str | None = None,
    filename: str | None = None,
    channel: str | None = None,
    fs_hz: float | None = None,
    units: str = "m/s2",
    max_bytes: int | None = 64 * 2**20,
    min_samples: int = 16,
) -> Record:
    """Read an acceleration record from its raw bytes.

    Parameters
    ----------
    data : bytes
        The record as received (bytes, bytearray or memoryview).
    format : str, optional
        One of :data:`SUPPORTED_FORMATS` (case-insensitive). When None it is
        told by :func:`detect_format` from ``filename``, else the content.
    filename : str, optional
        The file's name, used only to tell the format.
    channel : str, optional
        Which channel to read when the file holds several: a csv column name
        (or index), ``"group/channel"`` for tdms (a bare channel name when it
        is unique), a dataset name (id1) or index for uff, a column index for
        npy and wav. ``"0"`` is always accepted for a single-channel file.
    fs_hz : float, optional
        Sampling rate [Hz], finite, > 0 and ≤ 1e6. Required unless the file
        carries it (wav header, csv ``time_s`` column, uff abscissa increment,
        tdms ``wf_increment``, json ``"fs_hz"``); when both are given they
        must agree within a relative 1e-6 (1e-5 for uff, whose header holds
        six significant digits) and the given value is used.
    units : {"m/s2", "g"}
        Units of the samples in the file; ``"g"`` is multiplied by :data:`G0`.
    max_bytes : int or None
        Largest accepted size [bytes], checked before parsing; None for no
        limit.
    min_samples : int
        Fewest accepted samples.

    Returns
    -------
    Record
        Samples in m/s², float64, 1-D, read-only.

    Raises
    ------
    RecordError
        For every invalid input, with ``field`` one of ``"record"`` (size,
        content, anything wrong inside the file), ``"format"``, ``"fs_hz"``,
        ``"channel"``, ``"units"``, ``"time_s"``.

    Notes
    -----
    PCM wav samples are scaled by their full scale (int16 by 2**15, 24- and
    32-bit by 2**31, uint8 by 128 about 128): full scale is taken as 1 unit
    of ``units``; apply the sensor's sensitivity before uploading, or upload
    float. Float wav samples are taken as they are. Units recorded inside an
    hdf5, mat or mdf file are read and stand (``units`` may only confirm them: a
    ``"g"`` given for a file in m/s² is refused); those of tdms
    (``unit_string``) and uff (axis labels) are not read: ``units`` decides.

    Memory: beyond the bytes themselves, reading takes about the size of the
    float64 result plus one transient copy of it (text formats: the parsed
    numbers, read in chunks for csv; json holds Python floats while parsing,
    a few times the body's size).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise RecordError("record", f"the record must be bytes, got {type(data).__name__}")
    size = memoryview(data).nbytes
    if max_bytes is not None and size > max_bytes:
        raise RecordError(
            "record",
            f"the record is {size} bytes, more than the limit of "
            f"{max_bytes} bytes; send a shorter record or downsample it",
        )
    if not isinstance(data, bytes):
        data = memoryview(data).cast("B").tobytes()
    if not data:
        raise RecordError("record", "the record is empty (0 bytes); attach the file")
    if units not in SUPPORTED_UNITS:
        raise RecordError("units", f'units must be "m/s2" or "g", got {units!r}')
    given_fs = None if fs_hz is None else check_fs_value(fs_hz, "fs_hz")
    if channel is not None:
        if isinstance(channel, (int, np.integer)) and not isinstance(channel, bool):
            channel = str(int(channel))
        elif not isinstance(channel, str):
            raise RecordError("channel", f"channel must be a string, got {type(channel).__name__}")
    if format is None:
        fmt = detect_format(data, filename)
    else:
        fmt = str(format).strip().lower()
        if fmt not in SUPPORTED_FORMATS:
            raise RecordError("format", f"unknown format {format!r}; use one of {', '.join(SUPPORTED_FORMATS)}")

    parsed = _READERS[fmt](data, channel)
    samples = parsed.samples
    if samples.size < max(min_samples, 1):
        raise RecordError(
            "record",
            f"the record has {samples.size} samples, fewer than the {min_samples} needed; send a longer record",
        )
    check_finite(samples, "record", "the record")
    for name, values in (("speed_rpm", parsed.speed_rpm), ("tacho", parsed.tacho)):
        if values is None:
            continue
        if values.size != samples.size:
            raise RecordError(
                "record",
                f"the {name} signal has {values.size} values but the "
                f"record has {samples.size}; they must match sample by sample",
            )
        check_finite(values, "record", f"the {name} signal")

    if parsed.fs_hz is not None:
        file_fs = check_fs_value(parsed.fs_hz, f"the sampling rate from the {parsed.fs_source}")
        if given_fs is not None and abs(given_fs - file_fs) > parsed.fs_rtol * file_fs:
            raise RecordError(
                "fs_hz",
                f"fs_hz={given_fs:.10g} disagrees with {file_fs:.10g} Hz "
                f"from the {parsed.fs_source}; omit fs_hz or correct it",
            )
        fs = given_fs if given_fs is not None else file_fs
    elif given_fs is None:
        hint = parsed.fs_required_hint or "the file carries no sampling rate"
        raise RecordError("fs_hz", f"fs_hz is required: {hint}; pass fs_hz [Hz] in the metadata")
    else:
        fs = given_fs

    if parsed.units is not None and parsed.units != units:
        # the file names its units: they stand, unless the caller named the other one (not the default m/s2)
        if units != "m/s2":
            raise RecordError(
                "units",
                f'units="{units}" disagrees with {parsed.units} from {parsed.units_source}; omit units or correct it',
            )
        units = parsed.units
    if units == "g":
        if samples.flags.writeable and samples.flags.owndata:
            samples *= G0
        else:
            samples = samples * G0
    for array in (samples, parsed.speed_rpm, parsed.tacho):
        if array is not None:
            array.flags.writeable = False
    return Record(
        samples=samples,
        fs_hz=fs,
        format=fmt,
        channel=parsed.channel,
        sha256=hashlib.sha256(data).hexdigest(),
        units=units,
        speed_rpm=parsed.speed_rpm,
        tacho=parsed.tacho,
    )
