"""Static equilibrium of the joint model (docs/model.md §6).

Solved, not settled by a long run-in. Plain Newton from zero fails because the
roller clearance makes the Jacobian singular (unloaded rollers carry nothing),
so this is Levenberg–Marquardt on the forces with continuation: first in the
roller clearance (−ε_b, a preload that engages every roller, → 0 → ε_b), then
in the bore clearance of each loose planet (c_0 → c_0 + d c_max), each stage
starting from the last.

A solution is kept per operating point: in this process (keyed by a hash of
the assembled arrays) and on disk beside numba's cache, so that a new process
simulating the same gearbox, operating point and faults neither solves again
nor imports scipy.optimize. A stored solution is the solver's own floats, so a
hit gives the same bits as a solve.
"""

from __future__ import annotations

import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import kernel as K
from . import layout as L
from .assembly import System
from .compiling import kernel_sources

#: Scales of the static problem: unknowns in units of 0.1 mm, forces in units of 100 kN.
_Q_SCALE = 1.0e-4
_F_SCALE = 1.0e5
#: Largest generalised-force residual accepted at the solution [N].
RESIDUAL_TOLERANCE_N = 1.0e-3
#: Solutions kept in this process.
MEMO_SIZE = 256
#: Solutions kept on disk; past this many files the older half is removed.
DISK_CACHE_FILES = 4096
#: Set to "0" to keep solutions only in memory; a directory to keep them there.
CACHE_ENV = "PLANETSCOPE_STATIC_CACHE"


class EquilibriumError(RuntimeError):
    """The static problem did not converge."""


@dataclass(frozen=True)
class StaticState:
    """The static equilibrium at t = 0.

    Attributes
    ----------
    q : ndarray
        Displacements [m] (u coordinates: r θ [m]).
    mesh_forces : ndarray, shape (2N,)
        Sun meshes 1..N then ring meshes 1..N [N].
    chain_forces : ndarray, shape (N, 2)
        Force of the bearing chain on each planet [N].
    planet_to_pin : ndarray, shape (N, 2)
        Planet centre minus pin position [m].
    residual_n : float
        Largest |Q| left at the solution [N].
    """

    q: np.ndarray
    mesh_forces: np.ndarray
    chain_forces: np.ndarray
    planet_to_pin: np.ndarray
    residual_n: float

    @property
    def support_stiffness(self) -> np.ndarray:
        """Effective support stiffness |F_chain| / |planet − pin| of each planet [N/m] (section 5)."""
        return np.linalg.norm(self.chain_forces, axis=1) / np.linalg.norm(self.planet_to_pin, axis=1)

    def copy(self) -> StaticState:
        return StaticState(
            q=self.q.copy(),
            mesh_forces=self.mesh_forces.copy(),
            chain_forces=self.chain_forces.copy(),
            planet_to_pin=self.planet_to_pin.copy(),
            residual_n=self.residual_n,
        )


def static_system(system: System) -> System:
    """The same system with mean mesh stiffness k̄ and mean error ē (the static problem)."""
    glob = system.glob.copy()
    glob[L.G_STATIC] = 1.0
    return system.with_arrays(glob=glob)


def _solve(system: System, q0: np.ndarray) -> np.ndarray:
    from scipy.optimize import least_squares  # here, not at import: a cached solution needs no scipy

    args = system.force_args()
    diag = np.empty(L.diag_size(system.planets))

    def residual(x: np.ndarray) -> np.ndarray:
        return K.static_forces(x * _Q_SCALE, 0.0, *args, diag) / _F_SCALE

    def jacobian(x: np.ndarray) -> np.ndarray:
        # scipy's own 2-point differences, in one compiled call instead of n + 1 Python ones
        return K.static_jacobian(x, _Q_SCALE, _F_SCALE, *args)

    sol = least_squares(
        residual,
        q0 / _Q_SCALE,
        jac=jacobian,
        method="lm",
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
        max_nfev=200 * (q0.size + 1),
    )
    return sol.x * _Q_SCALE


def _solve_static(system: System, q0: np.ndarray | None) -> StaticState:
    static = static_system(system)
    brg_target = static.brg
    q = np.zeros(system.n_dof) if q0 is None else np.array(q0, dtype=float)
    brg = brg_target.copy()
    brg[:, L.B_CN] = np.minimum(brg_target[:, L.B_CN], system.gearbox.chain.fit_clearance)
    # stage 1: roller clearance −ε_b → 0 → ε_b, every bore closed to c_0
    eps = brg_target[:, L.B_EPS]
    for factor in (-1.0, 0.0, 1.0):
        brg[:, L.B_EPS] = factor * eps
        q = _solve(static.with_arrays(brg=brg.copy()), q)
    # stage 2: bore clearance c_0 → c_n of each loose planet
    if np.any(brg_target[:, L.B_CN] > brg[:, L.B_CN]):
        start = brg[:, L.B_CN].copy()
        for fraction in np.linspace(0.0, 1.0, 11)[1:]:
            brg[:, L.B_CN] = start + fraction * (brg_target[:, L.B_CN] - start)
            q = _solve(static.with_arrays(brg=brg.copy()), q)
    diag = np.empty(L.diag_size(system.planets))
    residual = K.static_forces(
        q,
        0.0,
        static.glob,
        static.central,
        static.load,
        static.mesh_int,
        static.mesh_real,
        static.tables,
        static.mean_k,
        brg_target,
        static.roller_cs,
        diag,
    )
    worst = float(np.max(np.abs(residual)))
    if not np.isfinite(worst) or worst > RESIDUAL_TOLERANCE_N:
        raise EquilibriumError(f"static equilibrium did not converge: largest residual force {worst:.3g} N")
    n = system.planets
    return StaticState(
        q=q,
        mesh_forces=diag[: 2 * n].copy(),
        chain_forces=diag[2 * n : 4 * n].reshape(n, 2).copy(),
        planet_to_pin=diag[4 * n : 6 * n].reshape(n, 2).copy(),
        residual_n=worst,
    )


# ---------------------------------------------------------------- the solutions kept
_memo: OrderedDict[str, StaticState] = OrderedDict()
_code_tag: bytes | None = None


def _code_version() -> bytes:
    """What the bits of a solution depend on besides the arrays: this code, the kernel's modules, the libraries."""
    global _code_tag
    if _code_tag is None:
        import numba
        import scipy
        from llvmlite import binding

        from ..version import MODEL_VERSION

        h = hashlib.blake2b(digest_size=16)
        for path in (Path(__file__), *kernel_sources()):
            h.update(path.read_bytes())
        # numba compiles for this CPU (vector widths, FMA), as its own cache is keyed
        h.update(
            f"{MODEL_VERSION} {np.__version__} {scipy.__version__} {numba.__version__} "
            f"{binding.get_host_cpu_name()} {binding.get_host_cpu_features().flatten()}".encode()
        )
        _code_tag = h.digest()
    return _code_tag


def static_key(system: System, q0: np.ndarray | None = None) -> str:
    """Hash of everything the static solution depends on: the assembled arrays, the start, the code."""
    h = hashlib.blake2b(digest_size=20)
    h.update(_code_version())
    for name in ("glob", "central", "load", "mesh_int", "mesh_real", "tables", "mean_k", "brg", "roller_cs"):
        a = np.ascontiguousarray(getattr(system, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    h.update(np.float64(system.gearbox.chain.fit_clearance).tobytes())  # the continuation's start
    if q0 is not None:
        h.update(b"q0")
        h.update(np.ascontiguousarray(q0, dtype=float).tobytes())
    return h.hexdigest()


def cache_dir() -> Path | None:
    """Where solutions are kept on disk: ``$PLANETSCOPE_STATIC_CACHE``, else beside numba's cache; None: nowhere.

    Numba's cache is ``$NUMBA_CACHE_DIR`` or this package's ``__pycache__``; the
    solutions go to a ``static`` folder there, if it can be written.
    """
    setting = os.environ.get(CACHE_ENV, "")
    if setting == "0":
        return None
    if setting:
        base = Path(setting)
    elif os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"]) / "planetscope-static"
    else:
        base = Path(__file__).resolve().parent / "__pycache__" / "static"
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return base if os.access(base, os.W_OK) else None


def _load(path: Path) -> StaticState | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            return StaticState(
                q=data["q"],
                mesh_forces=data["mesh_forces"],
                chain_forces=data["chain_forces"],
                planet_to_pin=data["planet_to_pin"],
                residual_n=float(data["residual_n"]),
            )
    except (OSError, KeyError, ValueError):
        return None


def _store(folder: Path, key: str, state: StaticState) -> None:
    tmp = folder / f".{key}.{os.getpid()}.tmp.npz"
    try:
        np.savez(
            tmp,
            q=state.q,
            mesh_forces=state.mesh_forces,
            chain_forces=state.chain_forces,
            planet_to_pin=state.planet_to_pin,
            residual_n=np.float64(state.residual_n),
        )
        os.replace(tmp, folder / f"{key}.npz")
        files = list(folder.glob("*.npz"))
        if len(files) > DISK_CACHE_FILES:
            files.sort(key=lambda p: p.stat().st_mtime)
            for old in files[: len(files) // 2]:
                old.unlink(missing_ok=True)
    except OSError:
        tmp.unlink(missing_ok=True)


def clear_memo() -> None:
    """Forget the solutions kept in this process (the disk's stay)."""
    _memo.clear()


def solve_static(system: System, q0: np.ndarray | None = None, *, cache: bool = True) -> StaticState:
    """Static equilibrium of ``system`` at t = 0 under mean mesh stiffness, with continuation.

    With ``cache`` (the default), a solution of the same arrays found earlier, in
    this process or on disk (:func:`cache_dir`), is returned instead of solving
    again: the same floats. The returned arrays are the caller's own.

    Raises
    ------
    EquilibriumError
        When the residual stays above :data:`RESIDUAL_TOLERANCE_N`.
    """
    if not cache:
        return _solve_static(system, q0)
    key = static_key(system, q0)
    state = _memo.get(key)
    if state is not None:
        _memo.move_to_end(key)
        return state.copy()
    folder = cache_dir()
    state = _load(folder / f"{key}.npz") if folder is not None and (folder / f"{key}.npz").is_file() else None
    if state is None:
        state = _solve_static(system, q0)
        if folder is not None:
            _store(folder, key, state)
    _memo[key] = state
    if len(_memo) > MEMO_SIZE:
        _memo.popitem(last=False)
    return state.copy()
