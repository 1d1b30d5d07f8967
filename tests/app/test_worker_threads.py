"""A worker process runs one BLAS thread (app/jobs/tasks.py ``one_blas_thread``, called by ``init_worker``).

The workers share the cores; OpenBLAS reads its thread count when numpy loads, which in a spawned worker is
before its initialiser runs, so an environment variable set there came too late. Measured: a diagnosis's small
least-squares fits spent 45 % of its CPU in BLAS threads (docs/benchmarks.md § Load).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

ROOT = Path(__file__).resolve().parents[2]
PROBE = (
    "import numpy, json\n"
    "from threadpoolctl import threadpool_info\n"
    "before = max(i['num_threads'] for i in threadpool_info())\n"
    "from app.jobs.tasks import one_blas_thread\n"
    "one_blas_thread()\n"
    "after = max(i['num_threads'] for i in threadpool_info())\n"
    "print(json.dumps([before, after]))\n"
)


def test_a_worker_has_one_blas_thread_though_numpy_loaded_first():
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    before, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert after == 1
    if (os.cpu_count() or 1) > 1:
        assert before > 1  # what a worker had before: OpenBLAS's own count, one per core
