"""Assembly: from a :class:`Gearbox`, an operating point and the faults to the kernel's arrays.

Each element (supports, meshes, bearing chain) contributes its rows; the
layouts are the constants of :mod:`model.physics.layout`. The result, :class:`System`,
is what the static solver, the integrator and ``solve_ivp`` all drive, so the
three see exactly the same equations.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import layout as L
from .elements import mesh_damping, mesh_phases, mesh_stiffness_table
from .kinematics import kinematics
from .parameters import Gearbox, OperatingPoint, ParameterError, TorqueRipple, resolve_torque_ripple

#: Points per mesh cycle of the tabulated stiffness (see elements.mesh_stiffness_table).
STIFFNESS_TABLE_POINTS = 16384


def check_faults(faults: Mapping[int, float] | None, planets: int) -> dict[int, float]:
    """Validate ``{planet (1-based): degree_percent}``; return it with float degrees."""
    checked: dict[int, float] = {}
    for planet, degree in (faults or {}).items():
        if isinstance(planet, bool) or not isinstance(planet, (int, np.integer)) or not 1 <= int(planet) <= planets:
            raise ParameterError("fault.planet", f"must be a planet number 1..{planets}, got {planet!r}")
        if (
            isinstance(degree, bool)
            or not isinstance(degree, (int, float, np.floating))
            or not math.isfinite(degree)
            or not 0.0 <= float(degree) < 100.0
        ):
            raise ParameterError("fault.degree_percent", f"must lie in [0, 100) %, got {degree!r}")
        checked[int(planet)] = float(degree)
    return checked


#: The arrays the compiled force functions take after (q, t), and the right-hand side after (t, y): fixed-length
#: tuples, so that a call unpacking them is checked.
ForceArgs = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray
]
KernelArgs = tuple[
    np.ndarray,  # inv_mass
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]


@dataclass(frozen=True)
class System:
    """The assembled equations of motion M q̈ = Q(q, q̇, t), ready for the kernel.

    Attributes are the kernel's arrays (layouts in :mod:`model.physics.layout`) plus
    what post-processing needs. ``faults`` maps planet number (1-based) to
    fault degree [%].
    """

    gearbox: Gearbox
    operating_point: OperatingPoint
    faults: dict
    torque_ripple: TorqueRipple
    mass: np.ndarray
    inv_mass: np.ndarray
    glob: np.ndarray
    central: np.ndarray
    load: np.ndarray
    mesh_int: np.ndarray
    mesh_real: np.ndarray
    tables: np.ndarray
    mean_k: np.ndarray
    brg: np.ndarray
    roller_cs: np.ndarray

    @property
    def planets(self) -> int:
        return self.brg.shape[0]

    @property
    def n_dof(self) -> int:
        return self.mass.shape[0]

    def force_args(self) -> ForceArgs:
        """The arrays of the force functions (:func:`model.physics.kernel.static_forces` and its Jacobian) after
        ``(q, t)``."""
        return (
            self.glob,
            self.central,
            self.load,
            self.mesh_int,
            self.mesh_real,
            self.tables,
            self.mean_k,
            self.brg,
            self.roller_cs,
        )

    def kernel_args(self) -> KernelArgs:
        """The arrays in the order of :func:`model.physics.kernel.rhs` after ``(t, y)``: the inverse mass, then
        :meth:`force_args`."""
        return (self.inv_mass, *self.force_args())

    def with_arrays(self, **arrays: np.ndarray) -> System:
        """A copy with some arrays replaced (continuation, energy checks)."""
        # the names are checked by dataclasses.replace at run time; statically they are only str
        changes: dict[str, Any] = dict(arrays)
        return dataclasses.replace(self, **changes)

    def dof_names(self) -> list[str]:
        names = ["x_c", "y_c", "u_c", "x_r", "y_r", "u_r", "x_s", "y_s", "u_s"]
        for n in range(1, self.planets + 1):
            names += [f"x_p{n}", f"y_p{n}", f"u_p{n}", f"x_i{n}", f"y_i{n}", f"x_o{n}", f"y_o{n}"]
        return names


def assemble(
    gearbox: Gearbox,
    operating_point: OperatingPoint,
    faults: Mapping[int, float] | None = None,
    torque_ripple: TorqueRipple | Mapping | None = None,
) -> System:
    """Assemble the joint model (docs/model.md §2–§6) for one operating point and fault set.

    ``gearbox.errors`` (pin errors, per-planet mesh errors, carrier run-out, planet
    eccentricity) and ``torque_ripple`` enter as Eqs. (100)–(104) of
    docs/model.md §12; at zero they leave every array as before.
    """
    gearbox.validate()
    operating_point.validate()
    ripple = resolve_torque_ripple(torque_ripple)
    errors = gearbox.errors
    g = gearbox.gears
    b = gearbox.bearing
    ch = gearbox.chain
    n_planets = g.planets
    faults = check_faults(faults, n_planets)
    kin = kinematics(gearbox, operating_point.speed_rpm)
    n_dof = L.CENTRAL_DOFS + L.PLANET_DOFS * n_planets

    # -- masses: translational m_j, torsional J_j / r_j² on the u coordinates
    mass = np.empty(n_dof)
    mass[[L.XC, L.YC]] = gearbox.carrier.mass
    mass[L.UC] = gearbox.carrier_torsional_mass
    mass[[L.XR, L.YR]] = gearbox.ring.mass
    mass[L.UR] = gearbox.ring_torsional_mass
    mass[[L.XS, L.YS]] = gearbox.sun.mass
    mass[L.US] = gearbox.sun_torsional_mass
    for n in range(n_planets):
        p = L.CENTRAL_DOFS + L.PLANET_DOFS * n
        mass[p + L.PX] = mass[p + L.PY] = gearbox.planet_mass
        mass[p + L.PU] = gearbox.planet_torsional_mass
        mass[p + L.PXI] = mass[p + L.PYI] = b.inner_ring_mass
        mass[p + L.PXO] = mass[p + L.PYO] = b.outer_ring_mass

    # -- supports (section 6): k, c per central dof; the carrier has no torsional support
    central = np.zeros((L.CENTRAL_DOFS, 2))
    for base, member in ((L.XC, gearbox.carrier), (L.XR, gearbox.ring), (L.XS, gearbox.sun)):
        central[base, :] = central[base + 1, :] = (member.support_stiffness, member.support_damping)
        if member.torsional_support_stiffness > 0:
            central[base + 2, :] = (member.torsional_support_stiffness, member.support_damping)

    # -- load (section 6): T_in on the carrier, T_out = T_in Z_s/(Z_s + Z_r) on the sun
    t_in = operating_point.input_torque
    t_out = t_in * g.sun_teeth / (g.sun_teeth + g.ring_teeth)
    load = np.zeros(n_dof)
    load[L.UC] = -t_in / g.carrier_radius
    load[L.US] = t_out / g.sun_base_radius

    # -- meshes (section 3): sun meshes 0..N−1, ring meshes N..2N−1
    gamma_sun, gamma_ring = mesh_phases(g.sun_teeth, g.ring_teeth, n_planets, g.ring_sun_mesh_phase)
    c_sun = mesh_damping(
        g.mesh_damping_ratio, g.mean_mesh_stiffness, gearbox.sun_torsional_mass, gearbox.planet_torsional_mass
    )
    c_ring = mesh_damping(
        g.mesh_damping_ratio, g.mean_mesh_stiffness, gearbox.ring_torsional_mass, gearbox.planet_torsional_mass
    )
    mesh_int = np.zeros((2 * n_planets, 3), dtype=np.int64)
    mesh_real = np.zeros((2 * n_planets, L.MESH_REAL_SIZE))
    mesh_offset = errors.per_planet("mesh_error_offset_m", n_planets)  # Δē_n (Eq. 102)
    eccentricity = errors.per_planet("planet_eccentricity_m", n_planets)  # ε_n (Eq. 103)
    eccentricity_phase = errors.per_planet("planet_eccentricity_phase_rad", n_planets)
    for n in range(n_planets):
        for m, central_dof, usign, asign, gamma, c, table in (
            (n, L.XS, 1.0, -1.0, gamma_sun[n], c_sun, 0),
            (n_planets + n, L.XR, -1.0, 1.0, gamma_ring[n], c_ring, 1),
        ):
            mesh_int[m] = (central_dof, n, table)
            mesh_real[m, L.M_USIGN] = usign
            mesh_real[m, L.M_ASIGN] = asign
            mesh_real[m, L.M_GAMMA] = gamma
            mesh_real[m, L.M_DAMPING] = c
            mesh_real[m, L.M_E_MEAN] = g.transmission_error_mean + mesh_offset[n]
            mesh_real[m, L.M_E_AMP] = g.transmission_error_amplitude
            # the planet's run-out seen along each line of action: + α on the sun mesh, − α on the ring mesh
            mesh_real[m, L.M_ECC_AMP] = eccentricity[n]
            mesh_real[m, L.M_ECC_PHASE] = eccentricity_phase[n] - asign * g.pressure_angle_rad
    tables = np.vstack(
        [
            mesh_stiffness_table(g.mean_mesh_stiffness, g.contact_ratio_sun, g.fourier_terms, STIFFNESS_TABLE_POINTS),
            mesh_stiffness_table(g.mean_mesh_stiffness, g.contact_ratio_ring, g.fourier_terms, STIFFNESS_TABLE_POINTS),
        ]
    )
    mean_k = np.array([g.mean_mesh_stiffness, g.mean_mesh_stiffness])

    # -- bearing chains (sections 4–5)
    omega_p = kin.planet_spin_rad_s
    pin_radial, pin_tangential = errors.pin_errors(n_planets)  # Eqs. (100)–(101)
    brg = np.zeros((n_planets, L.BRG_SIZE))
    for n in range(n_planets):
        degree = faults.get(n + 1, 0.0)
        loose = degree > 0.0
        eccentric = degree / 100.0 * ch.max_eccentric_distance
        brg[n, L.B_KB] = b.contact_stiffness
        brg[n, L.B_EXP] = b.contact_exponent
        brg[n, L.B_EPS] = b.radial_clearance
        brg[n, L.B_CB] = b.roller_damping
        brg[n, L.B_KPIN] = ch.pin_stiffness
        brg[n, L.B_CPIN] = ch.pin_damping
        brg[n, L.B_KD] = ch.fit_stiffness_loose if loose else ch.fit_stiffness_normal
        brg[n, L.B_CD] = ch.fit_damping
        brg[n, L.B_KR] = ch.bore_contact_stiffness
        brg[n, L.B_CN] = ch.fit_clearance + eccentric
        brg[n, L.B_GAMMA] = 1.0 if loose else 0.0
        brg[n, L.B_MU] = ch.friction_coefficient
        # the loose outer ring lags the planet's spin by the fraction s: Ω_slip = −s Ω_p
        # (docs/model.md §11: Ω_slip = +s Ω_p with the signed Ω_p would make friction feed the vibration)
        brg[n, L.B_SLIP] = -ch.slip_ratio * omega_p if loose else 0.0
        brg[n, L.B_RO] = b.outer_ring_radius
        brg[n, L.B_VEPS] = ch.friction_regularisation_speed
        brg[n, L.B_IMB] = b.inner_ring_mass * eccentric * omega_p**2
        brg[n, L.B_PSI0] = gearbox.initial_carrier_angle_rad + 2.0 * math.pi * n / n_planets
        brg[n, L.B_PIN_ER] = pin_radial[n]
        brg[n, L.B_PIN_ET] = pin_tangential[n]
    j = np.arange(b.rollers)
    # roller j's angle in the set, 2π j / J: row 0 cosines, row 1 sines (contiguous rows, so the roller
    # loop of the kernel vectorises)
    roller_cs = np.vstack([np.cos(2 * np.pi * j / b.rollers), np.sin(2 * np.pi * j / b.rollers)])

    glob = np.zeros(L.GLOB_SIZE)
    glob[L.G_OMEGA_C] = operating_point.carrier_rad_s
    glob[L.G_MESH_HZ] = kin.mesh_hz
    glob[L.G_OMEGA_M] = 2.0 * math.pi * kin.mesh_hz
    glob[L.G_OMEGA_ROLLER] = operating_point.carrier_rad_s + kin.cage_rad_s
    glob[L.G_OMEGA_IMB] = operating_point.carrier_rad_s + omega_p
    glob[L.G_COS_ALPHA] = math.cos(g.pressure_angle_rad)
    glob[L.G_SIN_ALPHA] = math.sin(g.pressure_angle_rad)
    glob[L.G_R_C] = g.carrier_radius
    glob[L.G_R_BP] = g.planet_base_radius
    glob[L.G_TABLE_POINTS] = STIFFNESS_TABLE_POINTS
    glob[L.G_RIPPLE_A1] = ripple.p1
    glob[L.G_RIPPLE_PHI1] = ripple.p1_phase_rad
    glob[L.G_RIPPLE_A3] = ripple.p3
    glob[L.G_RIPPLE_PHI3] = ripple.p3_phase_rad
    glob[L.G_OMEGA_P] = omega_p

    return System(
        gearbox=gearbox,
        operating_point=operating_point,
        faults=faults,
        torque_ripple=ripple,
        mass=mass,
        inv_mass=1.0 / mass,
        glob=glob,
        central=central,
        load=load,
        mesh_int=mesh_int,
        mesh_real=mesh_real,
        tables=tables,
        mean_k=mean_k,
        brg=brg,
        roller_cs=roller_cs,
    )
