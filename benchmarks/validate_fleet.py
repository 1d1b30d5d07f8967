"""Fleet validation of the asset's condition (issue #24; writes docs/validation-fleet.md).

``python -m benchmarks.validate_fleet [--split fleet-held-out] [--world both] [--turbines 100] [--per-day 4]``

A simulated fleet on both worlds of the field validation (``benchmarks.validate_field``: the perturbed
simulator world and the literature world, written independently), each turbine with its own constants,
asymmetry (K_γ), 1P/3P ripple and path, SCADA-grade speed and power (the worlds' own errors). A third of the
turbines develop looseness of one planet at a random onset; some healthy ones have a maintenance event (the
condition and the learned baseline start again), some sensor trouble (three days of clipped records). Each
posts a year of records at rated power (one operating class: see "What is not simulated").

How a year of records fits the budget. Every record the condition fuses is a change since the turbine's
learned baseline, weighed by the service's own code (``model.diagnosis.chain`` and ``estimate_severity`` with
the baseline ``app.persistence.learning.learn_classes`` learns from the turbine's first 8 records). Per
turbine, records are simulated at signal level at the anchor degrees 0, 10, …, 70 % of its loose planet (two
records each, each with its own noise, ripple, SCADA errors and operating point drawn afresh) and analysed; a
record of the year at true degree d reuses them at feature level: the complex fault lines and the path bands of
the two anchor records about d, interpolated linearly in degree (the estimator's own template assumption),
plus fresh complex noise at each line's measured noise level (so its noise is √2 times a real record's: a
conservative choice), then judged against the baseline by the service's code. Six such draws per point of a
2.5 % grid are pooled, and each record of the year takes one at random. A subset is run at signal level at the
true degree to show that the two agree (``--check``).

The looseness path: onset t₀ uniform in the year (from day 30), d(t) = 70 % ((t − t₀)/T)^p, T (the time to
reach 70 %) log-uniform from 25 to 300 days and p uniform from 1 to 1.6: faster than linear, as a loosening
fit wears its bore (the estimator's path model is linear: the difference is part of the test). The fault is
described as fast-developing in the seed paper; no published growth rate of a planet-bearing outer-ring
looseness was found, so these rates (0.23–2.8 %/day on average) are our choice.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import validate_field as vf
from benchmarks.seeds import SPLITS
from benchmarks.stats import clopper_pearson

N = 3
ANCHORS = (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
GRID = np.arange(0.0, 70.0 + 1e-9, 2.5)
PER_ANCHOR = 2
VARIANTS = 6
HEALTHY_POOL = 4
HEALTHY_VARIANTS = 12
POWER = (1960.0, 2000.0)
LOOSE_SHARE = 3  # every third turbine develops looseness
T_REACH = (25.0, 300.0)  # days to reach 70 %
EXPONENT = (1.0, 1.6)
DAY = 86400.0
EPOCH = dt.datetime(2027, 1, 1, tzinfo=dt.UTC).timestamp()
CONFIDENCE = 0.95
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "validation-fleet.md"


@dataclasses.dataclass
class Job:
    world: str
    seed: int
    index: int
    loose: bool
    maintenance: bool
    sensor_trouble: bool
    days: float
    per_day: int
    check: bool


def _init(cache_dir: str) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    vf._init(cache_dir)


def _analysed(world: Any, turbine: Any, rng: np.random.Generator, looseness: dict[int, float] | None) -> Any:
    """One signal-level record at rated power, analysed as the service would (told the SCADA speed and power);
    a record the service would refuse (no planet-pass line out of the noise: a 422) is drawn again, as a SCADA
    integration would post the next one."""
    from model.diagnosis.chain import finish, prepare
    from model.errors import InputError

    for _ in range(10):
        r = world.draw_record(turbine, rng, power_kw=float(rng.uniform(*POWER)), looseness=looseness)
        try:
            prepared = prepare(r.samples, r.fs_hz, vf.NOMINAL, speed_rpm=r.told_speed_rpm, power_kw=r.told_power_kw)
            banks = vf._banks(prepared)
            finish(prepared, banks)
        except InputError:
            continue
        return prepared, banks
    raise RuntimeError("ten records in a row refused")


def _reading(prepared: Any, name: str) -> Any:
    from model.diagnosis import baseline as bl

    op = prepared.matching.operating_point
    power = prepared.bank.record_power_kw
    result = {
        "features": prepared.matching.features,
        "operating_point": {"speed_rpm": op["speed_rpm"], "power_kw": power},
    }
    return bl.reading(name, result, N, vf.SPEED_RPM, vf.RATED_KW)


def _likelihood(prepared: Any, banks: Any, doc: dict[str, Any], features: dict[str, Any] | None = None) -> dict:
    """The change's likelihood of a record (its features replaced by ``features`` when given), judged against
    the baseline ``doc`` by the service's code; with the record's quality level."""
    from model.diagnosis.severity import estimate_severity
    from model.errors import InputError

    matching = prepared.matching
    if features is not None:
        matching = dataclasses.replace(matching, features=features)
    try:
        s = estimate_severity(matching, banks, power_given=True, baseline=doc, record_reasons=prepared.record_reasons)
    except InputError:  # refused, as the service would (a 422): not a record of the condition
        return {"covered": False, "quality": "bad"}
    base = s.baseline or {}
    if not base.get("covered"):
        return {"covered": False, "quality": (s.quality or {}).get("level", "good")}
    lk = base["likelihood"]
    if lk.get("log") is None:  # no degree with a finite likelihood: the record tells the condition nothing
        return {"covered": False, "quality": (s.quality or {}).get("level", "good")}
    return {
        "covered": True,
        "log": np.array([-np.inf if v is None else v for v in lk["log"]]),
        "grid": np.array(lk["degree_percent"]),
        "u": float(lk["unexplained_log"]),
        "quality": (s.quality or {}).get("level", "good"),
        "change": (base.get("change") or {}).get("degree_percent"),
    }


def _variant(lo: Any, hi: Any, w: float, rng: np.random.Generator) -> dict[str, Any]:
    """Features between two analysed records (weight ``w`` on ``hi``), with fresh complex noise on each line."""
    fl, fh = lo.matching.features, hi.matching.features
    zl = np.array([complex(a, b) for a, b in fl["carrier_phasors"]])
    zh = np.array([complex(a, b) for a, b in fh["carrier_phasors"]])
    z = (1 - w) * zl + w * zh
    # the analysis's noise under each fault line is a Rayleigh scale σ per component (model.diagnosis.baseline)
    sigma = np.full(z.size, float(np.mean(fl.get("fault_noise") or [0.0])))
    noise = np.array(fl.get("fault_noise") or [])
    if noise.size:
        from model.signal.lines import fault_orders

        for k, s in zip(fault_orders(N), noise, strict=True):
            sigma[k - 1] = s
    z = z + sigma * (rng.normal(size=z.size) + 1j * rng.normal(size=z.size))
    out = dict(fl)
    out["carrier_phasors"] = [[float(v.real), float(v.imag)] for v in z]
    bands_l, bands_h = fl.get("path_bands") or {}, fh.get("path_bands") or {}
    out["path_bands"] = {
        k: (
            float(math.exp((1 - w) * math.log(v) + w * math.log(bands_h[k])))
            if not k.endswith("_sigma") and k in bands_h and v > 0 and bands_h[k] > 0
            else v
        )
        for k, v in bands_l.items()
    }
    return out


def _path(job: Job, rng: np.random.Generator) -> tuple[float, float, float]:
    """(onset day, T, p) of a loose turbine's degree path."""
    reach = float(math.exp(rng.uniform(math.log(T_REACH[0]), math.log(T_REACH[1]))))
    p = float(rng.uniform(*EXPONENT))
    onset = float(rng.uniform(30.0, max(31.0, job.days - 0.5 * reach)))
    return onset, reach, p


def degree_at(t_days: float, onset: float, reach: float, p: float) -> float:
    if t_days <= onset:
        return 0.0
    return float(min(70.0, 70.0 * ((t_days - onset) / reach) ** p))


def _first_day(days: np.ndarray, degree: np.ndarray, level: float) -> float | None:
    hit = np.nonzero(degree >= level)[0]
    return float(days[hit[0]]) if hit.size else None


def simulate_turbine(job: Job) -> tuple[dict[str, Any], dict[float, list[dict]], dict[str, Any]]:
    """The signal-level half of a turbine: its learned baseline and its pools of judged records (each a change's
    likelihood, by the service's code), with the random generator's state for drawing its year. Returns
    (outcome so far, pools by degree, generator state)."""
    from app.persistence import learning

    started = time.process_time()
    world = vf.load_world(job.world)
    rng = np.random.default_rng([job.seed, 24, job.index, 0 if job.world == "perturbed" else 1])
    turbine = world.draw_turbine(rng, k_gamma_max=1.2 if job.loose else 1.3)
    planet = int(rng.integers(1, N + 1))
    out: dict[str, Any] = {"world": job.world, "seed": job.seed, "index": job.index, "loose": job.loose}
    # the learned baseline: the turbine's first 8 records (healthy), more when one is refused
    window, readings = [], []
    learned = None
    for i in range(3 * learning.LEARN_RECORDS):
        prepared, banks = _analysed(world, turbine, rng, None)
        window.append((prepared, banks))
        readings.append(_reading(prepared, f"w{i}"))
        if len(readings) >= learning.LEARN_RECORDS:
            by_class = {
                readings[0].operating_class: [r for r in readings if r.operating_class == readings[0].operating_class]
            }
            classes, _ = learning.learn_classes(by_class, N)
            if classes:
                learned = classes
                break
    if learned is None:
        out["refused"] = True
        return out, {}, {}
    doc = {"id": "bl", "classes": {k: v.to_json() for k, v in learned.items()}, "history": []}
    out["window_records"] = len(readings)
    # the pools
    anchors: dict[float, list] = {}
    for a in ANCHORS if job.loose else (0.0,):
        count = PER_ANCHOR if job.loose else HEALTHY_POOL
        anchors[a] = [_analysed(world, turbine, rng, {planet: a} if a > 0 else None) for _ in range(count)]
    pool: dict[float, list[dict]] = {}
    grid = GRID if job.loose else np.array([0.0])
    for g in grid:
        lo_a = max(a for a in anchors if a <= g + 1e-9)
        hi_a = min((a for a in anchors if a >= g - 1e-9), default=lo_a)
        w = 0.0 if hi_a == lo_a else (g - lo_a) / (hi_a - lo_a)
        entries = []
        variants = VARIANTS if job.loose else HEALTHY_VARIANTS
        for v in range(variants):
            j = v % len(anchors[lo_a])
            lo, hi = anchors[lo_a][j], anchors[hi_a][j]
            lk = _likelihood(lo[0], lo[1], doc, _variant(lo[0], hi[0], w, rng))
            if lk["covered"]:
                entries.append(lk)
        pool[float(g)] = entries
    if job.check and job.loose and any(pool.values()):
        # signal level at the true degree, against the pool at the same grid point: the change's median degree
        checks = []
        for g in (20.0, 40.0, 60.0):
            prepared, banks = _analysed(world, turbine, rng, {planet: g})
            lk = _likelihood(prepared, banks, doc)
            if lk["covered"] and pool[g]:
                feature = [e["change"] for e in pool[g]]
                checks.append({"degree": g, "signal": lk["change"], "feature": float(np.median(feature))})
        out["checks"] = checks
    out["simulate_cpu_s"] = time.process_time() - started
    return out, pool, rng.bit_generator.state


def judge_turbine(job: Job, out: dict[str, Any], pool: dict[float, list[dict]], state: dict[str, Any]) -> dict:
    """The condition's half of a turbine: its year of records drawn from the pools (the generator resumed from
    ``state``) and fused by the condition's code, at the moments the report reads it."""
    from model.diagnosis import condition as cond

    out = dict(out)
    if out.get("refused"):
        return out
    started = time.process_time()
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    out["pool"] = {float(g): float(np.median([e["change"] for e in entries])) for g, entries in pool.items() if entries}
    # what each pooled record says of "no change" against its best degree: log p(d = 0) − max_d log p(d)
    out["pool_healthy_log"] = {
        float(g): float(np.median([e["log"][0] - np.max(e["log"][np.isfinite(e["log"])]) for e in entries]))
        for g, entries in pool.items()
        if entries
    }
    if not any(pool.values()):
        out["refused"] = True  # every pooled record refused: nothing the condition could fuse
        return out
    # the year
    base_days = np.arange(0.0, job.days, 1.0 / job.per_day)
    days = np.sort(np.clip(base_days + rng.uniform(-0.02, 0.02, base_days.size), 0.0, job.days))
    onset, reach, p = _path(job, rng) if job.loose else (math.inf, 1.0, 1.0)
    degree = np.array([degree_at(t, onset, reach, p) for t in days])
    start_day = 8.0 / job.per_day  # the learning window's records come first
    maintenance_day = float(rng.uniform(60.0, job.days - 60.0)) if job.maintenance else None
    trouble = float(rng.uniform(30.0, job.days - 10.0)) if job.sensor_trouble else None
    evidence = []
    relearn_until = None
    if maintenance_day is not None:
        relearn_until = maintenance_day + 8.0 / job.per_day
    filled = np.array([g for g in pool if pool[g]])
    for i, (t, d) in enumerate(zip(days, degree, strict=True)):
        if t < start_day:
            continue
        if maintenance_day is not None and maintenance_day <= t < relearn_until:
            continue  # the new learning window after the maintenance event
        g = float(filled[int(np.argmin(np.abs(filled - d)))])
        choice = pool[g][int(rng.integers(len(pool[g])))]
        quality = "bad" if trouble is not None and trouble <= t < trouble + 3.0 else choice["quality"]
        evidence.append(
            cond.Evidence(
                at_s=EPOCH + t * DAY,
                diagnosis_id=f"d{i:05d}",
                degree_percent=choice["grid"],
                log_likelihood=choice["log"],
                unexplained_log_evidence=choice["u"],
                quality=quality,
            )
        )
    episode = EPOCH + maintenance_day * DAY if maintenance_day is not None else None
    full = cond.fuse(evidence)
    if episode is not None:
        # the service fuses from the event on; before it, the first episode is its own
        before = cond.fuse([e for e in evidence if e.at_s < episode])
        after = cond.fuse(evidence, episode_start_s=episode)
        history = before.history + after.history
        full = after
    else:
        history = full.history
    out.update(
        onset=onset if job.loose else None,
        reach=reach if job.loose else None,
        exponent=p if job.loose else None,
        records=len(evidence),
        state=full.state,
        entries=[
            (h["to"], (dt.datetime.fromisoformat(h["at"].replace("Z", "+00:00")).timestamp() - EPOCH) / DAY)
            for h in history
            if h["from"] == "normal" or h["to"] == "alarm"
        ],
        maintenance_day=maintenance_day,
        sensor_trouble_day=trouble,
    )
    if job.loose:
        out["t20"], out["t30"], out["t50"] = (_first_day(days, degree, x) for x in (20.0, 30.0, 50.0))
        for level in (30.0, 50.0):
            t_level = out[f"t{int(level)}"]
            if t_level is None:
                continue
            upto = [e for e in evidence if e.at_s <= EPOCH + t_level * DAY]
            c = cond.fuse(upto)
            out[f"at{int(level)}"] = {
                "true": float(degree[np.searchsorted(days, t_level)]),
                "degree": c.degree_percent,
                "interval": list(c.interval_percent) if c.interval_percent else None,
            }
        if out["t50"] is not None and out["t50"] - 30.0 > onset:
            ahead = out["t50"] - 30.0
            c = cond.fuse([e for e in evidence if e.at_s <= EPOCH + ahead * DAY])
            projected = (c.projected_alarm_at - EPOCH) / DAY if c.projected_alarm_at else None
            out["projection"] = {"ahead_day": ahead, "projected_day": projected, "true_day": out["t50"]}
    if job.index < 3:
        shuffled = list(evidence) + evidence[: len(evidence) // 10]
        np.random.default_rng(job.index).shuffle(shuffled)
        a, b = cond.fuse(shuffled).as_dict(), cond.fuse(evidence).as_dict()
        out["order_same"] = a == b
    out["cpu_s"] = out.get("simulate_cpu_s", 0.0) + time.process_time() - started
    return out


def save_pools(path: Path, job: Job, out: dict[str, Any], pool: dict[float, list[dict]], state: dict) -> None:
    """A turbine's signal-level half as a NumPy archive (no pickled objects), so the condition can be judged again
    on the very same records (``--from-pools``)."""
    import json

    rows = [(g, e) for g, entries in pool.items() for e in entries]
    grids = {len(e["grid"]) for _, e in rows}
    width = grids.pop() if len(grids) == 1 else 0
    if grids:
        raise ValueError(f"{path.name}: pooled records on degree grids of different lengths {sorted(grids)}")
    meta = {"job": dataclasses.asdict(job), "out": out, "state": state, "degrees": sorted(pool)}
    np.savez_compressed(
        path,
        meta=np.array(json.dumps(meta, default=float)),
        g=np.array([g for g, _ in rows], dtype=float),
        grid=np.array(rows[0][1]["grid"] if rows else [], dtype=float),
        log=np.array([e["log"] for _, e in rows], dtype=float).reshape(len(rows), width),
        u=np.array([e["u"] for _, e in rows], dtype=float),
        quality=np.array([e["quality"] for _, e in rows], dtype="U9"),
        change=np.array([np.nan if e["change"] is None else e["change"] for _, e in rows], dtype=float),
    )


def load_pools(path: Path) -> tuple[Job, dict[str, Any], dict[float, list[dict]], dict]:
    """What :func:`save_pools` wrote."""
    import json

    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        pool: dict[float, list[dict]] = {float(g): [] for g in meta["degrees"]}
        grid = z["grid"]
        for g, log, u, q, ch in zip(z["g"], z["log"], z["u"], z["quality"], z["change"], strict=True):
            change = None if np.isnan(ch) else float(ch)
            pool[float(g)].append({"log": log, "grid": grid, "u": float(u), "quality": str(q), "change": change})
    return Job(**meta["job"]), meta["out"], pool, meta["state"]


def _pools_path(folder: Path, job: Job) -> Path:
    return folder / f"{job.world}-{job.seed}-{job.index:03d}.npz"


def run_turbine(job: Job, pools_dir: str | None = None) -> dict[str, Any]:
    """One turbine, both halves; its pools kept in ``pools_dir`` when given."""
    out, pool, state = simulate_turbine(job)
    if pools_dir is not None:
        save_pools(_pools_path(Path(pools_dir), job), job, out, pool, state)
    return judge_turbine(job, out, pool, state)


def rejudge(path: str) -> dict[str, Any]:
    """The condition's half of a turbine again, on the pools an earlier run kept."""
    job, out, pool, state = load_pools(Path(path))
    return judge_turbine(job, out, pool, state)


def _rate(k: int, n: int) -> str:
    if n == 0:
        return "— (none)"
    lo, hi = clopper_pearson(k, n, CONFIDENCE)
    return f"{100 * k / n:.1f} % ({k}/{n}; 95 %: {100 * lo:.1f}–{100 * hi:.1f} %)"


def _poisson_upper(k: int, exposure: float) -> tuple[float, float]:
    """95 % Garwood interval of a rate of k events over ``exposure``."""
    from scipy import stats

    lo = 0.0 if k == 0 else stats.chi2.ppf(0.025, 2 * k) / 2 / exposure
    hi = stats.chi2.ppf(0.975, 2 * k + 2) / 2 / exposure
    return lo, hi


def _bootstrap_mae(errors: list[float], rng: np.random.Generator) -> tuple[float, float, float]:
    e = np.abs(np.array(errors, dtype=float))
    if e.size == 0:
        return math.nan, math.nan, math.nan
    boots = [float(np.mean(rng.choice(e, e.size))) for _ in range(2000)]
    return float(e.mean()), float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5))


def world_report(name: str, rows: list[dict[str, Any]], days: float) -> list[str]:
    rng = np.random.default_rng(0)
    healthy = [r for r in rows if not r["loose"] and not r.get("refused")]
    loose = [r for r in rows if r["loose"] and not r.get("refused")]
    years = len(healthy) * days / 365.25
    watches = sum(1 for r in healthy for to, _ in r["entries"] if to == "watch")
    alarms = sum(1 for r in healthy for to, _ in r["entries"] if to == "alarm")
    lo, hi = _poisson_upper(watches, years)
    lines = [f"## {name} world", ""]
    lines += [
        f"{len(rows)} turbines: {len(healthy)} healthy ({years:.1f} turbine-years; "
        f"{sum(1 for r in healthy if r.get('maintenance_day') is not None)} with a maintenance event, "
        f"{sum(1 for r in rows if r.get('sensor_trouble_day') is not None)} with three days of clipped records), "
        f"{len(loose)} developing looseness; {sum(1 for r in rows if r.get('refused'))} whose baseline could not "
        f"be learned from 24 records. {sum(r.get('records', 0) for r in rows)} records fused.",
        "",
        "| goal | measured | met |",
        "|---|---|---|",
        f"| false watch ≤ 0.1 per healthy turbine-year | {watches / max(years, 1e-9):.3f} per turbine-year "
        f"({watches} in {years:.1f}; 95 %: {lo:.3f}–{hi:.3f}) | "
        f"{'met' if watches / max(years, 1e-9) <= 0.1 else '**not met**'} |",
        f"| false alarm never | {alarms} alarms in {years:.1f} turbine-years | "
        f"{'met' if alarms == 0 else '**not met**'} |",
    ]
    for level, state, key in ((20.0, "watch", "t20"), (50.0, "alarm", "t50")):
        reached = [r for r in loose if r.get(key) is not None]
        ok = 0
        for r in reached:
            first = next((d for to, d in r["entries"] if to == state or (state == "watch" and to == "alarm")), None)
            ok += first is not None and first <= r[key] + 7.0
        rate = ok / len(reached) if reached else 0.0
        lines.append(
            f"| reaching {level:.0f} %: {state} within 7 days on ≥ 95 % | {_rate(ok, len(reached))} | "
            f"{'met' if reached and rate >= 0.95 else '**not met**'} |"
        )
    for level in (30, 50):
        got = [r[f"at{level}"] for r in loose if r.get(f"at{level}")]
        errors = [g["degree"] - g["true"] for g in got]
        mae, mlo, mhi = _bootstrap_mae(errors, rng)
        covered = sum(1 for g in got if g["interval"] and g["interval"][0] <= g["true"] <= g["interval"][1])
        lines.append(
            f"| fused degree at {level} %: MAE ≤ 5 points | {mae:.1f} points (95 %: {mlo:.1f}–{mhi:.1f}; "
            f"n = {len(got)}; "
            f"mean error {np.mean(errors) if errors else math.nan:+.1f}) | {'met' if mae <= 5 else '**not met**'} |"
        )
        cov = covered / len(got) if got else 0.0
        lines.append(
            f"| fused degree at {level} %: 90 % interval covers 85–95 % | {_rate(covered, len(got))} | "
            f"{'met' if 0.85 <= cov <= 0.95 else '**not met**'} |"
        )
    proj = [r["projection"] for r in loose if r.get("projection")]
    within = sum(1 for p in proj if p["projected_day"] is not None and abs(p["projected_day"] - p["true_day"]) <= 9.0)
    lines.append(
        f"| projected alarm 30 days ahead within ±30 % (±9 days) | {_rate(within, len(proj))} "
        f"(no projection: {sum(1 for p in proj if p['projected_day'] is None)}) | — |"
    )
    order = [r["order_same"] for r in rows if "order_same" in r]
    lines.append(
        f"| any arrival order, the same condition (to 1e-9) | {sum(order)} of {len(order)} turbines identical "
        "(shuffled, a tenth twice) | " + ("met" if order and all(order) else "**not met**") + " |"
    )
    checks = [c for r in loose for c in r.get("checks", [])]
    if checks:
        diff = [c["signal"] - c["feature"] for c in checks]
        lines += [
            "",
            f"Signal level against feature level ({len(checks)} records of "
            f"{len({(r['index']) for r in loose if r.get('checks')})} "
            f"turbines, at 20, 40 and 60 %): the change's median degree of a record simulated at the true degree "
            f"minus the median of the feature-level pool there: mean {np.mean(diff):+.1f} points, "
            f"median |difference| {np.median(np.abs(diff)):.1f} points.",
        ]
    if loose:
        lines += [
            "",
            "One record's reading of its change since the baseline (the feature-level pools, each turbine's "
            "median over its draws), by the true degree of its loose planet: the evidence the condition fuses.",
            "",
            "| true degree [%] | median over turbines | 10th–90th percentile |",
            "|---|---|---|",
        ]
        for g in (0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0):
            pools = [{float(k): v for k, v in r.get("pool", {}).items()} for r in loose]
            vals = [p[g] for p in pools if g in p]
            if vals:
                lines.append(
                    f"| {g:.0f} | {np.median(vals):.1f} | {np.percentile(vals, 10):.1f}–{np.percentile(vals, 90):.1f} |"
                )
    lines += [
        "",
        "| turbine | looseness | onset day | 70 % after [d] | p | reached 20 / 50 on day | watch / alarm on day | "
        "at 30 %: fused [90 %] | at 50 %: fused [90 %] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in loose:
        w = next((d for to, d in r["entries"] if to in ("watch", "alarm")), None)
        a = next((d for to, d in r["entries"] if to == "alarm"), None)

        def at(level: int, row: dict[str, Any] = r) -> str:
            g = row.get(f"at{level}")
            return f"{g['degree']:.1f} [{g['interval'][0]:.1f}, {g['interval'][1]:.1f}]" if g else "—"

        fmt = lambda v: "—" if v is None else f"{v:.1f}"  # noqa: E731
        lines.append(
            f"| {r['seed']}/{r['index']} | yes | {r['onset']:.1f} | {r['reach']:.0f} | {r['exponent']:.2f} | "
            f"{fmt(r.get('t20'))} / {fmt(r.get('t50'))} | {fmt(w)} / {fmt(a)} | {at(30)} | {at(50)} |"
        )
    return lines + [""]


def jobs_for(world: str, split: str, turbines: int, days: float, per_day: int, check: int) -> list[Job]:
    seeds = SPLITS[split]
    out = []
    for i in range(turbines):
        out.append(
            Job(
                world=world,
                seed=seeds[i % len(seeds)],
                index=i,
                loose=i % LOOSE_SHARE == 0,
                maintenance=i % LOOSE_SHARE == 1 and i % 4 == 1,
                sensor_trouble=i % 5 == 2,
                days=days,
                per_day=per_day,
                check=i < check * LOOSE_SHARE,
            )
        )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--split",
        choices=sorted(SPLITS),
        default="fleet-held-out",
        help="the seeds (benchmarks/seeds.py): fleet-held-out for the report (held-out is spent for this study), "
        "tuning to set constants on",
    )
    parser.add_argument("--world", choices=("both", *vf.WORLDS), default="both")
    parser.add_argument("--turbines", type=int, default=100)
    parser.add_argument("--days", type=float, default=365.0)
    parser.add_argument("--per-day", type=int, default=4)
    parser.add_argument("--check", type=int, default=4, help="loose turbines per world also run at signal level")
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--cache", default=vf.DEFAULT_CACHE)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--raw", type=Path, default=None, help="keep every turbine's outcome here (JSON)")
    parser.add_argument("--from-raw", type=Path, default=None, help="report the outcomes of an earlier --raw")
    parser.add_argument("--pools", type=Path, default=None, help="keep every turbine's judged records here (.npz)")
    parser.add_argument(
        "--from-pools",
        type=Path,
        default=None,
        help="judge the condition again on the records an earlier --pools kept (no simulation)",
    )
    args = parser.parse_args(argv)
    worlds = vf.WORLDS if args.world == "both" else (args.world,)
    wall = time.time()
    jobs = [j for w in worlds for j in jobs_for(w, args.split, args.turbines, args.days, args.per_day, args.check)]
    import json

    results: list[dict[str, Any]] = []
    stamp = f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M}"
    if args.from_raw is not None:
        saved = json.loads(args.from_raw.read_text())
        results, minutes = saved["results"], saved["minutes"]
        stamp, commit = saved.get("stamp", stamp), saved.get("commit", "")
    else:
        import functools

        _init(args.cache)
        if args.from_pools is not None:
            work, items = rejudge, [str(_pools_path(args.from_pools, j)) for j in jobs]
        else:
            if args.pools is not None:
                args.pools.mkdir(parents=True, exist_ok=True)
            work = functools.partial(run_turbine, pools_dir=None if args.pools is None else str(args.pools))
            items = jobs
        with multiprocessing.get_context("spawn").Pool(
            args.processes, initializer=_init, initargs=(args.cache,)
        ) as pool:
            for i, r in enumerate(pool.imap_unordered(work, items), 1):
                results.append(r)
                if sys.stderr.isatty():
                    print(f"\r{i}/{len(jobs)} turbines", end="", file=sys.stderr, flush=True)
        minutes = (time.time() - wall) / 60.0
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        if args.raw is not None:
            saved = {"results": results, "minutes": minutes, "stamp": stamp, "commit": commit}
            args.raw.write_text(json.dumps(saved, default=float))
    from benchmarks.machine import cpu_model

    head = [
        "# Fleet validation of the asset's condition",
        "",
        f"Generated by `python -m benchmarks.validate_fleet --split {args.split} --world {args.world} --turbines "
        f"{args.turbines} --per-day {args.per_day}` on {stamp} UTC; {cpu_model()}, "
        f"{args.processes} processes, Python {platform.python_version()}, numpy {np.__version__}, git {commit}; wall "
        f"time **{minutes:.1f} min**, {sum(r.get('cpu_s', 0.0) for r in results) / 60:.1f} min CPU.",
        "",
        (__doc__ or "").split("\n\n", 1)[1].strip(),
        "",
        f"The split: **{args.split}** (benchmarks/seeds.py). How the condition's constants were set "
        "(docs/model.md § 8.5), and on what:",
        "",
        "- Eqs. 111–114 (the onset rate, the growth-rate range and its 96 values, the half-day onset grid, the "
        "unexplained share, the record weight 1, the state rule's 0.5 and 0.1): chosen before this script first "
        "ran, on the synthetic records of tests/diagnosis/test_condition.py. The learned baseline's 8 records per "
        "class was chosen a priori; the change's floor (CHANGE_FLOOR) on a record identical to its baseline's.",
        "- Eqs. 115 and 116 (2026-12-25): set on the **tuning** split's pools (seeds TUNING, 100 turbines a "
        "world, kept with `--pools` and judged again with `--from-pools`): the unexplained margin b = 10 nats and "
        "the Beta rates before and after a change measured by `python -m benchmarks.condition_constants`; the "
        "steady share h the share of healthy turbines whose rate is ≥ 0.5 there; the reading scale's σ_s = 0.12 "
        "chosen by the fused degree's interval coverage among 0.26 (100 % at 30 and 50 %) and 0.12 (85 %, 83 %). "
        "A reading curve μ(d) (the change estimator's mean bias by degree) was tried there too and not adopted: "
        "it took watch within 7 days of 20 % from 94 % to 50 %. docs/notes/fleet-validation-2026-12-25.md has "
        "the tuning split's tables.",
        "- The first held-out report (2026-12-24) was on the seeds HELD_OUT, looked at before Eqs. 115 and 116 "
        "were set; the split **fleet-held-out** (FLEET_HELD_OUT) was drawn afresh for the report after them, and "
        "no constant was set on it.",
        "",
        "What the figures of the first held-out run said and why: docs/notes/fleet-validation-2026-12-24.md; "
        "of this one: docs/notes/fleet-validation-2026-12-25.md.",
        "",
        "What is not simulated: records over the power curve (every record is at rated power, one operating "
        "class and one learned baseline per turbine), slow benign drift of the lines (season, temperature), and "
        "two loose planets.",
        "",
    ]
    body = []
    for w in worlds:
        body += world_report(w, sorted([r for r in results if r["world"] == w], key=lambda r: r["index"]), args.days)
    args.out.write_text("\n".join(head + body))
    print("\n".join(body))
    print(f"wrote {args.out} in {minutes:.1f} min", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
