"""The one way the tests start a real ``planetscope`` process: ``serve`` or ``worker`` on loopback, each in its
own process group (its worker pool shares the group), its output appended to a log file (a pipe could fill and
block it), and nothing of it left after :meth:`Node.close`.

Used by the end-to-end, crash, cluster, fuzz, browser, origin, refusal and resource-limit tests and the
generated client's test; ``node_env`` builds their environment.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx

from tests.support import PROJECT_ROOT
from tests.support.service import free_port

READY_TIMEOUT_S = 90.0


def node_env(data_dir: Path, **settings: Any) -> dict[str, str]:
    """The environment of a node on ``data_dir``: this one without any PLANETSCOPE_ variable, then the given
    settings (``workers=2`` is ``PLANETSCOPE_WORKERS=2``; None leaves one out), unbuffered output, and the
    project on the path."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANETSCOPE_")}
    env["PLANETSCOPE_DATA_DIR"] = str(data_dir)
    for name, value in settings.items():
        if value is not None:
            env[f"PLANETSCOPE_{name.upper()}"] = str(value)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(PROJECT_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def group_members(pgid: int) -> list[tuple[int, str]]:
    """(pid, state) of every process of group ``pgid`` (from /proc; state Z is a zombie)."""
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if int(fields[2]) == pgid:
            members.append((int(entry.name), fields[0]))
    return members


def read_log(path: Path, start: int = 0, limit: int = 6000) -> str:
    """The last ``limit`` characters of log file ``path`` from byte ``start`` on (a node restarted on the same
    file appends to it)."""
    with open(path, "rb") as f:
        f.seek(start)
        return f.read().decode(errors="replace")[-limit:]


class Node:
    """One ``planetscope`` command (``args`` after the program name) in its own session."""

    def __init__(self, args: list[str], env: dict[str, str], log_path: Path):
        self.log_path = log_path
        self._log = open(log_path, "ab")
        #: where this process's output begins: a node restarted on the same log file appends to it
        self.log_start = self._log.tell()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", *args],
            env=env,
            cwd=PROJECT_ROOT,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
            start_new_session=True,
        )
        self.pgid = self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.pgid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def pool_pids(self) -> list[int]:
        """The live processes of its group besides itself: its worker pool."""
        return [pid for pid, state in group_members(self.pgid) if pid != self.proc.pid and state != "Z"]

    def sigkill_group(self, timeout_s: float = 10.0) -> list[int]:
        """SIGKILL the node and its workers at once; the pids of the group still running after it (none)."""
        self.signal_group(signal.SIGKILL)
        self.proc.wait(timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            alive = [pid for pid, state in group_members(self.pgid) if state != "Z"]
            if not alive or time.monotonic() > deadline:
                return alive
            time.sleep(0.05)

    def terminate(self, timeout_s: float = 60.0) -> int | None:
        """SIGTERM (a graceful stop); its exit code, or None if it did not exit in time."""
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def close(self) -> None:
        """Nothing of it is left: the process (paused or not) and any stray worker of its group."""
        self.signal_group(signal.SIGCONT)
        self.signal_group(signal.SIGKILL)
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            pass
        self._log.close()

    def log(self, limit: int = 6000) -> str:
        """The end of this process's output (not of an earlier process on the same log file)."""
        self._log.flush()
        return read_log(self.log_path, self.log_start, limit)


class Server(Node):
    """``planetscope serve`` on a free port of ``host``."""

    def __init__(self, env: dict[str, str], log_path: Path, host: str = "127.0.0.1"):
        self.port = free_port()
        self.base_url = f"http://{host}:{self.port}"
        super().__init__(["serve", "--host", host, "--port", str(self.port)], env, log_path)

    def worker_pids(self) -> list[int]:
        return self.pool_pids()

    def wait_ready(self, client: httpx.Client | None = None, timeout_s: float = READY_TIMEOUT_S) -> float:
        """Poll ``/readyz`` until 200; the seconds it took. Its last answer is :attr:`readiness`."""
        own = client is None
        http = httpx.Client() if client is None else client
        started = time.monotonic()
        last: Any = None
        try:
            while time.monotonic() - started < timeout_s:
                if self.proc.poll() is not None:
                    raise AssertionError(f"serve exited with {self.proc.returncode} before it was ready:\n{self.log()}")
                try:
                    answer = http.get(f"{self.base_url}/readyz", timeout=5)
                    last = answer.text
                    if answer.status_code == 200:
                        self.readiness = answer.json()
                        return time.monotonic() - started
                except httpx.TransportError as exc:
                    last = repr(exc)
                time.sleep(0.2)
        finally:
            if own:
                http.close()
        raise AssertionError(f"/readyz not 200 within {timeout_s:.0f} s (last: {last}):\n{self.log()}")


class Worker(Node):
    """``planetscope worker``, named as its node."""

    def __init__(self, name: str, env: dict[str, str], log_path: Path):
        self.name = name
        super().__init__(["worker"], env, log_path)
