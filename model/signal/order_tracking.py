"""Order tracking and time-synchronous averaging over the carrier angle.

A speed profile or a once-per-revolution tacho gives the carrier angle of
every sample; the record is then resampled to uniform angle, so that a slowly
varying speed does not smear the carrier lines, and the envelope can be
averaged over the carrier angle (time-synchronous averaging).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import interpolate

from ..errors import AnalysisError
from .spectra import envelope


def carrier_revolutions_from_speed(speed_rpm: np.ndarray, fs: float) -> np.ndarray:
    """Carrier angle in revolutions at each sample, ∫ f_c dt with f_c = rpm/60 (trapezoid) [rev]."""
    f_c = np.asarray(speed_rpm, dtype=float) / 60.0
    rev = np.empty_like(f_c)
    rev[0] = 0.0
    rev[1:] = np.cumsum(0.5 * (f_c[1:] + f_c[:-1])) / fs
    return rev


def tacho_pulse_times(tacho: np.ndarray, fs: float) -> np.ndarray:
    """Times of the rising edges of a once-per-revolution tacho signal [s].

    An edge is a crossing of the level halfway between the signal's 1st and
    99th percentiles, located by linear interpolation between samples.
    """
    t = np.asarray(tacho, dtype=float)
    lo, hi = np.percentile(t, [1, 99])
    if not hi > lo:
        return np.empty(0)
    level = 0.5 * (lo + hi)
    above = t >= level
    idx = np.flatnonzero(~above[:-1] & above[1:])
    frac = (level - t[idx]) / (t[idx + 1] - t[idx])
    return (idx + frac) / fs


def carrier_revolutions_from_tacho(tacho: np.ndarray, fs: float, pulses_per_rev: int = 1) -> np.ndarray:
    """Carrier angle in revolutions at each sample from tacho pulses (monotone PCHIP through the pulses) [rev]."""
    times = tacho_pulse_times(tacho, fs)
    if times.size < 3:
        raise AnalysisError("tacho", f"found {times.size} tacho pulses; at least 3 are needed for order tracking")
    rev_at = np.arange(times.size) / pulses_per_rev
    spline = interpolate.PchipInterpolator(times, rev_at, extrapolate=True)
    return spline(np.arange(tacho.size) / fs)


def order_track(x: np.ndarray, fs: float, revolutions: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Resample ``x`` to uniform carrier angle, so that a slowly varying speed does not smear the lines.

    Returns the resampled signal, its sampling rate as if the speed were its
    mean [Hz], and that mean carrier frequency [Hz]. The signal is interpolated
    by a cubic spline at equal angle steps, as many per revolution as the
    record had samples per mean revolution.
    """
    rev = np.asarray(revolutions, dtype=float)
    span = rev[-1] - rev[0]
    if not span > 0 or np.any(np.diff(rev) <= 0):
        raise AnalysisError("speed_rpm", "the speed profile must be positive throughout the record")
    duration = (x.size - 1) / fs
    mean_fc = span / duration
    per_rev = fs / mean_fc
    n = int(math.floor(span * per_rev)) + 1
    grid = rev[0] + np.arange(n) / per_rev
    resampled = interpolate.CubicSpline(rev, x)(grid)
    return resampled, per_rev * mean_fc, mean_fc


#: Angle bins per carrier revolution of the envelope's angle profile.
ANGLE_PROFILE_BINS = 72


def angle_profile(
    x: np.ndarray,
    fs: float,
    band_hz: tuple[float, float],
    carrier_angle_rev: np.ndarray,
    planets: int,
    env: np.ndarray | None = None,
) -> np.ndarray:
    """The envelope of the mesh band folded over carrier revolutions, less its N-fold symmetric part.

    ``carrier_angle_rev`` is the carrier angle of each sample in revolutions,
    counted from the instant planet 1 stood at the sensor. The envelope is
    averaged in :data:`ANGLE_PROFILE_BINS` angle bins (time-synchronous
    averaging), divided by its mean (gain-free), and the average over the N
    rotations by 1/N turn is subtracted: what is left is one abnormal planet.
    ``env`` is the envelope of ``x`` in ``band_hz`` when the caller has it already
    (:func:`model.signal.spectra.envelope`, the same numbers); else it is computed here.
    """
    if env is None:
        env = envelope(x, fs, band_hz)
    bins = np.floor(np.mod(carrier_angle_rev, 1.0) * ANGLE_PROFILE_BINS).astype(int) % ANGLE_PROFILE_BINS
    counts = np.bincount(bins, minlength=ANGLE_PROFILE_BINS)
    if np.any(counts == 0):
        raise AnalysisError("record", "the record does not cover every carrier angle: it needs a whole turn")
    profile = np.bincount(bins, weights=env, minlength=ANGLE_PROFILE_BINS) / counts
    profile /= profile.mean()
    step = ANGLE_PROFILE_BINS // planets
    if step * planets != ANGLE_PROFILE_BINS:
        raise AnalysisError("gearbox.gears.planets", f"the angle profile needs N to divide {ANGLE_PROFILE_BINS}")
    symmetric = np.mean([np.roll(profile, k * step) for k in range(planets)], axis=0)
    return profile - symmetric
