"""What a simulation costs before it starts: the imports (docs/benchmarks.md, the simulator's start-up).

Each check runs a fresh interpreter, so the modules it finds are the ones the path imports.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _modules_after(code: str, env: dict | None = None) -> set[str]:
    probe = code + "\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, **(env or {})},
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_model_is_light():
    modules = _modules_after("import model")
    assert not {m for m in modules if m.startswith(("model.diagnosis", "model.physics", "scipy", "numba"))}


def test_the_simulator_does_not_import_the_diagnosis_or_the_web_stack():
    modules = _modules_after("from model import simulate, Gearbox\nfrom app.cli import main")
    heavy = (
        "model.diagnosis",
        "model.signal",
        "scipy.optimize",
        "scipy.signal",
        "scipy.stats",
        "fastapi",
        "sqlalchemy",
        "matplotlib",
        "pydantic",
        "uvicorn",
    )
    assert not {m for m in modules if m.startswith(heavy)}


def test_a_kept_static_solution_needs_no_scipy_optimize(tmp_path):
    env = {"PLANETSCOPE_STATIC_CACHE": str(tmp_path)}
    run = "from model import simulate\nsimulate(faults={1: 40.0}, duration_s=0.01, settle_s=0.0)"
    first = _modules_after(run, env)
    assert "scipy.optimize" in first  # solved
    second = _modules_after(run, env)
    assert "scipy.optimize" not in second  # read back


def test_names_of_the_package_resolve():
    import model

    for name in model.__all__:
        assert getattr(model, name) is not None, name


def test_a_kept_static_solution_and_cached_kernel_load_no_scipy_linalg(tmp_path):
    """numba's first dispatch checks for BLAS by importing ``scipy.linalg.cython_blas``: the kernel's modules
    load that extension on its own (model/physics/compiling.py), so a simulation whose static solution is kept
    runs without the ``scipy.linalg`` package, and the package imported afterwards takes the same extension."""
    env = {"PLANETSCOPE_STATIC_CACHE": str(tmp_path)}
    run = "from model import simulate\nsimulate(faults={1: 40.0}, duration_s=0.01, settle_s=0.0)"
    _modules_after(run, env)  # the static solution kept
    modules = _modules_after(run, env)
    assert "scipy.linalg.cython_blas" in modules and "scipy.linalg" not in modules
    after = run + (
        "\nimport scipy.linalg, numpy as np, numba, sys\n"
        "assert scipy.linalg.cython_blas is sys.modules['scipy.linalg.cython_blas']\n"
        "assert np.allclose(scipy.linalg.solve(np.eye(3) * 2.0, np.ones(3)), 0.5)\n"
        "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
        "assert dot(np.ones(4), np.arange(4.0)) == 6.0\n"
    )
    assert "scipy.linalg" in _modules_after(after, env)
    # a look for the package that does not import it leaves the hook in place for the import that follows
    probe = run + (
        "\nimport importlib.util, sys\nimportlib.util.find_spec('scipy.linalg')\n"
        "import scipy.linalg.cython_blas, scipy\n"
        "assert scipy.linalg.cython_blas is sys.modules['scipy.linalg.cython_blas']\n"
    )
    _modules_after(probe, env)
