"""A turbine's own healthy baseline: its fixed asymmetries, measured, so that a new record is judged by its change.

Every real gearbox carries fixed asymmetries (pin position errors, unequal load
sharing, run-out) whose envelope lines at k f_c (k ∤ N) look like looseness.
They are fixed in the carrier frame, so they come back in every record with
the same amplitude and the same phase relative to the planet-pass line N f_c.
A baseline stores, per operating class (speed and power bins), the mean of
those lines as complex values and their scatter; a new record's lines, turned
to the baseline's carrier angle, minus the baseline's, are what changed. A
loose planet adds its lines to the asymmetry's (they superpose within a few
per cent, docs/notes/causes-exploration.md), so the change is compared with the
looseness templates alone. The transfer-path bands are compared the same way,
against the turbine's own values, which cancels its unknown path.

Alignment. Without a keyphasor a record's carrier angle at its first sample
is unknown. The planet-pass line N f_c has the phase N φ₀ + const in every
record, so φ₀ is known modulo 2π/N: the N candidate turns (the planets
relabelled) are tried and the one that brings the fault lines closest to the
baseline's is kept.

How many records. The scatter of an operating class is estimated from its
own records; with n records the mean is known to σ/√n, and a record that
disagrees with the rest is found by comparing it with the others' mean. Five
records give the mean to 0.45 σ and leave four to judge each one by; fewer
cannot tell an outlier from the scatter. :data:`MIN_RECORDS` is 5.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from ..errors import InputError
from ..signal.lines import fault_orders

#: Fewest records of an operating class a baseline rests on (see the module docstring).
MIN_RECORDS = 5
#: Operating classes: carrier speed in bins of this relative width, power in bins of this fraction of rated.
SPEED_CLASS_WIDTH = 0.05
POWER_CLASS_WIDTH = 0.20
#: A baseline record disagrees with the others beyond their noise when its χ² against them has p below this.
OUTLIER_P = 1e-3
#: A change is significant when its χ² against the baseline's scatter has p below this.
CHANGE_P = 1e-3
#: The smallest relative scatter (of a line's amplitude) a class is credited with: records of a real turbine
#: differ by at least this much through load and temperature, however alike the few records of a baseline.
MIN_SCATTER = 0.05


def operating_class(speed_rpm: float, power_kw: float, rated_speed_rpm: float, rated_kw: float) -> str:
    """The class of an operating point: ``s<i>p<j>``, speed bins of SPEED_CLASS_WIDTH (log) about rated speed,
    power bins of POWER_CLASS_WIDTH of rated power. The top power bin is closed and takes over-rated power too
    (80–100 % and above is p4 with the default width): a turbine at rated power hovers about it, and a bin edge
    there would split its records into two classes."""
    i = int(round(math.log(speed_rpm / rated_speed_rpm) / math.log1p(SPEED_CLASS_WIDTH)))
    top = max(int(round(1.0 / POWER_CLASS_WIDTH)) - 1, 0)
    j = min(int(math.floor(max(power_kw, 0.0) / (POWER_CLASS_WIDTH * rated_kw))), top)
    return f"s{i:+d}p{j}"


@dataclass(frozen=True)
class Reading:
    """What a baseline takes from one diagnosis: its lines as complex values over the planet-pass line."""

    diagnosis_id: str
    operating_class: str
    speed_rpm: float
    power_kw: float
    fault: np.ndarray  # complex, k ∤ N, divided by the N f_c line's amplitude, unaligned
    path_phase: float  # phase of the N f_c line [rad]
    noise: np.ndarray  # RMS of the complex noise under each fault line, over the N f_c line [-]
    bands: dict[str, float]  # transfer-path band ratios (log)


def reading(
    diagnosis_id: str, result: dict[str, Any], planets: int, rated_speed_rpm: float, rated_kw: float
) -> Reading:
    """The baseline's view of a stored diagnosis result; an InputError naming it when it cannot serve."""
    features = result.get("features") or {}
    phasors = features.get("carrier_phasors")
    if not phasors:
        raise InputError(
            "diagnosis_ids",
            f"diagnosis {diagnosis_id} was analysed before lines carried their "
            "phase; post its record again to use it in a baseline",
        )
    z = np.array([complex(re, im) for re, im in phasors])
    orders = fault_orders(planets)
    path = z[planets - 1]
    if abs(path) <= 0:
        raise InputError("diagnosis_ids", f"diagnosis {diagnosis_id} has no planet-pass line")
    # the analysis gives the noise's Rayleigh scale σ (per component); the complex noise's RMS is √2 σ
    noise = math.sqrt(2.0) * np.array(features.get("fault_noise") or [0.0] * len(orders), dtype=float)
    op = result.get("operating_point") or {}
    bands = {
        k: math.log(v)
        for k, v in (features.get("path_bands") or {}).items()
        if not k.endswith("_sigma") and v and v > 0
    }
    return Reading(
        diagnosis_id=diagnosis_id,
        operating_class=operating_class(op["speed_rpm"], op["power_kw"], rated_speed_rpm, rated_kw),
        speed_rpm=float(op["speed_rpm"]),
        power_kw=float(op["power_kw"]),
        fault=np.array([z[k - 1] for k in orders]) / abs(path),
        path_phase=float(np.angle(path)),
        noise=noise / abs(path),
        bands=bands,
    )


def _turned(r: Reading, orders: Sequence[int], planets: int, turn: int) -> np.ndarray:
    """The fault lines at the carrier angle where the N f_c line is real and positive, turned by ``turn``/N rev."""
    phi = (r.path_phase + 2 * math.pi * turn) / planets
    return r.fault * np.exp(-1j * np.asarray(orders) * phi)


def align(r: Reading, reference: np.ndarray, orders: Sequence[int], planets: int) -> np.ndarray:
    """The record's fault lines turned to the reference's carrier angle (of the N candidates, the nearest)."""
    candidates = [_turned(r, orders, planets, j) for j in range(planets)]
    return min(candidates, key=lambda c: float(np.sum(np.abs(c - reference) ** 2)))


@dataclass
class ClassBaseline:
    """One operating class of a baseline."""

    operating_class: str
    diagnosis_ids: list[str]
    mean: np.ndarray  # complex fault lines (aligned, over the N f_c line)
    scatter: np.ndarray  # per-line standard deviation of a record about the mean [-]
    bands_mean: dict[str, float]
    bands_scatter: dict[str, float]
    speed_rpm: tuple[float, float]
    power_kw: tuple[float, float]

    def to_json(self) -> dict[str, Any]:
        return {
            "operating_class": self.operating_class,
            "diagnosis_ids": self.diagnosis_ids,
            "mean": [[float(z.real), float(z.imag)] for z in self.mean],
            "scatter": self.scatter.tolist(),
            "bands_mean": self.bands_mean,
            "bands_scatter": self.bands_scatter,
            "speed_rpm": list(self.speed_rpm),
            "power_kw": list(self.power_kw),
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ClassBaseline:
        return cls(
            doc["operating_class"],
            list(doc["diagnosis_ids"]),
            np.array([complex(a, b) for a, b in doc["mean"]]),
            np.array(doc["scatter"], dtype=float),
            dict(doc["bands_mean"]),
            dict(doc["bands_scatter"]),
            tuple(doc["speed_rpm"]),
            tuple(doc["power_kw"]),
        )


def class_reference(base: ClassBaseline) -> str:
    """The identity of a class's baseline: its class and the records it rests on (a change judged against it is
    comparable with every other change judged against the same reference, whichever baseline row held it)."""
    import hashlib

    ids = ",".join(sorted(base.diagnosis_ids))
    return f"{base.operating_class}:{hashlib.sha256(ids.encode()).hexdigest()[:16]}"


class BaselineRefused(InputError):
    """The records cannot make a baseline; ``diagnosis_ids`` names the ones at fault."""

    def __init__(self, message: str, diagnosis_ids: Sequence[str]):
        super().__init__("diagnosis_ids", message)
        self.diagnosis_ids = list(diagnosis_ids)

    def __reduce__(self) -> tuple:
        return (type(self), (self.message, self.diagnosis_ids))


def build_class(readings: Sequence[Reading], planets: int) -> ClassBaseline:
    """A class's baseline from its records: aligned mean, scatter; refused when a record disagrees beyond the
    others' scatter and its own noise, or when there are too few."""
    orders = fault_orders(planets)
    cls = readings[0].operating_class
    if len(readings) < MIN_RECORDS:
        raise BaselineRefused(
            f"operating class {cls} has {len(readings)} healthy records; a baseline needs at least "
            f"{MIN_RECORDS} per class (to tell a record that disagrees from the scatter)",
            [r.diagnosis_id for r in readings],
        )
    reference = _turned(readings[0], orders, planets, 0)
    for _ in range(2):  # align to the first, then to the mean of all
        aligned = np.array([align(r, reference, orders, planets) for r in readings])
        reference = aligned.mean(axis=0)
    # each record against the mean of the others: its χ² over the others' scatter and both noises
    bad = []
    n = len(readings)
    for i, r in enumerate(readings):
        others = np.delete(aligned, i, axis=0)
        m = others.mean(axis=0)
        # E|record − mean of the others|²: the state's own scatter (the others' scatter less their noise), the
        # record's own noise (a noisier record among quiet ones is not a different state), the variance of the
        # others' mean, and a floor of MIN_SCATTER; a complex Gaussian residual Δ gives 2|Δ|²/E|Δ|² ~ χ²(2)
        # per line
        scatter2 = np.sum(np.abs(others - m) ** 2, axis=0) / (n - 2)
        others_noise2 = np.mean([o.noise**2 for j, o in enumerate(readings) if j != i], axis=0)
        state2 = np.maximum(scatter2 - others_noise2, 0.0)
        spread2 = state2 + r.noise**2 + scatter2 / (n - 1) + (MIN_SCATTER * np.abs(m)) ** 2
        chi2 = float(np.sum(2 * np.abs(aligned[i] - m) ** 2 / np.maximum(spread2, 1e-24)))
        if stats.chi2.sf(chi2, 2 * len(orders)) < OUTLIER_P:
            bad.append(r.diagnosis_id)
    if bad:
        raise BaselineRefused(
            f"in operating class {cls} these records disagree with the others beyond their scatter "
            f"and noise, so they are not all of one healthy state: {', '.join(bad)}; leave them "
            f"out or choose another period",
            bad,
        )
    mean = aligned.mean(axis=0)
    # the RMS of a record about the class mean (its noise included), with the MIN_SCATTER floor
    scatter = np.sqrt(np.sum(np.abs(aligned - mean) ** 2, axis=0) / (n - 1) + (MIN_SCATTER * np.abs(mean)) ** 2)
    names = sorted(set.intersection(*[set(r.bands) for r in readings])) if readings else []
    bands_mean = {k: float(np.mean([r.bands[k] for r in readings])) for k in names}
    bands_scatter = {k: max(float(np.std([r.bands[k] for r in readings], ddof=1)), 0.02) for k in names}
    return ClassBaseline(
        cls,
        [r.diagnosis_id for r in readings],
        mean,
        scatter,
        bands_mean,
        bands_scatter,
        (min(r.speed_rpm for r in readings), max(r.speed_rpm for r in readings)),
        (min(r.power_kw for r in readings), max(r.power_kw for r in readings)),
    )


def build(readings: Sequence[Reading], planets: int) -> dict[str, ClassBaseline]:
    """Every operating class the records cover, each with at least MIN_RECORDS records."""
    classes: dict[str, list[Reading]] = {}
    for r in readings:
        classes.setdefault(r.operating_class, []).append(r)
    refused: list[str] = []
    messages = []
    out = {}
    for name, members in sorted(classes.items()):
        try:
            out[name] = build_class(members, planets)
        except BaselineRefused as exc:
            refused += exc.diagnosis_ids
            messages.append(exc.message)
    if not out:
        raise BaselineRefused("; ".join(messages) or "no records", refused)
    return out


@dataclass(frozen=True)
class Change:
    """What changed since the baseline, as the answer reports it."""

    operating_class: str
    lines: np.ndarray  # |change| of each fault line over the N f_c line [-]
    spread: np.ndarray  # RMS of that change for a record of the baseline's own state [-]
    chi2: float
    dof: int
    p_value: float
    bands: dict[str, float]  # change of each band ratio (log)

    @property
    def significant(self) -> bool:
        return self.p_value < CHANGE_P


def change(record: Reading, base: ClassBaseline, planets: int, turn: int | None = None) -> Change:
    """The record's fault lines and bands minus the baseline's (lines turned to its carrier angle first: the
    nearest of the N candidates, or candidate ``turn`` of :func:`_turned`)."""
    record_noise = record.noise
    orders = fault_orders(planets)
    aligned = align(record, base.mean, orders, planets) if turn is None else _turned(record, orders, planets, turn)
    delta = aligned - base.mean
    spread2 = base.scatter**2 + record_noise**2
    chi2 = float(np.sum(2 * np.abs(delta) ** 2 / np.maximum(spread2, 1e-24)))
    bands = {k: record.bands[k] - v for k, v in base.bands_mean.items() if k in record.bands}
    band_chi2 = sum((bands[k] / base.bands_scatter[k]) ** 2 for k in bands)
    dof = 2 * len(orders) + len(bands)
    total = chi2 + band_chi2
    return Change(
        base.operating_class, np.abs(delta), np.sqrt(spread2), total, dof, float(stats.chi2.sf(total, dof)), bands
    )


#: A growing change raises the state before it reaches the threshold: with at least TREND_MIN_POINTS changes in
#: the class (this one included) over the last TREND_WINDOW_DAYS, a slope positive at p < TREND_P whose
#: projection TREND_HORIZON_DAYS ahead reaches a higher state raises the state one step.
TREND_MIN_POINTS = 4
TREND_WINDOW_DAYS = 60.0
TREND_P = 0.05
TREND_HORIZON_DAYS = 30.0


def trend(days: Sequence[float], degrees: Sequence[float], state_of: Any) -> dict[str, Any] | None:
    """The trend of the change since the baseline: ``days`` before now (≤ 0, now last) and the change degrees
    [%]; the least-squares slope [%/day], its p-value, the projection and the state it reaches, or None when
    there are too few points."""
    d = np.asarray(days, dtype=float)
    y = np.asarray(degrees, dtype=float)
    keep = d >= -TREND_WINDOW_DAYS
    d, y = d[keep], y[keep]
    if d.size < TREND_MIN_POINTS or np.ptp(d) <= 0:
        return None
    fit = stats.linregress(d, y)
    projected = float(fit.intercept + fit.slope * TREND_HORIZON_DAYS)
    growing = bool(fit.slope > 0 and fit.pvalue / 2 < TREND_P)  # one-sided
    return {
        "slope_percent_per_day": float(fit.slope),
        "p_value": float(fit.pvalue / 2),
        "points": int(d.size),
        "projected_percent": projected,
        "horizon_days": TREND_HORIZON_DAYS,
        "growing": growing,
        "projected_state": state_of(max(projected, 0.0)) if growing else None,
    }
