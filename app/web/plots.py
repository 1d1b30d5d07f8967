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
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any, TypeVar, cast

import numpy as np
from matplotlib import dates as mdates
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

__all__ = [
    "LINE_COLOURS",
    "NEUTRAL_COLOUR",
    "STATE_COLOURS",
    "evidence_window",
    "render_spectrum_png",
    "spectrum_figure",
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
_LOG_FLOOR = 1e-12  # floor of the log axis, relative to the largest amplitude
_LABEL_ROWS = 3  # rows of line labels above the axes; a label that fits in none is dropped
_LABEL_GAP_PX = 4  # least horizontal gap between two labels of one row [px]
_LABEL_FONTSIZE = 7
_COINCIDENT = 2e-3  # lines closer than this (relative) are one marker with a joint label

#: the orders of f_c each spectrum opens on: the envelope from 0 to 12.5 f_c (the carrier harmonics and the
#: first planet-pass lines), the amplitude spectrum f_m ± 8.5 f_c (the mesh line and its sidebands)
ENVELOPE_ORDERS = 12.5
SIDEBAND_ORDERS = 8.5


#: Held while a figure is built and rendered (see the module docstring).
_RENDER_LOCK = threading.Lock()
T = TypeVar("T")


# --------------------------------------------------------------------------- helpers


def _serialised(render: Callable[..., T]) -> Callable[..., T]:
    """Run ``render`` holding `_RENDER_LOCK`."""

    @functools.wraps(render)
    def wrapper(*args: Any, **kwargs: Any) -> T:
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


def _png_bytes(fig: Figure, layout: bool = True) -> bytes:
    """Tight layout (unless the figure was laid out already), then the PNG bytes of the figure at its own size."""
    # One explicit tight_layout rather than a layout engine: the engine would
    # lay out (and dry-run draw) the figure twice per savefig.
    if layout:
        fig.tight_layout()
    buf = io.BytesIO()
    # dpi and the whole-figure bbox given explicitly, so a site matplotlibrc
    # (savefig.dpi, savefig.bbox: tight) cannot change the pixel size.
    fig.savefig(buf, format="png", dpi=fig.dpi, bbox_inches=Bbox.from_bounds(0.0, 0.0, *fig.get_size_inches()))
    return buf.getvalue()


def _as_utc(value: Any) -> datetime:
    """A timezone-aware datetime from a datetime or an ISO 8601 string; naive times are taken as UTC."""
    if isinstance(value, str):
        try:
            value = datetime.fromisoformat(value)
        except ValueError as exc:
            raise ValueError(f"measured_at is not an ISO 8601 time: {value!r}") from exc
    if not isinstance(value, datetime):
        raise ValueError(f"measured_at must be a datetime or an ISO 8601 string, got {type(value).__name__}")
    if value.tzinfo is None or value.utcoffset() is None:
        value = value.replace(tzinfo=UTC)
    utc: datetime = value.astimezone(UTC)
    return utc


def _finite_float(value: Any) -> float | None:
    if value is None:
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


# --------------------------------------------------------------------------- spectrum


def evidence_window(which: str, operating_point: Mapping[str, Any] | None) -> tuple[float, float] | None:
    """The frequency range [Hz] a plot of a diagnosis opens on, from its operating point.

    ``which="envelope"``: 0 to 12.5 f_c, where the carrier harmonics k f_c the diagnosis rests on lie
    (0.2–2 Hz at 12 rpm; over the whole 0–2560 Hz band they would share the first pixel column).
    Otherwise (the amplitude spectrum): f_m ± 8.5 f_c, the mesh line and its sidebands f_m + k f_c.
    None when the operating point gives no carrier (or mesh) frequency.
    """
    op = operating_point or {}
    f_c = _finite_float(op.get("carrier_hz"))
    if f_c is None or f_c <= 0:
        return None
    if which == "envelope":
        return 0.0, ENVELOPE_ORDERS * f_c
    f_m = _finite_float(op.get("mesh_hz"))
    if f_m is None or f_m <= 0:
        return None
    return max(0.0, f_m - SIDEBAND_ORDERS * f_c), f_m + SIDEBAND_ORDERS * f_c


def _markers(lines: Iterable[Mapping[str, Any]] | None, f_lo: float, f_hi: float) -> list[tuple[float, str, str]]:
    """(hz, kind, label) of the lines in [f_lo, f_hi], in frequency order; lines at one frequency (3 f_c and
    1 N f_c of three planets) become one marker labelled "3 f_c = 1 N f_c", and the sideband of order 0,
    which is the mesh line itself, is dropped when the mesh line is there."""
    given = list(lines or ())
    has_mesh = any(line.get("kind") == "mesh" for line in given)
    found: list[tuple[float, str, str]] = []
    for line in given:
        hz = _finite_float(line.get("hz"))
        if hz is None or not (f_lo <= hz <= f_hi):
            continue
        kind = str(line.get("kind", ""))
        if has_mesh and kind == "mesh_sideband" and line.get("order") == 0:
            continue
        label = line.get("label")
        if label is None:
            label = f"{line.get('order', '')} {kind}".strip()
        found.append((hz, kind, str(label)))
    found.sort(key=lambda item: item[0])
    merged: list[list[Any]] = []
    for hz, kind, label in found:
        if merged and abs(hz - merged[-1][0]) <= _COINCIDENT * max(abs(merged[-1][0]), 1e-12):
            if label:
                merged[-1][2] = f"{merged[-1][2]} = {label}" if merged[-1][2] else label
        else:
            merged.append([hz, kind, label])
    return [(hz, kind, label) for hz, kind, label in merged]


def layout_labels(
    centres_px: Sequence[float],
    widths_px: Sequence[float],
    width_px: float,
    *,
    rows: int = _LABEL_ROWS,
    gap_px: float = _LABEL_GAP_PX,
) -> list[tuple[float, int] | None]:
    """Place labels of ``widths_px`` centred on ``centres_px`` (in frequency order) within [0, width_px], in
    at most ``rows`` rows: each goes to the first row where it clears that row's last label by ``gap_px``;
    one that fits in no row is dropped (None). Returns (left edge [px], row) per label. No two placed
    labels of one row overlap, and rows do not overlap each other, so no two labels ever do."""
    right = [-math.inf] * rows
    placed: list[tuple[float, int] | None] = []
    for centre, width in zip(centres_px, widths_px, strict=True):
        left = min(max(centre - width / 2.0, 0.0), max(width_px - width, 0.0))
        for row in range(rows):
            if left >= right[row] + gap_px:
                right[row] = left + width
                placed.append((left, row))
                break
        else:
            placed.append(None)
    return placed


def _label_markers(fig: Figure, ax: Any, markers: list[tuple[float, str, str]]) -> int:
    """Horizontal labels in rows above the axes, laid out by :func:`layout_labels`; the rows used."""
    renderer = cast(FigureCanvasAgg, fig.canvas).get_renderer()
    bbox = ax.get_window_extent(renderer)
    x0, x1 = ax.get_xlim()
    texts, centres, widths = [], [], []
    for hz, kind, label in markers:
        if not label:
            continue
        text = ax.text(
            hz,
            1.0,
            label,
            transform=ax.get_xaxis_transform(),
            ha="left",
            va="bottom",
            fontsize=_LABEL_FONTSIZE,
            color=LINE_COLOURS.get(kind, NEUTRAL_COLOUR),
            clip_on=False,
        )
        extent = text.get_window_extent(renderer)
        texts.append(text)
        widths.append(extent.width)
        centres.append((hz - x0) / (x1 - x0) * bbox.width)
    placed = layout_labels(centres, widths, bbox.width)
    row_height = max((t.get_window_extent(renderer).height for t in texts), default=0.0) + 2.0
    used = 0
    for text, spot in zip(texts, placed, strict=True):
        if spot is None:
            text.remove()
            continue
        left, row = spot
        used = max(used, row + 1)
        # axes coordinates: the row's baseline above the top of the axes, x from the laid-out left edge
        text.set_transform(ax.transAxes)
        text.set_position((left / bbox.width, 1.0 + (3.0 + row * row_height) / bbox.height))
    return used


@_serialised
def render_spectrum_png(
    frequency_hz: Sequence[float] | np.ndarray,
    amplitude: Sequence[float] | np.ndarray,
    lines: Iterable[Mapping[str, Any]] | None,
    *,
    title: str,
    amplitude_label: str = "amplitude [m/s²]",
    log_amplitude: bool = True,
    xlim_hz: tuple[float, float] | None = None,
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
        range gets a thin dashed vertical line and a legend entry per kind;
        lines outside the range (or with a non-finite ``hz``) are skipped.
        Lines at one frequency share one marker and a joint label ("3 f_c =
        1 N f_c"). Labels are horizontal, in up to three rows above the axes
        (:func:`layout_labels`): they never overlap, and one that fits in no
        row is dropped (its line is still drawn).
    title : str
        Figure title.
    amplitude_label : str, optional
        Y-axis label, with its unit.
    log_amplitude : bool, optional
        Logarithmic amplitude axis (default) or linear.
    xlim_hz : (float, float), optional
        The frequency range to show [Hz] (e.g. :func:`evidence_window`); by
        default the spectrum's whole range. The amplitude axis fits the
        spectrum within it.
    width_px, height_px : int, optional
        Size of the PNG [pixels].
    dpi : float, optional
        Resolution [dots per inch]; sets the size of text and lines relative
        to the pixel size.

    Returns
    -------
    bytes
        The PNG file (of :func:`spectrum_figure`).

    Raises
    ------
    ValueError
        If `frequency_hz` and `amplitude` are not 1-D or differ in length, or
        the size or resolution is not positive.
    """
    return _png_bytes(
        spectrum_figure(
            frequency_hz,
            amplitude,
            lines,
            title=title,
            amplitude_label=amplitude_label,
            log_amplitude=log_amplitude,
            xlim_hz=xlim_hz,
            width_px=width_px,
            height_px=height_px,
            dpi=dpi,
        ),
        layout=False,
    )


def spectrum_figure(
    frequency_hz: Sequence[float] | np.ndarray,
    amplitude: Sequence[float] | np.ndarray,
    lines: Iterable[Mapping[str, Any]] | None,
    *,
    title: str,
    amplitude_label: str = "amplitude [m/s²]",
    log_amplitude: bool = True,
    xlim_hz: tuple[float, float] | None = None,
    width_px: int = 1200,
    height_px: int = 600,
    dpi: float = 100,
) -> Figure:
    """The figure of :func:`render_spectrum_png`, laid out and ready to draw (its labels placed for its size).

    Not locked: call it under :data:`_RENDER_LOCK` when other threads may render.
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
        else:  # nothing positive to put on a log axis
            y = np.full_like(amp, np.nan)
            finite = np.zeros_like(finite)
        ax.set_yscale("log")
    else:
        y = np.where(finite, amp, np.nan)

    window = None
    if xlim_hz is not None:
        lo, hi = (_finite_float(v) for v in xlim_hz)
        if lo is None or hi is None or not hi > lo:
            raise ValueError(f"xlim_hz must be (lo, hi) with lo < hi, got {xlim_hz!r}")
        window = (lo, hi)
        finite &= (freq >= lo) & (freq <= hi)
    if finite.any():
        ax.plot(freq[finite], y[finite], color=_SPECTRUM_COLOUR, linewidth=0.8)
        f_lo, f_hi = float(np.min(freq[finite])), float(np.max(freq[finite]))
        if window is not None:
            f_lo, f_hi = window
        if f_hi > f_lo:
            ax.set_xlim(f_lo, f_hi)
    else:
        f_lo, f_hi = window or (math.nan, math.nan)
        ax.set_xlim(*(window or (0.0, 1.0)))
        ax.set_ylim(*((1e-3, 1.0) if log_amplitude else (0.0, 1.0)))

    # Lines in the plotted range, in frequency order, drawn per kind; their labels are placed after the layout.
    markers = _markers(lines, f_lo, f_hi)
    seen_kinds: set[str] = set()
    for hz, kind, _label in markers:
        colour = LINE_COLOURS.get(kind, NEUTRAL_COLOUR)
        legend = None
        if kind not in seen_kinds:
            seen_kinds.add(kind)
            legend = kind.replace("_", " ") if kind else "other"
        ax.axvline(hz, color=colour, linestyle="--", linewidth=0.7, alpha=0.9, label=legend)

    if seen_kinds:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(amplitude_label)
    ax.grid(True, which="major", linewidth=0.3, alpha=0.5)
    # room above the axes for the label rows, then the labels at the laid-out axes' pixel scale
    row_px = _LABEL_FONTSIZE * dpi / 72.0 * 1.25 + 2.0
    ax.set_title(title, pad=6.0 + _LABEL_ROWS * row_px * 72.0 / dpi)
    fig.tight_layout()
    _label_markers(fig, ax, markers)
    return fig


# --------------------------------------------------------------------------- trend


CONDITION_COLOUR = "#6a3d9a"


def _draw_condition(ax: Any, condition: Mapping[str, Any] | None, alarm: float) -> None:
    """The fused condition on the trend: its degree and band over time, onset and projected alarm."""
    if not condition:
        return
    path = [p for p in condition.get("path") or [] if _finite_float(p.get("degree_percent")) is not None]
    if path:
        px = mdates.date2num([_as_utc(p["at"]) for p in path])
        band = np.array([p["interval_percent"] for p in path], dtype=float)
        ax.fill_between(px, band[:, 0], band[:, 1], color=CONDITION_COLOUR, alpha=0.18, zorder=1, linewidth=0)
        ax.plot(
            px,
            [p["degree_percent"] for p in path],
            color=CONDITION_COLOUR,
            linewidth=2.0,
            zorder=6,
            label=f"condition (fused): {condition.get('state')}",
        )
    if condition.get("onset_at"):
        ax.axvline(
            mdates.date2num(_as_utc(condition["onset_at"])),
            color=CONDITION_COLOUR,
            linestyle=":",
            linewidth=1.2,
            zorder=1,
            label="onset (fused)",
        )
    if condition.get("projected_alarm_at"):
        at = mdates.date2num(_as_utc(condition["projected_alarm_at"]))
        span = condition.get("projected_alarm_interval") or [condition["projected_alarm_at"]] * 2
        lo, hi = (mdates.date2num(_as_utc(t)) for t in span)
        ax.errorbar(
            [at],
            [alarm],
            xerr=[[max(at - lo, 0.0)], [max(hi - at, 0.0)]],
            fmt="D",
            color=CONDITION_COLOUR,
            markersize=7,
            capsize=4,
            zorder=7,
            label="alarm projected",
        )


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
    baseline: Mapping[str, Any] | None = None,
    condition: Mapping[str, Any] | None = None,
    events: Iterable[Mapping[str, Any]] = (),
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
    baseline : dict, optional
        The asset's baseline (``{"id", "created_at", "classes"}``): its date is marked, and the points' change
        since it (``baseline_change_percent``, ``baseline_change_interval_percent``) is drawn as a second
        series.
    condition : dict, optional
        The asset's fused condition (``{"state", "path": [{"at", "degree_percent", "interval_percent"}],
        "onset_at", "projected_alarm_at", "projected_alarm_interval"}``): its degree and 90 % band over time (the
        one the asset's state follows), its onset as a dotted line and the projected alarm as a marker on the
        alarm line with its interval.
    events : list of dict, optional
        The asset's events (``{"type", "at"}``), drawn as labelled vertical lines.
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
        lows = np.array([r[2] for r in rows])
        highs = np.array([r[3] for r in rows])
        yerr = np.vstack([np.clip(deg - lows, 0.0, None), np.clip(highs - deg, 0.0, None)])
        ax.errorbar(x, deg, yerr=yerr, fmt="none", ecolor="0.55", elinewidth=1.0, capsize=3, zorder=2)
        ax.plot(x, deg, color="0.35", linewidth=1.0, zorder=3)
        states = [r[4] for r in rows]
        for state in ("normal", "watch", "alarm", None):
            mask = np.array([s == state for s in states])
            if mask.any():
                ax.plot(
                    x[mask],
                    deg[mask],
                    linestyle="none",
                    marker="o",
                    markersize=6,
                    color=STATE_COLOURS[state],
                    markeredgecolor="black",
                    markeredgewidth=0.5,
                    zorder=4,
                    clip_on=False,
                    label=state if state is not None else "no state",
                )
        changes = [
            (
                _as_utc(p.get("measured_at")),
                _finite_float(p.get("baseline_change_percent")),
                p.get("baseline_change_interval_percent"),
            )
            for p in points
        ]
        changes = sorted((c for c in changes if c[1] is not None), key=lambda c: c[0])
        if changes:
            cx = mdates.date2num([c[0] for c in changes])
            cy = np.array([c[1] for c in changes])
            band = np.array([c[2] if c[2] else [c[1], c[1]] for c in changes], dtype=float)
            ax.fill_between(cx, band[:, 0], band[:, 1], color="#1f77b4", alpha=0.15, zorder=1, linewidth=0)
            ax.plot(
                cx,
                cy,
                color="#1f77b4",
                linewidth=1.5,
                marker="s",
                markersize=4,
                zorder=5,
                label="change since baseline",
            )
        _draw_condition(ax, condition, alarm)
        for event in events:
            at = mdates.date2num(_as_utc(event.get("at")))
            ax.axvline(at, color="0.2", linestyle="-.", linewidth=1.0, zorder=1)
            ax.text(
                at,
                98.0,
                f" {str(event.get('type', '')).replace('_', ' ')}",
                rotation=90,
                va="top",
                ha="left",
                fontsize=7,
                color="0.2",
            )
        locator = mdates.AutoDateLocator(tz=UTC)
        ax.xaxis.set_major_locator(locator)
        ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(locator, tz=UTC))
        if len(rows) == 1:  # give a lone point some room either side
            ax.set_xlim(x[0] - 1.0, x[0] + 1.0)
        ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
        ax.set_xlabel("measured at (UTC)")
    else:
        ax.set_xticks([])
        ax.text(
            0.5,
            0.5,
            "no diagnoses yet",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=14,
            color="0.4",
            zorder=5,
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 4.0},
        )

    label_transform = ax.get_yaxis_transform()  # x in axes fraction, y in data
    for name, level, colour in (("watch", watch, STATE_COLOURS["watch"]), ("alarm", alarm, STATE_COLOURS["alarm"])):
        ax.axhline(level, color=colour, linestyle="--", linewidth=1.0, zorder=1)
        ax.text(
            0.995,
            level,
            name,
            transform=label_transform,
            ha="right",
            va="bottom",
            fontsize=8,
            color=colour,
            clip_on=True,
        )

    ax.set_ylim(0.0, 100.0)
    ax.set_ylabel("looseness degree [%]")
    title = f"{asset_id}: outer-ring looseness trend"
    if condition:
        title += " (the state follows the fused condition)"
    elif baseline is not None:
        title += f" (baseline {baseline.get('id')})"
    ax.set_title(title)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return _png_bytes(fig)
