"""Several nodes: jobs per second and queue latency at 1, 2, 4 workers, and the scaling of bank builds.

    python -m benchmarks.distributed [--workers 1 2 4] [--posts 120] [--clients 8] [--banks 4]

For each worker count N it starts a throwaway PostgreSQL server (tests/support/postgres.py) and moto's S3
server on loopback (tests/support/s3.py) once, then per N a fresh database and bucket holding the warm bank
(paper-2mw, 12 rpm, 2000 kW, 5120 Hz), one ``planetscope serve`` and N ``planetscope worker`` processes
(PLANETSCOPE_QUEUE=procrastinate, one pool process each, empty data directories; tests/support/cluster.py).

- **Diagnoses**: ``--posts`` posts of one 30 s, 5120 Hz record at distinct ``measured_at`` (so each is its own
  diagnosis and job) from ``--clients`` threads. Reported: jobs/s (posts ÷ the span from the first job's
  creation to the last job's end, from the rows), queue latency (a job's ``started_at`` − ``created_at``:
  how long it waited for a worker) p50/p95/max, and the POST latency p50/p95.
- **Banks**: ``--banks`` distinct small banks (2 degrees, 2048 Hz) requested at once; the wall time until all
  are built, and the sum of their build times.

Every process shares the machine's cores with the load generator, PostgreSQL and moto: on a machine of C cores,
more than C workers cannot be faster, and the figures say how the queue behaves, not how a fleet of machines
scales. The machine and the load average are printed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_level(pg_url: str, s3: Any, bank: Any, record: bytes, workers: int, args: argparse.Namespace) -> dict:
    from sqlalchemy import create_engine, text

    from app.persistence.blobs import S3BlobStore, template_cache
    from tests.support.cluster import Cluster
    from tests.support.postgres import drop_database, fresh_database

    url = fresh_database(pg_url)
    bucket = s3.new_bucket()
    template_cache(S3BlobStore(bucket, "bench", client=s3.client())).store(bank)
    cluster = Cluster(Path(tempfile.mkdtemp(prefix="ps-dist-")), url, f"s3://{bucket}/bench", s3.env)
    engine = create_engine(url)
    try:
        cluster.start_server("api")
        for i in range(workers):
            cluster.start_worker(f"w{i + 1}")
        cluster.wait_ready()
        base = dt.datetime(2026, 3, 1, tzinfo=dt.UTC)

        def post(i: int) -> tuple[int, float, str]:
            at = (base + dt.timedelta(minutes=i)).isoformat().replace("+00:00", "Z")
            meta = {
                "asset_id": f"WTG-{i % 10:02d}",
                "measured_at": at,
                "fs_hz": 5120,
                "speed_rpm": 12,
                "power_kw": 2000,
            }
            started = time.perf_counter()
            answer = cluster.client.post(
                f"{cluster.url('api')}/v1/diagnoses",
                files={"record": ("r.npy", record)},
                data={"metadata": json.dumps(meta)},
            )
            return answer.status_code, time.perf_counter() - started, answer.json().get("job_id", "")

        for i in range(2 * workers):  # warm every worker (first touch of the bank)
            post(100000 + i)
        with ThreadPoolExecutor(args.clients) as pool:
            answers = list(pool.map(post, range(args.posts)))
        ids = [a[2] for a in answers if a[2]]
        if len(ids) < len(answers):
            codes = sorted(a[0] for a in answers if not a[2])
            raise RuntimeError(f"{len(answers) - len(ids)} posts were refused: {codes[:10]}\n{cluster.logs()[-3000:]}")
        deadline = time.monotonic() + 300
        with engine.connect() as conn:
            while True:
                found = conn.execute(
                    text("select status, created_at, started_at, finished_at, attempts from jobs where id = any(:ids)"),
                    {"ids": ids},
                ).all()
                if all(r.status in ("done", "failed") for r in found) or time.monotonic() > deadline:
                    break
                time.sleep(0.5)
                conn.rollback()
        span = (max(r.finished_at for r in found) - min(r.created_at for r in found)).total_seconds()
        waits = [(r.started_at - r.created_at).total_seconds() for r in found]
        latency = [a[1] for a in answers]

        # banks: distinct small ones at once
        bodies = [
            {"speed_rpm": 10.0 + 0.7 * k, "power_kw": 1000, "fs_hz": 2048, "degrees_percent": [0, 40]}
            for k in range(args.banks)
        ]
        started = time.perf_counter()
        with ThreadPoolExecutor(args.banks) as pool:
            built = list(pool.map(lambda b: cluster.client.post(f"{cluster.url('api')}/v1/templates", json=b), bodies))
        keys = [a.headers["Location"].rsplit("/", 1)[1] for a in built]
        with engine.connect() as conn:
            while True:
                done = conn.execute(
                    text("select build_seconds from template_sets where id = any(:k)"), {"k": keys}
                ).all()
                if len(done) == len(keys) or time.perf_counter() - started > 600:
                    break
                time.sleep(0.2)
                conn.rollback()
        banks_wall = time.perf_counter() - started
        return {
            "workers": workers,
            "posts": len(found),
            "statuses": sorted({a[0] for a in answers}),
            "done": sum(r.status == "done" for r in found),
            "attempts_max": max(r.attempts for r in found),
            "jobs_per_s": len(found) / span,
            "queue_latency_s": {"p50": quantile(waits, 0.5), "p95": quantile(waits, 0.95), "max": max(waits)},
            "post_latency_s": {"p50": quantile(latency, 0.5), "p95": quantile(latency, 0.95)},
            "banks": len(done),
            "banks_wall_s": banks_wall,
            "bank_build_s_sum": sum(r.build_seconds for r in done),
        }
    finally:
        cluster.close()
        engine.dispose()
        drop_database(url, via=pg_url)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--posts", type=int, default=120)
    parser.add_argument("--clients", type=int, default=8)
    parser.add_argument("--banks", type=int, default=4)
    args = parser.parse_args()

    from benchmarks.machine import cpu_model
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TemplateCache, build_bank
    from model.physics.simulation import simulate
    from tests.support.postgres import postgres_server
    from tests.support.s3 import moto_server
    from tests.support.service import npy_bytes

    print(f"machine: {platform.platform()}, {cpu_model()}, {os.cpu_count()} logical cores", flush=True)
    bank = build_bank(
        "paper-2mw",
        12.0,
        2000.0,
        fs_hz=5120.0,
        duration_s=template_duration(12.0),
        cache=TemplateCache(Path(tempfile.mkdtemp(prefix="ps-bank-"))),
    )
    record = npy_bytes(
        simulate("paper-2mw", speed_rpm=12.0, faults={1: 40.0}, fs_hz=5120.0, duration_s=30.0).sensor_acceleration
    )
    results = []
    with postgres_server() as pg, moto_server() as s3:
        for workers in args.workers:
            load = os.getloadavg()[0]
            result = run_level(pg, s3, bank, record, workers, args)
            result["load_average_before"] = round(load, 2)
            results.append(result)
            print(json.dumps(result), flush=True)
    print(
        "\n| workers | jobs/s | queue wait p50 / p95 / max [s] | POST p50 / p95 [s] | banks: wall [s] (sum of builds) |"
    )
    print("|---|---|---|---|---|")
    for r in results:
        q, p = r["queue_latency_s"], r["post_latency_s"]
        print(
            f"| {r['workers']} | {r['jobs_per_s']:.1f} | {q['p50']:.2f} / {q['p95']:.2f} / {q['max']:.2f} | "
            f"{p['p50']:.2f} / {p['p95']:.2f} | {r['banks_wall_s']:.1f} ({r['bank_build_s_sum']:.1f}) |"
        )
    ok = all(r["done"] == r["posts"] and r["attempts_max"] == 1 and r["banks"] == args.banks for r in results)
    print("checks:", "every job done once, every bank built" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
