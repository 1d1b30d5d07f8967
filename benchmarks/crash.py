"""Crash proof, repeated: SIGKILL a real server mid-burst, restart it, check nothing answered was lost.

    python benchmarks/crash.py [--rounds 5] [--posts 60] [--clients 6] [--seed 1]

The longer form of ``tests/test_crash.py`` (whose machinery it uses): it
builds the warm template bank (paper-2mw, 12 rpm, 2000 kW, 5120 Hz, 30 s)
into its own data directory, then for each round starts ``planetscope
serve`` on that same directory (2 workers, synchronous budget 0.5 s, no keys,
loopback), warms the workers, fires a burst of distinct f32le posts from
concurrent clients and kills the server's whole process group with SIGKILL
after a random number of answers (a different point of the pipeline each
round); a second server on the same directory must show every post answered
2xx (done, or its job run again to done), no content twice, the lost-answer
posts answered 200 with their stored diagnosis when posted again and the
others accepted once; after its graceful stop, ``PRAGMA integrity_check``
must be "ok" and every record file must hash to its name. The data
directory accumulates over the rounds, so later rounds also check the
earlier rounds' rows and files.

Prints one block per round and a summary; exits 1 on any failure.
Loopback only; bounded by ``--rounds`` and ``--posts``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import random
import shutil
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.machine import cpu_model
from tests.support.crash import crash_round, describe
from tests.support.process import Server

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="kill/restart rounds (default 5)")
    parser.add_argument("--posts", type=int, default=60, help="posts per round's burst (default 60)")
    parser.add_argument("--clients", type=int, default=6, help="concurrent clients of the burst (default 6)")
    parser.add_argument("--workers", type=int, default=2, help="PLANETSCOPE_WORKERS (default 2)")
    parser.add_argument("--sync-budget-s", type=float, default=0.5, help="PLANETSCOPE_SYNC_BUDGET_S (default 0.5)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the kill points (default 1)")
    parser.add_argument("--keep", action="store_true", help="keep the data directory and server logs")
    args = parser.parse_args()
    if args.posts < 4 or args.rounds < 1:
        parser.error("--posts must be at least 4 and --rounds at least 1")

    from benchmarks.warm import warm_setup

    rng = random.Random(args.seed)
    tmp = Path(tempfile.mkdtemp(prefix="planetscope-crash-"))
    data_dir = tmp / "data"
    started = time.perf_counter()
    samples, seconds = warm_setup(data_dir)
    print(f"setup: warm bank and a 40 % loose record in {seconds:.1f} s; data dir {data_dir}")
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"{dt.datetime.now(dt.UTC).isoformat(timespec='seconds')}; load average "
        f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    failed_rounds = []
    totals = {"sent": 0, "answered": 0, "lost": 0, "lost_stored": 0, "rerun": 0}
    try:
        for r in range(1, args.rounds + 1):
            kill_after = rng.randint(max(1, args.posts // 6), max(2, args.posts // 2))
            servers: list[Server] = []
            round_started = time.perf_counter()
            try:
                result = crash_round(
                    data_dir,
                    samples,
                    tmp,
                    posts=args.posts,
                    clients=args.clients,
                    kill_after=kill_after,
                    asset_id=f"WTG-CRASH-{r}",
                    start=(r - 1) * args.posts,
                    sync_budget_s=args.sync_budget_s,
                    workers=args.workers,
                    servers=servers,
                )
            except AssertionError as exc:  # a server that would not start, or died
                print(f"round {r}: ERROR {exc}")
                failed_rounds.append(r)
                continue
            finally:
                for server in servers:
                    server.close()
            b = result.burst
            sent = len(b.posts) - len(b.unsent)
            rerun = sum(1 for n in result.attempts.values() if n >= 2)
            present = "ok" if not (result.failures["present"] or result.failures["done"]) else "FAIL"
            unique = "ok" if not (result.failures["unique"] or result.failures["final"]) else "FAIL"
            repost = "ok" if not result.failures["repost"] else "FAIL"
            integrity = "ok" if not result.failures["integrity"] else "FAIL"
            print(
                f"round {r}: kill after {kill_after} answers | posts sent {sent}/{len(b.posts)} | answered 2xx "
                f"{len(b.answered)} {b.statuses} | lost answers {len(b.lost)}, of which stored "
                f"{result.repost.stored_before if result.repost else '?'} | jobs run again {rerun} | "
                f"all-2xx-present {present} | unique {unique} | repost {repost} | "
                f"integrity {result.integrity.integrity_check if result.integrity else '?'} ({integrity}) | "
                f"{time.perf_counter() - round_started:.1f} s"
            )
            print("  " + describe(result).replace("\n", "\n  "))
            totals["sent"] += sent
            totals["answered"] += len(b.answered)
            totals["lost"] += len(b.lost)
            totals["lost_stored"] += result.repost.stored_before if result.repost else 0
            totals["rerun"] += rerun
            if not result.ok:
                failed_rounds.append(r)
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    print(
        f"summary: {args.rounds} rounds, {totals['sent']} posts sent, {totals['answered']} answered 2xx before "
        f"a kill, {totals['lost']} lost answers ({totals['lost_stored']} of them stored), {totals['rerun']} jobs "
        f"run again; {'FAILED rounds ' + str(failed_rounds) if failed_rounds else 'every check passed'}; "
        f"{time.perf_counter() - started:.0f} s"
    )
    return 1 if failed_rounds else 0


if __name__ == "__main__":
    sys.exit(main())
