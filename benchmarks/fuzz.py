"""The long fuzz of the HTTP contract (issue "Reliability and security, proven").

    python -m benchmarks.fuzz [--examples 500] [--seed N] [--workers 1] [--phases examples,coverage,fuzzing,stateful]
                              [--min-cases 10000]

The bounded version runs in CI as ``tests/test_fuzz_openapi.py``; this is the
same setup with many more examples. It builds the warm template bank
(paper-2mw, 12 rpm, 2000 kW, 5120 Hz, 30 s) into its own temporary data
directory, starts a real ``planetscope serve`` on a free loopback port (2
workers, sync budget 0, simulations of at most 2 s, one key with
ingest/read/simulate on every asset, a rate limit the fuzzer cannot reach),
posts one record and one short simulation so that path parameters can name
real resources, then runs the schemathesis CLI (``schemathesis run
openapi/openapi.json``, in this process) over every operation of the COMMITTED
OpenAPI document with these checks:

- ``not_a_server_error``: no 5xx ever;
- ``status_code_conformance``, ``content_type_conformance``,
  ``response_schema_conformance``: every answer as documented;
- ``problem_document`` (``tests/test_fuzz_openapi.py``): every 4xx/5xx is an
  RFC 9457 problem document (``application/problem+json`` with type, title,
  status, detail).

It prints schemathesis' own report (each failure with a curl line to
reproduce it), then a summary: operations, requests sent by operation and
status, failures by check, and the server's unhandled errors from its log.
The exit status is 0 only when no check failed.
"""

from __future__ import annotations

import argparse
import collections
import json
import random
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks import warm

ROOT = Path(__file__).resolve().parent.parent
OPENAPI = ROOT / "openapi" / "openapi.json"
CHECKS = (
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
    "problem_document",
)


def build_data_dir(data_dir: Path) -> float:
    """The warm template bank in ``data_dir / "templates"``; seconds taken."""
    started = time.perf_counter()
    warm.warm_bank(data_dir)
    return time.perf_counter() - started


def loose_record() -> bytes:
    """30 s at 12 rpm, 5120 Hz of a 40 % loose planet bearing, as raw float32 (the CI test's ``f32le_loose``)."""
    return warm.loose_record().astype("<f4").tobytes()


class Tally:
    """Requests sent, by operation and status (schemathesis ``after_call`` hook; workers may be threads)."""

    def __init__(self) -> None:
        self.by_operation: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
        self._lock = threading.Lock()

    def add(self, operation: str, status: int) -> None:
        with self._lock:
            self.by_operation[operation][status] += 1


def register_hooks(fuzz_test: Any, ids: dict[str, list[str]], tally: Tally) -> None:
    """Global schemathesis hooks and the custom check, for the CLI run in this process."""
    import schemathesis

    schemathesis.check(fuzz_test.problem_document)
    fuzz_test.SEEDED.clear()
    fuzz_test.SEEDED.update(ids)
    schemathesis.hook(fuzz_test.flatmap_path_parameters)

    @schemathesis.hook
    def after_call(context: Any, case: Any, response: Any) -> None:
        tally.add(f"{case.operation.method.upper()} {case.operation.path}", response.status_code)


def run_schemathesis(args: argparse.Namespace, base_url: str, key: str, work: Path) -> tuple[int, dict[str, Any]]:
    """``schemathesis run`` in this process; (its exit code, its JSON report)."""
    import schemathesis.cli

    report = work / "schemathesis-report.json"
    argv = [
        "run",
        str(OPENAPI),
        "--url",
        base_url,
        "-H",
        f"Authorization: Bearer {key}",
        "--max-examples",
        str(args.examples),
        "--seed",
        str(args.seed),
        "--workers",
        str(args.workers),
        "--checks",
        ",".join(CHECKS),
        "--generation-with-security-parameters",
        "false",
        "--generation-database",
        "none",
        "--suppress-health-check",
        "all",
        "--request-timeout",
        "60",
        "--report",
        "json",
        "--report-json-path",
        str(report),
        "--report-dir",
        str(work),
    ]
    if not args.stop_on_failure:
        argv.append("--continue-on-failure")  # keep fuzzing an operation after its first failure
    if args.phases:
        argv += ["--phases", args.phases]
    if args.max_time:
        argv += ["--max-time", str(args.max_time)]
    try:
        schemathesis.cli.schemathesis.main(args=argv, prog_name="schemathesis", standalone_mode=False)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0) if not isinstance(exc.code, str) else 1
    doc = json.loads(report.read_text()) if report.exists() else {}
    return code, doc


def unhandled_errors(log_text: str) -> collections.Counter:
    """The last line of each unhandled exception in the service's JSON log, counted."""
    found: collections.Counter = collections.Counter()
    for line in log_text.splitlines():
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and entry.get("message") == "unhandled error":
            trace = str(entry.get("exception") or "").strip().splitlines()
            where = [t.strip() for t in trace if t.strip().startswith('File "') and str(ROOT) in t]
            found[(trace[-1] if trace else "?") + (f"  [{where[-1]}]" if where else "")] += 1
    return found


def print_summary(
    args: argparse.Namespace,
    code: int,
    report: dict[str, Any],
    tally: Tally,
    errors: collections.Counter,
    seconds: float,
) -> bool:
    operations = report.get("operations", {})
    cases = report.get("test_cases", {})
    failures = report.get("failures", [])
    print("\n" + "=" * 30 + " planetscope fuzz summary " + "=" * 30)
    print(
        f"schema: {OPENAPI.relative_to(ROOT)} (committed); seed {args.seed}; --examples {args.examples}; "
        f"{seconds:.0f} s"
    )
    print(
        f"operations: {operations.get('tested', '?')} tested of {operations.get('total', '?')}"
        f" (errored {operations.get('errored', 0)}, skipped {operations.get('skipped', 0)})"
    )
    phases = report.get("phases", {})
    if phases:
        print("phases: " + ", ".join(f"{name} {p.get('status')}" for name, p in phases.items()))
    sent = sum(sum(c.values()) for c in tally.by_operation.values())
    print(
        f"examples: {cases.get('generated', '?')} test cases generated, {sent} requests sent, "
        f"{cases.get('with_failures', 0)} with failures ({cases.get('unique_failures', 0)} unique)"
    )
    width = max((len(op) for op in tally.by_operation), default=10)
    for op in sorted(tally.by_operation, key=lambda o: (o.split(" ", 1)[1], o)):
        statuses = tally.by_operation[op]
        print(
            f"  {op:<{width}}  {sum(statuses.values()):>6}  "
            + " ".join(f"{s}x{n}" for s, n in sorted(statuses.items()))
        )
    if failures:
        print("failures by check:")
        for f in failures:
            print(f"  {f.get('code')} {f.get('title')}: {f.get('count')} [{', '.join(f.get('operations', []))}]")
    else:
        print("failures by check: none")
    for e in report.get("errors", []) or []:
        print(f"  error: {json.dumps(e)[:300]}")
    if errors:
        print("unhandled errors in the service's log:")
        for text, n in errors.most_common():
            print(f"  {n} x {text}")
    server_errors = sum(n for c in tally.by_operation.values() for s, n in c.items() if s >= 500)
    print(f"5xx answers: {server_errors}; requests: {sent} (at least {args.min_cases} wanted)")
    ok = (
        code == 0
        and not failures
        and not (report.get("errors") or [])
        and bool(report)
        and server_errors == 0
        and sent >= args.min_cases
    )
    print("result: " + ("PASS" if ok else f"FAIL (schemathesis exit code {code})"))
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--examples", type=int, default=500, help="max examples per operation (default 500)")
    parser.add_argument("--seed", type=int, default=None, help="schemathesis seed (default: random, printed)")
    parser.add_argument("--workers", type=int, default=1, help="concurrent schemathesis workers (default 1)")
    parser.add_argument("--phases", default=None, help="schemathesis phases (default: all)")
    parser.add_argument("--max-time", type=int, default=None, help="time budget of the schemathesis run [s]")
    parser.add_argument(
        "--stop-on-failure", action="store_true", help="stop fuzzing an operation at its first failure (default: go on)"
    )
    parser.add_argument("--keep", action="store_true", help="keep the data directory and the service log")
    parser.add_argument(
        "--min-cases",
        type=int,
        default=10_000,
        help="fail unless at least this many requests were sent (default 10000)",
    )
    args = parser.parse_args(argv)
    if args.seed is None:
        args.seed = random.randrange(2**31)

    import tests.app.test_fuzz_openapi as fuzz_test  # the property, the service and the seeding of the CI test
    from app.access.keys import KeyStore

    started = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="planetscope-fuzz-"))
    print(f"building the warm template bank in {work / 'data'} ...", flush=True)
    print(f"  {build_data_dir(work / 'data'):.1f} s", flush=True)
    record = loose_record()
    key = KeyStore(work / "keys.json").create("fuzz", ["ingest", "read", "simulate"], ["*"])
    service = fuzz_test.Service(fuzz_test.service_env(work / "data", work / "keys.json"), key, work / "serve.log")
    try:
        service.wait_ready()
        ids = fuzz_test.seed(service, record)
        print(f"service {service.base_url} ready; seeded ids: {json.dumps(ids)}", flush=True)
        tally = Tally()
        register_hooks(fuzz_test, ids, tally)
        code, report = run_schemathesis(args, service.base_url, key, work)
        # the service must still answer after the run
        alive = service.session.get(f"{service.base_url}/readyz", timeout=10).status_code
        if alive != 200:
            print(f"after the run /readyz answers {alive}")
            code = code or 1
        log_text = service.log_path.read_text(errors="replace")
    finally:
        service.stop()
    ok = print_summary(args, code, report, tally, unhandled_errors(log_text), time.perf_counter() - started)
    if args.keep:
        print(f"kept {work} (serve.log, schemathesis-report.json)")
    else:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
