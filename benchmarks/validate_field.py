"""Validation of the verdicts on records from a world the templates did not come from.

    python -m benchmarks.validate_field [--quick] [--workers 2] [--cache DIR] [--out docs/validation-field.md]
                                        [--json rows.json]

The templates are simulated for the nominal gearbox, an ideal one: pins where they belong, every
planet carrying its share, no torque ripple, the nominal contact and damping constants, the
nominal path. Every record here comes from a *perturbed* gearbox instead (``PERTURBED``): its
contact, fit, damping and support constants drawn over documented ranges, manufacturing errors
giving a load-sharing factor K_γ up to 1.3, a carrier run-out, 1P (and 3P) torque ripple up to
5 %, a transmission path of its own (tightness η, gain, spectral tilt, one broad resonance) and
white noise at 10–30 dB SNR. The estimator is given only what an operator knows: the nominal
gearbox, the speed, and the power — or not the power.

Two studies:

* **single records**: healthy, one, two and all three planets loose at 10–70 %
  (two planets also at unequal degrees), each record diagnosed with its power given and without;
* **baselines**: turbines, each one perturbed world kept
  (its constants, errors, path), whose baseline is built from five healthy records at rated
  power; later records are healthy or loose at 20–60 % and are judged against the baseline.

Powers are drawn near the bank grid (50, 75, 100 % of rated, 0–2 % below) so that four banks
(500, 1000, 1500, 2000 kW at 12 rpm, kept in ``--cache``) serve every record; a record without its
power is matched against all four (``UNKNOWN_POWER_FRACTIONS``). Seeds are fixed: the same
command gives the same table. Progress goes to stderr (tqdm), the report to ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from model import MODEL_VERSION, Gearbox, ManufacturingErrors, OperatingPoint, simulate
from model.diagnosis import baseline as bl
from model.diagnosis import causes
from model.diagnosis.chain import UNKNOWN_POWER_FRACTIONS, finish, prepare, template_duration
from model.diagnosis.templates import DEFAULT_DEGREES, BankSpec, TemplateCache, build_bank
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static

from .machine import cpu_model

ROOT = Path(__file__).resolve().parents[1]
SEED = 20261216
FS_HZ = 5120.0
SPEED_RPM = 12.0
RATED_KW = 2000.0
N = 3
#: Record length [s]: 6.4 carrier turns at 12 rpm, not a whole number of them (as in the field).
DURATION_S = 32.0
DEFAULT_CACHE = "/tmp/ps-field-cache"

# ------------------------------------------------------------------ the perturbed world

#: Multipliers of the nominal value, drawn log-uniform between the bounds.
LOG_UNIFORM = {
    "chain.fit_stiffness_loose": (0.5, 2.0),
    "chain.bore_contact_stiffness": (0.7, 1.4),
    "chain.fit_damping": (0.5, 2.0),
    "chain.fit_stiffness_normal": (0.8, 1.25),
    "chain.pin_stiffness": (0.8, 1.25),
    "bearing.contact_stiffness": (0.8, 1.25),
}
#: Values drawn uniform between the bounds.
UNIFORM = {
    "chain.friction_coefficient": (0.1, 0.3),
    "chain.slip_ratio": (0.02, 0.2),
    "gears.mesh_damping_ratio": (0.03, 0.08),
}
POWER_LEVELS = (0.5, 0.75, 1.0)  # of rated
POWER_BELOW = (0.0, 0.02)  # drawn fraction below the level
ETA_RANGE = (1.0, 16.0)  # path tightness η, log-uniform
GAIN_SIGMA = 0.5  # ln sensor gain ~ N(0, 0.5²)
TILT_HZ = 500.0
TILT_BETA = (-0.5, 0.5)  # |H| ∝ (f / 500 Hz)^β
RESONANCE_DB = (-6.0, 6.0)
RESONANCE_HZ = (150.0, 2000.0)  # log-uniform
RESONANCE_Q = (1.0, 4.0)
SNR_DB = (10.0, 30.0)
K_GAMMA_HEALTHY = (1.0, 1.3)  # load-sharing factor of a healthy record (static, drawn)
K_GAMMA_LOOSE = (1.0, 1.2)  # ... of a record with loose planets (the gearbox is never ideal)
RIPPLE_1P = (0.0, 0.05)
RIPPLE_3P = (0.0, 0.02)
RIPPLE_SPREAD = (0.7, 1.3)  # record-to-record factor on a turbine's ripple amplitudes
RUNOUT_M = (0.0, 20e-6)  # carrier run-out [m]
DEGREES = (10.0, 70.0)  # looseness degree, uniform [%]
BASELINE_POWER = (1960.0, 2000.0)  # the baseline study's records [kW] (one operating class, one bank)

PERTURBED = {
    **{k: ("log-uniform ×", v) for k, v in LOG_UNIFORM.items()},
    **{k: ("uniform", v) for k, v in UNIFORM.items()},
    "power": ("levels of rated, minus uniform", (POWER_LEVELS, POWER_BELOW)),
    "path.tightness η": ("log-uniform", ETA_RANGE),
    "sensor gain": ("log-normal σ", GAIN_SIGMA),
    "path tilt β (|H| ∝ (f/500 Hz)^β)": ("uniform", TILT_BETA),
    "path resonance gain [dB]": ("uniform", RESONANCE_DB),
    "path resonance f₀ [Hz]": ("log-uniform", RESONANCE_HZ),
    "path resonance Q": ("uniform", RESONANCE_Q),
    "SNR [dB] (white noise)": ("uniform", SNR_DB),
    "K_γ, healthy records": ("uniform target", K_GAMMA_HEALTHY),
    "K_γ, records with loose planets": ("uniform target", K_GAMMA_LOOSE),
    "1P torque ripple a₁ (per turbine; phase fixed)": ("uniform", RIPPLE_1P),
    "3P torque ripple a₃ (per turbine; phase fixed)": ("uniform", RIPPLE_3P),
    "ripple amplitude, record to record": ("uniform factor", RIPPLE_SPREAD),
    "carrier run-out [m]": ("uniform", RUNOUT_M),
    "looseness degree [%]": ("uniform", DEGREES),
}


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def draw_world(rng: np.random.Generator, k_gamma_range: tuple[float, float]) -> dict[str, Any]:
    """One turbine: its constants, its error pattern and target K_γ, its path."""
    w: dict[str, Any] = {name: _log_uniform(rng, *r) for name, r in LOG_UNIFORM.items()}
    w.update({name: float(rng.uniform(*r)) for name, r in UNIFORM.items()})
    phi = float(rng.uniform(0, 2 * math.pi))
    w["pattern"] = [math.cos(phi - 2 * math.pi * n / N) for n in range(N)]
    w["k_gamma_target"] = float(rng.uniform(*k_gamma_range))
    w["p1"] = float(rng.uniform(*RIPPLE_1P))
    w["p1_phase_rad"] = float(rng.uniform(0, 2 * math.pi))
    w["p3"] = float(rng.uniform(*RIPPLE_3P))
    w["p3_phase_rad"] = float(rng.uniform(0, 2 * math.pi))
    w["runout_m"] = float(rng.uniform(*RUNOUT_M))
    w["runout_phase_rad"] = float(rng.uniform(0, 2 * math.pi))
    w["path"] = {
        "eta": _log_uniform(rng, *ETA_RANGE),
        "ln_gain": float(rng.normal(0.0, GAIN_SIGMA)),
        "beta": float(rng.uniform(*TILT_BETA)),
        "res_db": float(rng.uniform(*RESONANCE_DB)),
        "res_hz": _log_uniform(rng, *RESONANCE_HZ),
        "res_q": float(rng.uniform(*RESONANCE_Q)),
    }
    return w


def draw_record(
    rng: np.random.Generator, w: dict[str, Any], power_range: tuple[float, float] | None = None
) -> dict[str, Any]:
    """What changes from record to record of one turbine: power, the ripple's amplitude (its phase is the
    turbine's: wind shear and tower shadow are fixed in rotor azimuth, which is the carrier angle), noise."""
    if power_range is None:
        power = RATED_KW * float(rng.choice(POWER_LEVELS)) * (1.0 - float(rng.uniform(*POWER_BELOW)))
    else:
        power = float(rng.uniform(*power_range))
    spread = float(rng.uniform(*RIPPLE_SPREAD))
    return {
        "power_kw": power,
        "p1": w["p1"] * spread,
        "p1_phase_rad": w["p1_phase_rad"],
        "p3": w["p3"] * spread,
        "p3_phase_rad": w["p3_phase_rad"],
        "snr_db": float(rng.uniform(*SNR_DB)),
        "noise_seed": int(rng.integers(2**31)),
    }


def perturbed_gearbox(w: dict[str, Any]) -> Gearbox:
    """The nominal gearbox with the turbine's constants (no errors yet) and its path tightness."""
    box = Gearbox()
    parts: dict[str, dict[str, float]] = {}
    for name in (*LOG_UNIFORM, *UNIFORM):
        part, field = name.split(".")
        base = getattr(getattr(box, part), field)
        parts.setdefault(part, {})[field] = base * w[name] if name in LOG_UNIFORM else w[name]
    parts.setdefault("path", {})["tightness"] = w["path"]["eta"]
    return dataclasses.replace(
        box, **{part: dataclasses.replace(getattr(box, part), **f) for part, f in parts.items()}
    ).validate()


def _errors(w: dict[str, Any], scale: float) -> ManufacturingErrors:
    """Tangential pin errors and tooth-thickness offsets, scale × pattern [m] (Eqs. 100, 102), and the run-out."""
    e = tuple(float(scale * p) for p in w["pattern"])
    return ManufacturingErrors(
        pin_tangential_error_m=e,
        mesh_error_offset_m=e,
        carrier_runout_m=w["runout_m"],
        carrier_runout_phase_rad=w["runout_phase_rad"],
    )


def static_k_gamma(box: Gearbox, power_kw: float) -> float:
    """K_γ = max/mean of the static ring-mesh forces (Eq. 106)."""
    ring = solve_static(assemble(box, OperatingPoint(SPEED_RPM, power_kw * 1e3), {})).mesh_forces[N:]
    return float(ring.max() / ring.mean())


def with_errors(
    box: Gearbox, w: dict[str, Any], power_kw: float, scale: float | None = None
) -> tuple[Gearbox, float, float]:
    """The gearbox with the error pattern scaled so that its static K_γ at ``power_kw`` is the target,
    the K_γ it has and the scale [m]; with ``scale`` given, those errors (a turbine keeps its errors).

    Secant steps on K_γ − 1 ∝ scale (linear within a few %), capped at 1 mm with the run-out; the K_γ
    of the errors returned is computed for them (a pattern at low power reaches a target with
    smaller errors).
    """
    if scale is not None:
        fixed = dataclasses.replace(box, errors=_errors(w, scale))
        return fixed, static_k_gamma(fixed, power_kw), scale
    # the pin displacement the gearbox allows (1 mm) holds the pin error and the carrier run-out together
    top = (1e-3 - w["runout_m"]) / max(abs(p) for p in w["pattern"])
    target = w["k_gamma_target"]
    scale, k = 0.3e-3, 1.0
    for _ in range(8):
        k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw)
        if abs(k - target) < 2e-3 or (scale >= top and k < target):
            break
        if target <= 1.0 + 1e-3:  # no pin errors at all: only the run-out's own asymmetry
            scale = 0.0
            k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw)
            break
        scale = min(top, scale * (target - 1.0) / max(k - 1.0, 1e-6))
    else:  # eight steps without convergence: the K_γ of the scale the loop ended on
        k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw)
    return dataclasses.replace(box, errors=_errors(w, scale)), k, scale


def path_response(freqs: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """|H(f)| of the turbine's path: (f / 500 Hz)^β times a peaking resonance of ``res_db`` dB (zero phase).

    G(f) [dB] = g / (1 + Q² (f/f₀ − f₀/f)²): g at f₀, half of it at the −3 dB points of a
    resonance of quality Q.
    """
    f = np.maximum(freqs, freqs[1])
    g_db = p["res_db"] / (1.0 + p["res_q"] ** 2 * (f / p["res_hz"] - p["res_hz"] / f) ** 2)
    return (f / TILT_HZ) ** p["beta"] * 10.0 ** (g_db / 20.0)


def record(
    w: dict[str, Any], r: dict[str, Any], faults: dict[int, float], scale: float | None = None
) -> tuple[np.ndarray, float]:
    """One record of a turbine [m/s²] through its path, with noise; and its static K_γ (``scale``: the
    turbine's pin and tooth errors [m], else tuned to its K_γ at the record's power).

    With ``--records DIR`` a record is kept there (``.npz``, keyed by everything that made it and the model
    version) and read back by a later run: a change to the estimator alone is then measured on the very same
    records in a fraction of the time.
    """
    folder = _CACHE.get("records")
    if folder is None:
        return _record(w, r, faults, scale)
    identity = json.dumps([MODEL_VERSION, w, r, sorted(faults.items()), scale, DURATION_S, FS_HZ], sort_keys=True)
    path = Path(folder) / f"{hashlib.sha256(identity.encode()).hexdigest()[:32]}.npz"
    if path.exists():
        with np.load(path, allow_pickle=False) as kept:
            return kept["x"], float(kept["k_gamma"])
    x, k_gamma = _record(w, r, faults, scale)
    partial = path.with_suffix(f".{os.getpid()}.tmp.npz")
    np.savez(partial, x=x, k_gamma=k_gamma)
    partial.replace(path)
    return x, k_gamma


def _record(
    w: dict[str, Any], r: dict[str, Any], faults: dict[int, float], scale: float | None
) -> tuple[np.ndarray, float]:
    box, k_gamma, _ = with_errors(perturbed_gearbox(w), w, r["power_kw"], scale)
    ripple = {k: r[k] for k in ("p1", "p1_phase_rad", "p3", "p3_phase_rad")}
    result = simulate(
        box,
        speed_rpm=SPEED_RPM,
        power_kw=r["power_kw"],
        faults=faults,
        fs_hz=FS_HZ,
        duration_s=DURATION_S,
        torque_ripple=ripple,
        keep=("sensor",),
    )
    x = result.sensor_acceleration
    freqs = np.fft.rfftfreq(x.size, 1.0 / FS_HZ)
    x = np.fft.irfft(np.fft.rfft(x) * path_response(freqs, w["path"]), n=x.size) * math.exp(w["path"]["ln_gain"])
    noise = np.random.default_rng(r["noise_seed"]).standard_normal(x.size)
    return x + noise * x.std() / 10.0 ** (r["snr_db"] / 20.0), k_gamma


# ------------------------------------------------------------------ diagnoses

_CACHE: dict[str, Any] = {}
NOMINAL = Gearbox()


def _init(cache_dir: str, records_dir: str | None = None) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _CACHE["cache"] = TemplateCache(cache_dir)
    if records_dir:
        Path(records_dir).mkdir(parents=True, exist_ok=True)
        _CACHE["records"] = records_dir


def _banks(prepared: Any) -> list:
    out = []
    for spec in prepared.bank.specs:
        bank = _CACHE["cache"].load(spec.key)
        if bank is None:
            raise RuntimeError(f"bank {spec.speed_rpm} rpm {spec.power_kw} kW is not in the cache")
        power = prepared.bank.record_power_kw if prepared.bank.power_given else spec.power_kw
        out.append((power, [(bank, 1.0)]))
    return out


def _exceedance(s: Any, degree: float) -> float:
    post = s.posterior
    return float(post.degree_posterior[post.degree_grid >= degree].sum()) if post is not None else float("nan")


def verdict(x: np.ndarray, power_kw: float | None, baseline: dict[str, Any] | None = None) -> dict[str, Any]:
    """The estimator's answer for one record, as the service gives it, with the nominal gearbox."""
    prepared = prepare(x, FS_HZ, NOMINAL, speed_rpm=SPEED_RPM, power_kw=power_kw)
    prepared_banks = _banks(prepared)
    d = finish(prepared, prepared_banks, baseline=baseline)
    s = d.severity
    by_cause = {c["cause"]: c for c in s.causes}
    loose = by_cause.get("looseness", {}).get("parameter", {})
    out = {
        "state": s.state,
        "degree": s.degree_percent,
        "interval": list(s.interval_percent),
        "top": s.causes[0]["cause"],
        "p_loose": by_cause.get("looseness", {}).get("probability", 0.0),
        "p_unexplained": by_cause.get("unexplained", {}).get("probability", 0.0),
        "planets": loose.get("loose_planets"),
        "beyond": s.beyond_loss_of_contact,
        # no family explains the record: its degree is not known (interval 0–100 %)
        "degree_known": not s.raised_by_unexplained,
        "power_estimate_kw": s.power.get("estimate_kw"),
        # the posterior mass at or above each state boundary (the degree mixture, all causes)
        "p_watch": _exceedance(s, 20.0),
        "p_alarm": _exceedance(s, 50.0),
        # the looseness cause's own estimate: its degree if it is looseness
        "degree_if_loose": loose.get("degree_percent"),
        "interval_if_loose": loose.get("interval_percent"),
    }
    # the record's path features beside the healthy template's at every η (to measure their spread)
    obs = causes.observe(prepared.matching, N)
    t = causes.templates_of(prepared_banks[0][1][0][0], obs)
    h = t.index("healthy")[0]
    out["features"] = {
        "band_names": list(obs.band_names),
        "bands": obs.bands.tolist(),
        "shape": np.log(obs.path[1:] / obs.path[0]).tolist(),
        "etas": list(t.etas),
        "template_bands": t.bands[h].tolist(),
        "template_shape": np.log(t.path[h][:, 1:] / t.path[h][:, :1]).tolist(),
    }
    if s.baseline is not None:
        out["baseline"] = {
            "covered": s.baseline.get("covered"),
            "significant": s.baseline.get("significant"),
            "change": (s.baseline.get("change") or {}).get("degree_percent"),
            "single_state": s.single_record_state,
        }
    return out, d


def run_single(job: dict[str, Any]) -> dict[str, Any]:
    """One single-record case: a turbine world, a record, diagnosed with and without its power."""
    rng = np.random.default_rng([job.get("seed", SEED), 1, job["index"]])
    w = draw_world(rng, K_GAMMA_HEALTHY if not job["faults"] else K_GAMMA_LOOSE)
    r = draw_record(rng, w)
    faults = {int(k): float(v) for k, v in job["faults"].items()}
    started = time.perf_counter()
    x, k_gamma = record(w, r, faults)
    given, _ = verdict(x, r["power_kw"])
    unknown, _ = verdict(x, None)
    return {
        **job,
        "k_gamma": k_gamma,
        "p1": r["p1"],
        "p3": r["p3"],
        "snr_db": r["snr_db"],
        "eta": w["path"]["eta"],
        "power_kw": r["power_kw"],
        "given": given,
        "unknown": unknown,
        "seconds": time.perf_counter() - started,
    }


def turbine(job: dict[str, Any]) -> tuple[np.random.Generator, dict[str, Any], float, float, list]:
    """One turbine of the baseline study, drawn: its random stream (for its later records), its world, its K_γ
    and pin/tooth error scale [m] (tuned once at the middle of its power range and kept), and the readings of
    its five healthy baseline records."""
    rng = np.random.default_rng([job.get("seed", SEED), 2, job["index"]])
    w = draw_world(rng, K_GAMMA_HEALTHY)
    _, k_gamma, scale = with_errors(perturbed_gearbox(w), w, sum(BASELINE_POWER) / 2)
    readings = []
    for i in range(bl.MIN_RECORDS):
        r = draw_record(rng, w, BASELINE_POWER)
        x, _ = record(w, r, {}, scale)
        prepared = prepare(x, FS_HZ, NOMINAL, speed_rpm=SPEED_RPM, power_kw=r["power_kw"])
        result = {
            "features": prepared.analysis.features,
            "operating_point": {"speed_rpm": SPEED_RPM, "power_kw": r["power_kw"]},
        }
        readings.append(bl.reading(f"b{i}", result, N, SPEED_RPM, RATED_KW))
    return rng, w, k_gamma, scale, readings


def later_records(
    job: dict[str, Any], rng: np.random.Generator, w: dict[str, Any], scale: float
) -> Iterator[tuple[dict[int, float], dict[str, Any], np.ndarray]]:
    """The turbine's later records, in the job's order: (faults, the record's draw, the record [m/s²])."""
    for faults in job["later"]:
        r = draw_record(rng, w, BASELINE_POWER)
        f = {int(k): float(v) for k, v in faults.items()}
        x, _ = record(w, r, f, scale)
        yield f, r, x


def run_turbine(job: dict[str, Any]) -> dict[str, Any]:
    """One turbine of the baseline study: five healthy baseline records, then later healthy and loose ones."""
    rng, w, k_gamma, scale, readings = turbine(job)
    out: dict[str, Any] = {"index": job["index"], "k_gamma": k_gamma, "eta": w["path"]["eta"], "later": []}
    try:
        classes = bl.build(readings, N)
    except bl.BaselineRefused as refused:
        out["refused"] = refused.message
        return out
    doc = {"id": f"bl_{job['index']}", "classes": {k: v.to_json() for k, v in classes.items()}, "history": []}
    for faults, (f, r, x) in zip(job["later"], later_records(job, rng, w, scale), strict=True):
        v, _ = verdict(x, r["power_kw"], baseline=doc)
        out["later"].append({"faults": faults, "degree_true": max(f.values(), default=0.0), "snr_db": r["snr_db"], **v})
    return out


# ------------------------------------------------------------------ the cases


def single_jobs(quick: bool, seed: int = SEED) -> list[dict[str, Any]]:
    rng = np.random.default_rng([seed, 0])
    counts = (
        {"healthy": 16, "one": 16, "two": 6, "all": 6, "two unequal": 4}
        if quick
        else {"healthy": 60, "one": 48, "two": 20, "all": 20, "two unequal": 12}
    )
    jobs = []
    for kind, count in counts.items():
        for _ in range(count):
            if kind == "healthy":
                faults: dict[int, float] = {}
            elif kind == "one":
                faults = {int(rng.integers(1, N + 1)): float(rng.uniform(*DEGREES))}
            elif kind == "two":
                d = float(rng.uniform(*DEGREES))
                faults = {int(p): d for p in rng.choice(np.arange(1, N + 1), 2, replace=False)}
            elif kind == "two unequal":
                faults = {
                    int(p): float(rng.uniform(*DEGREES)) for p in rng.choice(np.arange(1, N + 1), 2, replace=False)
                }
            else:
                d = float(rng.uniform(*DEGREES))
                faults = {p: d for p in range(1, N + 1)}
            jobs.append(
                {
                    "index": len(jobs),
                    "seed": seed,
                    "kind": kind,
                    "faults": faults,
                    "degree_true": max(faults.values(), default=0.0),
                }
            )
    return jobs


def turbine_jobs(quick: bool, seed: int = SEED) -> list[dict[str, Any]]:
    rng = np.random.default_rng([seed, 3])
    jobs = []
    for i in range(4 if quick else 12):
        later: list[dict[int, float]] = [{}, {}, {}]
        for _ in range(2):
            later.append({int(rng.integers(1, N + 1)): float(rng.uniform(20.0, 60.0))})
        d = float(rng.uniform(20.0, 60.0))
        later.append({p: d for p in range(1, N + 1)})  # every planet loose: symmetric, the hardest
        jobs.append({"index": i, "seed": seed, "later": later})
    return jobs


def ensure_banks(cache: TemplateCache, workers: int) -> dict[str, float]:
    """The four banks every record here is matched against (built once, then found in the cache) [s each]."""
    built = {}
    for fraction in UNKNOWN_POWER_FRACTIONS:
        power = fraction * RATED_KW
        spec = BankSpec.make(NOMINAL, SPEED_RPM, power, FS_HZ, template_duration(SPEED_RPM), DEFAULT_DEGREES)
        if cache.load(spec.key) is not None:
            continue
        started = time.perf_counter()
        with tqdm(total=100, desc=f"bank {power:.0f} kW", unit="%", file=sys.stderr) as bar:

            def step(f: float, bar: Any = bar) -> None:
                bar.n = round(100 * f)
                bar.refresh()

            build_bank(
                NOMINAL,
                SPEED_RPM,
                power,
                fs_hz=FS_HZ,
                duration_s=spec.duration_s,
                degrees=spec.degrees,
                cache=cache,
                workers=workers,
                progress=step,
            )
        built[f"{power:.0f} kW"] = time.perf_counter() - started
    return built


# ------------------------------------------------------------------ the report


def _pct(k: int, n: int) -> str:
    return f"{100 * k / n:.1f} % ({k}/{n})" if n else "—"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def covers(v: dict[str, Any], truth: float) -> bool:
    lo, hi = v["interval"]
    return lo - 1e-9 <= truth <= hi + 1e-9


def binomial_band(n: int, p: float) -> float:
    """Two standard errors of a rate p over n cases."""
    return 2.0 * math.sqrt(p * (1.0 - p) / n) if n else float("nan")


def _if_loose(cell: list[dict[str, Any]], mode: str) -> str:
    """The looseness cause's own degree (its estimate were the cause known to be looseness): MAE and how often its
    90 % interval covers the truth; '—' for healthy records."""
    if not cell or not cell[0]["faults"]:
        return "—"
    errs, cov = [], 0
    for r in cell:
        v = r[mode]
        degree, interval = v.get("degree_if_loose"), v.get("interval_if_loose")
        errs.append(abs((degree or 0.0) - r["degree_true"]))
        cov += bool(interval) and interval[0] - 1e-9 <= r["degree_true"] <= interval[1] + 1e-9
    return f"{np.mean(errs):.1f}, {cov}/{len(cell)}"


def single_report(rows: list[dict[str, Any]]) -> tuple[str, list[list[str]]]:
    """Tables of the single-record study and its rows of the goals table."""
    out = []
    goals = []
    for mode, label in (("given", "power given"), ("unknown", "power not given")):
        healthy = [r for r in rows if r["kind"] == "healthy"]
        loose = [r for r in rows if r["kind"] != "healthy"]
        equal = [r for r in loose if r["kind"] != "two unequal"]
        alarms = sum(r[mode]["state"] == "alarm" for r in healthy)
        watches = sum(r[mode]["state"] == "watch" for r in healthy)
        big = [r for r in loose if r["degree_true"] >= 30.0]
        normal_big = sum(r[mode]["state"] == "normal" for r in big)
        errs = [abs(r[mode]["degree"] - r["degree_true"]) for r in equal]
        mae = float(np.mean(errs)) if errs else float("nan")
        # a record no family explains has no degree estimate (its interval is the whole range): left out of the
        # coverage, which scores 90 % intervals, and counted beside it
        known = [r for r in equal if r[mode].get("degree_known", True)]
        cov = [covers(r[mode], r["degree_true"]) for r in known]
        c = sum(cov) / len(cov) if cov else float("nan")
        # the cause is distinguishable where the lines stand out of every asymmetry a healthy gearbox makes:
        # healthy records and looseness from 20 % (docs/severity-notes.md: below it, K_γ 1.3 makes as much)
        dist = healthy + [r for r in equal if r["degree_true"] >= 20.0]
        not_loose = ("healthy", "load_sharing", "torque_ripple")
        right = sum(r[mode]["top"] == "looseness" if r["faults"] else r[mode]["top"] in not_loose for r in dist)
        goals += [
            [
                f"healthy (K_γ ≤ 1.3, 1P ≤ 5 %) called alarm never — {label}",
                _pct(alarms, len(healthy)),
                "met" if alarms == 0 else "**not met**",
            ],
            [
                f"healthy called watch ≤ 5 % — {label}",
                _pct(watches, len(healthy)),
                "met" if watches <= 0.05 * len(healthy) else "**not met**",
            ],
            [
                f"≥ 30 % loose (1, 2 or 3 planets) called normal ≤ 5 % — {label}",
                _pct(normal_big, len(big)),
                "met" if normal_big <= 0.05 * len(big) else "**not met**",
            ],
            [
                f"MAE ≤ 8 points, 10–70 % (equal degrees) — {label}",
                f"{mae:.1f} (n = {len(errs)})",
                "met" if mae <= 8.0 else "**not met**",
            ],
            [
                f"(beside the MAE and interval goals) the looseness cause's own degree, one or two planets: "
                f"MAE, intervals covering — {label}",
                _if_loose([r for r in equal if r["kind"] in ("one", "two")], mode),
                "information",
            ],
            [
                f"90 % intervals cover the truth 85–95 % — {label}",
                f"{100 * c:.1f} % ± {100 * binomial_band(len(cov), c):.1f} (n = {len(cov)}; "
                f"{len(equal) - len(known)} unexplained, degree not known, left out)",
                "met" if 0.85 <= c <= 0.95 else "**not met**",
            ],
            [
                f"most probable cause right ≥ 90 % where distinguishable — {label}",
                _pct(right, len(dist)),
                "met" if right >= 0.9 * len(dist) else "**not met**",
            ],
        ]
        body = []
        for kind in ("healthy", "one", "two", "all", "two unequal"):
            for lo, hi in ((0, 0.1), (10, 20), (20, 30), (30, 50), (50, 70.1)) if kind != "healthy" else ((0, 0.1),):
                cell = [r for r in rows if r["kind"] == kind and lo <= r["degree_true"] < hi]
                if not cell:
                    continue
                states = Counter(r[mode]["state"] for r in cell)
                tops = Counter(r[mode]["top"] for r in cell)
                e = [abs(r[mode]["degree"] - r["degree_true"]) for r in cell]
                cv = sum(covers(r[mode], r["degree_true"]) for r in cell)
                planets = Counter(str(r[mode]["planets"]) for r in cell if r[mode]["top"] == "looseness")
                want = {"one": "1", "two": "2", "two unequal": "2", "all": "all"}.get(kind)
                pl = f"{planets.get(want, 0)}/{sum(planets.values())}" if want else "—"
                body.append(
                    [
                        kind,
                        "—" if kind == "healthy" else f"{lo:g}–{min(hi, 70):g}",
                        str(len(cell)),
                        f"{states.get('normal', 0)} / {states.get('watch', 0)} / {states.get('alarm', 0)}",
                        ", ".join(f"{k} {v}" for k, v in tops.most_common()),
                        pl,
                        f"{np.mean(e):.1f} / {np.max(e):.1f}",
                        f"{cv}/{len(cell)}",
                        _if_loose(cell, mode),
                    ]
                )
        out.append(
            f"### {label.capitalize()}\n\n"
            + _table(
                [
                    "loose planets",
                    "degree [%]",
                    "n",
                    "normal / watch / alarm",
                    "most probable cause",
                    "planet count right",
                    "MAE / max error [points]",
                    "interval covers",
                    "if looseness: MAE, covers",
                ],
                body,
            )
        )
        kg = [r for r in healthy]
        by_kg = []
        for lo, hi in ((1.0, 1.1), (1.1, 1.2), (1.2, 1.5)):
            cell = [r for r in kg if lo <= r["k_gamma"] < hi]
            if cell:
                states = Counter(r[mode]["state"] for r in cell)
                by_kg.append(
                    [
                        f"{lo:.1f}–{min(hi, 1.3):.1f}",
                        str(len(cell)),
                        f"{states.get('normal', 0)} / {states.get('watch', 0)} / {states.get('alarm', 0)}",
                        f"{np.mean([r[mode]['p_loose'] for r in cell]):.2f}",
                        f"{np.max([r[mode]['degree'] for r in cell]):.1f}",
                    ]
                )
        out.append(
            f"Healthy records by their load-sharing factor ({label}):\n\n"
            + _table(["K_γ", "n", "normal / watch / alarm", "mean P(looseness)", "largest degree read [%]"], by_kg)
        )
    return "\n\n".join(out), goals


def feature_spread(rows: list[dict[str, Any]]) -> str:
    """How far the healthy records' path features sit from the healthy template at the record's own η (the
    nearest of the bank's η): the spread the estimator's BAND_ERROR and PATH_SHAPE_ERROR stand for (log)."""
    healthy = [r for r in rows if r["kind"] == "healthy"]
    if not healthy:
        return "no healthy records"
    names = sorted({n for r in healthy for n in r["given"]["features"]["band_names"]})
    diffs: dict[str, list[float]] = {}
    for r in healthy:
        f = r["given"]["features"]
        i = int(np.argmin(np.abs(np.log(f["etas"]) - math.log(r["eta"]))))
        for name, b, tb in zip(f["band_names"], f["bands"], f["template_bands"][i], strict=True):
            diffs.setdefault(f"band {name}", []).append(b - tb)
        for m, (sh, tsh) in enumerate(zip(f["shape"], f["template_shape"][i], strict=True), start=2):
            diffs.setdefault(f"planet-pass shape ln(A_{m}N / A_N)", []).append(sh - tsh)
    rows_out = [
        [
            k,
            str(len(v)),
            f"{np.mean(v):+.2f}",
            f"{np.std(v, ddof=1):.2f}",
            f"{math.sqrt(np.mean(np.square(v))):.2f}",
            f"{np.max(np.abs(v)):.2f}",
        ]
        for k, v in diffs.items()
    ]
    complete = [r for r in healthy if list(r["given"]["features"]["band_names"]) == names]
    correlations = []
    if len(complete) > 3 and len(names) > 1:
        dev = []
        for r in complete:
            f = r["given"]["features"]
            i = int(np.argmin(np.abs(np.log(f["etas"]) - math.log(r["eta"]))))
            dev.append(np.subtract(f["bands"], f["template_bands"][i]))
        corr = np.corrcoef(np.array(dev).T)
        correlations = [f"{a}–{b} {corr[i, j]:+.2f}" for i, a in enumerate(names) for j, b in enumerate(names) if i < j]
    spreads = ", ".join(f"{n} {causes.BAND_ERROR.get(n, causes.BAND_ERROR_DEFAULT):g}" for n in names)
    used = (
        f"The estimator assumes spreads (BAND_ERROR) of {spreads} and {causes.PATH_SHAPE_ERROR:g} for the "
        f"shape (PATH_SHAPE_ERROR)."
    )
    if correlations:
        assumed = ", ".join(f"{a}–{b} {rho:+.2f}" for (a, b), rho in causes.BAND_ERROR_CORRELATION.items())
        used += (
            f" The band deviations' correlations over the {len(complete)} records holding every band: "
            f"{', '.join(correlations)}; the estimator assumes {assumed} (BAND_ERROR_CORRELATION), the rest 0."
        )
    header = ["feature (log)", "n", "mean", "standard deviation", "RMS (what the likelihood needs)", "largest"]
    return _table(header, rows_out) + "\n\n" + used


def baseline_report(turbines: list[dict[str, Any]]) -> tuple[str, list[list[str]]]:
    refused = [t for t in turbines if "refused" in t]
    later = [v for t in turbines for v in t["later"]]
    healthy = [v for v in later if v["degree_true"] == 0.0]
    loose = [v for v in later if v["degree_true"] >= 20.0]
    watch = sum(v["state"] == "watch" for v in healthy)
    alarm = sum(v["state"] == "alarm" for v in healthy)
    seen = sum(v["state"] != "normal" for v in loose)
    single_seen = sum(v["baseline"]["single_state"] in ("watch", "alarm") for v in loose if v.get("baseline"))
    errs = [
        abs(v["baseline"]["change"] - v["degree_true"])
        for v in loose
        if v.get("baseline") and v["baseline"]["change"] is not None
    ]
    goals = [
        [
            "with a baseline: healthy called watch ≤ 1 %",
            _pct(watch, len(healthy)),
            "met" if watch <= 0.01 * len(healthy) else "**not met**",
        ],
        [
            "with a baseline: healthy called alarm never",
            _pct(alarm, len(healthy)),
            "met" if alarm == 0 else "**not met**",
        ],
        [
            "with a baseline: ≥ 20 % loose called not normal ≥ 95 % (accepted baselines)",
            _pct(seen, len(loose)),
            "met" if seen >= 0.95 * len(loose) else "**not met**",
        ],
    ]
    rows = []
    for t in turbines:
        if "refused" in t:
            rows.append([str(t["index"]), f"{t['k_gamma']:.2f}", "refused: " + t["refused"][:80], "", ""])
            continue
        for v in t["later"]:
            b = v.get("baseline") or {}
            rows.append(
                [
                    str(t["index"]),
                    f"{t['k_gamma']:.2f}",
                    "healthy"
                    if not v["faults"]
                    else ", ".join(f"planet {k} {d:.0f} %" for k, d in v["faults"].items()),
                    f"{b.get('single_state')} → **{v['state']}**",
                    f"{b['change']:.1f}" + (" (significant)" if b.get("significant") else "")
                    if b.get("change") is not None
                    else "not covered",
                ]
            )
    text = (
        f"{len(turbines)} turbines, {len(refused)} baselines refused; {len(healthy)} later healthy records and "
        f"{len(loose)} later loose ones. Without the baseline the loose ones were called not normal in "
        f"{_pct(single_seen, len(loose))}; the change's MAE against the true degree "
        f"{np.mean(errs):.1f} points (n = {len(errs)}).\n\n"
        if later
        else "no later records\n\n"
    )
    text += _table(
        [
            "turbine",
            "K_γ",
            "later record",
            "state: single record → against the baseline",
            "change since the baseline [%]",
        ],
        rows,
    )
    return text, goals


_PLANETS = {"1": "one planet", "2": "two planets", "all": "every planet"}


def shortfall_report(rows: list[dict[str, Any]], turbines: list[dict[str, Any]]) -> str:
    """Why the goals that are not met are not, from the cases themselves (power given unless said)."""
    out = []
    equal = [r for r in rows if r["faults"] and r["kind"] != "two unequal"]
    # the groups one record leaves without a degree (docs/severity-notes.md § How the verdicts hold outside)
    saturated = [r for r in equal if r["kind"] == "one" and r["degree_true"] >= 50.0 and r["power_kw"] < 0.6 * RATED_KW]
    every_high = [r for r in equal if r["kind"] == "all" and r["degree_true"] >= 50.0]
    rest = [r for r in equal if r not in saturated and r not in every_high]

    def mae(cell: list[dict[str, Any]]) -> str:
        errs = [abs(r["given"]["degree"] - r["degree_true"]) for r in cell]
        return f"{np.mean(errs):.1f} (n = {len(cell)})" if cell else "–"

    overall = float(np.mean([abs(r["given"]["degree"] - r["degree_true"]) for r in equal])) if equal else 0.0
    if overall > 8.0:
        rest_errs = [abs(r["given"]["degree"] - r["degree_true"]) for r in rest]
        rest_text = (
            "over the goal too: under the perturbed contact constants the degree's own scale is known to ×0.6–1.6 "
            "only, and where a competing cause keeps part of the probability the median moves towards 0"
            if rest_errs and np.mean(rest_errs) > 8.0
            else "within the goal"
        )
        out.append(
            f"- **MAE.** Two groups the physics leaves without a degree: one planet 50–70 % loose at half power, "
            f"MAE {mae(saturated)} (at 1000 kW its lines stop growing from about 40 %, so every degree above reads "
            f"alike), and every planet 50–70 % loose, MAE {mae(every_high)} (every-planet looseness changes the "
            "features by the same at any degree from 10 %: the interval spans the family's range and its median sits "
            f"near the middle); one record cannot do better there. The other records: MAE {mae(rest)}, {rest_text}."
        )
    for mode, label in (("given", "with the power given"), ("unknown", "without the power")):
        known = [r for r in equal if r[mode].get("degree_known", True)]
        if not known:
            continue
        c = sum(covers(r[mode], r["degree_true"]) for r in known) / len(known)
        if c > 0.95:
            out.append(
                f"- **Intervals {label}** cover {100 * c:.1f} %, more than 95 %: they carry the power's "
                "uncertainty and the degree scale's together and are wider than they need be (conservative, "
                f"within ±{100 * binomial_band(len(known), c):.1f} of the goal's edge)."
            )
        elif c < 0.85:
            out.append(f"- **Intervals {label}** cover {100 * c:.1f} %, under 85 %: too narrow.")
    healthy = [r for r in rows if r["kind"] == "healthy"]
    watched = [r for r in healthy if r["given"]["state"] != "normal"]
    if len(watched) > 0.05 * len(healthy):
        cases = ", ".join(
            f"K_γ {r['k_gamma']:.2f} read as {_PLANETS.get(r['given']['planets'], 'some planets')} loose "
            f"(P {r['given']['p_loose']:.2f})"
            for r in watched
        )
        out.append(
            f"- **Healthy called watch** {len(watched)} of {len(healthy)}: {cases}. A light planet's k f_c lines "
            'have a loose planet\'s shape (docs/causes-exploration.md, "A light planet or a loose one"): one '
            "record cannot tell them apart beyond the priors; every planet loose is read from the bands, which a path "
            "resonance inside one can move."
        )
    later = [
        v
        for t in turbines
        for v in t.get("later", [])
        if v["degree_true"] >= 20.0 and (v.get("baseline") or {}).get("covered")
    ]
    missed = [v for v in later if v["state"] == "normal"]
    if missed and len(missed) > 0.05 * len(later):
        parts = []
        for v in missed:
            b = v["baseline"]
            planets = "every planet" if len(v["faults"]) == N else ("one planet", "two planets")[len(v["faults"]) - 1]
            why = (
                "its change within the baseline's scatter"
                if not b["significant"]
                else f"a significant change read as {b['change']:.0f} % (its shape unlike the nominal templates')"
            )
            parts.append(f"{planets} {v['degree_true']:.0f} % loose: {why}")
        out.append(
            f"- **With a baseline**, {len(missed)} of {len(later)} loose records stay normal: "
            + "; ".join(parts)
            + ". The change is weighed with the nominal templates' shapes; a loose planet's change on a turbine "
            "whose own constants differ can look like a ripple change or a small one."
        )
    return "\n".join(out) + "\n" if out else "Every goal is met.\n"


def _git() -> str:
    """The commit, and whether the model or this script differed from it (a run of uncommitted code says so)."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        changed = subprocess.run(
            ["git", "status", "--porcelain", "--", "model", "benchmarks"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{head} with uncommitted changes" if changed else head


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a fifth of the cases")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", default=DEFAULT_CACHE, help="template cache directory (banks are kept)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "validation-field.md"))
    ap.add_argument("--json", help="write every case to this file")
    ap.add_argument(
        "--seed",
        type=int,
        default=SEED,
        help="another draw of the world (the estimator's constants are measured on "
        "one seed and validated on the default)",
    )
    ap.add_argument(
        "--records",
        help="keep the simulated records in this directory and reuse them (for changes to the estimator only)",
    )
    ap.add_argument("--only", choices=("single", "baselines"), help="run one study (the report is partial)")
    ap.add_argument(
        "--from-json",
        help="write the report from the cases a run saved with --json (no simulation; the report "
        "then states the run's own wall time and commit)",
    )
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        rows, done = saved["single"], saved["turbines"]
        wall, built, git, now = saved["wall_s"], saved["built"], saved["git"], saved["generated"]
        reused = saved.get("records_reused", False)
    else:
        started = time.perf_counter()
        cache = TemplateCache(args.cache)
        built = ensure_banks(cache, args.workers)
        singles = single_jobs(args.quick, args.seed) if args.only != "baselines" else []
        turbines = turbine_jobs(args.quick, args.seed) if args.only != "single" else []
        rows, done = [], []
        # records kept by an earlier run (--records) are read back, not simulated: say so beside the wall time
        reused = bool(args.records) and any(Path(args.records).glob("*.npz"))
        with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(args.cache, args.records)) as pool:
            futures = [pool.submit(run_turbine, j) for j in turbines] + [pool.submit(run_single, j) for j in singles]
            for f in tqdm(as_completed(futures), total=len(futures), desc="records", file=sys.stderr):
                r = f.result()
                (done if "later" in r else rows).append(r)
        rows.sort(key=lambda r: r["index"])
        done.sort(key=lambda r: r["index"])
        wall, git = time.perf_counter() - started, _git()
        now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
        if args.json:
            saved = {
                "single": rows,
                "turbines": done,
                "wall_s": wall,
                "built": built,
                "git": git,
                "generated": now,
                "records_reused": reused,
            }
            Path(args.json).write_text(json.dumps(saved, indent=1))
    single_text, single_goals = single_report(rows)
    base_text, base_goals = baseline_report(done)
    ranges = _table(["quantity", "drawn", "range"], [[k, kind, str(v)] for k, (kind, v) in PERTURBED.items()])
    n_records = len(rows) + sum(bl.MIN_RECORDS + len(t.get("later", [])) for t in done)
    built_text = ", ".join(f"{k} {v:.0f} s" for k, v in built.items()) or "none, all found in the cache"
    reused_text = (
        "; the records were read back from an earlier run's `--records` directory, so the time is the diagnoses'"
        if reused
        else ""
    )
    doc = f"""# Validation on records from a perturbed world

Generated by `python -m benchmarks.validate_field{" --quick" if args.quick else ""}` on {now}; {cpu_model()},
{os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, git {git}; wall time
**{wall / 60:.1f} min** for {n_records} simulated records (banks built this run: {built_text}){reused_text}.

The templates are the nominal gearbox's (ideal: docs/model.md §12 with every error zero). Every
record here comes from a gearbox perturbed as below, heard through a path of its own, and the
estimator is told only the nominal gearbox, the speed (12 rpm) and — or not — the power. Records
last {DURATION_S:g} s at {FS_HZ:g} Hz ({DURATION_S * SPEED_RPM / 60:g} carrier turns, not a whole number). K_γ is
reached by scaling a random pattern of tangential pin errors and tooth-thickness offsets
(docs/model.md Eqs. 100, 102) until the static load-sharing factor (Eq. 106) is the drawn target;
the table's K_γ is the one reached. 90 % intervals; thresholds watch 20 %, alarm 50 %.

## The perturbed world

{ranges}

## Goals

{_table(["goal", "measured", ""], single_goals + base_goals)}

### What is not met, and why

{shortfall_report(rows, done)}
"Distinguishable" counts healthy records and equal-degree looseness from 20 %: below 20 % a single
record's fault lines are no larger than those a K_γ 1.3 gearbox makes, and the table below shows
how those records are called. Records with two planets at unequal degrees are scored against the
loosest planet in the tables and left out of the MAE and coverage goals (the families model equal
degrees).

## Single records

{single_text}

### How far the path features of a healthy perturbed gearbox sit from the templates

Observed minus the healthy template at the record's own path tightness η (the nearest of the
bank's), in log units, over the healthy records (power given):

{feature_spread(rows)}

## Against each turbine's own baseline

Each turbine is one perturbed world (its constants, its errors, its path); its baseline is built
from {bl.MIN_RECORDS} healthy records at {BASELINE_POWER[0]:g}–{BASELINE_POWER[1]:g} kW with their own
noise and ripple, and later records in the same operating class are judged against it.

{base_text}
"""
    Path(args.out).write_text(doc)
    print(doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
