"""The public simulation chain: parameters → assembly → static equilibrium → integration → sensor signal.

The integration runs serially or as time-parallel segments (:mod:`model.physics.segments`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..version import MODEL_VERSION
from . import kernel as K
from . import layout as L
from .assembly import System, assemble, check_faults
from .elements import path_window
from .equilibrium import StaticState, solve_static
from .parameters import (
    Gearbox,
    OperatingPoint,
    ParameterError,
    TorqueRipple,
    TransmissionPath,
    resolve_gearbox,
    resolve_torque_ripple,
)
from .segments import SEGMENT_RUN_IN_S, Segment, plan_segments, run_segments, shared_empty, usable_processes

#: Largest integration step [s]: 3 RK4 steps per 1/5120 s sample, which passes
#: V8 (docs/model.md §9: the stiffest eigenvalue is about 2.5e4 1/s).
DEFAULT_MAX_STEP_S = 1.0 / (3 * 5120)
#: Settling time simulated and discarded before the record [s].
DEFAULT_SETTLE_S = 1.0
#: Longest record one call simulates [s] (memory at 5120 Hz: 1.4 MB per recorded second with every part
#: kept, 0.2 MB with keep=("sensor",); see docs/benchmarks.md).
MAX_DURATION_S = 600.0
_CHUNK_SAMPLES = 1024
#: What a record can keep besides its sensor signal (``simulate(keep=...)``); by default all of it.
#: ``bore_forces`` is G_N and G_T together, ``states`` the full states every ``state_stride`` samples.
RECORD_PARTS = (
    "ring_acceleration",
    "mesh_forces",
    "chain_forces",
    "planet_to_pin",
    "friction_power",
    "bore_forces",
    "states",
)
#: The diagnostics columns of each part for N planets (the diag blocks of model.physics.layout).
_PART_COLUMNS = {
    "mesh_forces": lambda n: (0, 2 * n),
    "chain_forces": lambda n: (2 * n, 4 * n),
    "planet_to_pin": lambda n: (4 * n, 6 * n),
    "friction_power": lambda n: (6 * n, 7 * n),
    "bore_forces": lambda n: (7 * n, 9 * n),
    "ring_mesh_forces": lambda n: (n, 2 * n),
}


def load_sharing_factor(planet_loads: np.ndarray) -> float:
    """K_γ = largest planet load / mean planet load [-] (ISO 6336-1's mesh load factor; Eq. 105).

    ``planet_loads`` holds one load per planet [N]; 1 for equal sharing.
    """
    loads = np.asarray(planet_loads, dtype=float)
    return float(loads.max() / loads.mean())


@dataclass
class SimulationResult:
    """What one simulation produced. SI units; forces [N], accelerations [m/s²].

    Attributes
    ----------
    time_s : ndarray, shape (n,)
        Sample times from the start of the record [s] (settling excluded).
    sensor_acceleration : ndarray, shape (n,)
        a_sensor of Eq. (40) [m/s²].
    ring_acceleration : ndarray, shape (n, 2)
        (ẍ_r, ÿ_r) from the equations of motion [m/s²].
    mesh_forces : ndarray, shape (n, 2N)
        Sun meshes 1..N then ring meshes 1..N [N].
    chain_forces : ndarray, shape (n, N, 2)
        Force of each bearing chain on its planet [N].
    planet_to_pin : ndarray, shape (n, N, 2)
        Planet centre minus pin [m].
    friction_power : ndarray, shape (n, N)
        Power of the fit friction into the vibration, −G_T (Δv − R_o Ω_slip) [W].
    bore_normal_force, bore_friction_force : ndarray, shape (n, N)
        G_N, G_T of Eqs. (12)–(13) [N].
    static : StaticState
        The static equilibrium the run started from.
    states : ndarray, shape (m, 2 n_dof)
        Every ``state_stride``-th state [q, q̇] of the record.
    torque_ripple : TorqueRipple
        The 1P/3P torque ripple the run was driven with (Eq. 104).
    kept : tuple of str
        The parts of :data:`RECORD_PARTS` this record kept (``simulate(keep=...)``);
        the others are None. All of them unless the caller asked for fewer.
    timings_s : dict
        Wall time of the steps [s]: ``assemble``, ``static`` (solve or cached
        solution), ``integrate`` (settling and record), ``sensor``.
    """

    time_s: np.ndarray
    sensor_acceleration: np.ndarray
    ring_acceleration: np.ndarray | None
    mesh_forces: np.ndarray | None
    chain_forces: np.ndarray | None
    planet_to_pin: np.ndarray | None
    friction_power: np.ndarray | None
    bore_normal_force: np.ndarray | None
    bore_friction_force: np.ndarray | None
    static: StaticState
    states: np.ndarray | None
    state_stride: int
    gearbox: Gearbox
    operating_point: OperatingPoint
    faults: dict
    fs_hz: float
    settle_s: float
    substeps: int
    carrier_angle_at_start_rad: float
    wall_time_s: float
    torque_ripple: TorqueRipple = field(default_factory=TorqueRipple)
    model_version: str = MODEL_VERSION
    dof_names: list = field(default_factory=list)
    kept: tuple = RECORD_PARTS
    timings_s: dict = field(default_factory=dict)

    def _part(self, name: str) -> np.ndarray:
        value = getattr(self, name)
        if value is None:
            raise ValueError(f"this record did not keep {name} (simulate(keep={self.kept!r}))")
        return value

    @property
    def planet_loads(self) -> np.ndarray:
        """|F_chain| of each planet over time [N], shape (n, N)."""
        return np.linalg.norm(self._part("chain_forces"), axis=2)

    @property
    def support_stiffness_series(self) -> np.ndarray:
        """k_pn(t) = |F_chain| / |planet − pin| [N/m], shape (n, N) (the paper's Figs. 7, 10)."""
        return self.planet_loads / np.linalg.norm(self._part("planet_to_pin"), axis=2)

    @property
    def support_stiffness(self) -> np.ndarray:
        """Effective support stiffness of each planet over the record, mean|F| / mean|d| [N/m]."""
        return self.planet_loads.mean(axis=0) / np.linalg.norm(self._part("planet_to_pin"), axis=2).mean(axis=0)

    @property
    def static_load_sharing_factor(self) -> float:
        """K_γ of the static equilibrium: max/mean over planets of the ring-mesh force F̄_rn [-] (Eq. 105)."""
        return load_sharing_factor(self.static.mesh_forces[self.gearbox.gears.planets :])

    @property
    def load_sharing_factor(self) -> float:
        """K_γ over the record: max/mean over planets of each planet's mean ring-mesh force [-] (Eq. 105)."""
        return load_sharing_factor(self._part("mesh_forces")[:, self.gearbox.gears.planets :].mean(axis=0))

    @property
    def rms(self) -> float:
        """RMS of the sensor acceleration [m/s²]."""
        return float(np.sqrt(np.mean(self.sensor_acceleration**2)))

    def summary(self) -> dict[str, Any]:
        """A JSON-ready digest: RMS, static mesh forces, planet loads, support stiffness, wall time."""
        n = self.gearbox.gears.planets
        return {
            "model_version": self.model_version,
            "gearbox": self.gearbox.name,
            "speed_rpm": self.operating_point.speed_rpm,
            "power_kw": self.operating_point.power_w / 1e3,
            "faults": {str(k): v for k, v in self.faults.items()},
            "fs_hz": self.fs_hz,
            "duration_s": len(self.time_s) / self.fs_hz,
            "samples": len(self.time_s),
            "rms_m_s2": self.rms,
            "peak_m_s2": float(np.max(np.abs(self.sensor_acceleration))),
            "static_mesh_forces_kn": {
                "sun": [round(float(f) / 1e3, 4) for f in self.static.mesh_forces[:n]],
                "ring": [round(float(f) / 1e3, 4) for f in self.static.mesh_forces[n:]],
            },
            "planet_loads_kn": (
                [round(float(f) / 1e3, 4) for f in self.planet_loads.mean(axis=0)]
                if self.chain_forces is not None
                else None
            ),
            "support_stiffness_n_per_m": (
                [float(f"{k:.5g}") for k in self.support_stiffness]
                if self.chain_forces is not None and self.planet_to_pin is not None
                else None
            ),
            "static_support_stiffness_n_per_m": [float(f"{k:.5g}") for k in self.static.support_stiffness],
            "load_sharing_factor": {
                "static": round(self.static_load_sharing_factor, 6),
                "record": round(self.load_sharing_factor, 6) if self.mesh_forces is not None else None,
                "basis": "ring-mesh force per planet: largest over the mean (static equilibrium; record mean)",
            },
            "torque_ripple": self.torque_ripple.as_dict(),
            "integrator": {"method": "rk4", "substeps_per_sample": self.substeps, "settle_s": self.settle_s},
            "wall_time_s": round(self.wall_time_s, 4),
        }


def heard_through(
    path: TransmissionPath,
    psi: np.ndarray,
    ring_acceleration: np.ndarray,
    ring_mesh_force_change: np.ndarray,
    ring_mass: float,
) -> np.ndarray:
    """a_sensor(t) = a_r·n_s + (1/m_r) Σ_n Γ(φ_n(t)) (F_rn(t) − F̄_rn) (Eq. 40) [m/s²].

    ``psi`` holds the planet angles ψ_n(t) [rad], shape (n, N);
    ``ring_mesh_force_change`` is F_rn(t) − F̄_rn [N], shape (n, N). The simulator itself
    uses the compiled equivalent, ``kernel.sensor_acceleration`` (10 times faster, the
    same numbers to rounding).
    """
    n_s = np.array([math.cos(path.sensor_angle_rad), math.sin(path.sensor_angle_rad)])
    window = path_window(psi - path.sensor_angle_rad, path.weight, path.centre_rad, path.tightness)
    return ring_acceleration @ n_s + (window * ring_mesh_force_change).sum(axis=1) / ring_mass


def sensor_signal(
    system: System, static: StaticState, t_abs: np.ndarray, ring_acceleration: np.ndarray, ring_mesh_forces: np.ndarray
) -> np.ndarray:
    """The sensor signal of Eq. (40) [m/s²] for the system's own transmission path.

    Parameters
    ----------
    t_abs : ndarray, shape (n,)
        Simulation times [s] (the planet angles ψ_n(t) = ψ_n(0) + ω_c t).
    ring_acceleration : ndarray, shape (n, 2)
        Ring translational acceleration [m/s²].
    ring_mesh_forces : ndarray, shape (n, N)
        F_rn(t) [N].
    """
    return _heard(
        system.gearbox.path,
        system.brg[:, L.B_PSI0],
        system.glob[L.G_OMEGA_C],
        t_abs,
        ring_acceleration,
        ring_mesh_forces,
        static.mesh_forces[system.planets :],
        system.gearbox.ring.mass,
    )


def _heard(
    path: TransmissionPath,
    psi0: np.ndarray,
    omega_c: float,
    t_abs: np.ndarray,
    ring_acceleration: np.ndarray,
    ring_mesh_forces: np.ndarray,
    static_ring: np.ndarray,
    ring_mass: float,
) -> np.ndarray:
    """:func:`heard_through` of the planet angles ψ_n(0) + ω_c t, compiled (kernel.sensor_acceleration)."""
    out = np.empty(t_abs.shape[0])
    return K.sensor_acceleration(
        np.ascontiguousarray(psi0, dtype=float),
        float(omega_c),
        np.ascontiguousarray(t_abs, dtype=float),
        float(path.sensor_angle_rad),
        float(path.weight),
        float(path.centre_rad),
        float(path.tightness),
        ring_acceleration,
        ring_mesh_forces,
        np.ascontiguousarray(static_ring, dtype=float),
        float(ring_mass),
        out,
    )


def sensor_for_path(result: SimulationResult, path: TransmissionPath) -> np.ndarray:
    """The sensor signal of a simulated record heard through another transmission path [m/s²] (Eq. 40).

    The path window (Eq. 39) and the sensor angle enter only the sensor signal, not the
    dynamics, so one simulation serves every path: the template banks use this to carry
    the unknown path tightness η as a nuisance parameter without simulating again.
    """
    path.validate()
    n = result.gearbox.gears.planets
    psi0 = result.gearbox.initial_carrier_angle_rad + 2.0 * math.pi * np.arange(n) / n
    t_abs = result.settle_s + result.time_s
    return _heard(
        path,
        psi0,
        result.operating_point.carrier_rad_s,
        t_abs,
        result._part("ring_acceleration"),
        result._part("mesh_forces")[:, n:],
        result.static.mesh_forces[n:],
        result.gearbox.ring.mass,
    )


def sensor_from_states(system: System, static: StaticState, t_abs: np.ndarray, states: np.ndarray) -> np.ndarray:
    """The sensor signal (Eq. 40) of states [q, q̇] at times ``t_abs`` [s] produced by any integrator [m/s²]."""
    n = system.planets
    ring_acc = np.empty((t_abs.size, 2))
    diag = np.empty((t_abs.size, L.diag_size(n)))
    K.outputs_at(
        np.ascontiguousarray(t_abs, dtype=float),
        np.ascontiguousarray(states, dtype=float),
        *system.kernel_args(),
        ring_acc,
        diag,
    )
    return sensor_signal(system, static, t_abs, ring_acc, diag[:, n : 2 * n])


def _substeps(fs_hz: float, max_step_s: float) -> int:
    return max(1, math.ceil(1.0 / (fs_hz * max_step_s) - 1e-9))


def check_sampling(gearbox: Gearbox, speed_rpm: float, fs_hz: float, duration_s: float) -> None:
    """Reject a sampling rate that cannot carry the modelled mesh harmonics, and absurd durations."""
    if not (isinstance(fs_hz, (int, float)) and math.isfinite(fs_hz) and fs_hz > 0):
        raise ParameterError("fs_hz", f"must be a positive number, got {fs_hz!r}")
    top = gearbox.gears.fourier_terms * gearbox.gears.ring_teeth * speed_rpm / 60.0
    if fs_hz < 2.0 * top:
        raise ParameterError(
            "fs_hz",
            f"{fs_hz} Hz cannot carry the modelled mesh harmonics up to Q f_m = "
            f"{top:.1f} Hz; use at least {math.ceil(2 * top)} Hz",
        )
    if fs_hz > 100_000:
        raise ParameterError("fs_hz", f"at most 100000 Hz, got {fs_hz}")
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and 0 < duration_s <= MAX_DURATION_S):
        raise ParameterError("duration_s", f"must lie in (0, {MAX_DURATION_S}] s, got {duration_s!r}")
    if duration_s * fs_hz < 16:
        raise ParameterError("duration_s", "the record would hold fewer than 16 samples")


def simulate(
    gearbox: Gearbox | str | Mapping[str, Any] | None = "paper-2mw",
    speed_rpm: float = 12.0,
    power_kw: float | None = None,
    faults: Mapping[int, float] | None = None,
    fs_hz: float = 5120.0,
    duration_s: float = 30.0,
    *,
    settle_s: float = DEFAULT_SETTLE_S,
    max_step_s: float = DEFAULT_MAX_STEP_S,
    state_stride: int = 256,
    progress: Callable[[float], None] | None = None,
    torque_ripple: TorqueRipple | Mapping[str, float] | None = None,
    keep: Iterable[str] | None = None,
    processes: int = 1,
) -> SimulationResult:
    """Simulate the ring-gear accelerometer signal of a planetary stage with loose planet bearings.

    Parameters
    ----------
    gearbox : Gearbox, str or mapping
        A parameter set, a preset name (default ``"paper-2mw"``) or a dict
        ``{"preset": ..., <overrides>}``.
    speed_rpm : float
        Carrier (rotor) speed [rev/min]; 12 rpm is f_c = 0.2 Hz.
    power_kw : float, optional
        Transmitted power [kW]; the gearbox's rated power when omitted.
    faults : mapping, optional
        ``{planet (1-based): degree_percent}``, degree in [0, 100) %; any
        number of planets may be loose, each with its own degree.
    fs_hz : float
        Sampling rate of the record [Hz].
    duration_s : float
        Record length [s], after ``settle_s`` of simulated and discarded settling.
    max_step_s : float
        Largest RK4 step [s]; the step is 1/(fs · substeps) with the fewest substeps that respect it.
    state_stride : int
        Keep every ``state_stride``-th full state.
    progress : callable, optional
        Called with the fraction done (0..1) as the integration advances.
    torque_ripple : TorqueRipple or mapping, optional
        Rotor torque ripple at 1P and 3P, ``{"p1": 0.05, "p1_phase_rad": 0, "p3": 0,
        "p3_phase_rad": 0}`` (Eq. 104 of docs/model.md §12); none by default. It
        scales T_in and T_out together; t = 0 is the start of the settling time.
    keep : iterable of str, optional
        The parts of the record to keep besides the sensor signal, from
        :data:`RECORD_PARTS` (``"sensor"`` may be named too); the others are
        None in the result. All of them by default. A worker that needs only
        the signal, ``keep=("sensor",)``, holds 40 bytes per sample while it
        runs instead of 280; one that hears the record through other paths
        (:func:`sensor_for_path`) keeps ``("ring_acceleration", "mesh_forces")``.
        The kept arrays are the same numbers either way.
    processes : int
        Integrate the record as this many time-parallel segments, each but the first in a forked
        child process (POSIX only; at most the usable cores). The system is damped and forced, so it
        forgets its initial state: a later segment starts from the static state
        :data:`model.physics.segments.SEGMENT_RUN_IN_S` before its first sample, like the settling
        time, and differs from the serial run by the transient left after that run-in (relative L2
        below 1e-6 of the record, docs/model.md §10.5). The first segment is the serial run's, bit for bit. One (the
        default) integrates serially; a service worker, one of several on the cores, keeps that.

    Returns
    -------
    SimulationResult
    """
    started = time.perf_counter()
    box = resolve_gearbox(gearbox)
    power_w = box.rated_power_w if power_kw is None else float(power_kw) * 1e3
    if not (math.isfinite(power_w) and power_w > 0):
        raise ParameterError("power_kw", f"must be a positive number, got {power_kw!r}")
    op = OperatingPoint(speed_rpm=float(speed_rpm), power_w=power_w).validate()
    check_sampling(box, op.speed_rpm, float(fs_hz), float(duration_s))
    if not (math.isfinite(settle_s) and 0 <= settle_s <= 60):
        raise ParameterError("settle_s", f"must lie in [0, 60] s, got {settle_s!r}")
    if not (math.isfinite(max_step_s) and 1e-7 <= max_step_s <= 1e-3):
        raise ParameterError("max_step_s", f"must lie in [1e-7, 1e-3] s, got {max_step_s!r}")
    kept = _check_keep(keep)
    faults = {planet: degree for planet, degree in check_faults(faults, box.gears.planets).items() if degree > 0}
    ripple = resolve_torque_ripple(torque_ripple)
    fs = float(fs_hz)
    timings: dict[str, float] = {}
    mark = time.perf_counter()
    system = assemble(box, op, faults, ripple)
    timings["assemble"] = time.perf_counter() - mark
    mark = time.perf_counter()
    static = solve_static(system)
    timings["static"] = time.perf_counter() - mark
    mark = time.perf_counter()

    n_settle = int(round(settle_s * fs))
    n_record = int(round(duration_s * fs))
    substeps = _substeps(fs, max_step_s)
    n = system.planets
    n_diag = L.diag_size(n)
    args = system.kernel_args()

    stride = max(1, int(state_stride))
    everything = kept == RECORD_PARTS
    plan = plan_segments(n_settle, n_record, int(round(SEGMENT_RUN_IN_S * fs)), stride, usable_processes(processes))
    alloc = shared_empty if len(plan) > 1 else np.empty
    ring_acc = alloc((n_record, 2))
    # the full diagnostics when everything is kept (diag is None exactly when not everything)
    diag: np.ndarray | None
    if everything:
        diag = alloc((n_record, n_diag))
        columns = {}
    else:
        # only the kept columns of the diagnostics, and the ring meshes' forces that the sensor signal needs
        diag = None
        wanted = [part for part in kept if part in _PART_COLUMNS]
        if "mesh_forces" not in wanted:
            wanted.append("ring_mesh_forces")
        columns = {part: alloc((n_record, np.subtract(*_PART_COLUMNS[part](n)[::-1]))) for part in wanted}
    states = alloc(((n_record + stride - 1) // stride, 2 * system.n_dof)) if "states" in kept else None
    t_start = n_settle / fs

    def record(segment: Segment, report: Callable[[float], None] | None) -> None:
        """Integrate one segment: its run-in from the static state (simulated, discarded), then its rows."""
        y = np.concatenate([static.q, np.zeros(system.n_dof)])
        scratch_acc = np.empty((_CHUNK_SAMPLES, 2))
        scratch_diag = np.empty((_CHUNK_SAMPLES, n_diag))
        scratch_states = np.empty((_CHUNK_SAMPLES, 2 * system.n_dof))
        done = 0
        t = t_start + (segment.first - segment.run_in) / fs
        while done < segment.run_in:
            count = min(_CHUNK_SAMPLES, segment.run_in - done)
            t = K.integrate_rk4(
                y, t, fs, substeps, count, *args, scratch_acc, scratch_diag, scratch_states, _CHUNK_SAMPLES
            )
            done += count
            if report is not None:
                report(done)
        # the record; chunks are whole multiples of the stride so the kept states stay evenly spaced
        chunk = max(stride, (_CHUNK_SAMPLES // stride) * stride)
        if not everything:
            scratch_diag = np.empty((chunk, n_diag))
        i = segment.first
        while i < segment.last:
            count = min(chunk, segment.last - i)
            out_diag = diag[i : i + count] if diag is not None else scratch_diag[:count]
            out_states = states[i // stride :] if states is not None else scratch_states
            t = K.integrate_rk4(
                y,
                t_start + i / fs,
                fs,
                substeps,
                count,
                *args,
                ring_acc[i : i + count],
                out_diag,
                out_states,
                stride if states is not None else chunk,
            )
            if not everything:
                _keep_columns(columns, out_diag, n, i)
            i += count
            if report is not None:
                report(done + i - segment.first)

    first = plan[0]
    if len(plan) > 1:
        # load the compiled integrator (numba's cache) before the fork, so that the children inherit it instead of
        # each loading it again: zero samples, no state changed
        probe = np.concatenate([static.q, np.zeros(system.n_dof)])
        scratch = (np.empty((0, 2)), np.empty((0, n_diag)), np.empty((0, 2 * system.n_dof)))
        K.integrate_rk4(probe, 0.0, fs, substeps, 0, *args, *scratch, 1)
    total = first.run_in + first.last - first.first
    run_segments(record, plan, (lambda k: progress(k / total)) if progress is not None else None)
    timings["integrate"] = time.perf_counter() - mark
    mark = time.perf_counter()

    time_s = np.arange(n_record) / fs
    if diag is not None:
        parts = {
            "mesh_forces": diag[:, : 2 * n],
            "chain_forces": diag[:, 2 * n : 4 * n],
            "planet_to_pin": diag[:, 4 * n : 6 * n],
            "friction_power": diag[:, 6 * n : 7 * n],
            "bore_forces": diag[:, 7 * n : 9 * n],
        }
    else:
        parts = columns
    ring_mesh = parts["mesh_forces"][:, n:] if "mesh_forces" in parts else parts.pop("ring_mesh_forces")
    sensor = sensor_signal(system, static, t_start + time_s, ring_acc, ring_mesh)
    del ring_mesh
    timings["sensor"] = time.perf_counter() - mark
    bore = parts.get("bore_forces")
    return SimulationResult(
        time_s=time_s,
        sensor_acceleration=sensor,
        ring_acceleration=ring_acc if "ring_acceleration" in kept else None,
        mesh_forces=parts.get("mesh_forces"),
        chain_forces=parts["chain_forces"].reshape(n_record, n, 2) if "chain_forces" in parts else None,
        planet_to_pin=parts["planet_to_pin"].reshape(n_record, n, 2) if "planet_to_pin" in parts else None,
        friction_power=parts.get("friction_power"),
        bore_normal_force=bore[:, :n] if bore is not None else None,
        bore_friction_force=bore[:, n : 2 * n] if bore is not None else None,
        static=static,
        states=states,
        state_stride=stride,
        gearbox=box,
        operating_point=op,
        faults=faults,
        fs_hz=fs,
        settle_s=n_settle / fs,
        substeps=substeps,
        carrier_angle_at_start_rad=float(box.initial_carrier_angle_rad + op.carrier_rad_s * t_start),
        wall_time_s=time.perf_counter() - started,
        torque_ripple=ripple,
        dof_names=system.dof_names(),
        kept=kept,
        timings_s=timings,
    )


def _check_keep(keep: Iterable[str] | None) -> tuple:
    """The record parts to keep, in the order of :data:`RECORD_PARTS`; a ParameterError naming ``keep``."""
    if keep is None:
        return RECORD_PARTS
    if isinstance(keep, str):
        raise ParameterError("keep", f"give a collection of part names, e.g. ('sensor',), not the string {keep!r}")
    names = set(keep)
    unknown = names - set(RECORD_PARTS) - {"sensor"}
    if unknown:
        raise ParameterError("keep", f"unknown parts {sorted(unknown)}; choose from sensor, {', '.join(RECORD_PARTS)}")
    return tuple(part for part in RECORD_PARTS if part in names)


def _keep_columns(columns: dict, diag: np.ndarray, n: int, i: int) -> None:
    """Copy the kept columns of a chunk of diagnostics (the diag blocks of :mod:`model.physics.layout`) to rows
    i.. of ``columns``."""
    rows = slice(i, i + diag.shape[0])
    for part, target in columns.items():
        a, b = _PART_COLUMNS[part](n)
        target[rows] = diag[:, a:b]
