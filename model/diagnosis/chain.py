"""The whole diagnosis of one record: analysis, the template banks of its operating point, severity.

This is the chain the command line's ``diagnose`` and the service share.

Banks sit on a grid of operating points (:func:`model.diagnosis.templates.normalise_operating_point`:
1 % of speed, 5 % of rated power). A record is matched against the banks of the grid points around its
own point, interpolated (:func:`bank_weights`), when they are cached; otherwise against the nearest one,
which is built if need be. A record that does not give its power is matched against the banks of
:data:`UNKNOWN_POWER_FRACTIONS` of rated power and the verdict is averaged over them: never against
rated power alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..physics.parameters import Gearbox, ParameterError
from ..signal.data_quality import check_record
from .analysis import DEFAULT_SPEED_UNCERTAINTY_PERCENT, Analysis, analyze
from .severity import Severity, Thresholds, estimate_severity, power_uncertainty
from .templates import (
    POWER_REUSE_TOLERANCE,
    SPEED_REUSE_TOLERANCE,
    TEMPLATE_TURNS,
    BankSpec,
    TemplateBank,
    TemplateCache,
    build_bank,
    normalise_operating_point,
)

#: Templates are at least this long [s], rounded up to whole carrier revolutions.
TEMPLATE_MIN_DURATION_S = 15.0
#: The powers a record without its power is matched at, as fractions of rated power [-].
UNKNOWN_POWER_FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def template_duration(speed_rpm: float) -> float:
    """Template record length: whole carrier revolutions, at least 15 s and TEMPLATE_TURNS turns [s].

    Whole revolutions put every k f_c on a bin; noise-free, three turns read the lines as well as
    thirty (at 12 rpm 15 s, at 6 rpm 30 s).
    """
    f_c = speed_rpm / 60.0
    if not (math.isfinite(f_c) and f_c > 0):
        raise ParameterError("speed_rpm", f"must be a positive carrier speed [rpm], got {speed_rpm!r}")
    turns = max(TEMPLATE_TURNS, math.ceil(TEMPLATE_MIN_DURATION_S * f_c - 1e-9))
    return turns / f_c


@dataclass
class Diagnosis:
    analysis: Analysis
    severity: Severity
    banks: list
    matching_analysis: Analysis

    @property
    def bank(self) -> TemplateBank:
        """The bank nearest to the record's operating point (the one the answer names)."""
        return self.banks[0][1][0][0]

    def as_dict(self) -> dict[str, Any]:
        op = dict(self.analysis.operating_point)
        op["power_source"] = "metadata" if op.get("power_kw") is not None else "marginalised"
        if op.get("power_kw") is None:
            op["power_kw"] = self.severity.power.get("estimate_kw")
        op["template_speed_rpm"] = self.bank.speed_rpm
        op["template_power_kw"] = self.bank.power_kw
        return {
            "operating_point": op,
            "features": self.analysis.features,
            "severity": self.severity.as_dict(),
            "quality": self.severity.quality,
            "evidence": list(self.severity.evidence),
        }


@dataclass(frozen=True)
class BankRequest:
    """The banks a record needs: one spec per power (one when the power is given), at the grid point nearest
    to the record's speed, and the record's own point for the interpolation."""

    specs: tuple[BankSpec, ...]
    record_speed_rpm: float  # the record's own speed [rpm]
    record_power_kw: float | None  # the record's own power [kW]; None when not given

    @property
    def spec(self) -> BankSpec:
        return self.specs[0]

    @property
    def key(self) -> str:
        return self.specs[0].key

    @property
    def power_given(self) -> bool:
        return self.record_power_kw is not None


@dataclass
class Prepared:
    """A record analysed for diagnosis: reported features and the analysis matched against the templates."""

    analysis: Analysis
    matching: Analysis
    bank: BankRequest
    #: the record's data validation (:func:`model.signal.data_quality.check_record`), mends included
    record_reasons: list = field(default_factory=list)


def _bank_fs(fs_hz: float) -> float:
    return float(round(fs_hz)) if abs(fs_hz - round(fs_hz)) < 1e-6 * fs_hz else float(fs_hz)


def prepare(
    samples: np.ndarray,
    fs_hz: float,
    gearbox: Gearbox,
    *,
    speed_rpm: float | None = None,
    power_kw: float | None = None,
    band_hz: Any = None,
    speed_profile_rpm: np.ndarray | None = None,
    tacho: np.ndarray | None = None,
    speed_uncertainty_percent: float | None = DEFAULT_SPEED_UNCERTAINTY_PERCENT,
    power_uncertainty_kw: float | None = None,
) -> Prepared:
    """Analyse a record [m/s²] and name the template banks its severity needs.

    A told ``speed_rpm`` is a measurement of standard uncertainty ``speed_uncertainty_percent`` [% of it]
    (a SCADA ten-minute mean by default; 0 or None: exact), refined from the record's own lines within it.
    A told ``power_kw`` is one of standard uncertainty ``power_uncertainty_kw`` [kW] (None: the default of
    :func:`power_uncertainty`; 0: exact); the severity weighs the torque-dependent causes over it (Eq. 118).
    Matching always uses the automatic envelope band (the templates' band); a
    band given here changes the reported features only.
    """
    sigma_kw = power_uncertainty(gearbox, power_kw, power_uncertainty_kw)  # checked before any work
    checked = check_record(samples, fs_hz)
    samples = checked.samples  # mended where it could be (spikes, short dropouts, offset, drift)
    sigma = None
    if speed_rpm is not None and speed_uncertainty_percent:
        sigma = float(speed_uncertainty_percent) / 100.0 * float(speed_rpm)
    analysis = analyze(
        samples,
        fs_hz,
        gearbox,
        speed_rpm=speed_rpm,
        band_hz=band_hz,
        power_kw=power_kw,
        speed_profile_rpm=speed_profile_rpm,
        tacho=tacho,
        speed_uncertainty_rpm=sigma,
    )
    matching = analysis
    if analysis.features["envelope_band_rule"] != "mesh orders":
        matching = analyze(
            samples,
            fs_hz,
            gearbox,
            speed_rpm=analysis.operating_point["speed_rpm"],
            power_kw=power_kw,
            speed_profile_rpm=speed_profile_rpm,
            tacho=tacho,
        )
        # the same speed, read once: where it came from and how sure it is are the first analysis's
        matching.operating_point.update({k: v for k, v in analysis.operating_point.items() if k.startswith("speed_")})
    for a in {id(analysis): analysis, id(matching): matching}.values():
        a.operating_point["power_uncertainty_kw"] = sigma_kw
    record_speed = analysis.operating_point["speed_rpm"]
    rated_kw = gearbox.rated_power_w / 1e3
    powers = [float(power_kw)] if power_kw is not None else [f * rated_kw for f in UNKNOWN_POWER_FRACTIONS]
    specs = []
    for power in powers:
        speed, snapped = normalise_operating_point(gearbox, record_speed, power)
        specs.append(BankSpec.make(gearbox, speed, snapped, _bank_fs(fs_hz), template_duration(speed)))
    request = BankRequest(
        specs=tuple(specs), record_speed_rpm=record_speed, record_power_kw=None if power_kw is None else float(power_kw)
    )
    return Prepared(analysis=analysis, matching=matching, bank=request, record_reasons=checked.reasons)


def bank_weights(
    banks: Sequence[TemplateBank], speed_rpm: float, power_kw: float, rated_kw: float
) -> list[tuple[TemplateBank, float]]:
    """The banks that bracket a record's point, with the weights of a (bi)linear interpolation in log speed and
    power; the nearest alone when no bank lies on the other side.

    ``banks`` are candidates of the same gearbox, sampling and degrees within one grid step of the point.
    """
    if not banks:
        return []

    def axis(values: list[float], target: float) -> dict[float, float]:
        below = [v for v in values if v <= target]
        above = [v for v in values if v > target]
        if below and above:
            lo, hi = max(below), min(above)
            w = (target - lo) / (hi - lo)
            return {lo: 1.0 - w, hi: w}
        nearest = min(values, key=lambda v: abs(v - target))
        return {nearest: 1.0}

    log_speeds = sorted({math.log(b.speed_rpm) for b in banks})
    speed_w = axis(log_speeds, math.log(speed_rpm))
    out = []
    for log_speed, ws in speed_w.items():
        at_speed = [b for b in banks if math.isclose(math.log(b.speed_rpm), log_speed, abs_tol=1e-12)]
        power_w = axis(sorted({b.power_kw for b in at_speed}), power_kw)
        for bank in at_speed:
            if bank.power_kw in power_w and power_w[bank.power_kw] * ws > 0:
                out.append((bank, power_w[bank.power_kw] * ws))
    total = sum(w for _, w in out)
    out = [(b, w / total) for b, w in sorted(out, key=lambda item: -item[1])]
    return out


def neighbour_grid_points(gearbox: Gearbox, speed_rpm: float, power_kw: float) -> list[tuple[float, float]]:
    """The grid points (speed, power) around a record's point: the nearest and the one beyond it on each axis."""
    speed, power = normalise_operating_point(gearbox, speed_rpm, power_kw)
    rated_kw = gearbox.rated_power_w / 1e3
    step = POWER_REUSE_TOLERANCE * rated_kw
    # the neighbours snapped like any record's point, so that they are the grid's points to the digit: one step
    # from the rounded grid speed missed the grid's own rounding in 9 % of cases, and with it the bank's key
    other_speed, _ = normalise_operating_point(
        gearbox, speed * (1 + SPEED_REUSE_TOLERANCE) ** (1 if speed_rpm > speed else -1), power
    )
    other_power = power + (step if power_kw > power else -step)
    points = [(speed, power), (other_speed, power)]
    if other_power > 0:
        _, other_power = normalise_operating_point(gearbox, speed, other_power)
        points += [(speed, other_power), (other_speed, other_power)]
    return points


def diagnose(
    samples: np.ndarray,
    fs_hz: float,
    gearbox: Gearbox,
    *,
    speed_rpm: float | None = None,
    power_kw: float | None = None,
    band_hz: Any = None,
    speed_profile_rpm: np.ndarray | None = None,
    tacho: np.ndarray | None = None,
    cache: TemplateCache | None = None,
    thresholds: Thresholds | None = None,
    workers: int | None = None,
    progress: Callable[[float], None] | None = None,
    speed_uncertainty_percent: float | None = DEFAULT_SPEED_UNCERTAINTY_PERCENT,
    power_uncertainty_kw: float | None = None,
) -> Diagnosis:
    """Analyse a record [m/s²], find or build the template banks of its operating point, estimate the severity
    (``power_uncertainty_kw``: :func:`prepare`)."""
    prepared = prepare(
        samples,
        fs_hz,
        gearbox,
        speed_rpm=speed_rpm,
        power_kw=power_kw,
        band_hz=band_hz,
        speed_profile_rpm=speed_profile_rpm,
        tacho=tacho,
        speed_uncertainty_percent=speed_uncertainty_percent,
        power_uncertainty_kw=power_uncertainty_kw,
    )
    request = prepared.bank
    rated_kw = gearbox.rated_power_w / 1e3
    banks = []
    for i, spec in enumerate(request.specs):
        power = request.record_power_kw if request.record_power_kw is not None else spec.power_kw  # = power_given
        parts = []
        if cache is not None:
            found = [
                cache.load(BankSpec.make(gearbox, s, p, spec.fs_hz, template_duration(s), spec.degrees).key)
                for s, p in neighbour_grid_points(gearbox, request.record_speed_rpm, power)
            ]
            parts = bank_weights([b for b in found if b is not None], request.record_speed_rpm, power, rated_kw)
        if not parts:
            done = i / len(request.specs)
            step = (lambda f, d=done: progress(d + f / len(request.specs))) if progress is not None else None
            bank = build_bank(
                gearbox,
                spec.speed_rpm,
                spec.power_kw,
                fs_hz=spec.fs_hz,
                duration_s=spec.duration_s,
                degrees=spec.degrees,
                cache=cache,
                workers=workers,
                progress=step,
            )
            parts = [(bank, 1.0)]
        banks.append((power, parts))
    if progress is not None:
        progress(1.0)
    return finish(prepared, banks, thresholds)


def finish(
    prepared: Prepared,
    banks: TemplateBank | list,
    thresholds: Thresholds | None = None,
    baseline: dict[str, Any] | None = None,
) -> Diagnosis:
    """The severity of a prepared record against its banks (a bank, or per power the banks to blend), and against
    the asset's baseline when there is one."""
    if isinstance(banks, TemplateBank):
        banks = [(banks.power_kw, [(banks, 1.0)])]
    severity = estimate_severity(
        prepared.matching,
        banks,
        thresholds,
        power_given=prepared.bank.power_given,
        baseline=baseline,
        record_reasons=prepared.record_reasons,
    )
    return Diagnosis(analysis=prepared.analysis, severity=severity, banks=banks, matching_analysis=prepared.matching)
