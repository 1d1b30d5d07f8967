"""The kernel's compiled functions are cached as one unit: an edit of any of its modules compiles it again.

Numba's cache notices an edit of the file that holds a function, not of the files of the functions it inlines
or of the constants it reads; ``model.physics.compiling.share_cache_stamp`` keys every kernel function's
cache to all the kernel's sources (README's numba paragraph).
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core.dispatcher import Dispatcher

from model.physics import compiling

PHYSICS = Path(compiling.__file__).resolve().parent

PROBE = """
import numpy as np
from model.physics import kernel as K
from model.physics.assembly import assemble
from model.physics.parameters import Gearbox, OperatingPoint
system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {})
y = np.full(2 * system.n_dof, 1e-6)
print(repr(float(K.rhs(0.1, y, *system.kernel_args())[system.n_dof])))
"""


def test_every_compiled_function_of_the_kernel_is_keyed_to_all_its_sources():
    keyed = {}
    for name in compiling.KERNEL_MODULES:
        module = importlib.import_module(f"model.physics.{name}")
        for attr, value in vars(module).items():
            if isinstance(value, Dispatcher) and value.py_func.__module__ == module.__name__:
                assert value._cache._cache_file._source_stamp == compiling.CACHE_STAMP, f"{name}.{attr}"
                keyed.setdefault(name, []).append(attr)
    assert set(keyed) == {"hertz", "time_terms", "forces", "kernel"}
    assert {"rhs", "integrate_rk4", "static_forces", "static_jacobian"} <= set(keyed["kernel"])


def test_the_kernel_modules_are_every_compiled_module_and_what_they_import():
    """A module of model/physics that compiles code, or that a kernel module imports, is one of KERNEL_MODULES:
    otherwise an edit of it would not reach the cached machine code (nor the kept static solutions)."""
    kernel = set(compiling.KERNEL_MODULES)
    for path in PHYSICS.glob("*.py"):
        text = path.read_text()
        if "@njit" in text:
            assert path.stem in kernel, path.name
        if path.stem in kernel:
            imported = set(re.findall(r"^from \.(\w+) import", text, re.M))
            assert imported <= kernel, (path.name, sorted(imported - kernel))
    assert {p.name for p in compiling.kernel_sources()} == {f"{m}.py" for m in kernel}


@pytest.mark.slow
def test_an_edit_of_the_forces_alone_recompiles_the_entry_points(tmp_path):
    """Cache the right-hand side of a copy of the model, edit its forces.py (supports twice as stiff), run again:
    the cached rhs of kernel.py must not survive the edit."""
    shutil.copytree(PHYSICS.parents[1] / "model", tmp_path / "model", ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "numba")}

    def rhs() -> float:
        done = subprocess.run(
            [sys.executable, "-c", PROBE], cwd=tmp_path, env=env, capture_output=True, text=True, check=True
        )
        return float(done.stdout.strip().splitlines()[-1])

    before = rhs()
    assert rhs() == before  # from the cache
    forces = tmp_path / "model" / "physics" / "forces.py"
    law = "out[i] -= central[i, 0] * q[i] + central[i, 1] * v[i]"
    assert forces.read_text().count(law) == 1
    forces.write_text(forces.read_text().replace(law, "out[i] -= 2.0 * central[i, 0] * q[i] + central[i, 1] * v[i]"))
    after = rhs()
    assert after != before
