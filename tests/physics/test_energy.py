"""Energy, dissipation, drift and modal checks of the assembled equations (docs/model.md §3, §5, §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model import Gearbox, OperatingPoint, simulate
from model.physics import kernel as K
from model.physics import layout as L
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static, static_system
from tests.physics.bore_friction import assert_matches_report, bore_from_states, reported_at_states


def _static_jacobian(system, q, step=1e-9):
    """−∂Q/∂q at rest by central differences [N/m]: the tangent stiffness matrix."""
    args = system.force_args()
    diag = np.empty(L.diag_size(system.planets))
    n = q.size
    jac = np.empty((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = step
        jac[:, j] = -(K.static_forces(q + dq, 0.0, *args, diag) - K.static_forces(q - dq, 0.0, *args, diag)) / (
            2 * step
        )
    return jac


def conservative_system(faults=None):
    """The undamped, frictionless system at frozen geometry with constant mesh stiffness and no tooth separation.

    Speeds are set to zero in the kernel's time terms (geometry frozen at
    t = 0), so the system is autonomous and conserves E = T + V exactly.
    """
    system = static_system(assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), faults or {}))
    glob = system.glob.copy()
    glob[[L.G_OMEGA_C, L.G_OMEGA_ROLLER, L.G_OMEGA_IMB, L.G_OMEGA_M, L.G_MESH_HZ]] = 0.0
    glob[L.G_LINEAR_MESH] = 1.0
    central = system.central.copy()
    central[:, 1] = 0.0
    mesh_real = system.mesh_real.copy()
    mesh_real[:, L.M_DAMPING] = 0.0
    mesh_real[:, L.M_E_AMP] = 0.0
    brg = system.brg.copy()
    brg[:, [L.B_CB, L.B_CPIN, L.B_CD, L.B_GAMMA, L.B_IMB]] = 0.0
    brg[:, L.B_EPS] = 0.0  # no roller clearance
    return system.with_arrays(glob=glob, central=central, mesh_real=mesh_real, brg=brg)


def _energy(system, y):
    return K.energy_at(
        0.0,
        y,
        system.mass,
        system.glob,
        system.central,
        system.load,
        system.mesh_int,
        system.mesh_real,
        system.tables,
        system.mean_k,
        system.brg,
        system.roller_cs,
    )


def potential_from_docs(q, names, gearbox, operating_point, faults):
    """V(q) [J] of :func:`conservative_system` at t = 0, written from docs/model.md alone (numpy, no kernel code).

    The deflections come from the geometry: ψ_n = ψ_0 + 2π(n − 1)/N (Eq. 45),
    the lines of action ψ_sn = ψ_n − α, ψ_rn = ψ_n + α (Eqs. 19, 21), the
    mesh deflections of Eqs. (18), (20) with the mean error ē, the pin point
    of Eq. (72), the roller angles φ_nj = ψ_n + 2π(j − 1)/J of Eq. (2) with no
    roller clearance, the fit (Eq. 8) and bore (Eq. 12) springs of the state
    of §5.3, and the work of the torques of Eq. (85). Energies: ½ k δ² for
    springs and the (never separating) meshes, k_b δ^(ν+1)/(ν+1) for a Hertz
    contact, ½ k_r (r − c_n)² in the bore.
    """
    x = dict(zip(names, q, strict=True))
    g, b, ch = gearbox.gears, gearbox.bearing, gearbox.chain
    planets = g.planets
    alpha = g.pressure_angle_rad
    r_s = g.module_m * g.sun_teeth / 2  # (52)
    r_c = g.module_m * (g.sun_teeth + g.ring_teeth) / 4  # (52), (54)
    r_bs = r_s * math.cos(alpha)  # (53)
    t_in = operating_point.power_w / (2 * math.pi * operating_point.speed_rpm / 60)  # (83)
    t_out = t_in * g.sun_teeth / (g.sun_teeth + g.ring_teeth)  # (84)
    energy = -(-t_in / r_c) * x["u_c"] - (t_out / r_bs) * x["u_s"]  # −Q_load·q, Eq. (85)
    for member, body in (("c", gearbox.carrier), ("r", gearbox.ring), ("s", gearbox.sun)):
        energy += 0.5 * body.support_stiffness * (x[f"x_{member}"] ** 2 + x[f"y_{member}"] ** 2)
        energy += 0.5 * body.torsional_support_stiffness * x[f"u_{member}"] ** 2
    k_bar, e_bar = g.mean_mesh_stiffness, g.transmission_error_mean
    for n in range(1, planets + 1):
        psi = gearbox.initial_carrier_angle_rad + 2 * math.pi * (n - 1) / planets  # (45) at t = 0
        xp, yp, up = x[f"x_p{n}"], x[f"y_p{n}"], x[f"u_p{n}"]
        for member, psi_i, sign in (("s", psi - alpha, 1.0), ("r", psi + alpha, -1.0)):  # (19), (21)
            delta = (
                -(x[f"x_{member}"] - xp) * math.sin(psi_i)
                + (x[f"y_{member}"] - yp) * math.cos(psi_i)
                + x[f"u_{member}"]
                + sign * up
                - e_bar
            )  # (18), (20)
            energy += 0.5 * k_bar * delta**2
        xi, yi, xo, yo = x[f"x_i{n}"], x[f"y_i{n}"], x[f"x_o{n}"], x[f"y_o{n}"]
        x_pin = x["x_c"] - x["u_c"] * math.sin(psi)  # (72)
        y_pin = x["y_c"] + x["u_c"] * math.cos(psi)
        energy += 0.5 * ch.pin_stiffness * ((xi - x_pin) ** 2 + (yi - y_pin) ** 2)  # (74)
        phi = psi + 2 * math.pi * np.arange(b.rollers) / b.rollers  # (2) at t = 0
        d = (xi - xo) * np.cos(phi) + (yi - yo) * np.sin(phi)  # (1), ε_b = 0 here
        nu = b.contact_exponent
        energy += np.sum(b.contact_stiffness * np.clip(d, 0.0, None) ** (nu + 1) / (nu + 1))  # (4)
        degree = faults.get(n, 0.0)
        k_d = ch.fit_stiffness_loose if degree > 0 else ch.fit_stiffness_normal
        clearance = ch.fit_clearance + degree / 100 * ch.max_eccentric_distance  # (75)
        dx, dy = xo - xp, yo - yp  # (9)
        energy += 0.5 * k_d * (dx**2 + dy**2)  # (8)
        r = math.hypot(dx, dy)
        if r > clearance:
            energy += 0.5 * ch.bore_contact_stiffness * (r - clearance) ** 2  # (12)
    return energy


@pytest.mark.parametrize("faults", [{}, {1: 40.0}])
def test_forces_are_the_gradient_of_the_potential(faults):
    """Q = −∂V/∂q for the conservative parts, V written from docs/model.md by :func:`potential_from_docs`.

    The kernel's forces and its own potential share the mesh geometry (the
    line-of-action projection, its angles and signs), so comparing those two
    would pass with any error in it; V here is the doc's, so the kernel's
    forces must be the gradient of the doc's deflections. It must also equal
    the kernel's potential (one more check that they describe one system).
    """
    system = conservative_system(faults)
    box, op = system.gearbox, system.operating_point
    names = system.dof_names()
    q0 = solve_static(system).q
    rng = np.random.default_rng(7)
    diag = np.empty(L.diag_size(system.planets))
    args = system.force_args()
    zeros = np.zeros(system.n_dof)
    for _ in range(3):
        q = q0 + rng.normal(scale=2e-5, size=q0.size)
        forces = K.static_forces(q, 0.0, *args, diag)
        grad = np.empty_like(q)
        for j in range(q.size):
            dq = np.zeros_like(q)
            dq[j] = 1e-9
            grad[j] = (
                potential_from_docs(q + dq, names, box, op, faults)
                - potential_from_docs(q - dq, names, box, op, faults)
            ) / 2e-9
        # central differences of V ~ 1e3 J at 1e-9 m: the error is ~1e-3 N against forces of 1e5 N
        np.testing.assert_allclose(forces, -grad, atol=1e-6 * np.abs(forces).max())
        # the same number as the kernel's V, to round-off of its ~1e3 J terms
        assert potential_from_docs(q, names, box, op, faults) == pytest.approx(
            _energy(system, np.concatenate([q, zeros])), rel=1e-9, abs=1e-9
        )


@pytest.mark.parametrize("faults", [{}, {1: 40.0}])
def test_undamped_system_conserves_energy(faults):
    """Started off equilibrium, the conservative system keeps E = T + V over 0.1 s (> 2 periods of the lowest mode).

    RK4 at h = 1/(40 × 5120) s resolves the top mode (3.6 kHz) at h ω ≈ 0.11,
    where its energy error is below (hω)⁶/72 ≈ 3e-8 per step; 20 480 steps keep
    the drift of the vibration energy below 1e-5 of it.
    """
    system = conservative_system(faults)
    q0 = solve_static(system).q
    rng = np.random.default_rng(3)
    y = np.concatenate([q0, rng.normal(scale=1e-3, size=system.n_dof)])  # ~1 mm/s of every dof
    e_static = _energy(system, np.concatenate([q0, np.zeros(system.n_dof)]))
    e0 = _energy(system, y)
    vibration_energy = e0 - e_static
    assert vibration_energy > 0
    samples = 512
    ring_acc = np.empty((samples, 2))
    diag = np.empty((samples, L.diag_size(system.planets)))
    states = np.empty((samples, 2 * system.n_dof))
    K.integrate_rk4(y, 0.0, 5120.0, 40, samples, *system.kernel_args(), ring_acc, diag, states, 1)
    energies = np.array([_energy(system, s) for s in states] + [_energy(system, y)])
    drift = np.max(np.abs(energies - e0)) / vibration_energy
    assert drift < 1e-5, drift
    # and the motion really happened: the displacements left the equilibrium
    assert np.max(np.abs(states[:, : system.n_dof] - q0)) > 1e-7


def test_damping_dissipates_energy():
    """With the model's damping switched back on, the same start loses vibration energy monotonically in trend."""
    cons = conservative_system()
    full = static_system(assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {}))
    damped = cons.with_arrays(central=full.central, mesh_real=full.mesh_real.copy())
    mesh_real = damped.mesh_real
    mesh_real[:, L.M_E_AMP] = 0.0
    brg = cons.brg.copy()
    brg[:, [L.B_CB, L.B_CPIN, L.B_CD]] = full.brg[:, [L.B_CB, L.B_CPIN, L.B_CD]]
    damped = damped.with_arrays(brg=brg, mesh_real=mesh_real)
    q0 = solve_static(damped).q
    y = np.concatenate([q0, np.random.default_rng(3).normal(scale=1e-3, size=damped.n_dof)])
    e_static = _energy(damped, np.concatenate([q0, np.zeros(damped.n_dof)]))
    e0 = _energy(damped, y) - e_static
    samples = 512
    states = np.empty((samples, 2 * damped.n_dof))
    K.integrate_rk4(
        y,
        0.0,
        5120.0,
        6,
        samples,
        *damped.kernel_args(),
        np.empty((samples, 2)),
        np.empty((samples, L.diag_size(damped.planets))),
        states,
        1,
    )
    e_end = _energy(damped, y) - e_static
    assert e_end < 0.05 * e0


@pytest.fixture(scope="module")
def loose_records():
    """Planet 1 at 10, 40, 75 % (bore contact, down to a light one near its loss) and 90 % (no contact, docs/model.md
    §5.3: beyond about 7 mm only k_d,loose carries the load): 2 s records, every 8th state kept (1280 states)."""
    return {
        degree: simulate("paper-2mw", faults={1: degree}, duration_s=2.0, state_stride=8)
        for degree in (10.0, 40.0, 75.0, 90.0)
    }


@pytest.mark.parametrize("degree", [10.0, 40.0, 75.0, 90.0])
def test_friction_only_dissipates(loose_records, degree):
    """The bore contact and its friction, recomputed from the saved states (Eqs. 9–13b, 75, 77–79), are what the
    record reports; the total friction power −G_T Δv is never positive, nothing acts without contact, and the
    power into the vibration −G_T (Δv − R_o Ω_slip) drains energy on average wherever the ring touches.

    The instantaneous vibratory part swings both ways (the vibration velocity
    alternates while the creep keeps G_T's sign); over the record it must be
    negative, as docs/model.md §5.4 requires of Δv's rotational terms.
    """
    result = loose_records[degree]
    bore = bore_from_states(result)
    assert_matches_report(result, bore)
    # dissipation at every saved state, on the reconstruction (so it holds whatever the kernel reports) ...
    assert np.all(bore.total_power <= 0.0)
    # ... and at every sample of the record: P_tot = P_vib − G_T R_o Ω_slip, with Ω_slip = −s Ω_p of Eq. (77)
    box = result.gearbox
    omega_p = -2 * math.pi * box.gears.ring_teeth * result.operating_point.speed_rpm / 60 / box.gears.planet_teeth
    creep = box.bearing.outer_ring_radius * (-box.chain.slip_ratio * omega_p)
    assert creep == pytest.approx(0.056, rel=0.01)  # docs/model.md §5.4: R_o |Ω_slip| = 0.056 m/s
    total = result.friction_power[:, 0] - result.bore_friction_force[:, 0] * creep
    assert total.max() <= 0.0
    # no contact, no force: wherever r ≤ c_n the reported G_N, G_T and power are exactly zero
    apart = ~bore.contact
    for name in ("bore_normal_force", "bore_friction_force", "friction_power"):
        assert np.all(reported_at_states(result, getattr(result, name))[apart] == 0.0), name
    # tight rings (planets 2, 3) do not slide: their fit is closed by the load (G_N > 0) but G_T = 0
    assert np.all(bore.contact[:, 1:]) and np.all(result.bore_normal_force[:, 1:] > 0.0)
    assert np.all(result.bore_friction_force[:, 1:] == 0.0) and np.all(result.friction_power[:, 1:] == 0.0)
    if degree < 80.0:
        assert np.all(bore.contact[:, 0]), "the loose ring keeps bore contact up to about 7 mm"
        assert result.friction_power[:, 0].mean() < 0.0
        # the creep saturates the law (v_ε = 1 mm/s against Δv ≈ 56 mm/s): |G_T| = μ_f G_N to tanh(56) − 1 ≈ 1e-48,
        # so the friction acts in full and is not zero by accident
        assert np.abs(result.bore_friction_force[:, 0]) == pytest.approx(
            box.chain.friction_coefficient * result.bore_normal_force[:, 0], rel=1e-6
        )
    else:
        assert not np.any(bore.contact[:, 0]), "at 9 mm the loose ring no longer touches the bore"


def test_gyroscopic_terms_negligible():
    """docs/model.md §2: ω_c² m / k < 1e-4 for every coordinate (k: its diagonal tangent stiffness)."""
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {1: 90.0})
    static = static_system(system)
    q = solve_static(system).q
    k_diag = np.diag(_static_jacobian(static, q))
    omega_c = OperatingPoint(12.0, 2.0e6).carrier_rad_s
    ratio = omega_c**2 * system.mass / k_diag
    assert np.all(k_diag > 0)
    assert ratio.max() < 1e-4, dict(zip(system.dof_names(), ratio, strict=True))


def test_natural_frequencies_and_no_rigid_body_mode():
    """Lowest natural frequency about 23 Hz (no rigid-body mode), highest about 3.6 kHz (docs/model.md §6, §9).

    Undamped modes of the tangent stiffness at the healthy static equilibrium;
    'about' is read as ± 10 %.
    """
    system = assemble(Gearbox(), OperatingPoint(12.0, 2.0e6), {})
    static = static_system(system)
    q = solve_static(system).q
    stiffness = _static_jacobian(static, q)
    stiffness = 0.5 * (stiffness + stiffness.T)
    m_half = 1.0 / np.sqrt(system.mass)
    eig = np.linalg.eigvalsh(m_half[:, None] * stiffness * m_half[None, :])
    assert eig.min() > 0, "a rigid-body or unstable mode"
    freqs = np.sqrt(eig) / (2 * math.pi)
    assert freqs.min() == pytest.approx(23.0, rel=0.10)
    assert freqs.max() == pytest.approx(3600.0, rel=0.10)


@pytest.mark.slow
@pytest.mark.parametrize("degree", [0, 40])
def test_no_drift_over_30_s(degree):
    """No coordinate drifts over a 30 s record, seen in the carrier frame (fixed-frame static deflections turn at f_c).

    Mean of the first and the last 5 s of every coordinate agree to 1 % of
    its static deflection plus 10 % of its vibration (standard deviation over
    the record): coordinates that the symmetric healthy train barely deflects
    (carrier, ring translations) are judged against their vibration, whose
    window means agree only to the slow roller-position modulation.
    """
    result = simulate("paper-2mw", faults={1: degree} if degree else {}, duration_s=30.0, state_stride=64)
    n_dof = len(result.dof_names)
    q = result.states[:, :n_dof].copy()
    t = result.settle_s + np.arange(q.shape[0]) * result.state_stride / result.fs_hz
    angle = result.operating_point.carrier_rad_s * t
    c, s = np.cos(angle), np.sin(angle)
    names = result.dof_names
    for i, name in enumerate(names):
        if name.startswith("x_"):  # (x, y) pairs to the carrier frame
            x, y = q[:, i].copy(), q[:, i + 1].copy()
            q[:, i], q[:, i + 1] = c * x + s * y, -s * x + c * y
    static = result.static.q.copy()
    window = int(5.0 * result.fs_hz / result.state_stride)
    first, last = q[:window].mean(axis=0), q[-window:].mean(axis=0)
    scale = np.abs(static)
    for i, name in enumerate(names):
        if name.startswith("x_"):
            scale[i] = scale[i + 1] = math.hypot(static[i], static[i + 1])
    drift = np.abs(last - first) / (0.01 * scale + 0.1 * q.std(axis=0))
    assert drift.max() < 1.0, dict(zip(names, np.round(drift, 3), strict=True))
