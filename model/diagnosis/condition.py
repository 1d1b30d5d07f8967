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

The state rule (Eq. 114), in one sentence: *a state is entered when the fused
probability that the degree is at or above its threshold reaches*
:data:`ENTER_PROBABILITY` *and left only when that probability falls below*
:data:`LEAVE_PROBABILITY` *or at a maintenance event*. It is applied record
by record in time order, so one noisy record neither raises nor clears it.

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
#: Eq. 114: a state is entered at this probability of its threshold, and left below LEAVE_PROBABILITY
ENTER_PROBABILITY = 0.5
LEAVE_PROBABILITY = 0.1
#: Eq. 114 in one sentence, as the answer states it
RULE = (
    "A state is entered when the fused probability that the degree is at or above its threshold (watch 20 %, "
    "alarm 50 %) reaches 0.5, and left only when that probability falls below 0.1 or at a maintenance event."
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


def record_log_likelihood(e: Evidence, degrees: np.ndarray) -> np.ndarray:
    """ℓ̃_i of Eq. 113 at ``degrees`` [%]: the record's likelihood interpolated linearly in log (held beyond its
    grid's top), mixed with the unexplained share, less its maximum (only differences between paths count)."""
    grid = np.asarray(e.degree_percent, dtype=float)
    ll = np.asarray(e.log_likelihood, dtype=float)
    finite = np.isfinite(ll)
    # a degree a family does not reach reads as the nearest it does (the record says nothing finer there)
    g, v = grid[finite], ll[finite]
    if g.size == 0:
        return np.zeros(np.shape(degrees))
    at = np.clip(degrees, g[0], g[-1])
    out = np.interp(at, g, v)
    # degree 0 (a healthy path) is the grid's own first value when it is finite
    if finite[0]:
        out = np.where(np.asarray(degrees) <= 0.0, ll[0], out)
    top = max(float(v.max()), float(e.unexplained_log_evidence))
    return np.logaddexp(
        math.log1p(-UNEXPLAINED_SHARE) + out - top, math.log(UNEXPLAINED_SHARE) + e.unexplained_log_evidence - top
    )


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
    state = "normal"
    since: float | None = None
    history: list[dict[str, Any]] = []
    thresholds = (("alarm", alarm_percent), ("watch", watch_percent))
    per_step = 1.0 / (DEGREE_GRID[1] - DEGREE_GRID[0])
    dt_days = (T0 / DAY_S) * R  # r t₀ [%]: d(t) = r t/DAY_S − r t₀/DAY_S
    every = max(1, math.ceil(len(records) / PATH_POINTS))
    path: list[tuple[float, float, float, float]] = []
    for i, e in enumerate(records):
        # each path's degree at the record, as an index into the record's ℓ̃ on DEGREE_GRID
        table = record_log_likelihood(e, DEGREE_GRID)
        idx = np.clip(np.rint((R * (e.at_s / DAY_S) - dt_days) * per_step), 0, DEGREE_GRID.size - 1).astype(np.intp)
        log_h = log_h + RECORD_WEIGHT * table[0]
        log_path += RECORD_WEIGHT * table[idx]
        exceed = _exceedance_at(log_h, log_path, idx, thresholds, per_step)
        if i % every == 0 or i == len(records) - 1:
            path.append((e.at_s, *_degree_summary(log_h, log_path, idx)))
        new = _next_state(state, exceed)
        if new != state:
            history.append({"at": _iso(e.at_s), "from": state, "to": new, "diagnosis_id": e.diagnosis_id})
            if state == "normal":
                since = e.at_s
            state = new
    # the degree now, its posterior and what follows from the paths
    degree_now = np.minimum(np.maximum(R * (now - T0) / DAY_S, 0.0), 100.0)
    norm = float(np.logaddexp(log_h, special.logsumexp(log_path)))
    w_path = np.exp(log_path - norm)
    w_h = math.exp(log_h - norm)
    post = np.zeros(DEGREE_GRID.size)
    idx = np.clip(np.rint(degree_now / (DEGREE_GRID[1] - DEGREE_GRID[0])).astype(int), 0, DEGREE_GRID.size - 1)
    np.add.at(post, idx.ravel(), w_path.ravel())
    post[0] += w_h
    post /= post.sum()
    cdf = np.cumsum(post)
    median = float(DEGREE_GRID[min(int(np.searchsorted(cdf, 0.5)), DEGREE_GRID.size - 1)])
    interval = _hdi(DEGREE_GRID, post, INTERVAL_PROBABILITY)
    loose = degree_now > 0
    p_loose = float(w_path[loose].sum())
    exceed_now = {name: float(post[DEGREE_GRID >= thr - 1e-9].sum()) for name, thr in thresholds}
    out = Condition(
        state=state,
        degree_percent=median,
        interval_percent=interval,
        looseness_probability=p_loose,
        exceedance={"watch": exceed_now["watch"], "alarm": exceed_now["alarm"]},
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
        growth = R[loose] * 30.0
        q = _quantiles(growth, wl, (0.05, 0.5, 0.95))
        out.growth_percent_per_30d = q[1]
        out.growth_interval_percent_per_30d = (q[0], q[2])
        out.onset_at = _quantiles(T0[loose], wl, (0.5,))[0]
        below = loose & (degree_now < alarm_percent)
        if exceed_now["alarm"] < 0.5 and w_path[below].sum() > 0:
            t_alarm = T0[below] + alarm_percent / R[below] * DAY_S
            qa = _quantiles(t_alarm, w_path[below], (0.05, 0.5, 0.95))
            out.projected_alarm_at = qa[1]
            out.projected_alarm_interval = (qa[0], qa[2])
    out.quality = evidence_quality(records, now)
    return out


def _degree_summary(log_h: float, log_path: np.ndarray, idx: np.ndarray) -> tuple[float, float, float]:
    """The degree's median and 90 % interval after a record (``idx``: each path's degree on DEGREE_GRID)."""
    top = max(float(log_path.max()), log_h)
    mass = np.bincount(idx.ravel(), weights=np.exp(log_path - top).ravel(), minlength=DEGREE_GRID.size)
    mass[0] += math.exp(log_h - top)
    cdf = np.cumsum(mass) / mass.sum()
    median = float(DEGREE_GRID[min(int(np.searchsorted(cdf, 0.5)), DEGREE_GRID.size - 1)])
    lo, hi = _hdi(DEGREE_GRID, mass, INTERVAL_PROBABILITY)
    return median, lo, hi


def _exceedance_at(
    log_h: float, log_path: np.ndarray, idx: np.ndarray, thresholds: Sequence[tuple[str, float]], per_step: float
) -> dict[str, float]:
    """P(d(t_i) ≥ threshold) for each threshold after record i (``idx``: each path's degree on DEGREE_GRID)."""
    top = max(float(log_path.max()), log_h)
    w = np.exp(log_path - top)
    total = float(w.sum()) + math.exp(log_h - top)
    return {name: float(w[idx >= round(thr * per_step)].sum()) / total for name, thr in thresholds}


def _next_state(state: str, exceed: dict[str, float]) -> str:
    """Eq. 114: enter a state at ENTER_PROBABILITY of its threshold, leave it below LEAVE_PROBABILITY."""
    if exceed["alarm"] >= ENTER_PROBABILITY or (state == "alarm" and exceed["alarm"] >= LEAVE_PROBABILITY):
        return "alarm"
    if exceed["watch"] >= ENTER_PROBABILITY or (state in ("watch", "alarm") and exceed["watch"] >= LEAVE_PROBABILITY):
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
