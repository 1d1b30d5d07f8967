"""A webhook receiver for the tests: a real HTTP server process on loopback that logs every request it gets.

``python -m tests.support.receiver --port P --log FILE [--status 204]``: each POST is appended to FILE as one
JSON line (``headers``, ``body`` as text, ``status`` it answered, ``at``). ``GET /status/<code>`` sets the status
later POSTs are answered with (503: the receiver is "down" but alive); ``GET /ready`` answers 200.

:class:`Receiver` starts one as its own process (``start``/``stop`` model a receiver that is down and back) and
reads what it got.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import httpx

from tests.support import PROJECT_ROOT
from tests.support.service import free_port


def serve(port: int, log: Path, status: int) -> None:
    lock = threading.Lock()
    answer = {"status": status}

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            if self.path.startswith("/status/"):
                answer["status"] = int(self.path.rsplit("/", 1)[1])
            self.send_response(200)
            self.send_header("content-length", "0")
            self.end_headers()

        def do_POST(self) -> None:  # noqa: N802
            body = self.rfile.read(int(self.headers.get("content-length") or 0))
            code = answer["status"]
            entry = {
                "path": self.path,
                "headers": {k.lower(): v for k, v in self.headers.items()},
                "body": body.decode(),
                "status": code,
                "at": time.time(),
            }
            with lock, open(log, "a") as f:
                f.write(json.dumps(entry) + "\n")
            self.send_response(code)
            self.send_header("content-length", "0")
            self.end_headers()

        def log_message(self, *args: Any) -> None:
            pass

    ThreadingHTTPServer(("127.0.0.1", port), Handler).serve_forever()


class Receiver:
    """A receiver process on a port of its own; ``got()`` is every request it logged, over its restarts."""

    def __init__(self, directory: Path, status: int = 204):
        self.port = free_port()
        self.log = Path(directory) / f"receiver-{self.port}.jsonl"
        self.status = status
        self.url = f"http://127.0.0.1:{self.port}/hooks/planetscope"
        self.proc: subprocess.Popen | None = None

    def start(self) -> Receiver:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tests.support.receiver",
                "--port",
                str(self.port),
                "--log",
                str(self.log),
                "--status",
                str(self.status),
            ],
            cwd=PROJECT_ROOT,
            stdin=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(f"http://127.0.0.1:{self.port}/ready", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("the receiver did not start")
            time.sleep(0.05)

    def answer_with(self, status: int) -> None:
        self.status = status
        httpx.get(f"http://127.0.0.1:{self.port}/status/{status}", timeout=5)

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(10)
            self.proc = None

    def got(self) -> list[dict[str, Any]]:
        if not self.log.exists():
            return []
        return [json.loads(line) for line in self.log.read_text().splitlines() if line]

    def accepted(self) -> list[dict[str, Any]]:
        """The requests it answered 2xx."""
        return [g for g in self.got() if 200 <= g["status"] < 300]

    def wait_for(self, n: int, timeout_s: float = 60.0) -> list[dict[str, Any]]:
        """Wait until it has accepted at least ``n`` requests; those it accepted."""
        deadline = time.monotonic() + timeout_s
        while len(self.accepted()) < n and time.monotonic() < deadline:
            time.sleep(0.1)
        return self.accepted()


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--log", type=Path, required=True)
    parser.add_argument("--status", type=int, default=204)
    args = parser.parse_args()
    serve(args.port, args.log, args.status)
