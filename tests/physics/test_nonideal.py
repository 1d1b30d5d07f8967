"""The healthy-but-not-ideal gearbox: pin errors, per-planet mesh errors, carrier run-out, planet
eccentricity, 1P/3P torque ripple, the load-sharing factor K_γ (docs/model.md §12, Eqs. 100–106).

Every term must be inert at zero (today's signal, tests/physics/golden/), keep the element signs consistent
(forces are the gradient of the potential, the undamped system conserves energy), and reproduce the
static load-sharing behaviour of the references.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from model import CentralMember, Gearbox, ManufacturingErrors, OperatingPoint, TorqueRipple, simulate
from model.diagnosis.templates import bank_key, gearbox_hash
from model.physics import kernel as K
from model.physics import layout as L
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static
from model.physics.parameters import ParameterError, resolve_torque_ripple
from model.physics.time_terms import time_terms
from tests.physics.test_energy import _energy, conservative_system
from tests.support.golden import CASES, MESH_FORCE_STRIDE, simulate_case
from tests.support.golden import DURATION_S as GOLDEN_DURATION_S
from tests.support.golden import PATH as GOLDEN_PATH

OP = OperatingPoint(12.0, 2.0e6)
ALPHA = math.radians(20.0)


def with_errors(**fields) -> Gearbox:
    return Gearbox(errors=ManufacturingErrors(**fields))


def static_ring_forces(gearbox: Gearbox, faults=None) -> np.ndarray:
    return solve_static(assemble(gearbox, OP, faults)).mesh_forces[gearbox.gears.planets :]


def k_gamma(gearbox: Gearbox, faults=None) -> float:
    forces = static_ring_forces(gearbox, faults)
    return float(forces.max() / forces.mean())


# --------------------------------------------------------------------------- inert at zero

ZERO_ERRORS = ManufacturingErrors(
    pin_radial_error_m=(0.0, 0.0, 0.0),
    pin_tangential_error_m=(0.0, 0.0, 0.0),
    mesh_error_offset_m=(0.0, 0.0, 0.0),
    carrier_runout_m=0.0,
    carrier_runout_phase_rad=1.3,
    planet_eccentricity_m=(0.0, 0.0, 0.0),
    planet_eccentricity_phase_rad=(0.4, 0.5, 0.6),
)


@pytest.mark.parametrize("case", sorted(CASES))
def test_zero_errors_and_ripple_reproduce_todays_signal(case):
    """Every new term at zero gives the golden record of MODEL_VERSION to 1e-12 relative.

    Bit-for-bit in most runs; the healthy record can move by ~2e-13 between
    processes (fast-math reductions whose vectorised order depends on array
    alignment, on a state whose symmetric coordinates are ~1e-20 m), hence
    the 1e-12 tolerance.
    """
    golden = np.load(GOLDEN_PATH)
    assert str(golden["model_version"]) == "1.0.0"
    box = dataclasses.replace(Gearbox(), errors=ZERO_ERRORS)
    result = simulate(
        box,
        speed_rpm=12.0,
        power_kw=2000.0,
        faults=CASES[case],
        fs_hz=5120.0,
        duration_s=GOLDEN_DURATION_S,
        torque_ripple={"p1": 0.0, "p1_phase_rad": 0.9, "p3": 0.0, "p3_phase_rad": 2.0},
    )
    sensor = golden[f"{case}_sensor"]
    scale = np.abs(sensor).max()
    np.testing.assert_allclose(result.sensor_acceleration, sensor, rtol=0, atol=1e-12 * scale)
    forces = golden[f"{case}_mesh_forces"]
    np.testing.assert_allclose(
        result.mesh_forces[::MESH_FORCE_STRIDE], forces, rtol=0, atol=1e-12 * np.abs(forces).max()
    )
    # and the default arguments are the same record
    default = simulate_case(case)
    np.testing.assert_allclose(default.sensor_acceleration, sensor, rtol=0, atol=1e-12 * scale)


def test_ideal_gearbox_keeps_its_template_keys():
    """Adding the (all-zero) errors section changes no gearbox identity: the signal did not change.

    The gearbox hash is that of the default gearbox before the section existed (the template
    index finds a turbine's banks by it). Bank keys also hash the bank's format and families,
    which have changed since, so they are checked relative: zero errors keep the key, a
    non-zero error changes it.
    """
    assert gearbox_hash(Gearbox()) == "9360f4cb141ebbed6ffe655a2de30bfcd5afd15aca549fd7272a5b3b529c9aed"
    assert gearbox_hash(dataclasses.replace(Gearbox(), errors=ZERO_ERRORS)) == gearbox_hash(Gearbox())
    assert gearbox_hash(with_errors(pin_tangential_error_m=(1e-5, 0.0, 0.0))) != gearbox_hash(Gearbox())
    point = (12.0, 2000.0, 5120.0, 30.0, (0, 10))
    assert bank_key(dataclasses.replace(Gearbox(), errors=ZERO_ERRORS), *point) == bank_key(Gearbox(), *point)
    assert bank_key(with_errors(pin_tangential_error_m=(1e-5, 0.0, 0.0)), *point) != bank_key(Gearbox(), *point)


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    "fields,path",
    [
        ({"pin_tangential_error_m": (1e-4, 0.0)}, "errors.pin_tangential_error_m"),
        ({"pin_radial_error_m": (0.0, 0.0, 0.0, 0.0)}, "errors.pin_radial_error_m"),
        ({"pin_radial_error_m": (2e-3, 0.0, 0.0)}, "errors.pin_radial_error_m"),
        ({"pin_tangential_error_m": (0.0, -1.5e-3, 0.0)}, "errors.pin_tangential_error_m"),
        ({"pin_tangential_error_m": (0.0, float("nan"), 0.0)}, "errors.pin_tangential_error_m"),
        ({"pin_tangential_error_m": (0.0, "1e-4", 0.0)}, "errors.pin_tangential_error_m"),
        ({"mesh_error_offset_m": (1e-4,)}, "errors.mesh_error_offset_m"),
        ({"carrier_runout_m": -1e-5}, "errors.carrier_runout_m"),
        ({"carrier_runout_m": 2e-3}, "errors.carrier_runout_m"),
        ({"carrier_runout_phase_rad": math.inf}, "errors.carrier_runout_phase_rad"),
        ({"planet_eccentricity_m": (-1e-5, 0.0, 0.0)}, "errors.planet_eccentricity_m"),
        ({"planet_eccentricity_phase_rad": (0.0, 0.0)}, "errors.planet_eccentricity_phase_rad"),
        ({"pin_radial_error_m": (9e-4, 0.0, 0.0), "carrier_runout_m": 9e-4}, "errors.pin_radial_error_m"),
    ],
)
def test_manufacturing_errors_are_validated(fields, path):
    with pytest.raises(ParameterError) as info:
        with_errors(**fields).validate()
    assert info.value.field == path and info.value.message
    # the same through the dict route, with JSON lists
    data = {"errors": {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}}
    with pytest.raises(ParameterError) as info:
        Gearbox.from_dict(data)
    assert info.value.field == path


def test_errors_from_json_are_tuples_hashable_and_round_trip():
    box = Gearbox.from_dict({"errors": {"pin_tangential_error_m": [1e-4, 0, -5e-5], "carrier_runout_m": 1e-5}})
    assert box.errors.pin_tangential_error_m == (1e-4, 0, -5e-5)
    assert isinstance(box.errors.pin_tangential_error_m, tuple)
    assert hash(box) == hash(Gearbox.from_dict(json.loads(json.dumps(box.to_dict()))))
    assert Gearbox.from_dict(json.loads(json.dumps(box.to_dict()))) == box
    assert {box: 1}[Gearbox.from_dict(box.to_dict())] == 1
    with pytest.raises(ParameterError) as info:
        Gearbox.from_dict({"errors": {"pin_error": [0, 0, 0]}})
    assert info.value.field == "errors.pin_error"
    assert Gearbox().errors.is_ideal and ZERO_ERRORS.is_ideal and not box.errors.is_ideal


def test_carrier_runout_is_the_same_rotating_vector_on_every_pin():
    """Eq. (101): e_c at φ_c from planet 1, as radial/tangential errors of pin n at 2π(n−1)/N."""
    errors = ManufacturingErrors(carrier_runout_m=1e-4, carrier_runout_phase_rad=0.3)
    radial, tangential = errors.pin_errors(3)
    for n in range(3):
        theta = 2 * math.pi * n / 3
        # the pin's offset in the carrier frame, back in carrier x-y coordinates, is the same vector
        x = radial[n] * math.cos(theta) - tangential[n] * math.sin(theta)
        y = radial[n] * math.sin(theta) + tangential[n] * math.cos(theta)
        assert (x, y) == pytest.approx((1e-4 * math.cos(0.3), 1e-4 * math.sin(0.3)), abs=1e-18)
    explicit = with_errors(pin_radial_error_m=radial, pin_tangential_error_m=tangential)
    np.testing.assert_allclose(static_ring_forces(Gearbox(errors=errors)), static_ring_forces(explicit), rtol=1e-9)


@pytest.mark.parametrize(
    "spec,path",
    [
        ({"p1": -0.01}, "torque_ripple.p1"),
        ({"p1": 0.6}, "torque_ripple.p1"),
        ({"p3": float("nan")}, "torque_ripple.p3"),
        ({"p1": 0.3, "p3": 0.3}, "torque_ripple.p3"),
        ({"p1_phase_rad": math.inf}, "torque_ripple.p1_phase_rad"),
        ({"p2": 0.05}, "torque_ripple.p2"),
        ([0.05], "torque_ripple"),
    ],
)
def test_torque_ripple_is_validated(spec, path):
    with pytest.raises(ParameterError) as info:
        resolve_torque_ripple(spec)
    assert info.value.field == path
    if isinstance(spec, dict) and path != "torque_ripple.p2":
        with pytest.raises(ParameterError):
            simulate("paper-2mw", duration_s=0.01, settle_s=0.0, torque_ripple=spec)


def test_torque_ripple_accepts_an_instance_a_mapping_or_none():
    assert resolve_torque_ripple(None) == TorqueRipple() and TorqueRipple().is_zero
    assert resolve_torque_ripple({"p1": 0.05}) == TorqueRipple(p1=0.05)
    assert resolve_torque_ripple(TorqueRipple(p3=0.02, p3_phase_rad=1.0)).p3 == 0.02


# --------------------------------------------------------------------------- element consistency


def _pin_error_conservative_system():
    """The conservative system of test_energy with pin errors, mesh offsets and carrier run-out (geometry frozen at
    t = 0)."""
    errors = ManufacturingErrors(
        pin_radial_error_m=(4e-5, -2e-5, 0.0),
        pin_tangential_error_m=(-6e-5, 3e-5, 1e-5),
        mesh_error_offset_m=(0.0, 2e-5, -1e-5),
        carrier_runout_m=3e-5,
        carrier_runout_phase_rad=0.8,
    )
    base = conservative_system()
    other = assemble(Gearbox(errors=errors), OP, {})
    return base.with_arrays(
        brg=np.where(np.isin(np.arange(L.BRG_SIZE), [L.B_PIN_ER, L.B_PIN_ET])[None, :], other.brg, base.brg),
        mesh_real=np.where(np.arange(L.MESH_REAL_SIZE)[None, :] == L.M_E_MEAN, other.mesh_real, base.mesh_real),
    )


def test_pin_error_forces_are_the_gradient_of_the_potential():
    """Q = −∂V/∂q with the pin offsets of Eq. (100) and the offsets Δē of Eq. (102) in place."""
    system = _pin_error_conservative_system()
    assert np.any(system.brg[:, L.B_PIN_ET] != 0) and np.any(system.mesh_real[:, L.M_E_MEAN] != 0)
    q0 = solve_static(system).q
    rng = np.random.default_rng(11)
    diag = np.empty(L.diag_size(system.planets))
    args = system.force_args()
    zeros = np.zeros(system.n_dof)
    q = q0 + rng.normal(scale=2e-5, size=q0.size)
    forces = K.static_forces(q, 0.0, *args, diag)
    grad = np.empty_like(q)
    for j in range(q.size):
        dq = np.zeros_like(q)
        dq[j] = 1e-9
        grad[j] = (
            _energy(system, np.concatenate([q + dq, zeros])) - _energy(system, np.concatenate([q - dq, zeros]))
        ) / 2e-9
    # central differences of V ~ 1e3 J at 1e-9 m: the error is ~1e-3 N against forces of 1e5 N
    np.testing.assert_allclose(forces, -grad, atol=1e-6 * np.abs(forces).max())


def test_undamped_system_with_pin_errors_conserves_energy():
    """The conservative system with pin errors keeps E = T + V over 0.1 s (as test_energy's, same tolerance)."""
    system = _pin_error_conservative_system()
    q0 = solve_static(system).q
    y = np.concatenate([q0, np.random.default_rng(3).normal(scale=1e-3, size=system.n_dof)])
    e_static = _energy(system, np.concatenate([q0, np.zeros(system.n_dof)]))
    e0 = _energy(system, y)
    samples = 512
    states = np.empty((samples, 2 * system.n_dof))
    K.integrate_rk4(
        y,
        0.0,
        5120.0,
        40,
        samples,
        *system.kernel_args(),
        np.empty((samples, 2)),
        np.empty((samples, L.diag_size(system.planets))),
        states,
        1,
    )
    energies = np.array([_energy(system, s) for s in states] + [_energy(system, y)])
    assert np.max(np.abs(energies - e0)) / (e0 - e_static) < 1e-5


def test_rotating_pin_offset_velocity_is_its_time_derivative():
    """Eq. (100): the damper sees d/dt of the offset e_r r̂ + e_t t̂ turning at ω_c (central difference in t)."""
    system = assemble(
        with_errors(pin_radial_error_m=(3e-4, -1e-4, 0.0), pin_tangential_error_m=(-2e-4, 0.0, 5e-4)), OP, {}
    )
    n_planets, n_mesh = system.planets, system.mesh_int.shape[0]

    def terms(t):
        tm, tp = np.empty((n_mesh, L.TM_SIZE)), np.empty((n_planets, L.TP_SIZE))
        time_terms(t, system.glob, system.mesh_int, system.mesh_real, system.tables, system.mean_k, system.brg, tm, tp)
        return tp

    h = 1e-3
    for t in (0.0, 1.3, 4.1):
        tp, before, after = terms(t), terms(t - h), terms(t + h)
        velocity = (after[:, [L.P_PIN_X, L.P_PIN_Y]] - before[:, [L.P_PIN_X, L.P_PIN_Y]]) / (2 * h)
        # central difference of a rotation at ω_c h = 1.3e-3 rad: relative error (ω_c h)²/6 ≈ 3e-7
        np.testing.assert_allclose(tp[:, [L.P_PIN_VX, L.P_PIN_VY]], velocity, rtol=1e-6, atol=1e-15)
        assert np.abs(tp[:, L.P_PIN_VX]).max() > 0


def test_pin_error_moves_the_pin_in_the_kernel_as_in_eq_60():
    """planet − pin, as the kernel reports it, shifts by exactly the offset of Eq. (100) at fixed q."""
    ideal = assemble(Gearbox(), OP, {})
    errors = assemble(
        with_errors(pin_radial_error_m=(3e-4, 0.0, 0.0), pin_tangential_error_m=(0.0, -2e-4, 0.0)), OP, {}
    )
    q = np.random.default_rng(2).normal(scale=1e-5, size=ideal.n_dof)
    out = {}
    for name, system in (("ideal", ideal), ("errors", errors)):
        diag = np.empty(L.diag_size(3))
        K.static_forces(
            q,
            2.0,
            system.glob,
            system.central,
            system.load,
            system.mesh_int,
            system.mesh_real,
            system.tables,
            system.mean_k,
            system.brg,
            system.roller_cs,
            diag,
        )
        out[name] = diag[12:18].reshape(3, 2)
    psi = OP.carrier_rad_s * 2.0 + 2 * np.pi * np.arange(3) / 3
    e_r, e_t = np.array([3e-4, 0.0, 0.0]), np.array([0.0, -2e-4, 0.0])
    offset = np.column_stack([e_r * np.cos(psi) - e_t * np.sin(psi), e_r * np.sin(psi) + e_t * np.cos(psi)])
    np.testing.assert_allclose(out["ideal"] - out["errors"], offset, atol=1e-15)


# --------------------------------------------------------------------------- load sharing


def test_load_sharing_factor_of_a_tangential_pin_error():
    """K_γ is 1 at zero and grows monotonically with |e_t| in either sign (Bodas & Kahraman 2004; Singh 2005).

    A pin ahead in the direction of rotation (e_t > 0) lightens its planet, one behind loads it.
    Small errors act linearly: the floating sun and carrier take up most of the error, so that
    K_γ − 1 ≈ 0.11 per mm of error on one planet behind (measured: 1.0222 at −0.2 mm).
    """
    assert k_gamma(Gearbox()) == pytest.approx(1.0, abs=1e-9)
    errors = np.array([-1e-3, -5e-4, -2e-4, -1e-4, -5e-5, 0.0, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3])
    forces = np.array([static_ring_forces(with_errors(pin_tangential_error_m=(e, 0.0, 0.0))) for e in errors])
    k = forces.max(axis=1) / forces.mean(axis=1)
    zero = errors.size // 2
    assert np.all(np.diff(k[: zero + 1]) < 0) and np.all(np.diff(k[zero:]) > 0), k
    assert np.all(forces[errors > 0, 0] < forces[errors > 0, 1])  # ahead: lighter
    assert np.all(forces[errors < 0, 0] > forces[errors < 0, 1])  # behind: heavier
    # the total stays T_in / (r_c cos α): load is shared, not created
    np.testing.assert_allclose(forces.sum(axis=1), forces[zero].sum(), rtol=1e-6)
    # linear for small errors: the load deviation of planet 1 per metre is the same at 50 and 100 µm
    slope = (forces[errors == 1e-4, 0] - forces[zero, 0]) / 1e-4
    assert (forces[errors == 5e-5, 0] - forces[zero, 0]) / 5e-5 == pytest.approx(slope, rel=1e-3)
    assert k[errors == -2e-4][0] == pytest.approx(1.0222, abs=2e-4)


def test_load_sharing_depends_on_the_asymmetric_part_of_the_error_pattern():
    """Equal tangential errors on all pins only turn the carrier (K_γ = 1); radial errors hardly matter.

    A radial pin displacement moves the planet along ±sin α on its two meshes, which turns the
    planet instead of loading it; the tangential one shortens both meshes by e_t cos α.
    """
    assert k_gamma(with_errors(pin_tangential_error_m=(2e-4, 2e-4, 2e-4))) == pytest.approx(1.0, abs=1e-9)
    tangential = k_gamma(with_errors(pin_tangential_error_m=(-2e-4, 0.0, 0.0))) - 1
    radial = k_gamma(with_errors(pin_radial_error_m=(-2e-4, 0.0, 0.0))) - 1
    assert radial < 0.01 * tangential


def test_mesh_error_offset_acts_as_a_tangential_pin_error():
    """Δē_n = e_t,n cos α gives the same static mesh forces (Eqs. 100, 102): both shorten the two meshes alike."""
    pin = solve_static(assemble(with_errors(pin_tangential_error_m=(1e-4, 0.0, -3e-5)), OP)).mesh_forces
    mesh = solve_static(
        assemble(with_errors(mesh_error_offset_m=(1e-4 * math.cos(ALPHA), 0.0, -3e-5 * math.cos(ALPHA))), OP)
    ).mesh_forces
    np.testing.assert_allclose(mesh, pin, rtol=1e-6)


def test_floating_members_improve_load_sharing():
    """Stiffer sun and carrier supports (less floating) make the same pin error unshare the load more.

    This is the references' central finding for three-planet sets: floating members equalise the loads.
    """
    errors = ManufacturingErrors(pin_tangential_error_m=(-2e-4, 0.0, 0.0))
    floating = k_gamma(Gearbox(errors=errors))
    held = dataclasses.replace(
        Gearbox(errors=errors), sun=CentralMember(1500.0, 2e9, 2e8, 1e5), carrier=CentralMember(3000.0, 2e9, 0.0, 1e5)
    )
    assert k_gamma(held) - 1 > 2.0 * (floating - 1)


def test_result_reports_the_load_sharing_factor():
    box = with_errors(pin_tangential_error_m=(-5e-4, 0.0, 0.0))
    result = simulate(box, duration_s=0.5)
    n = box.gears.planets
    static = result.static.mesh_forces[n:]
    assert result.static_load_sharing_factor == pytest.approx(static.max() / static.mean(), rel=1e-12)
    record = result.mesh_forces[:, n:].mean(axis=0)
    assert result.load_sharing_factor == pytest.approx(record.max() / record.mean(), rel=1e-12)
    assert result.load_sharing_factor == pytest.approx(result.static_load_sharing_factor, abs=1e-3)
    summary = result.summary()
    assert summary["load_sharing_factor"]["static"] == pytest.approx(result.static_load_sharing_factor, abs=1e-6)
    assert summary["load_sharing_factor"]["record"] == pytest.approx(result.load_sharing_factor, abs=1e-6)
    assert summary["torque_ripple"] == {"p1": 0.0, "p1_phase_rad": 0.0, "p3": 0.0, "p3_phase_rad": 0.0}
    json.dumps(summary)


# --------------------------------------------------------------------------- torque ripple


@pytest.mark.parametrize("ripple,harmonic", [({"p1": 0.05, "p1_phase_rad": 0.7}, 1), ({"p3": 0.05}, 3)])
def test_torque_ripple_gives_the_same_relative_mesh_force_ripple(ripple, harmonic):
    """Ripple a at kP gives every mesh force a ripple of relative amplitude a at k f_c, in phase (quasi-static).

    The ripple (0.2, 0.6 Hz) is far below the lowest mode (23 Hz): the dynamic magnification
    1/(1 − (f/23)²) − 1 < 1e-3, so the measured amplitude must match a to 0.5 %.
    """
    result = simulate("paper-2mw", duration_s=5.0, torque_ripple=ripple)
    t = result.time_s + result.settle_s
    w = harmonic * result.operating_point.carrier_rad_s
    basis = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    for force in result.mesh_forces.T:
        (mean, s, c), *_ = np.linalg.lstsq(basis, force, rcond=None)
        assert math.hypot(s, c) / mean == pytest.approx(0.05, rel=5e-3)
        assert math.atan2(c, s) == pytest.approx(ripple.get(f"p{harmonic}_phase_rad", 0.0), abs=1e-3)
    assert result.torque_ripple == resolve_torque_ripple(ripple)
    assert result.summary()["torque_ripple"]["p1"] == ripple.get("p1", 0.0)


def test_static_equilibrium_uses_the_torque_at_t0():
    ripple = TorqueRipple(p1=0.05, p1_phase_rad=0.7, p3=0.02, p3_phase_rad=-0.4)
    rippled = solve_static(assemble(Gearbox(), OP, {}, ripple)).mesh_forces
    plain = solve_static(assemble(Gearbox(), OP, {})).mesh_forces
    np.testing.assert_allclose(rippled, plain * (1 + 0.05 * math.sin(0.7) + 0.02 * math.sin(-0.4)), rtol=1e-9)
    assert ripple.factor(OP.carrier_rad_s, 0.0) == pytest.approx(1 + 0.05 * math.sin(0.7) + 0.02 * math.sin(-0.4))


# --------------------------------------------------------------------------- planet eccentricity


def test_planet_eccentricity_is_a_transmission_error_at_the_planet_spin():
    """ε_n sin(Ω_p t + φ_n ± α) on both meshes of planet n (Eq. 103): absent from the static problem."""
    box = with_errors(planet_eccentricity_m=(5e-5, 0.0, 0.0), planet_eccentricity_phase_rad=(0.3, 0.0, 0.0))
    system = assemble(box, OP, {})
    ideal = assemble(Gearbox(), OP, {})
    np.testing.assert_allclose(solve_static(system).mesh_forces, solve_static(ideal).mesh_forces, rtol=1e-12)
    omega_p = -2 * math.pi * 17.2 / 33
    assert system.glob[L.G_OMEGA_P] == pytest.approx(omega_p, rel=1e-12)
    tm = np.empty((6, L.TM_SIZE))
    tm0 = np.empty((6, L.TM_SIZE))
    tp = np.empty((3, L.TP_SIZE))
    for t in (0.0, 0.77):
        time_terms(t, system.glob, system.mesh_int, system.mesh_real, system.tables, system.mean_k, system.brg, tm, tp)
        time_terms(t, ideal.glob, ideal.mesh_int, ideal.mesh_real, ideal.tables, ideal.mean_k, ideal.brg, tm0, tp)
        extra = tm[:, L.T_E] - tm0[:, L.T_E]
        assert extra[0] == pytest.approx(5e-5 * math.sin(omega_p * t + 0.3 + ALPHA), abs=1e-15)  # sun mesh
        assert extra[3] == pytest.approx(5e-5 * math.sin(omega_p * t + 0.3 - ALPHA), abs=1e-15)  # ring mesh
        np.testing.assert_array_equal(extra[[1, 2, 4, 5]], 0.0)


# --------------------------------------------------------------------------- looseness on several planets


def test_any_set_of_planets_can_be_loose():
    """faults = {planet: degree} for any set: all three at 20 % share the load equally (K_γ = 1)."""
    static = solve_static(assemble(Gearbox(), OP, {1: 20.0, 2: 20.0, 3: 20.0}))
    # sun meshes alike and ring meshes alike (they differ from each other by the fit's friction moment)
    np.testing.assert_allclose(static.mesh_forces[:3], static.mesh_forces[0], rtol=1e-9)
    np.testing.assert_allclose(static.mesh_forces[3:], static.mesh_forces[3], rtol=1e-9)
    k = static.support_stiffness
    np.testing.assert_allclose(k, k[0], rtol=1e-9)
    single = solve_static(assemble(Gearbox(), OP, {1: 20.0})).support_stiffness[0]
    assert k[0] < 0.5 * 5.9e8 and k[0] == pytest.approx(single, rel=0.3)
    # two loose: the loose ones are softer and lighter, the tight one carries more
    two = solve_static(assemble(Gearbox(), OP, {2: 40.0, 3: 20.0}))
    ring = two.mesh_forces[3:]
    assert ring[0] > ring[2] > ring[1]
    assert two.support_stiffness[1] < two.support_stiffness[2] < two.support_stiffness[0]
    result = simulate("paper-2mw", faults={1: 20.0, 2: 20.0, 3: 20.0}, duration_s=0.5)
    assert result.faults == {1: 20.0, 2: 20.0, 3: 20.0}
    assert np.all(result.friction_power.mean(axis=0) < 0)
    assert result.static_load_sharing_factor == pytest.approx(1.0, abs=1e-9)
