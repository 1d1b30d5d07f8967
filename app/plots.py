"""Server-side PNG rendering of spectra and looseness trends.

Every figure is built with matplotlib's object API (``matplotlib.figure.Figure``
attached to a ``FigureCanvasAgg``) and never touches ``pyplot``, so there is no
global figure manager and no current-figure state. That alone does not make
matplotlib thread-safe: the font objects and the mathtext parser (log-axis tick
labels are mathtext) are shared process-wide, and concurrent renders corrupt
each other or raise. So every render holds a module-level lock; the functions
may be called from any number of web-server threads (e.g. a FastAPI worker
threadpool) and run one at a time. Rendering is CPU-bound Python under the GIL,
so the lock costs little throughput. Each call returns the PNG bytes of one
figure of exactly ``width_px`` × ``height_px`` pixels.

The module has no web imports; the API layer decides how to serve the bytes.
"""

from __future__ import annotations

import functools
import io
import math
import numbers
import threading
from datetime import datetime, timezone
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from matplotlib import dates as mdates
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

__all__ = [
    "LINE_COLOURS",
    "NEUTRAL_COLOUR",
    "STATE_COLOURS",
    "render_spectrum_png",
    "render_trend_png",
]

#: Colour of the marker lines per kind of kinematic line.
LINE_COLOURS: dict[str, str] = {
    "carrier_harmonic": "tab:red",
    "planet_pass": "tab:blue",
    "mesh": "tab:green",
    "mesh_sideband": "tab:purple",
}

#: Colour of marker lines of any other kind.
NEUTRAL_COLOUR = "tab:gray"

#: Marker colour per diagnosis state (``None`` and unknown states are grey).
STATE_COLOURS: dict[str | None, str] = {
    "normal": "tab:green",
    "watch": "tab:orange",
    "alarm": "tab:red",
    None: "tab:gray",
}

_SPECTRUM_COLOUR = "black"
_MAX_LABELS = 40          # more lines than this in range: label only every n-th
_LOG_FLOOR = 1e-12        # floor of the log axis, relative to the largest amplitude


#: Held while a figure is built and rendered (see the module docstring).
_RENDER_LOCK = threading.Lock()


# --------------------------------------------------------------------------- helpers


def _serialised(render):
    """Run ``render`` holding `_RENDER_LOCK`."""
    @functools.wraps(render)
    def wrapper(*args, **kwargs):
        with _RENDER_LOCK:
            return render(*args, **kwargs)
    return wrapper


def _new_figure(width_px: int, height_px: int, dpi: float) -> Figure:
    """A figure on its own Agg canvas, exactly ``width_px`` × ``height_px`` pixels."""
    for name, value in (("width_px", width_px), ("height_px", height_px)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if isinstance(dpi, bool) or not isinstance(dpi, numbers.Real) or not (math.isfinite(dpi) and dpi > 0):
        raise ValueError(f"dpi must be a positive number, got {dpi!r}")
    width_px, height_px, dpi = int(width_px), int(height_px), float(dpi)

    # Older matplotlib (< 3.10; pyproject allows 3.8) truncates figsize × dpi to
    # whole pixels, so px / dpi × dpi can come out one pixel short (e.g. 402 px
    # at 100 dpi); nudge the size up by ulps until it does not.
    def inches(px: int) -> float:
        size = px / dpi
        while int(size * dpi) < px:
            size = math.nextafter(size, math.inf)
        return size

    fig = Figure(figsize=(inches(width_px), inches(height_px)), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _png_bytes(fig: Figure) -> bytes:
    """Tight layout, then the PNG bytes of the figure at its own size."""
    # One explicit tight_layout rather than a layout engine: the engine would
    # lay out (and dry-run draw) the figure twice per savefig.
    fig.tight_layout()
    buf = io.BytesIO()
    # dpi and the whole-figure bbox given explicitly, so a site matplotlibrc
    # (savefig.dpi, savefig.bbox: tight) cannot change the pixel size.
    fig.savefig(buf, format="png", dpi=fig.dpi, bbox_inches=Bbox.from_bounds(0.0, 0.0, *fig.get_size_inches()))
    return buf.getvalue()


def _as_utc(value: datetime | str) -> datetime:
    """A timezone-aware datetime from a datetime or an ISO 8601 string; naive times are taken as UTC."""
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value)
        except ValueError as exc:
            raise ValueError(f"measured_at is not an ISO 8601 time: {value!r}") from exc
    if not isinstance(value, datetime):
        raise ValueError(f"measured_at must be a datetime or an ISO 8601 string, got {type(value).__name__}")
    if value.tzinfo is None or value.utcoffset() is None:
        value = value.replace(tzinfo=timezone.utc)
    return value.astimezone(timezone.utc)


def _finite_float(value: Any) -> float | None:
    if value is None:
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


# --------------------------------------------------------------------------- spectrum


@_serialised
def render_spectrum_png(
    frequency_hz: Sequence[float] | np.ndarray,
    amplitude: Sequence[float] | np.ndarray,
    lines: Iterable[Mapping[str, Any]] | None,
    *,
    title: str,
    amplitude_label: str = "amplitude [m/s²]",
    log_amplitude: bool = True,
    width_px: int = 1200,
    height_px: int = 600,
    dpi: float = 100,
) -> bytes:
    """Render an amplitude (or envelope) spectrum with marked kinematic lines as PNG.

    Parameters
    ----------
    frequency_hz : array_like, shape (n,)
        Frequencies of the spectrum bins [Hz].
    amplitude : array_like, shape (n,)
        Amplitude of each bin, in the unit named by `amplitude_label`
        (by default acceleration [m/s²] of a ring-gear accelerometer).
        Non-finite values are not drawn. With `log_amplitude`, values are
        clipped from below to 1e-12 × the largest finite amplitude, so zeros
        and negatives do not break the log axis.
    lines : list of dict or None
        Lines to mark, each ``{"kind": str, "order": int, "hz": float,
        "label": str}``; ``hz`` is the line frequency [Hz], ``kind`` one of
        ``"carrier_harmonic"``, ``"planet_pass"``, ``"mesh"``,
        ``"mesh_sideband"`` (colours in `LINE_COLOURS`; any other kind is
        drawn in `NEUTRAL_COLOUR`). Each line inside the plotted frequency
        range gets a thin dashed vertical line, a legend entry per kind and its
        ``label`` as rotated text at the top; lines outside the range (or with
        a non-finite ``hz``) are skipped. With more than 40 lines in range only
        every n-th is labelled, all are drawn.
    title : str
        Figure title.
    amplitude_label : str, optional
        Y-axis label, with its unit.
    log_amplitude : bool, optional
        Logarithmic amplitude axis (default) or linear.
    width_px, height_px : int, optional
        Size of the PNG [pixels].
    dpi : float, optional
        Resolution [dots per inch]; sets the size of text and lines relative
        to the pixel size.

    Returns
    -------
    bytes
        The PNG file.

    Raises
    ------
    ValueError
        If `frequency_hz` and `amplitude` are not 1-D or differ in length, or
        the size or resolution is not positive.
    """
    freq = np.asarray(frequency_hz, dtype=float)
    amp = np.asarray(amplitude, dtype=float)
    if freq.ndim != 1 or amp.ndim != 1:
        raise ValueError(f"frequency_hz and amplitude must be 1-D, got shapes {freq.shape} and {amp.shape}")
    if freq.shape != amp.shape:
        raise ValueError(f"frequency_hz and amplitude differ in length: {freq.size} != {amp.size}")

    fig = _new_figure(width_px, height_px, dpi)
    ax = fig.add_subplot()

    finite = np.isfinite(freq) & np.isfinite(amp)
    if log_amplitude:
        positive_max = np.max(amp[finite]) if finite.any() else 0.0
        if positive_max > 0.0:
            y = np.where(finite, np.maximum(amp, _LOG_FLOOR * positive_max), np.nan)
        else:                                   # nothing positive to put on a log axis
            y = np.full_like(amp, np.nan)
            finite = np.zeros_like(finite)
        ax.set_yscale("log")
    else:
        y = np.where(finite, amp, np.nan)

    if finite.any():
        ax.plot(freq, y, color=_SPECTRUM_COLOUR, linewidth=0.8)
        f_lo, f_hi = float(np.min(freq[finite])), float(np.max(freq[finite]))
        if f_hi > f_lo:
            ax.set_xlim(f_lo, f_hi)
    else:
        f_lo, f_hi = math.nan, math.nan
        ax.set_xlim(0.0, 1.0)
        ax.set_ylim(*((1e-3, 1.0) if log_amplitude else (0.0, 1.0)))

    # Lines in the plotted range, in frequency order, drawn per kind.
    in_range: list[tuple[float, str, str]] = []
    for line in lines or ():
        hz = _finite_float(line.get("hz"))
        if hz is None or not (f_lo <= hz <= f_hi):
            continue
        kind = str(line.get("kind", ""))
        label = line.get("label")
        if label is None:
            label = f"{line.get('order', '')} {kind}".strip()
        in_range.append((hz, kind, str(label)))
    in_range.sort(key=lambda item: item[0])

    every = max(1, math.ceil(len(in_range) / _MAX_LABELS))
    text_transform = ax.get_xaxis_transform()           # x in data, y in axes fraction
    seen_kinds: set[str] = set()
    for i, (hz, kind, label) in enumerate(in_range):
        colour = LINE_COLOURS.get(kind, NEUTRAL_COLOUR)
        legend = None
        if kind not in seen_kinds:
            seen_kinds.add(kind)
            legend = kind.replace("_", " ") if kind else "other"
        ax.axvline(hz, color=colour, linestyle="--", linewidth=0.7, alpha=0.9, label=legend)
        if i % every == 0 and label:
            ax.text(hz, 0.98, label, transform=text_transform, rotation=90, ha="right", va="top",
                    fontsize=7, color=colour, clip_on=True)

    if seen_kinds:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(amplitude_label)
    ax.set_title(title)
    ax.grid(True, which="major", linewidth=0.3, alpha=0.5)
    return _png_bytes(fig)


# --------------------------------------------------------------------------- trend


@_serialised
def render_trend_png(
    points: Iterable[Mapping[str, Any]],
    *,
    asset_id: str,
    watch_percent: float = 20.0,
    alarm_percent: float = 50.0,
    width_px: int = 1200,
    height_px: int = 500,
    dpi: float = 100,
) -> bytes:
    """Render the outer-ring looseness trend of one asset as PNG.

    Parameters
    ----------
    points : list of dict
        Diagnoses in any order, each ``{"measured_at": datetime | str,
        "degree_percent": float | None, "interval_percent": [lo, hi] | None,
        "state": "normal" | "watch" | "alarm" | None}``. ``measured_at`` is a
        timezone-aware datetime or an ISO 8601 string (naive times are taken
        as UTC); ``degree_percent`` is the looseness degree [%] and
        ``interval_percent`` its interval [%], drawn as asymmetric error bars.
        Points are sorted by time; points whose degree is None (or not finite)
        are skipped. Marker colours follow `STATE_COLOURS`.
    asset_id : str
        Asset named in the title.
    watch_percent, alarm_percent : float, optional
        Looseness degrees [%] of the watch and alarm thresholds, drawn as
        dashed horizontal lines.
    width_px, height_px : int, optional
        Size of the PNG [pixels].
    dpi : float, optional
        Resolution [dots per inch].

    Returns
    -------
    bytes
        The PNG file. The x axis shows time in UTC, the y axis the looseness
        degree 0–100 %. Without plottable points the plot is empty and says
        "no diagnoses yet".

    Raises
    ------
    ValueError
        If a ``measured_at`` cannot be read, a threshold is not finite, or the
        size or resolution is not positive.
    """
    thresholds = []
    for name, value in (("watch_percent", watch_percent), ("alarm_percent", alarm_percent)):
        v = _finite_float(value)
        if v is None:
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        thresholds.append(v)
    watch, alarm = thresholds

    rows = []
    for p in points:
        degree = _finite_float(p.get("degree_percent"))
        if degree is None:
            continue
        t = _as_utc(p.get("measured_at"))
        lo, hi = degree, degree
        interval = p.get("interval_percent")
        if interval is not None:
            if len(interval) != 2:
                raise ValueError(f"interval_percent must be [lo, hi], got {interval!r}")
            lo_v, hi_v = _finite_float(interval[0]), _finite_float(interval[1])
            lo = lo_v if lo_v is not None else degree
            hi = hi_v if hi_v is not None else degree
        state = p.get("state")
        rows.append((t, degree, lo, hi, state if state in STATE_COLOURS else None))
    rows.sort(key=lambda r: r[0])

    fig = _new_figure(width_px, height_px, dpi)
    ax = fig.add_subplot()

    if rows:
        x = mdates.date2num([r[0] for r in rows])
        deg = np.array([r[1] for r in rows])
        lo = np.array([r[2] for r in rows])
        hi = np.array([r[3] for r in rows])
        yerr = np.vstack([np.clip(deg - lo, 0.0, None), np.clip(hi - deg, 0.0, None)])
        ax.errorbar(x, deg, yerr=yerr, fmt="none", ecolor="0.55", elinewidth=1.0, capsize=3, zorder=2)
        ax.plot(x, deg, color="0.35", linewidth=1.0, zorder=3)
        states = [r[4] for r in rows]
        for state in ("normal", "watch", "alarm", None):
            mask = np.array([s == state for s in states])
            if mask.any():
                ax.plot(x[mask], deg[mask], linestyle="none", marker="o", markersize=6,
                        color=STATE_COLOURS[state], markeredgecolor="black", markeredgewidth=0.5,
                        zorder=4, clip_on=False, label=state if state is not None else "no state")
        locator = mdates.AutoDateLocator(tz=timezone.utc)
        ax.xaxis.set_major_locator(locator)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator, tz=timezone.utc))
        if len(rows) == 1:                      # give a lone point some room either side
            ax.set_xlim(x[0] - 1.0, x[0] + 1.0)
        ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
        ax.set_xlabel("measured at (UTC)")
    else:
        ax.set_xticks([])
        ax.text(0.5, 0.5, "no diagnoses yet", transform=ax.transAxes, ha="center", va="center",
                fontsize=14, color="0.4", zorder=5,
                bbox={"facecolor": "white", "edgecolor": "none", "pad": 4.0})

    label_transform = ax.get_yaxis_transform()          # x in axes fraction, y in data
    for name, level, colour in (("watch", watch, STATE_COLOURS["watch"]), ("alarm", alarm, STATE_COLOURS["alarm"])):
        ax.axhline(level, color=colour, linestyle="--", linewidth=1.0, zorder=1)
        ax.text(0.995, level, name, transform=label_transform, ha="right", va="bottom",
                fontsize=8, color=colour, clip_on=True)

    ax.set_ylim(0.0, 100.0)
    ax.set_ylabel("looseness degree [%]")
    ax.set_title(f"{asset_id}: outer-ring looseness trend")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return _png_bytes(fig)
