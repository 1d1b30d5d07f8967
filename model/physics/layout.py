"""The layouts of the kernel's arrays: which row or column of each holds what.

The arrays come from :func:`model.physics.assembly.assemble`; the compiled modules
(:mod:`model.physics.time_terms`, :mod:`model.physics.forces`, :mod:`model.physics.kernel`)
read them by the integer constants below, which numba compiles in as constants.

Degrees of freedom (docs/model.md §2), fixed frame, small displacements:
``x_c y_c u_c  x_r y_r u_r  x_s y_s u_s`` then per planet n
``x_pn y_pn u_pn  x_in y_in  x_on y_on``: 9 + 7N. The state is ``[q, q̇]``.
"""

from __future__ import annotations

# ---- degrees of freedom
XC, YC, UC, XR, YR, UR, XS, YS, US = range(9)
CENTRAL_DOFS = 9
PLANET_DOFS = 7
PX, PY, PU, PXI, PYI, PXO, PYO = range(7)  # offsets inside a planet's block

# ---- glob: scalars shared by all elements
G_OMEGA_C = 0  # ω_c [rad/s]
G_MESH_HZ = 1  # f_m [Hz]
G_OMEGA_M = 2  # ω_m [rad/s]
G_OMEGA_ROLLER = 3  # ω_c + ω_cage [rad/s]: roller set in the fixed frame
G_OMEGA_IMB = 4  # ω_c + Ω_p [rad/s]: inner-ring imbalance direction
G_COS_ALPHA = 5
G_SIN_ALPHA = 6
G_R_C = 7  # r_c [m]
G_R_BP = 8  # r_bp [m]
G_STATIC = 9  # 1: mean mesh stiffness k̄ and mean error ē (static problem, energy checks)
G_LINEAR_MESH = 10  # 1: meshes carry tension too (no tooth separation)
G_TABLE_POINTS = 11  # points per mesh cycle of the stiffness tables
G_RIPPLE_A1 = 12  # a_1, 1P torque ripple amplitude [-] (Eq. 104)
G_RIPPLE_PHI1 = 13  # φ_1 [rad]
G_RIPPLE_A3 = 14  # a_3, 3P torque ripple amplitude [-]
G_RIPPLE_PHI3 = 15  # φ_3 [rad]
G_OMEGA_P = 16  # Ω_p, planet spin relative to the carrier [rad/s] (planet eccentricity, Eq. 103)
GLOB_SIZE = 17

# ---- mesh_int columns
M_CENTRAL = 0  # first dof of the central member (XS or XR)
M_PLANET = 1  # planet index n
M_TABLE = 2  # 0 sun table, 1 ring table
# ---- mesh_real columns
M_USIGN = 0  # +1 (sun: + u_pn) or −1 (ring: − u_pn) in δ (Eqs. 18, 20)
M_ASIGN = 1  # −1: ψ_sn = ψ_n − α; +1: ψ_rn = ψ_n + α (Eqs. 19, 21)
M_GAMMA = 2  # mesh phase γ [cycles]
M_DAMPING = 3  # c [N s/m] (Eq. 36)
M_E_MEAN = 4  # ē + Δē_n [m] (Eq. 102)
M_E_AMP = 5  # e_a [m]
M_ECC_AMP = 6  # ε_n, planet eccentricity [m] (Eq. 103)
M_ECC_PHASE = 7  # φ_n ± α [rad]: + α on the sun mesh, − α on the ring mesh
MESH_REAL_SIZE = 8

# ---- time terms of one mesh (tm rows)
T_COS = 0
T_SIN = 1
T_K = 2
T_E = 3
T_EDOT = 4
TM_SIZE = 5
# ---- time terms of one planet (tp rows)
P_COS_PSI = 0
P_SIN_PSI = 1
P_COS_ROLLER = 2
P_SIN_ROLLER = 3
P_COS_IMB = 4
P_SIN_IMB = 5
P_PIN_X = 6  # pin offset in the fixed frame, e_r cos ψ − e_t sin ψ [m] (Eq. 100)
P_PIN_Y = 7  # e_r sin ψ + e_t cos ψ [m]
P_PIN_VX = 8  # its velocity −ω_c · P_PIN_Y [m/s] (Eq. 100)
P_PIN_VY = 9  # ω_c · P_PIN_X [m/s]
P_LOAD = 10  # torque factor 1 + a_1 sin(ω_c t + φ_1) + a_3 sin(3 ω_c t + φ_3), the same in every row (Eq. 104)
TP_SIZE = 11

# ---- brg columns: bearing chain of planet n
B_KB = 0  # k_b [N/m^e] (Eq. 4)
B_EXP = 1  # e [-]
B_EPS = 2  # ε_b [m] (Eq. 1)
B_CB = 3  # c_b [N s/m]
B_KPIN = 4  # k_pin [N/m]
B_CPIN = 5  # c_pin [N s/m]
B_KD = 6  # k_d [N/m] (Eq. 8)
B_CD = 7  # c_d [N s/m] (Eq. 8)
B_KR = 8  # k_r [N/m] (Eq. 12)
B_CN = 9  # c_n [m] (Eq. 12)
B_GAMMA = 10  # γ_n fault indicator (Eq. 12)
B_MU = 11  # friction coefficient (Eq. 13)
B_SLIP = 12  # Ω_slip [rad/s]
B_RO = 13  # R_o [m]
B_VEPS = 14  # v_ε [m/s]
B_IMB = 15  # m_in e_n Ω_p² [N] (Eq. 16)
B_PSI0 = 16  # ψ_n(0) [rad]
B_PIN_ER = 17  # e_r,n, radial pin error in the carrier frame, carrier run-out included [m] (Eqs. 100–101)
B_PIN_ET = 18  # e_t,n, tangential pin error [m]
BRG_SIZE = 19

# ---- diag: per-evaluation outputs, blocks of N (or 2N) values
DIAG_PER_PLANET = 11


def diag_size(planets: int) -> int:
    """Length of the diagnostics vector for N planets."""
    return DIAG_PER_PLANET * planets


# diag blocks, in units of N: [0, 2) mesh forces (sun n, then ring n); [2, 4)
# chain force on planet (x, y interleaved); [4, 6) planet minus pin (x, y
# interleaved); 6 friction power into the vibration; 7 G_N; 8 G_T; [9, 11)
# outer ring minus planet (x, y interleaved).
