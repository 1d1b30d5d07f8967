"""Load sharing follows the torque the way fixed errors make it (docs/model.md Eq. 117).

Pin and tooth errors are fixed at assembly; the mesh deflections they are measured against grow with the torque.
So one gearbox shares a light torque worse than a heavy one: K_γ falls towards 1 as the torque rises (Bodas &
Kahraman 2004; Singh 2005; Guo & Keller, NREL GRC). The load-sharing cause is parameterised by the gearbox's load
asymmetry at rated torque, its prior is set there, and a record at a light torque is weighed against what that
gearbox shows at its own torque.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model import Gearbox, ManufacturingErrors, simulate
from model.diagnosis.analysis import analyze
from model.diagnosis.causes import UNLOADED_ASYMMETRY, asymmetry_at_torque, torque_ratio
from model.diagnosis.chain import template_duration
from model.diagnosis.severity import estimate_severity
from model.diagnosis.templates import TemplateCache, _load_asymmetry, build_bank
from model.physics.assembly import assemble
from model.physics.equilibrium import solve_static
from model.physics.parameters import OperatingPoint

FS = 5120.0
#: Planet 1 light: planets 2 and 3 each 0.9 mm behind on their pins and 0.45 mm on their teeth (Eqs. 100, 102).
#: At rated torque K_γ = 1.08, an ordinary gearbox (the three-planet design value is 1.10); at a quarter of it 1.31.
LIGHT_PLANET = ManufacturingErrors(
    pin_tangential_error_m=(0.0, -9e-4, -9e-4), mesh_error_offset_m=(0.0, -4.5e-4, -4.5e-4)
)
QUARTER_KW = 500.0


def _static_asymmetry(box: Gearbox, speed_rpm: float, power_kw: float) -> tuple[float, float]:
    """|S| (Eq. 106) and K_γ (Eq. 105) of the static ring-mesh forces at an operating point."""
    n = box.gears.planets
    ring = solve_static(assemble(box, OperatingPoint(speed_rpm, power_kw * 1e3), {})).mesh_forces[n:]
    return _load_asymmetry(ring), float(ring.max() / ring.mean())


#: a second gearbox whose statics differ: a sun support four times stiffer (less floating) shares the same errors
#: worse (|S| 0.26 against 0.23 at rated torque); planet mass, say, would not enter the statics at all
STIFF_SUN = dataclasses.replace(
    Gearbox(), sun=dataclasses.replace(Gearbox().sun, support_stiffness=4 * Gearbox().sun.support_stiffness)
)


@pytest.mark.parametrize("box", [Gearbox(), STIFF_SUN], ids=["paper-2mw", "stiff-sun"])
@pytest.mark.parametrize("speed_rpm", [12.0, 8.3871])
def test_a_fixed_error_pattern_shares_the_load_as_one_over_the_torque(box, speed_rpm):
    """Eq. 117 against the statics: one error pattern at 25-100 % of rated power has |S| = S_r T_rated / T within
    1 % (the static problem is linear in the errors over the torque; its mesh stiffness is the mean one), on two
    gearboxes and at two speeds, and K_γ falls towards 1 as the torque rises."""
    box = dataclasses.replace(box, errors=LIGHT_PLANET).validate()
    rated, _ = _static_asymmetry(box, box.rated_speed_rpm, box.rated_power_w / 1e3)
    nominal, _ = _static_asymmetry(dataclasses.replace(Gearbox(), errors=LIGHT_PLANET), 12.0, 2000.0)
    assert box.sun == Gearbox().sun or abs(rated / nominal - 1) > 0.05  # the second gearbox's statics differ
    k_gammas = []
    for fraction in (0.25, 0.5, 0.75, 1.0):
        power_kw = fraction * box.rated_power_w / 1e3
        measured, k_gamma = _static_asymmetry(box, speed_rpm, power_kw)
        predicted = float(asymmetry_at_torque(np.array(rated), torque_ratio(box, speed_rpm, power_kw)))
        assert measured == pytest.approx(predicted, rel=0.01), (fraction, measured, predicted)
        k_gammas.append(k_gamma)
    assert all(a > b for a, b in zip(k_gammas, k_gammas[1:], strict=False)), k_gammas


def test_no_torque_asks_more_asymmetry_than_an_unloaded_planet():
    """At a torque too light for the errors, the pattern unloads a planet: |S| stops where a light planet of N
    carries nothing, N/(N−1) (3/2 for three), whatever S_r T_rated / T would ask; and a torque needs a power."""
    values = asymmetry_at_torque(np.array([0.1, 0.3, 0.6]), 0.1)
    assert values.tolist() == pytest.approx([1.0, UNLOADED_ASYMMETRY, UNLOADED_ASYMMETRY])
    assert UNLOADED_ASYMMETRY == pytest.approx(abs(-1.0 + 0.5 * (np.exp(2j * np.pi / 3) + np.exp(4j * np.pi / 3))))
    assert asymmetry_at_torque(np.array([0.6]), 0.1, planets=4).tolist() == pytest.approx([4 / 3])
    assert torque_ratio(Gearbox(), 12.0, 500.0) == pytest.approx(0.25)
    assert torque_ratio(Gearbox(), 6.0, 1000.0) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        torque_ratio(Gearbox(), 12.0, 0.0)


def test_without_the_power_the_asymmetry_at_the_records_torque_pools_the_powers():
    """Power not told: each power's S_r posterior is read at its own torque. All mass at one power gives that
    power's |S|, as a told power would; mass split between two gives an interval that holds both."""
    from types import SimpleNamespace

    from model.diagnosis.severity import _asymmetry_at_record_torque

    rated = np.geomspace(0.045, 1.5, 36)
    at = int(np.argmin(np.abs(rated - 0.2)))
    one = np.zeros((2, rated.size))
    one[1, at] = 1.0
    post = SimpleNamespace(torque_ratio=np.array([1.0, 0.5]))
    median, lo, hi, ratio = _asymmetry_at_record_torque(
        post, SimpleNamespace(parameter=rated, by_power=one), 3, (0, 0, 0)
    )
    assert ratio == 0.5 and median == pytest.approx(2 * rated[at], rel=0.04) and lo <= median <= hi
    split = np.zeros((2, rated.size))
    split[0, at], split[1, at] = 0.5, 0.5
    median, lo, hi, _ = _asymmetry_at_record_torque(
        post, SimpleNamespace(parameter=rated, by_power=split), 3, (0, 0, 0)
    )
    assert lo <= rated[at] * 1.04 and hi >= 2 * rated[at] / 1.04, (lo, hi)


@pytest.fixture(scope="module")
def quarter_torque(tmp_path_factory):
    """The light-planet gearbox's 30 s record at 12 rpm and a quarter of rated power, with the bank there."""
    bank = build_bank(
        "paper-2mw",
        12.0,
        QUARTER_KW,
        fs_hz=FS,
        duration_s=template_duration(12.0),
        cache=TemplateCache(tmp_path_factory.mktemp("templates")),
    )
    result = simulate(Gearbox(errors=LIGHT_PLANET), power_kw=QUARTER_KW, duration_s=30.0)
    return bank, result


@pytest.mark.slow
def test_a_gearbox_that_shares_well_at_rated_torque_is_not_loose_at_a_quarter_of_it(quarter_torque):
    """An ordinary gearbox at a quarter of rated torque shares as K_γ 1.31, which at rated torque would be a
    gearbox of two standard deviations. Its record is load sharing, not looseness, on three 20 dB noise draws:
    normal, load sharing the first cause, P(looseness) below 0.2 (the estimator that weighed every torque with
    the rated prior gave 0.31-0.61 and called one draw looseness). The K_γ it reports at rated torque holds the
    gearbox's own, from the statics at rated torque, and the one at the record's torque holds the record's; the
    evidence says both."""
    bank, result = quarter_torque
    box = dataclasses.replace(Gearbox(), errors=LIGHT_PLANET).validate()
    _, k_gamma_rated = _static_asymmetry(box, 12.0, 2000.0)
    assert result.static_load_sharing_factor == pytest.approx(1.31, abs=0.01)
    assert k_gamma_rated == pytest.approx(1.08, abs=0.01)
    x = result.sensor_acceleration
    for seed in (1, 2, 3):
        noisy = x + np.random.default_rng(seed).normal(size=x.size) * np.sqrt(np.mean(x**2)) / 10.0
        sev = estimate_severity(analyze(noisy, FS, Gearbox(), speed_rpm=12.0, power_kw=QUARTER_KW), bank)
        causes = {c["cause"]: c for c in sev.causes}
        assert sev.state == "normal", seed
        assert sev.causes[0]["cause"] == "load_sharing", (seed, sev.causes[:2])
        assert causes["looseness"]["probability"] < 0.2, (seed, causes["looseness"]["probability"])
        parameter = causes["load_sharing"]["parameter"]
        assert parameter["torque_ratio"] == pytest.approx(0.25)
        lo, hi = parameter["k_gamma_at_rated_torque_interval"]
        assert lo <= k_gamma_rated <= hi, (seed, parameter)
        lo, hi = parameter["k_gamma_interval"]
        assert lo <= result.static_load_sharing_factor <= hi, (seed, parameter)
        said = next(e for e in sev.evidence if e.startswith("Read as unequal load sharing"))
        assert "at 25 % of rated torque" in said and "at rated torque" in said, said


# ---------------------------------------------------------------- a told power is a measurement (Eq. 118)
def _torque(offset: float, sigma: float):
    """A record's torque against its templates' of this offset and σ (the ratios do not enter the prior's shift)."""
    from model.diagnosis.causes import RecordTorque

    return RecordTorque(offset=offset, sigma=sigma, record_ratio=1.0, templates_ratio=1.0)


def test_an_exact_torque_leaves_the_asymmetry_prior_as_it_was():
    """Eq. 118 at μ = σ = 0 is the identity: no change of prior, one node of probability 1 at S_r itself."""
    from model.diagnosis.causes import rated_asymmetry_nodes, torque_prior_shift

    rated = np.geomspace(0.045, 1.5, 36)
    assert np.array_equal(torque_prior_shift(rated, _torque(0.0, 0.0)), np.zeros(rated.size))
    values, given = rated_asymmetry_nodes(rated, _torque(0.0, 0.0))
    assert np.array_equal(values[:, 0], rated) and np.array_equal(given, np.ones((rated.size, 1)))


def test_an_uncertain_torque_moves_the_prior_as_the_half_normal_over_the_torque_says():
    """Eq. 118 against a direct integral: the prior mass of a point whose lines are |S| = S_r / ρ_t, when the
    record's ln ρ is ln ρ_t + N(μ, σ²), is ∫ h(S_r e^u) e^u φ(u) du; against h(S_r), to 1e-4 in log (21
    Gauss–Hermite nodes against a fine trapezoid grid). A record told at more torque than its templates' (μ > 0)
    makes the large asymmetries less likely."""
    from model.diagnosis.causes import ASYMMETRY_PRIOR_SCALE, torque_prior_shift

    rated = np.array([0.05, 0.2, 0.5, 1.0])
    for mu, sigma in ((0.0, 0.2), (0.15, 0.1), (-0.3, 0.4)):
        u = np.linspace(mu - 9 * sigma, mu + 9 * sigma, 20001)
        phi = np.exp(-0.5 * ((u - mu) / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi))
        h = lambda s: np.exp(-0.5 * (s / ASYMMETRY_PRIOR_SCALE) ** 2)  # noqa: E731
        direct = [np.log(np.trapezoid(h(s * np.exp(u)) * np.exp(u) * phi, u) / h(s)) for s in rated]
        assert torque_prior_shift(rated, _torque(mu, sigma)) == pytest.approx(direct, abs=1e-4), (mu, sigma)
    shift = torque_prior_shift(rated, _torque(0.2, 0.0))
    assert np.all(np.diff(shift) < 0)


def test_the_rated_asymmetry_of_an_uncertain_torque_spreads_over_it():
    """The rated-torque S_r of a posterior that is all at one template point: exact torque, that point; an
    offset μ, the point × e^μ; an uncertainty σ = 0.2, an interval about as wide as ±1.645 σ in ln S_r, holding
    the exact torque's value."""
    from model.diagnosis.severity import _rated_asymmetry

    rated = np.geomspace(0.045, 1.5, 36)
    at = int(np.argmin(np.abs(rated - 0.3)))
    weights = np.zeros(rated.size)
    weights[at] = 1.0
    median, lo, hi = _rated_asymmetry(rated, weights, _torque(np.log(1.2), 0.0))
    assert median == pytest.approx(1.2 * rated[at], rel=0.03) and lo == pytest.approx(hi, rel=0.03)
    median, lo, hi = _rated_asymmetry(rated, weights, _torque(0.0, 0.2))
    assert lo < rated[at] < hi
    assert np.log(hi / lo) == pytest.approx(2 * 1.645 * 0.2, rel=0.35), (lo, hi)


@pytest.fixture(scope="module")
def light_planet_at_1800_kw():
    """The light-planet gearbox's 30 s record at 12 rpm and 1800 kW, with 20 dB noise."""
    result = simulate(Gearbox(errors=LIGHT_PLANET), power_kw=1800.0, duration_s=30.0)
    x = result.sensor_acceleration
    return x + np.random.default_rng(4).normal(size=x.size) * np.sqrt(np.mean(x**2)) / 10.0


def test_a_told_power_between_the_banks_is_read_at_its_own_torque(bank_12rpm, light_planet_at_1800_kw):
    """A record told at 1800 kW and read against the 2000 kW bank (the nearest the cache holds): its load
    sharing reports the torque of its told power (0.9 of rated, not the bank's 1.0) and an S_r at rated torque
    that carries the power's uncertainty (wider than the same record's with the power exact at the bank's)."""
    from model.diagnosis.chain import power_uncertainty

    told = analyze(light_planet_at_1800_kw, FS, Gearbox(), speed_rpm=12.0, power_kw=1800.0)
    told.operating_point["power_uncertainty_kw"] = power_uncertainty(Gearbox(), 1800.0, None)
    assert told.operating_point["power_uncertainty_kw"] == pytest.approx(100.0)  # 5 % of rated
    at_bank = analyze(light_planet_at_1800_kw, FS, Gearbox(), speed_rpm=12.0, power_kw=2000.0)
    at_bank.operating_point["power_uncertainty_kw"] = 0.0  # exact, and at the bank's power
    read = {}
    for name, analysis in (("told", told), ("at_bank", at_bank)):
        sev = estimate_severity(analysis, bank_12rpm)
        read[name] = next(c for c in sev.causes if c["cause"] == "load_sharing")["parameter"]
    assert read["told"]["torque_ratio"] == pytest.approx(0.9, abs=1e-3)
    assert read["at_bank"]["torque_ratio"] == pytest.approx(1.0)
    (lo_t, hi_t), (lo_b, hi_b) = (read[k]["load_asymmetry_at_rated_torque_interval"] for k in ("told", "at_bank"))
    assert np.log(hi_t / lo_t) > np.log(hi_b / lo_b), read
    # the same lines: the asymmetry at the record's own torque does not depend on what was told of it
    assert read["told"]["load_asymmetry"] == pytest.approx(read["at_bank"]["load_asymmetry"], rel=0.05)


def test_a_negative_power_uncertainty_is_refused_by_name():
    from model.diagnosis.chain import power_uncertainty
    from model.errors import InputError

    with pytest.raises(InputError) as refused:
        power_uncertainty(Gearbox(), 1000.0, -5.0)
    assert refused.value.field == "power_uncertainty_kw"
    assert power_uncertainty(Gearbox(), None, 50.0) is None
    assert power_uncertainty(Gearbox(), 1000.0, 0.0) == 0.0


def test_a_blend_of_banks_reports_the_told_powers_torque(bank_12rpm, light_planet_at_1800_kw):
    """Two banks blended half and half about a told 1500 kW (2000 kW and one standing for 1000 kW): the
    templates' torque is their weighted one, 0.75 of rated, so the record is read at no offset, and the cause
    reports 0.75, the told power's torque, not the first bank's 1.0."""
    at_1000 = dataclasses.replace(bank_12rpm, power_kw=1000.0)
    analysis = analyze(light_planet_at_1800_kw, FS, Gearbox(), speed_rpm=12.0, power_kw=1500.0)
    sev = estimate_severity(analysis, [(1500.0, [(bank_12rpm, 0.5), (at_1000, 0.5)])])
    parameter = next(c for c in sev.causes if c["cause"] == "load_sharing")["parameter"]
    assert parameter["torque_ratio"] == pytest.approx(0.75, abs=1e-6)
    assert sev.posterior is not None and sev.posterior.torque is not None and sev.posterior.torque.offset == 0.0
    # and the default uncertainty (none was told): 5 % of rated over 1500 kW
    assert sev.posterior.torque.sigma == pytest.approx(100.0 / 1500.0)


def test_a_power_told_as_no_better_than_itself_is_weighed_at_the_widest_torque_prior(bank_12rpm):
    """σ = σ_P / P is capped at MAX_TORQUE_LOG_SIGMA: 100 ± 400 kW weighs as ± 100 %."""
    from types import SimpleNamespace

    from model.diagnosis.severity import MAX_TORQUE_LOG_SIGMA, record_torque

    analysis = SimpleNamespace(operating_point={"power_kw": 100.0, "speed_rpm": 12.0, "power_uncertainty_kw": 400.0})
    told = record_torque(analysis, [(100.0, [(bank_12rpm, 1.0)])])
    assert told is not None and told.sigma == MAX_TORQUE_LOG_SIGMA == 1.0
    assert told.record_ratio == pytest.approx(0.05) and told.templates_ratio == pytest.approx(1.0)
    assert told.offset == pytest.approx(np.log(0.05))
    assert record_torque(SimpleNamespace(operating_point={"power_kw": None, "speed_rpm": 12.0}), []) is None
