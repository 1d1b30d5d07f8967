"""The kernel's shortcuts compute what the plain formulas compute (docs/model.md §10.1).

- the Hertz law d^(10/9) without exp/log (``hertz.pow_10_9``): its error bound over
  the whole range where the result is a normal float64, proven from the seed's bound
  and the iteration's error map, and checked against extended precision;
- the time terms from rotors (``time_terms.fill_time_terms``): the same angles as the
  trigonometry of each angle;
- the stepper (``kernel.integrate_rk4``): the same classical RK4 as a plain loop over
  ``kernel.rhs``;
- the mesh stiffness table by an inverse FFT (``elements.mesh_stiffness_table``): the
  Fourier series of Eq. (34) at the table's phases.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest
from numba import njit

from model import Gearbox, OperatingPoint
from model.physics import hertz
from model.physics import kernel as K
from model.physics import layout as L
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static
from model.physics.time_terms import time_terms

#: The seed's documented relative error bounds (hertz._SEED_OFFSET).
SEED_LOW, SEED_HIGH = -0.032, 0.029
#: Where d^(10/9) is a normal float64 (and the fast path claims its bound): 2^-919 ≤ d ≤ 2^921.
LOW_EXP, HIGH_EXP = -919, 921


@njit(cache=True)
def _seed_error_extremes(exponents, per_binade):
    """min and max of z_0 d^(1/9) − 1 over ``per_binade`` mantissas in each binade 2^e."""
    lo = 1.0
    hi = -1.0
    for e in exponents:
        for i in range(per_binade + 1):
            d = math.ldexp(1.0 + i / per_binade, e) if i < per_binade else math.ldexp(1.0, e + 1) * (1 - 2.0**-53)
            z = hertz.hertz_seed(d)
            # d^(1/9) z − 1 without loss: z = 2^k y with y near 2^(−e/9)
            err = math.exp(math.log(d) / 9.0 + math.log(z)) - 1.0
            lo = min(lo, err)
            hi = max(hi, err)
    return lo, hi


@njit(cache=True)
def _pow_many(d, out):
    for i in range(d.shape[0]):
        out[i] = hertz.pow_10_9(d[i])


def _coefficients(terms: int) -> list[Fraction]:
    """Taylor coefficients of (1 − r)^(−1/9)."""
    c = [Fraction(1)]
    for k in range(1, terms):
        c.append(c[-1] * (Fraction(1, 9) + k - 1) / k)
    return c


def _step_error(r: Decimal, c: list[Decimal]) -> Decimal:
    """r' = 1 − (1 − r) P(r)^9: the residual after one step z ← z P(r) of pow_10_9 (60-digit decimals)."""
    p = Decimal(0)
    for ck in reversed(c):
        p = p * r + ck
    return 1 - (1 - r) * p**9


def test_hertz_seed_bound_over_every_binade():
    """The seed's relative error, sampled at 2049 mantissas in every binade of the claimed range.

    Between samples 1/2048 apart the error can move by at most its slope (< 1 in
    log units) times the spacing, so the bound below holds with a margin of 5e-4.
    """
    lo, hi = _seed_error_extremes(np.arange(LOW_EXP, HIGH_EXP + 1), 2048)
    assert SEED_LOW + 5e-4 < lo < 0.0 < hi < SEED_HIGH - 5e-4, (lo, hi)


def test_hertz_iteration_error_map():
    """Two steps take the seed's residual r_0 = 1 − d z_0^9 below 1e-22: the result is rounding only.

    The step's error map r → 1 − (1 − r) P(r)^9 is a polynomial that grows with |r|
    on each side of 0; it is evaluated in 60-digit decimals (1 − … cancels 24
    digits at the second step) at the ends of the seed's interval and on a grid
    between them.
    """
    exact = _coefficients(6)
    assert [float(x) for x in exact[1:]] == [hertz._C1, hertz._C2, hertz._C3, hertz._C4, hertz._C5]
    with localcontext() as ctx:
        ctx.prec = 60
        c = [Decimal(x.numerator) / Decimal(x.denominator) for x in exact]
        r_low = 1 - (1 + Decimal(str(SEED_HIGH))) ** 9  # seed too large: r < 0
        r_high = 1 - (1 + Decimal(str(SEED_LOW))) ** 9  # seed too small: r > 0
        grid = [r_low + (r_high - r_low) * i / 400 for i in range(401)]
        first = max(abs(_step_error(r, c)) for r in grid)
        assert first < Decimal("2e-4"), first
        grid = [-first + 2 * first * i / 400 for i in range(401)]
        second = max(abs(_step_error(r, c)) for r in grid)
        assert second < Decimal("1e-22"), second


def test_hertz_power_against_extended_precision():
    """≤ 4e-15 relative over the whole normal range and the physical range of roller deflections.

    (exp(e log d), the formula it replaces, is off by up to 1.4e-13 relative over the same range.)
    """
    rng = np.random.default_rng(2026)
    parts = [
        np.ldexp(1.0, rng.integers(LOW_EXP, HIGH_EXP, 400_000)) * rng.uniform(1.0, 2.0, 400_000),
        10.0 ** rng.uniform(-12.0, -2.0, 400_000),  # roller deflections [m]
        np.ldexp(1.0, np.arange(LOW_EXP, HIGH_EXP + 1)),  # binade edges
        np.nextafter(np.ldexp(1.0, np.arange(LOW_EXP + 1, HIGH_EXP + 1)), 0.0),
    ]
    d = np.concatenate(parts)
    out = np.empty_like(d)
    _pow_many(d, out)
    ref = d.astype(np.longdouble) ** (np.longdouble(10) / np.longdouble(9))
    rel = np.abs((out.astype(np.longdouble) - ref) / ref).astype(float)
    assert rel.max() <= 4e-15, rel.max()


def test_hertz_power_outside_contact():
    d = np.array([0.0, -1e-6, -np.inf, np.nan, 2.0**-1000, 5e-324, hertz.HERTZ_TINY])
    out = np.empty_like(d)
    _pow_many(d, out)
    np.testing.assert_array_equal(out[:6], 0.0)
    assert out[6] == pytest.approx(hertz.HERTZ_TINY ** (10 / 9), rel=1e-14)


def test_other_contact_exponents_take_the_general_law():
    """A ball bearing (ν = 3/2) goes through exp/log: forces agree with k_b δ^ν summed by hand."""
    system = assemble(Gearbox.from_dict({"bearing": {"contact_exponent": 1.5}}), OperatingPoint(12.0, 2.0e6), {})
    q = np.zeros(system.n_dof)
    p = L.CENTRAL_DOFS
    q[p + L.PXI], q[p + L.PYI] = 8e-5, -3e-5
    diag = np.empty(L.diag_size(system.planets))
    args = system.force_args()
    out = K.static_forces(q, 0.0, *args, diag)
    psi0 = system.brg[0, L.B_PSI0]
    phi = psi0 + 2 * np.pi * np.arange(system.gearbox.bearing.rollers) / system.gearbox.bearing.rollers
    d = 8e-5 * np.cos(phi) - 3e-5 * np.sin(phi) - system.gearbox.bearing.radial_clearance
    f = system.gearbox.bearing.contact_stiffness * np.where(d > 0, np.abs(d) ** 1.5, 0.0)
    pin_x = system.brg[0, L.B_KPIN] * 8e-5
    expected_fx = -(f * np.cos(phi)).sum() - pin_x
    assert (d > 0).sum() >= 3
    assert out[p + L.PXI] == pytest.approx(expected_fx, rel=1e-12)


def _reference_time_terms(t, system):
    """The time terms of docs/model.md §10.1, each angle's trigonometry in extended precision."""
    ld = np.longdouble
    glob, brg, mesh_real = system.glob, system.brg, system.mesh_real
    wc, wr, wi, wm, wp = (ld(glob[k]) for k in (L.G_OMEGA_C, L.G_OMEGA_ROLLER, L.G_OMEGA_IMB, L.G_OMEGA_M, L.G_OMEGA_P))
    t = ld(t)
    psi0 = brg[:, L.B_PSI0].astype(ld)
    tp = {
        "cos_psi": np.cos(psi0 + wc * t),
        "sin_psi": np.sin(psi0 + wc * t),
        "cos_roller": np.cos(psi0 + wr * t),
        "sin_roller": np.sin(psi0 + wr * t),
        "cos_imb": np.cos(psi0 + wi * t),
        "sin_imb": np.sin(psi0 + wi * t),
    }
    phase = wm * t + 2 * ld(np.pi) * mesh_real[:, L.M_GAMMA].astype(ld)
    ecc = wp * t + mesh_real[:, L.M_ECC_PHASE].astype(ld)
    e = mesh_real[:, L.M_E_MEAN] + mesh_real[:, L.M_E_AMP] * np.sin(phase) + mesh_real[:, L.M_ECC_AMP] * np.sin(ecc)
    edot = mesh_real[:, L.M_E_AMP] * wm * np.cos(phase) + mesh_real[:, L.M_ECC_AMP] * wp * np.cos(ecc)
    load = (
        1
        + glob[L.G_RIPPLE_A1] * np.sin(wc * t + ld(glob[L.G_RIPPLE_PHI1]))
        + glob[L.G_RIPPLE_A3] * np.sin(3 * wc * t + ld(glob[L.G_RIPPLE_PHI3]))
    )
    return tp, e, edot, load


@pytest.mark.parametrize("t", [0.0, 0.37, 1.5, 31.0, 599.9])
def test_time_terms_from_rotors_are_the_angles(t):
    """Rotor products give each angle to a few ulp of ω t, as the trigonometry of ψ_0 + ω t does."""
    box = Gearbox.from_dict(
        {
            "errors": {
                "planet_eccentricity_m": [2e-5, 0, 1e-5],
                "planet_eccentricity_phase_rad": [0.3, 0, 2.0],
                "pin_tangential_error_m": [1e-4, 0, 0],
            }
        }
    )
    system = assemble(
        box, OperatingPoint(12.0, 2.0e6), {1: 40.0}, {"p1": 0.05, "p1_phase_rad": 0.4, "p3": 0.02, "p3_phase_rad": 1.1}
    )
    tm = np.empty((system.mesh_int.shape[0], L.TM_SIZE))
    tp = np.empty((system.planets, L.TP_SIZE))
    time_terms(t, system.glob, system.mesh_int, system.mesh_real, system.tables, system.mean_k, system.brg, tm, tp)
    ref_tp, e, edot, load = _reference_time_terms(t, system)
    # the argument ω t itself carries the rounding of a float64 product
    tol = 8 * 2.0**-52 * max(1.0, float(system.glob[L.G_OMEGA_M]) * t)
    for col, key in (
        (L.P_COS_PSI, "cos_psi"),
        (L.P_SIN_PSI, "sin_psi"),
        (L.P_COS_ROLLER, "cos_roller"),
        (L.P_SIN_ROLLER, "sin_roller"),
        (L.P_COS_IMB, "cos_imb"),
        (L.P_SIN_IMB, "sin_imb"),
    ):
        np.testing.assert_allclose(tp[:, col], ref_tp[key].astype(float), rtol=0, atol=tol, err_msg=key)
    scale = np.abs(system.mesh_real[:, L.M_E_AMP]).max() + np.abs(system.mesh_real[:, L.M_ECC_AMP]).max()
    np.testing.assert_allclose(tm[:, L.T_E], e.astype(float), rtol=0, atol=tol * scale)
    np.testing.assert_allclose(
        tm[:, L.T_EDOT], edot.astype(float), rtol=0, atol=tol * scale * float(system.glob[L.G_OMEGA_M])
    )
    np.testing.assert_allclose(tp[:, L.P_LOAD], float(load), rtol=0, atol=tol)


@pytest.mark.parametrize("faults", [{}, {1: 40.0}])
def test_stepper_is_plain_rk4_on_rhs(faults):
    """integrate_rk4 (rotors, inlined elements) against a plain RK4 loop over kernel.rhs, 64 samples.

    Both are the same method on the same equations; they differ by rounding
    only (relative 1e-12 of the largest value, the golden records' tolerance).
    """
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), faults)
    static = solve_static(system)
    fs, substeps, samples = 5120.0, 3, 64
    y0 = np.concatenate([static.q, np.zeros(system.n_dof)])
    args = system.kernel_args()
    n = system.n_dof
    acc = np.empty((samples, 2))
    diag = np.empty((samples, L.diag_size(system.planets)))
    states = np.empty((samples, 2 * n))
    y = y0.copy()
    K.integrate_rk4(y, 0.3, fs, substeps, samples, *args, acc, diag, states, 1)
    h = 1.0 / (fs * substeps)
    yr = y0.copy()
    ref_acc = np.empty_like(acc)
    for step in range(samples * substeps):
        t = 0.3 + step * h
        k1 = K.rhs(t, yr, *args)
        if step % substeps == 0:
            ref_acc[step // substeps] = k1[n + L.XR], k1[n + L.YR]
        k2 = K.rhs(t + 0.5 * h, yr + 0.5 * h * k1, *args)
        k3 = K.rhs(t + 0.5 * h, yr + 0.5 * h * k2, *args)
        k4 = K.rhs(0.3 + (step + 1) * h, yr + h * k3, *args)
        yr = yr + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    np.testing.assert_allclose(acc, ref_acc, rtol=0, atol=1e-12 * np.abs(ref_acc).max())
    np.testing.assert_allclose(y[:n], yr[:n], rtol=0, atol=1e-12 * np.abs(yr[:n]).max())
    np.testing.assert_allclose(y[n:], yr[n:], rtol=0, atol=1e-12 * np.abs(yr[n:]).max())


@pytest.mark.parametrize("contact_ratio", [1.0, 1.37, 1.6, 1.8, 2.0])
@pytest.mark.parametrize("terms, points", [(50, 16384), (7, 4096), (40, 64)])
def test_stiffness_table_is_the_series(contact_ratio, terms, points):
    from model.physics.elements import mesh_stiffness, mesh_stiffness_fourier, mesh_stiffness_table

    k_bar = 1e10
    a, b = mesh_stiffness_fourier(k_bar, contact_ratio, terms)
    series = mesh_stiffness(2 * np.pi * np.arange(points + 1) / points, k_bar, a, b)
    table = mesh_stiffness_table(k_bar, contact_ratio, terms, points)
    assert table.shape == (points + 1,) and table[-1] == pytest.approx(table[0], rel=1e-13)
    np.testing.assert_allclose(table, series, rtol=0, atol=2e-14 * k_bar)
