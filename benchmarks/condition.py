"""Benchmark of the asset's condition: how long fusing an asset's history takes, and what the service pays per
record, by the length of the history.

    python -m benchmarks.condition [--repeat 3] [--sizes 100 730 …]

The condition is kept in the transaction that finishes each of an asset's diagnoses
(app/persistence/conditions.py). Measured, for a history of n records (synthetic readings of change,
tests/diagnosis/test_condition.py's, 8 a day, a loose fit growing from day 30), the service's evidence rows in a
SQLite database:

- *fuse*: the condition fused from the n records in memory (model/diagnosis/condition.py), from nothing;
- *recompute*: the service's compute() from the evidence rows with no kept filter (reading them and fusing);
- *step*: the service's compute() and commit for each of the 32 records after the n, one transaction each, as
  diagnoses write them (reading the kept filter, checking it, reading the rows after it, stepping the filter
  through them, and every ``KEEP_EVERY_RECORDS`` writing it again): their mean and their most; and the kept
  filter's size.

A tree without kept filters (before 2026-12-25) has no step: its cost per record is its recompute.
"""

from __future__ import annotations

import argparse
import datetime as dt
import platform
import tempfile
import time

import numpy as np

EPOCH_S = 1.7e9
#: records stepped after the history, one transaction each
AFTER = 32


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

    stepping = hasattr(c, "PathFilter")
    print(
        f"# condition benchmark, {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, {cpu_model()}, "
        f"Python {platform.python_version()}"
    )
    print(
        "| records (8 a day) | history [days] | fuse [s] | recompute [s] | step [ms] | step, 15 behind [ms] |", end=""
    )
    print(" kept [MB] |")
    print("|---|---|---|---|---|---|---|")
    for n in args.sizes:
        ev = _evidence(n + AFTER)
        fuse = min(_timed(lambda ev=ev, n=n: c.fuse(ev[:n])) for _ in range(args.repeat))
        runs = [_service(ev, n, stepping) for _ in range(args.repeat)]
        recompute = min(r[0] for r in runs)
        if stepping:
            step = min(r[1] for r in runs) * 1e3
            behind = min(r[2] for r in runs) * 1e3
            cells = f"{step:.1f} | {behind:.1f} | {runs[0][3] / 1e6:.2f}"
        else:
            cells = "— | — | —"
        print(f"| {n} | {n / 8:.0f} | {fuse:.2f} | {recompute:.2f} | {cells} |", flush=True)
    return 0


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _row(e) -> dict:
    return {
        "diagnosis_id": e.diagnosis_id,
        "asset_id": "A",
        "measured_at": dt.datetime.fromtimestamp(e.at_s + EPOCH_S, dt.UTC),
        "baseline_id": "bl",
        "operating_class": "s+0p4",
        "reference": "s+0p4:x",
        "quality": "good",
        "degree_step": 0.5,
        "log_likelihood": [round(float(v), 6) for v in e.log_likelihood],
        "unexplained_log": -6.0,
    }


def _service(evidence: list, n: int, stepping: bool) -> tuple[float, float, float, int]:
    """The first ``n`` records as evidence rows of one asset under a hand-set baseline: compute() from nothing;
    then (``stepping``) the next AFTER records one by one, each in its own transaction as a diagnosis writes it
    (the filter stepped, and kept again every ``KEEP_EVERY_RECORDS``). Returns the recompute's time, the mean and
    the most of the steps' [s] and the kept filter's size [bytes]."""
    from sqlalchemy import select
    from sqlalchemy.orm import sessionmaker

    from app.persistence import conditions
    from app.persistence.db import BaselineRow, ConditionEvidenceRow, make_engine, migrate

    # the class's reference and window as the service reads them: patched in, the records being synthetic
    original = conditions.class_windows
    conditions.class_windows = lambda session, baseline: {"s+0p4": ("s+0p4:x", float("-inf"))}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            url = f"sqlite:///{tmp}/bench.db"
            migrate(url)
            engine = make_engine(url)
            sessions = sessionmaker(engine)
            with sessions() as s:
                s.add(
                    BaselineRow(
                        id="bl", asset_id="A", created_by="bench", gearbox_hash="x", selection={}, classes={},
                        diagnosis_ids=[],
                    )
                )  # fmt: skip
                s.execute(ConditionEvidenceRow.__table__.insert(), [_row(e) for e in evidence[:n]])
                s.commit()
            with sessions() as s:
                t = time.perf_counter()
                conditions.compute(s, "A", **({"keep": True} if stepping else {}))  # from nothing; kept at n
                recompute = time.perf_counter() - t
                s.commit()
            steps = []
            size = 0
            if stepping:
                from app.persistence.db import ConditionFilterRow

                with sessions() as s:
                    size = len(s.scalar(select(ConditionFilterRow.state)))
                for e in evidence[n : n + AFTER]:
                    with sessions() as s:
                        s.execute(ConditionEvidenceRow.__table__.insert(), [_row(e)])
                        t = time.perf_counter()
                        conditions.compute(s, "A", keep=True)
                        s.commit()
                        steps.append(time.perf_counter() - t)
            engine.dispose()
    finally:
        conditions.class_windows = original
    return recompute, float(np.mean(steps)) if steps else 0.0, max(steps, default=0.0), size


if __name__ == "__main__":
    raise SystemExit(main())
