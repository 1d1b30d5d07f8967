"""Benchmark of the learned baseline's scan: what every diagnosis's learning pays to read an asset's records.

    python -m benchmarks.learning [--records 400] [--repeat 5]

Every diagnosis that finishes brings its asset's learned baseline in step with its records
(app/persistence/learning.py ``learn``), and an asset without a baseline says what its learning still needs
(``learning_status``); both read up to ``LEARN_SCAN`` (400) of the episode's records and take each one's
gearbox and reading (``_readings_rated``). Timed here: that scan over ``--records`` records of one gearbox (the
paper-2mw preset as the service stores it, ``gearbox_resolved``), in memory, with results that carry no
reading (each record's gearbox is resolved and hashed, then its reading is refused): the part of the scan that
grows with the records, without the database's reading of the rows.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import time
import types


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=400)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    from app.persistence import learning
    from benchmarks.machine import cpu_model
    from model.physics.parameters import Gearbox

    spec = {**Gearbox().to_dict(), "preset": "paper-2mw"}
    rows = [
        types.SimpleNamespace(
            id=f"d{i:05d}",
            result={"severity": {"quality": {"level": "good"}}},
            request_metadata={"gearbox_resolved": json.loads(json.dumps(spec))},
        )
        for i in range(args.records)
    ]
    learning._readings_rated(rows)  # warm
    best = min(_timed(lambda: learning._readings_rated(rows)) for _ in range(args.repeat))
    print(
        f"# learning scan, {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, {cpu_model()}, Python "
        f"{platform.python_version()}: {args.records} records in {best * 1e3:.1f} ms (best of {args.repeat})"
    )
    return 0


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    raise SystemExit(main())
