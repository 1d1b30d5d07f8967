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
    p(c | none) = (1 − h) BB(c; α₀, β₀) + h BB(c; α₁, β₁)                                    (115)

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

Pure numerical code: times are seconds since the epoch (UTC), degrees in %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special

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
ONSET_STEP_DAYS = 0.5
ONSET_POINTS_MAX = 2000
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
    """Eq. 115 over the onset grid: the Beta–Bernoulli change point of a turbine's rate of unexplained records.

    Each marginal is kept as its running log, one record's predictive probability at a time:
    BB(c₁…c_n c; α, β) = BB(c₁…c_n; α, β) × ((α + k) or (β + n − k)) / (α + β + n)."""

    def __init__(self, onsets: np.ndarray, start: float, step_days: float) -> None:
        p_point = 1.0 - math.exp(-UNEXPLAINED_ONSET_RATE_PER_YEAR * step_days / 365.25)
        allowed = onsets >= start + UNEXPLAINED_BEFORE_DAYS * DAY_S
        self.log_prior = np.where(allowed, math.log(p_point), -np.inf)
        h = UNEXPLAINED_STEADY_SHARE
        log_none = math.log(max(1.0 - p_point * int(allowed.sum()), 1e-12))
        self.log_none = np.array([log_none + math.log1p(-h), log_none + math.log(h)])  # before's rate, after's
        self.n_before = np.zeros(onsets.size)
        self.k_before = np.zeros(onsets.size)
        self.n_after = np.zeros(onsets.size)
        self.k_after = np.zeros(onsets.size)
        self.log_bb = np.zeros(onsets.size)  # log BB(before) + log BB(after), by onset
        self.n = self.k = 0.0

    @staticmethod
    def _log_predictive(k: np.ndarray, n: np.ndarray, ab: tuple[float, float], c: float) -> np.ndarray:
        a, b = ab
        return np.log((a + k if c else b + n - k) / (a + b + n))

    def add(self, reached: int, unexplained: bool) -> float:
        """Count a record whose time has passed the first ``reached`` onsets (c_i: ``unexplained``) and return
        P(an unexplained change by now)."""
        c = 1.0 if unexplained else 0.0
        a, b = slice(None, reached), slice(reached, None)  # onsets passed (the record is after them), and ahead
        self.log_bb[a] += self._log_predictive(self.k_after[a], self.n_after[a], UNEXPLAINED_RATE_AFTER, c)
        self.log_bb[b] += self._log_predictive(self.k_before[b], self.n_before[b], UNEXPLAINED_RATE_BEFORE, c)
        self.n_after[a] += 1.0
        self.k_after[a] += c
        self.n_before[b] += 1.0
        self.k_before[b] += c
        k, n = np.array([self.k]), np.array([self.n])
        self.log_none += np.array(
            [
                self._log_predictive(k, n, UNEXPLAINED_RATE_BEFORE, c)[0],
                self._log_predictive(k, n, UNEXPLAINED_RATE_AFTER, c)[0],
            ]
        )
        self.n, self.k = self.n + 1.0, self.k + c
        log_u = self.log_prior + self.log_bb
        # onsets after this record are not yet a change: their mass is the "none" hypothesis's
        changed = _logsumexp(log_u[a])
        if not math.isfinite(changed):
            return 0.0
        rest = _logsumexp(np.concatenate((self.log_none, log_u[b])))
        return 1.0 / (1.0 + math.exp(rest - changed))


def _logsumexp(x: np.ndarray) -> float:
    """log Σ e^x of a 1-D array (−inf when empty or all −inf), without scipy's per-call overhead."""
    if x.size == 0:
        return -math.inf
    top = float(x.max())
    if not math.isfinite(top):
        return top
    return top + math.log(float(np.exp(x - top).sum()))


def reading_scales(sigma: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The nodes s_k and weights w_k of Eq. 116 (ln s ~ N(0, σ²), Gauss–Hermite); one node s = 1 when σ = 0."""
    sigma = READING_SCALE_SIGMA if sigma is None else sigma
    if sigma <= 0.0:
        return np.ones(1), np.ones(1)
    x, w = np.polynomial.hermite_e.hermegauss(READING_SCALE_NODES)
    return np.exp(sigma * x), w / w.sum()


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


def _quantiles(values: np.ndarray, weights: np.ndarray, qs: Sequence[float]) -> list[float]:
    order = np.argsort(values, kind="stable")
    cdf = np.cumsum(weights[order]) / max(weights.sum(), 1e-300)
    return [float(values[order][min(int(np.searchsorted(cdf, q)), values.size - 1)]) for q in qs]


def fuse(
    evidence: Sequence[Evidence],
    watch_percent: float = 20.0,
    alarm_percent: float = 50.0,
    episode_start_s: float | None = None,
    now_s: float | None = None,
    learning: dict[str, Any] | None = None,
) -> Condition:
    """The asset's condition from its records' evidence since ``episode_start_s`` (a baseline learned, or the
    last maintenance event): Eqs. 111, 113, 114. ``now_s``: the time the degree is read at (default: the
    newest record's). ``learning``: what the baseline still needs, reported when no record counts yet."""
    records = [e for e in _sorted_unique(evidence) if e.quality != "bad"]
    if episode_start_s is not None:
        records = [e for e in records if e.at_s >= episode_start_s]
    if not records:
        return Condition(state="learning", quality={"level": "none", "learning": learning or {}})
    t_first, t_last = records[0].at_s, records[-1].at_s
    start = episode_start_s if episode_start_s is not None else t_first
    now = max(now_s if now_s is not None else t_last, t_last)
    # onset grid: from the episode's start to now (later onsets are the healthy path, H)
    span_days = max((now - start) / DAY_S, ONSET_STEP_DAYS)
    step = max(ONSET_STEP_DAYS, span_days / ONSET_POINTS_MAX)
    onsets = start + DAY_S * np.arange(0.0, span_days + 1e-9, step)
    rates = GROWTH_RATES
    # prior: onset uniform in time at ONSET_RATE_PER_YEAR (each grid point the step it stands for), rate flat in
    # log r; the healthy path takes the rest
    p_onset_per_point = 1.0 - math.exp(-ONSET_RATE_PER_YEAR * step / 365.25)
    log_prior_path = math.log(p_onset_per_point) - math.log(rates.size)
    log_prior_h = math.log(max(1.0 - p_onset_per_point * onsets.size, 1e-12))
    T0, R = np.meshgrid(onsets, rates, indexing="ij")  # (onsets, rates)
    log_path = np.full(T0.shape, log_prior_path)
    log_h = log_prior_h
    channel = _UnexplainedChannel(onsets, start, step)
    scales, scale_w = reading_scales()
    state = "normal"
    since: float | None = None
    history: list[dict[str, Any]] = []
    per_step = 1.0 / (DEGREE_GRID[1] - DEGREE_GRID[0])
    dt_days = (T0 / DAY_S) * R  # r t₀ [%]: d(t) = r t/DAY_S − r t₀/DAY_S
    every = max(1, math.ceil(len(records) / PATH_POINTS))
    path: list[tuple[float, float, float, float]] = []
    # The paths whose onset is still ahead of a record read it at degree 0, as the healthy path does: they are not
    # kept one by one but as their common value log π + (log_h − log π_H), and are written into log_path as the
    # records pass their onset (records are in time order). The same sums, in half the work over a history.
    active = 0
    for i, e in enumerate(records):
        # each path's degree at the record, as an index into the record's ℓ̃ on DEGREE_GRID
        table, margin = record_terms(e, DEGREE_GRID)
        reached = int(np.searchsorted(onsets, e.at_s, side="right"))
        if reached > active:
            log_path[active:reached] = log_prior_path + (log_h - log_prior_h)
            active = reached
        idx = np.clip(
            np.rint((R[:active] * (e.at_s / DAY_S) - dt_days[:active]) * per_step), 0, DEGREE_GRID.size - 1
        ).astype(np.intp)
        log_h = log_h + RECORD_WEIGHT * table[0]
        log_path[:active] += RECORD_WEIGHT * table[idx]
        ahead = log_prior_path + (log_h - log_prior_h)  # each path not yet begun
        n_ahead = (onsets.size - active) * rates.size
        p_unexplained = channel.add(reached, margin >= UNEXPLAINED_MARGIN)
        top = max(float(log_path[:active].max()) if active else -math.inf, log_h, ahead if n_ahead else -math.inf)
        read_mass = np.bincount(
            idx.ravel(), weights=np.exp(log_path[:active] - top).ravel(), minlength=DEGREE_GRID.size
        )
        read_mass[0] += math.exp(log_h - top) + n_ahead * math.exp(ahead - top)
        total = float(read_mass.sum())
        exceed = {
            "alarm": _tail_at(read_mass, alarm_percent, scales, scale_w, per_step) / total,
            "watch": _tail_at(read_mass, watch_percent, scales, scale_w, per_step) / total,
            "unexplained_change": p_unexplained,
        }
        if i % every == 0 or i == len(records) - 1:
            path.append((e.at_s, *_degree_summary(_true_mass(read_mass, scales, scale_w))))
        new = _next_state(state, exceed)
        if new != state:
            # watch entered from normal on the unexplained change, where the degree alone would not have done it
            alone = state == "normal" and new == "watch" and exceed["watch"] < ENTER_PROBABILITY
            reason = "unexplained" if alone else "degree"
            history.append(
                {"at": _iso(e.at_s), "from": state, "to": new, "diagnosis_id": e.diagnosis_id, "reason": reason}
            )
            if state == "normal":
                since = e.at_s
            state = new
    log_path[active:] = log_prior_path + (log_h - log_prior_h)
    # the degree now, its posterior and what follows from the paths
    degree_now = np.minimum(np.maximum(R * (now - T0) / DAY_S, 0.0), 100.0)
    norm = float(np.logaddexp(log_h, special.logsumexp(log_path)))
    w_path = np.exp(log_path - norm)
    w_h = math.exp(log_h - norm)
    read = np.zeros(DEGREE_GRID.size)
    idx = np.clip(np.rint(degree_now * per_step).astype(int), 0, DEGREE_GRID.size - 1)
    np.add.at(read, idx.ravel(), w_path.ravel())
    read[0] += w_h
    exceed_now = {
        "watch": _tail_at(read, watch_percent, scales, scale_w, per_step),
        "alarm": _tail_at(read, alarm_percent, scales, scale_w, per_step),
    }
    post = _true_mass(read, scales, scale_w)
    post = post / post.sum()
    cdf = np.cumsum(post)
    median = float(DEGREE_GRID[min(int(np.searchsorted(cdf, 0.5)), DEGREE_GRID.size - 1)])
    interval = _hdi(DEGREE_GRID, post, INTERVAL_PROBABILITY)
    loose = degree_now > 0
    p_loose = float(w_path[loose].sum())
    out = Condition(
        state=state,
        degree_percent=median,
        interval_percent=interval,
        looseness_probability=p_loose,
        unexplained_change_probability=p_unexplained,
        exceedance=exceed_now,
        since=since if state != "normal" else None,
        records=len(records),
        first_at=t_first,
        last_at=t_last,
        episode_start=start,
        history=history,
        path=path,
        posterior=post,
    )
    if p_loose >= 0.5:
        wl = w_path[loose]
        # over the reading scales (Eq. 116): the true growth is r / s, and the true degree reaches the alarm when
        # the read one reaches s × alarm, at t₀ + s alarm / r
        read_alarm = alarm_percent * scales[None, :]
        wk = (wl[:, None] * scale_w[None, :]).ravel()
        growth = (R[loose][:, None] * 30.0 / scales[None, :]).ravel()
        q = _quantiles(growth, wk, (0.05, 0.5, 0.95))
        out.growth_percent_per_30d = q[1]
        out.growth_interval_percent_per_30d = (q[0], q[2])
        out.onset_at = _quantiles(T0[loose], wl, (0.5,))[0]
        below = (degree_now[loose][:, None] < read_alarm).ravel()
        if exceed_now["alarm"] < 0.5 and wk[below].sum() > 0:
            t_alarm = (T0[loose][:, None] + read_alarm / R[loose][:, None] * DAY_S).ravel()
            qa = _quantiles(t_alarm[below], wk[below], (0.05, 0.5, 0.95))
            out.projected_alarm_at = qa[1]
            out.projected_alarm_interval = (qa[0], qa[2])
    out.quality = evidence_quality(records, now)
    return out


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


def evidence_quality(records: Sequence[Evidence], now: float) -> dict[str, Any]:
    """How much the condition rests on: records in the last week, and how many of them were of good quality."""
    recent = [e for e in records if e.at_s >= now - EVIDENCE_WINDOW_DAYS * DAY_S]
    good = sum(1 for e in recent if e.quality == "good")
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
