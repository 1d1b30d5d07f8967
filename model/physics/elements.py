"""Element laws of the joint model that depend on time only, in plain numpy.

The state-dependent forces (meshes, supports, rollers, pin, fit) are in the
compiled element forces :mod:`model.physics.forces`; this module holds the pieces
that the assembly tabulates or that post-process the results: the
time-varying mesh stiffness (Eqs. 34–35), mesh phasing, mesh damping (Eq. 36),
and the transmission-path window (Eq. 39).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


def mesh_stiffness_fourier(mean_stiffness: float, contact_ratio: float, terms: int) -> tuple[np.ndarray, np.ndarray]:
    """Fourier coefficients of the rectangular-wave mesh stiffness (Eqs. 34–35).

    Double-pair contact (2 k_1) for a fraction d = ε − 1 of each mesh cycle,
    single pair (k_1) for the rest, k_1 = k̄ / ε.

    Parameters
    ----------
    mean_stiffness : float
        k̄ [N/m].
    contact_ratio : float
        ε [-], 1 ≤ ε ≤ 2.
    terms : int
        Q, the number of harmonics.

    Returns
    -------
    a, b : ndarray, shape (Q,)
        a_q = k_1 sin(2π q d)/(q π), b_q = k_1 (1 − cos(2π q d))/(q π) [N/m], q = 1..Q.
    """
    k1 = mean_stiffness / contact_ratio
    d = contact_ratio - 1.0
    q = np.arange(1, terms + 1, dtype=float)
    a = k1 * np.sin(2.0 * np.pi * q * d) / (q * np.pi)
    b = k1 * (1.0 - np.cos(2.0 * np.pi * q * d)) / (q * np.pi)
    return a, b


def mesh_stiffness(phase_rad: np.ndarray, mean_stiffness: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """k(φ) = k̄ + Σ_q [a_q cos qφ + b_q sin qφ] (Eq. 34) [N/m] at mesh phase φ [rad]."""
    phase = np.asarray(phase_rad, dtype=float)[..., None]
    q = np.arange(1, a.size + 1, dtype=float)
    return mean_stiffness + (a * np.cos(q * phase) + b * np.sin(q * phase)).sum(axis=-1)


def mesh_stiffness_table(mean_stiffness: float, contact_ratio: float, terms: int, points: int) -> np.ndarray:
    """One mesh cycle of k(φ), tabulated at φ = 2π i / points, i = 0..points (closed) [N/m].

    The compiled right-hand side interpolates this table linearly instead of
    summing Q harmonics at every evaluation; with 16384 points the table
    differs from the series by < 1e-4 k̄ (a test). The series at equally
    spaced phases is an inverse real FFT of its coefficients: the same sum to
    ~1e-14 k̄ in 2 ms instead of 55 ms of sines and cosines. Kept per
    parameter set in the process (read-only; callers stack copies).
    """
    return _stiffness_table(float(mean_stiffness), float(contact_ratio), int(terms), int(points))


@lru_cache(maxsize=64)
def _stiffness_table(mean_stiffness: float, contact_ratio: float, terms: int, points: int) -> np.ndarray:
    a, b = mesh_stiffness_fourier(mean_stiffness, contact_ratio, terms)
    if 2 * terms < points:
        spectrum = np.zeros(points // 2 + 1, dtype=complex)
        spectrum[0] = mean_stiffness * points
        spectrum[1 : terms + 1] = (a - 1j * b) * (points / 2)
        cycle = np.fft.irfft(spectrum, n=points)
        table = np.append(cycle, cycle[0])
    else:
        table = mesh_stiffness(2.0 * np.pi * np.arange(points + 1) / points, mean_stiffness, a, b)
    table.setflags(write=False)
    return table


def mesh_phases(
    sun_teeth: int, ring_teeth: int, planets: int, ring_sun_offset: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Sequential mesh phasing (Parker & Lin 2004) for planets advancing counter-clockwise.

    Returns
    -------
    gamma_sun, gamma_ring : ndarray, shape (N,)
        γ_sn = frac(−Z_s (n−1)/N), γ_rn = frac(Z_r (n−1)/N + γ_rs) [cycles].
    """
    n = np.arange(planets)
    gamma_sun = np.mod(-sun_teeth * n / planets, 1.0)
    gamma_ring = np.mod(ring_teeth * n / planets + ring_sun_offset, 1.0)
    return gamma_sun, gamma_ring


def mesh_damping(damping_ratio: float, mean_stiffness: float, mass_1: float, mass_2: float) -> float:
    """c = 2 ζ √(k̄ m_e), m_e = m_1 m_2 / (m_1 + m_2) (Eq. 36) [N s/m].

    ``mass_1``, ``mass_2`` are the torsional equivalent masses J / r_b² [kg].
    """
    m_e = mass_1 * mass_2 / (mass_1 + mass_2)
    return 2.0 * damping_ratio * math.sqrt(mean_stiffness * m_e)


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap to (−π, π] [rad]."""
    wrapped = np.mod(np.asarray(angle_rad) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


def path_window(angle_rad: np.ndarray, weight: float, centre_rad: float, tightness: float) -> np.ndarray:
    """Adjustable-weight Gaussian transmission-path window Γ(φ) (Eq. 39) [-].

    Γ(φ) = (θ_w / √(2π)) exp(−η (φ − μ)² / 2), with φ the planet-to-sensor
    angle wrapped to (−π, π].
    """
    phi = wrap_angle(angle_rad)
    return weight / math.sqrt(2.0 * math.pi) * np.exp(-tightness * (phi - centre_rad) ** 2 / 2.0)
