"""End to end: a real ``planetscope serve`` process over a socket.

Start it with keys and a warm template cache, post an f32le record (202: the
synchronous budget is 0), follow its job to done, read the diagnosis, compare
the served OpenAPI document with the committed one, stop it with SIGTERM (exit
0), start it again on the same data and read the same diagnosis. The logs on
stderr are JSON lines with request ids and never the API key. And
``serve --host 0.0.0.0`` without keys refuses at once (exit 2).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.support import PROJECT_ROOT as ROOT
from tests.support.process import Server, node_env
from tests.support.service import free_port

OPENAPI = ROOT / "openapi" / "openapi.json"
STOP_TIMEOUT_S = 30.0


def serve_command(host: str, port: int) -> list[str]:
    return [sys.executable, "-m", "app.cli", "serve", "--host", host, "--port", str(port)]


@pytest.fixture
def service_env(tmp_path, warm_data_dir):
    """(env, api key): a data dir with the warm templates, 2 workers, sync budget 0, a keys file."""
    from app.access.keys import KeyStore

    data_dir = tmp_path / "data"
    shutil.copytree(warm_data_dir / "templates", data_dir / "templates")
    keys_file = tmp_path / "keys.json"
    key = KeyStore(keys_file).create("e2e", ["ingest", "read"], ["*"])
    env = node_env(data_dir, workers=2, sync_budget_s=0, api_keys_file=keys_file)
    return env, key


@pytest.fixture
def servers():
    """Start servers through this list's ``start``; every one is killed at teardown."""
    started: list[Server] = []

    class Starter:
        def start(self, env: dict[str, str], log_path: Path, host: str = "127.0.0.1") -> Server:
            server = Server(env, log_path, host)
            started.append(server)
            return server

    yield Starter()
    for server in started:
        server.close()


def check_log(text: str, key: str) -> int:
    """Every stderr line is a JSON object; request lines have a request_id; the key never appears."""
    assert key not in text, "the API key appears in the service's stderr"
    requests = 0
    for line in text.splitlines():
        if not line.strip():
            continue
        try:
            doc = json.loads(line)
        except ValueError:
            raise AssertionError(f"a stderr line is not JSON: {line!r}") from None
        assert isinstance(doc, dict), line
        assert {"time", "level", "logger", "message"} <= set(doc), line
        if doc["message"] == "request":
            requests += 1
            assert doc.get("request_id"), line
            assert {"method", "route", "status", "duration_ms"} <= set(doc), line
    return requests


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_serve_post_poll_restart(service_env, servers, record_bytes, tmp_path):
    env, key = service_env
    auth = {"Authorization": f"Bearer {key}"}
    metadata = {
        "asset_id": "WTG-07",
        "measured_at": "2026-12-01T10:00:00Z",
        "fs_hz": 5120,
        "speed_rpm": 12,
        "power_kw": 2000,
    }

    with httpx.Client(timeout=30) as client:
        first = servers.start(env, tmp_path / "serve-1.log")
        first.wait_ready(client)
        base = first.base_url

        assert client.get(f"{base}/v1/diagnoses/none").status_code == 401  # keys are enforced

        answer = client.post(
            f"{base}/v1/diagnoses",
            headers={**auth, "X-Request-ID": "e2e-post-1"},
            files={"record": ("r.f32le", record_bytes["f32le_loose"])},
            data={"metadata": json.dumps(metadata)},
        )
        assert answer.status_code == 202, answer.text
        assert answer.headers["x-request-id"] == "e2e-post-1"
        accepted = answer.json()
        assert set(accepted) >= {"job_id", "diagnosis_id", "status_url"}
        assert accepted["status_url"] == f"/v1/jobs/{accepted['job_id']}"

        deadline = time.monotonic() + 120
        while True:
            job = client.get(f"{base}{accepted['status_url']}", headers=auth).json()
            if job["status"] in ("done", "failed", "cancelled") or time.monotonic() > deadline:
                break
            time.sleep(0.2)
        assert job["status"] == "done", job

        got = client.get(f"{base}/v1/diagnoses/{accepted['diagnosis_id']}", headers=auth)
        assert got.status_code == 200, got.text
        diagnosis = got.json()
        assert diagnosis["status"] == "done"
        assert diagnosis["record"]["format"] == "f32le"
        # the told speed, refined from the record's lines within its 1 % prior (the record is at exactly 12 rpm)
        assert diagnosis["operating_point"]["speed_source"] == "refined"
        assert abs(diagnosis["operating_point"]["speed_rpm"] / 12.0 - 1.0) < 1e-5
        assert 45.0 <= diagnosis["severity"]["degree_percent"] <= 75.0, diagnosis["severity"]
        assert diagnosis["severity"]["state"] == "alarm"

        served = client.get(f"{base}/openapi.json")
        assert served.status_code == 200
        assert served.json() == json.loads(OPENAPI.read_text()), (
            "the served OpenAPI document differs from openapi/openapi.json (regenerate: planetscope openapi --out ...)"
        )

        code = first.terminate(STOP_TIMEOUT_S)
        assert code == 0, f"serve exited with {code} after SIGTERM (in {STOP_TIMEOUT_S:.0f} s):\n{first.log()}"

        second = servers.start(env, tmp_path / "serve-2.log")
        second.wait_ready(client)
        again = client.get(f"{second.base_url}/v1/diagnoses/{accepted['diagnosis_id']}", headers=auth)
        assert again.status_code == 200, again.text
        assert again.json() == diagnosis
        code = second.terminate(STOP_TIMEOUT_S)
        assert code == 0, f"serve exited with {code} after SIGTERM (in {STOP_TIMEOUT_S:.0f} s):\n{second.log()}"

    logs = (tmp_path / "serve-1.log").read_text(errors="replace")
    assert check_log(logs, key) >= 3
    assert any(json.loads(line).get("request_id") == "e2e-post-1" for line in logs.splitlines() if line.strip())
    assert check_log((tmp_path / "serve-2.log").read_text(errors="replace"), key) >= 1


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_serve_refuses_public_host_without_keys(service_env, tmp_path):
    env, _ = service_env
    env = {k: v for k, v in env.items() if k != "PLANETSCOPE_API_KEYS_FILE"}
    started = time.monotonic()
    proc = subprocess.Popen(
        serve_command("0.0.0.0", free_port()),
        env=env,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    assert proc.returncode == 2, (proc.returncode, out, err)
    assert time.monotonic() - started < 20
    assert "PLANETSCOPE_API_KEYS_FILE" in err
    assert not (tmp_path / "data" / "planetscope.db").exists()  # it refused before touching the data
