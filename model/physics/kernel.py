"""The compiled entry points of the joint model: its right-hand side and its fixed-step RK4 integrator.

Numba-compiled (``cache=True``: the machine code is kept on disk beside the
modules, so a new process does not pay the compile again). The entry points:
:func:`rhs` (dy/dt, for scipy's ``solve_ivp``), :func:`integrate_rk4` (the
simulator's stepper), :func:`outputs_at` (its outputs at given states),
:func:`static_forces` and :func:`static_jacobian` (the static problem),
:func:`energy_at` (the energy checks) and :func:`sensor_acceleration` (Eq. 40).
They take the arrays of :func:`model.physics.assembly.assemble`, in the layouts
of :mod:`model.physics.layout`, and inline the time-only terms of
:mod:`model.physics.time_terms` and the element forces of :mod:`model.physics.forces`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .compiling import FASTMATH, share_cache_stamp
from .forces import forces, potential_energy
from .layout import DIAG_PER_PLANET, TM_SIZE, TP_SIZE, XR, YR
from .time_terms import ROTOR_SIZE, fill_time_terms, phase_constants, rotate, rotors_at, time_terms


@njit(cache=True, inline="always")
def _accelerations(y, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, gen, diag, dy):
    forces(y[:n_dof], y[n_dof:], glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, gen, diag)
    for i in range(n_dof):
        dy[i] = y[n_dof + i]
        dy[n_dof + i] = gen[i] * inv_mass[i]


@njit(cache=True)
def _scratch(n_mesh, n_planets, n_dof):
    """Work arrays of one evaluation: time terms, generalised forces, diagnostics, dy/dt."""
    return (
        np.empty((n_mesh, TM_SIZE)),
        np.empty((n_planets, TP_SIZE)),
        np.empty(n_dof),
        np.empty(DIAG_PER_PLANET * n_planets),
        np.empty(2 * n_dof),
    )


@njit(cache=True, fastmath=FASTMATH)
def rhs(t, y, inv_mass, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs):
    """dy/dt of the first-order system y = [q, q̇] at time t [s] (for scipy's ``solve_ivp``)."""
    n_dof = y.shape[0] // 2
    tm, tp, gen, diag, dy = _scratch(mesh_int.shape[0], brg.shape[0], n_dof)
    time_terms(t, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp)
    _accelerations(y, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, gen, diag, dy)
    return dy


@njit(cache=True, fastmath=FASTMATH)
def static_forces(q, t, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs, diag):
    """Generalised forces at rest (q̇ = 0) at time t [N]: the residual of the static problem."""
    n_planets = brg.shape[0]
    tm = np.empty((mesh_int.shape[0], TM_SIZE))
    tp = np.empty((n_planets, TP_SIZE))
    out = np.empty(q.shape[0])
    v = np.zeros(q.shape[0])
    time_terms(t, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp)
    forces(q, v, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, out, diag)
    return out


@njit(cache=True)
def static_jacobian(x, q_scale, f_scale, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs):
    """∂r/∂x of the scaled static residual r(x) = Q(x q_scale, 0, 0) / f_scale by forward differences.

    Exactly scipy.optimize's ``approx_derivative(method="2-point")``, the
    Jacobian ``least_squares`` forms by default: step h_j = √ε sign(x_j)
    max(1, |x_j|), column j = (r(x + h_j e_j) − r(x)) / ((x_j + h_j) − x_j),
    the same floating-point operations in the same order, so the solver's
    iterates do not change; one compiled call instead of n + 1 from Python.
    """
    n = x.shape[0]
    diag = np.empty(DIAG_PER_PLANET * brg.shape[0])
    f0 = (
        static_forces(x * q_scale, 0.0, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs, diag)
        / f_scale
    )
    jac = np.empty((f0.shape[0], n))
    x1 = x.copy()
    rstep = 2.0**-26  # √ε of float64, as scipy's EPS**0.5
    for j in range(n):
        sign = 1.0 if x[j] >= 0.0 else -1.0
        h = rstep * sign * max(1.0, abs(x[j]))
        x1[j] = x[j] + h
        f1 = (
            static_forces(
                x1 * q_scale, 0.0, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs, diag
            )
            / f_scale
        )
        dx = (x[j] + h) - x[j]
        for i in range(f0.shape[0]):
            jac[i, j] = (f1[i] - f0[i]) / dx
        x1[j] = x[j]
    return jac


@njit(cache=True)
def sensor_acceleration(
    psi0, omega_c, t_abs, sensor_angle, weight, centre, tightness, ring_acc, ring_mesh, static_ring, ring_mass, out
):
    """a_sensor(t) = a_r·n_s + (1/m_r) Σ_n Γ(φ_n(t)) (F_rn(t) − F̄_rn) (Eq. 40) [m/s²], in one pass, into ``out``.

    φ_n(t) = ψ_n(0) + ω_c t − ψ_sensor wrapped to (−π, π] and
    Γ(φ) = (θ_w / √(2π)) exp(−η (φ − μ)² / 2) (Eq. 39): the operations of
    ``simulation.heard_through`` in its order, without its (n, N) temporaries (libm's
    exp instead of numpy's: the same to 2e-16 relative).
    ``ring_mesh`` holds F_rn(t) [N], shape (n, N); ``static_ring`` F̄_rn.
    """
    cs = math.cos(sensor_angle)
    ss = math.sin(sensor_angle)
    scale = weight / math.sqrt(2.0 * math.pi)
    two_pi = 2.0 * math.pi
    for i in range(t_abs.shape[0]):
        wt = omega_c * t_abs[i]
        total = 0.0
        for n in range(psi0.shape[0]):
            phi = (psi0[n] + wt) - sensor_angle
            wrapped = (phi + math.pi) % two_pi - math.pi
            if wrapped == -math.pi:
                wrapped = math.pi
            d = wrapped - centre
            total += scale * math.exp(-tightness * (d * d) / 2.0) * (ring_mesh[i, n] - static_ring[n])
        out[i] = ring_acc[i, 0] * cs + ring_acc[i, 1] * ss + total / ring_mass
    return out


@njit(cache=True)
def energy_at(t, y, mass, glob, central, load, mesh_int, mesh_real, tables, mean_k, brg, roller_cs):
    """Kinetic plus potential energy ½ q̇ᵀ M q̇ + V(q) [J] at time t."""
    n_dof = y.shape[0] // 2
    tm = np.empty((mesh_int.shape[0], TM_SIZE))
    tp = np.empty((brg.shape[0], TP_SIZE))
    time_terms(t, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp)
    kinetic = 0.0
    for i in range(n_dof):
        kinetic += 0.5 * mass[i] * y[n_dof + i] ** 2
    return kinetic + potential_energy(y[:n_dof], glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp)


# numba's stubs (_JITOptions) omit its private _nrt flag, which njit accepts at run time
@njit(cache=True, fastmath=FASTMATH, _nrt=False)  # type: ignore[call-overload]
def _rk4_steps(
    y,
    t0,
    h,
    substeps,
    n_samples,
    inv_mass,
    glob,
    central,
    load,
    mesh_int,
    mesh_real,
    tables,
    mean_k,
    brg,
    roller_cs,
    out_ring_acc,
    out_diag,
    out_state,
    state_stride,
    ph,
    offsets,
    sample_rot,
    rot,
    tm0,
    tp0,
    tm1,
    tp1,
    k1,
    k2,
    k3,
    k4,
    ytmp,
    gen,
    diag,
):
    """The steps of :func:`integrate_rk4`, on work arrays it allocates.

    Compiled without numba's reference counting (``_nrt=False``): the element
    functions are inlined, and the reference counts of their array arguments
    around branches would otherwise cost two atomic operations each, some 150
    per step. Nothing here allocates or keeps an array.
    """
    n_state = y.shape[0]
    n_dof = n_state // 2
    rotors_at(t0, glob, sample_rot)
    fill_time_terms(t0, sample_rot, ph, glob, mesh_int, mesh_real, tables, mean_k, brg, tm0, tp0)
    total_steps = n_samples * substeps
    for step in range(total_steps):
        t = t0 + step * h
        j = step % substeps
        _accelerations(
            y, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm0, tp0, gen, diag, k1
        )
        if j == 0:
            i = step // substeps
            out_ring_acc[i, 0] = k1[n_dof + XR]
            out_ring_acc[i, 1] = k1[n_dof + YR]
            for d in range(diag.shape[0]):
                out_diag[i, d] = diag[d]
            if i % state_stride == 0:
                for d in range(n_state):
                    out_state[i // state_stride, d] = y[d]
        rotate(sample_rot, offsets[2 * j + 1], rot)
        fill_time_terms(t + 0.5 * h, rot, ph, glob, mesh_int, mesh_real, tables, mean_k, brg, tm1, tp1)
        for d in range(n_state):
            ytmp[d] = y[d] + 0.5 * h * k1[d]
        _accelerations(
            ytmp, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm1, tp1, gen, diag, k2
        )
        for d in range(n_state):
            ytmp[d] = y[d] + 0.5 * h * k2[d]
        _accelerations(
            ytmp, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm1, tp1, gen, diag, k3
        )
        t_next = t0 + (step + 1) * h
        if j == substeps - 1:
            rotors_at(t_next, glob, sample_rot)  # the next sample: exact again
            rotate(sample_rot, offsets[0], rot)
        else:
            rotate(sample_rot, offsets[2 * j + 2], rot)
        fill_time_terms(t_next, rot, ph, glob, mesh_int, mesh_real, tables, mean_k, brg, tm0, tp0)
        for d in range(n_state):
            ytmp[d] = y[d] + h * k3[d]
        _accelerations(
            ytmp, n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm0, tp0, gen, diag, k4
        )
        for d in range(n_state):
            y[d] += h / 6.0 * (k1[d] + 2.0 * k2[d] + 2.0 * k3[d] + k4[d])
    return t0 + total_steps * h


@njit(cache=True)
def integrate_rk4(
    y,
    t0,
    fs,
    substeps,
    n_samples,
    inv_mass,
    glob,
    central,
    load,
    mesh_int,
    mesh_real,
    tables,
    mean_k,
    brg,
    roller_cs,
    out_ring_acc,
    out_diag,
    out_state,
    state_stride,
):
    """Advance ``y`` in place by ``n_samples`` output samples with classical RK4.

    Step h = 1 / (fs · substeps) [s]; sample i is taken at t0 + i / fs, from
    the first stage of the step that starts there (accelerations from the
    equations of motion, not finite differences). The time terms are computed
    once per distinct time: RK4's two midpoint stages share them. Their
    angles come from rotors: exact (cos, sin) of ω t at each sample, turned
    by the exact rotors of k h/2 within it, so a sample costs 10 sines and
    cosines instead of 30 per distinct time, and no rounding accumulates
    beyond one sample.

    Writes ``out_ring_acc[i] = (ẍ_r, ÿ_r)`` [m/s²], ``out_diag[i]`` (see
    :func:`diag_size`) and every ``state_stride``-th state to ``out_state``.
    Returns the time after the last step [s].
    """
    n_state = y.shape[0]
    n_dof = n_state // 2
    n_planets = brg.shape[0]
    n_mesh = mesh_int.shape[0]
    h = 1.0 / (fs * substeps)
    ph = phase_constants(glob, mesh_real, brg)
    # rotors of the half steps k h/2 inside a sample, k = 0..2 substeps
    offsets = np.empty((2 * substeps + 1, ROTOR_SIZE, 2))
    for k in range(2 * substeps + 1):
        rotors_at(0.5 * k * h, glob, offsets[k])
    return _rk4_steps(
        y,
        t0,
        h,
        substeps,
        n_samples,
        inv_mass,
        glob,
        central,
        load,
        mesh_int,
        mesh_real,
        tables,
        mean_k,
        brg,
        roller_cs,
        out_ring_acc,
        out_diag,
        out_state,
        state_stride,
        ph,
        offsets,
        np.empty((ROTOR_SIZE, 2)),
        np.empty((ROTOR_SIZE, 2)),
        np.empty((n_mesh, TM_SIZE)),
        np.empty((n_planets, TP_SIZE)),
        np.empty((n_mesh, TM_SIZE)),
        np.empty((n_planets, TP_SIZE)),
        np.empty(n_state),
        np.empty(n_state),
        np.empty(n_state),
        np.empty(n_state),
        np.empty(n_state),
        np.empty(n_dof),
        np.empty(DIAG_PER_PLANET * n_planets),
    )


@njit(cache=True, fastmath=FASTMATH)
def outputs_at(
    times,
    states,
    inv_mass,
    glob,
    central,
    load,
    mesh_int,
    mesh_real,
    tables,
    mean_k,
    brg,
    roller_cs,
    out_ring_acc,
    out_diag,
):
    """Ring acceleration and diagnostics at given (t, y) pairs, e.g. from another integrator.

    ``states`` has shape (n, 2 n_dof); fills ``out_ring_acc`` (n, 2) [m/s²]
    and ``out_diag`` (n, 11 N) exactly as :func:`integrate_rk4` records them.
    """
    n_dof = states.shape[1] // 2
    tm, tp, gen, diag, dy = _scratch(mesh_int.shape[0], brg.shape[0], n_dof)
    for i in range(times.shape[0]):
        time_terms(times[i], glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp)
        _accelerations(
            states[i], n_dof, inv_mass, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, gen, diag, dy
        )
        out_ring_acc[i, 0] = dy[n_dof + XR]
        out_ring_acc[i, 1] = dy[n_dof + YR]
        for d in range(diag.shape[0]):
            out_diag[i, d] = diag[d]
    return 0


# numba's cache of the functions above follows the sources of every kernel module, not this one's alone
share_cache_stamp(globals())
