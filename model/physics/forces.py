"""The generalised forces of the joint model's elements, compiled: central supports, gear meshes, pins,
roller sets and fits, their sum Q(q, q̇, t), and the potential energy of the conservative parts.

Every element adds its generalised force as −F ∂δ/∂q (docs/model.md
section 3), so one sign convention holds for meshes, supports, rollers, pin
and fit. The time-only terms ``tm``, ``tp`` come from :mod:`model.physics.time_terms`;
the entry points of :mod:`model.physics.kernel` inline :func:`forces`.
"""

from __future__ import annotations

import math

from numba import njit

from .compiling import FASTMATH, share_cache_stamp
from .hertz import LINE_CONTACT_EXPONENT, pow_10_9
from .layout import (
    B_CB,
    B_CD,
    B_CN,
    B_CPIN,
    B_EPS,
    B_EXP,
    B_GAMMA,
    B_IMB,
    B_KB,
    B_KD,
    B_KPIN,
    B_KR,
    B_MU,
    B_RO,
    B_SLIP,
    B_VEPS,
    CENTRAL_DOFS,
    G_LINEAR_MESH,
    G_R_BP,
    G_R_C,
    M_CENTRAL,
    M_DAMPING,
    M_PLANET,
    M_USIGN,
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
    PLANET_DOFS,
    PU,
    PXI,
    PXO,
    PYI,
    PYO,
    T_COS,
    T_E,
    T_EDOT,
    T_K,
    T_SIN,
    UC,
    XC,
    YC,
)


@njit(cache=True, inline="always")
def line_of_action_projection(x, a, p, usign, cos_psi, sin_psi):
    """−(x_a − x_p) sin ψ + (y_a − y_p) cos ψ + u_a ± u_p: a mesh's deflection (Eqs. 18, 20) without e(t).

    ``x`` holds displacements for δ, velocities for δ̇; ``a`` is the central
    member's first dof, ``p`` the planet's, ``usign`` +1 (sun) or −1 (ring).
    """
    return -(x[a] - x[p]) * sin_psi + (x[a + 1] - x[p + 1]) * cos_psi + x[a + 2] + usign * x[p + PU]


# ---- the elements: each adds −F ∂δ/∂q to ``out`` (docs/model.md §3)
@njit(cache=True, inline="always")
def central_supports(q, v, central, out):
    """Supports of the central members (Eqs. 22, 24, 32): −k q − c q̇ on each of their 9 dofs."""
    for i in range(CENTRAL_DOFS):
        out[i] -= central[i, 0] * q[i] + central[i, 1] * v[i]


@njit(cache=True, inline="always")
def gear_meshes(q, v, linear, mesh_int, mesh_real, tm, out, diag):
    """Gear meshes (Eqs. 17–21, 34–38, 62): δ = −(x_a − x_p) sin ψ + (y_a − y_p) cos ψ + u_a ± u_p − e.

    The force is k(t) δ + c δ̇, zero when the teeth separate (δ ≤ 0) and never
    adhesive, unless ``linear``. Mesh m's force goes to ``diag[m]``.
    """
    for m in range(mesh_int.shape[0]):
        a = mesh_int[m, M_CENTRAL]
        p = CENTRAL_DOFS + PLANET_DOFS * mesh_int[m, M_PLANET]
        us = mesh_real[m, M_USIGN]
        c = tm[m, T_COS]
        s = tm[m, T_SIN]
        delta = line_of_action_projection(q, a, p, us, c, s) - tm[m, T_E]
        ddelta = line_of_action_projection(v, a, p, us, c, s) - tm[m, T_EDOT]
        f = tm[m, T_K] * delta + mesh_real[m, M_DAMPING] * ddelta
        if not linear:
            f = f if (delta > 0.0 and f > 0.0) else 0.0
        diag[m] = f
        out[a] += f * s
        out[a + 1] -= f * c
        out[a + 2] -= f
        out[p] -= f * s
        out[p + 1] += f * c
        out[p + PU] -= f * us


@njit(cache=True, inline="always")
def pin(n, p, q, v, brg, tp, out):
    """Inner ring n on its pin (section 5.1, Eqs. 72–74, 100), and the inner ring's imbalance (Eq. 16).

    x_pin = x_c − u_c sin ψ_n + e_r cos ψ_n − e_t sin ψ_n, y_pin = y_c + u_c cos ψ_n
    + e_r sin ψ_n + e_t cos ψ_n: the offset turns with the carrier. Returns the pin position.
    """
    xi = p + PXI
    yi = p + PYI
    cpsi = tp[n, P_COS_PSI]
    spsi = tp[n, P_SIN_PSI]
    x_pin = q[XC] - q[UC] * spsi + tp[n, P_PIN_X]
    y_pin = q[YC] + q[UC] * cpsi + tp[n, P_PIN_Y]
    vx_pin = v[XC] - v[UC] * spsi + tp[n, P_PIN_VX]
    vy_pin = v[YC] + v[UC] * cpsi + tp[n, P_PIN_VY]
    fx = brg[n, B_KPIN] * (q[xi] - x_pin) + brg[n, B_CPIN] * (v[xi] - vx_pin)
    fy = brg[n, B_KPIN] * (q[yi] - y_pin) + brg[n, B_CPIN] * (v[yi] - vy_pin)
    out[xi] -= fx
    out[yi] -= fy
    out[XC] += fx
    out[YC] += fy
    out[UC] -= fx * spsi - fy * cpsi
    out[xi] += brg[n, B_IMB] * tp[n, P_COS_IMB]
    out[yi] += brg[n, B_IMB] * tp[n, P_SIN_IMB]
    return x_pin, y_pin


@njit(cache=True, inline="always")
def rollers(n, p, q, v, brg, roller_cs, tp, out):
    """The roller set of bearing n (Eqs. 1–7, 70): δ_nj = (x_in − x_on) cos φ + (y_in − y_on) sin φ − ε_b.

    F_nj = k_b δ_nj^e while δ_nj > 0; the set's force plus the ring damping
    c_b (Ẋ_in − Ẋ_on) pushes the outer ring and pulls the inner ring back.
    """
    xi = p + PXI
    yi = p + PYI
    xo = p + PXO
    yo = p + PYO
    dx = q[xi] - q[xo]
    dy = q[yi] - q[yo]
    cb = tp[n, P_COS_ROLLER]
    sb = tp[n, P_SIN_ROLLER]
    kb = brg[n, B_KB]
    ex = brg[n, B_EXP]
    eps = brg[n, B_EPS]
    frx = 0.0
    fry = 0.0
    if ex == LINE_CONTACT_EXPONENT:
        # in the roller set's frame (roller 0 at φ_0 = ψ_n + ω_cage t): δ_j = u cos(2πj/J) + w sin(2πj/J) − ε_b,
        # and the set's force is summed there and turned back by φ_0 once
        u = dx * cb + dy * sb
        w = dy * cb - dx * sb
        fu = 0.0
        fw = 0.0
        for j in range(roller_cs.shape[1]):
            f = pow_10_9(u * roller_cs[0, j] + w * roller_cs[1, j] - eps)
            fu += f * roller_cs[0, j]
            fw += f * roller_cs[1, j]
        frx = fu * cb - fw * sb
        fry = fu * sb + fw * cb
    else:
        for j in range(roller_cs.shape[1]):
            cphi = cb * roller_cs[0, j] - sb * roller_cs[1, j]
            sphi = sb * roller_cs[0, j] + cb * roller_cs[1, j]
            d = dx * cphi + dy * sphi - eps
            if d > 0.0:
                f = math.exp(ex * math.log(d))
                frx += f * cphi
                fry += f * sphi
    fbx = kb * frx + brg[n, B_CB] * (v[xi] - v[xo])
    fby = kb * fry + brg[n, B_CB] * (v[yi] - v[yo])
    out[xi] -= fbx
    out[yi] -= fby
    out[xo] += fbx
    out[yo] += fby


@njit(cache=True, inline="always")
def fit(n, p, q, v, r_c, r_bp, brg, out):
    """Outer ring n in the planet bore (Eqs. 8–14, 30): the fit's spring–damper, the bore contact and its friction.

    Returns the force on the outer ring (x, y), G_N, G_T, the friction power into
    the vibration and the ring's displacement from the planet (Δx, Δy).
    """
    xo = p + PXO
    yo = p + PYO
    ddx = q[xo] - q[p]
    ddy = q[yo] - q[p + 1]
    dvx = v[xo] - v[p]
    dvy = v[yo] - v[p + 1]
    fox = -(brg[n, B_KD] * ddx + brg[n, B_CD] * dvx)  # Eq. (8), on the outer ring
    foy = -(brg[n, B_KD] * ddy + brg[n, B_CD] * dvy)
    r = math.sqrt(ddx * ddx + ddy * ddy)
    g_n = 0.0
    g_t = 0.0
    power = 0.0
    if r > brg[n, B_CN]:
        cth = ddx / r
        sth = ddy / r
        g_n = brg[n, B_KR] * (r - brg[n, B_CN])  # Eq. (12)
        if brg[n, B_GAMMA] > 0.0:
            ro = brg[n, B_RO]
            dv_vib = -dvx * sth + dvy * cth + ro * (v[UC] / r_c - v[p + PU] / r_bp)
            dv = dv_vib + ro * brg[n, B_SLIP]  # Eq. (13)
            g_t = brg[n, B_GAMMA] * brg[n, B_MU] * g_n * math.tanh(dv / brg[n, B_VEPS])
            power = -g_t * dv_vib
            out[p + PU] += ro * g_t / r_bp
            out[UC] -= ro * g_t / r_c
        fox += -g_n * cth + g_t * sth  # Eq. (14)
        foy += -g_n * sth - g_t * cth
    out[xo] += fox
    out[yo] += foy
    out[p] -= fox
    out[p + 1] -= foy
    return fox, foy, g_n, g_t, power, ddx, ddy


@njit(cache=True, fastmath=FASTMATH, inline="always")
def forces(q, v, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp, out, diag):
    """Generalised forces Q(q, q̇, t) on every degree of freedom [N], into ``out``.

    The sum of the elements above, each by the rule −F ∂δ/∂q. ``diag``
    receives the mesh forces, chain forces, planet-to-pin displacements and
    fit forces of this evaluation (their layout beside
    :func:`model.physics.layout.diag_size`).
    """
    n_planets = brg.shape[0]
    # -- external torques (section 6), with the torque-ripple factor of Eq. (104)
    load_factor = tp[0, P_LOAD]
    for i in range(q.shape[0]):
        out[i] = load[i] * load_factor
    central_supports(q, v, central, out)
    gear_meshes(q, v, glob[G_LINEAR_MESH] > 0.5, mesh_int, mesh_real, tm, out, diag)
    r_c = glob[G_R_C]
    r_bp = glob[G_R_BP]
    for n in range(n_planets):
        p = CENTRAL_DOFS + PLANET_DOFS * n
        x_pin, y_pin = pin(n, p, q, v, brg, tp, out)
        rollers(n, p, q, v, brg, roller_cs, tp, out)
        fox, foy, g_n, g_t, power, ddx, ddy = fit(n, p, q, v, r_c, r_bp, brg, out)
        diag[2 * n_planets + 2 * n] = -fox
        diag[2 * n_planets + 2 * n + 1] = -foy
        diag[4 * n_planets + 2 * n] = q[p] - x_pin
        diag[4 * n_planets + 2 * n + 1] = q[p + 1] - y_pin
        diag[6 * n_planets + n] = power
        diag[7 * n_planets + n] = g_n
        diag[8 * n_planets + n] = g_t
        diag[9 * n_planets + 2 * n] = ddx
        diag[9 * n_planets + 2 * n + 1] = ddy
    return 0


@njit(cache=True)
def potential_energy(q, glob, central, load, mesh_int, mesh_real, brg, roller_cs, tm, tp):
    """Potential energy V(q) [J] of the conservative parts at the time of ``tm``, ``tp``.

    Springs ½kδ², Hertz contacts k_b δ^(e+1)/(e+1), the bore contact ½k_r (r − c_n)²,
    and −load·q. Exact for the undamped, frictionless system at fixed time;
    used by the energy checks (Q = −∂V/∂q there).
    """
    n_planets = brg.shape[0]
    energy = 0.0
    load_factor = tp[0, P_LOAD]
    for i in range(q.shape[0]):
        energy -= load[i] * load_factor * q[i]
    for i in range(CENTRAL_DOFS):
        energy += 0.5 * central[i, 0] * q[i] * q[i]
    linear = glob[G_LINEAR_MESH] > 0.5
    for m in range(mesh_int.shape[0]):
        a = mesh_int[m, M_CENTRAL]
        n = mesh_int[m, M_PLANET]
        p = CENTRAL_DOFS + PLANET_DOFS * n
        delta = line_of_action_projection(q, a, p, mesh_real[m, M_USIGN], tm[m, T_COS], tm[m, T_SIN]) - tm[m, T_E]
        if linear or delta > 0.0:
            energy += 0.5 * tm[m, T_K] * delta * delta
    for n in range(n_planets):
        p = CENTRAL_DOFS + PLANET_DOFS * n
        cpsi = tp[n, P_COS_PSI]
        spsi = tp[n, P_SIN_PSI]
        dxp = q[p + PXI] - (q[XC] - q[UC] * spsi + tp[n, P_PIN_X])
        dyp = q[p + PYI] - (q[YC] + q[UC] * cpsi + tp[n, P_PIN_Y])
        energy += 0.5 * brg[n, B_KPIN] * (dxp * dxp + dyp * dyp)
        energy -= brg[n, B_IMB] * (tp[n, P_COS_IMB] * q[p + PXI] + tp[n, P_SIN_IMB] * q[p + PYI])
        dx = q[p + PXI] - q[p + PXO]
        dy = q[p + PYI] - q[p + PYO]
        ex = brg[n, B_EXP]
        for j in range(roller_cs.shape[1]):
            cphi = tp[n, P_COS_ROLLER] * roller_cs[0, j] - tp[n, P_SIN_ROLLER] * roller_cs[1, j]
            sphi = tp[n, P_SIN_ROLLER] * roller_cs[0, j] + tp[n, P_COS_ROLLER] * roller_cs[1, j]
            d = dx * cphi + dy * sphi - brg[n, B_EPS]
            if d > 0.0:
                energy += brg[n, B_KB] * d ** (ex + 1.0) / (ex + 1.0)
        ddx = q[p + PXO] - q[p]
        ddy = q[p + PYO] - q[p + 1]
        energy += 0.5 * brg[n, B_KD] * (ddx * ddx + ddy * ddy)
        r = math.sqrt(ddx * ddx + ddy * ddy)
        if r > brg[n, B_CN]:
            energy += 0.5 * brg[n, B_KR] * (r - brg[n, B_CN]) ** 2
    return energy


# numba's cache of the functions above follows the sources of every kernel module, not this one's alone
share_cache_stamp(globals())
