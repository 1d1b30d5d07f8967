"""Severity: how loose a planet bearing is, which cause explains the record best, how sure we are, and why.

The record's envelope lines and transfer-path bands are weighed against every
cause family of its template banks (:mod:`model.diagnosis.causes`). The
looseness degree's posterior is a mixture: the families that are not
looseness put their mass at 0 %, the looseness families spread theirs over
their degrees. The state (normal / watch / alarm) is the looseness verdict:
the state of the mixture's median, so a record is called loose only when
looseness to that degree is more probable than not. ``confidence`` is the
probability of the state given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import InputError
from . import baseline as bl
from . import quality
from .analysis import Analysis
from .causes import (
    BAND_CHANGE_ERROR,
    BAND_CHANGE_ERROR_DEFAULT,
    CHANGE_PRIOR,
    FAMILY_PRIOR,
    LOOSENESS_FAMILIES,
    NOISE_READ_FACTOR,
    NOISE_RICE_SCALE,
    PATH_LINE_MIN_SNR,
    PLATEAU_TOLERANCE,
    CausePosterior,
    FamilyPosterior,
    Observation,
    RecordTorque,
    asymmetry_at_torque,
    blend,
    observe,
    posterior,
    rated_asymmetry_nodes,
    spread_degree,
    templates_of,
    torque_ratio,
    unloaded_asymmetry,
    weighted_median,
)
from .numerics import logsumexp
from .planets import locate
from .templates import TemplateBank

INTERVAL_PROBABILITY = 0.90
#: The least a change's line is read as, in its spread: below it the density of "no change" (Rayleigh) vanishes
#: like the amplitude, which no record resolves; a no-change line (complex Gaussian, E|Δ|² = spread²) falls below
#: a tenth of its spread by chance with probability 1 − e^(−1/100) = 1 %
CHANGE_FLOOR = 0.1
#: A told power's standard uncertainty when the post gives none [% of rated power]: a SCADA ten-minute mean
#: against the mean over a 30 s record. Below rated the power follows the wind's turbulence, whose ten-minute
#: standard deviation SCADA keeps beside the mean (IEC 61400-25; IEC 61400-12-1 bins it), some 5-10 % of rated at a
#: moderate turbulence intensity; a 30 s mean keeps most of it. Above rated the pitch control holds the power
#: within a few %. Give the turbine's own (its ten-minute standard deviation) where SCADA has it.
DEFAULT_POWER_UNCERTAINTY_PERCENT = 5.0


def power_uncertainty(gearbox: Any, power_kw: float | None, uncertainty_kw: float | None) -> float | None:
    """The standard uncertainty of a told power [kW]: ``uncertainty_kw`` as given (0: exact), else
    :data:`DEFAULT_POWER_UNCERTAINTY_PERCENT` of the gearbox's rated power; None without a told power."""
    if uncertainty_kw is not None and not (uncertainty_kw >= 0 and math.isfinite(uncertainty_kw)):
        raise InputError(
            "power_uncertainty_kw", f"must be a finite number ≥ 0 [kW] (0: the power is exact), got {uncertainty_kw!r}"
        )
    if power_kw is None:
        return None
    if uncertainty_kw is None:
        return DEFAULT_POWER_UNCERTAINTY_PERCENT / 100.0 * gearbox.rated_power_w / 1e3
    return float(uncertainty_kw)


#: The widest relative uncertainty of a told power's torque that Eq. 118 weighs (σ of ln T): a power told as
#: 100 ± 100 kW says little more than that there was one.
MAX_TORQUE_LOG_SIGMA = 1.0
#: The method, as the answer names it.
METHOD = (
    "competing causes (healthy, load sharing, 1P torque ripple, looseness of one, two or all planets, "
    "unexplained) weighed by their evidence over gain-invariant envelope lines and transfer-path bands; "
    "path tightness and, when not given, power marginalised"
)


@dataclass(frozen=True)
class Thresholds:
    """State boundaries on the degree [%]: normal below ``watch``, alarm from ``alarm``."""

    watch: float = 20.0
    alarm: float = 50.0

    def state(self, degree: float) -> str:
        return "alarm" if degree >= self.alarm else ("watch" if degree >= self.watch else "normal")

    def validate(self) -> Thresholds:
        if not (0 < self.watch < self.alarm < 100):
            raise InputError("thresholds", f"need 0 < watch < alarm < 100 %, got {self.watch}, {self.alarm}")
        return self


@dataclass
class Severity:
    degree_percent: float
    interval_percent: tuple[float, float]
    eccentric_distance_mm: float
    state: str | None
    confidence: float | None
    method: str
    template_set_id: str
    causes: list[dict[str, Any]] = field(default_factory=list)
    evidence: list[str] = field(default_factory=list)
    planet: dict[str, Any] = field(default_factory=dict)
    beyond_loss_of_contact: bool = False
    power: dict[str, Any] = field(default_factory=dict)
    goodness_of_fit: dict[str, Any] = field(default_factory=dict)
    baseline: dict[str, Any] | None = None
    single_record_state: str | None = None
    posterior: CausePosterior | None = field(default=None, repr=False)
    gain: float = 1.0
    #: the posterior probability that the degree is at or above each state's threshold
    exceedance: dict[str, float] = field(default_factory=dict)
    #: the state was raised to watch by :data:`WATCH_PROBABILITY` (the median is below the threshold)
    raised_by_risk: bool = False
    #: the modelled causes said alarm, but none of them fits the record (``unexplained`` ≥ 0.5): watch
    capped_by_poor_fit: bool = False
    #: the looseness cause's own verdict, side by side: its probability, its degree and interval were it loose
    looseness: dict[str, Any] = field(default_factory=dict)
    #: ``{"level", "reasons"}`` (:mod:`model.diagnosis.quality`); a ``bad`` record has no state
    quality: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "degree_percent": self.degree_percent,
            "interval_percent": list(self.interval_percent),
            "eccentric_distance_mm": self.eccentric_distance_mm,
            "state": self.state,
            "confidence": self.confidence,
            "method": self.method,
            "template_set_id": self.template_set_id,
            "causes": self.causes,
            "beyond_loss_of_contact": self.beyond_loss_of_contact,
            "power": self.power,
            "goodness_of_fit": self.goodness_of_fit,
            "sensor_gain": self.gain,
            "planet": self.planet,
            "baseline": self.baseline,
            "single_record_state": self.single_record_state,
            "exceedance": self.exceedance,
            "looseness": self.looseness,
            "quality": self.quality,
        }


def highest_density_interval(grid: np.ndarray, post: np.ndarray, probability: float) -> tuple[float, float]:
    """The narrowest span holding ``probability`` of the posterior (its highest-density points) [%].

    Unlike a central interval it reaches the grid's end when the posterior
    piles up there: a healthy record gets [0, …], a plateau […, 90].
    """
    order = np.argsort(post)[::-1]
    count = int(np.searchsorted(np.cumsum(post[order]), probability)) + 1
    chosen = grid[order[:count]]
    return float(chosen.min()), float(chosen.max())


def plateau_start(bank: TemplateBank) -> float | None:
    """The lowest one-planet degree from which the template lines stop changing (the loose ring has lost
    contact with the bore): within PLATEAU_TOLERANCE of each other from there on, at the nominal η."""
    rows = bank.features[1:]
    n = bank.gearbox.gears.planets
    degrees = np.array([r["degree_percent"] for r in rows])
    total = np.array([sum(line["amplitude"] for line in r["carrier_harmonics"] if line["order"] % n) for r in rows])
    for i in range(len(degrees) - 1):
        rest = total[i:]
        if len(rest) >= 2 and np.all(np.abs(rest / rest[0] - 1.0) <= PLATEAU_TOLERANCE):
            return float(degrees[i])
    return None


def _check_planetary_signature(obs: Observation) -> None:
    if not obs.path[0] > PATH_LINE_MIN_SNR * NOISE_READ_FACTOR * obs.path_sigma[0]:
        raise InputError(
            "record",
            "the planet-pass line N f_c does not stand out of the noise: the record carries "
            "no planetary signature to compare (wrong speed, sensor or band?)",
        )


def _mean(grid: np.ndarray, weights: np.ndarray) -> float:
    return float(np.sum(grid * weights) / max(np.sum(weights), 1e-300))


def k_gamma_range(asymmetry: float, planets: int) -> tuple[float, float]:
    """The load-sharing factors K_γ (Eq. 105) a load asymmetry |S| (Eq. 106) allows: from the pattern that
    spreads it most evenly (one planet light: K_γ − 1 = |S|/N) to one planet heavy (K_γ − 1 = 2|S|/N)."""
    return 1.0 + asymmetry / planets, 1.0 + 2.0 * asymmetry / planets


def _looseness_conditional(post: CausePosterior, loose: dict[str, FamilyPosterior]) -> np.ndarray:
    """The degree posterior were the record looseness, on ``post.degree_grid``: each looseness family's own degree
    posterior weighed by its share of the looseness families, the shares from their log evidence and prior (so
    that a record whose looseness probability underflows, a clipped one, still reads a defined degree)."""
    names = [n for n in loose if loose[n].weights is not None]
    if not names:
        return np.zeros(post.degree_grid.size)
    log_w = np.array([math.log(FAMILY_PRIOR[n]) + loose[n].log_evidence for n in names])
    share = np.exp(log_w - logsumexp(log_w))
    out = np.zeros(post.degree_grid.size)
    for n, w in zip(names, share, strict=True):
        fam = loose[n]
        assert fam.parameter is not None and fam.weights is not None  # posterior() sets both together
        out += spread_degree(fam.parameter, w * fam.weights, post.degree_grid)
    return out


def _k_gamma(median: float, lo: float, hi: float, planets: int) -> tuple[float, list[float]]:
    """K_γ of an asymmetry |S|'s median and 90 % interval: the middle of the median's range, and from the low
    end's lightest pattern to the high end's heaviest (:func:`k_gamma_range`)."""
    return round(sum(k_gamma_range(median, planets)) / 2, 4), [
        round(k_gamma_range(lo, planets)[0], 4),
        round(k_gamma_range(hi, planets)[1], 4),
    ]


def _asymmetry_at_record_torque(
    post: CausePosterior, fam: FamilyPosterior, planets: int, rated: tuple[float, float, float]
) -> tuple[float, float, float, float]:
    """The load asymmetry |S| at the record's torque (Eq. 117): median and 90 % interval, and the torque ratio
    T / T_rated they are at. With one power (told), the rated-torque median and interval ``rated`` mapped through its
    torque; with several, each power's S_r posterior mapped through its own torque and pooled on a log grid, at
    the load-sharing family's most probable power's torque."""
    assert fam.parameter is not None and fam.by_power is not None  # posterior() sets both with the weights
    ratios = post.torque_ratio
    by_power = fam.by_power
    top = int(np.argmax(by_power.sum(axis=1)))
    if ratios.size == 1:
        median, lo, hi = (float(v) for v in asymmetry_at_torque(np.array(rated), float(ratios[0]), planets))
        return median, lo, hi, float(ratios[0])
    positive = fam.parameter[fam.parameter > 0]
    values = np.concatenate([asymmetry_at_torque(fam.parameter, float(r), planets) for r in ratios])
    median, lo, hi = _pooled(values, by_power.ravel(), positive.min() / ratios.max(), unloaded_asymmetry(planets), 96)
    return median, lo, hi, float(ratios[top])


def _pooled(values: np.ndarray, mass: np.ndarray, low: float, high: float, size: int) -> tuple[float, float, float]:
    """The median and 90 % interval of posterior ``mass`` at asymmetries ``values``, each put on its nearest point
    of ``size`` log-even points from ``low`` to ``high`` (values beyond them on the ends)."""
    log_lo, log_hi = math.log(low), math.log(high)
    grid = np.exp(np.linspace(log_lo, log_hi, size))
    step = max(log_hi - log_lo, 1e-300) / (size - 1)
    at = np.clip(np.rint((np.log(np.maximum(values, 1e-300)) - log_lo) / step), 0, size - 1).astype(int)
    pooled = np.bincount(at, weights=mass, minlength=size)
    lo, hi = highest_density_interval(grid, pooled / pooled.sum(), INTERVAL_PROBABILITY)
    return weighted_median(grid, pooled), lo, hi


def _rated_asymmetry(
    parameter: np.ndarray, weights: np.ndarray, torque: RecordTorque, planets: int = 3
) -> tuple[float, float, float]:
    """S_r's median and 90 % interval when the record's torque is the templates' × e^u (Eq. 118): each point's
    posterior spread over the S_r values its lines stand for (:func:`rated_asymmetry_nodes`), at most an unloaded
    planet's (Eq. 117's cap), pooled on a log grid."""
    values, given = rated_asymmetry_nodes(parameter, torque)
    values = np.minimum(values, unloaded_asymmetry(planets)).ravel()
    positive = values[values > 0]
    return _pooled(values, (weights[:, None] * given).ravel(), float(positive.min()), float(positive.max()), 160)


def record_torque(
    analysis: Analysis, banks: Sequence[tuple[float, Sequence[tuple[TemplateBank, float]]]]
) -> RecordTorque | None:
    """The record's torque against its templates' (Eq. 118), for a told power (one entry of ``banks``): the
    offset where the templates' point (the banks' weighted torque, neighbouring banks blended) is not the told
    one; σ = ``power_uncertainty_kw`` / ``power_kw`` (the default of :func:`power_uncertainty` when the analysis
    carries none; at most :data:`MAX_TORQUE_LOG_SIGMA`: to first order, the told power is the median). None
    without a told power, whose powers are the grid's own."""
    op = analysis.operating_point
    power = op.get("power_kw")
    if power is None or len(banks) != 1 or not power > 0:
        return None
    parts = banks[0][1]
    gearbox = parts[0][0].gearbox
    total = sum(w for _, w in parts)
    templates = sum(w * torque_ratio(b.gearbox, b.speed_rpm, b.power_kw) for b, w in parts) / total
    record = torque_ratio(gearbox, float(op["speed_rpm"]), float(power))
    told = op["power_uncertainty_kw"] if "power_uncertainty_kw" in op else power_uncertainty(gearbox, power, None)
    offset = math.log(record / templates)
    return RecordTorque(
        offset=0.0 if abs(offset) < 1e-12 else offset,
        sigma=min(float(told or 0.0) / float(power), MAX_TORQUE_LOG_SIGMA),
        record_ratio=record,
        templates_ratio=templates,
    )


def causes_list(post: CausePosterior, bank: TemplateBank, lost_contact_from: float | None) -> list[dict[str, Any]]:
    """``severity.causes``: every cause with its probability and its own estimate, most probable first."""
    n = bank.gearbox.gears.planets
    out: list[dict[str, Any]] = []
    for name in ("healthy", "load_sharing", "torque_ripple"):
        fam = post.families.get(name)
        if fam is None:
            continue
        parameter: dict[str, Any] = {}
        if name == "load_sharing" and fam.weights is not None:
            assert fam.parameter is not None  # posterior() sets a family's parameter grid with its weights
            # the family's parameter is the asymmetry at rated torque S_r; at the record's torque the same errors
            # give |S| = S_r T_rated / T (Eq. 117), over the powers the record may have been at
            rated = weighted_median(fam.parameter, fam.weights)
            rated_lo, rated_hi = highest_density_interval(
                fam.parameter, fam.weights / fam.weights.sum(), INTERVAL_PROBABILITY
            )
            told = post.torque
            if told is None:
                s_median, lo, hi, ratio = _asymmetry_at_record_torque(post, fam, n, (rated, rated_lo, rated_hi))
            else:
                # a told power is a measurement (Eq. 118): the lines fix |S| at the templates' (weighted) torque,
                # the record is at its told power's, and its S_r carries that power's uncertainty
                s_median, lo, hi = (
                    float(v)
                    for v in asymmetry_at_torque(np.array([rated, rated_lo, rated_hi]), told.templates_ratio, n)
                )
                ratio = told.record_ratio
                if not told.exact:
                    rated, rated_lo, rated_hi = _rated_asymmetry(fam.parameter, fam.weights, told, n)
            k_gamma, k_gamma_interval = _k_gamma(s_median, lo, hi, n)
            k_gamma_rated, k_gamma_rated_interval = _k_gamma(rated, rated_lo, rated_hi, n)
            parameter = {
                "load_asymmetry": s_median,
                "load_asymmetry_interval": [lo, hi],
                "k_gamma": k_gamma,
                "k_gamma_interval": k_gamma_interval,
                "torque_ratio": round(ratio, 4),
                "load_asymmetry_at_rated_torque": rated,
                "load_asymmetry_at_rated_torque_interval": [rated_lo, rated_hi],
                "k_gamma_at_rated_torque": k_gamma_rated,
                "k_gamma_at_rated_torque_interval": k_gamma_rated_interval,
            }
        elif name == "torque_ripple" and fam.weights is not None:
            assert fam.parameter is not None  # posterior() sets a family's parameter grid with its weights
            a_median = weighted_median(fam.parameter, fam.weights)
            lo, hi = highest_density_interval(fam.parameter, fam.weights / fam.weights.sum(), INTERVAL_PROBABILITY)
            parameter = {"ripple_1p_percent": 100 * a_median, "interval_percent": [100 * lo, 100 * hi]}
        out.append({"cause": name, "probability": fam.probability, "parameter": parameter})
    loose = {key: post.families[key] for key in LOOSENESS_FAMILIES if key in post.families}
    p_loose = sum(f.probability for f in loose.values())
    if loose:
        grid = post.degree_grid[1:]
        weights = _looseness_conditional(post, loose)[1:]
        counts = {
            "1": loose["looseness_1"].probability if "looseness_1" in loose else 0.0,
            "2": loose["looseness_2"].probability if "looseness_2" in loose else 0.0,
            "all": loose["looseness_all"].probability if "looseness_all" in loose else 0.0,
        }
        parameter = {
            "loose_planets": max(counts, key=lambda k: counts[k]) if p_loose > 0 else None,
            "loose_planets_probability": {k: v / p_loose if p_loose > 0 else 0.0 for k, v in counts.items()},
        }
        if weights.sum() > 0:
            degree = weighted_median(grid, weights)
            lo, hi = highest_density_interval(grid, weights / weights.sum(), INTERVAL_PROBABILITY)
            beyond = lost_contact_from is not None and post.lost_contact_probability(lost_contact_from) >= 0.5 * p_loose
            parameter.update(
                {
                    "degree_percent": degree,
                    "interval_percent": [lo, 100.0 if beyond else hi],
                    "eccentric_distance_mm": degree / 100 * bank.gearbox.chain.max_eccentric_distance * 1e3,
                    "beyond_loss_of_contact": beyond,
                }
            )
        out.append({"cause": "looseness", "probability": p_loose, "parameter": parameter})
    fam = post.families.get("unexplained")
    if fam is not None:
        out.append({"cause": "unexplained", "probability": fam.probability, "parameter": {"best_fit": post.goodness}})
    return sorted(out, key=lambda c: -c["probability"])


def looseness_headline(causes: list[dict[str, Any]], modelled_share: float) -> dict[str, Any]:
    """``severity.looseness``: the looseness cause's probability and its own degree side by side.

    The degree mixture's median (``degree_percent``) sits at 0 % whenever a benign cause keeps half the
    probability, however loose the planet would be; an engineer weighs "40 % loose, with probability 0.4"
    differently from "0 %". ``probability`` is over every cause (as in ``causes``), ``probability_modelled``
    over the modelled ones (``unexplained`` left out, as the state is); the degree, its 90 % interval and the
    eccentric distance are the looseness cause's own (were the planet loose), null without looseness families.
    """
    entry = next((c for c in causes if c["cause"] == "looseness"), None)
    if entry is None:
        return {}
    par = entry["parameter"]
    return {
        "probability": entry["probability"],
        "probability_modelled": min(entry["probability"] / modelled_share, 1.0),
        "degree_percent": par.get("degree_percent"),
        "interval_percent": par.get("interval_percent"),
        "eccentric_distance_mm": par.get("eccentric_distance_mm"),
        "loose_planets": par.get("loose_planets"),
    }


def _banks_templates(obs: Observation, banks: Sequence[tuple[float, Sequence[tuple[TemplateBank, float]]]]) -> list:
    """Templates per power: each a blend of the banks given for it (neighbouring speeds) with their weights."""
    return [(power, blend([(templates_of(bank, obs), w) for bank, w in parts])) for power, parts in banks]


#: A record whose median degree is below the watch threshold is still ``watch`` when the degree reaches the
#: threshold with at least this probability: where one record cannot tell a loose planet from a benign cause
#: (docs/severity-notes.md § The state), the verdict asks for a closer look rather than wait for certainty.
#: ``alarm`` keeps the stricter rule (the median at or above the alarm threshold: more likely than not).
WATCH_PROBABILITY = 0.3

#: With a baseline, a significant change whose looseness probability is at least this, and whose 90 % interval
#: reaches the watch threshold, is watch though its median is below it (docs/severity-notes.md § Baselines).
CHANGE_WATCH_PROBABILITY = 0.9


def _exceedance(grid: np.ndarray, posterior: np.ndarray, thresholds: Thresholds) -> dict[str, float]:
    """The posterior probability that the degree [%] is at or above each state's threshold."""
    return {
        "watch": float(posterior[grid >= thresholds.watch].sum()),
        "alarm": float(posterior[grid >= thresholds.alarm].sum()),
    }


def estimate_severity(
    analysis: Analysis,
    banks: TemplateBank | Sequence[tuple[float, Sequence[tuple[TemplateBank, float]]]],
    thresholds: Thresholds | None = None,
    power_given: bool = True,
    baseline: dict[str, Any] | None = None,
    record_reasons: Sequence[dict[str, Any]] = (),
) -> Severity:
    """Looseness degree with a 90 % interval, state, the competing causes, the quality and the evidence.

    ``record_reasons``: the record's data validation (:func:`model.signal.data_quality.check_record`), part of
    the ``quality``; a ``bad`` quality withholds the state (null) and its confidence, whatever the lines read.

    ``banks`` is one bank, or for each power of the power grid (one entry when the power is given) the
    banks to blend (neighbouring speeds) with their weights. ``baseline`` (``{"id", "classes": {name:
    ClassBaseline json}}``): the asset's own healthy reference; when it covers the record's operating class,
    the state follows the change since it (:func:`compare_with_baseline`).
    """
    from .evidence import evidence_sentences

    thresholds = (thresholds or Thresholds()).validate()
    if isinstance(banks, TemplateBank):
        banks = [(banks.power_kw, [(banks, 1.0)])]
    primary: TemplateBank = banks[0][1][0][0]
    n_planets = primary.gearbox.gears.planets
    obs = observe(analysis, n_planets)
    _check_planetary_signature(obs)
    post = posterior(obs, _banks_templates(obs, banks), torque=record_torque(analysis, banks))
    # the state follows the evidence for looseness among the modelled causes: a record no family explains
    # (``unexplained``) is a statement about the model, reported in the quality and the causes, never a fault
    grid = post.degree_grid
    mix = post.modelled_degree_posterior if post.modelled_degree_posterior is not None else post.degree_posterior
    median = weighted_median(grid, mix)
    lo, hi = highest_density_interval(grid, mix, INTERVAL_PROBABILITY)
    lost_contact_from = plateau_start(primary)
    # beyond loss of contact: more probably than not, the record shows a ring that has lost its bore (the
    # templates' plateau), whatever degree the gearbox's own stiffnesses put that at
    modelled_share = max(sum(f.probability for name, f in post.families.items() if name != "unexplained"), 1e-300)
    beyond = lost_contact_from is not None and post.lost_contact_probability(lost_contact_from) / modelled_share >= 0.5
    if beyond:
        hi = 100.0
    exceedance = _exceedance(grid, mix, thresholds)
    state = thresholds.state(median)
    raised_by_risk = state == "normal" and exceedance["watch"] >= WATCH_PROBABILITY
    if raised_by_risk:
        state = "watch"
    region = {
        "normal": grid < thresholds.watch,
        "watch": (grid >= thresholds.watch) & (grid < thresholds.alarm),
        "alarm": grid >= thresholds.alarm,
    }[state]
    confidence = float(mix[region].sum())
    # alarm needs a model that explains the record: on a record the modelled causes do not fit (the broad model
    # more probable than not), their degree is a reading of the nearest template, not a measurement
    capped_by_poor_fit = state == "alarm" and post.probability("unexplained") >= quality.POOR_FIT_PROBABILITY
    if capped_by_poor_fit:
        state = "watch"
        confidence = float(mix[grid >= thresholds.watch].sum())
    causes = causes_list(post, primary, lost_contact_from)
    power = {
        "given": power_given,
        "grid_kw": post.power_kw.tolist(),
        "posterior": post.power_posterior.tolist(),
        "estimate_kw": _mean(post.power_kw, post.power_posterior),
    }
    planet = locate(analysis, primary, post, state)
    severity = Severity(
        degree_percent=median,
        interval_percent=(lo, hi),
        eccentric_distance_mm=median / 100.0 * primary.gearbox.chain.max_eccentric_distance * 1e3,
        state=state,
        confidence=confidence,
        method=METHOD,
        template_set_id=primary.key,
        causes=causes,
        planet=planet,
        beyond_loss_of_contact=beyond,
        power=power,
        goodness_of_fit=post.goodness,
        posterior=post,
        gain=float(post.goodness.get("gain", 1.0)),
        exceedance=exceedance,
        raised_by_risk=raised_by_risk,
        capped_by_poor_fit=capped_by_poor_fit,
        looseness=looseness_headline(causes, modelled_share),
    )
    if baseline is not None:
        severity.baseline = compare_with_baseline(analysis, obs, banks, baseline, primary, lost_contact_from)
        change = severity.baseline.get("change") if severity.baseline.get("covered") else None
        if change is not None:
            severity.single_record_state = state
            severity.state = thresholds.state(change["degree_percent"])
            # a change that is certainly looseness and may already be at watch level (its interval reaches the
            # watch threshold) is watch, though its median is still under it: what a baseline is for
            if (
                severity.state == "normal"
                and severity.baseline["significant"]
                and severity.baseline["looseness_probability"] >= CHANGE_WATCH_PROBABILITY
                and change["interval_percent"][1] >= thresholds.watch
            ):
                severity.state = "watch"
                severity.baseline["raised_by_change"] = True
            grid = severity.baseline["_grid"]
            mix = severity.baseline.pop("_posterior")
            severity.exceedance = _exceedance(grid, mix, thresholds)
            severity.raised_by_risk = severity.state == "normal" and severity.exceedance["watch"] >= WATCH_PROBABILITY
            if severity.raised_by_risk:
                severity.state = "watch"
            # the record has changed beyond the baseline's scatter and, alone, already reaches watch: the change's
            # shape is the nominal templates' (a loose planet's change can pass for a ripple change), so a
            # significant change does not clear what the record itself raises
            if severity.state == "normal" and severity.baseline["significant"] and state != "normal":
                severity.state = "watch"
                severity.baseline["kept_by_record"] = True
            region = {
                "normal": grid < thresholds.watch,
                "watch": (grid >= thresholds.watch) & (grid < thresholds.alarm),
                "alarm": grid >= thresholds.alarm,
            }[severity.state]
            severity.confidence = float(mix[region].sum())
            history = [
                h
                for h in baseline.get("history") or []
                if h.get("operating_class") == severity.baseline["operating_class"]
            ]
            days = [h["days"] for h in history] + [0.0]
            degrees = [h["degree_percent"] for h in history] + [change["degree_percent"]]
            growth = bl.trend(days, degrees, thresholds.state)
            severity.baseline["trend"] = growth
            order = ("normal", "watch", "alarm")
            if growth and growth["growing"] and order.index(growth["projected_state"]) > order.index(severity.state):
                severity.state = order[order.index(severity.state) + 1]
                severity.baseline["raised_by_trend"] = True
        severity.baseline.pop("_grid", None)
    severity.quality = quality.quality(
        [
            *record_reasons,
            *quality.speed_reasons(analysis.operating_point),
            *quality.signal_reasons(
                float(obs.path[0] / max(obs.path_sigma[0], 1e-300)), PATH_LINE_MIN_SNR * NOISE_READ_FACTOR
            ),
            *quality.fit_reasons(post.probability("unexplained"), post.goodness),
        ]
    )
    if severity.quality["level"] == "bad":
        # the record's artefacts would be read as lines: no verdict, and the answer says what to fix
        severity.state, severity.confidence = None, None
    severity.evidence = evidence_sentences(analysis, obs, post, severity, primary, lost_contact_from)
    return severity


def _over_turns(posts: Sequence[CausePosterior], priors: dict[str, float]) -> tuple[CausePosterior, np.ndarray]:
    """One posterior from one per candidate turn of the record's lines, the turns equally probable a priori:
    each turn weighs by its evidence Z_j = Σ_f prior_f p(change_j | f), P(f) = Σ_j P(j) P(f | j), and the degree,
    η and power mixtures likewise; and the turns' probabilities P(j). Of the families only ``log_evidence`` (the
    mean over turns) and ``probability`` are kept, and no goodness of fit: a change's answer reads no more."""
    log_z = np.array(
        [float(logsumexp([math.log(priors[f]) + fam.log_evidence for f, fam in p.families.items()])) for p in posts]
    )
    weight = np.exp(log_z - log_z.max())
    weight /= weight.sum()

    def mixed(name: str) -> np.ndarray:
        return np.einsum("j,j...->...", weight, np.stack([getattr(p, name) for p in posts]))

    families = {
        name: FamilyPosterior(
            log_evidence=float(logsumexp([p.families[name].log_evidence for p in posts]) - math.log(len(posts))),
            probability=float(sum(w * p.probability(name) for w, p in zip(weight, posts, strict=True))),
        )
        for name in posts[0].families
    }
    combined = replace(
        posts[0],
        families=families,
        degree_posterior=mixed("degree_posterior"),
        eta_posterior=mixed("eta_posterior"),
        power_posterior=mixed("power_posterior"),
        goodness={},
    )
    return combined, weight


def change_likelihood(posts: Sequence[CausePosterior]) -> dict[str, Any]:
    """The change's likelihood of each degree, for the asset's condition (Eq. 112): log p(change | d) on the
    degree grid, the N candidate turns equally probable (their likelihoods averaged), and the broad model's log
    evidence on the same scale; shifted so that the largest of them is 0, and rounded to 1e-6 (a stored answer
    reads back to the same digits)."""
    lls = np.stack([p.degree_log_likelihood for p in posts if p.degree_log_likelihood is not None])
    with np.errstate(divide="ignore"):
        ll = logsumexp(lls, axis=0) - math.log(len(posts))
    broad = float(logsumexp([p.families["unexplained"].log_evidence for p in posts]) - math.log(len(posts)))
    finite = ll[np.isfinite(ll)]
    if finite.size == 0 or not math.isfinite(broad):
        # no degree has a finite likelihood (a change of exactly nothing: a record identical to its baseline's
        # reads as an amplitude of 0, where a Rice density vanishes): the record tells the condition nothing
        return {
            "degree_percent": [float(round(g, 3)) for g in posts[0].degree_grid],
            "log": None,
            "unexplained_log": None,
        }
    top = max(float(np.max(finite)), broad)
    grid = posts[0].degree_grid
    return {
        "degree_percent": [float(round(g, 3)) for g in grid],
        "log": [round(float(v - top), 6) if np.isfinite(v) else None for v in ll],
        "unexplained_log": round(broad - top, 6),
    }


def compare_with_baseline(
    analysis: Analysis,
    obs: Observation,
    banks: Sequence[tuple[float, Sequence[tuple[TemplateBank, float]]]],
    baseline: dict[str, Any],
    bank: TemplateBank,
    lost_contact_from: float | None,
) -> dict[str, Any]:
    """The change since the asset's baseline in the record's operating class, as a looseness degree.

    The record's complex fault lines, turned to the baseline's carrier angle, minus the baseline's mean, are
    weighed (with the change of the transfer-path bands) against the looseness families alone, each laid on
    top of the turbine's own state: no change, a 1P ripple change, one, two or all planets loose
    (:data:`model.diagnosis.causes.CHANGE_PRIOR`). The record's own noise and the baseline's scatter set the
    spread, so the turbine's fixed asymmetries cancel.
    """
    gearbox = bank.gearbox
    n = gearbox.gears.planets
    op = analysis.operating_point
    power = op.get("power_kw")
    power_kw = float(power) if power is not None else float(bank.power_kw)
    result = {"features": analysis.features, "operating_point": {"speed_rpm": op["speed_rpm"], "power_kw": power_kw}}
    record = bl.reading("record", result, n, gearbox.rated_speed_rpm, gearbox.rated_power_w / 1e3)
    classes = baseline.get("classes") or {}
    out: dict[str, Any] = {"baseline_id": baseline["id"], "operating_class": record.operating_class}
    if record.operating_class not in classes:
        out.update(
            covered=False,
            change=None,
            significant=False,
            reason=f"the baseline has no records of operating class {record.operating_class} "
            f"({op['speed_rpm']:.2f} rpm, {power_kw:.0f} kW); it covers {', '.join(sorted(classes))}",
        )
        return out
    base = bl.ClassBaseline.from_json(classes[record.operating_class])
    # whether anything changed: the nearest of the N turns (the least change the record can show)
    delta = bl.change(record, base, n)
    names = tuple(k for k in obs.band_names if k in delta.bands)

    def observed(d: bl.Change) -> Observation:
        return Observation(
            # a change far below its spread reads as CHANGE_FLOOR of it (a record identical to its baseline's,
            # a rig replaying one file, is a change of exactly nothing, where every Rice density vanishes)
            fault=np.maximum(d.lines, CHANGE_FLOOR * d.spread) * obs.path[0],
            fault_sigma=d.spread * obs.path[0] / (math.sqrt(2.0) * NOISE_RICE_SCALE),
            path=obs.path,
            path_sigma=obs.path_sigma,
            bands=np.array([d.bands[k] for k in names]),
            # the baseline's scatter and the record's own noise on each band
            band_sigma=np.array(
                [math.hypot(base.bands_scatter[k], obs.band_sigma[obs.band_names.index(k)]) for k in names]
            ),
            band_names=names,
            orders=obs.orders,
            band_model_error=np.array([BAND_CHANGE_ERROR.get(k, BAND_CHANGE_ERROR_DEFAULT) for k in names]),
        )

    # the record's carrier angle is known to 1/N rev only (the N f_c line's phase), so each of the N turns of its
    # lines onto the baseline's is a candidate, weighed by its evidence; the nearest turn alone reads a large
    # change (a loose planet on a turbine with its own asymmetry and 1P ripple) as a smaller one of another shape
    # (docs/severity-notes.md § Baselines)
    changes = [observed(bl.change(record, base, n, turn=j)) for j in range(n)]
    # the bands the baseline holds may be fewer than the record's (a band at the noise floor in its period): the
    # templates are compared in the same bands as the change, kept per bank and bands like the record's own
    templates = _banks_templates(changes[0], banks)
    posts = [posterior(c, templates, priors=CHANGE_PRIOR, relative_bands=True) for c in changes]
    post, turns = _over_turns(posts, CHANGE_PRIOR)
    likelihood = change_likelihood(posts)
    grid, mix = post.degree_grid, post.degree_posterior
    median = weighted_median(grid, mix)
    lo, hi = highest_density_interval(grid, mix, INTERVAL_PROBABILITY)
    if lost_contact_from is not None and median >= lost_contact_from:
        hi = 100.0
    causes: list[dict[str, Any]]
    causes = sorted(
        (
            {
                "cause": name.split("_")[0]
                if name.startswith("looseness")
                else ("no_change" if name == "healthy" else name),
                "family": name,
                "probability": fam.probability,
            }
            for name, fam in post.families.items()
        ),
        key=lambda c: -c["probability"],
    )
    out.update(
        covered=True,
        change={"degree_percent": median, "interval_percent": [lo, hi]},
        significant=bool(delta.significant),
        p_value=delta.p_value,
        chi2=delta.chi2,
        dof=delta.dof,
        records=len(base.diagnosis_ids),
        reference=bl.class_reference(base),
        change_causes=causes,
        looseness_probability=post.looseness_probability,
        turn_probabilities=turns.tolist(),
        likelihood=likelihood,
        _grid=grid,
        _posterior=mix,
    )
    return out
