"""PNG rendering of spectra and trends: valid PNGs of the requested size, lines and states drawn in their colours."""

from __future__ import annotations

import io
import warnings
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime, timedelta, timezone

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from matplotlib.image import imread

from app.web.plots import (
    LINE_COLOURS,
    NEUTRAL_COLOUR,
    STATE_COLOURS,
    render_spectrum_png,
    render_trend_png,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SMALL = {"width_px": 400, "height_px": 300}  # keeps the tests fast
T0 = datetime(2025, 3, 1, 6, 0, tzinfo=UTC)


def pixels(data: bytes) -> np.ndarray:
    assert data.startswith(PNG_SIGNATURE)
    return imread(io.BytesIO(data), format="png")


def spectrum(n: int = 2001, peak_hz: float = 10.0):
    """A flat 1e-3 m/s² floor from 0 to 50 Hz with one 1 m/s² line at ``peak_hz``."""
    f = np.linspace(0.0, 50.0, n)
    a = np.full(n, 1e-3)
    a[np.argmin(np.abs(f - peak_hz))] = 1.0
    return f, a


def line(kind: str, hz: float, label: str = "x", order: int = 1) -> dict:
    return {"kind": kind, "order": order, "hz": hz, "label": label}


def dominant_colour(with_line: np.ndarray, without: np.ndarray, candidates: dict) -> str:
    """The candidate colour closest in direction (from white) to the most saturated pixels that changed."""
    changed = np.any(with_line != without, axis=-1)
    assert changed.any(), "drawing the line changed no pixel"
    rgb = with_line[changed][:, :3]
    saturation = rgb.max(axis=1) - rgb.min(axis=1)
    top = rgb[np.argsort(saturation)[-25:]]
    assert saturation.max() > 0.3, "no coloured pixel changed"
    ink = (1.0 - top).mean(axis=0)  # colour laid on the white background
    ink /= np.linalg.norm(ink)

    def cosine(colour: str) -> float:
        c = 1.0 - np.array(to_rgb(colour))
        return float(ink @ c / np.linalg.norm(c))

    return max(candidates, key=lambda name: cosine(candidates[name]))


# --------------------------------------------------------------------------- spectrum
#
# A log axis costs about twice the rendering time of a linear one (minor ticks),
# so the tests that are about lines and colours use the linear axis.

LIN = dict(SMALL, log_amplitude=False)


@pytest.fixture(scope="module")
def bare():
    """Pixels of the test spectrum on a linear axis, without lines (``lines=None``)."""
    f, a = spectrum()
    return pixels(render_spectrum_png(f, a, None, title="t", **LIN))


def test_spectrum_is_a_png_of_the_requested_size():
    f, a = spectrum()
    data = render_spectrum_png(f, a, [line("mesh", 20.0, "f_m")], title="WTG-01 ring gear")
    assert data.startswith(PNG_SIGNATURE)
    assert pixels(data).shape[:2] == (600, 1200)
    # 402 / 100 * 100 is not exactly 402 in floating point: still 402 pixels wide
    small = render_spectrum_png(f, a, [], title="t", width_px=402, height_px=406, dpi=100, log_amplitude=False)
    assert pixels(small).shape[:2] == (406, 402)


def test_a_drawn_line_changes_the_image_and_one_out_of_range_does_not(bare):
    f, a = spectrum()
    marked = pixels(render_spectrum_png(f, a, [line("carrier_harmonic", 10.0, "50 f_c", 50)], title="t", **LIN))
    assert marked.shape == bare.shape
    assert not np.array_equal(marked, bare)
    unlabelled = pixels(render_spectrum_png(f, a, [line("mesh", 10.0, "")], title="t", **LIN))
    assert not np.array_equal(unlabelled, bare), "the dashed line itself is drawn, not only its label"
    outside = [line("mesh", 75.0, "f_m"), line("mesh_sideband", -1.0, "f_m-2f_c"), line("mesh", float("nan"))]
    assert np.array_equal(pixels(render_spectrum_png(f, a, outside, title="t", **LIN)), bare)


@pytest.mark.parametrize("kind", sorted(LINE_COLOURS))
def test_each_kind_is_drawn_in_its_colour(kind, bare):
    f, a = spectrum()
    marked = pixels(render_spectrum_png(f, a, [line(kind, 30.0, "3 N f_c")], title="t", **LIN))
    assert dominant_colour(marked, bare, LINE_COLOURS) == kind


def test_line_colours_are_distinct_and_unknown_kinds_neutral(bare):
    assert {"carrier_harmonic", "planet_pass", "mesh", "mesh_sideband"} <= set(LINE_COLOURS)
    rgbs = [to_rgb(c) for c in LINE_COLOURS.values()] + [to_rgb(NEUTRAL_COLOUR)]
    assert len(set(rgbs)) == len(rgbs)
    f, a = spectrum()
    other = pixels(render_spectrum_png(f, a, [line("bearing_defect", 30.0, "BPFO")], title="t", **LIN))
    changed = np.any(other != bare, axis=-1)
    assert changed.any()
    rgb = other[changed][:, :3]
    assert (rgb.max(axis=1) - rgb.min(axis=1)).max() < 0.05, "an unknown kind is drawn in grey"


def test_log_axis_is_the_default(bare):
    f, a = spectrum()
    assert not np.array_equal(pixels(render_spectrum_png(f, a, [], title="t", **SMALL)), bare)


def _label_boxes(fig):
    """Window extents of the line labels that were placed (every text of the axes but the legend's)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    return [
        (t.get_text(), t.get_window_extent(renderer)) for t in ax.texts if t.get_visible() and t.get_text()
    ], ax.title.get_window_extent(renderer)


def _apart(boxes, title_box):
    for i, (name_a, a) in enumerate(boxes):
        assert not a.overlaps(title_box), f"label {name_a!r} overlaps the title"
        for name_b, b in boxes[i + 1 :]:
            assert not a.overlaps(b), f"labels {name_a!r} and {name_b!r} overlap"


def test_envelope_labels_at_12_rpm_never_overlap():
    """The carrier lines at 12 rpm to 3 Hz: 3 f_c and 1 N f_c fall on one frequency and get one joint label."""
    f_c = 0.2
    f = np.linspace(0.0, 3.0, 901)
    a = np.full(f.size, 1e-3)
    lines = [line("carrier_harmonic", k * f_c, f"{k} f_c", k) for k in range(1, 11)]
    lines += [line("planet_pass", m * 3 * f_c, f"{m} N f_c", m) for m in range(1, 6)]
    for size in ({}, SMALL):  # the service's 1200 px and a cramped 400 px
        from app.web.plots import spectrum_figure

        boxes, title = _label_boxes(spectrum_figure(f, a, lines, title="WTG-01: envelope spectrum", **size))
        _apart(boxes, title)
        names = [name for name, _ in boxes]
        if not size:
            for wanted in (
                "1 f_c",
                "2 f_c",
                "3 f_c = 1 N f_c",
                "6 f_c = 2 N f_c",
                "9 f_c = 3 N f_c",
                "10 f_c",
                "4 N f_c",
                "5 N f_c",
            ):
                assert wanted in names, names
        assert len(names) == len(set(names))


def test_many_lines_are_all_drawn_and_their_labels_never_overlap():
    from app.web.plots import spectrum_figure

    f, a = spectrum()
    hz = 0.5 * np.arange(1, 81)  # 80 lines 4 px apart in a 400 px plot
    fig = spectrum_figure(
        f, a, [line("carrier_harmonic", h, f"{k} f_c", k) for k, h in enumerate(hz, 1)], title="t", **LIN
    )
    assert len(fig.axes[0].get_lines()) == 1 + 80  # the spectrum and every marker line
    boxes, title = _label_boxes(fig)
    _apart(boxes, title)
    assert 5 < len(boxes) < 80  # the ones that fit; the rest are dropped


def test_layout_labels_rows_and_drops():
    from app.web.plots import layout_labels

    placed = layout_labels([10, 12, 14, 16, 200], [20, 20, 20, 20, 20], 300, rows=3, gap_px=4)
    assert placed[0] == (0.0, 0) and placed[1][1] == 1 and placed[2][1] == 2 and placed[3] is None
    assert placed[4] == (190.0, 0)
    assert layout_labels([299], [30], 300)[0] == (270.0, 0)  # kept inside the plot


def test_evidence_window():
    from app.web.plots import evidence_window

    op = {"carrier_hz": 0.2, "mesh_hz": 17.2}
    assert evidence_window("envelope", op) == pytest.approx((0.0, 2.5))
    assert evidence_window("spectrum", op) == pytest.approx((15.5, 18.9))
    assert evidence_window("envelope", {}) is None and evidence_window("spectrum", {"carrier_hz": 0.2}) is None


def test_xlim_cuts_the_plot_to_the_window():
    from app.web.plots import spectrum_figure

    f, a = spectrum()
    fig = spectrum_figure(
        f, a, [line("mesh", 10.0, "f_m"), line("mesh", 40.0, "out of view")], title="t", xlim_hz=(5.0, 15.0), **LIN
    )
    assert fig.axes[0].get_xlim() == (5.0, 15.0)
    assert [t.get_text() for t in fig.axes[0].texts] == ["f_m"]
    with pytest.raises(ValueError):
        spectrum_figure(f, a, [], title="t", xlim_hz=(3.0, 3.0))


def test_empty_spectrum_renders_a_labelled_plot():
    data = render_spectrum_png([], [], [line("mesh", 20.0, "f_m")], title="no record", **SMALL)
    assert pixels(data).shape[:2] == (300, 400)
    data = render_spectrum_png(np.array([]), np.array([]), [], title="no record", **LIN)
    assert pixels(data).shape[:2] == (300, 400)


def test_mismatched_or_multidimensional_input_raises():
    with pytest.raises(ValueError):
        render_spectrum_png([1.0, 2.0, 3.0], [1.0, 2.0], [], title="t")
    with pytest.raises(ValueError):
        render_spectrum_png(np.ones((2, 3)), np.ones((2, 3)), [], title="t")
    with pytest.raises(ValueError):
        render_spectrum_png([1.0], [1.0], [], title="t", width_px=0)


def test_nan_zero_and_negative_amplitudes_do_not_raise():
    f, a = spectrum()
    a = a.copy()
    a[::7] = 0.0
    a[::11] = np.nan
    a[::13] = -1e-3
    a[5] = np.inf
    f = f.copy()
    f[3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert pixels(render_spectrum_png(f, a, [line("mesh", 20.0)], title="t", **SMALL)).shape[:2] == (300, 400)
        zeros = np.zeros_like(f)
        zeros[::2] = np.nan
        assert pixels(render_spectrum_png(f, zeros, [line("mesh", 20.0)], title="t", **SMALL)).shape[:2] == (300, 400)


# --------------------------------------------------------------------------- trend


def trend_points():
    states = ["normal", "normal", "watch", "watch", "alarm", None]
    pts = []
    for i, state in enumerate(states):
        degree = 10.0 * i + 5.0
        pts.append(
            {
                "measured_at": T0 + timedelta(days=i),
                "degree_percent": degree,
                "interval_percent": [degree - 4.0, degree + 7.0],
                "state": state,
            }
        )
    pts[1]["interval_percent"] = None
    return pts


@pytest.fixture(scope="module")
def trend():
    """Pixels of the trend of `trend_points`, in time order."""
    return pixels(render_trend_png(trend_points(), asset_id="WTG-07", **SMALL))


def test_trend_is_a_png_of_the_requested_size():
    data = render_trend_png(trend_points(), asset_id="WTG-07")
    assert data.startswith(PNG_SIGNATURE)
    assert pixels(data).shape[:2] == (500, 1200)


def test_trend_sorts_points_skips_none_and_reads_iso_strings(trend):
    pts = trend_points()
    shuffled = [pts[i] for i in (3, 0, 5, 1, 4, 2)]
    shuffled.insert(
        2,
        {
            "measured_at": T0 + timedelta(days=2, hours=12),
            "degree_percent": None,
            "interval_percent": None,
            "state": None,
        },
    )
    for p in shuffled[::2]:  # the same instants as ISO 8601 strings at UTC+02:00
        p["measured_at"] = p["measured_at"].astimezone(timezone(timedelta(hours=2))).isoformat()
    assert isinstance(shuffled[0]["measured_at"], str) and isinstance(shuffled[1]["measured_at"], datetime)
    assert np.array_equal(pixels(render_trend_png(shuffled, asset_id="WTG-07", **SMALL)), trend)

    moved = trend_points()
    moved[2]["degree_percent"] = 80.0
    assert not np.array_equal(pixels(render_trend_png(moved, asset_id="WTG-07", **SMALL)), trend)


def test_trend_thresholds_are_drawn(trend):
    moved = pixels(render_trend_png(trend_points(), asset_id="WTG-07", watch_percent=30.0, alarm_percent=70.0, **SMALL))
    assert not np.array_equal(moved, trend)


def one_point(state):
    return pixels(
        render_trend_png(
            [{"measured_at": T0, "degree_percent": 75.0, "interval_percent": None, "state": state}],
            asset_id="WTG-07",
            **SMALL,
        )
    )


@pytest.fixture(scope="module")
def stateless():
    return one_point(None)


@pytest.mark.parametrize("state", ["normal", "watch", "alarm"])
def test_trend_marker_colour_follows_state(state, stateless):
    candidates = {k: v for k, v in STATE_COLOURS.items() if k is not None}
    assert dominant_colour(one_point(state), stateless, candidates) == state


def test_state_colours_are_distinct():
    rgbs = [to_rgb(STATE_COLOURS[s]) for s in ("normal", "watch", "alarm", None)]
    assert len(set(rgbs)) == 4


def test_empty_trend_renders_the_placeholder(trend):
    empty = pixels(render_trend_png([], asset_id="WTG-07", **SMALL))
    assert empty.shape[:2] == (300, 400)
    only_none = [{"measured_at": T0, "degree_percent": None, "interval_percent": None, "state": None}]
    assert np.array_equal(pixels(render_trend_png(only_none, asset_id="WTG-07", **SMALL)), empty)
    assert not np.array_equal(trend, empty)


def test_trend_rejects_unreadable_times():
    with pytest.raises(ValueError):
        render_trend_png(
            [{"measured_at": "yesterday", "degree_percent": 10.0, "interval_percent": None, "state": "normal"}],
            asset_id="WTG-07",
        )


# --------------------------------------------------------------------------- threads


def test_concurrent_renders_from_threads_agree():
    """Log-axis tick labels go through matplotlib's shared mathtext parser and fonts: renders must not interleave."""
    f, a = spectrum(n=201)
    with ThreadPoolExecutor(4) as pool:
        futures = [
            pool.submit(render_spectrum_png, f, a, [line("mesh", 20.0, "f_m")], title="t", width_px=240, height_px=160)
            for _ in range(4)
        ]
        outputs = [fu.result() for fu in futures]  # re-raises a worker's exception
    assert all(out == outputs[0] for out in outputs)
    assert pixels(outputs[0]).shape[:2] == (160, 240)
