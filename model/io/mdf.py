"""ASAM MDF 4 (and 3) files, the measurement format of automotive and drivetrain DAQs, read with asammdf (the
``daq`` extra).

Only the chosen channel and its group's speed, tacho and time channels are decoded. A channel is a numeric 1-D
signal of any channel group, chosen by its name (``group/name`` with the group's
index when a name repeats). The sampling rate comes from the group's master (time) channel, which must step
uniformly; the units from the channel's own unit (``m/s^2`` and its spellings, or ``g``; another is refused,
naming it). ``speed_rpm`` and ``tacho`` channels of the same length are read beside it, as in a csv. Nothing
is executed: an MDF file holds data blocks, and asammdf decodes them as arrays.
"""

from __future__ import annotations

import contextlib
import gc
import io
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from .checks import AUX_NAMES, Parsed, RecordError, not_valid
from .hdf import _choose, _parsed, _vector, file_units

MDF_SIGNATURE = b"MDF     "
#: the steps of a master channel may differ by this fraction of their median and still be one rate
UNIFORM_RTOL = 1e-6
#: the most samples a channel may hold (the service's default PLANETSCOPE_MAX_SAMPLES): a compressed block
#: of a few MB can decode to GB, so the count is checked from the block headers before anything is decoded
MAX_SAMPLES = 32 * 2**20
#: and its channel group (every channel of it is decoded together) at most this many bytes
MAX_GROUP_BYTES = 512 * 2**20


@contextlib.contextmanager
def _quiet_partial_close() -> Iterator[None]:
    """asammdf's MDF4 closes itself in ``__del__``; when its constructor failed half-way (a truncated file) that
    close raises AttributeError as the half-built object goes, an "exception ignored" on stderr that says
    nothing to the sender. It is dropped while the file is read; any other unraisable goes on as before."""
    previous = sys.unraisablehook

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, AttributeError) and "asammdf" in repr(
            getattr(unraisable.exc_traceback, "tb_frame", None)
        ) + repr(unraisable.object):
            return
        previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


def read_mdf(data: bytes, channel: str | None) -> Parsed:
    if not data.startswith(MDF_SIGNATURE):
        raise not_valid("mdf", "no MDF signature ('MDF     ') at its start", data)
    try:
        from asammdf import MDF
    except ImportError:
        raise RecordError(
            "format", "MDF files are read with the daq extra (pip install 'planetscope[daq]'); it is not installed"
        ) from None
    channels: dict[str, np.ndarray] = {}
    metadata: dict[str, dict[str, Any]] = {}
    units: dict[str, Any] = {}
    problem: str | None = None
    chosen: str | None = None
    with _quiet_partial_close():
        try:
            mdf = MDF(io.BytesIO(data))
        except Exception as exc:  # noqa: BLE001 - any failure to open is a file that is not valid
            problem = f"{type(exc).__name__}: {str(exc)[:200]}"
        else:
            try:
                # the channels by name, from the file's blocks (nothing decoded yet)
                found: list[tuple[str, int, int]] = []
                groups: list[Any] = list(mdf.groups)
                for group_index, group in enumerate(groups):
                    master = mdf.masters_db.get(group_index)
                    found += [(ch.name, group_index, i) for i, ch in enumerate(group.channels) if i != master]
                counts: dict[str, int] = {}
                for name, _, _ in found:
                    counts[name] = counts.get(name, 0) + 1
                where = {(n if counts[n] == 1 else f"{g}/{n}"): (n, g, i) for n, g, i in found}
                chosen = _choose("mdf", dict.fromkeys(where), channel)
                group_of = where[chosen][1]
                # the chosen channel and the speed, tacho and time channels of its group: decoded, nothing else
                wanted = [chosen] + [
                    k
                    for k, (n, g, _) in where.items()
                    if g == group_of and k != chosen and n.strip().lower() in AUX_NAMES
                ]
                block = groups[group_of].channel_group
                cycles = int(getattr(block, "cycles_nr", 0) or 0)
                width = int(getattr(block, "samples_byte_nr", 0) or 0) + int(
                    getattr(block, "invalidation_bytes_nr", 0) or 0
                )
                if cycles > MAX_SAMPLES or cycles * width > MAX_GROUP_BYTES:
                    raise RecordError(
                        "record",
                        f"the mdf channel {chosen!r} holds {cycles} samples in a group of {cycles * width} bytes "
                        f"decoded; at most {MAX_SAMPLES} samples and {MAX_GROUP_BYTES // 2**20} MiB are read "
                        "(export the accelerometer's channel group alone, or a shorter span)",
                    )
                for key in wanted:
                    name, group_index, index = where[key]
                    signal = mdf.get(name, group=group_index, index=index, raw=False)
                    vector = _vector(np.asarray(signal.samples)) if np.ndim(signal.samples) == 1 else None
                    if vector is None:
                        continue
                    channels[key] = vector
                    units[key] = signal.unit or None
                    steps = np.diff(np.asarray(signal.timestamps, dtype=np.float64))
                    if steps.size and np.all(steps > 0):
                        median = float(np.median(steps))
                        uniform = np.ptp(steps) <= UNIFORM_RTOL * median
                        metadata[key] = {"fs_hz": 1.0 / median} if uniform else {"__nonuniform__": True}
            except RecordError:
                raise
            except Exception as exc:  # noqa: BLE001
                problem = f"{type(exc).__name__}: {str(exc)[:200]}"
            finally:
                mdf.close()
        if problem is not None:
            # the half-built reader sits in a reference cycle: collected now, inside the quiet window, its
            # finaliser cannot run later at a random collection (one inside another ast.parse corrupts CPython
            # 3.11's AST recursion counter: "AST constructor recursion depth mismatch")
            gc.collect()
    if problem is not None:
        raise not_valid("mdf", problem)

    def units_of(name: str) -> str | None:
        return file_units(units.get(name), f"the mdf channel {name!r}")

    parsed = _parsed("mdf", channels, channel, {k: v for k, v in metadata.items() if "fs_hz" in v}, units_of)
    if metadata.get(parsed.channel or "", {}).get("__nonuniform__"):
        raise RecordError(
            "time_s", f"the mdf channel {parsed.channel!r} is not sampled uniformly (its master channel's steps vary)"
        )
    return parsed
