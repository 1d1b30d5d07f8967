"""The load figure: diagnoses per second and latency of a real server under concurrent clients.

    python benchmarks/load.py [--posts 200] [--concurrency 4 8 16] [--workers N] [--profile]

Builds the warm template banks (paper-2mw, 12 rpm, 5120 Hz, 30 s, at the four
powers a record without its power is matched at) into its own data directory,
starts ``planetscope serve`` on a free loopback port (no keys,
``PLANETSCOPE_LOG_LEVEL=WARNING``, the default synchronous budget and worker
count unless ``--workers``), warms each worker with a couple of posts, then
for each concurrency C posts ``--posts`` distinct 30 s, 5120 Hz f32le records
(a 40 % loose simulation plus a different tiny offset each) from C concurrent
httpx clients (asyncio) and times every answer.
Ten assets are measured at the same instants, so the listing afterwards also
crosses pages inside runs of equal ``measured_at``.

Checks: every post answered 2xx, and every one stored exactly once (all
diagnoses listed with cursor pagination: the ids and sha256s answered are
the ids and sha256s listed, no sha256 twice). Prints per concurrency the
throughput (diagnoses/s), latency p50/p95/p99/max and status counts, against
the issue's goal (>= 20 diagnoses/s with p95 <= 1 s), and the machine. The
load generator runs on the same machine as the server and takes some of its
CPU; other work on the machine makes the figures noisy (the load average is
printed). Without keys every client shares one rate bucket
(``PLANETSCOPE_RATE_LIMIT_PER_MINUTE``, default 6000/min, burst 200): a
level faster than 100 posts/s would see 429s, which count as failures; the
reads afterwards wait out ``Retry-After``.

``--profile`` adds, per level, where the time went: the server's own view of
the POST (``planetscope_http_request_duration_seconds`` from /metrics, mean
and bucket quantiles) and the CPU seconds per diagnosis of the server's main
process, of its worker processes and of this client (from /proc), against
the cores x wall seconds there were. Exits 1 when a check fails (the goal
is reported, not enforced).
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import datetime as dt
import hashlib
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.machine import cpu_model
from tests.support.crash import call, server_env
from tests.support.process import Server

ROOT = Path(__file__).resolve().parent.parent

GOAL_PER_S = 20.0
GOAL_P95_S = 1.0
ASSETS = 10
BASE_TIME = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
ROUTE = "/v1/diagnoses"
CLK_TCK = os.sysconf("SC_CLK_TCK")


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


class Item:
    __slots__ = ("index", "asset_id", "measured_at", "data", "sha256", "status", "latency_s", "diagnosis_id", "error")

    def __init__(self, index: int, samples: np.ndarray):
        self.index = index
        self.asset_id = f"LOAD-{index % ASSETS:02d}"
        at = BASE_TIME + dt.timedelta(minutes=10 * (index // ASSETS))
        self.measured_at = at.isoformat().replace("+00:00", "Z")
        self.data = (samples + 1e-7 * (index + 1)).astype("<f4").tobytes()
        self.sha256 = hashlib.sha256(self.data).hexdigest()
        self.status: int | None = None
        self.latency_s = float("nan")
        self.diagnosis_id: str | None = None
        self.error: str | None = None


async def post_all(base_url: str, items: list[Item], concurrency: int) -> float:
    """Post ``items`` from ``concurrency`` clients; the wall seconds."""
    import httpx

    queue: collections.deque = collections.deque(items)

    async def client_loop(client: httpx.AsyncClient) -> None:
        while queue:
            item = queue.popleft()
            meta = {"asset_id": item.asset_id, "measured_at": item.measured_at, "fs_hz": 5120, "speed_rpm": 12}
            started = time.perf_counter()
            try:
                answer = await client.post(
                    f"{base_url}/v1/diagnoses",
                    files={"record": (f"r{item.index}.f32le", item.data)},
                    data={"metadata": json.dumps(meta)},
                )
            except httpx.HTTPError as exc:
                item.latency_s = time.perf_counter() - started
                item.error = f"{type(exc).__name__}: {exc}"
                continue
            item.latency_s = time.perf_counter() - started
            item.status = answer.status_code
            body = answer.json() if answer.headers.get("content-type", "").endswith("json") else {}
            item.diagnosis_id = body.get("id") if answer.status_code in (200, 201) else body.get("diagnosis_id")
            if answer.status_code in (200, 201) and body.get("record", {}).get("sha256") != item.sha256:
                item.error = f"answered sha256 {body.get('record', {}).get('sha256')} for {item.sha256}"
            elif not 200 <= answer.status_code < 300:
                item.error = answer.text[:300]

    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(timeout=120, limits=limits) as client:
        started = time.perf_counter()
        await asyncio.gather(*[client_loop(client) for _ in range(concurrency)])
        return time.perf_counter() - started


# ---------------------------------------------------------------- profile helpers
def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (0 if it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rfind(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def group_cpu(server: Server) -> dict[str, float]:
    """CPU seconds of the server's main process and of its children (the worker pool, the resource tracker)."""
    main = cpu_seconds(server.proc.pid)
    children = sum(cpu_seconds(pid) for pid in server.worker_pids())
    return {"main": main, "workers": children}


def scrape(client: Any, base_url: str) -> dict[str, Any]:
    """The POST route's latency histogram: {"sum", "count", "buckets": {le: cumulative count}}."""
    text = client.get(f"{base_url}/metrics", timeout=30).text
    out: dict[str, Any] = {"sum": 0.0, "count": 0.0, "buckets": {}}
    for line in text.splitlines():
        if (
            not line.startswith("planetscope_http_request_duration_seconds")
            or f'route="{ROUTE}"' not in line
            or 'method="POST"' not in line
        ):
            continue
        name, value = line.rsplit(" ", 1)
        if name.startswith("planetscope_http_request_duration_seconds_bucket"):
            le = name.split('le="', 1)[1].split('"', 1)[0]
            out["buckets"][float("inf") if le == "+Inf" else float(le)] = float(value)
        elif name.startswith("planetscope_http_request_duration_seconds_sum"):
            out["sum"] = float(value)
        elif name.startswith("planetscope_http_request_duration_seconds_count"):
            out["count"] = float(value)
    return out


def histogram_quantile(before: dict, after: dict, q: float) -> float:
    """Prometheus-style quantile (linear inside the bucket) of the observations between two scrapes."""
    bounds = sorted(after["buckets"])
    counts = [after["buckets"][b] - before["buckets"].get(b, 0.0) for b in bounds]
    total = counts[-1] if counts else 0.0
    if total <= 0:
        return float("nan")
    rank = q * total
    lower, below = 0.0, 0.0
    for bound, cumulative in zip(bounds, counts, strict=True):
        if cumulative >= rank:
            if bound == float("inf"):
                return lower
            inside = cumulative - below
            return lower + (bound - lower) * ((rank - below) / inside if inside else 1.0)
        lower, below = bound, cumulative
    return lower


# ---------------------------------------------------------------- checks
def list_all(client: Any, base_url: str, limit: int = 100) -> tuple[list[dict], int]:
    """Every diagnosis, following next_cursor; (items, pages)."""
    items: list[dict] = []
    cursor, pages = None, 0
    while True:
        params: dict[str, Any] = {"limit": limit}
        if cursor:
            params["cursor"] = cursor
        answer = call(client, "GET", f"{base_url}/v1/diagnoses", params=params)
        answer.raise_for_status()
        page = answer.json()
        pages += 1
        items.extend(page["items"])
        cursor = page["next_cursor"]
        if not cursor:
            return items, pages


def wait_done(client: Any, base_url: str, ids: list[str], timeout_s: float = 300.0) -> list[str]:
    """The ids (of 202 answers) still not done after ``timeout_s``."""
    waiting = set(ids)
    deadline = time.monotonic() + timeout_s
    while waiting and time.monotonic() < deadline:
        for diagnosis_id in sorted(waiting):
            if call(client, "GET", f"{base_url}/v1/diagnoses/{diagnosis_id}").json().get("status") != "pending":
                waiting.discard(diagnosis_id)
        if waiting:
            time.sleep(0.5)
    return sorted(waiting)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--posts", type=int, default=200, help="posts per concurrency level (default 200)")
    parser.add_argument("--concurrency", type=int, nargs="+", default=[4, 8, 16], help="clients (default 4 8 16)")
    parser.add_argument("--workers", type=int, default=None, help="PLANETSCOPE_WORKERS (default: the core count)")
    parser.add_argument("--profile", action="store_true", help="where the time goes: server metrics and CPU split")
    parser.add_argument("--keep", action="store_true", help="keep the data directory and the server log")
    args = parser.parse_args()
    if args.posts < 1 or min(args.concurrency) < 1:
        parser.error("--posts and --concurrency must be positive")
    tmp = Path(tempfile.mkdtemp(prefix="planetscope-load-"))
    try:
        return run(args, tmp)
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


def run(args: argparse.Namespace, tmp: Path) -> int:
    import httpx

    from benchmarks.warm import warm_setup

    workers = args.workers or os.cpu_count() or 1
    data_dir = tmp / "data"
    samples, seconds = warm_setup(data_dir)
    print(f"setup: warm bank and a 40 % loose 30 s record in {seconds:.1f} s")
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}; date {dt.datetime.now(dt.UTC).isoformat(timespec='seconds')}"
        f"; load average before {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    print(
        f"server: {workers} workers, sync budget 20 s (default), loopback, no keys, log level WARNING; "
        f"{args.posts} posts per level of 30 s x 5120 Hz f32le ({len(samples) * 4 / 2**20:.2f} MiB each)"
    )
    env = server_env(data_dir, workers=workers, sync_budget_s=20.0, log_level="WARNING")
    server = Server(env, tmp / "serve.log")
    failures: list[str] = []
    answered: dict[str, str] = {}  # diagnosis id -> sha256, of every 2xx answer
    accepted: list[str] = []  # diagnosis ids answered 202 (done later, in a job)
    rows = []
    try:
        with httpx.Client() as client:
            print(f"server ready in {server.wait_ready(client):.1f} s")
            base = server.base_url
            # warm-up: a couple of posts per worker, as many at once as there are workers
            warm = [Item(1_000_000 + k, samples) for k in range(2 * workers)]
            for k, item in enumerate(warm):
                item.asset_id = "LOAD-WARM"
                item.measured_at = (BASE_TIME - dt.timedelta(minutes=k + 1)).isoformat().replace("+00:00", "Z")
            wall = asyncio.run(post_all(base, warm, workers))
            print(
                f"warm-up: {len(warm)} posts in {wall:.1f} s, statuses "
                f"{dict(collections.Counter(str(i.status) for i in warm))}"
            )
            next_index = 0
            for level in args.concurrency:
                items = [Item(next_index + k, samples) for k in range(args.posts)]
                next_index += args.posts
                before = scrape(client, base) if args.profile else None
                cpu_before = group_cpu(server) if args.profile else None
                client_cpu = time.process_time()
                wall = asyncio.run(post_all(base, items, level))
                client_cpu = time.process_time() - client_cpu
                for item in warm + items:
                    if item.status is not None and 200 <= item.status < 300 and item.diagnosis_id:
                        answered[item.diagnosis_id] = item.sha256
                        if item.status == 202:
                            accepted.append(item.diagnosis_id)
                    if item.error:
                        failures.append(f"c={level} post {item.index}: {item.status} {item.error}")
                warm = []
                latencies = [i.latency_s for i in items if i.status is not None]
                statuses = dict(sorted(collections.Counter(str(i.status) for i in items).items()))
                done = sum(1 for i in items if i.status == 201)
                row = {
                    "concurrency": level,
                    "posts": len(items),
                    "wall_s": round(wall, 2),
                    "diagnoses_per_s": round(done / wall, 2),
                    "answers_per_s": round(len(latencies) / wall, 2),
                    "p50_ms": round(1e3 * percentile(latencies, 50), 1),
                    "p95_ms": round(1e3 * percentile(latencies, 95), 1),
                    "p99_ms": round(1e3 * percentile(latencies, 99), 1),
                    "max_ms": round(1e3 * max(latencies, default=float("nan")), 1),
                    "statuses": statuses,
                }
                row["goal_met"] = row["diagnoses_per_s"] >= GOAL_PER_S and row["p95_ms"] <= 1e3 * GOAL_P95_S
                rows.append(row)
                print(
                    f"c={level:>3}: {done}/{len(items)} diagnoses in {wall:.1f} s = {row['diagnoses_per_s']:.2f} "
                    f"diagnoses/s; latency p50 {row['p50_ms']:.0f} ms, p95 {row['p95_ms']:.0f} ms, p99 "
                    f"{row['p99_ms']:.0f} ms, max {row['max_ms']:.0f} ms; statuses {statuses}; goal (>= "
                    f"{GOAL_PER_S:g}/s, p95 <= {GOAL_P95_S:g} s) {'met' if row['goal_met'] else 'NOT met'}"
                )
                if args.profile:
                    after = scrape(client, base)
                    cpu_after = group_cpu(server)
                    n = after["count"] - before["count"]
                    mean = (after["sum"] - before["sum"]) / n if n else float("nan")
                    main_cpu = cpu_after["main"] - cpu_before["main"]
                    worker_cpu = cpu_after["workers"] - cpu_before["workers"]
                    available = (os.cpu_count() or 1) * wall
                    per = max(done, 1)
                    row["profile"] = {
                        "server_mean_ms": round(1e3 * mean, 1),
                        "server_p50_ms": round(1e3 * histogram_quantile(before, after, 0.5), 1),
                        "server_p95_ms": round(1e3 * histogram_quantile(before, after, 0.95), 1),
                        "cpu_ms_per_diagnosis": {
                            "server_main": round(1e3 * main_cpu / per, 1),
                            "workers": round(1e3 * worker_cpu / per, 1),
                            "client": round(1e3 * client_cpu / per, 1),
                        },
                        "cpu_used_of_available": round((main_cpu + worker_cpu + client_cpu) / available, 2),
                    }
                    p = row["profile"]
                    c = p["cpu_ms_per_diagnosis"]
                    print(
                        f"       profile: server-side POST {p['server_mean_ms']:.0f} ms mean, p50 ~"
                        f"{p['server_p50_ms']:.0f} ms, p95 ~{p['server_p95_ms']:.0f} ms (histogram buckets); "
                        f"CPU per diagnosis: server main process {c['server_main']:.0f} ms, workers "
                        f"{c['workers']:.0f} ms, load client {c['client']:.0f} ms; "
                        f"{100 * p['cpu_used_of_available']:.0f} % of {os.cpu_count()} cores x wall used"
                    )
            still = wait_done(client, base, accepted)  # the 202s, if any, until done
            failures += [f"diagnosis {d} still pending" for d in still]
            listed, pages = list_all(client, base)
    finally:
        code = server.terminate()
        server.close()
        if code != 0:
            failures.append(f"the server exited {code} on SIGTERM")
    by_sha = collections.Counter(item["record"]["sha256"] for item in listed)
    listed_ids = {item["id"]: item["record"]["sha256"] for item in listed}
    twice = [sha for sha, n in by_sha.items() if n > 1]
    failures += [f"sha256 {sha[:12]} stored {by_sha[sha]} times" for sha in twice]
    if set(listed_ids) != set(answered):
        failures.append(
            f"listed {len(listed_ids)} ids, answered {len(answered)}: "
            f"{len(set(answered) - set(listed_ids))} answered ids not listed, "
            f"{len(set(listed_ids) - set(answered))} listed ids never answered"
        )
    failures += [
        f"{d}: listed sha256 {listed_ids[d][:12]}, answered for {sha[:12]}"
        for d, sha in answered.items()
        if d in listed_ids and listed_ids[d] != sha
    ]
    expected = args.posts * len(args.concurrency) + 2 * workers
    if len(answered) != expected:
        failures.append(f"{len(answered)} posts answered 2xx of {expected}")
    print(
        f"stored exactly once: {len(listed)} diagnoses listed over {pages} pages of 100, {len(answered)} answered "
        f"2xx, {len(twice)} sha256 twice -> {'ok' if not failures else 'FAIL'}"
    )
    print(f"load average after {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        json.dumps(
            {
                "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version()},
                "date": dt.date.today().isoformat(),
                "workers": workers,
                "levels": rows,
            }
        )
    )
    for failure in failures[:50]:
        print(f"FAIL {failure}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
