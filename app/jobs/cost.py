"""What a simulation costs before it starts: worker memory and compute time, from its samples, RK4 substeps,
planets, rollers and Fourier terms; a job above the budget is refused naming the field that drives it.

The figures are measurements (``docs/reliability.md``, "Cost budget"), on the project's 2-core Xeon:

- **memory:** the simulator keeps, per recorded sample, the ring acceleration, the sensor signal, the time and
  ``11 N`` diagnostic channels (mesh, chain, pin, friction and bore forces: 33 floats for N = 3). The worker's
  peak RSS grew by 421-433 bytes a sample for N = 3 (30 s at 5120 and 20 000 Hz, 10 s with 96 rollers), by
  565 for N = 4, and by 526 with the spectrum and envelope analysed; the model below, ``8 (11 N + 30)`` bytes
  plus 96 with spectra, is above each of them. 120 s at 100 kHz (12 M samples) peaked a worker at 6.4 GB.
- **time:** one RK4 step took 5.7-6.5 µs for N = 3, J = 24 and 9.7 µs for J = 96; the model
  ``4.0 + N (0.45 + 0.015 J)`` µs fits both. The stiffness tables cost 16384 points × Q × 2 evaluations.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from model.errors import InputError

#: bytes a recorded sample costs a worker: 8 (11 N + 30), plus SPECTRA_BYTES when spectra are analysed
SPECTRA_BYTES_PER_SAMPLE = 96
STEP_BASE_US = 4.0
STEP_PER_PLANET_US = 0.45
STEP_PER_ROLLER_US = 0.015
TABLE_POINTS = 16384
TABLE_POINT_US = 0.01
#: the reference: paper-2mw, 30 s at 5120 Hz (a template member), to say which factor drives a cost
REFERENCE = {"planets": 3, "rollers": 24, "steps": 31 * 5120 * 3}


@dataclass(frozen=True)
class Cost:
    samples: int  # recorded samples (the settling is integrated, not kept)
    steps: int  # RK4 steps, settling included
    seconds: float  # estimated compute time on one worker [s]
    memory_bytes: int  # estimated peak memory of the worker above its idle size [bytes]


def simulation_cost(gearbox: Any, fs_hz: float, duration_s: float, outputs: Iterable[str] = ()) -> Cost:
    """The estimate for one simulation of ``gearbox`` (a validated :class:`~model.physics.parameters.Gearbox`)."""
    from model.physics.simulation import DEFAULT_MAX_STEP_S, DEFAULT_SETTLE_S

    n_planets, n_rollers = gearbox.gears.planets, gearbox.bearing.rollers
    substeps = max(1, math.ceil(1.0 / (fs_hz * DEFAULT_MAX_STEP_S) - 1e-9))
    samples = int(round(duration_s * fs_hz))
    steps = int(round((duration_s + DEFAULT_SETTLE_S) * fs_hz)) * substeps
    step_us = STEP_BASE_US + n_planets * (STEP_PER_PLANET_US + STEP_PER_ROLLER_US * n_rollers)
    seconds = steps * step_us * 1e-6 + 2 * TABLE_POINTS * gearbox.gears.fourier_terms * TABLE_POINT_US * 1e-6
    per_sample = 8 * (11 * n_planets + 30) + (
        SPECTRA_BYTES_PER_SAMPLE if set(outputs) & {"spectrum", "envelope"} else 0
    )
    return Cost(samples, steps, seconds, samples * per_sample)


def check_cost(
    cost: Cost,
    gearbox: Any,
    *,
    max_seconds: float,
    max_memory_bytes: int,
    samples_field: str,
    gearbox_field: str = "gearbox",
) -> None:
    """An :class:`InputError` naming the field that drives a cost above the budget."""
    if cost.memory_bytes > max_memory_bytes:
        raise InputError(
            samples_field,
            f"{cost.samples} samples would take a worker about "
            f"{cost.memory_bytes / 2**20:.0f} MiB, over its budget of "
            f"{max_memory_bytes / 2**20:.0f} MiB (PLANETSCOPE_WORKER_MEMORY_MB); "
            "shorten the record or lower the sampling rate",
        )
    if cost.seconds > max_seconds:
        factors = {
            f"{gearbox_field}.bearing.rollers": gearbox.bearing.rollers / REFERENCE["rollers"],
            f"{gearbox_field}.gears.planets": gearbox.gears.planets / REFERENCE["planets"],
            samples_field: cost.steps / REFERENCE["steps"],
        }
        field = max(factors, key=lambda name: factors[name])
        raise InputError(
            field,
            f"the simulation would take about {cost.seconds:.0f} s of a worker "
            f"({cost.steps} RK4 steps with {gearbox.gears.planets} planets of "
            f"{gearbox.bearing.rollers} rollers), over the budget of {max_seconds:g} s "
            "(PLANETSCOPE_MAX_JOB_SECONDS)",
        )


def task_timeout(cost: Cost) -> float:
    """How long a worker may run one simulation before it is stopped: 10x the estimate, at least 120 s."""
    return max(120.0, 10.0 * cost.seconds)
