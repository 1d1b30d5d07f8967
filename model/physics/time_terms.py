"""The time-only terms of one evaluation of the kernel, compiled: planet and line-of-action angles, k(t), e(t),
roller and imbalance angles, the pin offsets and the torque-ripple factor.

Every angle is a constant phase plus ω t, so the terms are computed from
rotors, (cos ω t, sin ω t) of each rate (the ``R_*`` rows), turned by the
constant phases: :func:`fill_time_terms`. The rows of ``tm`` and ``tp`` are
those of :mod:`model.physics.layout`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .compiling import share_cache_stamp
from .layout import (
    B_PIN_ER,
    B_PIN_ET,
    B_PSI0,
    G_COS_ALPHA,
    G_MESH_HZ,
    G_OMEGA_C,
    G_OMEGA_IMB,
    G_OMEGA_M,
    G_OMEGA_P,
    G_OMEGA_ROLLER,
    G_RIPPLE_A1,
    G_RIPPLE_A3,
    G_RIPPLE_PHI1,
    G_RIPPLE_PHI3,
    G_SIN_ALPHA,
    G_STATIC,
    G_TABLE_POINTS,
    M_ASIGN,
    M_E_AMP,
    M_E_MEAN,
    M_ECC_AMP,
    M_ECC_PHASE,
    M_GAMMA,
    M_PLANET,
    M_TABLE,
    P_COS_IMB,
    P_COS_PSI,
    P_COS_ROLLER,
    P_LOAD,
    P_PIN_VX,
    P_PIN_VY,
    P_PIN_X,
    P_PIN_Y,
    P_SIN_IMB,
    P_SIN_PSI,
    P_SIN_ROLLER,
    T_COS,
    T_E,
    T_EDOT,
    T_K,
    T_SIN,
)

# ---- rotors: (cos ω t, sin ω t) of each angular rate of the time terms
R_CARRIER = 0  # ω_c
R_ROLLER = 1  # ω_c + ω_cage
R_IMB = 2  # ω_c + Ω_p
R_MESH = 3  # ω_m
R_SPIN = 4  # Ω_p (planet eccentricity, Eq. 103)
ROTOR_SIZE = 5
_ROTOR_RATES = (G_OMEGA_C, G_OMEGA_ROLLER, G_OMEGA_IMB, G_OMEGA_M, G_OMEGA_P)


@njit(cache=True)
def phase_constants(glob, mesh_real, brg):
    """(cos, sin) of the constant phases of the time terms, so that a time needs no trigonometry per planet.

    Rows: ψ_n(0) for each planet; 2πγ of each mesh; the eccentricity phase
    φ_n ± α of each mesh (Eq. 103); the ripple phases φ_1, φ_3 (Eq. 104).
    """
    n_planets = brg.shape[0]
    n_mesh = mesh_real.shape[0]
    out = np.empty((n_planets + 2 * n_mesh + 2, 2))
    for n in range(n_planets):
        out[n, 0] = math.cos(brg[n, B_PSI0])
        out[n, 1] = math.sin(brg[n, B_PSI0])
    for m in range(n_mesh):
        phase = 2.0 * math.pi * mesh_real[m, M_GAMMA]
        out[n_planets + m, 0] = math.cos(phase)
        out[n_planets + m, 1] = math.sin(phase)
        out[n_planets + n_mesh + m, 0] = math.cos(mesh_real[m, M_ECC_PHASE])
        out[n_planets + n_mesh + m, 1] = math.sin(mesh_real[m, M_ECC_PHASE])
    out[n_planets + 2 * n_mesh, 0] = math.cos(glob[G_RIPPLE_PHI1])
    out[n_planets + 2 * n_mesh, 1] = math.sin(glob[G_RIPPLE_PHI1])
    out[n_planets + 2 * n_mesh + 1, 0] = math.cos(glob[G_RIPPLE_PHI3])
    out[n_planets + 2 * n_mesh + 1, 1] = math.sin(glob[G_RIPPLE_PHI3])
    return out


@njit(cache=True, inline="always")
def rotors_at(t, glob, rot):
    """rot[k] = (cos ω_k t, sin ω_k t) for the rates of the R_* rows [-]."""
    for k in range(ROTOR_SIZE):
        arg = glob[_ROTOR_RATES[k]] * t
        rot[k, 0] = math.cos(arg)
        rot[k, 1] = math.sin(arg)


@njit(cache=True, inline="always")
def rotate(a, b, out):
    """out[k] = a[k] b[k] as complex numbers: the rotors of t_a + t_b from those of t_a and t_b."""
    for k in range(a.shape[0]):
        c = a[k, 0] * b[k, 0] - a[k, 1] * b[k, 1]
        s = a[k, 1] * b[k, 0] + a[k, 0] * b[k, 1]
        out[k, 0] = c
        out[k, 1] = s


@njit(cache=True, inline="always")
def _turn(c0, s0, c, s):
    """(cos, sin) of θ_0 + θ from those of θ_0 and θ."""
    return c0 * c - s0 * s, s0 * c + c0 * s


@njit(cache=True, inline="always")
def fill_time_terms(t, rot, ph, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp):
    """The time-only terms at time t [s] from the rotors ``rot`` of t and the phases ``ph``.

    ψ_n(t) = ψ_n(0) + ω_c t (section 1); φ(t) = ω_m t + 2πγ (Eq. 34);
    e(t) = ē + Δē_n + e_a sin φ(t) + ε_n sin(Ω_p t + φ_n ± α) (Eqs. 37, 102, 103);
    roller base angle ψ_n + ω_cage t (Eq. 2); the pin offset of Eq. (100) and its
    velocity; the torque-ripple factor of Eq. (104). Every angle is the sum of a
    constant phase and ω t, so each is one rotation of a rotor.
    """
    n_planets = brg.shape[0]
    n_mesh = mesh_int.shape[0]
    wc = glob[G_OMEGA_C]
    cc = rot[R_CARRIER, 0]
    sc = rot[R_CARRIER, 1]
    load_factor = 1.0
    if glob[G_RIPPLE_A1] != 0.0:
        k = n_planets + 2 * n_mesh
        load_factor += glob[G_RIPPLE_A1] * (sc * ph[k, 0] + cc * ph[k, 1])  # sin(ω_c t + φ_1)
    if glob[G_RIPPLE_A3] != 0.0:
        k = n_planets + 2 * n_mesh + 1
        c3 = cc * (4.0 * cc * cc - 3.0)  # cos 3ω_c t
        s3 = sc * (3.0 - 4.0 * sc * sc)  # sin 3ω_c t
        load_factor += glob[G_RIPPLE_A3] * (s3 * ph[k, 0] + c3 * ph[k, 1])  # sin(3ω_c t + φ_3)
    for n in range(n_planets):
        c0 = ph[n, 0]
        s0 = ph[n, 1]
        cp, sp = _turn(c0, s0, cc, sc)
        tp[n, P_COS_PSI] = cp
        tp[n, P_SIN_PSI] = sp
        tp[n, P_COS_ROLLER], tp[n, P_SIN_ROLLER] = _turn(c0, s0, rot[R_ROLLER, 0], rot[R_ROLLER, 1])
        tp[n, P_COS_IMB], tp[n, P_SIN_IMB] = _turn(c0, s0, rot[R_IMB, 0], rot[R_IMB, 1])
        # pin offset of Eq. (100), fixed in the carrier, turning with it
        ox = brg[n, B_PIN_ER] * cp - brg[n, B_PIN_ET] * sp
        oy = brg[n, B_PIN_ER] * sp + brg[n, B_PIN_ET] * cp
        tp[n, P_PIN_X] = ox
        tp[n, P_PIN_Y] = oy
        tp[n, P_PIN_VX] = -wc * oy
        tp[n, P_PIN_VY] = wc * ox
        tp[n, P_LOAD] = load_factor
    ca = glob[G_COS_ALPHA]
    sa = glob[G_SIN_ALPHA]
    static = glob[G_STATIC] > 0.5
    points = int(glob[G_TABLE_POINTS])
    fm_t = glob[G_MESH_HZ] * t
    wm = glob[G_OMEGA_M]
    wp = glob[G_OMEGA_P]
    for m in range(n_mesh):
        n = mesh_int[m, M_PLANET]
        cp = tp[n, P_COS_PSI]
        sp = tp[n, P_SIN_PSI]
        s_alpha = mesh_real[m, M_ASIGN] * sa
        tm[m, T_COS] = cp * ca - sp * s_alpha  # cos(ψ_n ± α)
        tm[m, T_SIN] = sp * ca + cp * s_alpha  # sin(ψ_n ± α)
        if static:
            tm[m, T_K] = mean_k[mesh_int[m, M_TABLE]]
            tm[m, T_E] = mesh_real[m, M_E_MEAN]
            tm[m, T_EDOT] = 0.0
        else:
            cycles = fm_t + mesh_real[m, M_GAMMA]
            pos = (cycles - math.floor(cycles)) * points
            i = int(pos)
            if i >= points:
                i = points - 1
            w = pos - i
            table = mesh_int[m, M_TABLE]
            tm[m, T_K] = tables[table, i] + w * (tables[table, i + 1] - tables[table, i])
            cphase, sphase = _turn(ph[n_planets + m, 0], ph[n_planets + m, 1], rot[R_MESH, 0], rot[R_MESH, 1])
            tm[m, T_E] = mesh_real[m, M_E_MEAN] + mesh_real[m, M_E_AMP] * sphase
            tm[m, T_EDOT] = mesh_real[m, M_E_AMP] * wm * cphase
            if mesh_real[m, M_ECC_AMP] != 0.0:
                # planet eccentricity (Eq. 103): zero-mean, so absent from the static problem
                k = n_planets + n_mesh + m
                ce, se = _turn(ph[k, 0], ph[k, 1], rot[R_SPIN, 0], rot[R_SPIN, 1])
                tm[m, T_E] += mesh_real[m, M_ECC_AMP] * se
                tm[m, T_EDOT] += mesh_real[m, M_ECC_AMP] * wp * ce
    return 0


@njit(cache=True)
def time_terms(t, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp):
    """Fill the time-only terms at time t [s]: planet angles, line-of-action angles, k(t), e(t), roller angles.

    The terms are those of :func:`fill_time_terms`; this entry computes the
    rotors and phases itself (the integrator keeps both between calls).
    """
    rot = np.empty((ROTOR_SIZE, 2))
    rotors_at(t, glob, rot)
    ph = phase_constants(glob, mesh_real, brg)
    return fill_time_terms(t, rot, ph, glob, mesh_int, mesh_real, tables, mean_k, brg, tm, tp)


# numba's cache of the functions above follows the sources of every kernel module, not this one's alone
share_cache_stamp(globals())
