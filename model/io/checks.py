"""What every record reader shares: the error type, the parsed result, and the checks of rates, values and channels."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import RecordError
from .sniff import SNIFF_BYTES, sniff

MAX_FS_HZ = 1e6
"""Largest accepted sampling rate [Hz]."""

FS_RTOL = 1e-6
"""Relative tolerance between a given ``fs_hz`` and the rate the file carries."""

TIME_STEP_RTOL = 1e-3
"""Largest relative deviation of a time step from the median step, beyond the time column's own resolution."""

# Column / channel names that are not acceleration channels.
TIME_COLUMN, SPEED_COLUMN, TACHO_COLUMN = "time_s", "speed_rpm", "tacho"
AUX_NAMES = (TIME_COLUMN, SPEED_COLUMN, TACHO_COLUMN)


@dataclass
class Parsed:
    """What a format reader found, before the common checks."""

    samples: np.ndarray
    channel: str | None = None
    fs_hz: float | None = None  # rate the file carries [Hz], if any
    fs_source: str = ""  # where it came from, for messages
    fs_rtol: float = FS_RTOL  # agreement tolerance with a given fs_hz
    fs_required_hint: str = ""  # how to supply fs when the file does not
    speed_rpm: np.ndarray | None = None
    tacho: np.ndarray | None = None
    units: str | None = None  # the units the file names ("m/s2" or "g"), if it names them
    units_source: str = ""  # where they came from, for messages


def not_valid(fmt: str, reason: str, data: bytes | None = None) -> RecordError:
    """The error for content that is not a valid ``fmt`` file."""
    hint = ""
    if data is not None:
        seen = sniff(data[:SNIFF_BYTES])
        if seen is not None and seen != fmt:
            hint = f"; the content looks like {seen} — pass format={seen} or give the file its proper name"
    return RecordError("record", f"the file is not a valid {fmt} file: {reason}{hint}")


def check_fs_value(value: object, source: str) -> float:
    """A sampling rate as a float in (0, MAX_FS_HZ], else RecordError("fs_hz")."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise RecordError("fs_hz", f"{source} must be a number [Hz], got {value!r}")
    fs = float(value)
    if not math.isfinite(fs) or fs <= 0:
        raise RecordError("fs_hz", f"{source} must be a finite number > 0 [Hz], got {value!r}")
    if fs > MAX_FS_HZ:
        raise RecordError("fs_hz", f"{source} is {fs:g} Hz, above the limit of {MAX_FS_HZ:g} Hz; downsample the record")
    return fs


def snap_rate(fs: float, rtol: float) -> float:
    """``fs`` rounded to a whole number of hertz when it is that within ``rtol``."""
    whole = float(round(fs))
    if whole > 0 and abs(fs - whole) <= rtol * fs:
        return whole
    return fs


def first_bad(values: np.ndarray) -> tuple[int, int]:
    """Number of non-finite values and the index of the first (-1 if none)."""
    finite = np.isfinite(values)
    bad = finite.size - int(np.count_nonzero(finite))
    first = int(np.argmin(finite)) if bad else -1
    return bad, first


def check_finite(values: np.ndarray, field: str, what: str) -> None:
    bad, first = first_bad(values)
    if bad:
        raise RecordError(
            field,
            f"{what} has {bad} NaN or infinite value(s), the first at index "
            f"{first}; remove or interpolate them before uploading",
        )


#: Most decimals a printed time value is read with (finer values are taken at float precision).
_MAX_DECIMALS = 12


def _printed_decimals(t: np.ndarray) -> np.ndarray:
    """The fewest decimals that reproduce each value, as it was printed (0..12; 13: more) [-]."""
    decimals = np.full(t.shape, _MAX_DECIMALS + 1)
    undecided = np.ones(t.shape, dtype=bool)
    for d in range(_MAX_DECIMALS + 1):
        scaled = t[undecided] * 10.0**d
        exact = np.abs(scaled - np.rint(scaled)) <= np.maximum(1e-7, 8 * np.finfo(float).eps * np.abs(scaled))
        exact &= np.abs(scaled) < 1e15
        index = np.flatnonzero(undecided)[exact]
        decimals[index] = d
        undecided[index] = False
        if not undecided.any():
            break
    return decimals


def time_resolution(t: np.ndarray) -> tuple[np.ndarray, str]:
    """How finely each value of a time column is known [s], and that precision in words.

    A column printed with a fixed number of decimals (``%.6f``) is known to
    10^−D, one printed with a fixed number of significant digits (``%.7g``,
    float32's precision) to 10^(⌊log10 |t|⌋ − S + 1); D and S are the most
    decimals and significant digits any value shows (a value that ends in
    zeros shows fewer), and the coarser of the two holds at each value.
    Where the values carry no more digits than float32 does (S ≤ 9, or they
    are float32 numbers), float32's own rounding, one ulp, is added.
    """
    a = np.abs(t)
    decimals = _printed_decimals(t)
    magnitude = np.floor(np.log10(np.where(a > 0, a, 1.0)))
    significant = np.where(a > 0, decimals + magnitude + 1, 0)
    d_max = int(decimals.max())
    s_max = int(min(significant.max(), 17))
    resolution = np.maximum(10.0**-d_max, np.where(a > 0, 10.0 ** (magnitude - s_max + 1), 0.0))
    float32_like = s_max <= 9 or bool(np.all(np.abs(t - t.astype(np.float32).astype(np.float64)) <= 1e-9 * a))
    words = (
        f"{d_max} decimals" if d_max <= _MAX_DECIMALS else "full float precision"
    ) + f", {s_max} significant digits"
    if float32_like:
        resolution = resolution + np.spacing(a.astype(np.float32)).astype(np.float64)
        words += ", float32 rounding"
    return resolution, words


def uniform_rate(t: np.ndarray, field: str, what: str) -> tuple[float, float]:
    """Sampling rate [Hz] of a uniformly spaced time axis ``t`` [s], and its relative uncertainty [-].

    The rate is (n − 1) / (t[-1] − t[0]), the mean over the whole axis. Each
    step may deviate from the mean step by the rounding of its two ends
    (:func:`time_resolution`: the printed digits, float32) plus
    :data:`TIME_STEP_RTOL` of the step; more is a gap or jitter, refused with
    the column's own resolution in the message.
    """
    check_finite(t, field, what)
    if t.size < 2:
        raise RecordError(field, f"{what} needs at least 2 values to give a sampling rate")
    steps = np.diff(t)
    median = float(np.median(steps))
    if not median > 0:
        raise RecordError(field, f"{what} must increase (median step {median:g} s); sort the rows by time")
    span = float(t[-1] - t[0])
    mean_step = span / (t.size - 1)
    resolution, words = time_resolution(t)
    allowed = 0.5 * (resolution[:-1] + resolution[1:]) * (1 + 1e-6) + TIME_STEP_RTOL * mean_step
    excess = np.abs(steps - mean_step) - allowed
    worst = int(np.argmax(excess))
    if span <= 0 or excess[worst] > 0:
        off = abs(float(steps[worst]) - mean_step)
        raise RecordError(
            field,
            f"{what} is not uniformly spaced: the step from index {worst} to {worst + 1} "
            f"(t = {t[worst]:.9g} s) is {steps[worst]:.9g} s, {off:.3g} s ({100 * off / mean_step:.3g} %) off "
            f"the mean step {mean_step:.9g} s; the column is written with {words}, which lets a step "
            f"deviate by at most {allowed[worst]:.3g} s there: this is a gap or jitter in the record. "
            f"Resample the record to a uniform rate, or drop the column and pass fs_hz",
        )
    uncertainty = float(resolution[0] + resolution[-1]) / span
    return (t.size - 1) / span, uncertainty


def channel_index(n_channels: int, channel: str | None, fmt: str, names: str = "channels") -> int:
    """Index of the chosen channel among ``n_channels`` unnamed ones."""
    if channel is None:
        if n_channels == 1:
            return 0
        raise RecordError(
            "channel", f"the {fmt} record has {n_channels} {names}; pass channel= an index 0..{n_channels - 1}"
        )
    text = channel.strip()
    if not re.fullmatch(r"\d+", text) or int(text) >= n_channels:
        if n_channels == 1:
            raise RecordError(
                "channel",
                f"unknown channel {channel!r}: the {fmt} record has a "
                f'single unnamed channel; omit channel (or pass "0")',
            )
        raise RecordError(
            "channel",
            f"unknown channel {channel!r}: the {fmt} record has "
            f"{n_channels} unnamed {names}, chosen by index "
            f"0..{n_channels - 1}",
        )
    return int(text)


def require_numeric(array: np.ndarray, fmt: str, what: str = "the data") -> None:
    """Refuse anything but real integer or floating-point values."""
    kind = array.dtype.kind
    if kind in "iuf":
        return
    names = {
        "c": "complex",
        "O": "object",
        "V": "structured",
        "b": "boolean",
        "U": "text",
        "S": "bytes",
        "M": "datetime",
        "m": "timedelta",
    }
    raise not_valid(
        fmt,
        f"{what} has {names.get(kind, kind)} dtype {array.dtype}; a record "
        f"is real acceleration samples (save them as float32 or float64)",
    )
