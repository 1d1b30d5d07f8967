"""Validation of the verdicts on records from a world the templates did not come from.

    python -m benchmarks.validate_field [--split tuning|held-out|both] [--world perturbed|literature|both]
                                        [--quick] [--workers 2] [--cache DIR] [--out docs/validation-field.md]
                                        [--json rows.json] [--from-json rows.json] [--records DIR] [--seed N]

The templates are simulated for the nominal gearbox, an ideal one: pins where they belong, every
planet carrying its share, no torque ripple, the nominal contact and damping constants, the
nominal path. Every record here comes from a *perturbed* gearbox instead (``PERTURBED``): its
contact, fit, damping and support constants drawn over documented ranges, manufacturing errors
giving a load-sharing factor K_γ up to 1.3 at the record's torque, a carrier run-out, 1P and 3P torque
ripple up to 5 %, a transmission path of its own (tightness η, gain, spectral tilt, one broad resonance)
and white noise at 10–30 dB SNR. The estimator is given only what an operator knows: the nominal
gearbox, and the speed and power as SCADA tells them (10-minute means, off the record's own by up to
±1 % and ±3 % of rated) — or not the power. The record's own speed varies within it (``speed_warp``).

Seeds are split (``benchmarks/seeds.py``): ``--split tuning`` (the default) draws the seeds the
constants were tuned on, ``--split held-out`` the ones no constant was set on, for the report;
``both`` reports both. A world is pluggable (``--world``): the perturbed one here (``PerturbedWorld``)
or the literature's (``benchmarks/worlds/literature.py``, imported only when asked for), with one
interface, ``draw_turbine`` and ``draw_record``.

Two studies:

* **single records**: healthy (≥ 300 per world and split in the full run), one, two and all three
  planets loose at 10–70 % (two planets also at unequal degrees), and healthy records through a faulty
  sensor; each diagnosed with its power given and without. Their operating points scatter about four
  anchors on the power curve (``ANCHOR_POWERS``; the carrier at 0.6 of rated speed up to 10 % of rated
  power, rated from 70 %), told within the anchor's bank cell, so that three speeds' four banks each
  (kept in ``--cache``) serve every record with or without its power;
* **baselines** (the perturbed world): turbines, each one perturbed world kept (its constants, errors,
  path), whose baseline is built from five healthy records at rated power; later records are healthy
  or loose at 20–60 % and are judged against the baseline.

Every rate is stated with its 95 % Clopper–Pearson interval (``benchmarks/stats.py``), P(looseness)
with its reliability table and Brier score. Seeds are fixed: the same command gives the same table.
Progress goes to stderr (tqdm), the report to ``--out``.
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
from model.diagnosis.templates import (
    DEFAULT_DEGREES,
    POWER_REUSE_TOLERANCE,
    SPEED_REUSE_TOLERANCE,
    BankSpec,
    TemplateCache,
    build_bank,
    normalise_operating_point,
)
from model.errors import InputError
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static

from .machine import cpu_model
from .seeds import HELD_OUT, SPLITS, HeldOutSeed, check_tuning_seed
from .stats import brier, clopper_pearson, reliability_table

ROOT = Path(__file__).resolve().parents[1]
SEED = 20261216
FS_HZ = 5120.0
SPEED_RPM = 12.0
RATED_KW = 2000.0
N = 3
#: Record length [s]: 6.4 carrier turns at 12 rpm, not a whole number of them (as in the field).
DURATION_S = 32.0
#: A record at a lower speed is longer: at least this many carrier turns [-] (the analysis asks for 5,
#: MIN_CARRIER_REVOLUTIONS; 39 s at 8.4 rpm).
MIN_TURNS = 5.5
#: Record length asked of the literature world [s]: MIN_TURNS at 0.6 of rated speed (7.2 rpm), 46 s.
LITERATURE_DURATION_S = MIN_TURNS * 60.0 / (0.6 * SPEED_RPM)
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
RIPPLE_3P = (0.0, 0.05)
RIPPLE_SPREAD = (0.7, 1.3)  # record-to-record factor on a turbine's ripple amplitudes
RUNOUT_M = (0.0, 20e-6)  # carrier run-out [m]
DEGREES = (10.0, 70.0)  # looseness degree, uniform [%]
BASELINE_POWER = (1960.0, 2000.0)  # the baseline study's records [kW] (one operating class, one bank)

# the operating points of the single-record study: a variable-speed turbine's power curve, and SCADA's errors
#: Carrier speed over the power curve, as a fraction of rated: 0.6 up to 10 % of rated power (cut-in region), then
#: linear up to rated speed at 70 % of rated power, rated above (the constant-speed, pitch-regulated region).
CURVE_SPEED = (0.6, 1.0)  # of rated speed
CURVE_POWER = (0.1, 0.7)  # of rated power, where the speed leaves its floor and where it reaches rated
#: The few points of the curve the records are scattered about, as fractions of rated power: those at which a
#: record without its power is matched too (UNKNOWN_POWER_FRACTIONS), so that three carrier speeds' banks (4 each)
#: serve every record, with or without its power.
ANCHOR_POWERS = UNKNOWN_POWER_FRACTIONS
#: The told (10-minute mean) power is drawn within the anchor's bank cell, ± this fraction of the 5 % power grid
#: step, and the told speed within ± this fraction of the 1 % speed step: records scatter about the anchor and
#: every one of them is matched against the anchor's banks.
TOLD_IN_CELL = 0.45
SCADA_SPEED_ERROR = 0.01  # the record's mean speed is the told one × (1 + ε), ε uniform within ± this [-]
SCADA_POWER_ERROR = 0.03  # the record's mean power is the told one + δ, δ uniform within ± this × rated [-]
#: The record's own speed varies about its mean: ω(t) = ω̄ (1 + a sin(2π t / T + φ)) (gusts through the rotor's
#: inertia and the speed controller), a and T uniform within these bounds.
WOBBLE_AMPLITUDE = (0.0, 0.005)  # a [-]
WOBBLE_PERIOD_S = (8.0, 30.0)  # T [s]
#: Sensor faults of the single-record study's "sensor fault" records (a healthy turbine), in the literature
#: world's terms (its SENSOR_FAULT_KEYS): a clipped channel (the amplifier saturating at this fraction of the
#: record's peak) and a drop-out (the cable lost for this share of the record, zeros). The answer's quality grade
#: is what the goal reads; these are records it should grade bad.
SENSOR_FAULTS = ({"clip": 0.15}, {"dropout": 0.3})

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
    "operating point (single records)": (
        "anchors on the power curve, fractions of rated power",
        f"{ANCHOR_POWERS}; speed {CURVE_SPEED[0]:g} of rated to {CURVE_POWER[0]:g} of rated power, rated from "
        f"{CURVE_POWER[1]:g}",
    ),
    "told power, about the anchor [kW] (single records)": (
        "uniform",
        f"± {TOLD_IN_CELL * 100:g} % of the 5 % grid step",
    ),
    "told speed, about the anchor (single records)": ("uniform", f"± {TOLD_IN_CELL * 100:g} % of the 1 % grid step"),
    "SCADA speed error ε: mean speed = told × (1 + ε)": ("uniform", (-SCADA_SPEED_ERROR, SCADA_SPEED_ERROR)),
    "SCADA power error δ: mean power = told + δ × rated": ("uniform", (-SCADA_POWER_ERROR, SCADA_POWER_ERROR)),
    "speed variation in the record, amplitude a": ("uniform", WOBBLE_AMPLITUDE),
    "speed variation in the record, period T [s]": ("uniform", WOBBLE_PERIOD_S),
    "sensor faults (their own records)": ("one of, in turn", SENSOR_FAULTS),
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


def static_k_gamma(box: Gearbox, power_kw: float, speed_rpm: float = SPEED_RPM) -> float:
    """K_γ = max/mean of the static ring-mesh forces (Eq. 106) at the torque of ``power_kw`` and ``speed_rpm``."""
    ring = solve_static(assemble(box, OperatingPoint(speed_rpm, power_kw * 1e3), {})).mesh_forces[N:]
    return float(ring.max() / ring.mean())


def with_errors(
    box: Gearbox, w: dict[str, Any], power_kw: float, scale: float | None = None, speed_rpm: float = SPEED_RPM
) -> tuple[Gearbox, float, float]:
    """The gearbox with the error pattern scaled so that its static K_γ at ``power_kw`` is the target,
    the K_γ it has and the scale [m]; with ``scale`` given, those errors (a turbine keeps its errors).

    Secant steps on K_γ − 1 ∝ scale (linear within a few %), capped at 1 mm with the run-out; the K_γ
    of the errors returned is computed for them (a pattern at low power reaches a target with
    smaller errors). K_γ is the torque's: a pattern of fixed errors [m] shares the load worse at low torque
    (K_γ 1.22 at rated power is 1.45 at half of it and 1.70 at a quarter), so the target is met at the record's
    own torque and the turbine's K_γ elsewhere on its curve follows from its errors.
    """

    if scale is not None:
        fixed = dataclasses.replace(box, errors=_errors(w, scale))
        return fixed, static_k_gamma(fixed, power_kw, speed_rpm), scale
    # the pin displacement the gearbox allows (1 mm) holds the pin error and the carrier run-out together
    top = (1e-3 - w["runout_m"]) / max(abs(p) for p in w["pattern"])
    target = w["k_gamma_target"]
    scale, k = 0.3e-3, 1.0
    for _ in range(8):
        k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw, speed_rpm)
        if abs(k - target) < 2e-3 or (scale >= top and k < target):
            break
        if target <= 1.0 + 1e-3:  # no pin errors at all: only the run-out's own asymmetry
            scale = 0.0
            k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw, speed_rpm)
            break
        scale = min(top, scale * (target - 1.0) / max(k - 1.0, 1e-6))
    else:  # eight steps without convergence: the K_γ of the scale the loop ended on
        k = static_k_gamma(dataclasses.replace(box, errors=_errors(w, scale)), power_kw, speed_rpm)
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
    identity = json.dumps(
        [MODEL_VERSION, w, r, sorted(faults.items()), scale, r.get("duration_s", DURATION_S), FS_HZ], sort_keys=True
    )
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
    speed = r.get("speed_rpm", SPEED_RPM)
    duration = r.get("duration_s", DURATION_S)
    box, k_gamma, _ = with_errors(perturbed_gearbox(w), w, r["power_kw"], scale, speed_rpm=speed)
    ripple = {k: r[k] for k in ("p1", "p1_phase_rad", "p3", "p3_phase_rad")}
    wobble = r.get("wobble")
    result = simulate(
        box,
        speed_rpm=speed,
        power_kw=r["power_kw"],
        faults=faults,
        fs_hz=FS_HZ,
        # a record whose speed varies reads the constant-speed one at warped times, up to aT/π either side
        duration_s=duration + (2 * WARP_MARGIN_S if wobble else 0.0),
        torque_ripple=ripple,
        keep=("sensor",),
    )
    x = result.sensor_acceleration
    if wobble:
        x = speed_warp(x, FS_HZ, round(duration * FS_HZ), **wobble)
    freqs = np.fft.rfftfreq(x.size, 1.0 / FS_HZ)
    x = np.fft.irfft(np.fft.rfft(x) * path_response(freqs, w["path"]), n=x.size) * math.exp(w["path"]["ln_gain"])
    noise = np.random.default_rng(r["noise_seed"]).standard_normal(x.size)
    x = x + noise * x.std() / 10.0 ** (r["snr_db"] / 20.0)
    return sensor_fault(x, r.get("sensor_fault")), k_gamma


#: Time simulated beyond the record on either side for the speed variation's warp [s]: aT/π at most is
#: 0.005 × 30 / π = 48 ms.
WARP_MARGIN_S = 0.1


def speed_warp(
    x: np.ndarray, fs_hz: float, n_out: int, amplitude: float, period_s: float, phase_rad: float
) -> np.ndarray:
    """A record at constant speed ω̄ [m/s²], read as if the speed were ω̄ (1 + a sin(2π t / T + φ)) [m/s²].

    The carrier angle then runs ahead of the constant-speed one by ω̄ ∫ a sin(...) dt, so the record at time t is
    the constant-speed record at τ(t) = t + aT/2π (cos φ − cos(2π t / T + φ)): every order (mesh, k f_c, the
    planet pass) follows the speed, as it does on a turbine. So do the gearbox's own resonances, which on a
    turbine stay put; at a ≤ 0.5 % they move by less than a resonance's half-power width (Q ≤ 50). τ is read
    by linear interpolation of the record upsampled eight times by zero-padding its spectrum: linear
    interpolation's error at 2 kHz is then (π f / 8 fs)² / 2 ≈ 1 % of the amplitude, at the mesh bands' few
    hundred Hz below 0.03 %.
    """
    up = 8
    spectrum = np.fft.rfft(x)
    fine = np.fft.irfft(spectrum, n=up * x.size) * up
    t = np.arange(n_out) / fs_hz
    tau = (
        WARP_MARGIN_S
        + t
        + amplitude * period_s / (2 * math.pi) * (math.cos(phase_rad) - np.cos(2 * math.pi * t / period_s + phase_rad))
    )
    return np.interp(tau * fs_hz * up, np.arange(fine.size), fine)


def sensor_fault(x: np.ndarray, fault: dict[str, float] | None) -> np.ndarray:
    """The record as a faulty channel gives it [m/s²]: ``{"clip": c}`` saturated at c × its peak, ``{"dropout": d}``
    with a share d of it lost (zeros, from a third of the way in)."""
    if not fault:
        return x
    unknown = set(fault) - {"clip", "dropout"}
    if unknown:
        raise ValueError(f"unknown sensor fault {sorted(unknown)}: this world knows clip and dropout")
    out = x
    if "clip" in fault:
        top = float(fault["clip"]) * float(np.max(np.abs(x)))
        out = np.clip(out, -top, top)
    if "dropout" in fault:
        out = out.copy()
        start = x.size // 3
        out[start : start + round(float(fault["dropout"]) * x.size)] = 0.0
    return out


def curve_speed_rpm(power_kw: float) -> float:
    """The carrier speed of the power curve at ``power_kw`` [rpm] (CURVE_SPEED, CURVE_POWER)."""
    f = min(max((power_kw / RATED_KW - CURVE_POWER[0]) / (CURVE_POWER[1] - CURVE_POWER[0]), 0.0), 1.0)
    return NOMINAL.rated_speed_rpm * (CURVE_SPEED[0] + f * (CURVE_SPEED[1] - CURVE_SPEED[0]))


def anchors() -> list[tuple[float, float]]:
    """The operating points the single records scatter about: (speed [rpm], power [kW]) on the bank grid."""
    return [normalise_operating_point(NOMINAL, curve_speed_rpm(f * RATED_KW), f * RATED_KW) for f in ANCHOR_POWERS]


def draw_operating_point(rng: np.random.Generator) -> dict[str, Any]:
    """A record's operating point: its anchor, what SCADA tells (10-minute means, within the anchor's bank cell)
    and what the record truly had (its mean speed and power, and its speed's variation within it)."""
    speed_anchor, power_anchor = anchors()[int(rng.integers(len(ANCHOR_POWERS)))]
    told_speed = speed_anchor * (1 + SPEED_REUSE_TOLERANCE) ** float(rng.uniform(-TOLD_IN_CELL, TOLD_IN_CELL))
    step_kw = POWER_REUSE_TOLERANCE * RATED_KW
    told_power = min(RATED_KW, power_anchor + step_kw * float(rng.uniform(-TOLD_IN_CELL, TOLD_IN_CELL)))
    epsilon = float(rng.uniform(-SCADA_SPEED_ERROR, SCADA_SPEED_ERROR))
    delta = float(rng.uniform(-SCADA_POWER_ERROR, SCADA_POWER_ERROR))
    return {
        "told_speed_rpm": told_speed,
        "told_power_kw": told_power,
        "speed_rpm": told_speed * (1 + epsilon),
        "power_kw": min(RATED_KW, max(0.05 * RATED_KW, told_power + delta * RATED_KW)),
        "speed_error": epsilon,
        "wobble": {
            "amplitude": float(rng.uniform(*WOBBLE_AMPLITUDE)),
            "period_s": float(rng.uniform(*WOBBLE_PERIOD_S)),
            "phase_rad": float(rng.uniform(0, 2 * math.pi)),
        },
    }


# ------------------------------------------------------------------ worlds: one interface, several of them


@dataclasses.dataclass
class Record:
    """One record as a world gives it: the samples [m/s²] at the told sampling rate [Hz], what SCADA tells of the
    operating point (speed [rpm], power [kW]) and the truth (true speed, power, K_γ, degrees, SNR, faults)."""

    samples: np.ndarray
    fs_hz: float
    told_speed_rpm: float
    told_power_kw: float | None
    truth: dict[str, Any]


@dataclasses.dataclass
class PerturbedTurbine:
    """A turbine of the perturbed world: its drawn constants, errors and path (``draw_world``) and its limits."""

    world: dict[str, Any]
    ripple_1p_max: float
    ripple_3p_max: float


class PerturbedWorld:
    """The perturbed world behind the interface the literature world has (``benchmarks/worlds/literature.py``):
    ``draw_turbine(rng, gearbox=None, *, k_gamma_max, ripple_1p_max, ripple_3p_max)`` and
    ``draw_record(turbine, rng, *, power_kw, looseness, duration_s, fs_hz, snr_db, sensor_fault)``."""

    name = "perturbed"

    @staticmethod
    def draw_turbine(
        rng: np.random.Generator,
        gearbox: Gearbox | None = None,
        *,
        k_gamma_max: float = 1.3,
        ripple_1p_max: float = RIPPLE_1P[1],
        ripple_3p_max: float = RIPPLE_3P[1],
    ) -> PerturbedTurbine:
        if gearbox is not None and gearbox != NOMINAL:
            raise ValueError("the perturbed world perturbs the nominal gearbox only")
        w = draw_world(rng, (K_GAMMA_HEALTHY[0], k_gamma_max))
        return PerturbedTurbine(w, ripple_1p_max, ripple_3p_max)

    @staticmethod
    def draw_record(
        turbine: PerturbedTurbine,
        rng: np.random.Generator,
        *,
        power_kw: float | None = None,
        looseness: dict[int, float] | None = None,
        duration_s: float = DURATION_S,
        fs_hz: float = FS_HZ,
        snr_db: float | None = None,
        sensor_fault: dict[str, float] | None = None,
    ) -> Record:
        """A record at a drawn operating point of the power curve (``power_kw``: at that true power, on the curve,
        told with SCADA's errors), K_γ tuned to the turbine's target at the record's torque."""
        if fs_hz != FS_HZ:
            raise ValueError(f"the perturbed world records at {FS_HZ:g} Hz")
        w = turbine.world
        r = draw_record(rng, w)
        op = draw_operating_point(rng)
        if power_kw is not None:
            speed = curve_speed_rpm(power_kw)
            op.update(
                speed_rpm=speed,
                power_kw=float(power_kw),
                told_speed_rpm=speed / (1 + op["speed_error"]),
                told_power_kw=min(RATED_KW, float(power_kw) + RATED_KW * float(rng.uniform(-1, 1)) * SCADA_POWER_ERROR),
            )
        r.update(
            power_kw=op["power_kw"],
            speed_rpm=op["speed_rpm"],
            wobble=op["wobble"],
            # at low speed a record is stretched to MIN_TURNS carrier turns (the analysis asks for 5)
            duration_s=max(float(duration_s), MIN_TURNS * 60.0 / op["told_speed_rpm"]),
            # a turbine's ripple stays within its limits record to record (the goal's healthy records: ≤ 5 %)
            p1=min(r["p1"], turbine.ripple_1p_max),
            p3=min(r["p3"], turbine.ripple_3p_max),
        )
        if snr_db is not None:
            r["snr_db"] = float(snr_db)
        if sensor_fault is not None:
            r["sensor_fault"] = sensor_fault
        faults = {int(k): float(v) for k, v in (looseness or {}).items()}
        x, k_gamma = record(w, r, faults)
        truth = {
            "speed_rpm": op["speed_rpm"],
            "power_kw": op["power_kw"],
            "speed_error": op["speed_error"],
            "k_gamma": k_gamma,
            "degrees": faults,
            "snr_db": r["snr_db"],
            "p1": r["p1"],
            "p3": r["p3"],
            "eta": w["path"]["eta"],
            "wobble": op["wobble"]["amplitude"],
            "sensor_fault": sensor_fault,
        }
        return Record(x, FS_HZ, op["told_speed_rpm"], op["told_power_kw"], truth)


WORLDS = ("perturbed", "literature")


def load_world(name: str) -> Any:
    """The world ``name``: the perturbed one here, the literature one imported only when asked for."""
    if name == "perturbed":
        return PerturbedWorld
    if name == "literature":
        import importlib

        try:
            return importlib.import_module("benchmarks.worlds.literature")
        except ModuleNotFoundError as missing:
            raise SystemExit(
                f"--world literature needs benchmarks/worlds/literature.py, which is not in this tree ({missing})"
            ) from missing
    raise ValueError(f"unknown world {name!r}: one of {WORLDS}")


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
        if bank is None:  # an operating point ensure_banks did not foresee (another world's): built here, kept
            bank = build_bank(
                NOMINAL,
                spec.speed_rpm,
                spec.power_kw,
                fs_hz=spec.fs_hz,
                duration_s=spec.duration_s,
                degrees=spec.degrees,
                cache=_CACHE["cache"],
                workers=1,
            )
        power = prepared.bank.record_power_kw if prepared.bank.power_given else spec.power_kw
        out.append((power, [(bank, 1.0)]))
    return out


def _exceedance(s: Any, degree: float) -> float:
    post = s.posterior
    if post is None:
        return float("nan")
    mix = post.modelled_degree_posterior if post.modelled_degree_posterior is not None else post.degree_posterior
    return float(mix[post.degree_grid >= degree].sum())


def quality_of(d: Any) -> str | None:
    """The answer's quality grade (``good`` … ``bad``) if the estimator gives one: ``severity.quality`` or the
    diagnosis's ``quality``, a grade or a mapping holding it; None before the estimator grades records."""
    for holder in (d.severity, d):
        q = getattr(holder, "quality", None)
        if isinstance(q, dict):
            q = q.get("grade", q.get("level", q.get("quality")))
        if q is not None:
            return str(q)
    return None


def verdict(
    x: np.ndarray,
    power_kw: float | None,
    baseline: dict[str, Any] | None = None,
    *,
    fs_hz: float = FS_HZ,
    speed_rpm: float = SPEED_RPM,
) -> dict[str, Any]:
    """The estimator's answer for one record, as the service gives it, with the nominal gearbox, told the speed
    [rpm] and the power [kW] (or not)."""
    prepared = prepare(x, fs_hz, NOMINAL, speed_rpm=speed_rpm, power_kw=power_kw)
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
        # no modelled cause explains the record (poor_fit): its degree is the nearest template's reading, scored
        # beside the others
        "degree_known": s.posterior is None or s.posterior.probability("unexplained") < 0.5,
        "power_estimate_kw": s.power.get("estimate_kw"),
        "quality": quality_of(d),
        # the looseness cause's own probability beside its degree (the headline, severity.looseness)
        "headline": dict(s.looseness),
        # the posterior mass at or above each state boundary (the degree mixture, modelled causes)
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


def answer(x: np.ndarray, power_kw: float | None, **told: float) -> dict[str, Any]:
    """The verdict of one record, or ``state: refused`` with the estimator's reason when it refuses the record
    (the service's 4xx: no planetary signature, too short, …), which is never a watch or an alarm."""
    try:
        return verdict(x, power_kw, **told)[0]
    except InputError as refused:
        return {"state": "refused", "refused": str(refused), "top": "refused", "quality": None}


def answered(rows: list[dict[str, Any]], mode: str) -> list[dict[str, Any]]:
    """The records the estimator gave a verdict for (not refused), power given or not (``mode``)."""
    return [r for r in rows if r[mode]["state"] != "refused"]


def _states(states: Counter) -> str:
    refused = states.get("refused", 0)
    text = f"{states.get('normal', 0)} / {states.get('watch', 0)} / {states.get('alarm', 0)}"
    return text + (f" (+{refused} refused)" if refused else "")


def _truth(truth: dict[str, Any], *names: str) -> Any:
    """The first of ``names`` a world's truth holds (the worlds name a quantity alike or nearly)."""
    return next((truth[n] for n in names if n in truth), None)


def anchored_power_kw(turbine: Any, job: dict[str, Any]) -> float:
    """The literature world's true (10-minute mean) power for a record of ``job`` [kW]: one that puts the
    turbine on an anchor's speed (``anchors``), so that its records meet the banks the perturbed world's meet.

    A literature turbine has a power curve of its own (``Turbine.carrier_speed_rpm``: P ∝ ω³ below its knee,
    rated speed above it), which puts the anchors' powers at other speeds from turbine to turbine; drawn at the
    anchors' powers, its records would each want banks of their own speed (57 s CPU each). Drawn on the curve
    at the anchor's speed instead, the turbine's speed is the anchor's and its power is the one its curve gives
    there (at rated speed: the anchor's, or the knee's if that is higher). The world then tells both with its
    own SCADA errors. The anchor is drawn from a stream of the job's own, so no draw of the world moves."""
    pick = np.random.default_rng([job.get("seed", SEED), 4, job["index"]])
    speed, power = anchors()[int(pick.integers(len(ANCHOR_POWERS)))]
    rated_speed, rated_kw = turbine.gearbox.rated_speed_rpm, turbine.gearbox.rated_power_w / 1e3
    knee_kw = turbine.knee_power_fraction * rated_kw
    if speed >= rated_speed * (1.0 - 1e-9):
        return max(power, knee_kw)
    return knee_kw * (speed / rated_speed) ** 3


def run_single(job: dict[str, Any]) -> dict[str, Any]:
    """One single-record case: a turbine of the job's world, a record, diagnosed with and without its power."""
    world = load_world(job.get("world", "perturbed"))
    rng = np.random.default_rng([job.get("seed", SEED), 1, job["index"]])
    turbine = world.draw_turbine(rng, k_gamma_max=(K_GAMMA_HEALTHY if not job["faults"] else K_GAMMA_LOOSE)[1])
    faults = {int(k): float(v) for k, v in job["faults"].items()}
    started = time.process_time()
    rec = world.draw_record(
        turbine,
        rng,
        power_kw=None if world is PerturbedWorld else anchored_power_kw(turbine, job),
        looseness=faults,
        # long enough for the analysis's five carrier turns at the slowest speed a world's power curve may give
        # (0.6 of rated); the perturbed world stretches its low-speed records itself
        duration_s=DURATION_S if world is PerturbedWorld else LITERATURE_DURATION_S,
        fs_hz=FS_HZ,
        sensor_fault=job.get("sensor_fault"),
    )
    simulated = time.process_time()
    given = answer(rec.samples, rec.told_power_kw, fs_hz=rec.fs_hz, speed_rpm=rec.told_speed_rpm)
    unknown = answer(rec.samples, None, fs_hz=rec.fs_hz, speed_rpm=rec.told_speed_rpm)
    t = rec.truth
    speed = _truth(t, "speed_rpm", "true_speed_rpm", "speed")
    return {
        **job,
        "k_gamma": _truth(t, "k_gamma", "K_gamma", "k_γ"),
        "p1": _truth(t, "p1", "ripple_1p"),
        "p3": _truth(t, "p3", "ripple_3p"),
        "snr_db": _truth(t, "snr_db", "snr"),
        "eta": _truth(t, "eta", "path_tightness"),
        "power_kw": _truth(t, "power_kw", "true_power_kw", "power"),
        "speed_rpm": speed,
        "told_speed_rpm": rec.told_speed_rpm,
        "told_power_kw": rec.told_power_kw,
        # the told speed's error: the mean speed is the told one × (1 + speed_error)
        "speed_error": speed / rec.told_speed_rpm - 1.0 if speed else None,
        "wobble": t.get("wobble"),
        "given": given,
        "unknown": unknown,
        "simulate_cpu_s": simulated - started,
        "diagnose_cpu_s": time.process_time() - simulated,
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
    out: dict[str, Any] = {
        "index": job["index"],
        "seed": job.get("seed", SEED),
        "split": job.get("split", "tuning"),
        "world": "perturbed",
        "k_gamma": k_gamma,
        "eta": w["path"]["eta"],
        "later": [],
    }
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


#: Records per kind in one world and split: ≥ 300 healthy ones, so that a watch rate near 2 % shows the ≤ 5 %
#: goal by its interval's upper end (benchmarks.stats.smallest_n: 7 events in 300 reach 4.7 %), and ≥ 30 % loose
#: ones (≈ 2/3 of the 155 loose, ≈ 100) for the ≥ 95 % goal (no miss in 100 puts the lower end at 96.4 %; a
#: single record costs ≈ 3.8 s CPU, so these 470 and the baseline study's 132 fill ≈ 19 min on 2 cores).
SINGLE_COUNTS = {"healthy": 300, "one": 80, "two": 30, "all": 30, "two unequal": 15, "sensor fault": 15}
SINGLE_COUNTS_QUICK = {"healthy": 6, "one": 4, "two": 2, "all": 2, "two unequal": 1, "sensor fault": 2}
#: With ``--split both`` the tuning split is drawn at this share of the counts (it is a development aid beside
#: the held-out split's goals): measured, a single record costs ≈ 3–4.5 s CPU to simulate (39 s at 8.4 rpm, 32 s
#: above) and ≈ 0.5 s for its two diagnoses, a bank ≈ 55 s CPU; the held-out split's 602 records, the tuning
#: split's 116 and the 12 banks of a cold cache come to ≈ 28 min on 2 otherwise idle cores.
TUNING_SHARE_OF_BOTH = 0.2


def single_jobs(
    quick: bool,
    seed: int | tuple[int, ...] = SEED,
    world: str = "perturbed",
    split: str = "tuning",
    counts: dict[str, int] | None = None,
) -> list[dict[str, Any]]:
    """The single-record cases of one world and split: each kind's records dealt over the split's seeds in turn,
    each seed's faults drawn from its own stream."""
    seeds = (seed,) if isinstance(seed, int) else tuple(seed)
    streams = {s: np.random.default_rng([s, 0]) for s in seeds}
    counts = counts or (SINGLE_COUNTS_QUICK if quick else SINGLE_COUNTS)
    jobs = []
    for kind, count in counts.items():
        for i in range(count):
            job_seed = seeds[i % len(seeds)]
            rng = streams[job_seed]
            sensor = None
            if kind in ("healthy", "sensor fault"):
                faults: dict[int, float] = {}
                if kind == "sensor fault":
                    sensor = dict(SENSOR_FAULTS[i % len(SENSOR_FAULTS)])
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
                    "seed": job_seed,
                    "world": world,
                    "split": split,
                    "kind": kind,
                    "faults": faults,
                    "sensor_fault": sensor,
                    "degree_true": max(faults.values(), default=0.0),
                }
            )
    return jobs


def turbine_jobs(quick: bool, seed: int | tuple[int, ...] = SEED, split: str = "tuning") -> list[dict[str, Any]]:
    """The baseline study's turbines (the perturbed world at rated power), dealt over the split's seeds in turn."""
    seeds = (seed,) if isinstance(seed, int) else tuple(seed)
    streams = {s: np.random.default_rng([s, 3]) for s in seeds}
    jobs = []
    for i in range(2 if quick else 12):
        rng = streams[seeds[i % len(seeds)]]
        later: list[dict[int, float]] = [{}, {}, {}]
        for _ in range(2):
            later.append({int(rng.integers(1, N + 1)): float(rng.uniform(20.0, 60.0))})
        d = float(rng.uniform(20.0, 60.0))
        later.append({p: d for p in range(1, N + 1)})  # every planet loose: symmetric, the hardest
        jobs.append({"index": i, "seed": seeds[i % len(seeds)], "split": split, "world": "perturbed", "later": later})
    return jobs


def needed_banks(studies: set[str]) -> list[tuple[float, float]]:
    """The (speed [rpm], power [kW]) banks the perturbed world's records need: at every anchor's speed, the four
    powers a record without its power is matched at (which hold every anchor's own power); the baseline study's
    rated point."""
    speeds = sorted({speed for speed, _ in anchors()}) if "single" in studies else []
    if "baselines" in studies and SPEED_RPM not in speeds:
        speeds.append(SPEED_RPM)
    return [(speed, f * RATED_KW) for speed in speeds for f in UNKNOWN_POWER_FRACTIONS]


def ensure_banks(cache: TemplateCache, workers: int, studies: set[str] | None = None) -> dict[str, dict[str, float]]:
    """The banks every perturbed record here is matched against (built once, then found in the cache): per bank
    built, its wall and CPU time [s]."""
    built = {}
    for speed, power in needed_banks(studies or {"single", "baselines"}):
        spec = BankSpec.make(NOMINAL, speed, power, FS_HZ, template_duration(speed), DEFAULT_DEGREES)
        if cache.load(spec.key) is not None:
            continue
        started, cpu = time.perf_counter(), _cpu_with_children()
        with tqdm(total=100, desc=f"bank {speed:g} rpm {power:.0f} kW", unit="%", file=sys.stderr) as bar:

            def step(f: float, bar: Any = bar) -> None:
                bar.n = round(100 * f)
                bar.refresh()

            build_bank(
                NOMINAL,
                speed,
                power,
                fs_hz=FS_HZ,
                duration_s=spec.duration_s,
                degrees=spec.degrees,
                cache=cache,
                workers=workers,
                progress=step,
            )
        built[f"{speed:g} rpm {power:.0f} kW"] = {
            "wall_s": time.perf_counter() - started,
            "cpu_s": _cpu_with_children() - cpu,
        }
    return built


def _cpu_with_children() -> float:
    """CPU time [s] of this process and of its children that have ended (a bank's build workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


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


HEALTHY_LIMITS = {"k_gamma": 1.3, "p1": 0.05, "p3": 0.05, "speed_error": 0.01}


def in_goal_population(r: dict[str, Any]) -> bool:
    """A healthy record the healthy goals speak of: K_γ ≤ 1.3, 1P ≤ 5 %, 3P ≤ 5 %, speed told within ±1 % (a
    world's truth it does not give is not held against it)."""
    if r["kind"] != "healthy":
        return False
    # K_γ is reached by secant steps to within 2e-3 of its target (with_errors): 1.3 + 2e-3 is still 1.3
    slack = {"k_gamma": 2e-3}
    return all(r.get(k) is None or abs(r[k]) <= limit + slack.get(k, 1e-12) for k, limit in HEALTHY_LIMITS.items())


#: How a goal is judged on its 95 % interval: "shown" (the whole interval meets it), "not shown" (it straddles the
#: goal's edge), "broken" (the whole interval misses it).
CONFIDENCE = 0.95


def _judge(ok_lo: bool, ok_hi: bool) -> str:
    return "shown" if ok_lo and ok_hi else ("broken" if not (ok_lo or ok_hi) else "not shown")


def rate_goal(goal: str, k: int, n: int, *, at_most: float | None = None, at_least: float | None = None) -> list[str]:
    """A goals-table row for a rate k/n: the goal, the measured rate, its 95 % Clopper–Pearson interval, met or
    not on the point estimate, and what the interval says. ``at_most=0`` is a goal "never"."""
    if n == 0:
        return [goal, "— (no records)", "—", "not measured", "—"]
    lo, hi = clopper_pearson(k, n, CONFIDENCE)
    rate = k / n
    if at_most is not None:
        met = rate <= at_most + 1e-12
        said = (
            f"upper end {100 * hi:.1f} %: never cannot be shown by a count, only bounded"
            if at_most == 0.0 and k == 0
            else _judge(lo <= at_most + 1e-12, hi <= at_most + 1e-12)
        )
    else:
        assert at_least is not None
        met = rate >= at_least - 1e-12
        said = _judge(lo >= at_least - 1e-12, hi >= at_least - 1e-12)
    return [
        goal,
        f"{100 * rate:.1f} % ({k}/{n})",
        f"{100 * lo:.1f}–{100 * hi:.1f} %",
        "met" if met else "**not met**",
        said if said != "broken" else "**broken**",
    ]


def band_goal(goal: str, k: int, n: int, lo_goal: float, hi_goal: float) -> list[str]:
    """A goals-table row for a rate that must lie within [lo_goal, hi_goal] (an interval's coverage)."""
    if n == 0:
        return [goal, "— (no records)", "—", "not measured", "—"]
    lo, hi = clopper_pearson(k, n, CONFIDENCE)
    rate = k / n
    inside = lo >= lo_goal and hi <= hi_goal
    outside = hi < lo_goal or lo > hi_goal
    return [
        goal,
        f"{100 * rate:.1f} % ({k}/{n})",
        f"{100 * lo:.1f}–{100 * hi:.1f} %",
        "met" if lo_goal <= rate <= hi_goal else "**not met**",
        "shown" if inside else ("**broken**" if outside else "not shown"),
    ]


def calibration_rows(rows: list[dict[str, Any]], mode: str) -> tuple[list[Any], float, int]:
    """P(looseness) of the single records with a sound sensor against whether a planet is loose: the reliability
    table (deciles), the Brier score and the number of records."""
    sound = [r for r in answered(rows, mode) if r["kind"] != "sensor fault"]
    if not sound:
        return [], float("nan"), 0
    p = [min(1.0, max(0.0, float(r[mode]["p_loose"]))) for r in sound]
    y = [1 if r["faults"] else 0 for r in sound]
    return reliability_table(p, y, bins=10, confidence=CONFIDENCE), brier(p, y), len(sound)


def single_goals(rows: list[dict[str, Any]], mode: str, label: str) -> list[list[str]]:
    """The single-record study's rows of the goals table, every rate with its interval."""
    healthy = [r for r in rows if in_goal_population(r)]
    big = [r for r in rows if r["faults"] and r["degree_true"] >= 30.0]
    # the degree and cause goals over the records given a verdict (a refused one counts as a miss above)
    loose = [r for r in answered(rows, mode) if r["faults"]]
    equal = [r for r in loose if r["kind"] != "two unequal"]
    bad = [r for r in rows if r[mode].get("quality") == "bad"]
    graded = any(r[mode].get("quality") is not None for r in rows)
    out = [
        rate_goal(
            f"healthy (K_γ ≤ 1.3, 1P ≤ 5 %, 3P ≤ 5 %, speed told within ±1 %) called alarm never — {label}",
            sum(r[mode]["state"] == "alarm" for r in healthy),
            len(healthy),
            at_most=0.0,
        ),
        rate_goal(
            f"healthy called watch ≤ 5 % — {label}",
            sum(r[mode]["state"] == "watch" for r in healthy),
            len(healthy),
            at_most=0.05,
        ),
        rate_goal(
            f"a record the answer grades `bad` called watch or alarm never — {label}",
            sum(r[mode]["state"] in ("watch", "alarm") for r in bad),
            len(bad),
            at_most=0.0,
        )
        if graded
        else [
            f"a record the answer grades `bad` called watch or alarm never — {label}",
            "— (the answer carries no quality grade yet)",
            "—",
            "not measured",
            "—",
        ],
        rate_goal(
            f"≥ 30 % loose (1, 2 or 3 planets) called watch or alarm ≥ 95 % (a refused record is a miss) — {label}",
            sum(r[mode]["state"] in ("watch", "alarm") for r in big),
            len(big),
            at_least=0.95,
        ),
    ]
    table, score, n = calibration_rows(rows, mode)
    within = sum(b.within(0.1) for b in table)
    consistent = sum(b.consistent(0.1) for b in table)
    inside = sum(b.interval[0] >= b.mean_predicted - 0.1 and b.interval[1] <= b.mean_predicted + 0.1 for b in table)
    out.append(
        [
            f"P(looseness) calibrated within 0.1 in every decile — {label}",
            f"{within} of {len(table)} deciles within 0.1 (n = {n}); Brier {score:.3f}",
            f"{consistent} of {len(table)} deciles' intervals reach ±0.1",
            "met" if table and within == len(table) else "**not met**",
            "shown" if table and inside == len(table) else ("**broken**" if consistent < len(table) else "not shown"),
        ]
    )
    # a record no family explains has no degree estimate (its interval is the whole range): left out of the
    # coverage, which scores 90 % intervals, and counted beside it
    known = [r for r in equal if r[mode].get("degree_known", True)]
    out.append(
        band_goal(
            f"90 % intervals of loose records (equal degrees, degree known: {len(known)} of {len(equal)}) cover "
            f"the truth 85–95 % — {label}",
            sum(covers(r[mode], r["degree_true"]) for r in known),
            len(known),
            0.85,
            0.95,
        )
    )
    out.append(
        rate_goal(
            f"(information) loose records whose interval excludes 0 (a located degree, not [0, hi]) — {label}",
            sum(r[mode]["interval"][0] > 1e-9 for r in loose),
            len(loose),
            at_least=0.0,
        )[:3]
        + ["information", "—"]
    )
    errs = [abs(r[mode]["degree"] - r["degree_true"]) for r in equal]
    mae = float(np.mean(errs)) if errs else float("nan")
    out.append(
        [
            f"MAE ≤ 8 points, 10–70 % (equal degrees) — {label}",
            f"{mae:.1f} (n = {len(errs)})",
            "—",
            "met" if mae <= 8.0 else "**not met**",
            "—",
        ]
    )
    # the cause is distinguishable where the lines stand out of every asymmetry a healthy gearbox makes:
    # healthy records and looseness from 20 % (docs/severity-notes.md: below it, K_γ 1.3 makes as much)
    dist = answered(healthy, mode) + [r for r in equal if r["degree_true"] >= 20.0]
    not_loose = ("healthy", "load_sharing", "torque_ripple")
    right = sum(r[mode]["top"] == "looseness" if r["faults"] else r[mode]["top"] in not_loose for r in dist)
    out.append(
        rate_goal(f"most probable cause right ≥ 90 % where distinguishable — {label}", right, len(dist), at_least=0.9)
    )
    return out


def reliability_text(rows: list[dict[str, Any]]) -> str:
    """The reliability tables of P(looseness), power given and not."""
    parts = []
    for mode, label in (("given", "power given"), ("unknown", "power not given")):
        table, score, n = calibration_rows(rows, mode)
        body = [
            [
                f"{b.lo:.1f}–{b.hi:.1f}",
                str(b.n),
                f"{b.mean_predicted:.3f}",
                f"{b.observed:.3f}",
                f"{b.interval[0]:.3f}–{b.interval[1]:.3f}",
                f"{b.gap:+.3f}" + ("" if b.within(0.1) else " **beyond 0.1**"),
            ]
            for b in table
        ]
        parts.append(
            f"{label.capitalize()}: Brier score {score:.3f} over {n} records (sensor-fault and refused records left "
            "out).\n\n"
            + _table(["P(looseness)", "n", "mean predicted", "observed loose", "95 % CI", "observed − predicted"], body)
        )
    return "\n\n".join(parts)


def single_report(rows: list[dict[str, Any]]) -> tuple[str, list[list[str]]]:
    """Tables of the single-record study and its rows of the goals table."""
    out = []
    goals = []
    for mode, label in (("given", "power given"), ("unknown", "power not given")):
        healthy = [r for r in rows if r["kind"] == "healthy"]
        goals += single_goals(rows, mode, label)
        body = []
        for kind in ("healthy", "sensor fault", "one", "two", "all", "two unequal"):
            for lo, hi in (
                ((0, 0.1), (10, 20), (20, 30), (30, 50), (50, 70.1))
                if kind not in ("healthy", "sensor fault")
                else ((0, 0.1),)
            ):
                cell = [r for r in rows if r["kind"] == kind and lo <= r["degree_true"] < hi]
                if not cell:
                    continue
                states = Counter(r[mode]["state"] for r in cell)
                tops = Counter(r[mode]["top"] for r in cell)
                cell = answered(cell, mode)
                e = [abs(r[mode]["degree"] - r["degree_true"]) for r in cell] or [float("nan")]
                cv = sum(covers(r[mode], r["degree_true"]) for r in cell)
                planets = Counter(str(r[mode]["planets"]) for r in cell if r[mode]["top"] == "looseness")
                want = {"one": "1", "two": "2", "two unequal": "2", "all": "all"}.get(kind)
                pl = f"{planets.get(want, 0)}/{sum(planets.values())}" if want else "—"
                body.append(
                    [
                        kind,
                        "—" if kind in ("healthy", "sensor fault") else f"{lo:g}–{min(hi, 70):g}",
                        str(sum(states.values())),
                        _states(states),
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
        kg = answered(healthy, mode)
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
    healthy = [r for r in answered(rows, "given") if r["kind"] == "healthy"]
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
        rate_goal("with a baseline: healthy called watch ≤ 1 %", watch, len(healthy), at_most=0.01),
        rate_goal("with a baseline: healthy called alarm never", alarm, len(healthy), at_most=0.0),
        rate_goal(
            "with a baseline: ≥ 20 % loose called not normal ≥ 95 % (accepted baselines)",
            seen,
            len(loose),
            at_least=0.95,
        ),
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
    rows = answered(answered(rows, "given"), "unknown")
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
        # a record no modelled cause fits (P(unexplained) ≥ 0.5) gets the state of the modelled causes' mixture
        # alone (docs/api.md § Quality): its watch is that mixture's, not evidence the posterior holds
        poor = [r for r in watched if r["given"].get("p_unexplained", 0.0) >= 0.5]
        fitted = [r for r in watched if r not in poor]
        read = Counter(_PLANETS.get(r["given"]["planets"], "some planets") for r in fitted)
        read_text = ", ".join(f"{n} as {what} loose" for what, n in read.most_common())
        k_gammas = [r["k_gamma"] for r in fitted if r.get("k_gamma") is not None]
        k_text = f", K_γ {min(k_gammas):.2f}–{max(k_gammas):.2f}" if k_gammas else ""
        p_text = f", P(looseness) median {np.median([r['given']['p_loose'] for r in fitted]):.2f}" if fitted else ""
        out.append(
            f"- **Healthy called watch** {len(watched)} of {len(healthy)}. {len(fitted)} fit a modelled cause "
            f"({read_text or 'none'}{k_text}{p_text}): a light planet's k f_c lines have a loose planet's shape "
            '(docs/notes/causes-exploration.md, "A light planet or a loose one"), one record cannot tell them apart '
            "beyond the priors, and every planet loose is read from the bands, which a path resonance inside one can "
            "move. "
            f"{len(poor)} fit no modelled cause (P(unexplained) ≥ 0.5, quality `poor_fit`): their watch is the "
            "modelled causes' mixture alone, which the record does not support either way."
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


def section(world: str, split: str, rows: list[dict[str, Any]], turbines: list[dict[str, Any]], level: str) -> str:
    """The report of one world and split: its goals, what is not met, calibration, the tables."""
    single_text, single_goals_rows = single_report(rows) if rows else ("no single records", [])
    base_text, base_goals = baseline_report(turbines) if turbines else ("no baseline study here", [])
    seeds = ", ".join(str(x) for x in sorted({r.get("seed", SEED) for r in rows + turbines}))
    spread = (
        f"""
{level}# How far the path features of a healthy perturbed gearbox sit from the templates

Observed minus the healthy template at the record's own path tightness η (the nearest of the bank's), in log
units, over the healthy records (power given). Shown for the tuning split only: it is what BAND_ERROR and
PATH_SHAPE_ERROR are set from.

{feature_spread([r for r in rows if r.get("eta") is not None])}
"""
        if split == "tuning" and world == "perturbed"
        else ""
    )
    return f"""{level} {world} world, {split} split (seeds {seeds})

{level}# Goals

Every rate with its 95 % Clopper–Pearson interval; "on the point" judges the measured rate, "with the interval"
says whether the whole interval meets the goal (shown), straddles its edge (not shown) or misses it (broken).

{_table(["goal", "measured", "95 % CI", "on the point", "with the interval"], single_goals_rows + base_goals)}

{level}# What is not met, and why

{shortfall_report(rows, turbines) if rows else "—"}
{level}# Calibration of P(looseness)

Records binned by the P(looseness) the answer gives; "observed loose" is the share of them with a loose planet.

{reliability_text(rows) if rows else "no single records"}

{level}# Single records

{single_text}
{spread}
{level}# Against each turbine's own baseline

{base_text}
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a few cases per kind (the report renders; no goal is shown)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", default=DEFAULT_CACHE, help="template cache directory (banks are kept)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "validation-field.md"))
    ap.add_argument("--json", help="write every case to this file")
    ap.add_argument(
        "--split",
        choices=("tuning", "held-out", "both"),
        default="tuning",
        help="the seeds drawn (benchmarks/seeds.py): tuning (the default, to tune on), held-out (for the report "
        "only), or both",
    )
    ap.add_argument("--world", choices=("perturbed", "literature", "both"), default="perturbed")
    ap.add_argument(
        "--seed",
        type=int,
        help="one tuning seed instead of the tuning split's (a held-out seed is refused)",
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
    if args.seed is not None:
        try:
            check_tuning_seed(args.seed)
        except HeldOutSeed as refused:
            ap.error(str(refused))
        if args.split != "tuning":
            ap.error("--seed replaces the tuning split's seeds: it goes with --split tuning only")
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        rows, done = saved["single"], saved["turbines"]
        wall, built, git, now = saved["wall_s"], saved["built"], saved["git"], saved["generated"]
        reused = saved.get("records_reused", False)
        held = saved.get("records_held", 0)
        splits = saved.get("splits", ["tuning"])
        worlds = saved.get("worlds", ["perturbed"])
        quick = saved.get("quick", args.quick)
    else:
        splits = ["tuning", "held-out"] if args.split == "both" else [args.split]
        worlds = ["perturbed", "literature"] if args.world == "both" else [args.world]
        quick = args.quick
        for world in worlds:
            load_world(world)  # a world that is not in the tree stops the run before any bank is built
        seeds_of = {"tuning": (args.seed,) if args.seed is not None else SPLITS["tuning"], "held-out": HELD_OUT}
        started = time.perf_counter()
        # the code that runs is the tree's now: a commit made while the run goes on is not it
        git = _git()
        cache = TemplateCache(args.cache)
        studies = {"single", "baselines"} - ({"baselines"} if args.only == "single" else set())
        studies -= {"single"} if args.only == "baselines" else set()
        built = ensure_banks(cache, args.workers, studies)
        # with both splits the tuning split is drawn smaller (TUNING_SHARE_OF_BOTH): the held-out one is the report
        shrink = {split: split == "tuning" and len(splits) > 1 and not quick for split in splits}
        singles = [
            j
            for world in worlds
            for split in splits
            for j in single_jobs(
                quick,
                seeds_of[split],
                world,
                split,
                {k: max(1, round(TUNING_SHARE_OF_BOTH * v)) for k, v in SINGLE_COUNTS.items()}
                if shrink[split]
                else None,
            )
        ]
        turbines = [
            j
            for split in splits
            for j in turbine_jobs(quick, seeds_of[split], split)[
                : round(12 * TUNING_SHARE_OF_BOTH) if shrink[split] else None
            ]
        ]
        singles = singles if "single" in studies else []
        turbines = turbines if "baselines" in studies else []
        rows, done = [], []
        # records kept by an earlier run (--records) are read back, not simulated: say so beside the wall time
        held = sum(1 for _ in Path(args.records).glob("*.npz")) if args.records else 0
        reused = held > 0
        with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(args.cache, args.records)) as pool:
            futures = [pool.submit(run_turbine, j) for j in turbines] + [pool.submit(run_single, j) for j in singles]
            for f in tqdm(as_completed(futures), total=len(futures), desc="records", file=sys.stderr):
                r = f.result()
                (done if "later" in r else rows).append(r)
        rows.sort(key=lambda r: (r.get("world", ""), r.get("split", ""), r["index"]))
        done.sort(key=lambda r: (r.get("split", ""), r["index"]))
        wall = time.perf_counter() - started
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
                "records_held": held,
                "splits": splits,
                "worlds": worlds,
                "quick": quick,
            }
            Path(args.json).write_text(json.dumps(saved, indent=1))
    ranges = _table(["quantity", "drawn", "range"], [[k, kind, str(v)] for k, (kind, v) in PERTURBED.items()])
    n_records = len(rows) + sum(bl.MIN_RECORDS + len(t.get("later", [])) for t in done)
    built_text = (
        ", ".join(
            f"{k} {v:.0f} s" if isinstance(v, (int, float)) else f"{k} {v['wall_s']:.0f} s ({v['cpu_s']:.0f} s CPU)"
            for k, v in built.items()
        )
        or "none, all found in the cache"
    )
    reused_text = (
        "; the records an earlier run kept in the `--records` directory"
        + (f" ({held} files)" if held else "")
        + " were read back, not simulated, so for them the time is the diagnoses'"
        if reused
        else ""
    )
    sim = [r["simulate_cpu_s"] for r in rows if "simulate_cpu_s" in r]
    diag = [r["diagnose_cpu_s"] for r in rows if "diagnose_cpu_s" in r]
    timing = (
        f" A single record took {np.mean(sim):.2f} s CPU to draw and simulate (median {np.median(sim):.2f} s) and "
        f"{np.mean(diag):.2f} s CPU for its two diagnoses, power given and not (n = {len(sim)})."
        if sim
        else ""
    )
    anchor_text = ", ".join(f"{p:.0f} kW at {v:g} rpm" for v, p in anchors())
    command = " ".join(
        ["python -m benchmarks.validate_field"]
        + (["--quick"] if quick else [])
        + [
            f"--split {'both' if len(splits) > 1 else splits[0]}",
            f"--world {'both' if len(worlds) > 1 else worlds[0]}",
        ]
    )
    sections = "\n".join(
        section(
            world,
            split,
            [r for r in rows if r.get("world", "perturbed") == world and r.get("split", "tuning") == split],
            [t for t in done if world == "perturbed" and t.get("split", "tuning") == split],
            "##",
        )
        for world in worlds
        for split in splits
    )
    title = "two worlds" if "literature" in worlds else "a perturbed world"
    literature_text = (
        f"""
## The literature world

Records of `benchmarks/worlds/literature.py` (docs/notes/literature-world.md): a signal model written from the
published literature (McFadden & Smith 1985; Inalpolat & Kahraman 2009, 2010; Feng & Zuo 2012), not from the
project's simulator. It shares with the estimator only the gearbox description. Its mesh waveform, planet-pass
window, structure (several modes of its own), transfer path, torque-dependent load sharing, 1P and 3P ripple,
speed wander, SCADA biases, coloured noise and sensor faults are its own, and a loose planet there carries less
load and rattles in its clearance. Each record's 10-minute power is put on the turbine's own power curve at one
of the anchors' speeds (`anchored_power_kw`), so that its records meet the banks the perturbed world's meet; the
world then tells speed and power with its own SCADA errors. Records last {LITERATURE_DURATION_S:g} s. The
baseline study is the perturbed world's only.
"""
        if "literature" in worlds
        else ""
    )
    doc = f"""# Validation on records from {title} the templates did not come from

Generated by `{command}` on {now}; {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()},
numpy {np.__version__}, git {git}; wall time **{wall / 60:.1f} min** for {n_records} simulated records (banks
built this run: {built_text}){reused_text}.{timing}

The seeds are split (benchmarks/seeds.py): the **tuning** split holds the seeds the estimator's constants were
measured on (20261216, 7, 11, 12); the **held-out** split's seeds were drawn for issue #22 and no constant was
ever set on them: its goals are the validation's, the tuning split's are a development aid beside them.
No constant, rule or tolerance of the estimator was chosen on the held-out split. The constants named above
were measured on the tuning split's seeds, which is why it is one; issue #22's changes (the speed prior and its
3σ contradiction, the quality thresholds, the state under a poor fit, the headline degree, the 4-turn floor)
were set on the tests' own simulator records, not on this report's rows of either split, and the one rule
weighed on this run's rows afterwards (a poor fit read as normal) was not adopted. The load asymmetry's
dependence on the torque (docs/model.md Eq. 117) comes from the statics and moves the prior's scale to the
rated torque its source gives it; its effect on the tuning split is in docs/notes/load-sharing-torque.md, and
no constant was set on it. A told power is weighed as a measurement (Eq. 118), its default uncertainty (5 % of
rated) taken from the SCADA literature, not from either world; its effect on the tuning split is in
docs/notes/power-as-a-measurement.md.
{"This is a `--quick` run: a few records per kind, the intervals too wide to show any goal." if quick else ""}

The templates are the nominal gearbox's (ideal: docs/model.md §12 with every error zero). Every record of the
perturbed world comes from a gearbox perturbed as below, heard through a path of its own, and the estimator is
told only the nominal gearbox, the speed and — or not — the power as SCADA gives them: 10-minute means, the
record's own mean speed off by up to ±{100 * SCADA_SPEED_ERROR:g} % and its power by up to
±{100 * SCADA_POWER_ERROR:g} % of rated, its speed varying within the record by up to
±{100 * WOBBLE_AMPLITUDE[1]:g} %. The single records' operating points scatter about {anchor_text} on the power
curve; the baseline study stays at rated power and 12 rpm, told exactly (its turbines' later records are in
the baseline's operating class). Records last {DURATION_S:g} s at {FS_HZ:g} Hz. K_γ is reached by scaling a
random pattern of tangential pin errors and tooth-thickness offsets (docs/model.md Eqs. 100, 102) until the
static load-sharing factor (Eq. 106) at the record's own torque is the drawn target; the table's K_γ is the one
reached. 90 % intervals; thresholds watch 20 %, alarm 50 %. "Distinguishable" counts healthy records and
equal-degree looseness from 20 %; records with two planets at unequal degrees are scored against the loosest
planet in the tables and left out of the MAE and coverage goals (the families model equal degrees).

## The perturbed world

{ranges}
{literature_text}
{sections}"""
    Path(args.out).write_text(doc)
    print(doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
