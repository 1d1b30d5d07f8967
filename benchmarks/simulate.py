"""Benchmark of the embedded joint simulator, before/after in one run.

Every figure is measured in a fresh child process running one source tree: this
checkout, and with ``--ab COMMIT`` also that commit (checked out into a
temporary git worktree), the two alternating run by run so that both see the
same load. Each child imports the tree under test through ``PYTHONPATH``.

1. ``simulate`` of a 30 s record at 5120 Hz (+ 1 s of settling, simulated),
   healthy and planet 1 40 % loose, the static equilibrium solved cold (a fresh
   solution cache); the numba cache is warm (a warm-up call of another operating
   point, excluded). Wall time and the child's CPU time; best of ``--repeat``.
2. Accuracy of each row: the relative L2 difference of the 30 s sensor signal
   from the same tree's run with half the step, and between the two trees.
3. The whole command ``planetscope simulate --degree-percent 40 --duration-s 30
   --out <tmp>.npy``: wall time and peak RSS (``/usr/bin/time -v``), once with
   no stored static solution ("cold") and once with it ("warm"; trees without a
   solution cache solve every time).
4. Where the command's time goes: imports (numpy, numba, the simulator), the
   first call's numba cache load, assembly, static solve, integration, sensor
   signal, file.
5. The simulation part of a cold template bank: 23 members of 3 carrier turns
   at 12 rpm (15 s + 1 s settling) in one process, static solutions cold.
6. Peak RSS of a worker simulating a 30 s and a 120 s record (``ru_maxrss`` of
   a fresh process), with everything kept and, where the tree has it, with
   ``keep=("sensor",)`` and ``keep=("ring_acceleration", "mesh_forces")``.
7. Optionally (``--ivp``) scipy's LSODA and Radau on the same compiled
   right-hand side at matched accuracy (minutes).
9. The whole cold template bank the service builds for one operating point
   (``build_bank`` at the rated power, 12 rpm, 5120 Hz, ``template_duration``:
   24 members of 15 s + 1 s settling, every member analysed at 5 path
   tightnesses), static solutions cold: with 2 worker processes (wall), and in
   one process split into simulation and the rest (analysis, paths); A/B
   alternating, best of ``--repeat``. Template error: the largest relative
   difference of any feature of the bank between the trees (``--bank-only``
   runs only this section).
10. Optionally (``--integrators``, this checkout only) why one RK4 step per
   sample cannot keep the accuracy: the error against 24 substeps for 2-6
   substeps, where in frequency the error of 3 substeps lies, the stiffest
   eigenvalues of the linearised system and whether RK4 and a 4th-order
   Adams-Bashforth-Moulton pair (PECE, 2 evaluations per step) are stable on
   them at a given number of steps per sample.

Usage::

    python benchmarks/simulate.py [--ab COMMIT] [--repeat N] [--json out.json] [--ivp] [--integrators] [--bank-only]

Progress goes to stderr; the tables to stdout.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import itertools
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FS_HZ = 5120.0
DURATION_S = 30.0
CASES = (("healthy", {}), ("loose 40 %", {1: 40.0}))
#: Fault sets of the 23 members of a bank (planet: degree %): the degree sweep of planet 1,
#: two planets loose, and two healthy-but-imperfect members (pin error, torque ripple).
BANK_MEMBERS = (
    [{}]
    + [{1: float(d)} for d in range(5, 95, 5)]
    + [{1: 40.0, 2: 20.0}, {1: 20.0, 3: 20.0}]
    + [{"pin": 1e-4}, {"ripple": 0.05}]
)
BANK_DURATION_S = 15.0
#: solve_ivp: rtol values, loosest first; atol = rtol * ATOL_PER_RTOL; match: rel. L2 <= MATCH_TOLERANCE.
IVP_RTOLS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
ATOL_PER_RTOL = 1e-6
MATCH_TOLERANCE = 1e-3


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- machine and trees
def machine_info() -> dict:
    import numba
    import scipy

    from benchmarks.machine import cpu_model

    return {
        "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "platform": platform.platform(),
        "cpu_model": cpu_model(),
        "cores_logical": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "load_average_at_start": list(os.getloadavg()),
    }


def _git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


class Tree:
    """A source tree under test: its path, commit, and whether its working copy differs from the commit."""

    def __init__(self, label: str, path: Path):
        self.label = label
        self.path = path
        self.commit = _git("rev-parse", "--short", "HEAD", cwd=path)
        self.dirty = bool(_git("status", "--porcelain", "--untracked-files=no", cwd=path))

    def describe(self) -> str:
        return f"{self.commit}{' + uncommitted changes' if self.dirty else ''}"

    def env(self, cache_dir: str | None = None) -> dict:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(self.path)
        env.pop("NUMBA_CACHE_DIR", None)
        if cache_dir is not None:
            env["PLANETSCOPE_STATIC_CACHE"] = cache_dir
        return env

    def run(self, code: str, cache_dir: str | None = None, timeout: float = 3600) -> dict:
        proc = subprocess.run(
            [sys.executable, "-c", textwrap.dedent(code)],
            cwd=self.path,
            env=self.env(cache_dir),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"{self.label}: child failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
        return json.loads(proc.stdout.strip().splitlines()[-1])


def _planetscope() -> str:
    beside = Path(sys.executable).with_name("planetscope")
    return str(beside) if beside.is_file() else (shutil.which("planetscope") or "planetscope")


# ---------------------------------------------------------------- 1. simulate, 30 s
SIMULATE_CHILD = """
import json, time
from model.physics.simulation import simulate
simulate(faults={2: 30.0}, duration_s=0.1, settle_s=0.0)      # numba cache load; another operating point
rows = []
for label, faults in %(cases)r:
    c0, w0 = time.process_time(), time.perf_counter()
    r = simulate(faults=faults, duration_s=%(duration)r, fs_hz=%(fs)r)
    rows.append({"case": label, "wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
                 "substeps": r.substeps, "timings_s": getattr(r, "timings_s", None)})
print(json.dumps(rows))
"""


def time_simulate(tree: Tree) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
        out = tree.run(SIMULATE_CHILD % {"cases": CASES, "duration": DURATION_S, "fs": FS_HZ}, cache)
    return out


# ---------------------------------------------------------------- 2. accuracy
ACCURACY_CHILD = """
import inspect, json, numpy as np
from model.physics.simulation import DEFAULT_MAX_STEP_S, simulate
out = {}
for label, faults in %(cases)r:
    base = simulate(faults=faults, duration_s=%(duration)r, fs_hz=%(fs)r).sensor_acceleration
    half = simulate(faults=faults, duration_s=%(duration)r, fs_hz=%(fs)r,
                    max_step_s=DEFAULT_MAX_STEP_S / 2).sensor_acceleration
    np.save(%(prefix)r + label.replace(" ", "_").replace("%%", "pct") + ".npy", base)
    out[label] = {"rel_l2_vs_half_step": float(np.linalg.norm(base - half) / np.linalg.norm(half)),
                  "rms": float(np.sqrt(np.mean(base ** 2)))}
    if "processes" in inspect.signature(simulate).parameters:   # the command's time-parallel record
        par = simulate(faults=faults, duration_s=%(duration)r, fs_hz=%(fs)r, processes=2).sensor_acceleration
        out[label]["parallel_rel_l2_vs_half_step"] = float(np.linalg.norm(par - half) / np.linalg.norm(half))
        out[label]["parallel_rel_l2_vs_serial"] = float(np.linalg.norm(par - base) / np.linalg.norm(base))
print(json.dumps(out))
"""


def accuracy(tree: Tree, folder: Path) -> dict:
    prefix = str(folder / f"{tree.label}-")
    with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
        out = tree.run(ACCURACY_CHILD % {"cases": CASES, "duration": DURATION_S, "fs": FS_HZ, "prefix": prefix}, cache)
    for label in out:
        out[label]["file"] = prefix + label.replace(" ", "_").replace("%", "pct") + ".npy"
    return out


# ---------------------------------------------------------------- 3. the whole command
def time_cli(tree: Tree, cache_dir: str) -> dict:
    gnu_time = Path("/usr/bin/time")
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        out = Path(tmp) / "record.npy"
        argv = [
            _planetscope(),
            "simulate",
            "--degree-percent",
            "40",
            "--duration-s",
            str(DURATION_S),
            "--out",
            str(out),
        ]
        cmd = [str(gnu_time), "-v"] + argv if gnu_time.is_file() else argv
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tree.path, env=tree.env(cache_dir), capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
        match = re.search(r"Maximum resident set size \(kbytes\):\s*(\d+)", proc.stderr)
        samples = int(np.load(out).size)
    return {"wall_s": wall, "peak_rss_mb": int(match.group(1)) / 1024 if match else None, "samples": samples}


# ---------------------------------------------------------------- 4. where the command's time goes
PROFILE_CHILD = """
import json, time, sys
t = {}
w = time.perf_counter(); import numpy; t["import numpy"] = time.perf_counter() - w
w = time.perf_counter(); import numba; t["import numba"] = time.perf_counter() - w
w = time.perf_counter(); import tqdm; from model.physics.simulation import simulate
t["import tqdm and the simulator"] = time.perf_counter() - w
t["scipy.optimize imported by then"] = "scipy.optimize" in sys.modules
w = time.perf_counter(); simulate(faults={1: 40.0}, duration_s=1 / 256, settle_s=0.0)
t["first call (numba cache load, static solve of 40 %%)"] = time.perf_counter() - w
w = time.perf_counter(); r = simulate(faults={1: 40.0}, duration_s=%(duration)r, fs_hz=%(fs)r)
t["simulate 30 s, static solution kept in this process"] = time.perf_counter() - w
t["simulate timings_s"] = getattr(r, "timings_s", None)
w = time.perf_counter(); numpy.save("/dev/null", r.sensor_acceleration); t["write .npy"] = time.perf_counter() - w
t["modules loaded"] = len(sys.modules)
t["heavy modules loaded"] = sorted(m for m in ("scipy.optimize", "scipy.signal", "scipy.stats", "fastapi",
                                               "sqlalchemy", "matplotlib", "pydantic") if m in sys.modules)
print(json.dumps(t))
"""


# ---------------------------------------------------------------- 5. a cold bank's simulations
BANK_CHILD = """
import json, time, resource
from model.physics.parameters import Gearbox, ManufacturingErrors
from model.physics.simulation import simulate
simulate(faults={2: 30.0}, duration_s=0.1, settle_s=0.0, speed_rpm=13.0)   # numba cache load, excluded
rows = []
w_all = time.perf_counter()
for member in %(members)r:
    box, ripple, faults = Gearbox(), None, {}
    if "pin" in member:
        box = Gearbox(errors=ManufacturingErrors(pin_tangential_error_m=(member["pin"], 0.0, 0.0)))
    elif "ripple" in member:
        ripple = {"p1": member["ripple"]}
    else:
        faults = member
    w = time.perf_counter()
    simulate(box, faults=faults, torque_ripple=ripple, duration_s=%(duration)r, fs_hz=%(fs)r)
    rows.append(time.perf_counter() - w)
print(json.dumps({"members_s": rows, "total_s": time.perf_counter() - w_all,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def time_bank(tree: Tree) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
        return tree.run(BANK_CHILD % {"members": BANK_MEMBERS, "duration": BANK_DURATION_S, "fs": FS_HZ}, cache)


# ---------------------------------------------------------------- 9. the whole cold bank
BANK_BUILD_CHILD = """
import json, resource, tempfile, time
from model.diagnosis import templates as T
from model.diagnosis.chain import template_duration
from model.physics.simulation import simulate
simulate(faults={2: 30.0}, duration_s=0.1, settle_s=0.0, speed_rpm=13.0)   # kernels loaded, as in a warm worker
speed, workers = %(speed)r, %(workers)r
spent = [0.0]
if workers == 1:
    inner = T.simulate
    def timed(*args, **kwargs):
        w = time.perf_counter()
        out = inner(*args, **kwargs)
        spent[0] += time.perf_counter() - w
        return out
    T.simulate = timed
def cpu():
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
with tempfile.TemporaryDirectory() as tmp:
    w, c = time.perf_counter(), cpu()
    bank = T.build_bank("paper-2mw", speed, None, fs_hz=%(fs)r, duration_s=template_duration(speed),
                        cache=T.TemplateCache(tmp), workers=workers)
    wall, cpu_s = time.perf_counter() - w, cpu() - c
if %(out)r:
    json.dump({m["name"]: m["by_eta"] for m in bank.members}, open(%(out)r, "w"))
print(json.dumps({"wall_s": wall, "cpu_s": cpu_s, "workers": workers, "members": len(bank.members),
                  "duration_s": bank.duration_s, "simulate_s": spent[0] if workers == 1 else None}))
"""
BANK_SPEED_RPM = 12.0


def time_bank_build(tree: Tree, workers: int, out: str = "") -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
        code = BANK_BUILD_CHILD % {"speed": BANK_SPEED_RPM, "workers": workers, "fs": FS_HZ, "out": out}
        return tree.run(code, cache)


def _leaves(value, path=""):
    """(path, number) of every numeric leaf of a JSON tree."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _leaves(v, f"{path}/{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _leaves(v, f"{path}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, float(value)


def bank_difference(a_file: str, b_file: str) -> dict:
    """The largest relative difference |a − b| / max(|a|, |b|) of any feature of two banks, and where."""
    a = dict(_leaves(json.loads(Path(a_file).read_text())))
    b = dict(_leaves(json.loads(Path(b_file).read_text())))
    worst, where = 0.0, ""
    for key in a.keys() & b.keys():
        scale = max(abs(a[key]), abs(b[key]))
        rel = abs(a[key] - b[key]) / scale if scale > 0 else 0.0
        if rel > worst:
            worst, where = rel, key
    return {"max_rel": worst, "where": where, "leaves": len(a.keys() & b.keys()), "missing": len(a.keys() ^ b.keys())}


def bank_section(trees: list, repeat: int, folder: Path) -> dict:
    out: dict = {t.label: {"pool": [], "serial": []} for t in trees}
    for k in range(repeat):
        for t in trees:
            log(f"round {k + 1}/{repeat}, {t.label}: cold bank, 2 workers and one process ...")
            out[t.label]["pool"].append(time_bank_build(t, 2, str(folder / f"bank-{t.label}.json") if k == 0 else ""))
            out[t.label]["serial"].append(time_bank_build(t, 1))
    if len(trees) == 2:
        out["between_trees"] = bank_difference(str(folder / "bank-old.json"), str(folder / "bank-new.json"))
    return out


# ---------------------------------------------------------------- 6. a worker's memory
MEMORY_CHILD = """
import json, resource, inspect
from model.physics.simulation import simulate
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
kwargs = {}
keep = %(keep)r
if keep is not None:
    if "keep" not in inspect.signature(simulate).parameters:
        print(json.dumps(None)); raise SystemExit
    kwargs["keep"] = keep
r = simulate(faults={1: 40.0}, duration_s=%(duration)r, fs_hz=%(fs)r, **kwargs)
print(json.dumps({"after_import_mb": before,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""
KEEPS = (
    ("everything (default)", None),
    ('keep=("sensor",)', ("sensor",)),
    ('keep=("ring_acceleration", "mesh_forces")', ("ring_acceleration", "mesh_forces")),
)


def memory(tree: Tree, duration: float, keep) -> dict | None:
    with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
        return tree.run(MEMORY_CHILD % {"keep": keep, "duration": duration, "fs": FS_HZ}, cache)


# ---------------------------------------------------------------- 7. solve_ivp (optional)
IVP_CHILD = """
import json, time, numpy as np
from scipy.integrate import solve_ivp
from model.physics import kernel as K
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static
from model.physics.parameters import Gearbox, OperatingPoint
from model.physics.simulation import sensor_from_states, simulate
out = []
for label, faults in %(cases)r:
    system = assemble(Gearbox(), OperatingPoint(12, 2e6), faults)
    static = solve_static(system)
    y0 = np.concatenate([static.q, np.zeros(system.n_dof)])
    args = system.kernel_args()
    K.rhs(0.0, y0, *args)
    for method, window in %(windows)r:
        ours = simulate(faults=faults, duration_s=window, settle_s=0.0).sensor_acceleration
        t_eval = np.arange(ours.size) / %(fs)r
        for rtol in %(rtols)r:
            w = time.perf_counter()
            sol = solve_ivp(lambda t, y: K.rhs(t, y, *args), (0.0, float(t_eval[-1])), y0, method=method,
                            t_eval=t_eval, rtol=rtol, atol=rtol * %(atol)r)
            wall = time.perf_counter() - w
            rel = None
            if sol.status == 0:
                theirs = sensor_from_states(system, static, t_eval, sol.y.T)
                rel = float(np.linalg.norm(theirs - ours) / np.linalg.norm(ours))
            out.append({"case": label, "method": method, "window_s": window, "rtol": rtol,
                        "per_simulated_s": wall / float(t_eval[-1]), "rel_l2_vs_ours": rel})
            if rel is not None and rel <= %(match)r:
                break
print(json.dumps(out))
"""


# ---------------------------------------------------------------- 8. integrators (optional)
def integrators() -> dict:
    """Step-count study on this checkout: convergence, error by band, stability on the stiffest eigenvalues."""
    from model.physics import kernel as K
    from model.physics.assembly import assemble
    from model.physics.equilibrium import solve_static
    from model.physics.parameters import Gearbox, OperatingPoint
    from model.physics.simulation import simulate

    window = 1.0
    out: dict = {"window_s": window, "convergence": {}, "bands": [], "eigen": {}, "stability": []}

    def run(sub, faults):
        return simulate(
            faults=faults, duration_s=window, fs_hz=FS_HZ, settle_s=0.0, max_step_s=1.0 / (sub * FS_HZ) * (1 + 1e-9)
        ).sensor_acceleration

    for label, faults in CASES:
        ref = run(24, faults)
        out["convergence"][label] = {sub: _rel(run(sub, faults), ref) for sub in (2, 3, 4, 6)}
        if faults:
            err = run(3, faults) - ref
            x_pow, e_pow = np.abs(np.fft.rfft(ref)) ** 2, np.abs(np.fft.rfft(err)) ** 2
            freq = np.fft.rfftfreq(ref.size, 1 / FS_HZ)
            edges = (0, 200, 400, 600, 800, 1000, 1500, FS_HZ / 2 + 1)
            for lo, hi in itertools.pairwise(edges):
                band = (freq >= lo) & (freq < hi)
                out["bands"].append(
                    {
                        "band_hz": (lo, min(hi, FS_HZ / 2)),
                        "signal_share": float(x_pow[band].sum() / x_pow.sum()),
                        "error_share": float(e_pow[band].sum() / e_pow.sum()),
                    }
                )
    lams = []
    for label, faults in CASES + (("loose 90 %", {1: 90.0}),):
        system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), faults)
        y0 = np.concatenate([solve_static(system).q, np.zeros(system.n_dof)])
        args = system.kernel_args()
        jac = np.empty((y0.size, y0.size))
        for j in range(y0.size):
            step = 1e-9 if j < system.n_dof else 1e-6
            dy = np.zeros(y0.size)
            dy[j] = step
            jac[:, j] = (K.rhs(0.3, y0 + dy, *args) - K.rhs(0.3, y0 - dy, *args)) / (2 * step)
        lam = np.linalg.eigvals(jac)
        lams.append(lam)
        top = lam[np.argsort(-np.abs(lam))][:6:2]
        out["eigen"][label] = {
            "max_abs_per_s": float(np.abs(lam).max()),
            "largest": [f"{z.real:.4g}{z.imag:+.4g}j" for z in top],
        }
    lam = np.concatenate(lams)

    def rk4(z):
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)

    def abm4_pece(z):
        c = z / 24.0  # AB4 predictor, 3-step AM4 corrector, one evaluation each
        poly = [
            1.0,
            -(1 + c * (9 * (1 + 55 * c) + 19)),
            -(c * (9 * (-59 * c) - 5)),
            -(c * (9 * 37 * c + 1)),
            81 * c * c,
        ]
        return float(np.abs(np.roots(poly)).max())

    for name, amp, evals, counts in (("RK4", rk4, 4, (1, 2, 3)), ("ABM4 PECE", abm4_pece, 2, (3, 4, 5, 6))):
        for steps in counts:
            h = 1.0 / (FS_HZ * steps)
            worst = max(amp(z * h) for z in lam)
            out["stability"].append(
                {
                    "method": name,
                    "steps_per_sample": steps,
                    "evaluations_per_sample": evals * steps,
                    "largest_amplification": worst,
                    "stable": worst <= 1.0 + 1e-9,
                }
            )
    return out


# ---------------------------------------------------------------- report
def _best(runs: list[dict], case: str, key: str) -> float:
    return min(r[key] for r in runs if r["case"] == case)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def print_report(report: dict, sections_only: bool = False) -> None:
    if sections_only:
        _print_optional(report)
        return
    print_header(report)
    trees = report["trees"]
    labels = [t["label"] for t in trees]
    _print_sections(report, labels)


def print_header(report: dict) -> None:
    m = report["machine"]
    print(
        f"\nSimulator benchmark — {m['date_utc']} — {m['cpu_model']}, {m['cores_available']} cores available — "
        f"Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, numba {m['numba']}"
    )
    print(
        f"load average at start {', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}; at end "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_end'])}"
    )
    for t in report["trees"]:
        print(f"  {t['label']}: {t['describe']}")


def _print_sections(report: dict, labels: list) -> None:
    rep = report["settings"]["repeat"]
    print(
        f"\n1-2. simulate, {DURATION_S:g} s at {FS_HZ:g} Hz + 1 s settling, static solve cold; best of {rep} "
        "(A/B alternating); error: rel. L2 of the sensor signal against the same tree at half the step"
    )
    print(f"  {'case':<12} {'tree':<9} {'wall [s]':>9} {'CPU [s]':>8} {'per sim. s':>11} {'error':>9}   runs [s]")
    for label, _ in CASES:
        for tl in labels:
            runs = report["simulate"][tl]
            walls = [r["wall_s"] for r in runs if r["case"] == label]
            print(
                f"  {label:<12} {tl:<9} {min(walls):9.3f} {_best(runs, label, 'cpu_s'):8.3f} "
                f"{min(walls) / (DURATION_S + 1):11.4f} {report['accuracy'][tl][label]['rel_l2_vs_half_step']:9.2e}"
                f"   {', '.join(f'{x:.2f}' for x in walls)}"
            )
    if "between_trees" in report:
        for label, v in report["between_trees"].items():
            print(f"  {label}: rel. L2 between the trees' 30 s records {v:.2e}")
    for tl in labels:
        for label, acc in report["accuracy"][tl].items():
            if "parallel_rel_l2_vs_half_step" in acc:
                print(
                    f"  {tl} {label}: the command's time-parallel record (2 segments): error against the half step "
                    f"{acc['parallel_rel_l2_vs_half_step']:.3e}, rel. L2 from the serial record "
                    f"{acc['parallel_rel_l2_vs_serial']:.2e}"
                )
    print(
        f"\n3. planetscope simulate --degree-percent 40 --duration-s {DURATION_S:g} --out x.npy "
        f"(best of {rep}; peak RSS the largest)"
    )
    for tl in labels:
        for kind in ("cold", "warm"):
            runs = report["cli"][tl][kind]
            print(
                f"  {tl:<9} {kind:<5} wall {min(r['wall_s'] for r in runs):6.3f} s  peak RSS "
                f"{max(r['peak_rss_mb'] for r in runs):6.1f} MB   runs "
                f"{', '.join(format(r['wall_s'], '.2f') for r in runs)}"
            )
    print("\n4. Where the command's time goes (one child per tree, best of the repeats)")
    for tl in labels:
        prof = report["profile"][tl]
        print(f"  {tl}:")
        for k, v in prof.items():
            print(f"    {k:<56} {v if not isinstance(v, float) else format(v, '.3f')}")
    print(f"\n5. Simulations of a cold bank: {len(BANK_MEMBERS)} members of {BANK_DURATION_S:g} s + 1 s, one process")
    for tl in labels:
        b = report["bank"][tl]
        print(
            f"  {tl:<9} total {b['total_s']:6.2f} s, {b['total_s'] / len(BANK_MEMBERS):.3f} s per member "
            f"(fastest {min(b['members_s']):.3f}, slowest {max(b['members_s']):.3f}); "
            f"peak RSS {b['peak_rss_mb']:.0f} MB"
        )
    print("\n6. Peak RSS of a worker simulating one record (fresh process, 40 % loose)")
    for tl in labels:
        for row in report["memory"][tl]:
            if row["result"] is None:
                continue
            print(
                f"  {tl:<9} {row['duration_s']:5.0f} s  {row['keep']:<44} {row['result']['peak_rss_mb']:6.1f} MB "
                f"(after imports {row['result']['after_import_mb']:.0f} MB)"
            )
    _print_optional(report)
    print()


def print_bank(report: dict) -> None:
    b = report.get("bank_build")
    if not b:
        return
    print(
        f"\n9. Cold template bank, {BANK_SPEED_RPM:g} rpm, rated power, {FS_HZ:g} Hz, static solutions cold; "
        f"best of {report['settings']['repeat']} (A/B alternating)"
    )
    for t in report["trees"]:
        row = b[t["label"]]
        pool = min(row["pool"], key=lambda r: r["wall_s"])
        serial = min(row["serial"], key=lambda r: r["wall_s"])
        first = row["pool"][0]
        print(
            f"  {t['label']:<9} {first['members']} members of {first['duration_s']:g} s: 2 workers "
            f"{pool['wall_s']:6.2f} s wall, {min(r['cpu_s'] for r in row['pool']):.2f} s CPU (runs "
            f"{', '.join(format(r['wall_s'], '.2f') for r in row['pool'])}); one process "
            f"{serial['wall_s']:6.2f} s (CPU {serial['cpu_s']:.2f} s), of which simulate {serial['simulate_s']:.2f} s, "
            f"analysis and paths {serial['wall_s'] - serial['simulate_s']:.2f} s"
        )
    if "between_trees" in b:
        d = b["between_trees"]
        print(
            f"  template error: largest relative difference of a feature between the trees {d['max_rel']:.2e} "
            f"({d['where']}; {d['leaves']} features compared, {d['missing']} in one bank only)"
        )


def _print_optional(report: dict) -> None:
    if report.get("integrators"):
        g = report["integrators"]
        print(
            f"\n8. RK4 steps per sample (this checkout; {g['window_s']:g} s window from rest, "
            "error against 24 substeps)"
        )
        for label, conv in g["convergence"].items():
            print(f"  {label:<12} " + "  ".join(f"{sub} substeps {err:.2e}" for sub, err in conv.items()))
        print(
            "  where the error of 3 substeps lies (loose 40 %): band, share of the signal's energy, "
            "share of the error's"
        )
        for b in g["bands"]:
            print(
                f"    {b['band_hz'][0]:6.0f}-{b['band_hz'][1]:6.0f} Hz  "
                f"{b['signal_share']:8.2e}  {b['error_share']:8.2e}"
            )
        for label, e in g["eigen"].items():
            print(f"  {label:<12} largest |lambda| {e['max_abs_per_s']:.4g} 1/s: {', '.join(e['largest'])}")
        for row in g["stability"]:
            print(
                f"  {row['method']:<10} {row['steps_per_sample']} steps/sample ({row['evaluations_per_sample']:2d} "
                f"evaluations): largest amplification {row['largest_amplification']:.4f} "
                f"{'stable' if row['stable'] else 'UNSTABLE'}"
            )
    if report.get("ivp"):
        print("\n7. solve_ivp on kernel.rhs (seconds per simulated second; rel. L2 against ours)")
        for tl, rows in report["ivp"].items():
            for r in rows:
                rel_l2 = r["rel_l2_vs_ours"]
                print(
                    f"  {tl:<9} {r['case']:<11} {r['method']:<6} rtol {r['rtol']:7.0e} "
                    f"{r['per_simulated_s']:8.2f} s/s  {rel_l2 if rel_l2 is None else format(rel_l2, '.2e')}"
                )


def print_integrators_only(report: dict) -> None:
    m = report["machine"]
    print(
        f"\nStep-count study — {m['date_utc']} — {m['cpu_model']}; load average "
        f"{', '.join(f'{v:.2f}' for v in m['load_average_at_start'])}"
    )
    print_report({"integrators": report["integrators"]}, sections_only=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ab", metavar="COMMIT", help="also run this commit, alternating with this checkout")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each timed child per tree (default 3)")
    parser.add_argument("--json", metavar="OUT", help="write every figure to this JSON file")
    parser.add_argument("--ivp", action="store_true", help="also time scipy's LSODA and Radau (minutes)")
    parser.add_argument("--integrators", action="store_true", help="also the step-count study (this checkout)")
    parser.add_argument("--only-integrators", action="store_true", help="only the step-count study")
    parser.add_argument("--bank-only", action="store_true", help="only the cold bank (section 9)")
    args = parser.parse_args(argv)

    report: dict = {
        "machine": machine_info(),
        "settings": {"repeat": args.repeat, "fs_hz": FS_HZ, "duration_s": DURATION_S, "ab": args.ab},
    }
    started = time.perf_counter()
    if args.only_integrators:
        report["integrators"] = integrators()
        report["machine"]["load_average_at_end"] = list(os.getloadavg())
        report["trees"] = []
        g = dict(report)
        print_integrators_only(g)
        if args.json:
            Path(args.json).write_text(json.dumps(report, indent=2, default=str) + "\n")
        return 0
    worktree = None
    trees = [Tree("new", ROOT)]
    try:
        if args.ab:
            worktree = Path(tempfile.mkdtemp(prefix="bench-ab-")) / "tree"
            _git("worktree", "add", "--detach", str(worktree), args.ab)
            trees.insert(0, Tree("old", worktree))
        report["trees"] = [
            {"label": t.label, "commit": t.commit, "dirty": t.dirty, "describe": t.describe()} for t in trees
        ]
        for t in trees:  # compiles a tree's numba cache if it has none yet; excluded
            log(f"warm-up {t.label} ({t.describe()}) ...")
            with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
                t.run(
                    "from model.physics.simulation import simulate\n"
                    "simulate(faults={1: 40.0}, duration_s=0.05, settle_s=0.0)\nprint('{}')",
                    cache,
                )
        if args.bank_only:
            with tempfile.TemporaryDirectory(prefix="bench-banks-") as folder:
                report["bank_build"] = bank_section(trees, args.repeat, Path(folder))
            report["machine"]["load_average_at_end"] = list(os.getloadavg())
            report["benchmark_wall_s"] = time.perf_counter() - started
            print_header(report)
            print_bank(report)
            if args.json:
                Path(args.json).write_text(json.dumps(report, indent=2, default=str) + "\n")
            return 0
        report["simulate"] = {t.label: [] for t in trees}
        report["cli"] = {t.label: {"cold": [], "warm": []} for t in trees}
        profiles: dict = {t.label: [] for t in trees}
        for k in range(args.repeat):
            for t in trees:
                log(f"round {k + 1}/{args.repeat}, {t.label}: simulate ...")
                report["simulate"][t.label] += time_simulate(t)
                log(f"round {k + 1}/{args.repeat}, {t.label}: planetscope simulate, cold and warm ...")
                with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
                    report["cli"][t.label]["cold"].append(time_cli(t, cache))
                    report["cli"][t.label]["warm"].append(time_cli(t, cache))
                with tempfile.TemporaryDirectory(prefix="bench-static-") as cache:
                    profiles[t.label].append(t.run(PROFILE_CHILD % {"duration": DURATION_S, "fs": FS_HZ}, cache))
        report["profile"] = {
            tl: {
                key: (min(p[key] for p in runs) if isinstance(runs[0][key], float) else runs[0][key]) for key in runs[0]
            }
            for tl, runs in profiles.items()
        }
        with tempfile.TemporaryDirectory(prefix="bench-records-") as folder:
            report["accuracy"] = {}
            for t in trees:
                log(f"{t.label}: accuracy (30 s records at the step and at half the step) ...")
                report["accuracy"][t.label] = accuracy(t, Path(folder))
            if len(trees) == 2:
                report["between_trees"] = {
                    label: _rel(
                        np.load(report["accuracy"]["new"][label]["file"]),
                        np.load(report["accuracy"]["old"][label]["file"]),
                    )
                    for label, _ in CASES
                }
        report["bank"] = {}
        for t in trees:
            log(f"{t.label}: bank simulations ...")
            report["bank"][t.label] = time_bank(t)
        with tempfile.TemporaryDirectory(prefix="bench-banks-") as folder:
            report["bank_build"] = bank_section(trees, args.repeat, Path(folder))
        report["memory"] = {}
        for t in trees:
            report["memory"][t.label] = []
            for duration in (30.0, 120.0):
                for keep_label, keep in KEEPS:
                    log(f"{t.label}: memory, {duration:g} s, {keep_label} ...")
                    report["memory"][t.label].append(
                        {"duration_s": duration, "keep": keep_label, "result": memory(t, duration, keep)}
                    )
        if args.integrators:
            log("integrators ...")
            report["integrators"] = integrators()
        if args.ivp:
            report["ivp"] = {}
            for t in trees:
                log(f"{t.label}: solve_ivp ...")
                report["ivp"][t.label] = t.run(
                    IVP_CHILD
                    % {
                        "cases": CASES,
                        "windows": (("LSODA", 0.5), ("Radau", 0.25)),
                        "rtols": IVP_RTOLS,
                        "atol": ATOL_PER_RTOL,
                        "match": MATCH_TOLERANCE,
                        "fs": FS_HZ,
                    }
                )
    finally:
        if worktree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=ROOT, capture_output=True)
            shutil.rmtree(worktree.parent, ignore_errors=True)
    report["machine"]["load_average_at_end"] = list(os.getloadavg())
    report["benchmark_wall_s"] = time.perf_counter() - started
    print_report(report)
    print_bank(report)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=str) + "\n")
        log(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
