"""Benchmark of the asset's condition: how long fusing an asset's history takes, and how long the service's
recompute (reading its evidence rows and fusing them) takes, by the length of the history.

    python -m benchmarks.condition [--repeat 3]

The condition is recomputed from all of an asset's evidence in the transaction that finishes one of its
diagnoses (app/persistence/conditions.py), so its cost grows with the history; this measures by how much. The
records are synthetic readings of change (tests/diagnosis/test_condition.py's), 8 a day, a loose fit growing
from day 30; the service path writes them as evidence rows in a SQLite database first.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import tempfile
import time

import numpy as np


def _evidence(n: int) -> list:
    from model.diagnosis import condition as c

    grid = np.arange(0.0, 100.0 + 1e-9, 0.5)
    rng = np.random.default_rng(1)
    out = []
    for i in range(n):
        t = i / 8.0
        true = 0.0 if t < 30 else min(0.3 * (t - 30), 100.0)
        centre = true + rng.normal(0, 12)
        out.append(c.Evidence(t * 86400.0, f"d{i:06d}", grid, -0.5 * ((grid - centre) / 12.0) ** 2, -6.0))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 730, 1460, 2920, 5840])
    args = parser.parse_args()
    from benchmarks.machine import cpu_model
    from model.diagnosis import condition as c

    print(
        f"# condition benchmark, {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, {cpu_model()}, "
        f"Python {platform.python_version()}"
    )
    print("| records (8 a day) | history [days] | fuse [s] | service recompute (SQLite) [s] |")
    print("|---|---|---|---|")
    for n in args.sizes:
        ev = _evidence(n)
        fuse = min(_timed(lambda ev=ev: c.fuse(ev)) for _ in range(args.repeat))
        service = min(_service(ev) for _ in range(args.repeat))
        print(f"| {n} | {n / 8:.0f} | {fuse:.2f} | {service:.2f} |", flush=True)
    return 0


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _service(evidence: list) -> float:
    """Write the evidence as rows of one asset under a hand-set baseline, then time compute()."""
    from sqlalchemy.orm import sessionmaker

    from app.persistence import conditions
    from app.persistence.db import BaselineRow, ConditionEvidenceRow, make_engine, migrate

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/bench.db"
        migrate(url)
        engine = make_engine(url)
        sessions = sessionmaker(engine)
        with sessions() as s:
            s.add(
                BaselineRow(
                    id="bl",
                    asset_id="A",
                    created_by="bench",
                    gearbox_hash="x",
                    selection={},
                    classes={},
                    diagnosis_ids=[],
                )
            )
            s.execute(
                ConditionEvidenceRow.__table__.insert(),
                [
                    {
                        "diagnosis_id": e.diagnosis_id,
                        "asset_id": "A",
                        "measured_at": dt.datetime.fromtimestamp(e.at_s + 1.7e9, dt.UTC),
                        "baseline_id": "bl",
                        "operating_class": "s+0p4",
                        "reference": "s+0p4:x",
                        "quality": "good",
                        "degree_step": 0.5,
                        "log_likelihood": [round(float(v), 6) for v in e.log_likelihood],
                        "unexplained_log": -6.0,
                    }
                    for e in evidence
                ],
            )
            s.commit()
        # the class's reference and window as the service reads them: patched in, the records being synthetic
        original = conditions.class_windows
        conditions.class_windows = lambda session, baseline: {"s+0p4": ("s+0p4:x", float("-inf"))}
        try:
            with sessions() as s:
                t = time.perf_counter()
                conditions.compute(s, "A")
                took = time.perf_counter() - t
        finally:
            conditions.class_windows = original
        engine.dispose()
    return took


if __name__ == "__main__":
    raise SystemExit(main())
