"""The static equilibrium kept per operating point (model/physics/equilibrium.py): a kept solution is
the solver's own floats, its key sees every array the solve reads, and a caller cannot spoil it."""

from __future__ import annotations

import numpy as np
import pytest

from model import Gearbox, OperatingPoint
from model.physics import equilibrium as E
from model.physics import kernel as K
from model.physics import layout as L
from model.physics.assembly import assemble

FIELDS = ("q", "mesh_forces", "chain_forces", "planet_to_pin")


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv(E.CACHE_ENV, str(tmp_path))
    E.clear_memo()
    yield tmp_path
    E.clear_memo()


def _same(a: E.StaticState, b: E.StaticState) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS) and a.residual_n == b.residual_n


def test_kept_solutions_are_the_solvers_floats(cache_dir):
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.0})
    solved = E.solve_static(system, cache=False)
    first = E.solve_static(system)  # solves, keeps in memory and on disk
    assert len(list(cache_dir.glob("*.npz"))) == 1
    again = E.solve_static(system)  # from memory
    E.clear_memo()
    from_disk = E.solve_static(system)  # from disk
    assert _same(first, again) and _same(first, from_disk)
    # two solves agree to rounding only: the fast-math reductions of the force loop may sum in another
    # order when numpy hands the kernel differently aligned arrays
    for f in FIELDS:
        np.testing.assert_allclose(
            getattr(solved, f), getattr(first, f), rtol=1e-12, atol=1e-12 * np.abs(getattr(first, f)).max()
        )


def test_a_caller_cannot_spoil_a_kept_solution(cache_dir):
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {})
    state = E.solve_static(system)
    reference = state.q.copy()
    state.q[:] = 0.0
    state.mesh_forces[:] = 0.0
    assert np.array_equal(E.solve_static(system).q, reference)


def test_the_key_sees_every_input(cache_dir):
    base = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.0})
    key = E.static_key(base)
    assert E.static_key(assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.0})) == key
    others = [
        assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.000001}),
        assemble(Gearbox(), OperatingPoint(12.0, 2.1e6), {1: 40.0}),
        assemble(Gearbox(), OperatingPoint(12.5, 2.0e6), {1: 40.0}),
        assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {2: 40.0}),
        assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.0}, {"p1": 0.05, "p1_phase_rad": 1.0}),
    ]
    for name in ("glob", "central", "load", "mesh_real", "mean_k", "brg", "roller_cs", "tables"):
        changed = getattr(base, name).copy()
        changed.flat[0] = changed.flat[0] * (1 + 1e-9) + 1e-300
        others.append(base.with_arrays(**{name: changed}))
    keys = {E.static_key(s) for s in others}
    assert key not in keys and len(keys) == len(others)
    assert E.static_key(base, np.zeros(base.n_dof)) != key


def test_failures_are_not_kept(cache_dir, monkeypatch):
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {})
    monkeypatch.setattr(E, "RESIDUAL_TOLERANCE_N", -1.0)  # no solution is good enough
    for _ in range(2):
        with pytest.raises(E.EquilibriumError):
            E.solve_static(system)
    assert not list(cache_dir.glob("*.npz"))


def test_disk_cache_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv(E.CACHE_ENV, "0")
    assert E.cache_dir() is None
    E.clear_memo()
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {})
    kept = E.solve_static(system)
    assert _same(E.solve_static(system), kept)  # kept in memory all the same
    assert not list(tmp_path.iterdir())
    E.clear_memo()


def test_jacobian_is_scipys_two_point_rule():
    """kernel.static_jacobian is scipy's approx_derivative('2-point') to the last bit."""
    from scipy.optimize._numdiff import approx_derivative

    system = E.static_system(assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 40.0}))
    args = system.force_args()
    diag = np.empty(L.diag_size(system.planets))
    x = E.solve_static(system, cache=False).q / E._Q_SCALE
    x = x + np.random.default_rng(3).normal(scale=0.05, size=x.size)

    def residual(z):
        return K.static_forces(z * E._Q_SCALE, 0.0, *args, diag) / E._F_SCALE

    ours = K.static_jacobian(x, E._Q_SCALE, E._F_SCALE, *args)
    theirs = approx_derivative(residual, x, method="2-point", f0=residual(x))
    assert np.array_equal(ours, theirs)
