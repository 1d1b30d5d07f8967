"""What every service benchmark starts from: warm template banks and a loose record, measured once here."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

SPEED_RPM, POWER_KW, FS_HZ, DURATION_S = 12.0, 2000.0, 5120.0, 30.0


def warm_bank(data_dir: Path, power_kw: float = POWER_KW) -> None:
    """The paper-2mw bank at 12 rpm, ``power_kw`` (2000 kW), 5120 Hz, 30 s in ``data_dir/templates``."""
    from model.diagnosis.templates import TemplateCache, build_bank

    build_bank(
        "paper-2mw",
        SPEED_RPM,
        power_kw,
        fs_hz=FS_HZ,
        duration_s=DURATION_S,
        cache=TemplateCache(Path(data_dir) / "templates"),
    )


def warm_banks(data_dir: Path) -> None:
    """Every bank a record posted without its power needs at 12 rpm: one per power of the unknown-power grid
    (``UNKNOWN_POWER_FRACTIONS`` of rated), so that no measured post waits for a build."""
    from model.diagnosis.chain import UNKNOWN_POWER_FRACTIONS

    for fraction in UNKNOWN_POWER_FRACTIONS:
        warm_bank(data_dir, fraction * POWER_KW)


def loose_record(degree_percent: float = 40.0, speed_rpm: float = SPEED_RPM) -> np.ndarray:
    """A simulated 30 s, 5120 Hz ring-gear record with planet 1 ``degree_percent`` loose [m/s²]."""
    from model.physics.simulation import simulate

    return simulate(
        "paper-2mw", speed_rpm=speed_rpm, faults={1: degree_percent}, fs_hz=FS_HZ, duration_s=DURATION_S
    ).sensor_acceleration


def warm_setup(data_dir: Path) -> tuple[np.ndarray, float]:
    """The warm banks in ``data_dir`` (:func:`warm_banks`: the benchmarks post without the power) and a 40 %
    loose record; (the record, seconds the two took)."""
    started = time.perf_counter()
    warm_banks(data_dir)
    return loose_record(), time.perf_counter() - started
