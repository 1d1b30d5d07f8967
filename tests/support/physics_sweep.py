"""The fault-degree sweep that the validation tests (docs/model.md V3–V7) read.

One simulation per degree, in the configuration of the reference figures of
docs/model.md §8: 15 s records after 1 s of settling, envelope of the 10–1000 Hz
band. 15 s instead of the paper's 30 s halves the CI time and changes no
conclusion: 15 s × f_c = 3 whole carrier turns puts every k f_c line on a bin
(benchmarks/validate.py runs the full 30 s sweep for docs/validation.md).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np

from model.physics.simulation import simulate
from model.signal.lines import fault_to_path_ratio, read_lines
from model.signal.spectra import amplitude_spectrum, envelope_spectrum

DEGREES = tuple(range(0, 100, 10))
DURATION_S = 15.0
ENVELOPE_BAND_HZ = (10.0, 1000.0)


@dataclass(frozen=True)
class Features:
    """What the V tests read from one simulated record (amplitudes [m/s²])."""

    degree: float
    rms: float
    carrier_hz: float
    mesh_hz: float
    planets: int
    envelope_lines: np.ndarray  # k f_c, k = 1..30
    envelope_below_5fc: tuple  # (frequency of the largest envelope line in (0, 5 f_c), its amplitude)
    fault_to_path: float
    spectrum_lines: np.ndarray  # k f_c, k = 1..k_max (k_max f_c < 2 kHz)
    support_stiffness: np.ndarray  # record mean |F|/|d| per planet [N/m]
    static_support_stiffness: np.ndarray
    static_mesh_forces: np.ndarray  # [N]
    friction_power_mean: np.ndarray  # [W] per planet
    total_friction_power_max: float  # max over time of −G_T Δv [W] (must be ≤ 0)


def features_of(result) -> Features:
    fs = result.fs_hz
    f_c = result.operating_point.carrier_hz
    n = result.gearbox.gears.planets
    x = result.sensor_acceleration
    fe, env = envelope_spectrum(x, fs, ENVELOPE_BAND_HZ)
    below = (fe > 0.5 * (fe[1] - fe[0])) & (fe < 5 * f_c - 0.5 * (fe[1] - fe[0]))
    i_max = np.flatnonzero(below)[np.argmax(env[below])]
    fa, amp = amplitude_spectrum(x, fs)
    k_max = int(2000.0 / f_c)
    # total friction power −G_T Δv = (power into the vibration) − G_T R_o Ω_slip
    from model.physics import layout as L
    from model.physics.assembly import assemble

    system = assemble(result.gearbox, result.operating_point, result.faults)
    creep = system.brg[:, L.B_RO] * system.brg[:, L.B_SLIP]
    total_power = result.friction_power - result.bore_friction_force * creep[None, :]
    return Features(
        degree=float(result.faults.get(1, 0.0)),
        rms=result.rms,
        carrier_hz=f_c,
        mesh_hz=result.gearbox.gears.ring_teeth * f_c,
        planets=n,
        envelope_lines=read_lines(fe, env, np.arange(1, 31) * f_c, search_bins=0),
        envelope_below_5fc=(float(fe[i_max]), float(env[i_max])),
        fault_to_path=fault_to_path_ratio(fe, env, f_c, n),
        spectrum_lines=read_lines(fa, amp, np.arange(1, k_max + 1) * f_c, search_bins=0),
        support_stiffness=result.support_stiffness,
        static_support_stiffness=result.static.support_stiffness,
        static_mesh_forces=result.static.mesh_forces,
        friction_power_mean=result.friction_power.mean(axis=0),
        total_friction_power_max=float(total_power.max()),
    )


def simulate_degree(degree: float, **kwargs) -> Features:
    faults = {1: float(degree)} if degree > 0 else {}
    return features_of(simulate("paper-2mw", faults=faults, duration_s=kwargs.pop("duration_s", DURATION_S), **kwargs))


def run_sweep(degrees=DEGREES, workers: int | None = None, **kwargs) -> dict[float, Features]:
    """Simulate every degree (``kwargs`` go to :func:`model.simulate`), in parallel over the machine's cores."""
    workers = workers or min(len(degrees), os.cpu_count() or 1)
    job = partial(simulate_degree, **kwargs)
    if workers == 1:
        return {d: job(d) for d in degrees}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return dict(zip(degrees, pool.map(job, degrees), strict=True))
