"""A re-analysis of stored diagnoses: jobs per second at 1 and 2 worker nodes, and what the condition costs.

    python -m benchmarks.reanalysis [--records 2000] [--assets 2] [--workers 1 2] [--ab COMMIT] [--json OUT]

It starts a throwaway PostgreSQL server (tests/support/postgres.py) and moto's S3 server on loopback
(tests/support/s3.py), and seeds one database: ``--assets`` turbines each post ``--records`` / ``--assets``
30 s, 5120 Hz records at 12 rpm and 2000 kW, eight a day (every 3 h), through one ``planetscope serve`` and two
``planetscope worker`` nodes (PLANETSCOPE_QUEUE=procrastinate, tests/support/cluster.py). The records are one
healthy simulation with eight draws of sensor noise (so the learned baseline has a scatter), and each asset
learns its baseline from its first records; every later record counts towards its condition.

Then, for each worker count and tree, alternating (``--ab COMMIT``: that commit's tree too, from a temporary
worktree, its nodes started from it): a copy of the seeded database (``CREATE DATABASE … TEMPLATE``) whose
stored outcomes are marked as an earlier model's (one key more in each result: so each re-analysis writes an
outcome that differs from the stored one and writes its record's evidence again, with the same values, as after
a model change; ``--same-outcomes`` leaves them, and then a re-analysis changes no evidence), one ``serve`` and
N ``worker`` nodes, ``planetscope reanalyze --all``, and the wait until every job has ended. Reported: jobs per
second (the jobs ÷ the span from the first one's creation to the last one's end, from the rows: what the
workers spend, the condition included), the per-job run time p50 / p95 (``finished_at`` − ``started_at``: the
analysis and severity, without the commit that computes the condition), and whether each asset's condition
afterwards is the one it had before (the same model on the same records must give it back).

The seeding's own rate (diagnoses per second at two worker nodes) is printed for comparison: "a re-analysis
runs at the rate of the diagnoses". Every process shares the machine's cores with PostgreSQL, moto and this
script: on this 2-core machine two worker nodes are two processes on two cores, and the figures say how the
work scales on them, not how a fleet of machines would. The machine and the load average are printed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.distributed import quantile  # noqa: E402 - after the project is on the path

BASE = dt.datetime(2026, 3, 1, tzinfo=dt.UTC)
STEP = dt.timedelta(hours=3)  # eight records a day


def _wait_jobs(engine: Any, timeout_s: float) -> list[Any]:
    """Every job row once none is queued or running (or the timeout passed)."""
    from sqlalchemy import text

    deadline = time.monotonic() + timeout_s
    with engine.connect() as conn:
        while True:
            rows = conn.execute(
                text("select kind, status, created_at, started_at, finished_at, attempts from jobs")
            ).all()
            if all(r.status not in ("queued", "running") for r in rows) or time.monotonic() > deadline:
                return rows
            time.sleep(1.0)
            conn.rollback()


def _conditions(engine: Any) -> dict[str, Any]:
    from sqlalchemy import text

    with engine.connect() as conn:
        rows = conn.execute(text("select asset_id, condition from assets order by asset_id")).all()
    return {
        a: {k: v for k, v in (c or {}).items() if k != "reanalysis_pending"} if c is not None else None for a, c in rows
    }


def _cluster(tree: Path, url: str, blob_url: str, s3: Any, workers: int) -> Any:
    """One serve and ``workers`` worker nodes, each process started from ``tree`` (its code)."""
    import tests.support.process as process
    from tests.support.cluster import Cluster

    process.PROJECT_ROOT = tree  # the nodes' cwd and PYTHONPATH: `python -m app.cli` imports that tree's app
    cluster = Cluster(Path(tempfile.mkdtemp(prefix="ps-reanalysis-")), url, blob_url, s3.env)
    cluster.start_server("api")
    for i in range(workers):
        cluster.start_worker(f"w{i + 1}")
    cluster.wait_ready()
    return cluster


def seed(pg_url: str, s3: Any, bank: Any, records: list[bytes], args: argparse.Namespace) -> tuple[str, str, dict]:
    """The seeded database's URL, the blob URL and the seeding's figures."""
    from sqlalchemy import create_engine

    from app.persistence.blobs import S3BlobStore, template_cache
    from tests.support.postgres import fresh_database

    url = fresh_database(pg_url)
    bucket = s3.new_bucket()
    template_cache(S3BlobStore(bucket, "bench", client=s3.client())).store(bank)
    blob_url = f"s3://{bucket}/bench"
    cluster = _cluster(ROOT, url, blob_url, s3, 2)
    per_asset = args.records // args.assets
    try:

        def post(i: int) -> int:
            asset, k = divmod(i, per_asset)
            at = (BASE + k * STEP).isoformat().replace("+00:00", "Z")
            meta = {
                "asset_id": f"WTG-R{asset:02d}",
                "measured_at": at,
                "fs_hz": 5120,
                "speed_rpm": 12,
                "power_kw": 2000,
            }
            answer = cluster.client.post(
                f"{cluster.url('api')}/v1/diagnoses",
                files={"record": ("r.npy", records[i % len(records)])},
                data={"metadata": json.dumps(meta)},
            )
            return answer.status_code

        started = time.perf_counter()
        # each asset's records in time order, the assets side by side (a fleet posting)
        order = [a * per_asset + k for k in range(per_asset) for a in range(args.assets)]
        with ThreadPoolExecutor(args.clients) as pool:
            codes = list(pool.map(post, order))
        if any(c not in (200, 201, 202) for c in codes):
            raise RuntimeError(f"posts refused: {sorted(set(codes))}\n{cluster.logs()[-3000:]}")
        engine = create_engine(url)
        rows = _wait_jobs(engine, 3600)
        wall = time.perf_counter() - started
        diagnoses = [r for r in rows if r.kind == "diagnosis"]
        span = (max(r.finished_at for r in diagnoses) - min(r.created_at for r in diagnoses)).total_seconds()
        figures = {
            "diagnoses": len(diagnoses),
            "done": sum(r.status == "done" for r in diagnoses),
            "diagnoses_per_s_two_workers": len(diagnoses) / span,
            "relearning_reanalyses": sum(r.kind == "reanalysis" for r in rows),
            "wall_s": wall,
        }
        engine.dispose()
    finally:
        cluster.close()
    return url, blob_url, figures


def run_level(
    pg_url: str,
    seeded: str,
    blob_url: str,
    s3: Any,
    tree: Path,
    workers: int,
    before: dict[str, Any],
    model_change: bool = True,
) -> dict[str, Any]:
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    from tests.support.postgres import _connect, drop_database

    name = f"planetscope_re_{os.getpid()}_{int(time.time() * 1000) % 10**9}"
    with _connect(pg_url) as conn:
        conn.execute(f'CREATE DATABASE "{name}" TEMPLATE "{make_url(seeded).database}"')
    url = make_url(seeded).set(database=name).render_as_string(hide_password=False)
    engine = create_engine(url)
    with engine.begin() as conn:  # the seeding's jobs are history: only the re-analyses are measured
        conn.execute(text("delete from jobs"))
        if model_change:
            # as if an earlier model had written every outcome: each re-analysis then writes a result that differs
            # from the stored one, so its evidence is written again (the same values: the condition must come
            # back), as after a real model change; an outcome equal to the stored one changes nothing
            conn.execute(
                text(
                    'update diagnoses set result = (result::jsonb || \'{"analysed_by": "an earlier model"}\')::json'
                    " where status = 'done'"
                )
            )
    cluster = _cluster(tree, url, blob_url, s3, workers)
    try:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
        env.update(PLANETSCOPE_DATABASE_URL=url, PYTHONPATH=str(tree))
        queued = subprocess.run(
            [sys.executable, "-m", "app.cli", "reanalyze", "--all"],
            cwd=tree,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        rows = [r for r in _wait_jobs(engine, 7200) if r.kind == "reanalysis"]
        span = (max(r.finished_at for r in rows) - min(r.created_at for r in rows)).total_seconds()
        runs = [(r.finished_at - r.started_at).total_seconds() for r in rows if r.started_at and r.finished_at]
        after = _conditions(engine)
        return {
            "tree": str(tree),
            "workers": workers,
            "queued": json.loads(queued.stdout.strip().splitlines()[-1])["queued"],
            "jobs": len(rows),
            "done": sum(r.status == "done" for r in rows),
            "attempts_max": max(r.attempts for r in rows),
            "jobs_per_s": len(rows) / span,
            "span_s": span,
            "run_s": {"p50": quantile(runs, 0.5), "p95": quantile(runs, 0.95), "max": max(runs)},
            "condition_unchanged": after == before,
            "model_change": model_change,
        }
    finally:
        cluster.close()
        engine.dispose()
        drop_database(url, via=pg_url)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=2000)
    parser.add_argument("--assets", type=int, default=2)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--clients", type=int, default=4)
    parser.add_argument("--ab", default=None, help="a commit to measure too, alternating with this tree")
    parser.add_argument("--json", default=None, help="write the figures to this file")
    parser.add_argument(
        "--same-outcomes",
        action="store_true",
        help="leave the stored outcomes as the seeding wrote them (a re-analysis under the same model: each "
        "outcome equals the stored one and changes no evidence); by default they are marked as an earlier "
        "model's, so that every re-analysis rewrites its record's evidence, as after a model change",
    )
    args = parser.parse_args()

    import numpy as np

    from benchmarks.machine import cpu_model
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TemplateCache, build_bank
    from model.physics.simulation import simulate
    from tests.support.postgres import postgres_server
    from tests.support.s3 import moto_server
    from tests.support.service import npy_bytes

    print(f"machine: {platform.platform()}, {cpu_model()}, {os.cpu_count()} logical cores", flush=True)
    trees = [("this tree", ROOT)]
    worktree = None
    if args.ab:
        worktree = Path(tempfile.mkdtemp(prefix="ps-ab-")) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree), args.ab], check=True)
        trees.append((args.ab, worktree))
    bank = build_bank(
        "paper-2mw",
        12.0,
        2000.0,
        fs_hz=5120.0,
        duration_s=template_duration(12.0),
        cache=TemplateCache(Path(tempfile.mkdtemp(prefix="ps-bank-"))),
    )
    clean = simulate("paper-2mw", speed_rpm=12.0, fs_hz=5120.0, duration_s=30.0).sensor_acceleration
    rms = float(np.sqrt(np.mean(clean**2)))
    records = [npy_bytes(clean + np.random.default_rng(seed).normal(0.0, 0.18 * rms, clean.size)) for seed in range(8)]
    results: list[dict[str, Any]] = []
    try:
        with postgres_server() as pg, moto_server() as s3:
            load = os.getloadavg()[0]
            seeded, blob_url, seeding = seed(pg, s3, bank, records, args)
            seeding["load_average_before"] = round(load, 2)
            print(json.dumps({"seeding": seeding}), flush=True)
            from sqlalchemy import create_engine

            engine = create_engine(seeded)
            before = _conditions(engine)
            engine.dispose()
            counted = {a: (c or {}).get("records") for a, c in before.items()}
            print(json.dumps({"conditions_rest_on": counted}), flush=True)
            for workers in args.workers:
                for label, tree in trees:
                    load = os.getloadavg()[0]
                    result = run_level(pg, seeded, blob_url, s3, tree, workers, before, not args.same_outcomes)
                    result.update(label=label, load_average_before=round(load, 2))
                    results.append(result)
                    print(json.dumps(result), flush=True)
    finally:
        if worktree is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(worktree)], check=False)
    print("\n| tree | worker nodes | jobs/s | run p50 / p95 [s] | condition after = before |")
    print("|---|---|---|---|---|")
    for r in results:
        print(
            f"| {r['label']} | {r['workers']} | {r['jobs_per_s']:.2f} | {r['run_s']['p50']:.3f} / "
            f"{r['run_s']['p95']:.3f} | {r['condition_unchanged']} |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"seeding": seeding, "levels": results}, indent=1))
    ok = all(r["done"] == r["jobs"] == r["queued"] and r["condition_unchanged"] for r in results)
    print("checks:", "every re-analysis done, every condition as before" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
