"""A turbine's condition from its history: the looseness degree fused over its records (docs/model.md § 8.5).

One record cannot tell a loose planet from a light one (both write the same
k f_c lines); a record compared with the turbine's own baseline tells what
changed, but with an interval of some twenty points. What separates them is
time: pin errors are fixed at assembly, a loose fit grows. So the condition
is a posterior over the *path* of the degree, not over one record's degree.

The path. A healthy gearbox has degree 0. Looseness starts at an onset time
t₀ (a prior rate :data:`ONSET_RATE_PER_YEAR`) and grows at a rate r ≥ 0
[%/day] (a log-uniform prior over :data:`GROWTH_RATES`), so that

    d(t) = min(r (t − t₀), 100 %)   for t > t₀,   0 before                (111)

Every record i at time t_i contributes its likelihood of change since the
baseline at its own operating point, ℓ_i(d) = log p(record_i | d) (Eq. 112,
:attr:`model.diagnosis.causes.CausePosterior.degree_log_likelihood`, mixed
over the N candidate turns), and the posterior of a path is

    log p(t₀, r | records) = log π(t₀, r) + τ Σ_i ℓ̃_i(r (t_i − t₀))       (113)

with ℓ̃_i = log[(1 − ε) e^{ℓ_i} + ε e^{u_i}] the record's likelihood with a
share ε of "no modelled cause fits" (u_i, the broad model's evidence: a
record the causes do not describe moves nothing), and τ ≤ 1 the weight of
one record (:data:`RECORD_WEIGHT`: records of one turbine share its model
error, so they are not independent evidence). A sum over records does not
depend on their order: records are sorted by time and id first, so any
arrival order gives the same floating-point result.

A sustained change that no modelled cause describes is evidence that
*something* changed, though not of a degree: a second channel. Record i is
*unexplained* (c_i = 1) when the broad model beats every modelled cause by
:data:`UNEXPLAINED_MARGIN` (u_i − max_d ℓ_i(d) ≥ b). A healthy turbine's
records are unexplained at a rate p₀ of its own, a changed one's at a higher
p₁; with an unexplained change from t_u (prior onset rate
:data:`UNEXPLAINED_ONSET_RATE_PER_YEAR`, no earlier than
:data:`UNEXPLAINED_BEFORE_DAYS` into the episode, so that p₀ is the
turbine's own),

    p(c | t_u) = BB(c_{t_i < t_u}; α₀, β₀) BB(c_{t_i ≥ t_u}; α₁, β₁)
    p(c | none by now) = (1 − h) BB(c; α₀, β₀) + h BB(c; α₁, β₁)                                    (115)

with BB the Beta–Bernoulli marginal of a sequence (p₀ ~ Beta(α₀, β₀),
p₁ ~ Beta(α₁, β₁): :data:`UNEXPLAINED_RATE_BEFORE`, :data:`UNEXPLAINED_RATE_AFTER`),
and h (:data:`UNEXPLAINED_STEADY_SHARE`) the share of healthy turbines whose
records are unexplained as often as a changed one's. A turbine unexplained as
often as it ever was is not changed, whatever its rate.

A turbine's records share its model error (its pins, path and constants), so
they read its true degree d through a scale of its own, d_read = s d, with
ln s ~ N(0, σ_s²) over turbines (:data:`READING_SCALE_SIGMA`). The paths'
rates are flat in log r, so the records' paths are paths of the read degree,
and the true degree's probabilities follow from them:

    P(d ≥ x) = Σ_k w_k P(d_read ≥ s_k x)                                                    (116)

over Gauss–Hermite nodes s_k (weights w_k); the degree's posterior, the
growth and the projected alarm are read through s the same way.

The state rule (Eq. 114), in one sentence: *a state is entered when the fused
probability that the degree is at or above its threshold reaches*
:data:`ENTER_PROBABILITY` *and left only when that probability falls below*
:data:`LEAVE_PROBABILITY` *or at a maintenance event*; for watch, an
unexplained change counts with the degree at or above the watch threshold,
P = P(d ≥ 20 %) + (1 − P(d ≥ 20 %)) P(U), the two channels' evidence being
independent (an alarm needs a degree). It is applied record by record in time order, so
one noisy record neither raises nor clears it.

Record by record. The sums are carried from one record to the next by a :class:`PathFilter`: at each record
the onset grid ends at that record (the paths whose onset is still ahead read degree 0, with the healthy path),
so a record costs one pass over the onsets, and the state after it is what the records up to it say. The
service keeps an asset's filter between its records; :func:`fuse` runs one over a whole history.

Pure numerical code: times are seconds since the epoch (UTC), degrees in %.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .numerics import logsumexp

#: Prior rate of looseness onset [1/turbine-year]: of the order of the gearbox failure rates reported for
#: multi-MW turbines (a few in a hundred to a few in ten per turbine-year); a prior, not a fleet statistic
ONSET_RATE_PER_YEAR = 0.1
#: Growth rates a loose fit may have [%/day], log-spaced (6.7 % apart), flat prior in log r: from 0.02 (50 % in
#: seven years) to 10 (50 % in five days): the fast-developing fault of the literature sits in the middle
GROWTH_RATES = np.geomspace(0.02, 10.0, 96)
#: A record's share of "no modelled cause fits" (ε of Eq. 113), the change prior's ``unexplained``
UNEXPLAINED_SHARE = 0.02
#: τ of Eq. 113: how much one record weighs (its log likelihood's factor)
RECORD_WEIGHT = 1.0
#: Prior rate of an unexplained change's onset [1/turbine-year] (Eq. 115): a sustained change no modelled cause
#: describes (a fault outside the bank, a new path, a failing sensor that still passes the checks) is as rare as
#: the looseness onset
UNEXPLAINED_ONSET_RATE_PER_YEAR = 0.1
#: b of Eq. 115 [nats]: a record is unexplained when the broad model beats every modelled cause by this much
UNEXPLAINED_MARGIN = 10.0  # tuning split: no healthy record of the perturbed world, 95 % of loose literature ones
#: (α₀, β₀) and (α₁, β₁) of Eq. 115: the rate of unexplained records of a healthy turbine and after a change,
#: Beta distributions fitted by their moments to the tuning split's turbines (benchmarks/condition_constants.py:
#: both worlds' healthy turbines; the literature world's loose ones at 20 % and more)
UNEXPLAINED_RATE_BEFORE = (0.06, 0.60)
UNEXPLAINED_RATE_AFTER = (1.95, 0.11)
#: h of Eq. 115: the share of healthy turbines whose records are unexplained as often as a changed one's (rate
#: ≥ 0.5 on the tuning split: 25 of 195); without a change, a turbine's rate is one of theirs with this weight,
#: so a turbine unexplained from its first record on is not read as changed
UNEXPLAINED_STEADY_SHARE = 0.13
#: An unexplained change starts no earlier than this far into the episode [days]: its records before are the
#: turbine's own rate p₀
UNEXPLAINED_BEFORE_DAYS = 7.0
#: σ of ln s, a turbine's reading scale (Eq. 116): the spread over turbines of how one turbine's records read its
#: true degree of change, shared by all of them (its pins, path and constants); 0 weighs records as if the
#: reading were exact. Set on the tuning split by the fused degree's interval coverage (docs/validation-fleet.md)
READING_SCALE_SIGMA = 0.12  # tuning split: 0.26 covered 100 %, 0.12 covered 85 % at 30 % and 83 % at 50 %
#: Gauss–Hermite nodes over ln s
READING_SCALE_NODES = 7
#: Eq. 114: a state is entered at this probability of its threshold, and left below LEAVE_PROBABILITY
ENTER_PROBABILITY = 0.5
LEAVE_PROBABILITY = 0.1
#: Eq. 114 in one sentence, as the answer states it
RULE = (
    "A state is entered when the fused probability that the degree is at or above its threshold (watch 20 %, "
    "alarm 50 %) reaches 0.5, and left only when that probability falls below 0.1 or at a maintenance event; "
    "for watch, a sustained change that no modelled cause explains counts with the degree at or above 20 %."
)
#: The onset grid's step [days] (finer onsets are not told apart by records a few hours apart) and most points
#: (the step doubles when an episode outgrows them: :func:`onset_step_days`)
ONSET_STEP_DAYS = 0.5
ONSET_POINTS_MAX = 2000
#: The stored form of a :class:`PathFilter` (part of its :func:`fingerprint`)
FILTER_VERSION = 1
INTERVAL_PROBABILITY = 0.90
#: The most points of the fused degree's band over time an answer carries
PATH_POINTS = 200
DAY_S = 86400.0
#: The degree grid of the answer's posterior [%]
DEGREE_GRID = np.arange(0.0, 100.0 + 1e-9, 0.5)
#: Event types that mean the fit is new (the condition restarts healthy) and ones that change only the path
RESET_EVENTS = ("maintenance", "bearing_replaced")
RELEARN_EVENTS = ("maintenance", "bearing_replaced", "sensor_replaced")


@dataclass(frozen=True)
class Evidence:
    """One record's reading of change since the baseline: its time [s since the epoch], its id (the tie-break of
    equal times), ``log_likelihood`` on ``degree_percent`` (ℓ_i of Eq. 113, any additive constant) and the
    broad model's log evidence on the same scale (u_i)."""

    at_s: float
    diagnosis_id: str
    degree_percent: np.ndarray
    log_likelihood: np.ndarray
    unexplained_log_evidence: float = -np.inf
    quality: str = "good"


@dataclass
class Condition:
    """The fused condition of an asset (the answer's ``condition``)."""

    state: str  # "learning", "normal", "watch" or "alarm"
    degree_percent: float | None = None
    interval_percent: tuple[float, float] | None = None
    looseness_probability: float | None = None
    #: P(a sustained change no modelled cause describes) (Eq. 115)
    unexplained_change_probability: float | None = None
    exceedance: dict[str, float] = field(default_factory=dict)
    since: float | None = None  # s since the epoch: when the state left normal (None while normal)
    onset_at: float | None = None  # median onset of the looseness paths [s since the epoch], when P ≥ 0.5
    growth_percent_per_30d: float | None = None
    growth_interval_percent_per_30d: tuple[float, float] | None = None
    projected_alarm_at: float | None = None
    projected_alarm_interval: tuple[float, float] | None = None
    records: int = 0
    first_at: float | None = None
    last_at: float | None = None
    episode_start: float | None = None
    quality: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    #: (time [s since the epoch], median, 90 % interval low, high [%]) after records along the episode, at most
    #: PATH_POINTS of them: the fused degree's band over time
    path: list[tuple[float, float, float, float]] = field(default_factory=list)
    posterior: np.ndarray | None = field(default=None, repr=False)  # on DEGREE_GRID

    def as_dict(self) -> dict[str, Any]:
        iso = _iso
        return {
            "state": self.state,
            "degree_percent": self.degree_percent,
            "interval_percent": list(self.interval_percent) if self.interval_percent else None,
            "looseness_probability": self.looseness_probability,
            "unexplained_change_probability": self.unexplained_change_probability,
            "exceedance": self.exceedance,
            "since": iso(self.since),
            "onset_at": iso(self.onset_at),
            "growth_percent_per_30d": self.growth_percent_per_30d,
            "growth_interval_percent_per_30d": list(self.growth_interval_percent_per_30d)
            if self.growth_interval_percent_per_30d
            else None,
            "projected_alarm_at": iso(self.projected_alarm_at),
            "projected_alarm_interval": [iso(t) for t in self.projected_alarm_interval]
            if self.projected_alarm_interval
            else None,
            "records": self.records,
            "first_at": iso(self.first_at),
            "last_at": iso(self.last_at),
            "episode_start": iso(self.episode_start),
            "quality": self.quality,
            "path": [{"at": iso(t), "degree_percent": m, "interval_percent": [lo, hi]} for t, m, lo, hi in self.path],
        }


def _iso(t: float | None) -> str | None:
    if t is None:
        return None
    import datetime as dt

    return dt.datetime.fromtimestamp(t, dt.UTC).isoformat().replace("+00:00", "Z")


def _sorted_unique(evidence: Sequence[Evidence]) -> list[Evidence]:
    """The records in time order (ties by id), each id once: the order the filter reads, whatever the arrival."""
    seen: dict[str, Evidence] = {}
    for e in evidence:
        seen.setdefault(e.diagnosis_id, e)
    return sorted(seen.values(), key=lambda e: (e.at_s, e.diagnosis_id))


def record_terms(e: Evidence, degrees: np.ndarray) -> tuple[np.ndarray, float]:
    """ℓ̃_i at ``degrees`` [%] (Eq. 113), less its maximum, and the margin u_i − max_d ℓ_i(d) by which the broad
    model beats every modelled cause [nats] (Eq. 115; −inf without a broad model)."""
    grid = np.asarray(e.degree_percent, dtype=float)
    ll = np.asarray(e.log_likelihood, dtype=float)
    finite = np.isfinite(ll)
    # a degree a family does not reach reads as the nearest it does (the record says nothing finer there)
    g, v = grid[finite], ll[finite]
    if g.size == 0:
        return np.zeros(np.shape(degrees)), -math.inf
    at = np.clip(degrees, g[0], g[-1])
    out = np.interp(at, g, v)
    # degree 0 (a healthy path) is the grid's own first value when it is finite
    if finite[0]:
        out = np.where(np.asarray(degrees) <= 0.0, ll[0], out)
    u = float(e.unexplained_log_evidence)
    best = float(v.max())
    top = max(best, u)
    table = np.logaddexp(math.log1p(-UNEXPLAINED_SHARE) + out - top, math.log(UNEXPLAINED_SHARE) + u - top)
    return table, u - best


class _UnexplainedChannel:
    """Eq. 115 over the onsets a filter has passed: the Beta–Bernoulli change point of a turbine's rate of
    unexplained records.

    Each marginal is kept as its running log, one record's predictive probability at a time:
    BB(c₁…c_n c; α, β) = BB(c₁…c_n; α, β) × ((α + k) or (β + n − k)) / (α + β + n). An onset not yet passed
    has seen only "before" records, so its marginal is the running one over every record (``bb_before``); when a
    record passes it, it starts its own "after" counts from there."""

    def __init__(self, start: float, step_days: float) -> None:
        self.p_point = 1.0 - math.exp(-UNEXPLAINED_ONSET_RATE_PER_YEAR * step_days / 365.25)
        self.first_allowed = start + UNEXPLAINED_BEFORE_DAYS * DAY_S
        self.log_bb = np.zeros(0)  # log BB(before) + log BB(after), by passed onset
        self.n_after = np.zeros(0)
        self.k_after = np.zeros(0)
        self.allowed = np.zeros(0, dtype=bool)
        self.bb_before = self.bb_after = 0.0  # log BB(all records) at the rates before and after a change
        self.n = self.k = 0.0

    @staticmethod
    def _log_predictive(k: Any, n: Any, ab: tuple[float, float], c: float) -> Any:
        a, b = ab
        return np.log((a + k if c else b + n - k) / (a + b + n))

    def pass_onsets(self, onsets: np.ndarray) -> None:
        """The record about to be counted is the first after ``onsets`` [s since the epoch]."""
        grow = onsets.size
        self.log_bb = np.concatenate((self.log_bb, np.full(grow, self.bb_before)))
        self.n_after = np.concatenate((self.n_after, np.zeros(grow)))
        self.k_after = np.concatenate((self.k_after, np.zeros(grow)))
        self.allowed = np.concatenate((self.allowed, onsets >= self.first_allowed))

    def add(self, unexplained: bool) -> float:
        """Count a record (c_i: ``unexplained``), after every onset passed, and return P(an unexplained change by
        now): the onsets passed against "none by now" (prior 1 − p A, A the onsets allowed so far), whose rate is
        the turbine's own p₀ or, with weight h, a steady rate like a changed one's."""
        c = 1.0 if unexplained else 0.0
        self.log_bb += self._log_predictive(self.k_after, self.n_after, UNEXPLAINED_RATE_AFTER, c)
        self.n_after += 1.0
        self.k_after += c
        self.bb_before += float(self._log_predictive(self.k, self.n, UNEXPLAINED_RATE_BEFORE, c))
        self.bb_after += float(self._log_predictive(self.k, self.n, UNEXPLAINED_RATE_AFTER, c))
        self.n, self.k = self.n + 1.0, self.k + c
        changed = _logsumexp(self.log_bb[self.allowed]) + math.log(self.p_point)
        if not math.isfinite(changed):
            return 0.0
        h = UNEXPLAINED_STEADY_SHARE
        log_none = math.log(max(1.0 - self.p_point * int(self.allowed.sum()), 1e-12))
        rest = log_none + float(np.logaddexp(math.log1p(-h) + self.bb_before, math.log(h) + self.bb_after))
        return 1.0 / (1.0 + math.exp(rest - changed))


def _logsumexp(x: np.ndarray) -> float:
    """log Σ e^x of a 1-D array (−inf when empty or all −inf), without scipy's per-call overhead."""
    return float(logsumexp(x))


def reading_scales(sigma: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The nodes s_k and weights w_k of Eq. 116 (ln s ~ N(0, σ²), Gauss–Hermite); one node s = 1 when σ = 0."""
    return _reading_scales(READING_SCALE_SIGMA if sigma is None else sigma, READING_SCALE_NODES)


@functools.lru_cache(maxsize=8)
def _reading_scales(sigma: float, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    if sigma <= 0.0:
        scales, weights = np.ones(1), np.ones(1)
    else:
        x, w = np.polynomial.hermite_e.hermegauss(nodes)
        scales, weights = np.exp(sigma * x), w / w.sum()
    scales.flags.writeable = weights.flags.writeable = False
    return scales, weights


def _true_mass(read_mass: np.ndarray, scales: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Mass on DEGREE_GRID of the read degree, as mass of the true degree d = d_read / s (Eq. 116)."""
    if scales.size == 1 and scales[0] == 1.0:
        return read_mass
    n = DEGREE_GRID.size
    at = np.clip(np.rint(np.arange(n)[None, :] / scales[:, None]), 0, n - 1).astype(np.intp)
    return np.bincount(at.ravel(), weights=(weights[:, None] * read_mass[None, :]).ravel(), minlength=n)


def _tail_at(read_mass: np.ndarray, x: float, scales: np.ndarray, weights: np.ndarray, per_step: float) -> float:
    """Σ_k w_k P(d_read ≥ s_k x) of Eq. 116 on unnormalised ``read_mass`` over DEGREE_GRID."""
    tail = np.cumsum(read_mass[::-1])[::-1]
    at = np.ceil(scales * x * per_step - 1e-9).astype(np.intp)
    inside = at < tail.size
    return float(np.sum(weights[inside] * tail[np.maximum(at[inside], 0)]))


def _hdi(grid: np.ndarray, mass: np.ndarray, probability: float) -> tuple[float, float]:
    """The narrowest interval of grid points holding ``probability`` of ``mass`` (a unimodal posterior)."""
    order = np.argsort(-mass, kind="stable")
    total = mass.sum()
    keep = order[: int(np.searchsorted(np.cumsum(mass[order]), probability * total)) + 1]
    return float(grid[keep].min()), float(grid[keep].max())


#: Paths lighter than this share of the mean path weight are left out of the growth's, onset's and projected alarm's
#: quantiles (together under 1e-16 of the whole: below the rounding of its sum)
QUANTILE_NEGLIGIBLE = 1e-16
#: Above four times this many values, a weighted quantile is found in this many equal-width buckets of value, and
#: only the bucket it falls in is sorted (the paths' projected alarm dates are some half a million a year)
QUANTILE_BUCKETS = 1024


def _quantiles(values: np.ndarray, weights: np.ndarray, qs: Sequence[float]) -> list[float]:
    """The weighted quantiles ``qs`` of ``values``: for each q, the smallest value whose cumulative weight (in
    value order, ties in index order) reaches q of the total. The buckets give the same value as sorting all of
    them: they keep the values' order, and only the summation order of the weights differs."""
    total = max(float(weights.sum()), 1e-300)
    if values.size > 4 * QUANTILE_BUCKETS:
        lo, hi = float(values.min()), float(values.max())
        if hi > lo:
            bucket = np.minimum(((values - lo) * (QUANTILE_BUCKETS / (hi - lo))).astype(np.intp), QUANTILE_BUCKETS - 1)
            mass = np.bincount(bucket, weights=weights, minlength=QUANTILE_BUCKETS)
            reached = np.cumsum(mass)
            out = []
            for q in qs:
                b = min(int(np.searchsorted(reached, q * total)), QUANTILE_BUCKETS - 1)
                inside = np.flatnonzero(bucket == b)
                if inside.size == 0:
                    break
                order = inside[np.argsort(values[inside], kind="stable")]
                cdf = (reached[b] - mass[b] + np.cumsum(weights[order])) / total
                out.append(float(values[order][min(int(np.searchsorted(cdf, q)), order.size - 1)]))
            if len(out) == len(qs):
                return out
    order = np.argsort(values, kind="stable")
    cdf = np.cumsum(weights[order]) / total
    return [float(values[order][min(int(np.searchsorted(cdf, q)), values.size - 1)]) for q in qs]


def onset_step_days(span_days: float) -> float:
    """The onset grid's step [days] for an episode ``span_days`` long: ONSET_STEP_DAYS, doubled until the span
    takes at most ONSET_POINTS_MAX onsets (so a filter keeps its grid for 1000 days, then 2000, …)."""
    step = ONSET_STEP_DAYS
    while span_days / step > ONSET_POINTS_MAX:
        step *= 2.0
    return step


def fingerprint() -> str:
    """The constants and the code a filter's sums depend on: a kept filter (:meth:`PathFilter.to_bytes`) is read
    back only under the same ones (this module's source among them, so that a release that changes how a record
    is weighed fuses each history again once)."""
    import hashlib

    parts = (
        FILTER_VERSION,
        ONSET_RATE_PER_YEAR,
        GROWTH_RATES.tobytes().hex(),
        UNEXPLAINED_SHARE,
        RECORD_WEIGHT,
        UNEXPLAINED_ONSET_RATE_PER_YEAR,
        UNEXPLAINED_MARGIN,
        UNEXPLAINED_RATE_BEFORE,
        UNEXPLAINED_RATE_AFTER,
        UNEXPLAINED_STEADY_SHARE,
        UNEXPLAINED_BEFORE_DAYS,
        READING_SCALE_SIGMA,
        READING_SCALE_NODES,
        ENTER_PROBABILITY,
        LEAVE_PROBABILITY,
        ONSET_STEP_DAYS,
        ONSET_POINTS_MAX,
        PATH_POINTS,
        DEGREE_GRID.tobytes().hex(),
        EVIDENCE_WINDOW_DAYS,
        QUANTILE_NEGLIGIBLE,
        _SOURCE_DIGEST,
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


def _source_digest() -> str:
    import hashlib
    from pathlib import Path

    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


#: This module's source: a filter kept by another version of the code is not read back
_SOURCE_DIGEST = _source_digest()


class PathFilter:
    """Eqs. 111, 113–116 record by record: the posterior over the paths, the unexplained channel and the state,
    carried from one record to the next, so that a new record costs one pass over the onsets (not over the
    history). :func:`fuse` is this filter run over a history; a filter kept after some records
    (:meth:`to_bytes`) and given the rest gives the same digits.

    The onset grid is ``start`` + k ``step_days`` [days], k = 0, 1, …; at each record it ends at the record
    (the onsets after it are not yet in the model: their paths read degree 0, as the healthy path does, and are
    counted with it), so no record's state depends on how long the history will be."""

    def __init__(
        self, start_s: float, step_days: float, watch_percent: float = 20.0, alarm_percent: float = 50.0
    ) -> None:
        self.start = float(start_s)
        self.step = float(step_days)
        self.watch = float(watch_percent)
        self.alarm = float(alarm_percent)
        p_onset = 1.0 - math.exp(-ONSET_RATE_PER_YEAR * self.step / 365.25)
        self.p_onset = p_onset
        self.log_prior_path = math.log(p_onset) - math.log(GROWTH_RATES.size)
        self._log_path = np.zeros((0, GROWTH_RATES.size))  # by passed onset and rate; rows beyond ``active`` spare
        self.active = 0  # onsets passed
        self.log_healthy = 0.0  # Σ_i τ ℓ̃_i(0): every path not yet begun, and the healthy one
        self.channel = _UnexplainedChannel(self.start, self.step)
        self.p_unexplained = 0.0
        self.state = "normal"
        self.since: float | None = None
        self.history: list[dict[str, Any]] = []
        self.path_every = 1
        self.path: list[tuple[int, float, float, float, float]] = []  # (record index, time, median, low, high)
        self.records = 0
        self.first_at: float | None = None
        self.last_key: tuple[float, str] | None = None  # the newest record given, of any quality
        self.last_mass: np.ndarray | None = None  # the newest record's read degree, unnormalised, on DEGREE_GRID
        self.recent: list[tuple[float, str]] = []  # (time, quality) of the last EVIDENCE_WINDOW_DAYS's records

    def onsets(self, count: int) -> np.ndarray:
        """The first ``count`` onsets [s since the epoch]."""
        return self.start + DAY_S * (np.arange(count) * self.step)

    def reached(self, t: float) -> int:
        """How many onsets are at or before ``t`` [s since the epoch]."""
        if t < self.start:
            return 0
        k = int((t - self.start) / (DAY_S * self.step))
        while self.start + DAY_S * ((k + 1) * self.step) <= t:
            k += 1
        while k >= 0 and self.start + DAY_S * (k * self.step) > t:
            k -= 1
        return k + 1

    def _pass(self, reached: int) -> None:
        """Onsets up to ``reached`` begin their paths: each takes the prior and the healthy sum so far."""
        if reached > self._log_path.shape[0]:
            grown = np.zeros((max(reached, 2 * self._log_path.shape[0], 64), GROWTH_RATES.size))
            grown[: self.active] = self._log_path[: self.active]
            self._log_path = grown
        self._log_path[self.active : reached] = self.log_prior_path + self.log_healthy
        self.channel.pass_onsets(self.onsets(reached)[self.active :])
        self.active = reached

    def add(self, e: Evidence) -> None:
        """Weigh the next record (its time and id after every record before): Eqs. 113–115, then the state (114)."""
        key = (e.at_s, e.diagnosis_id)
        if self.last_key is not None and key <= self.last_key:
            raise ValueError(f"record {e.diagnosis_id} is not after {self.last_key[1]}: a filter takes them in order")
        self.last_key = key
        if e.quality == "bad" or e.at_s < self.start:
            return
        table, margin = record_terms(e, DEGREE_GRID)
        reached = self.reached(e.at_s)
        if reached > self.active:
            self._pass(reached)
        active = self.active
        rates = GROWTH_RATES[None, :]
        per_step = 1.0 / (DEGREE_GRID[1] - DEGREE_GRID[0])
        # each path's degree at the record (Eq. 111), as an index into the record's ℓ̃ on DEGREE_GRID
        idx = np.clip(
            np.rint((rates * (e.at_s / DAY_S) - (self.onsets(active)[:, None] / DAY_S) * rates) * per_step),
            0,
            DEGREE_GRID.size - 1,
        ).astype(np.intp)
        log_path = self._log_path[:active]
        log_path += RECORD_WEIGHT * table[idx]
        self.log_healthy += RECORD_WEIGHT * float(table[0])
        self.p_unexplained = self.channel.add(margin >= UNEXPLAINED_MARGIN)
        # degree 0: the healthy path and the paths not yet begun, prior 1 − p × (onsets passed)
        log_zero = math.log(max(1.0 - self.p_onset * active, 1e-12)) + self.log_healthy
        top = max(float(log_path.max()) if active else -math.inf, log_zero)
        read_mass = np.bincount(idx.ravel(), weights=np.exp(log_path - top).ravel(), minlength=DEGREE_GRID.size)
        read_mass[0] += math.exp(log_zero - top)
        total = float(read_mass.sum())
        scales, scale_w = reading_scales()
        exceed = {
            "alarm": _tail_at(read_mass, self.alarm, scales, scale_w, per_step) / total,
            "watch": _tail_at(read_mass, self.watch, scales, scale_w, per_step) / total,
            "unexplained_change": self.p_unexplained,
        }
        i = self.records
        self.records += 1
        if self.first_at is None:
            self.first_at = e.at_s
        self.last_mass = read_mass
        if i % self.path_every == 0:
            self.path.append((i, e.at_s, *_degree_summary(_true_mass(read_mass, scales, scale_w))))
            if len(self.path) >= PATH_POINTS:
                self.path_every *= 2
                self.path = [p for p in self.path if p[0] % self.path_every == 0]
        self.recent = [r for r in self.recent if r[0] >= e.at_s - EVIDENCE_WINDOW_DAYS * DAY_S]
        self.recent.append((e.at_s, e.quality))
        new = _next_state(self.state, exceed)
        if new != self.state:
            # watch entered from normal on the unexplained change, where the degree alone would not have done it
            alone = self.state == "normal" and new == "watch" and exceed["watch"] < ENTER_PROBABILITY
            reason = "unexplained" if alone else "degree"
            self.history.append(
                {"at": _iso(e.at_s), "from": self.state, "to": new, "diagnosis_id": e.diagnosis_id, "reason": reason}
            )
            if self.state == "normal":
                self.since = e.at_s
            self.state = new

    def condition(self, now_s: float | None = None, learning: dict[str, Any] | None = None) -> Condition:
        """The condition after the records given, its degree read at ``now_s`` (default: the newest record's)."""
        if not self.records:
            return Condition(state="learning", quality={"level": "none", "learning": learning or {}})
        assert self.first_at is not None and self.last_mass is not None
        t_last = self.recent[-1][0]
        now = max(now_s if now_s is not None else t_last, t_last)
        count = max(self.reached(now), self.active)
        rates = GROWTH_RATES
        onsets = self.onsets(count)
        T0, R = np.meshgrid(onsets, rates, indexing="ij")  # (onsets, rates)
        log_path = np.full(T0.shape, self.log_prior_path + self.log_healthy)  # onsets after the newest record
        log_path[: self.active] = self._log_path[: self.active]
        log_h = math.log(max(1.0 - self.p_onset * count, 1e-12)) + self.log_healthy
        scales, scale_w = reading_scales()
        per_step = 1.0 / (DEGREE_GRID[1] - DEGREE_GRID[0])
        # the degree now, its posterior and what follows from the paths
        degree_now = np.minimum(np.maximum(R * (now - T0) / DAY_S, 0.0), 100.0)
        norm = float(np.logaddexp(log_h, logsumexp(log_path)))
        w_path = np.exp(log_path - norm)
        w_h = math.exp(log_h - norm)
        idx = np.clip(np.rint(degree_now * per_step).astype(np.intp), 0, DEGREE_GRID.size - 1)
        read = np.bincount(idx.ravel(), weights=w_path.ravel(), minlength=DEGREE_GRID.size)
        read[0] += w_h
        exceed_now = {
            "watch": _tail_at(read, self.watch, scales, scale_w, per_step),
            "alarm": _tail_at(read, self.alarm, scales, scale_w, per_step),
        }
        post = _true_mass(read, scales, scale_w)
        post = post / post.sum()
        median, *bounds = _degree_summary(post)
        interval = (bounds[0], bounds[1])
        loose = degree_now > 0
        p_loose = float(w_path[loose].sum())
        path = [p[1:] for p in self.path]
        if self.path[-1][0] != self.records - 1:
            path.append((t_last, *_degree_summary(_true_mass(self.last_mass, scales, scale_w))))
        out = Condition(
            state=self.state,
            degree_percent=median,
            interval_percent=interval,
            looseness_probability=p_loose,
            unexplained_change_probability=self.p_unexplained,
            exceedance=exceed_now,
            since=self.since if self.state != "normal" else None,
            records=self.records,
            first_at=self.first_at,
            last_at=t_last,
            episode_start=self.start,
            history=[dict(h) for h in self.history],
            path=path,
            posterior=post,
        )
        if p_loose >= 0.5:
            wl, t0, r, d_now = w_path[loose], T0[loose], R[loose], degree_now[loose]
            # the quantiles below leave out the paths that weigh less than 1e-16 of the mean: all of them together
            # less than 1e-16 of the whole, under the rounding of its sum, and most of the paths after a few weeks
            kept = wl >= QUANTILE_NEGLIGIBLE * float(wl.sum()) / wl.size
            wl, t0, r, d_now = wl[kept], t0[kept], r[kept], d_now[kept]
            # over the reading scales (Eq. 116): the true growth is r / s, and the true degree reaches the alarm
            # when the read one reaches s × alarm, at t₀ + s alarm / r
            read_alarm = self.alarm * scales[None, :]
            wk = (wl[:, None] * scale_w[None, :]).ravel()
            growth = (r[:, None] * 30.0 / scales[None, :]).ravel()
            q = _quantiles(growth, wk, (0.05, 0.5, 0.95))
            out.growth_percent_per_30d = q[1]
            out.growth_interval_percent_per_30d = (q[0], q[2])
            out.onset_at = _quantiles(t0, wl, (0.5,))[0]
            below = (d_now[:, None] < read_alarm).ravel()
            if exceed_now["alarm"] < 0.5 and wk[below].sum() > 0:
                t_alarm = (t0[:, None] + read_alarm / r[:, None] * DAY_S).ravel()
                qa = _quantiles(t_alarm[below], wk[below], (0.05, 0.5, 0.95))
                out.projected_alarm_at = qa[1]
                out.projected_alarm_interval = (qa[0], qa[2])
        out.quality = evidence_quality(self.recent, now)
        return out

    def to_bytes(self) -> bytes:
        """The filter as a NumPy archive (no pickle: :meth:`from_bytes` loads it with ``allow_pickle=False``)."""
        import io
        import json

        ch = self.channel
        meta = {
            "fingerprint": fingerprint(),
            "state": self.state,
            "history": self.history,
            "last_id": self.last_key[1] if self.last_key else None,
            "recent_quality": [q for _, q in self.recent],
        }
        nan = math.nan
        scalars = [
            self.start, self.step, self.watch, self.alarm, self.log_healthy, self.p_unexplained,
            nan if self.since is None else self.since, float(self.path_every), float(self.records),
            nan if self.first_at is None else self.first_at, nan if self.last_key is None else self.last_key[0],
            ch.bb_before, ch.bb_after, ch.n, ch.k,
        ]  # fmt: skip
        buf = io.BytesIO()
        np.savez(
            buf,
            meta=np.array(json.dumps(meta)),
            scalars=np.array(scalars, dtype=float),
            log_path=self._log_path[: self.active],
            channel=np.stack((ch.log_bb, ch.n_after, ch.k_after, ch.allowed.astype(float))),
            path=np.array(self.path, dtype=float).reshape(-1, 5),
            recent_at=np.array([t for t, _ in self.recent], dtype=float),
            last_mass=self.last_mass if self.last_mass is not None else np.zeros(0),
        )
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> PathFilter:
        """A filter kept by :meth:`to_bytes`; ValueError when it was kept under other constants or code, or is
        damaged in any way (whatever the decoding raised, or arrays of the wrong shapes)."""
        import io
        import json

        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                s = z["scalars"]
                arrays = {k: z[k] for k in ("log_path", "channel", "path", "recent_at", "last_mass")}
            if not isinstance(meta, dict):
                raise TypeError("its description is not an object")
        except Exception as exc:  # noqa: BLE001 - any damage of the stored form is the caller's ValueError
            raise ValueError(f"not a kept filter: {exc}") from exc
        if meta.get("fingerprint") != fingerprint():
            raise ValueError("the filter was kept under other constants or code")
        try:
            return cls._from_parts(meta, s, arrays)
        except Exception as exc:  # noqa: BLE001
            raise ValueError(f"not a kept filter: {exc}") from exc

    @classmethod
    def _from_parts(cls, meta: dict[str, Any], s: np.ndarray, arrays: dict[str, np.ndarray]) -> PathFilter:
        log_path, channel, path = arrays["log_path"], arrays["channel"], arrays["path"]
        active = log_path.shape[0] if log_path.ndim == 2 else -1
        shapes_ok = (
            s.shape == (15,)
            and log_path.shape == (active, GROWTH_RATES.size)
            and channel.shape == (4, active)
            and path.ndim == 2
            and path.shape[1] == 5
            and arrays["recent_at"].ndim == 1
            and arrays["last_mass"].shape in ((0,), DEGREE_GRID.shape)
        )
        if not shapes_ok:
            raise ValueError("arrays of the wrong shapes")
        (start, step, watch, alarm, log_healthy, p_u, since, every, records, first_at, last_at,
         bb_before, bb_after, n, k) = (float(v) for v in s)  # fmt: skip
        f = cls(start, step, watch, alarm)
        f.log_healthy, f.p_unexplained = log_healthy, p_u
        f.since = None if math.isnan(since) else since
        f.path_every, f.records = int(every), int(records)
        f.first_at = None if math.isnan(first_at) else first_at
        f.last_key = None if math.isnan(last_at) else (last_at, str(meta["last_id"]))
        f.state, f.history = str(meta["state"]), [dict(h) for h in meta["history"]]
        f.active = active
        f._log_path = np.array(log_path, dtype=float)
        ch = f.channel
        ch.log_bb, ch.n_after, ch.k_after = (np.array(row, dtype=float) for row in channel[:3])
        ch.allowed = channel[3] > 0.5
        ch.bb_before, ch.bb_after, ch.n, ch.k = bb_before, bb_after, n, k
        f.path = [(int(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4])) for p in path]
        f.recent = list(zip((float(t) for t in arrays["recent_at"]), map(str, meta["recent_quality"]), strict=True))
        f.last_mass = np.array(arrays["last_mass"], dtype=float) if arrays["last_mass"].size else None
        if f.state not in ("normal", "watch", "alarm") or f.path_every < 1 or f.records < 0:
            raise ValueError("a state, thinning or count out of range")
        if f.records and (f.last_mass is None or not f.path or not f.recent or f.first_at is None):
            raise ValueError("records counted without their last reading")
        return f


def fuse(
    evidence: Sequence[Evidence],
    watch_percent: float = 20.0,
    alarm_percent: float = 50.0,
    episode_start_s: float | None = None,
    now_s: float | None = None,
    learning: dict[str, Any] | None = None,
) -> Condition:
    """The asset's condition from its records' evidence since ``episode_start_s`` (a baseline learned, or the
    last maintenance event): Eqs. 111, 113–116, the :class:`PathFilter` run over the records in time order.
    ``now_s``: the time the degree is read at (default: the newest record's). ``learning``: what the baseline
    still needs, reported when no record counts yet."""
    f = start_filter(evidence, watch_percent, alarm_percent, episode_start_s, now_s)
    if f is None:
        return Condition(state="learning", quality={"level": "none", "learning": learning or {}})
    for e in _sorted_unique(evidence):
        f.add(e)
    return f.condition(now_s, learning)


def start_filter(
    evidence: Sequence[Evidence],
    watch_percent: float = 20.0,
    alarm_percent: float = 50.0,
    episode_start_s: float | None = None,
    now_s: float | None = None,
) -> PathFilter | None:
    """An empty filter for ``evidence``'s episode (its start, and the onset step its span to ``now_s`` needs), or
    None when no record counts."""
    counted = [e for e in evidence if e.quality != "bad" and (episode_start_s is None or e.at_s >= episode_start_s)]
    if not counted:
        return None
    t_first = min(e.at_s for e in counted)
    t_last = max(e.at_s for e in counted)
    start = episode_start_s if episode_start_s is not None else t_first
    now = max(now_s if now_s is not None else t_last, t_last)
    return PathFilter(start, onset_step_days((now - start) / DAY_S), watch_percent, alarm_percent)


def _degree_summary(mass: np.ndarray) -> tuple[float, float, float]:
    """The degree's median and 90 % interval from unnormalised ``mass`` on DEGREE_GRID."""
    cdf = np.cumsum(mass) / mass.sum()
    median = float(DEGREE_GRID[min(int(np.searchsorted(cdf, 0.5)), DEGREE_GRID.size - 1)])
    lo, hi = _hdi(DEGREE_GRID, mass, INTERVAL_PROBABILITY)
    return median, lo, hi


def _next_state(state: str, exceed: dict[str, float]) -> str:
    """Eq. 114: enter a state at ENTER_PROBABILITY of its threshold, leave it below LEAVE_PROBABILITY; for watch an
    unexplained change (Eq. 115) counts with the degree at or above the watch threshold."""
    if exceed["alarm"] >= ENTER_PROBABILITY or (state == "alarm" and exceed["alarm"] >= LEAVE_PROBABILITY):
        return "alarm"
    concern = exceed["watch"] + (1.0 - exceed["watch"]) * exceed.get("unexplained_change", 0.0)
    if concern >= ENTER_PROBABILITY or (state in ("watch", "alarm") and concern >= LEAVE_PROBABILITY):
        return "watch"
    return "normal"


#: The evidence is ``good`` with at least this many records in the last EVIDENCE_WINDOW_DAYS, most of them good
EVIDENCE_RECORDS_GOOD = 10
EVIDENCE_WINDOW_DAYS = 7.0


def evidence_quality(recent: Sequence[tuple[float, str]], now: float) -> dict[str, Any]:
    """How much the condition rests on: records in the last week, and how many of them were of good quality;
    ``recent``: (time [s since the epoch], quality) of the records counted, at least those of the last week."""
    recent = [r for r in recent if r[0] >= now - EVIDENCE_WINDOW_DAYS * DAY_S]
    good = sum(1 for _, q in recent if q == "good")
    reasons = []
    if len(recent) < EVIDENCE_RECORDS_GOOD:
        reasons.append("few_recent_records")
    if recent and good < 0.5 * len(recent):
        reasons.append("mostly_uncertain_records")
    level = "good" if not reasons else ("uncertain" if recent else "stale")
    return {
        "level": level,
        "reasons": reasons,
        "recent_records": len(recent),
        "recent_good": good,
        "window_days": EVIDENCE_WINDOW_DAYS,
    }
