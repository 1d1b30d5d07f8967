"""HDF5 files and MATLAB ``.mat`` files (v5 through scipy.io, v7.3 through h5py): a DAQ's export of named
channels, its sampling rate and units from the file's own metadata where it carries them.

A channel is a numeric 1-D array (an N×1 or 1×N matrix counts): an HDF5 dataset by its path (``group/name``,
or its bare name when unique), a MATLAB variable by its name. ``time_s``, ``speed_rpm`` and ``tacho`` are read
beside it, as in a csv. The sampling rate comes from, in this order: the channel's attribute (HDF5) or a
scalar variable (MATLAB) named ``fs_hz``, ``fs``, ``sample_rate`` or ``sampling_rate`` [Hz]; a sample interval
``wf_increment``, ``dt`` or ``sample_interval`` [s]; a ``time_s`` array beside the channel. The units come from
the channel's ``units`` (or ``unit``) attribute, or a MATLAB string variable ``<channel>_units`` or ``units``:
``m/s^2`` (and its spellings) or ``g``; another unit is refused, naming it. Nothing is executed: HDF5 holds
data, and scipy reads MATLAB v5 objects as plain arrays.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .checks import AUX_NAMES, SPEED_COLUMN, TACHO_COLUMN, TIME_COLUMN, Parsed, RecordError, not_valid, snap_rate

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
MAT5_LEAD, MAT73_LEAD = b"MATLAB 5.0 MAT-file", b"MATLAB 7.3 MAT-file"
RATE_NAMES = ("fs_hz", "fs", "sample_rate", "sampling_rate")
INTERVAL_NAMES = ("wf_increment", "dt", "sample_interval")
#: how a file may spell the two accepted units
UNIT_SPELLINGS = {
    "m/s2": ("m/s^2", "m/s2", "m/s²", "m s-2", "m s^-2", "m.s-2", "m·s⁻²", "ms-2", "m/s/s"),
    "g": ("g", "gn", "g0", "g_n"),
}


def file_units(text: Any, where: str) -> str | None:
    """The accepted unit a file names (``m/s2`` or ``g``), None when it names none; a RecordError for another."""
    if text is None:
        return None
    if isinstance(text, bytes | np.bytes_):
        text = text.decode("utf-8", "replace")
    value = str(text).strip()
    if not value:
        return None
    for unit, spellings in UNIT_SPELLINGS.items():
        if value.lower() in {s.lower() for s in spellings}:
            return unit
    raise RecordError(
        "units", f"{where} is in {value!r}; an acceleration in m/s² or g is needed (convert it, or name its units)"
    )


def _vector(array: np.ndarray) -> np.ndarray | None:
    """A numeric array as a 1-D vector (N, N×1, 1×N), or None."""
    if array.dtype.kind not in "iuf" or array.ndim > 2:
        return None
    if array.ndim == 2 and 1 not in array.shape:
        return None
    flat = np.asarray(array, dtype=np.float64).reshape(-1)
    return flat if flat.size > 1 else None


def _scalar(value: Any) -> float | None:
    array = np.asarray(value)
    if array.dtype.kind in "iuf" and array.size == 1:
        number = float(array.reshape(-1)[0])
        return number if math.isfinite(number) else None
    return None


def _choose(fmt: str, channels: Mapping[str, Any], channel: str | None) -> str:
    signals = [name for name in channels if name.rsplit("/", 1)[-1].strip().lower() not in AUX_NAMES]
    listing = ", ".join(repr(n) for n in signals)
    if not signals:
        raise RecordError("record", f"the {fmt} file holds no numeric 1-D channel besides time_s / speed_rpm / tacho")
    if channel is None or channel == "0" and len(signals) == 1:
        if len(signals) > 1:
            raise RecordError("channel", f"the {fmt} file holds {len(signals)} channels ({listing}); pass channel")
        return signals[0]
    if channel in signals:
        return channel
    bare = [n for n in signals if n.rsplit("/", 1)[-1] == channel]
    if len(bare) == 1:
        return bare[0]
    why = "is ambiguous" if bare else "is not a numeric 1-D channel of the file"
    raise RecordError("channel", f"channel {channel!r} {why}; the channels are {listing}")


def _rate(fmt: str, values: dict[str, Any], where: str) -> float | None:
    """The sampling rate [Hz] a rate or an interval among ``values`` gives, or None."""
    for name in RATE_NAMES:
        if name in values:
            fs = _scalar(values[name])
            if fs is None or fs <= 0:
                raise RecordError("record", f"{where} {name} is {values[name]!r}; it must be a rate > 0 [Hz]")
            return snap_rate(fs, 1e-9)
    for name in INTERVAL_NAMES:
        if name in values:
            dt = _scalar(values[name])
            if dt is None or dt <= 0:
                raise RecordError("record", f"{where} {name} is {values[name]!r}; it must be an interval > 0 [s]")
            return snap_rate(1.0 / dt, 1e-9)
    return None


def _parsed(
    fmt: str,
    channels: dict[str, np.ndarray],
    channel: str | None,
    metadata: dict[str, dict[str, Any]],
    units_of: Any,
) -> Parsed:
    """The chosen channel with its rate, units and the auxiliary arrays beside it (same group or file)."""
    name = _choose(fmt, channels, channel)
    samples = channels[name]
    group = name.rsplit("/", 1)[0] if "/" in name else ""
    beside = {
        n.rsplit("/", 1)[-1].strip().lower(): a
        for n, a in channels.items()
        if (n.rsplit("/", 1)[0] if "/" in n else "") == group and a.size == samples.size
    }
    where = f"{fmt} channel {name!r}:"
    fs = _rate(fmt, metadata.get(name, {}), where) or _rate(fmt, metadata.get(group, {}), where)
    source = f"{fmt} file's rate ({name!r})"
    fs_rtol = 1e-9
    if fs is None and TIME_COLUMN in beside:
        steps = np.diff(beside[TIME_COLUMN])
        if steps.size and np.all(steps > 0) and np.ptp(steps) <= 1e-6 * np.median(steps):
            fs, source, fs_rtol = snap_rate(1.0 / float(np.median(steps)), 1e-6), f"time_s array beside {name!r}", 1e-6
        elif steps.size:
            raise RecordError("time_s", f"the {fmt} file's time_s beside {name!r} is not uniformly increasing")
    return Parsed(
        samples,
        channel=name,
        fs_hz=fs,
        fs_source=source,
        fs_rtol=fs_rtol,
        fs_required_hint=f"the {fmt} file carries no fs_hz, dt or time_s for {name!r}",
        speed_rpm=beside.get(SPEED_COLUMN),
        tacho=beside.get(TACHO_COLUMN),
        units=units_of(name),
        units_source=f"the {fmt} file",
    )


# ---------------------------------------------------------------- HDF5 (and MATLAB v7.3, which is HDF5)
def _h5_text(dataset: Any) -> str | None:
    """A MATLAB v7.3 char array (uint16 codes) or an HDF5 string dataset as text, else None."""
    klass = dataset.attrs.get("MATLAB_class")
    klass = klass.decode() if isinstance(klass, bytes) else klass
    if klass == "char":
        return "".join(chr(int(c)) for c in np.asarray(dataset[()]).reshape(-1))
    if dataset.dtype.kind not in "SOU":
        return None  # numbers: read once, as a channel or a scalar
    value = dataset[()]
    if isinstance(value, bytes | str):
        return value.decode() if isinstance(value, bytes) else value
    return None


def _read_h5(fmt: str, data: bytes, channel: str | None) -> Parsed:
    import h5py

    try:
        handle = h5py.File(io.BytesIO(data), "r")
    except Exception as exc:  # noqa: BLE001 - any failure to open is a file that is not valid
        raise not_valid(fmt, f"{type(exc).__name__}: {str(exc)[:200]}") from None
    channels: dict[str, np.ndarray] = {}
    metadata: dict[str, dict[str, Any]] = {}
    units: dict[str, Any] = {}
    texts: dict[str, str] = {}
    with handle:
        try:
            items: list[tuple[str, Any]] = []
            handle.visititems(lambda path, obj: items.append((path, obj)))
            for path, obj in items:
                if path.startswith("#refs#"):  # MATLAB's hidden references
                    continue
                attrs = {str(k): v for k, v in obj.attrs.items()}
                metadata[path] = attrs
                if not isinstance(obj, h5py.Dataset):
                    continue
                text = _h5_text(obj) if obj.dtype.kind in "uiSOU" and obj.size < 4096 else None
                if text is not None:
                    texts[path] = text
                    continue
                if obj.ndim == 0 or obj.size == 1:
                    metadata.setdefault(path.rsplit("/", 1)[0] if "/" in path else "", {})[path.rsplit("/", 1)[-1]] = (
                        obj[()]
                    )
                    continue
                vector = _vector(np.asarray(obj[()]))
                if vector is not None:
                    channels[path] = vector
                    units[path] = attrs.get("units", attrs.get("unit"))
        except RecordError:
            raise
        except Exception as exc:  # noqa: BLE001
            raise not_valid(fmt, f"{type(exc).__name__}: {str(exc)[:200]}") from None

    def units_of(name: str) -> str | None:
        given = units.get(name)
        if given is None:  # a MATLAB string variable <channel>_units or units
            given = texts.get(f"{name}_units", texts.get("units"))
        return file_units(given, f"the {fmt} channel {name!r}")

    return _parsed(fmt, channels, channel, metadata, units_of)


def read_hdf5(data: bytes, channel: str | None) -> Parsed:
    if not data.startswith(HDF5_SIGNATURE):
        raise not_valid("hdf5", "no HDF5 signature at its start", data)
    return _read_h5("hdf5", data, channel)


# ---------------------------------------------------------------- MATLAB
def read_mat(data: bytes, channel: str | None) -> Parsed:
    if data.startswith(MAT73_LEAD):
        return _read_h5("mat", data, channel)
    if not data.startswith(MAT5_LEAD):
        raise not_valid("mat", "no MATLAB 5.0 or 7.3 MAT-file header at its start", data)
    from scipy.io import loadmat

    try:
        variables = loadmat(io.BytesIO(data), squeeze_me=True, chars_as_strings=True)
    except Exception as exc:  # noqa: BLE001
        raise not_valid("mat", f"{type(exc).__name__}: {str(exc)[:200]}") from None
    variables = {k: v for k, v in variables.items() if not k.startswith("__")}
    channels = {}
    for name, value in variables.items():
        array = np.asarray(value)
        vector = _vector(array) if array.dtype.kind in "iuf" else None
        if vector is not None:
            channels[name] = vector
    texts = {k: str(v) for k, v in variables.items() if isinstance(v, str)}

    def units_of(name: str) -> str | None:
        return file_units(texts.get(f"{name}_units", texts.get("units")), f"the mat channel {name!r}")

    scalars = {k: v for k, v in variables.items() if _scalar(v) is not None}
    return _parsed("mat", channels, channel, {"": scalars}, units_of)
