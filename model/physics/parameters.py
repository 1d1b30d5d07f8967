"""Parameter sets of the joint planetary-gear-train / planet-bearing model.

SI in, SI out: every field is in metres, kilograms, seconds, newtons and
radians unless its name says otherwise. Defaults are docs/model.md §9 (the
reference paper's Table A1 and the derived values); the preset ``paper-2mw``
is exactly those defaults.

The classes only gather and check parameters; the physics lives in
:mod:`model.physics.elements` and the compiled kernel (:mod:`model.physics.kernel`,
:mod:`model.physics.forces`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError


class ParameterError(InputError):
    """An invalid model parameter.

    Attributes
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"gears.ring_teeth"``.
    message : str
        What is wrong and how to fix it.
    """


def _real(path: str, value: Any) -> float:
    """``value`` as a float; a ParameterError naming ``path`` for a non-number, or an integer too large for
    a float (JSON integers are unbounded: ``1e400`` written out in digits would overflow every later check)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(path, f"must be a number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError:
        assert isinstance(value, int)  # float(x) of a float never overflows: only an unbounded int does
        raise ParameterError(path, f"must be a finite number, got an integer of {value.bit_length()} bits") from None


def _positive(path: str, value: float) -> None:
    x = _real(path, value)
    if not (math.isfinite(x) and x > 0):
        raise ParameterError(path, f"must be a finite number > 0, got {value!r}")


def _nonnegative(path: str, value: float) -> None:
    x = _real(path, value)
    if not (math.isfinite(x) and x >= 0):
        raise ParameterError(path, f"must be a finite number >= 0, got {value!r}")


def _in_range(path: str, value: float, lo: float, hi: float, why: str = "") -> None:
    x = _real(path, value)
    if not (math.isfinite(x) and lo <= x <= hi):
        shown = value if isinstance(value, float) or abs(value) < 10**15 else f"an integer of {value.bit_length()} bits"
        raise ParameterError(path, f"must lie in [{lo:g}, {hi:g}]{' ' + why if why else ''}, got {shown!r}")


def _whole(path: str, value: Any, lo: int, hi: int, why: str = "") -> None:
    """A whole number in [lo, hi] (the bound checked on the int itself: no float conversion to overflow)."""
    if not isinstance(value, int) or isinstance(value, bool):
        raise ParameterError(path, f"must be a whole number, got {value!r}")
    if not lo <= value <= hi:
        shown = value if abs(value) < 10**15 else f"an integer of {value.bit_length()} bits"
        raise ParameterError(path, f"must be a whole number in [{lo}, {hi}]{' ' + why if why else ''}, got {shown}")


def _check_fields(obj: Any, prefix: str, positive: tuple[str, ...] = (), nonnegative: tuple[str, ...] = ()) -> None:
    for name in positive:
        _positive(f"{prefix}.{name}", getattr(obj, name))
    for name in nonnegative:
        _nonnegative(f"{prefix}.{name}", getattr(obj, name))


def _ranges(obj: Any, prefix: str, ranges: Mapping[str, tuple]) -> None:
    """``{field: (lo, hi, why)}``: each field a finite number in its physical range, the reason in the message."""
    for name, (lo, hi, why) in ranges.items():
        _in_range(f"{prefix}.{name}" if prefix else name, getattr(obj, name), lo, hi, why)


#: Physical ranges of the parameters [SI], wide enough for any wind-turbine or industrial planetary stage
#: (the paper-2mw preset sits well inside each) and narrow enough that the model stays a model of a gearbox:
#: a planet of 1e-300 kg, a bearing of 24 000 rollers or 10^400 Fourier terms is refused naming the field.
STIFFNESS_RANGE = (1.0e5, 1.0e13, "N/m (from a soft rubber mount to a solid steel contact)")
DAMPING_RANGE = (0.0, 1.0e9, "N s/m")
CENTRAL_MASS_RANGE = (1.0, 1.0e6, "kg (a central member of 1 kg to 1000 t)")
PLANET_MASS_RANGE = (1.0, 1.0e5, "kg (a planet of 1 kg to 100 t)")
#: Fourier terms of the mesh stiffness: the default 50 resolves the mesh-stiffness square wave far beyond
#: the record's band; more only costs time (the stiffness table is 16384 points x Q).
MAX_FOURIER_TERMS = 200
#: Rollers of one planet bearing: large cylindrical roller bearings have 12-60; 100 leaves margin.
MAX_ROLLERS = 100
MAX_PLANETS = 12
MAX_TEETH = 500
GEARBOX_NAME_MAX = 64


@dataclass(frozen=True)
class GearSet:
    """Teeth, geometry and mesh properties of the planetary stage.

    Attributes
    ----------
    sun_teeth, ring_teeth, planet_teeth : int
        Tooth numbers Z_s, Z_r, Z_p [-].
    planets : int
        Number of planets N [-].
    module_m : float
        Normal module [m].
    pressure_angle_rad : float
        Pressure angle α of both meshes [rad].
    mean_mesh_stiffness : float
        Average mesh stiffness k̄ of each mesh [N/m] (Eq. 34).
    contact_ratio_sun, contact_ratio_ring : float
        Contact ratios ε_s, ε_r [-] of the sun–planet and ring–planet meshes.
    fourier_terms : int
        Number Q of Fourier terms of the mesh stiffness (Eq. 34) [-].
    mesh_damping_ratio : float
        ζ of Eq. (36) [-].
    transmission_error_amplitude : float
        e_a of Eqs. (37)–(38) [m].
    transmission_error_mean : float
        ē [m].
    ring_sun_mesh_phase : float
        γ_rs, the sun-to-ring mesh phase offset [cycles].
    """

    sun_teeth: int = 19
    ring_teeth: int = 86
    planet_teeth: int = 33
    planets: int = 3
    module_m: float = 0.045
    pressure_angle_rad: float = math.radians(20.0)
    mean_mesh_stiffness: float = 1.0e10
    contact_ratio_sun: float = 1.6
    contact_ratio_ring: float = 1.8
    fourier_terms: int = 50
    mesh_damping_ratio: float = 0.05
    transmission_error_amplitude: float = 5.0e-6
    transmission_error_mean: float = 0.0
    ring_sun_mesh_phase: float = 0.0

    # Largest |Z_r − (Z_s + 2 Z_p)| accepted as profile shift [teeth].
    PROFILE_SHIFT_TOLERANCE_TEETH = 2

    @property
    def sun_pitch_radius(self) -> float:
        """Pitch radius r_s = m Z_s / 2 [m]."""
        return self.module_m * self.sun_teeth / 2.0

    @property
    def ring_pitch_radius(self) -> float:
        """Pitch radius r_r = m Z_r / 2 [m]."""
        return self.module_m * self.ring_teeth / 2.0

    @property
    def planet_pitch_radius(self) -> float:
        """Pitch radius r_p = m Z_p / 2 [m]."""
        return self.module_m * self.planet_teeth / 2.0

    @property
    def sun_base_radius(self) -> float:
        """Base radius r_bs = r_s cos α [m]."""
        return self.sun_pitch_radius * math.cos(self.pressure_angle_rad)

    @property
    def ring_base_radius(self) -> float:
        """Base radius r_br = r_r cos α [m]."""
        return self.ring_pitch_radius * math.cos(self.pressure_angle_rad)

    @property
    def planet_base_radius(self) -> float:
        """Base radius r_bp = r_p cos α [m]."""
        return self.planet_pitch_radius * math.cos(self.pressure_angle_rad)

    @property
    def carrier_radius(self) -> float:
        """Centre distance r_c = (r_s + r_r) / 2 [m] (docs/model.md §2).

        With Z_r ≠ Z_s + 2 Z_p (profile shift) this centre distance keeps the
        torque balance exact.
        """
        return 0.5 * (self.sun_pitch_radius + self.ring_pitch_radius)

    def validate(self, prefix: str = "gears") -> None:
        for name in ("sun_teeth", "ring_teeth", "planet_teeth", "planets", "fourier_terms"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ParameterError(f"{prefix}.{name}", f"must be a whole number >= 1, got {value!r}")
        for name in ("sun_teeth", "ring_teeth", "planet_teeth"):
            _whole(f"{prefix}.{name}", getattr(self, name), 1, MAX_TEETH, "(teeth of one gear)")
        _whole(f"{prefix}.planets", self.planets, 1, MAX_PLANETS, "(planets of one stage)")
        _whole(
            f"{prefix}.fourier_terms",
            self.fourier_terms,
            1,
            MAX_FOURIER_TERMS,
            "(terms of the mesh-stiffness series: 50 already resolves it far beyond any record's band)",
        )
        if self.sun_teeth < 8 or self.planet_teeth < 8:
            raise ParameterError(
                f"{prefix}.sun_teeth" if self.sun_teeth < 8 else f"{prefix}.planet_teeth",
                "fewer than 8 teeth is not a gear this model describes",
            )
        if self.planets < 2:
            raise ParameterError(f"{prefix}.planets", f"a planetary stage needs at least 2 planets, got {self.planets}")
        if (self.sun_teeth + self.ring_teeth) % self.planets != 0:
            raise ParameterError(
                f"{prefix}.planets",
                f"assembly condition violated: (Z_s + Z_r)/N = ({self.sun_teeth} + {self.ring_teeth})/"
                f"{self.planets} is not a whole number; equally spaced planets cannot be assembled",
            )
        mismatch = self.ring_teeth - (self.sun_teeth + 2 * self.planet_teeth)
        if abs(mismatch) > self.PROFILE_SHIFT_TOLERANCE_TEETH:
            raise ParameterError(
                f"{prefix}.ring_teeth",
                f"Z_r = {self.ring_teeth} differs from Z_s + 2 Z_p = {self.sun_teeth + 2 * self.planet_teeth} "
                f"by {mismatch} teeth; more than {self.PROFILE_SHIFT_TOLERANCE_TEETH} cannot be taken up by "
                "profile shift",
            )
        # neighbouring planets must not touch: centre distance 2 r_c sin(π/N) above the tip diameter m (Z_p + 2)
        gap = (self.sun_teeth + self.ring_teeth) / 2.0 * math.sin(math.pi / self.planets) - (self.planet_teeth + 2)
        if gap <= 0:
            raise ParameterError(
                f"{prefix}.planets",
                f"{self.planets} planets of {self.planet_teeth} teeth do not fit around the sun inside the ring: "
                f"neighbouring planets overlap by {-gap:.3g} modules (the centre distance 2 r_c sin(pi/N) must "
                "exceed the planet's tip diameter m (Z_p + 2))",
            )
        _check_fields(
            self,
            prefix,
            positive=("module_m", "mean_mesh_stiffness"),
            nonnegative=("mesh_damping_ratio", "transmission_error_amplitude"),
        )
        _ranges(
            self,
            prefix,
            {
                "module_m": (1.0e-4, 0.1, "m (gear modules run from 0.1 mm to 100 mm)"),
                "mean_mesh_stiffness": (1.0e6, 1.0e12, "N/m (steel spur meshes: 1e8 to 1e11)"),
                "transmission_error_amplitude": (0.0, 1.0e-3, "m (1 mm is far beyond any tolerance class)"),
                "transmission_error_mean": (-1.0e-3, 1.0e-3, "m"),
                "ring_sun_mesh_phase": (-1.0e3, 1.0e3, "cycles"),
            },
        )
        _in_range(f"{prefix}.pressure_angle_rad", self.pressure_angle_rad, math.radians(10), math.radians(35))
        _in_range(f"{prefix}.contact_ratio_sun", self.contact_ratio_sun, 1.0, 2.0)
        _in_range(f"{prefix}.contact_ratio_ring", self.contact_ratio_ring, 1.0, 2.0)
        _in_range(f"{prefix}.mesh_damping_ratio", self.mesh_damping_ratio, 0.0, 0.5)
        if not math.isfinite(_real(f"{prefix}.transmission_error_mean", self.transmission_error_mean)):
            raise ParameterError(f"{prefix}.transmission_error_mean", "must be finite")
        if not math.isfinite(_real(f"{prefix}.ring_sun_mesh_phase", self.ring_sun_mesh_phase)):
            raise ParameterError(f"{prefix}.ring_sun_mesh_phase", "must be finite")


@dataclass(frozen=True)
class CentralMember:
    """A central member (sun, ring or carrier) on its supports.

    Attributes
    ----------
    mass : float
        Translational mass m_j [kg].
    support_stiffness : float
        Translational support stiffness k_jx = k_jy [N/m].
    torsional_support_stiffness : float
        Support stiffness k_ju on the coordinate u_j = r_j θ_j [N/m]; 0 for
        the carrier, which has no torsional support.
    support_damping : float
        Support damping c_j on x, y [N s/m] (and on u where k_ju > 0).
    """

    mass: float
    support_stiffness: float
    torsional_support_stiffness: float
    support_damping: float

    def validate(self, prefix: str) -> None:
        _check_fields(
            self,
            prefix,
            positive=("mass", "support_stiffness"),
            nonnegative=("torsional_support_stiffness", "support_damping"),
        )
        _ranges(
            self,
            prefix,
            {"mass": CENTRAL_MASS_RANGE, "support_stiffness": STIFFNESS_RANGE, "support_damping": DAMPING_RANGE},
        )
        if self.torsional_support_stiffness != 0:
            _in_range(f"{prefix}.torsional_support_stiffness", self.torsional_support_stiffness, *STIFFNESS_RANGE)


@dataclass(frozen=True)
class PlanetBearing:
    """The planet bearing: rollers between an inner ring on the pin and an outer ring in the planet bore.

    Attributes
    ----------
    inner_ring_radius, outer_ring_radius : float
        Raceway radii r_i, r_o [m]; R_o = r_o in Eq. (13).
    width : float
        Bearing width [m] (kept for reference; the lumped model does not use it).
    rollers : int
        Number J of rolling elements [-].
    contact_stiffness : float
        k_b of Eq. (4) [N/m^e].
    contact_exponent : float
        e of Eq. (4) [-]: 10/9 for cylindrical rollers, 3/2 for balls.
    radial_clearance : float
        ε_b of Eq. (1) [m].
    contact_angle_rad : float
        α_b of Eq. (3) [rad].
    roller_damping : float
        c_b, viscous damping between the two rings [N s/m].
    inner_ring_mass, outer_ring_mass : float
        m_in, m_on [kg].
    """

    inner_ring_radius: float = 0.2551
    outer_ring_radius: float = 0.340
    width: float = 0.160
    rollers: int = 24
    contact_stiffness: float = 6.0e6 * 1000.0 ** (10.0 / 9.0)
    contact_exponent: float = 10.0 / 9.0
    radial_clearance: float = 5.0e-5
    contact_angle_rad: float = 0.0
    roller_damping: float = 2.0e4
    inner_ring_mass: float = 80.0
    outer_ring_mass: float = 120.0

    @property
    def pitch_diameter(self) -> float:
        """D_p = r_i + r_o [m] (docs/model.md §9)."""
        return self.inner_ring_radius + self.outer_ring_radius

    @property
    def roller_diameter(self) -> float:
        """D_b = 0.6 (r_o − r_i) [m] (docs/model.md §9)."""
        return 0.6 * (self.outer_ring_radius - self.inner_ring_radius)

    def validate(self, prefix: str = "bearing") -> None:
        _check_fields(
            self,
            prefix,
            positive=(
                "inner_ring_radius",
                "outer_ring_radius",
                "width",
                "contact_stiffness",
                "contact_exponent",
                "inner_ring_mass",
                "outer_ring_mass",
            ),
            nonnegative=("roller_damping",),
        )
        if self.outer_ring_radius <= self.inner_ring_radius:
            raise ParameterError(
                f"{prefix}.outer_ring_radius", "must exceed inner_ring_radius: the rollers sit between the rings"
            )
        if not isinstance(self.rollers, int) or isinstance(self.rollers, bool) or self.rollers < 3:
            raise ParameterError(f"{prefix}.rollers", f"must be a whole number >= 3, got {self.rollers!r}")
        _whole(
            f"{prefix}.rollers",
            self.rollers,
            3,
            MAX_ROLLERS,
            "(large cylindrical roller bearings have 12-60; each roller costs simulation time)",
        )
        _ranges(
            self,
            prefix,
            {
                "inner_ring_radius": (1.0e-3, 2.0, "m"),
                "outer_ring_radius": (1.0e-3, 2.0, "m"),
                "width": (1.0e-3, 2.0, "m"),
                "contact_stiffness": (1.0e6, 1.0e14, "N/m^e (roller contacts: 1e8 to 1e12)"),
                "roller_damping": DAMPING_RANGE,
                "inner_ring_mass": (0.1, 1.0e5, "kg"),
                "outer_ring_mass": (0.1, 1.0e5, "kg"),
            },
        )
        _in_range(f"{prefix}.contact_exponent", self.contact_exponent, 1.0, 2.0)
        _in_range(f"{prefix}.radial_clearance", self.radial_clearance, 0.0, 1e-3)
        _in_range(f"{prefix}.contact_angle_rad", self.contact_angle_rad, 0.0, math.radians(45))


@dataclass(frozen=True)
class BearingChain:
    """Pin, fit and looseness parameters of the bearing chain (docs/model.md §5).

    Attributes
    ----------
    pin_stiffness, pin_damping : float
        k_pin [N/m], c_pin [N s/m]: inner ring on the carrier pin.
    bore_contact_stiffness : float
        k_r of Eq. (12) [N/m]: outer ring against the planet bore.
    fit_damping : float
        c_d of Eq. (8) [N s/m].
    fit_stiffness_normal, fit_stiffness_loose : float
        k_d of Eq. (8) in the tight and the loose state [N/m].
    friction_coefficient : float
        Coulomb coefficient (the paper's f_c) of Eq. (13) [-].
    slip_ratio : float
        s, the creep of the loose outer ring Ω_slip = s Ω_p [-].
    friction_regularisation_speed : float
        v_ε of the regularised Coulomb law [m/s].
    fit_clearance : float
        c_0, the transition-fit clearance of a tight ring [m].
    max_eccentric_distance : float
        c_max, the eccentric distance of a 100 % fault [m].
    """

    pin_stiffness: float = 1.2e9
    pin_damping: float = 2.0e6
    bore_contact_stiffness: float = 1.2e9
    fit_damping: float = 2.0e6
    fit_stiffness_normal: float = 3.0e8
    fit_stiffness_loose: float = 1.0e7
    friction_coefficient: float = 0.15
    slip_ratio: float = 0.05
    friction_regularisation_speed: float = 1.0e-3
    fit_clearance: float = 1.0e-6
    max_eccentric_distance: float = 0.010

    def validate(self, prefix: str = "chain") -> None:
        _check_fields(
            self,
            prefix,
            positive=(
                "pin_stiffness",
                "bore_contact_stiffness",
                "fit_stiffness_normal",
                "fit_stiffness_loose",
                "friction_regularisation_speed",
                "fit_clearance",
                "max_eccentric_distance",
            ),
            nonnegative=("pin_damping", "fit_damping"),
        )
        _in_range(f"{prefix}.friction_coefficient", self.friction_coefficient, 0.0, 1.0)
        _in_range(f"{prefix}.slip_ratio", self.slip_ratio, 0.0, 1.0)
        _ranges(
            self,
            prefix,
            {
                "pin_stiffness": STIFFNESS_RANGE,
                "bore_contact_stiffness": STIFFNESS_RANGE,
                "fit_stiffness_normal": STIFFNESS_RANGE,
                "fit_stiffness_loose": STIFFNESS_RANGE,
                "pin_damping": DAMPING_RANGE,
                "fit_damping": DAMPING_RANGE,
                "friction_regularisation_speed": (1.0e-6, 1.0, "m/s"),
                "fit_clearance": (1.0e-9, 1.0e-3, "m (a transition fit: micrometres)"),
                "max_eccentric_distance": (1.0e-6, 0.05, "m (the ring cannot wander further than 5 cm in its bore)"),
            },
        )


@dataclass(frozen=True)
class TransmissionPath:
    """The adjustable-weight Gaussian path window of Eq. (39) and the sensor.

    Attributes
    ----------
    weight : float
        θ_w, the vertex parameter [-]; √(2π) gives a peak weight of 1.
    centre_rad : float
        μ, the centre of the window in the planet-to-sensor angle [rad].
    tightness : float
        η [-]: larger is a narrower window.
    sensor_angle_rad : float
        ψ_sensor, the accelerometer's angle on the ring, counter-clockwise from +x [rad].
    """

    weight: float = math.sqrt(2.0 * math.pi)
    centre_rad: float = 0.0
    tightness: float = 4.0
    sensor_angle_rad: float = math.pi / 2.0

    def validate(self, prefix: str = "path") -> None:
        _check_fields(self, prefix, positive=("weight", "tightness"))
        _ranges(
            self,
            prefix,
            {
                "weight": (1.0e-6, 1.0e3, "(the window's vertex parameter)"),
                "tightness": (1.0e-3, 1.0e3, "(the window's width parameter)"),
                "sensor_angle_rad": (-4 * math.pi, 4 * math.pi, "rad"),
            },
        )
        _in_range(f"{prefix}.centre_rad", self.centre_rad, -math.pi, math.pi)
        if not math.isfinite(self.sensor_angle_rad):
            raise ParameterError(f"{prefix}.sensor_angle_rad", "must be finite")


#: Largest pin position error, carrier run-out, planet eccentricity and mean transmission-error
#: offset accepted [m]: 1 mm is far beyond any gearbox tolerance class (ISO 1328 grades put
#: pin-hole position and run-out tolerances of a gear this size at tens of micrometres).
MAX_MANUFACTURING_ERROR_M = 1.0e-3


def _per_planet(path: str, values: Any, planets: int, bound: float | None = None, nonnegative: bool = False) -> None:
    """Check a per-planet tuple: empty (all zeros) or N finite numbers, within ±bound."""
    if not isinstance(values, tuple):
        raise ParameterError(
            path, f"must be a list of {planets} numbers (one per planet) or empty, got {type(values).__name__}"
        )
    if len(values) not in (0, planets):
        raise ParameterError(path, f"needs one value per planet ({planets}) or none (all zero), got {len(values)}")
    for i, value in enumerate(values):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(_real(f"{path}", value)):
            raise ParameterError(path, f"planet {i + 1}: must be a finite number, got {value!r}")
        if nonnegative and value < 0:
            raise ParameterError(path, f"planet {i + 1}: must be >= 0, got {value!r}")
        if bound is not None and abs(value) > bound:
            raise ParameterError(path, f"planet {i + 1}: |{value!r}| exceeds {bound} m")


@dataclass(frozen=True)
class ManufacturingErrors:
    """Manufacturing and assembly errors of a real (healthy but not ideal) planetary stage.

    SI units; every field defaults to zero, the ideal gearbox of docs/model.md. Per-planet
    fields are tuples with one value per planet (planet 1 first), or empty for all
    zeros; lists (from JSON) become tuples, so a gearbox stays hashable and
    comparable. Equations (100)–(103) of docs/model.md §12.

    Attributes
    ----------
    pin_radial_error_m, pin_tangential_error_m : tuple of float
        e_r,n, e_t,n: the pin of planet n displaced in the carrier frame, radially
        outward and tangentially in the direction of carrier rotation [m] (Eq. 100).
        The classic source of unequal load sharing (Bodas & Kahraman 2004; Singh 2005).
    mesh_error_offset_m : tuple of float
        Δē_n, an offset of the mean transmission error ē on both meshes (sun and ring)
        of planet n [m], positive along the line of action as less compression; a
        planet tooth-thickness deviation Δs_n (thicker > 0) is Δē_n = −(Δs_n / 2) cos α
        (Eq. 102).
    carrier_runout_m, carrier_runout_phase_rad : float
        e_c, φ_c: every pin displaced by the same vector of length e_c at angle φ_c from
        planet 1's radial direction, counter-clockwise, fixed in the carrier [m], [rad].
        It is implemented as extra radial and tangential pin errors (Eq. 101).
    planet_eccentricity_m, planet_eccentricity_phase_rad : tuple of float
        ε_n, φ_n: run-out of planet n's pitch circle about its bore [m], and its angle at
        t = 0 in the planet [rad]: a transmission error at the planet's spin frequency
        f_p (relative to the carrier) on both of its meshes (Eq. 103).
    """

    pin_radial_error_m: tuple = ()
    pin_tangential_error_m: tuple = ()
    mesh_error_offset_m: tuple = ()
    carrier_runout_m: float = 0.0
    carrier_runout_phase_rad: float = 0.0
    planet_eccentricity_m: tuple = ()
    planet_eccentricity_phase_rad: tuple = ()

    PER_PLANET = (
        "pin_radial_error_m",
        "pin_tangential_error_m",
        "mesh_error_offset_m",
        "planet_eccentricity_m",
        "planet_eccentricity_phase_rad",
    )

    def __post_init__(self) -> None:
        for name in self.PER_PLANET:
            value = getattr(self, name)
            if isinstance(value, list):
                object.__setattr__(self, name, tuple(value))

    @property
    def is_ideal(self) -> bool:
        """True when every error is zero: the ideal gearbox of docs/model.md."""
        return self.carrier_runout_m == 0 and not any(any(getattr(self, name)) for name in self.PER_PLANET[:4])

    def per_planet(self, name: str, planets: int) -> tuple[float, ...]:
        """The field ``name`` as N floats (zeros when empty)."""
        values = getattr(self, name)
        return tuple(float(v) for v in values) if values else (0.0,) * planets

    def pin_errors(self, planets: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(e_r,n, e_t,n) of every pin with the carrier run-out folded in (Eq. 101) [m]."""
        radial = list(self.per_planet("pin_radial_error_m", planets))
        tangential = list(self.per_planet("pin_tangential_error_m", planets))
        if self.carrier_runout_m:
            for n in range(planets):
                angle = self.carrier_runout_phase_rad - 2.0 * math.pi * n / planets
                radial[n] += self.carrier_runout_m * math.cos(angle)
                tangential[n] += self.carrier_runout_m * math.sin(angle)
        return tuple(radial), tuple(tangential)

    def validate(self, planets: int, prefix: str = "errors") -> None:
        bound = MAX_MANUFACTURING_ERROR_M
        _per_planet(f"{prefix}.pin_radial_error_m", self.pin_radial_error_m, planets, bound)
        _per_planet(f"{prefix}.pin_tangential_error_m", self.pin_tangential_error_m, planets, bound)
        _per_planet(f"{prefix}.mesh_error_offset_m", self.mesh_error_offset_m, planets, bound)
        _per_planet(f"{prefix}.planet_eccentricity_m", self.planet_eccentricity_m, planets, bound, nonnegative=True)
        _per_planet(f"{prefix}.planet_eccentricity_phase_rad", self.planet_eccentricity_phase_rad, planets)
        _in_range(f"{prefix}.carrier_runout_m", self.carrier_runout_m, 0.0, bound)
        if isinstance(self.carrier_runout_phase_rad, bool) or not math.isfinite(
            _real(f"{prefix}.carrier_runout_phase_rad", self.carrier_runout_phase_rad)
        ):
            raise ParameterError(f"{prefix}.carrier_runout_phase_rad", "must be finite")
        radial, tangential = self.pin_errors(planets)
        for n, (e_r, e_t) in enumerate(zip(radial, tangential, strict=True)):
            if math.hypot(e_r, e_t) > bound:
                raise ParameterError(
                    f"{prefix}.pin_radial_error_m",
                    f"planet {n + 1}: pin error and carrier run-out together displace the "
                    f"pin by {math.hypot(e_r, e_t):.3g} m, more than {bound} m",
                )


@dataclass(frozen=True)
class TorqueRipple:
    """Rotor torque ripple at once (1P) and three times (3P) per revolution, an operating condition.

    T_in(t) = T̄_in (1 + a_1 sin(ω_c t + φ_1) + a_3 sin(3 ω_c t + φ_3)), and the same
    factor on T_out (Eq. 104 of docs/model.md §12): the ripple is far below the
    drivetrain's lowest mode (23 Hz), so the whole train's torque follows it
    quasi-statically. t = 0 is the start of the simulation (the static equilibrium
    uses the torque at t = 0).

    Attributes
    ----------
    p1, p3 : float
        a_1, a_3: relative amplitudes [-], each in [0, 0.5], a_1 + a_3 ≤ 0.5 (the torque
        stays at least half its mean, so no mesh unloads).
    p1_phase_rad, p3_phase_rad : float
        φ_1, φ_3 [rad].
    """

    p1: float = 0.0
    p1_phase_rad: float = 0.0
    p3: float = 0.0
    p3_phase_rad: float = 0.0

    def validate(self, prefix: str = "torque_ripple") -> TorqueRipple:
        for name in ("p1", "p3"):
            value = getattr(self, name)
            if isinstance(value, bool):
                raise ParameterError(f"{prefix}.{name}", f"must be a number, got {value!r}")
            _in_range(f"{prefix}.{name}", value, 0.0, 0.5)
        for name in ("p1_phase_rad", "p3_phase_rad"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(_real(f"{prefix}.{name}", value))
            ):
                raise ParameterError(f"{prefix}.{name}", f"must be a finite number, got {value!r}")
        if self.p1 + self.p3 > 0.5:
            raise ParameterError(
                f"{prefix}.p3",
                f"p1 + p3 = {self.p1 + self.p3:g} exceeds 0.5: the torque would fall below half its mean",
            )
        return self

    @property
    def is_zero(self) -> bool:
        return self.p1 == 0 and self.p3 == 0

    def factor(self, carrier_rad_s: float, t: np.ndarray | float) -> np.ndarray | float:
        """1 + a_1 sin(ω_c t + φ_1) + a_3 sin(3 ω_c t + φ_3) [-] (Eq. 104)."""

        return (
            1.0
            + self.p1 * np.sin(carrier_rad_s * np.asarray(t) + self.p1_phase_rad)
            + self.p3 * np.sin(3.0 * carrier_rad_s * np.asarray(t) + self.p3_phase_rad)
        )

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def resolve_torque_ripple(spec: TorqueRipple | Mapping[str, Any] | None) -> TorqueRipple:
    """A validated :class:`TorqueRipple` from an instance, a mapping of its fields, or None (no ripple)."""
    if spec is None:
        return TorqueRipple()
    if isinstance(spec, TorqueRipple):
        return spec.validate()
    if isinstance(spec, Mapping):
        names = {f.name for f in dataclasses.fields(TorqueRipple)}
        for key in spec:
            if key not in names:
                raise ParameterError(f"torque_ripple.{key}", f"unknown field; known: {', '.join(sorted(names))}")
        return TorqueRipple(**dict(spec)).validate()
    raise ParameterError(
        "torque_ripple", f"expected an object of {{p1, p1_phase_rad, p3, p3_phase_rad}}, got {type(spec).__name__}"
    )


@dataclass(frozen=True)
class Gearbox:
    """A whole planetary stage: gears, central members, planets, bearings, chain and path.

    SI in, SI out. ``Gearbox()`` is the ``paper-2mw`` preset (docs/model.md §9).

    Attributes
    ----------
    name : str
        Label, e.g. the preset name.
    gears : GearSet
    sun, ring, carrier : CentralMember
    planet_mass : float
        m_p [kg].
    bearing : PlanetBearing
    chain : BearingChain
    path : TransmissionPath
    errors : ManufacturingErrors
        Pin position errors, per-planet mesh errors, carrier run-out, planet
        eccentricity; all zero (the ideal gearbox) by default.
    rated_power_w : float
        Rated power P [W]; the load when no power is given.
    rated_speed_rpm : float
        Rated carrier (rotor) speed [rev/min] (Table A1: f_c = 0.2 Hz); centre of
        the speed search when a record comes without its speed.
    initial_carrier_angle_rad : float
        ψ_0 [rad].
    """

    name: str = "paper-2mw"
    gears: GearSet = field(default_factory=GearSet)
    sun: CentralMember = field(default_factory=lambda: CentralMember(1500.0, 2e8, 2e8, 1e5))
    ring: CentralMember = field(default_factory=lambda: CentralMember(4440.0, 2e8, 2e8, 1e5))
    carrier: CentralMember = field(default_factory=lambda: CentralMember(3000.0, 2e8, 0.0, 1e5))
    planet_mass: float = 2500.0
    bearing: PlanetBearing = field(default_factory=PlanetBearing)
    chain: BearingChain = field(default_factory=BearingChain)
    path: TransmissionPath = field(default_factory=TransmissionPath)
    errors: ManufacturingErrors = field(default_factory=ManufacturingErrors)
    rated_power_w: float = 2.0e6
    rated_speed_rpm: float = 12.0
    initial_carrier_angle_rad: float = 0.0

    # Table A1's effective planet support (normal state), for comparison only:
    # the model builds the support from the bearing chain (docs/model.md V2).
    TABLE_A1_PLANET_SUPPORT_STIFFNESS = 5.9e8

    # ---- inertias (docs/model.md §9: ½ m r² sun, planets, carrier; m r² ring; pitch radii)
    @property
    def sun_torsional_mass(self) -> float:
        """J_s / r_bs² [kg], J_s = ½ m_s r_s²."""
        g = self.gears
        return 0.5 * self.sun.mass * g.sun_pitch_radius**2 / g.sun_base_radius**2

    @property
    def ring_torsional_mass(self) -> float:
        """J_r / r_br² [kg], J_r = m_r r_r²."""
        g = self.gears
        return self.ring.mass * g.ring_pitch_radius**2 / g.ring_base_radius**2

    @property
    def carrier_torsional_mass(self) -> float:
        """J_c / r_c² [kg], J_c = ½ m_c r_c²."""
        return 0.5 * self.carrier.mass

    @property
    def planet_torsional_mass(self) -> float:
        """J_p / r_bp² [kg], J_p = ½ m_p r_p²."""
        g = self.gears
        return 0.5 * self.planet_mass * g.planet_pitch_radius**2 / g.planet_base_radius**2

    def validate(self) -> Gearbox:
        """Check every field; raise :class:`ParameterError` naming the first bad one."""
        if not isinstance(self.name, str) or not self.name.isprintable() or len(self.name) > GEARBOX_NAME_MAX:
            shown = (
                f"a {type(self.name).__name__}" if not isinstance(self.name, str) else f"{len(self.name)} characters"
            )
            raise ParameterError(
                "name", f"must be a printable string of at most {GEARBOX_NAME_MAX} characters, got {shown}"
            )
        for part in ("gears", "sun", "ring", "carrier", "bearing", "chain", "path"):
            if not dataclasses.is_dataclass(getattr(self, part)):
                raise ParameterError(part, "must be an object of its fields")
        self.gears.validate("gears")
        self.sun.validate("sun")
        self.ring.validate("ring")
        self.carrier.validate("carrier")
        if self.ring.torsional_support_stiffness <= 0:
            raise ParameterError(
                "ring.torsional_support_stiffness",
                "the ring is bolted to the housing and needs a torsional support > 0",
            )
        if self.sun.torsional_support_stiffness <= 0:
            raise ParameterError(
                "sun.torsional_support_stiffness",
                "the output shaft must hold the sun torsionally (> 0), else the train has a rigid-body mode",
            )
        _positive("planet_mass", self.planet_mass)
        _in_range("planet_mass", self.planet_mass, *PLANET_MASS_RANGE)
        self.bearing.validate("bearing")
        self.chain.validate("chain")
        self.path.validate("path")
        if not isinstance(self.errors, ManufacturingErrors):
            raise ParameterError("errors", "must be an object of manufacturing-error fields")
        self.errors.validate(self.gears.planets, "errors")
        _positive("rated_power_w", self.rated_power_w)
        _in_range("rated_power_w", self.rated_power_w, 1.0e3, 5.0e7, "W (1 kW to 50 MW)")
        _in_range("rated_speed_rpm", self.rated_speed_rpm, 0.5, 200.0)
        _in_range("initial_carrier_angle_rad", self.initial_carrier_angle_rad, -1.0e3, 1.0e3, "rad")
        if not math.isfinite(self.initial_carrier_angle_rad):
            raise ParameterError("initial_carrier_angle_rad", "must be finite")
        if self.bearing.outer_ring_radius >= self.gears.planet_base_radius * 0.95:
            raise ParameterError(
                "bearing.outer_ring_radius",
                f"the bearing (r_o = {self.bearing.outer_ring_radius} m) does not fit in a planet "
                f"of base radius {self.gears.planet_base_radius:.4f} m",
            )
        return self

    # ---- (de)serialisation: plain nested dicts, used by the CLI's FILE.json and the service
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: Gearbox | None = None) -> Gearbox:
        """Build a gearbox from a (possibly partial) nested dict over ``base``.

        Unknown keys are an error naming the key, so that a typo never
        silently falls back to a default.
        """
        base = base or cls()
        if not isinstance(data, Mapping):
            raise ParameterError("gearbox", "must be a JSON object")
        kwargs: dict[str, Any] = {}
        sub_types = {f.name: f for f in dataclasses.fields(cls)}
        for key, value in data.items():
            if key == "preset":
                continue
            if key not in sub_types:
                raise ParameterError(key, f"unknown gearbox field; known: {', '.join(sorted(sub_types))}")
            current = getattr(base, key)
            if dataclasses.is_dataclass(current) and not isinstance(current, type):  # a field holds instances
                if not isinstance(value, Mapping):
                    raise ParameterError(key, "must be an object of its fields")
                names = {f.name for f in dataclasses.fields(current)}
                for sub in value:
                    if sub not in names:
                        raise ParameterError(f"{key}.{sub}", f"unknown field; known: {', '.join(sorted(names))}")
                kwargs[key] = dataclasses.replace(current, **dict(value))
            else:
                kwargs[key] = value
        return dataclasses.replace(base, **kwargs).validate()


PRESETS: dict[str, Gearbox] = {"paper-2mw": Gearbox()}


def preset(name: str) -> Gearbox:
    """The named parameter set; raise :class:`ParameterError` for an unknown name."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(
            "gearbox.preset", f"unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}"
        ) from None


def resolve_gearbox(spec: Gearbox | str | Mapping[str, Any] | None) -> Gearbox:
    """A :class:`Gearbox` from an instance, a preset name, or a dict (``{"preset": ...}`` plus overrides)."""
    if spec is None:
        return preset("paper-2mw")
    if isinstance(spec, Gearbox):
        return spec.validate()
    if isinstance(spec, str):
        return preset(spec)
    if isinstance(spec, Mapping):
        base = preset(spec.get("preset", "paper-2mw")) if "preset" in spec else Gearbox()
        if not isinstance(base, Gearbox):
            raise ParameterError("gearbox.preset", "must be a preset name")
        return Gearbox.from_dict(spec, base=base)
    raise ParameterError("gearbox", f"expected a preset name or an object, got {type(spec).__name__}")


@dataclass(frozen=True)
class OperatingPoint:
    """Carrier speed and transmitted power.

    Attributes
    ----------
    speed_rpm : float
        Carrier (rotor) speed [rev/min].
    power_w : float
        Transmitted power P [W]; T_in = P / ω_c.
    """

    speed_rpm: float = 12.0
    power_w: float = 2.0e6

    def validate(self) -> OperatingPoint:
        _in_range("speed_rpm", self.speed_rpm, 0.5, 200.0)
        _in_range("power_kw", self.power_w / 1e3, 0.0, 50_000.0)
        return self

    @property
    def carrier_hz(self) -> float:
        """f_c [Hz]."""
        return self.speed_rpm / 60.0

    @property
    def carrier_rad_s(self) -> float:
        """ω_c = 2π f_c [rad/s]."""
        return 2.0 * math.pi * self.carrier_hz

    @property
    def input_torque(self) -> float:
        """T_in = P / ω_c [N m] (docs/model.md §6)."""
        return self.power_w / self.carrier_rad_s
