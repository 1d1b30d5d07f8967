"""Which cause explains a record's carrier-harmonic lines: competing template families and their evidence.

Every real gearbox has some asymmetry fixed in the carrier frame, and any such
asymmetry puts envelope lines at k f_c (k not a multiple of N), the evidence
of looseness. So a record is not compared with the looseness templates alone
but with one family of templates per cause (docs/notes/causes-exploration.md;
their verdicts on a perturbed world are in docs/validation-field.md):

==================  ============================================================  ================
family              what makes its lines                                          its parameter
==================  ============================================================  ================
``healthy``         numerical floor, a small asymmetry (K_γ ≲ 1.03 at rated        —
                    torque), 1P < 1 %
``load_sharing``    one planet carrying more or less than its share (pin / tooth   S_r → |S|, K_γ
                    errors, run-out): lines ∝ the load asymmetry |S| (Eq. 106),
                    which a fixed error makes ∝ 1 / torque (Eq. 117)
``torque_ripple``   the rotor's 1P torque ripple: lines ∝ a_1 (Eq. 104)            a_1
``looseness``       one, two or all planets loose at degree d (Eq. 75)            planets, d
``unexplained``     a broad model: any lines at all                                —
==================  ============================================================  ================

The asymmetry and the ripple scale linearly (measured: within 2 % up to
K_γ = 1.3 and a_1 = 10 %), so one simulated member of each gives its whole
family. A gearbox's asymmetry is set by its errors, fixed at assembly, and the
same errors share a light torque worse than a heavy one (the statics are
linear: |S| T stays constant to 0.6 % from 10 to 100 % of rated on
paper-2mw), so every asymmetry is parameterised by its value at rated torque
S_r and the priors are set there; looseness has its own members, interpolated in degree. Components
whose relative phase is unknown (ripple on top of looseness or asymmetry) add
in power: T = √(T_a² + T_b²).

Likelihood of one template point θ (docs/model.md §8.4): the sensor and path
gain g is estimated from the planet-pass lines m N f_c, which every cause
leaves nearly unchanged; each fault line read a_k is Rice-distributed around
g T_k(θ) with the record's noise and a model error (common and per line); each
transfer-path band ratio b_j is log-normal around its template value. The
path tightness η (Eq. 39) and, when the record does not give it, the power
are nuisance parameters on grids, marginalised with flat priors. A family's
evidence is its likelihood averaged over its parameter prior; the posterior
over families weighs the evidences by the family priors. The broad
``unexplained`` model wins when no structured family fits.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..signal.lines import fault_orders as carrier_fault_orders
from ..signal.lines import noise_floor
from .numerics import logsumexp as _logsumexp
from .templates import RIPPLE_P1, TemplateBank

#: Families and their prior probabilities (a choice, documented in docs/severity-notes.md): looseness is
#: rare in a fleet, but a monitoring system must not need overwhelming evidence to raise it.
FAMILY_PRIOR = {
    "healthy": 0.45,
    "load_sharing": 0.25,
    "torque_ripple": 0.15,
    "looseness_1": 0.06,
    "looseness_2": 0.03,
    "looseness_all": 0.03,
    "unexplained": 0.03,
}
#: The load asymmetry at rated torque S_r (Eqs. 106, 117) up to which a gearbox counts as healthy (K_γ ≲ 1.02–1.03
#: at rated torque), and the largest considered.
HEALTHY_ASYMMETRY = 0.045
MAX_ASYMMETRY = 1.5


#: Where the linear statics of Eq. (117) end, as |S|: a light planet's pattern unloads that planet at
#: δ = (−1, 1/(N−1), …), |S| = N/(N−1) (3/2 for three planets, K_γ = 1.5); a fixed error that would ask for more at a
#: light torque opens its meshes instead. (A heavy planet's pattern unloads the others only at |S| = N; the lines
#: are measured linear to K_γ 1.3, and the cap is the smaller end.)
def unloaded_asymmetry(planets: int) -> float:
    """N/(N−1): the load asymmetry |S| at which one planet of ``planets`` light planets' pattern carries nothing."""
    return planets / (planets - 1.0)


UNLOADED_ASYMMETRY = unloaded_asymmetry(3)
#: The prior of the load asymmetry of a healthy fleet: half-normal in S_r with this scale. IEC 61400-4
#: designs three-planet stages for K_γ = 1.10 at rated torque and K_γ = 1.1–1.2 is common in service; |S| = 0.3 is
#: K_γ ≈ 1.1 (one planet light) to 1.2 (one planet heavy), so a K_γ of 1.3 at rated torque is a 2σ gearbox. At a
#: lighter torque the same gearboxes share worse (Eq. 117): at a third of rated torque |S| = 0.9 is a 1σ one.
ASYMMETRY_PRIOR_SCALE = 0.3
#: The 1P ripple amplitude up to which a gearbox counts as healthy, and the largest considered [-].
HEALTHY_RIPPLE = 0.01
MAX_RIPPLE = 0.2
#: The prior of the 1P ripple: half-normal in a_1 with this scale (a rotor imbalance or wind shear of a few
#: per cent of the mean torque).
RIPPLE_PRIOR_SCALE = 0.04
#: How far the gearbox's degree scale may be from the templates' (factor, prior weight): the clearance acts
#: against static deflections set by the bore contact stiffness (known to ×0.7–1.4) in series with the loose
#: fit's (×0.5–2), so the scale spans about ×0.6–1.6; five log-spaced factors with weights of a discretised
#: log-normal (σ_ln ≈ 0.4). Three factors (0.7, 1, 1.4) left a loose planet at half power read 20–35 points low
#: with an interval that stopped short of the truth (docs/severity-notes.md § Degree scale).
DEGREE_SCALE_NUISANCE = ((0.6, 0.15), (0.8, 0.2), (1.0, 0.3), (1.25, 0.2), (1.6, 0.15))
#: The looseness families (one, two, every planet).
LOOSENESS_FAMILIES = ("looseness_1", "looseness_2", "looseness_all")
#: The largest load asymmetry at rated torque S_r tried as a nuisance of every-planet looseness (K_γ ≈ 1.3 with one
#: light planet at rated torque; at a lighter torque its |S| follows Eq. 117).
NUISANCE_ASYMMETRY_MAX = 0.9
#: 1P ripple on top of looseness (a nuisance): the amplitudes tried and their prior weights.
NUISANCE_RIPPLE = ((0.0, 0.6), (0.01, 0.25), (0.025, 0.15))
#: Looseness degree grid of the posterior [%], and the lowest degree the looseness families start at.
DEGREE_STEP = 0.5
DEGREE_MIN = 0.5
#: The looseness families' own degree points [%]: (up to, step) pieces, fine where the lines change fast (the
#: clearance reaches 1 mm at 10 %) and coarser where they change slowly; every planet loose, whose features do
#: not change with the degree, on a coarse grid. Each point stands for the degrees of its cell, and its posterior
#: mass is spread over that cell on the DEGREE_STEP grid of the answer.
DEGREE_PIECES = ((10.0, 0.5), (40.0, 1.0), (100.0, 2.0))
DEGREE_PIECES_EVERY = ((100.0, 5.0),)
#: Planet-pass harmonics m N f_c used for the gain (m = 1..PATH_LINES).
PATH_LINES = 3
#: Model error of the template lines, as log-amplitude standard deviations: one part common to every
#: fault line (a scale error: power and speed between bank points, the gain estimate, the contact
#: constants) and one part of each line's own. Assumed (docs/severity-notes.md); docs/validation-field.md checks
#: the verdicts they give on a perturbed world (contact and support constants, path, power between bank points).
MODEL_ERROR_COMMON = 0.20
MODEL_ERROR_LINE = 0.15
#: Spread of the transfer-path band ratios about their template (log), per band; and of a change of them since
#: a baseline about the template's change (the turbine's own path cancels, only the change's shape is modelled).
#: Measured on 60 healthy records of the perturbed world (docs/validation-field.md): the mesh-26 band scatters by
#: 0.65 about its template (it follows the mesh damping ratio, 0.03-0.08, and the path's tilt), the mesh-57
#: band by 0.11. With 0.10 for every band a gearbox whose mesh damping is not the nominal one fitted no family
#: and was called 'unexplained' with certainty; with 0.5 for every band every-planet looseness, which only the
#: bands show, was called healthy. The support-mode band, read on 44 of the 60 records, scatters by 0.26.
#: Bands not measured there keep 0.10. (The RMS about the template, which counts the mean offset, is 0.69 for
#: mesh-26; with 0.7 the nominal gearbox's every-planet looseness at 40 % fell below P 0.8: left at 0.6.)
#: The mesh-cluster ratios (docs/model.md Eq. 108), measured the same way on 84 healthy records of two draws of the
#: perturbed world that the validation does not use (seeds 11 and 12): ln R_31 sits +0.08 above the nominal
#: template with a scatter of 0.10 (RMS 0.13), ln R_49 −0.01 and 0.04 (RMS 0.04); the mesh damping ratio moves both.
BAND_ERROR = {"mesh_26": 0.6, "mesh_57": 0.1, "support_mode": 0.25, "mesh_cluster_31": 0.13, "mesh_cluster_49": 0.04}
BAND_ERROR_DEFAULT = 0.10
#: Correlations of the band errors on an unknown gearbox: one whose mesh damping or path differs moves the mesh
#: bands together, in opposite senses. Measured on 40 healthy records of a draw of the perturbed world that the
#: validation does not use (``python -m benchmarks.validate_field --only single --seed 7``; ±0.15 at n = 40).
BAND_ERROR_CORRELATION = {
    ("mesh_26", "mesh_57"): -0.71,
    ("mesh_26", "support_mode"): 0.24,
    ("mesh_57", "support_mode"): -0.20,
    # seeds 11 and 12, 84 records (±0.1)
    ("mesh_cluster_31", "mesh_cluster_49"): -0.45,
    ("mesh_cluster_31", "mesh_57"): -0.19,
    ("mesh_cluster_49", "mesh_57"): -0.09,
}
#: The template's error on a change of the bands since the turbine's own baseline (log), per band: the turbine's
#: path cancels and only the change's shape is modelled. The mesh clusters' change with every planet loose scales
#: with the bore friction (it doubles from μ = 0.15 to 0.3; the perturbed world spans 0.1–0.3), so its error is
#: about half of the nominal change (+0.21 and −0.10); 0.03 for the rest.
BAND_CHANGE_ERROR = {"mesh_cluster_31": 0.10, "mesh_cluster_49": 0.05}
BAND_CHANGE_ERROR_DEFAULT = 0.03
#: Spread of the planet-pass line ratios A(m N f_c)/A(N f_c), m = 2, 3, about their template (log): they
#: carry the path tightness η (Eq. 39), which shapes every line. Measured as for BAND_ERROR: 0.20 (m = 2) and
#: 0.30 (m = 3) about the template at the record's own η.
PATH_SHAPE_ERROR = 0.25
#: RMS of a noise-only line read over the Rayleigh scale σ of the floor (measured: tests/diagnosis).
NOISE_READ_FACTOR = 2.19
NOISE_RICE_SCALE = NOISE_READ_FACTOR / math.sqrt(2.0)
#: Lines below this fraction of the planet-pass line are floor, not signal (the templates' numerical
#: floor is 1e-3, docs/model.md V8; a record that is not whole turns leaks a few 1e-3).
NUMERICAL_FLOOR = 3e-3
#: The planet-pass line must stand this many noise reads above the floor for a comparison.
PATH_LINE_MIN_SNR = 3.0
#: Relative change of the one-planet looseness lines below which two degrees are indistinguishable.
PLATEAU_TOLERANCE = 0.02


# ------------------------------------------------------------------ the record
@dataclass(frozen=True)
class Observation:
    """What the families are compared on, read from a record's analysis (amplitudes [m/s²])."""

    fault: np.ndarray  # envelope lines at k f_c, k ∤ N, k ≤ 10
    fault_sigma: np.ndarray  # Rayleigh scale of the noise at each
    path: np.ndarray  # envelope lines at m N f_c, m = 1..PATH_LINES
    path_sigma: np.ndarray
    bands: np.ndarray  # transfer-path band ratios (log) [-], in the order of ``band_names``
    band_sigma: np.ndarray  # their own scatter from the record's noise (log)
    band_names: tuple
    orders: tuple  # the k of ``fault``
    # the templates' own error on the bands (log), per band: BAND_ERROR, or for a change since a baseline
    # BAND_CHANGE_ERROR
    band_model_error: Any = 0.10
    # whether the band errors are correlated as BAND_ERROR_CORRELATION says (an unknown gearbox's: yes; a change
    # since the turbine's own baseline: no)
    band_errors_correlated: bool = False


def _amplitudes(lines: Sequence[dict], orders: Sequence[int]) -> np.ndarray:
    by_order = {line["order"]: line["amplitude"] for line in lines}
    return np.array([by_order[o] for o in orders], dtype=float)


def observe(analysis: Any, planets: int) -> Observation:
    """The record's lines, their noise floors and its band ratios."""
    feat = analysis.features
    orders = tuple(carrier_fault_orders(planets))
    f_c = analysis.operating_point["carrier_hz"]
    freqs, env = analysis.envelope
    fault = _amplitudes(feat["carrier_harmonics"], orders)
    path = _amplitudes(feat["planet_pass_harmonics"], range(1, PATH_LINES + 1))
    fault_sigma = np.array([noise_floor(freqs, env, k * f_c, f_c) for k in orders])
    path_sigma = np.array([noise_floor(freqs, env, m * planets * f_c, f_c) for m in range(1, PATH_LINES + 1)])
    # lines below NUMERICAL_FLOOR of the planet-pass line are floor in the templates too: never trust a
    # record's floor below that, or a noise-free record is judged against the simulator's round-off
    fault_sigma = np.maximum(fault_sigma, NUMERICAL_FLOOR * path[0] / NOISE_READ_FACTOR)
    bands = feat.get("path_bands") or {}
    # a band whose read scatters by more than half of its value carries nothing the templates can use
    names = tuple(sorted(n for n in bands if not n.endswith("_sigma") and bands.get(f"{n}_sigma", 0.0) < 0.5))
    return Observation(
        fault=fault,
        fault_sigma=fault_sigma,
        path=path,
        path_sigma=path_sigma,
        bands=np.log(np.array([bands[n] for n in names], dtype=float)),
        band_sigma=np.array([bands.get(f"{n}_sigma", 0.0) for n in names], dtype=float),
        band_names=names,
        orders=orders,
        band_model_error=np.array([BAND_ERROR.get(n, BAND_ERROR_DEFAULT) for n in names]),
        band_errors_correlated=True,
    )


# ------------------------------------------------------------------ the templates as arrays
@dataclass(frozen=True)
class Templates:
    """One bank's members as arrays: fault lines F, path lines P, log band ratios B, each (member, η, ·)."""

    bank: TemplateBank
    etas: tuple
    names: list
    fault: np.ndarray
    path: np.ndarray
    bands: np.ndarray
    meta: list  # the members' own fields (cause, planets, degree, asymmetry, ...)
    # each family grid of these templates, made once (:func:`families`; keyed by ``relative_bands``)
    family_grids: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def index(self, cause: str, planets: int | None = None) -> list[int]:
        """The members of a cause (looseness: with ``planets`` loose planets; all: N), by degree."""
        found = [
            i
            for i, m in enumerate(self.meta)
            if m["cause"] == cause and (planets is None or len(m["planets"]) == planets)
        ]
        return sorted(found, key=lambda i: self.meta[i]["degree"])


def templates_of(bank: TemplateBank, observation: Observation) -> Templates:
    """The bank's members in the observation's orders and bands, made once per bank and orders/bands (kept in
    the bank's ``derived``: a warm worker reads a bank's members once, not at every record)."""
    key = ("templates", observation.orders, observation.band_names)
    found = bank.derived.get(key)
    if found is None:
        found = bank.derived[key] = _templates_of(bank, observation)
    return found


def _templates_of(bank: TemplateBank, observation: Observation) -> Templates:
    etas = tuple(sorted(bank.members[0]["by_eta"], key=float))
    fault = np.empty((len(bank.members), len(etas), len(observation.orders)))
    path = np.empty((len(bank.members), len(etas), PATH_LINES))
    bands = np.zeros((len(bank.members), len(etas), len(observation.band_names)))
    for i, member in enumerate(bank.members):
        for j, eta in enumerate(etas):
            feat = member["by_eta"][eta]
            fault[i, j] = _amplitudes(feat["carrier_harmonics"], observation.orders)
            path[i, j] = _amplitudes(feat["planet_pass_harmonics"], range(1, PATH_LINES + 1))
            stored = feat.get("path_bands") or {}
            bands[i, j] = [math.log(stored[n]) if stored.get(n) else 0.0 for n in observation.band_names]
    meta = [{k: v for k, v in m.items() if k != "by_eta"} for m in bank.members]
    return Templates(
        bank=bank,
        etas=tuple(float(e) for e in etas),
        names=[m["name"] for m in bank.members],
        fault=fault,
        path=path,
        bands=bands,
        meta=meta,
    )


def blend(parts: Sequence[tuple[Templates, float]]) -> Templates:
    """Templates interpolated between banks (e.g. two neighbouring speeds), with the given weights."""
    first = parts[0][0]
    if len(parts) == 1:
        return first
    total = sum(w for _, w in parts)

    def mix(name: str) -> np.ndarray:
        out = np.zeros_like(getattr(first, name))
        for t, w in parts:
            out = out + getattr(t, name) * (w / total)
        return out

    return Templates(
        bank=first.bank,
        etas=first.etas,
        names=first.names,
        fault=mix("fault"),
        path=mix("path"),
        bands=mix("bands"),
        meta=first.meta,
    )


# ------------------------------------------------------------------ likelihood
def rice_log_likelihood(
    observed: np.ndarray, expected: np.ndarray, noise_scale: np.ndarray, common: float, per_line: float, nodes: int = 7
) -> np.ndarray:
    """log p(observed lines | expected lines) for each row of ``expected`` (shape (rows, K)).

    Each line read is Rice-distributed around c ν_k with scale
    s_k² = s_n,k² + (ε c ν_k)²: the record's noise (``noise_scale``) and a
    per-line model error ε. The common scale error c = exp(σ_c z), z ~ N(0, 1),
    is integrated out by Gauss–Hermite quadrature (compiled: :mod:`model.diagnosis.rice`).
    """
    from . import rice

    z, w = _gauss_hermite(nodes)
    out = np.empty(expected.shape[0])
    rice.rice_rows(
        np.ascontiguousarray(observed, dtype=float),
        np.ascontiguousarray(expected, dtype=float),
        np.ascontiguousarray(noise_scale, dtype=float) ** 2,
        np.exp(common * z),
        np.log(w),
        float(per_line) ** 2,
        rice.PIECES,
        out,
    )
    return out


@functools.cache
def _gauss_hermite(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """The nodes z and normalised weights of Gauss–Hermite quadrature against N(0, 1)."""
    z, w = np.polynomial.hermite_e.hermegauss(nodes)
    return z, w / w.sum()


@dataclass
class FamilyGrid:
    """A family's template points: predicted lines and bands for each (parameter point, η)."""

    fault: np.ndarray  # (G, E, K)
    path: np.ndarray  # (G, E, M)
    bands: np.ndarray  # (G, E, J)
    log_prior: np.ndarray  # (G,) log prior weight of each parameter point (normalised)
    parameter: np.ndarray  # (G,) the family's parameter at each point (degree, |S|, a_1)
    # looseness: the template degree each point reads (its degree on the templates' scale, DEGREE_SCALE_NUISANCE)
    effective: np.ndarray | None = None
    # looseness with the degree-scale nuisance: the likelihood depends on a point's template degree alone, so it is
    # computed on ``base`` (one row per nuisance copy and template degree) and interpolated linearly in template
    # degree onto the points: point g reads (1 − w_g) ll[lo_g] + w_g ll[lo_g + 1] (``base_index`` = (lo, w)).
    # While ``base`` is set the likelihood ignores this grid's own fault/path/bands: a copy with other arrays
    # (dataclasses.replace) must clear ``base`` and ``base_index``
    base: FamilyGrid | None = None
    base_index: tuple | None = None
    # families with a load-asymmetry axis: the S_r values of its points (the asymmetry at rated torque whose lines
    # at the templates' torque a point holds, Eq. 117) and each point's index among them, under the half-normal
    # prior of ASYMMETRY_PRIOR_SCALE; a record whose torque is not exactly the templates' moves that prior
    # (:func:`torque_prior_shift`)
    asymmetry: tuple[np.ndarray, np.ndarray] | None = None


def _log_gain(obs: Observation, path: np.ndarray) -> np.ndarray:
    """log of the sensor and path gain at each template point, from the planet-pass lines (shape path[..., 0])."""
    weights = np.maximum(obs.path**2 - (NOISE_READ_FACTOR * obs.path_sigma) ** 2, 0.0)
    return (
        (np.log(np.maximum(obs.path, 1e-300))[None, None, :] - np.log(np.maximum(path, 1e-300)))
        @ weights
        / weights.sum()
    )


def grid_log_likelihood(obs: Observation, grid: FamilyGrid, common: float = MODEL_ERROR_COMMON) -> np.ndarray:
    """log p(record | point, η) for every point of a family grid, shape (G, E)."""
    if grid.base is not None and grid.base_index is not None:
        lo, w = grid.base_index
        ll = grid_log_likelihood(obs, grid.base, common)
        return (1.0 - w)[:, None] * ll[lo] + w[:, None] * ll[lo + 1]
    g, e, k = grid.fault.shape
    log_gain = _log_gain(obs, grid.path)
    expected = np.exp(log_gain)[..., None] * grid.fault
    lines = rice_log_likelihood(
        obs.fault, expected.reshape(g * e, k), NOISE_RICE_SCALE * obs.fault_sigma, common, MODEL_ERROR_LINE
    ).reshape(g, e)
    # the planet-pass line shape (η): log(p_m / p_1) against the template's, m = 2..PATH_LINES
    observed_shape = np.log(np.maximum(obs.path[1:], 1e-300) / obs.path[0])
    noise = NOISE_READ_FACTOR * obs.path_sigma[1:] / np.maximum(obs.path[1:], 1e-300)
    spread2 = PATH_SHAPE_ERROR**2 + noise**2
    shape = np.log(np.maximum(grid.path[..., 1:], 1e-300) / np.maximum(grid.path[..., :1], 1e-300))
    lines = lines + (-0.5 * (observed_shape - shape) ** 2 / spread2 - 0.5 * np.log(2 * np.pi * spread2)).sum(axis=2)
    if obs.bands.size:
        cov = band_covariance(obs)
        inv = np.linalg.inv(cov)
        r = obs.bands - grid.bands
        _, logdet = np.linalg.slogdet(2 * np.pi * cov)
        lines = lines - 0.5 * np.einsum("gej,jk,gek->ge", r, inv, r) - 0.5 * logdet
    return lines


def band_covariance(obs: Observation) -> np.ndarray:
    """The covariance of the observed log band ratios about their template values: the templates' own error
    (``band_model_error``, with :data:`BAND_ERROR_CORRELATION` when ``band_errors_correlated``) plus the
    record's read scatter (log²)."""
    sd = np.broadcast_to(np.asarray(obs.band_model_error, dtype=float), obs.bands.shape)
    cov = np.diag(sd**2 + obs.band_sigma**2)
    if obs.band_errors_correlated:
        for (a, b), rho in BAND_ERROR_CORRELATION.items():
            if a in obs.band_names and b in obs.band_names:
                i, j = obs.band_names.index(a), obs.band_names.index(b)
                cov[i, j] = cov[j, i] = rho * sd[i] * sd[j]
    return cov


def broad_log_likelihood(obs: Observation) -> float:
    """The ``unexplained`` model: every fault line that stands out of its noise log-uniform from its floor to
    twice the planet-pass line, every band ratio uniform within ±0.7 of anything (log).

    A line read below its floor is noise to this model as to every other (the Rayleigh density of the record's
    noise, as :func:`rice_log_likelihood` gives for a line far below the noise): a density taken at the floor
    instead would make a record whose lines are all below it (a noise-free healthy one) "unexplained"."""
    floor = NOISE_READ_FACTOR * obs.fault_sigma
    top = 2.0 * obs.path[0]
    scale = NOISE_RICE_SCALE * obs.fault_sigma
    above = obs.fault > floor
    a = np.clip(obs.fault, floor, top)
    x = np.maximum(obs.fault, 1e-300)
    log_p = float(np.sum((-np.log(a) - np.log(np.log(top / floor)))[above]))
    log_p += float(np.sum((np.log(x / scale**2) - 0.5 * (x / scale) ** 2)[~above]))
    return log_p + obs.bands.size * math.log(1.0 / 1.4)


# ------------------------------------------------------------------ the families
def _component(t: Templates, cause: str, scale: float) -> np.ndarray:
    """Fault lines per unit of a linear family's parameter, above the healthy floor: (E, K)."""
    healthy = t.fault[t.index("healthy")[0]]
    member = t.index(cause)[0]
    return np.maximum(t.fault[member] - healthy, 0.0) / scale


def torque_ratio(gearbox: Any, speed_rpm: float, power_kw: float) -> float:
    """T / T_rated, the carrier torque at ``power_kw`` [kW] and ``speed_rpm`` [rpm] over the gearbox's rated
    torque: (P / P_rated)(n_rated / n) [-]. A bank is at a positive power (the grid's lowest is 5 % of rated)."""
    if not (power_kw > 0 and speed_rpm > 0):
        raise ValueError(f"a torque ratio needs a positive power and speed, got {power_kw} kW at {speed_rpm} rpm")
    return (power_kw * 1e3 / gearbox.rated_power_w) * (gearbox.rated_speed_rpm / speed_rpm)


def load_ratio(t: Templates) -> float:
    """T / T_rated of the templates' bank [-] (:func:`torque_ratio`). A blend of banks (:func:`blend`) keeps its
    first bank's members, so its asymmetry lines per unit |S| are its banks' mixed lines over that bank's |S|: with
    that bank's torque, S_r gives each bank's own lines at S_r, mixed, exactly."""
    return torque_ratio(t.bank.gearbox, t.bank.speed_rpm, t.bank.power_kw)


def asymmetry_at_torque(rated: np.ndarray, ratio: float, planets: int = 3) -> np.ndarray:
    """|S| at a torque of ``ratio`` × rated of a gearbox of ``planets`` planets whose load asymmetry at rated
    torque is ``rated`` (Eq. 117): a fixed error pattern's load deviations scale as 1 / T, up to one planet
    carrying nothing (:func:`unloaded_asymmetry`)."""
    return np.minimum(np.asarray(rated, dtype=float) / ratio, unloaded_asymmetry(planets))


#: Gauss–Hermite nodes over the record's ln torque (Eq. 118): within 1e-5 in log of the integral for σ ≤ 0.4,
#: 0.01 at the largest σ weighed (1, :data:`model.diagnosis.severity.MAX_TORQUE_LOG_SIGMA`)
TORQUE_NODES = 21


@dataclass(frozen=True)
class RecordTorque:
    """A told power's torque against its templates' (docs/model.md Eq. 118): ln(T_record / T_templates) ~
    N(``offset``, ``sigma``²), and the two torque ratios T / T_rated [-] (the templates': their banks' weighted)."""

    offset: float
    sigma: float
    record_ratio: float
    templates_ratio: float

    @property
    def exact(self) -> bool:
        """The record is at the templates' torque, known exactly: Eq. 118 changes nothing."""
        return self.offset == 0.0 and self.sigma == 0.0


def _torque_nodes(rated: np.ndarray, torque: RecordTorque, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """For template points of asymmetry ``rated`` at the templates' torque: the S_r values S_r e^{u_k} they stand
    for at the record's (points, nodes), and log of each node's weight w_k e^{u_k} h(S_r e^{u_k}) up to the
    constant of h (Eq. 118; Gauss–Hermite over u)."""
    z, w = _gauss_hermite(nodes)
    u = torque.offset + torque.sigma * z
    values = np.asarray(rated, dtype=float)[:, None] * np.exp(u)[None, :]
    return values, np.log(w)[None, :] + u[None, :] - 0.5 * (values / ASYMMETRY_PRIOR_SCALE) ** 2


def torque_prior_shift(rated: np.ndarray, torque: RecordTorque, nodes: int = TORQUE_NODES) -> np.ndarray:
    """The change of log prior mass of template points whose lines are those of S_r = ``rated`` at the templates'
    torque, when the record's torque is the templates' × e^u, u ~ N(offset, σ²) (docs/model.md Eq. 118): the same
    lines are then |S| = S_r / ρ_t of a gearbox whose S_r is ``rated`` e^u, so each point weighs
    E_u[h(S_r e^u) e^u] / h(S_r), h the half-normal density of ASYMMETRY_PRIOR_SCALE (e^u: the Jacobian of |S| at
    the record's torque). Zero when the torque is the templates' exactly [-]."""
    rated = np.asarray(rated, dtype=float)
    if torque.exact:
        return np.zeros_like(rated)
    _, log_mass = _torque_nodes(rated, torque, nodes)
    return _logsumexp(log_mass, axis=1) + 0.5 * (rated / ASYMMETRY_PRIOR_SCALE) ** 2


def rated_asymmetry_nodes(
    rated: np.ndarray, torque: RecordTorque, nodes: int = TORQUE_NODES
) -> tuple[np.ndarray, np.ndarray]:
    """What S_r each template point of asymmetry ``rated`` stands for when the record's torque is uncertain (Eq.
    118): the values S_r e^{u_k} (points, nodes) and their conditional probabilities given the point (rows sum to
    1). One node of probability 1 when the torque is the templates' exactly."""
    rated = np.asarray(rated, dtype=float)
    if torque.exact:
        return rated[:, None], np.ones((rated.size, 1))
    values, log_mass = _torque_nodes(rated, torque, nodes)
    mass = np.exp(log_mass - log_mass.max(axis=1, keepdims=True))
    return values, mass / mass.sum(axis=1, keepdims=True)


def _power_sum(*parts: np.ndarray) -> np.ndarray:
    return np.sqrt(sum(p**2 for p in parts))


def _asymmetry_component(t: Templates) -> np.ndarray:
    """Fault lines per unit of load asymmetry |S| (Eq. 106), from the load-sharing member: (E, K)."""
    member = t.meta[t.index("load_sharing")[0]]
    return _component(t, "load_sharing", max(member["asymmetry"], 1e-6))


def _values_and_index(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values of ``points`` and each point's index among them."""
    values, index = np.unique(points, return_inverse=True)
    return values, index


def linear_family(t: Templates, cause: str) -> FamilyGrid:
    """healthy, load_sharing or torque_ripple: the healthy member plus scaled asymmetry and ripple lines. The
    asymmetry's points and prior are at rated torque (S_r); the lines are those of its |S| at the bank's torque
    (Eq. 117)."""
    h = t.index("healthy")[0]
    asym = _asymmetry_component(t)
    ripple = _component(t, "torque_ripple", RIPPLE_P1)
    if cause == "healthy":
        s_values = np.linspace(0.0, HEALTHY_ASYMMETRY, 4)
        a_values = np.linspace(0.0, HEALTHY_RIPPLE, 3)
    elif cause == "load_sharing":
        s_values = np.geomspace(HEALTHY_ASYMMETRY, MAX_ASYMMETRY, 36)
        a_values = np.array([0.0, 0.01, 0.02])
    else:
        s_values = np.array([0.0, HEALTHY_ASYMMETRY, 2 * HEALTHY_ASYMMETRY])
        a_values = np.geomspace(HEALTHY_RIPPLE, MAX_RIPPLE, 36)
    s: np.ndarray  # the grid's points, then raveled
    a: np.ndarray
    s, a = np.meshgrid(s_values, a_values, indexing="ij")
    s, a = s.ravel(), a.ravel()
    s_here = asymmetry_at_torque(s, load_ratio(t), t.bank.gearbox.gears.planets)
    fault = _power_sum(t.fault[h][None], s_here[:, None, None] * asym[None], a[:, None, None] * ripple[None])
    g = s.size
    # prior mass of each point: the half-normal densities times the cell each point stands for (a log-spaced
    # axis: the cell is proportional to the value)
    cell_s = s if cause == "load_sharing" else np.ones_like(s)
    cell_a = a if cause == "torque_ripple" else np.ones_like(a)
    log_prior = (
        -0.5 * (s / ASYMMETRY_PRIOR_SCALE) ** 2 - 0.5 * (a / RIPPLE_PRIOR_SCALE) ** 2 + np.log(cell_s) + np.log(cell_a)
    )
    log_prior -= _logsumexp(log_prior)
    return FamilyGrid(
        fault=fault,
        path=np.broadcast_to(t.path[h], (g, *t.path[h].shape)),
        bands=np.broadcast_to(t.bands[h], (g, *t.bands[h].shape)),
        log_prior=log_prior,
        parameter=s if cause != "torque_ripple" else a,
        asymmetry=_values_and_index(s),
    )


def degree_points(start: float, top: float, pieces: Sequence[tuple[float, float]]) -> np.ndarray:
    """Degree points [%] from ``start`` to ``top`` with the step of each (up to, step) piece, on the
    DEGREE_STEP grid."""
    points, d = [], start
    for upto, step in pieces:
        while d <= min(upto, top) + 1e-9:
            points.append(d)
            d += step
    if points[-1] < top - 1e-9:
        points.append(top)
    return np.round(np.array(points) / DEGREE_STEP) * DEGREE_STEP


def _edges(points: np.ndarray) -> np.ndarray:
    """The bounds of the degrees each point stands for: half-way to its neighbours, the ends at the first and
    last point (the family's own range) [%]."""
    return np.concatenate([[points[0]], 0.5 * (points[1:] + points[:-1]), [points[-1]]])


def _cells(points: np.ndarray) -> np.ndarray:
    """The width of the degrees each point stands for (a lone point: 1) [%]."""
    return np.diff(_edges(points)) if points.size > 1 else np.ones(1)


def _spread(values: np.ndarray, mass: np.ndarray, degree_grid: np.ndarray) -> np.ndarray:
    """A family's posterior mass at its degree points spread evenly over each one's cell, onto the points of
    ``degree_grid`` (each standing for ±DEGREE_STEP/2) in proportion to their overlap with it; a point whose cell
    is empty (a lone point) goes to its nearest grid point."""
    edges = _edges(values)
    half = 0.5 * DEGREE_STEP
    # overlap of each point's cell (rows) with each grid point's (columns) [%]
    lo, hi = np.maximum(edges[:-1, None], degree_grid - half), np.minimum(edges[1:, None], degree_grid + half)
    overlap = np.clip(hi - lo, 0.0, None)
    total = overlap.sum(axis=1)
    empty = total <= 1e-12
    overlap[empty, np.argmin(np.abs(degree_grid[None, :] - values[empty, None]), axis=1)] = 1.0
    return (mass / np.where(empty, 1.0, total)) @ overlap


def spread_degree(values: np.ndarray, mass: np.ndarray, degree_grid: np.ndarray) -> np.ndarray:
    """:func:`_spread` for callers outside this module (a family's degree mass onto a degree grid)."""
    return _spread(values, mass, degree_grid)


def _interpolated(
    t: Templates, order: Sequence[int], degrees: np.ndarray, at: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fault lines, path lines and bands at the template degrees ``at`` [%], linear between the members
    ``order`` whose degrees are ``degrees`` (ascending, the healthy member's 0 first): each (len(at), E, ·)."""
    j = np.clip(np.searchsorted(degrees, at, side="right") - 1, 0, degrees.size - 2)
    w = ((at - degrees[j]) / (degrees[j + 1] - degrees[j]))[:, None, None]
    lo, hi = np.array(order)[j], np.array(order)[j + 1]
    return tuple((1 - w) * getattr(t, name)[lo] + w * getattr(t, name)[hi] for name in ("fault", "path", "bands"))


def looseness_family(t: Templates, planets: int) -> FamilyGrid | None:
    """Looseness of ``planets`` planets (N: all), interpolated in degree between its members and the healthy
    one (every planet: from its first member), on the uneven DEGREE_PIECES points, with a small 1P ripple as a
    nuisance; one or two planets also with the degree scale of DEGREE_SCALE_NUISANCE, every planet with the
    gearbox's own load asymmetry."""
    members = t.index("looseness", planets)
    if not members:
        return None
    h = t.index("healthy")[0]
    degrees = np.array([0.0] + [t.meta[i]["degree"] for i in members])
    order = [h] + members
    top = degrees[-1]
    # every planet loose: the features are the loose state's at any degree from the first member on, so the
    # grid starts there; interpolated towards the healthy member it would read a weaker change (a fit with
    # less friction) as a smaller degree, which the physics does not say
    every = planets == t.bank.gearbox.gears.planets
    start = degrees[1] if every else DEGREE_MIN
    grid = degree_points(start, top, DEGREE_PIECES_EVERY if every else DEGREE_PIECES)
    # a flat prior in degree: each point weighs the cell it stands for
    cell = _cells(grid)
    cell_prior = cell / cell.sum()
    # the degree acts through the clearance over the static deflections, which the gearbox's unknown contact and
    # fit stiffnesses scale: a template degree d stands for a true degree d / σ (DEGREE_SCALE_NUISANCE); every
    # planet loose has no degree dependence to scale
    scales = ((1.0, 1.0),) if every else DEGREE_SCALE_NUISANCE
    effective = np.concatenate([np.clip(grid * sigma, degrees[0], top) for sigma, _ in scales])
    fault, path, bands = _interpolated(t, order, degrees, effective)
    # each point's prior: its scale's weight × its cell's share of the flat degree prior
    point_prior = np.concatenate([weight * cell_prior for _, weight in scales])
    true_degree = np.tile(grid, len(scales))
    ripple = _component(t, "torque_ripple", RIPPLE_P1)
    # every planet loose leaves no k f_c lines of its own (the planets' symmetry cancels them), so the lines
    # such a gearbox shows are its pin and tooth errors': the load asymmetry is a nuisance of this family, with
    # the healthy fleet's prior (one or two loose planets draw their own asymmetry, far larger)
    if every:
        asym = _asymmetry_component(t)
        s_values = np.concatenate([[0.0], np.geomspace(HEALTHY_ASYMMETRY, NUISANCE_ASYMMETRY_MAX, 7)])
        # half-normal prior mass of each point (at rated torque): density × the cell it stands for (log-spaced:
        # ∝ the value); its lines are those of the bank's torque (Eq. 117)
        cells = np.gradient(s_values)
        s_weights = np.exp(-0.5 * (s_values / ASYMMETRY_PRIOR_SCALE) ** 2) * cells
        s_weights /= s_weights.sum()
        s_rated = s_values
        s_values = asymmetry_at_torque(s_values, load_ratio(t), t.bank.gearbox.gears.planets)
    else:
        asym, s_values, s_weights = np.zeros_like(ripple), np.zeros(1), np.ones(1)
        s_rated = None
    faults, log_prior, parameter = [], [], []
    for a, weight in NUISANCE_RIPPLE:
        for s_value, s_weight in zip(s_values, s_weights, strict=True):
            faults.append(_power_sum(fault, a * ripple[None], s_value * asym[None]))
            log_prior.append(np.log(weight * s_weight * point_prior))
            parameter.append(true_degree)
    rep = len(NUISANCE_RIPPLE) * s_values.size
    out = FamilyGrid(
        fault=np.concatenate(faults),
        path=np.concatenate([path] * rep),
        bands=np.concatenate([bands] * rep),
        log_prior=np.concatenate(log_prior),
        parameter=np.concatenate(parameter),
        effective=np.concatenate([effective] * rep),
        asymmetry=(
            None
            if s_rated is None
            else (s_rated, np.tile(np.repeat(np.arange(s_rated.size), point_prior.size), len(NUISANCE_RIPPLE)))
        ),
    )
    if len(scales) > 1:
        # the likelihood on the template degrees alone (the scale only relabels them): the points' template
        # degrees interpolated between the unscaled points and the members (the healthy one and both ends
        # included: the templates are linear between members, so every kink is a node)
        at = np.unique(np.concatenate([degrees, np.clip(grid, degrees[0], top)]))
        fault_b, path_b, bands_b = _interpolated(t, order, degrees, at)
        # in the order of the points' copies: ripple outer, asymmetry inner
        faults_b = [_power_sum(fault_b, a * ripple[None], v * asym[None]) for a, _ in NUISANCE_RIPPLE for v in s_values]
        out.base = FamilyGrid(
            fault=np.concatenate(faults_b),
            path=np.concatenate([path_b] * rep),
            bands=np.concatenate([bands_b] * rep),
            log_prior=np.zeros(rep * at.size),
            parameter=np.tile(at, rep),
        )
        k = np.clip(np.searchsorted(at, effective, side="right") - 1, 0, at.size - 2)
        w_at = np.clip((effective - at[k]) / (at[k + 1] - at[k]), 0.0, 1.0)
        copy = np.repeat(np.arange(rep), effective.size)
        out.base_index = (copy * at.size + np.tile(k, rep), np.tile(w_at, rep))
    return out


#: The families of a change since a baseline, and their priors: a turbine that was healthy mostly stays so;
#: its fixed asymmetry is in the baseline, so load sharing is not a cause of change (a loosening pin is looseness).
CHANGE_PRIOR = {
    "healthy": 0.85,
    "torque_ripple": 0.05,
    "looseness_1": 0.04,
    "looseness_2": 0.015,
    "looseness_all": 0.025,
    "unexplained": 0.02,
}


def families(t: Templates, relative_bands: bool = False) -> dict[str, FamilyGrid]:
    """Every family's grid; ``relative_bands``: the bands as changes from the healthy member (for a change since
    a baseline, whose bands are the turbine's own). Made once per templates (the grids are read, never
    changed, by :func:`posterior`)."""
    found = t.family_grids.get(relative_bands)
    if found is None:
        found = t.family_grids[relative_bands] = _families(t, relative_bands)
    return found


def _families(t: Templates, relative_bands: bool) -> dict[str, FamilyGrid]:
    n = t.bank.gearbox.gears.planets
    out = {cause: linear_family(t, cause) for cause in ("healthy", "load_sharing", "torque_ripple")}

    for name, planets in (("looseness_1", 1), ("looseness_2", 2), ("looseness_all", n)):
        grid = looseness_family(t, planets)
        if grid is not None and (name != "looseness_2" or n > 2):
            out[name] = grid
    if relative_bands:
        healthy = t.bands[t.index("healthy")[0]]
        for grid in out.values():
            grid.bands = grid.bands - healthy[None]
            if grid.base is not None:
                grid.base.bands = grid.base.bands - healthy[None]
    return out


# ------------------------------------------------------------------ the posterior
@dataclass
class FamilyPosterior:
    log_evidence: float
    probability: float = 0.0
    parameter: np.ndarray | None = None  # the grid of the family's parameter
    weights: np.ndarray | None = None  # its posterior on that grid (marginal over η, nuisance, power)
    # load_sharing: the same for each power of the posterior's grid, (power, parameter); summed over the powers,
    # ``weights`` (the cause reads its asymmetry at each power's own torque, Eq. 117)
    by_power: np.ndarray | None = None
    best: dict[str, Any] = field(default_factory=dict)
    # looseness: each grid point's posterior (G,) and the template degree it reads
    point_weights: np.ndarray | None = None
    effective: np.ndarray | None = None


@dataclass
class CausePosterior:
    """The posterior over families, each family's parameter posterior, and the looseness degree mixture."""

    families: dict[str, FamilyPosterior]
    degree_grid: np.ndarray  # [%], from 0
    degree_posterior: np.ndarray  # mixture: the non-loose families' mass at 0
    power_kw: np.ndarray  # the power grid [kW]
    power_posterior: np.ndarray
    torque_ratio: np.ndarray  # T / T_rated of each power's templates (Eq. 117) [-]
    eta_posterior: np.ndarray  # over the bank's η grid
    etas: tuple
    goodness: dict[str, Any]
    #: the mixture over the modelled causes alone (``unexplained`` left out, the rest renormalised): what the
    #: evidence for looseness says, given that the record is one the model describes
    modelled_degree_posterior: np.ndarray | None = None
    #: log p(record | degree) on ``degree_grid`` (Eq. 112): at 0 the benign families' evidence, above it the
    #: looseness families' likelihood at that degree (nuisances marginalised under their priors), mixed by their
    #: priors; −inf where no family reaches. What a record tells a filter over the degree, free of the prior
    degree_log_likelihood: np.ndarray | None = None
    #: a told power's torque against the templates' (Eq. 118): None without a told power
    torque: RecordTorque | None = None

    def probability(self, family: str) -> float:
        fam = self.families.get(family)
        return fam.probability if fam is not None else 0.0

    @property
    def looseness_probability(self) -> float:
        return sum(self.probability(f) for f in LOOSENESS_FAMILIES)

    def lost_contact_probability(self, from_degree: float) -> float:
        """The probability that a loose ring has lost contact with its bore: the looseness points whose template
        degree is at or beyond ``from_degree`` [%], the bank's plateau (the degree itself, scaled by the gearbox's
        unknown stiffnesses, is not what decides it)."""
        total = 0.0
        for name in LOOSENESS_FAMILIES:
            fam = self.families.get(name)
            if fam is not None and fam.point_weights is not None and fam.effective is not None:
                total += fam.probability * float(fam.point_weights[fam.effective >= from_degree - 1e-9].sum())
        return total


def weighted_median(grid: np.ndarray, weights: np.ndarray) -> float:
    """The median of a posterior on a grid: the first grid point at which the cumulative weight reaches half."""
    cdf = np.cumsum(weights) / max(np.sum(weights), 1e-300)
    return float(grid[min(int(np.searchsorted(cdf, 0.5)), grid.size - 1)])


def posterior(
    obs: Observation,
    banks: Sequence[tuple[float, Templates]],
    priors: dict[str, float] | None = None,
    relative_bands: bool = False,
    torque: RecordTorque | None = None,
) -> CausePosterior:
    """The causes of a record's lines against one or several banks (one per power when the power is unknown,
    flat prior over them). ``priors``: the families and their priors (default :data:`FAMILY_PRIOR`);
    ``relative_bands``: the observation's bands are changes since a baseline; ``torque``: a told power's torque
    against the templates' (a told power is a measurement, Eq. 118; one bank only)."""
    priors = priors or FAMILY_PRIOR
    log_power_prior = -math.log(len(banks))
    if len(banks) > 1:
        torque = None  # each power's templates are at their own torque: the grid is the uncertainty
    per_power: list[dict[str, tuple[FamilyGrid, np.ndarray]]] = []
    for _, t in banks:
        grids = {name: _at_torque(grid, torque) for name, grid in families(t, relative_bands).items() if name in priors}
        per_power.append({name: (grid, grid_log_likelihood(obs, grid)) for name, grid in grids.items()})
    etas = banks[0][1].etas
    log_eta_prior = -math.log(len(etas))
    results: dict[str, FamilyPosterior] = {}
    names = list(per_power[0])
    # log evidence of each family: mean over parameter prior, η and power
    joint: dict[str, np.ndarray] = {}
    for name in names:
        stack = np.stack(
            [
                ll + grid.log_prior[:, None] + log_eta_prior + log_power_prior
                for grid, ll in (p[name] for p in per_power)
            ]
        )  # (power, G, E)
        joint[name] = stack
        results[name] = FamilyPosterior(log_evidence=float(_logsumexp(stack)))
    results["unexplained"] = FamilyPosterior(log_evidence=broad_log_likelihood(obs))
    log_post = {name: math.log(priors[name]) + fam.log_evidence for name, fam in results.items() if name in priors}
    norm = float(_logsumexp(np.array(list(log_post.values()))))
    for name, value in log_post.items():
        results[name].probability = math.exp(value - norm)
    # each family's parameter posterior, and the nuisance posteriors (weighted by family probability)
    eta_post = np.zeros(len(etas))
    power_post = np.zeros(len(banks))
    top = max(m["degree"] for m in banks[0][1].meta)
    degree_grid = np.arange(0.0, top + 1e-9, DEGREE_STEP)
    degree_loose = np.zeros(degree_grid.size)
    benign = sum(results[n].probability for n in ("healthy", "load_sharing", "torque_ripple") if n in results)
    best_overall, best_value = None, -np.inf
    for name in names:
        stack = joint[name]
        within = np.exp(stack - _logsumexp(stack))
        fam = results[name]
        grid = per_power[0][name][0]
        values, inverse = np.unique(grid.parameter, return_inverse=True)
        fam.parameter = values
        point_weights = within.sum(axis=(0, 2))
        fam.weights = np.bincount(inverse, weights=point_weights, minlength=values.size)
        if name == "load_sharing":
            at_power = within.sum(axis=2)  # (power, G)
            fam.by_power = np.stack([np.bincount(inverse, weights=w, minlength=values.size) for w in at_power])
        if grid.effective is not None:
            fam.point_weights, fam.effective = point_weights, grid.effective
        eta_post += fam.probability * within.sum(axis=(0, 1))
        power_post += fam.probability * within.sum(axis=(1, 2))
        p_i, g_i, e_i = np.unravel_index(int(np.argmax(stack)), stack.shape)
        fam.best = {
            "power_index": int(p_i),
            "point": int(g_i),
            "eta": etas[e_i],
            "eta_index": int(e_i),
            "parameter": float(grid.parameter[g_i]),
            "log_likelihood": float(per_power[p_i][name][1][g_i, e_i]),
        }
        if name.startswith("looseness"):
            degree_loose += _spread(values, fam.probability * fam.weights, degree_grid)
        score = math.log(priors[name]) + fam.best["log_likelihood"]
        if score > best_value:
            best_overall, best_value = name, score
    goodness = _goodness(obs, per_power, best_overall, results[best_overall].best) if best_overall else {}
    degree_ll = _degree_log_likelihood(joint, per_power[0], results, priors, degree_grid)
    total_nuisance = eta_post.sum()
    # the non-loose families' mass at 0 %: with the broad model's (every cause), and without it (the modelled
    # causes, each term computed on its own so that a record the broad model takes at P ≈ 1 keeps its digits)
    degree_post, modelled = degree_loose.copy(), degree_loose.copy()
    degree_post[0] += benign + results["unexplained"].probability
    modelled[0] += benign
    return CausePosterior(
        families=results,
        degree_grid=degree_grid,
        degree_posterior=degree_post / degree_post.sum(),
        modelled_degree_posterior=modelled / max(modelled.sum(), 1e-300),
        power_kw=np.array([p for p, _ in banks]),
        power_posterior=power_post / max(power_post.sum(), 1e-300),
        torque_ratio=np.array([load_ratio(t) for _, t in banks]),
        eta_posterior=eta_post / max(total_nuisance, 1e-300),
        etas=etas,
        goodness=goodness,
        degree_log_likelihood=degree_ll,
        torque=torque,
    )


def _at_torque(grid: FamilyGrid, torque: RecordTorque | None) -> FamilyGrid:
    """``grid`` with its asymmetry prior moved to the record's torque (Eq. 118), renormalised; itself when the
    torque is the templates' or the family has no asymmetry axis (the cached grids are never changed)."""
    if grid.asymmetry is None or torque is None or torque.exact:
        return grid
    values, index = grid.asymmetry
    log_prior = grid.log_prior + torque_prior_shift(values, torque)[index]
    return replace(grid, log_prior=log_prior - _logsumexp(log_prior))


def _degree_log_likelihood(
    joint: dict[str, np.ndarray],
    grids: dict[str, tuple[FamilyGrid, np.ndarray]],
    results: dict[str, FamilyPosterior],
    priors: dict[str, float],
    degree_grid: np.ndarray,
) -> np.ndarray:
    """log p(record | d) on ``degree_grid`` [%] (docs/model.md Eq. 112).

    d = 0: the benign families' evidence mixed by their priors. d > 0: each looseness family's likelihood at
    degree d, L_f(d) = Σ_{g: d_g = d} Z_g / Σ_{g: d_g = d} π_g (its points at that degree, nuisances η, power,
    ripple, asymmetry and degree scale integrated under their priors), interpolated linearly in log between the
    family's degree points, and mixed over the families by their priors (−inf below a family's first point).
    ``unexplained`` is left out here: the caller decides how a record no family fits counts."""
    benign = [n for n in ("healthy", "load_sharing", "torque_ripple") if n in results and n in priors]
    loose = [n for n in LOOSENESS_FAMILIES if n in joint]
    out = np.full(degree_grid.size, -np.inf)
    if benign:
        w = np.array([priors[n] for n in benign])
        out[0] = float(_logsumexp(np.log(w / w.sum()) + np.array([results[n].log_evidence for n in benign])))
    if not loose:
        return out
    q = np.array([priors[n] for n in loose])
    per_family = []
    for name in loose:
        stack = joint[name]  # (power, G, E): log likelihood + log prior of each point
        grid = grids[name][0]
        values, inverse = np.unique(grid.parameter, return_inverse=True)
        top = float(stack.max())
        num = np.bincount(inverse, weights=np.exp(stack - top).sum(axis=(0, 2)), minlength=values.size)
        den = np.bincount(inverse, weights=np.exp(grid.log_prior), minlength=values.size)
        with np.errstate(divide="ignore"):
            ll = top + np.log(num) - np.log(den)
        at = degree_grid[1:]
        inside = (at >= values[0] - 1e-9) & (at <= values[-1] + 1e-9)
        f = np.full(at.size, -np.inf)
        f[inside] = np.interp(at[inside], values, ll) if values.size > 1 else ll[0]
        per_family.append(f)
    with np.errstate(divide="ignore"):
        out[1:] = _logsumexp(np.log(q / q.sum())[:, None] + np.stack(per_family), axis=0)
    return out


def _goodness(obs: Observation, per_power: list, family: str, best: dict[str, Any]) -> dict[str, Any]:
    """How well the best template point of the best family fits: standardised log residuals of the lines
    that stand out of the noise, and of the bands; their χ² and its p-value."""
    from scipy import stats

    grid, _ = per_power[best["power_index"]][family]
    g, e = best["point"], best["eta_index"]
    log_gain = float(_log_gain(obs, grid.path[g : g + 1, e : e + 1])[0, 0])
    expected = math.exp(log_gain) * grid.fault[g, e]
    floor = NOISE_READ_FACTOR * obs.fault_sigma
    strong = (obs.fault > 3 * floor) | (expected > 3 * floor)
    spread = np.sqrt(
        MODEL_ERROR_COMMON**2 + MODEL_ERROR_LINE**2 + (floor / np.maximum(np.maximum(obs.fault, expected), floor)) ** 2
    )
    line_resid = (np.log(np.maximum(obs.fault, floor)) - np.log(np.maximum(expected, floor))) / spread
    # the bands' residuals whitened by their covariance (correlated errors count once)
    band_resid = (
        np.linalg.solve(np.linalg.cholesky(band_covariance(obs)), obs.bands - grid.bands[g, e])
        if obs.bands.size
        else np.zeros(0)
    )
    resid = np.concatenate([line_resid[strong], band_resid])
    chi2 = float(np.sum(resid**2))
    dof = int(resid.size)
    return {
        "family": family,
        "chi2": chi2,
        "dof": dof,
        "p_value": float(stats.chi2.sf(chi2, dof)) if dof else 1.0,
        "worst_line": int(obs.orders[int(np.argmax(np.abs(line_resid)))]) if line_resid.size else None,
        "gain": math.exp(log_gain),
    }
