"""Fixtures and helpers for the service tests: records, a warm data directory, apps under TestClient."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

SPEED_RPM = 12.0
FS_HZ = 5120.0
#: the looseness degree of the session's loose record [%]
LOOSE_DEGREE = 60.0


def free_port() -> int:
    """A TCP port free on loopback now (for a server process the test starts)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def npy_bytes(samples: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(samples, dtype=np.float64), allow_pickle=False)
    return buf.getvalue()


@pytest.fixture(scope="session")
def record_bytes() -> dict[str, Any]:
    """Simulated 30 s records at 12 rpm, 2000 kW, 5120 Hz: planet 1 60 % loose (npy, f32le, csv, wav) and healthy
    (npy). 60 %: lines no healthy load asymmetry makes, so the verdict (alarm) is not a matter of the prior."""
    from scipy.io import wavfile

    from model.physics.simulation import simulate

    loose = simulate("paper-2mw", speed_rpm=SPEED_RPM, faults={1: LOOSE_DEGREE}, fs_hz=FS_HZ, duration_s=30.0)
    healthy = simulate("paper-2mw", speed_rpm=SPEED_RPM, faults={}, fs_hz=FS_HZ, duration_s=30.0)
    x = loose.sensor_acceleration
    wav = io.BytesIO()
    wavfile.write(wav, int(FS_HZ), x.astype(np.float32))
    csv = "acceleration\n" + "\n".join(f"{v:.9e}" for v in x)
    return {
        "npy_loose": npy_bytes(x),
        "f32le_loose": x.astype("<f4").tobytes(),
        "csv_loose": csv.encode(),
        "wav_loose": wav.getvalue(),
        "npy_0": npy_bytes(healthy.sensor_acceleration),
        "samples_loose": x,
        "samples_0": healthy.sensor_acceleration,
    }


@pytest.fixture(scope="session")
def warm_data_dir(template_data_dir) -> Path:
    """The session's template cache (paper-2mw, 12 rpm, 2000 kW, 5120 Hz), to copy into a service's data dir."""
    return template_data_dir


def wait_ready(client: Any, timeout_s: float = 120.0) -> dict[str, Any]:
    """Poll /readyz until 200 (the worker pool loads the compiled model first)."""
    deadline = time.monotonic() + timeout_s
    while True:
        answer = client.get("/readyz")
        if answer.status_code == 200 or time.monotonic() > deadline:
            return answer.json()
        time.sleep(0.2)


@contextlib.contextmanager
def start_service(
    data_dir: Path, *, warm_from: Path | None = None, client_host: str = "127.0.0.1", **overrides: Any
) -> Iterator[Any]:
    """A started TestClient on ``data_dir`` (templates copied from ``warm_from`` when given and absent)."""
    from fastapi.testclient import TestClient

    from app.core.settings import Settings
    from app.web.application import create_app

    data_dir = Path(data_dir)
    if warm_from is not None and not (data_dir / "templates").exists():
        shutil.copytree(Path(warm_from) / "templates", data_dir / "templates")
    # the TestClient's Host is "testserver": the one further name these services answer (app/web/origin.py)
    settings = Settings(data_dir=data_dir, **{"workers": 2, "allowed_hosts": "testserver", **overrides})
    app = create_app(settings)
    with TestClient(app, client=(client_host, 50000)) as client:
        client.settings = settings
        yield client


@pytest.fixture
def make_service(tmp_path, warm_data_dir):
    """``make_service(warm=True, **settings)``: a context manager yielding a started TestClient.

    ``warm`` copies the session's template bank into the new data directory;
    ``data_dir`` may be given to restart a service on the same data.
    """

    def factory(*, warm: bool = True, client_host: str = "127.0.0.1", **overrides: Any) -> Any:
        data_dir = Path(overrides.pop("data_dir", tmp_path / "data"))
        return start_service(data_dir, warm_from=warm_data_dir if warm else None, client_host=client_host, **overrides)

    return factory


def post_record(
    client: Any, data: bytes, *, filename: str = "record.npy", headers: dict | None = None, **meta: Any
) -> Any:
    """POST /v1/diagnoses with ``data`` and metadata (defaults: WTG-01, 2026-12-01T10:00:00Z, 5120 Hz, 12 rpm,
    2000 kW: a SCADA post gives the power; pass ``power_kw=None`` for a post without it)."""
    metadata = {
        "asset_id": "WTG-01",
        "measured_at": "2026-12-01T10:00:00Z",
        "fs_hz": FS_HZ,
        "speed_rpm": SPEED_RPM,
        "power_kw": 2000.0,
    }
    metadata.update(meta)
    metadata = {k: v for k, v in metadata.items() if v is not None}
    return client.post(
        "/v1/diagnoses",
        files={"record": (filename, data)},
        data={"metadata": json.dumps(metadata)},
        headers=headers or {},
    )


def poll_job(client: Any, job_id: str, timeout_s: float = 180.0, headers: dict | None = None) -> dict[str, Any]:
    """Poll GET /v1/jobs/{id} until it is done, failed or cancelled; the last answer."""
    deadline = time.monotonic() + timeout_s
    while True:
        job = client.get(f"/v1/jobs/{job_id}", headers=headers or {}).json()
        if job.get("status") in ("done", "failed", "cancelled") or time.monotonic() > deadline:
            return job
        time.sleep(0.2)
