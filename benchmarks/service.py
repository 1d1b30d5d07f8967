"""Benchmark of a diagnosis over HTTP.

    python benchmarks/service.py [--count 60] [--concurrency 1 4 8] [--cold] [--cold-only] [--reserved N]

Starts a real ``planetscope serve`` process on a free loopback port with
warm template banks (paper-2mw, 12 rpm, 5120 Hz, the four powers a record
posted without its power is matched at, built first into the benchmark's
own data directory), then posts distinct 30 s, 5120 Hz
``f32le`` records (a 40 % loose simulation plus a different tiny offset per
post, so each is new content) and reads the latency of each answer, at each
concurrency. With ``--cold`` it also times the first post of an operating
point without a bank (the template build inside the synchronous budget):
once without the power (13.3 rpm: the record is matched at four powers, so
four banks are built one after the other) and once with ``power_kw`` given
(14.5 rpm, one bank); each is timed to its answer and, when that is a 202,
polled to the diagnosis being done. ``--cold-only`` starts the service with
no bank and runs only those two posts; ``--reserved N`` sets
``PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS`` (template members may use only the
workers not reserved for diagnoses). Loopback only; bounded by ``--count``.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


async def run_level(base: str, records: list[bytes], concurrency: int, start_hour: int) -> dict:
    import httpx

    latencies: list[float] = []
    statuses: list[int] = []
    queue: asyncio.Queue = asyncio.Queue()
    for i, data in enumerate(records):
        queue.put_nowait((i, data))

    async def client_loop(client: httpx.AsyncClient) -> None:
        while True:
            try:
                i, data = queue.get_nowait()
            except asyncio.QueueEmpty:
                return
            meta = {
                "asset_id": f"WTG-{i % 10:02d}",
                "fs_hz": 5120,
                "speed_rpm": 12,
                "measured_at": (
                    dt.datetime(2026, 1, 1, tzinfo=dt.UTC) + dt.timedelta(hours=start_hour + i)
                ).isoformat(),
            }
            t = time.perf_counter()
            answer = await client.post(
                f"{base}/v1/diagnoses",
                files={"record": ("r.f32le", data)},
                data={"metadata": json.dumps(meta)},
                timeout=120,
            )
            latencies.append(time.perf_counter() - t)
            statuses.append(answer.status_code)

    async with httpx.AsyncClient() as client:
        started = time.perf_counter()
        await asyncio.gather(*[client_loop(client) for _ in range(concurrency)])
        wall = time.perf_counter() - started
    return {
        "concurrency": concurrency,
        "count": len(records),
        "wall_s": wall,
        "throughput_per_s": len(records) / wall,
        "p50_ms": 1e3 * percentile(latencies, 50),
        "p95_ms": 1e3 * percentile(latencies, 95),
        "p99_ms": 1e3 * percentile(latencies, 99),
        "max_ms": 1e3 * max(latencies),
        "statuses": sorted(set(statuses)),
    }


def cold_post(base: str, y: np.ndarray, speed_rpm: float, power_kw: float | None) -> dict:
    """Post a record at an operating point without a bank: the time to the answer and, after a 202, to done."""
    import httpx

    meta = {"asset_id": "WTG-COLD", "fs_hz": 5120, "speed_rpm": speed_rpm, "measured_at": "2026-06-01T00:00:00Z"}
    if power_kw is not None:
        meta["power_kw"] = power_kw
    t = time.perf_counter()
    answer = httpx.post(
        f"{base}/v1/diagnoses",
        files={"record": ("r.f32le", y.astype("<f4").tobytes())},
        data={"metadata": json.dumps(meta)},
        timeout=120,
    )
    out = {
        "speed_rpm": speed_rpm,
        "power_kw": power_kw,
        "cold_post_s": time.perf_counter() - t,
        "status": answer.status_code,
    }
    if answer.status_code == 202:
        location = base + answer.headers["Location"]
        while time.perf_counter() - t < 600:
            state = httpx.get(location, timeout=30).json().get("status")
            if state != "pending":
                out.update({"done_s": time.perf_counter() - t, "final_status": state})
                break
            time.sleep(0.2)
    else:
        out["done_s"] = out["cold_post_s"]
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=60, help="posts per concurrency level")
    parser.add_argument("--concurrency", type=int, nargs="+", default=[1, 4, 8])
    parser.add_argument("--workers", type=int, default=None, help="PLANETSCOPE_WORKERS (default: cores)")
    parser.add_argument("--cold", action="store_true", help="also time a post that builds its bank")
    parser.add_argument("--cold-only", action="store_true", help="no warm bank, no warm levels: only the cold posts")
    parser.add_argument("--reserved", type=int, default=None, help="PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS")
    args = parser.parse_args()
    import httpx

    from benchmarks.machine import cpu_model
    from benchmarks.warm import loose_record, warm_setup

    tmp = Path(tempfile.mkdtemp(prefix="planetscope-bench-"))
    data_dir = tmp / "data"
    if args.cold_only:
        args.cold, args.concurrency = True, []
        x = np.zeros(1)
    else:
        x, _ = warm_setup(data_dir)
    cold_records = [
        (13.3, None, loose_record(40.0, speed_rpm=13.3)),
        (14.5, 2000.0, loose_record(40.0, speed_rpm=14.5)),
    ]
    total = args.count * len(args.concurrency)
    records = [(x + 1e-7 * (i + 1)).astype("<f4").tobytes() for i in range(total)]
    port = free_port()
    env = {**os.environ, "PLANETSCOPE_DATA_DIR": str(data_dir), "PLANETSCOPE_LOG_LEVEL": "WARNING"}
    env.pop("PLANETSCOPE_API_KEYS_FILE", None)
    if args.workers:
        env["PLANETSCOPE_WORKERS"] = str(args.workers)
    if args.reserved is not None:
        env["PLANETSCOPE_RESERVED_DIAGNOSIS_WORKERS"] = str(args.reserved)
    server = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    results = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{base}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        else:
            raise SystemExit("the service did not become ready")
        if not args.cold_only:
            # one post per worker first: each worker parses the bank once
            asyncio.run(
                run_level(base, [(x + 1e-3).astype("<f4").tobytes(), (x + 2e-3).astype("<f4").tobytes()], 2, 100000)
            )
        offset = 0
        for level in args.concurrency:
            result = asyncio.run(run_level(base, records[offset : offset + args.count], level, offset))
            offset += args.count
            results.append(result)
            print(json.dumps(result))
        if args.cold:
            for speed, power, y in cold_records:
                cold = cold_post(base, y, speed, power)
                print(json.dumps(cold))
                results.append(cold)
    finally:
        server.terminate()
        server.wait(timeout=60)
        shutil.rmtree(tmp, ignore_errors=True)
    print(
        json.dumps(
            {
                "machine": f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} "
                f"{platform.release()}, Python {platform.python_version()}",
                "date": dt.date.today().isoformat(),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
