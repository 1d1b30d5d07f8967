"""What one record can and cannot tell apart: looseness against load sharing, and the degree of every-planet looseness.

    python -m benchmarks.identifiability [--cache DIR] [--speed-rpm 12] [--power-kw 2000]

Reads the nominal template bank (paper-2mw; built into ``--cache`` if it is not there, about 6 s on 2
cores) and prints, in markdown, the two tables docs/severity-notes.md § "The state" quotes:

* the envelope lines k f_c of one loose planet at each degree divided by those of the bank's
  load-sharing member (one pin position error), line by line, at every path tightness η: when
  the ratio is the same for every k and η, the two causes draw the same pattern and differ only
  in size — the looseness at that degree is the load asymmetry |S| = ratio × |S|_member
  (Eq. 106), and a K_γ (Eq. 105) in the range that |S| allows;
* every planet loose: the change of the planet-pass lines m N f_c and of the transfer-path band
  ratios from the healthy member, by degree (log), at the nominal η.

A research script, not a test: it reads templates, so what it shows is what the estimator can see.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from model import preset
from model.diagnosis import causes
from model.diagnosis.chain import template_duration
from model.diagnosis.severity import k_gamma_range
from model.diagnosis.templates import TemplateCache, build_bank

FS_HZ = 5120.0


def _observation_like(bank) -> causes.Observation:
    """An observation with the bank's orders and bands (the tables read templates only)."""
    n = bank.gearbox.gears.planets
    healthy = bank.member("healthy")[0]["by_eta"][bank.nominal_eta]
    names = tuple(sorted(k for k in (healthy.get("path_bands") or {}) if not k.endswith("_sigma")))
    orders = tuple(causes.carrier_fault_orders(n))
    zeros = np.zeros(len(orders))
    return causes.Observation(
        fault=zeros,
        fault_sigma=zeros,
        path=np.ones(causes.PATH_LINES),
        path_sigma=np.zeros(causes.PATH_LINES),
        bands=np.zeros(len(names)),
        band_sigma=np.zeros(len(names)),
        band_names=names,
        orders=orders,
    )


def tables(bank) -> str:
    n = bank.gearbox.gears.planets
    obs = _observation_like(bank)
    t = causes.templates_of(bank, obs)
    h = t.index("healthy")[0]
    ls = t.index("load_sharing")[0]
    s_member = t.meta[ls]["asymmetry"]
    # lines over the planet-pass line (gain-free), above the healthy floor
    rel = (t.fault - t.fault[h][None]) / t.path[..., :1]
    out = [
        f"Bank {bank.key[:12]} ({bank.speed_rpm:g} rpm, {bank.power_kw:g} kW; η {', '.join(f'{e:g}' for e in t.etas)};"
        f" orders k = {', '.join(map(str, obs.orders))}).",
        "",
        f"One loose planet against the load-sharing member (|S| = {s_member:.3f}): the ratio of their lines",
        "",
        "| degree [%] | ratio, median | ratio, spread over k and η (min–max) | as load asymmetry |S| | as K_γ |",
        "|---|---|---|---|---|",
    ]
    for i in t.index("looseness", 1):
        ratio = rel[i] / np.maximum(rel[ls], 1e-300)
        med = float(np.median(ratio))
        s_equiv = med * s_member
        lo, hi = k_gamma_range(s_equiv, n)
        out.append(
            f"| {t.meta[i]['degree']:g} | {med:.2f} | {ratio.min():.2f}–{ratio.max():.2f} | {s_equiv:.2f} "
            f"| {lo:.2f}–{hi:.2f} |"
        )
    e = list(t.etas).index(float(bank.nominal_eta))
    out += [
        "",
        f"Every planet loose: change from the healthy member at η = {t.etas[e]:g} (log)",
        "",
        "| degree [%] | planet-pass lines m = 1, 2, 3 | " + " | ".join(f"band {b}" for b in obs.band_names) + " |",
        "|---|---|" + "---|" * len(obs.band_names),
    ]
    for i in t.index("looseness", n):
        path = np.log(t.path[i, e] / t.path[h, e])
        bands = t.bands[i, e] - t.bands[h, e]
        out.append(
            f"| {t.meta[i]['degree']:g} | {', '.join(f'{p:+.3f}' for p in path)} | "
            + " | ".join(f"{b:+.3f}" for b in bands)
            + " |"
        )
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", default="data/templates", help="template cache directory")
    ap.add_argument("--speed-rpm", type=float, default=12.0)
    ap.add_argument("--power-kw", type=float, default=2000.0)
    args = ap.parse_args()
    bank = build_bank(
        preset("paper-2mw"),
        args.speed_rpm,
        args.power_kw,
        fs_hz=FS_HZ,
        duration_s=template_duration(args.speed_rpm),
        cache=TemplateCache(Path(args.cache)),
    )
    print(tables(bank))
    return 0


if __name__ == "__main__":
    sys.exit(main())
