"""What a told power that is off moves in one record's verdict (docs/notes/power-as-a-measurement.md).

    python -m benchmarks.power_sensitivity [--cache DIR] [--seed 5]

paper-2mw at 12 rpm, 30 s records at 5120 Hz with 20 dB white noise: planet 1 40 % loose at 1000 and at
500 kW, and a healthy gearbox at 1000 kW, each diagnosed with its power told at 0.8-1.2 times the true one
and not told. The banks are built into ``--cache`` when missing (some 5-10 s each on 2 cores). Prints one line
per diagnosis: degree [%] and its 90 % interval, state, P(looseness) and the first cause.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", default="data/templates")
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    from model import simulate
    from model.diagnosis.chain import diagnose
    from model.diagnosis.templates import TemplateCache
    from model.physics.parameters import Gearbox

    cache, gearbox = TemplateCache(args.cache), Gearbox()
    rng = np.random.default_rng(args.seed)
    for true_kw, degree in ((1000.0, 40.0), (500.0, 40.0), (1000.0, 0.0)):
        faults = {1: degree} if degree else {}
        x = simulate("paper-2mw", speed_rpm=12, power_kw=true_kw, faults=faults, fs_hz=5120, duration_s=30)
        samples = x.sensor_acceleration
        samples = samples + rng.standard_normal(samples.size) * np.std(samples) * 10 ** (-20 / 20)
        for told in (0.8 * true_kw, 0.9 * true_kw, true_kw, 1.1 * true_kw, 1.2 * true_kw, None):
            s = diagnose(samples, 5120.0, gearbox, speed_rpm=12.0, power_kw=told, cache=cache).severity
            row = {
                "true_kw": true_kw,
                "degree": degree,
                "told_kw": told,
                "read": s.degree_percent,
                "interval": list(s.interval_percent),
                "state": s.state,
                "p_looseness": s.looseness.get("probability"),
                "first_cause": s.causes[0]["cause"] if s.causes else None,
            }
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
