"""The condition's constants measured on the tuning split's pools (docs/model.md Eqs. 115 and 116).

    python -m benchmarks.validate_fleet --split tuning --pools DIR ...   # first: the pools
    python -m benchmarks.condition_constants DIR [--margin 10]

Each turbine of ``benchmarks.validate_fleet`` keeps its pools: records judged against its learned baseline, at
degrees 0–70 % of its loose planet (at 0 % for a healthy one). Only tuning-split pools are read
(benchmarks/seeds.py refuses a held-out seed).

* **The reading (Eq. 116).** A loose turbine's median reading of its change at a true degree d, over its pooled
  records, divided by d, is how that turbine reads. Its records share it (their pins, path and constants are the
  turbine's). Printed: the mean of ln(read / d) over the perturbed world's turbines at each degree 20–70 % (the
  degrees the state rule reads) and its spread. The literature world's changes read as unexplained (0 %), so it
  cannot measure a reading. These spreads are an upper bound on σ_s: a pool's median at one degree carries its
  own draws' noise, which a year of records drawn over many pool points averages out. σ_s itself was set by the
  coverage of the fused degree's interval on the tuning split (docs/validation-fleet.md).
* **The unexplained records (Eq. 115).** A record is unexplained when u − max_d ℓ(d) ≥ b. The rate of such
  records per healthy turbine (records at 0 % of loose turbines too), and per loose turbine at degrees ≥ 20 %,
  by world, each fitted with a Beta distribution by its moments; and the healthy rates of both worlds pooled
  (the prior of a turbine's own rate before a change, α₀ and β₀). α₁ and β₁ are the literature world's loose
  turbines' (the perturbed world's changes are explained by the looseness families: they are the other
  channel's).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from benchmarks.seeds import check_tuning_seed

DEGREES = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0)


def _beta_moments(rates: list[float]) -> tuple[float, float]:
    """(α, β) of the Beta distribution with the rates' mean and variance (the variance at least the binomial
    floor of a mean of 24 records, so that a set of equal rates still gives a proper prior)."""
    m = float(np.clip(np.mean(rates), 1e-3, 1 - 1e-3))
    v = max(float(np.var(rates)), m * (1 - m) / 24.0)
    k = m * (1 - m) / v - 1.0
    return m * k, (1 - m) * k


def main(argv: list[str] | None = None) -> int:
    from benchmarks.validate_fleet import load_pools

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pools", type=Path)
    parser.add_argument("--margin", type=float, nargs="+", default=[5.0, 10.0, 15.0, 20.0])
    args = parser.parse_args(argv)
    reads: dict[float, list[float]] = {d: [] for d in DEGREES}
    margins: dict[tuple[str, str], list[np.ndarray]] = {}
    for path in sorted(args.pools.glob("*.npz")):
        job, _, pool, _ = load_pools(path)
        check_tuning_seed(job.seed)
        by_kind: dict[str, list[float]] = {"healthy": [], "loose ≥ 20 %": []}
        for g, entries in pool.items():
            m = [e["u"] - float(np.max(e["log"][np.isfinite(e["log"])])) for e in entries]
            if g == 0.0:
                by_kind["healthy"] += m
            elif g >= 20.0:
                by_kind["loose ≥ 20 %"] += m
        for kind, m in by_kind.items():
            if m:
                margins.setdefault((job.world, kind), []).append(np.array(m))
        if job.loose and job.world == "perturbed":
            for d in DEGREES:
                changes = [e["change"] for e in pool.get(d, []) if e["change"] is not None]
                if changes and np.median(changes) > 0:
                    reads[d].append(math.log(float(np.median(changes)) / d))
    print("## The reading (Eq. 116), perturbed world\n")
    print("| true degree [%] | turbines | μ = mean ln(read / true) | spread |")
    print("|---|---|---|---|")
    residuals = []
    for d in DEGREES:
        v = np.array(reads[d])
        if v.size:
            residuals += list(v - v.mean())
            print(f"| {d:.0f} | {v.size} | {v.mean():+.3f} | {v.std():.3f} |")
    every = [v for d in DEGREES for v in reads[d]]
    print(f"\nσ_s (pooled spread about μ, 20–70 %): **{math.sqrt(np.mean(np.square(residuals))):.3f}**")
    print(f"σ_s about 0 (μ = 0, the bias in the spread): **{math.sqrt(np.mean(np.square(every))):.3f}**\n")
    print("## The unexplained records (Eq. 115)\n")
    print("| margin b [nats] | records | turbines | share unexplained | per-turbine rate: max | Beta(α, β) |")
    print("|---|---|---|---|---|---|")
    for b in args.margin:
        for key in sorted(margins):
            rates = [float(np.mean(m >= b)) for m in margins[key] if m.size]
            every = np.concatenate(margins[key])
            a_, b_ = _beta_moments(rates)
            print(
                f"| {b:g} | {key[0]}, {key[1]}: {every.size} | {len(rates)} | {np.mean(every >= b):.3f} | "
                f"{max(rates):.2f} | ({a_:.2f}, {b_:.2f}) |"
            )
        healthy = [float(np.mean(m >= b)) for key in margins if key[1] == "healthy" for m in margins[key] if m.size]
        if healthy:
            a_, b_ = _beta_moments(healthy)
            print(f"| {b:g} | both worlds, healthy | {len(healthy)} | — | {max(healthy):.2f} | ({a_:.2f}, {b_:.2f}) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
