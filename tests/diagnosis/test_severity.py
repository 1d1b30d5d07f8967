"""Severity and its competing causes, against the session's bank (paper-2mw, 12 rpm, 2000 kW).

Every loose record here is one the bank has not seen: its degrees are off the bank's grid (another planet alone
does not make it new: at constant speed a planet's lines differ from the template planet's only in phase), or
it carries manufacturing errors or ripple the bank does not hold. The healthy gearbox is the bank's own healthy
member, read under noise, and noise-free only where the test is about the numerical floor. Each assertion is
about the verdict a maintenance engineer acts on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from model import Gearbox, ManufacturingErrors, simulate
from model.diagnosis.analysis import analyze
from model.diagnosis.causes import FAMILY_PRIOR, NOISE_READ_FACTOR, observe, posterior, templates_of
from model.diagnosis.severity import WATCH_PROBABILITY, Thresholds, estimate_severity
from model.errors import InputError
from model.signal.lines import CARRIER_ORDERS, lines, noise_floor, read_line, search_width
from model.signal.spectra import window_of

FS = 5120.0
#: K_γ = 1.25: pin and tooth errors spread over the three planets (docs/notes/causes-exploration.md)
SPREAD_125 = ManufacturingErrors(
    pin_tangential_error_m=(0.000242, -0.000726, 0.000484), mesh_error_offset_m=(0.000242, -0.000726, 0.000484)
)
#: K_γ = 1.10: one planet heavy, a single pin 0.9 mm behind
HEAVY_110 = ManufacturingErrors(pin_tangential_error_m=(-0.0008992, 0.0, 0.0))
#: An ordinary healthy gearbox as built: pin and tooth errors on all three planets (0.4 × SPREAD_125: K_γ = 1.10,
#: the three-planet design value that model/diagnosis/causes.py cites), a carrier run-out of 50 µm and planet
#: run-outs of 15–30 µm; driven with 1 % 1P rotor torque ripple (docs/model.md §12).
_SPREAD_110 = tuple(0.4 * e for e in SPREAD_125.pin_tangential_error_m)
ORDINARY = ManufacturingErrors(
    pin_tangential_error_m=_SPREAD_110,
    mesh_error_offset_m=_SPREAD_110,
    carrier_runout_m=5e-5,
    carrier_runout_phase_rad=0.7,
    planet_eccentricity_m=(2e-5, 3e-5, 1.5e-5),
    planet_eccentricity_phase_rad=(0.0, 2.0, 4.0),
)
ORDINARY_RIPPLE = {"p1": 0.01}
#: How probable a healthy record may make looseness: the looseness families hold 0.12 of the prior; measured on
#: twelve 20 dB noise draws, at most 0.06 (ideal gearbox) and 0.105 (the ordinary one). A planet loose enough to
#: be called (≥ 0.5) is far above.
HEALTHY_LOOSENESS_MAX = 0.15


@pytest.fixture(scope="module")
def records():
    """30 s records at 12 rpm, 2000 kW."""
    cases = {
        "healthy": (Gearbox(), {}, None),
        "kg125": (Gearbox(errors=SPREAD_125), {}, None),
        "kg110": (Gearbox(errors=HEAVY_110), {}, None),
        "1p5": (Gearbox(), {}, {"p1": 0.05}),
        "3p5": (Gearbox(), {}, {"p3": 0.05}),
        "loose35_3p5": (Gearbox(), {2: 35.0}, {"p3": 0.05, "p3_phase_rad": 1.0}),
        # 32 %, between the bank's 30 and 40 % members (30 % would be the bank's own member in amplitude)
        "loose32": (Gearbox(), {2: 32.0}, None),
        "loose35": (Gearbox(), {2: 35.0}, None),
        "loose65": (Gearbox(), {2: 65.0}, None),
        "loose85": (Gearbox(), {3: 85.0}, None),
        # every planet at 45 %: the every-planet family's members are at 10, 40 and 70 % (ALL_DEGREES), so 40 % was
        # the bank's own member, not a record it had not seen
        "all45": (Gearbox(), {1: 45.0, 2: 45.0, 3: 45.0}, None),
        "all55_ordinary": (Gearbox(errors=ORDINARY), {1: 55.0, 2: 55.0, 3: 55.0}, ORDINARY_RIPPLE),
    }
    return {
        name: simulate(box, faults=faults, torque_ripple=ripple, duration_s=30.0).sensor_acceleration
        for name, (box, faults, ripple) in cases.items()
    }


def _with_noise(x, snr_db, seed, level=None):
    """White noise at ``snr_db`` below the record's RMS, or of the absolute RMS ``level`` [m/s²]."""
    scale = level if level is not None else np.sqrt(np.mean(x**2)) / 10 ** (snr_db / 20)
    return x + np.random.default_rng(seed).normal(size=x.size) * scale


def _severity(x, bank, **kwargs):
    return estimate_severity(analyze(x, FS, Gearbox(), speed_rpm=12.0), bank, **kwargs)


def _cause(sev, name):
    return next(c for c in sev.causes if c["cause"] == name)


def test_healthy_record_is_healthy_with_a_tight_interval(records, bank_12rpm):
    """A healthy record at 20 dB: the healthy cause, normal, and a 90 % interval of a few per cent at most."""
    sev = _severity(_with_noise(records["healthy"], 20.0, 1), bank_12rpm)
    assert sev.causes[0]["cause"] == "healthy" and sev.causes[0]["probability"] > 0.8
    assert sev.state == "normal" and sev.degree_percent == 0.0
    assert sev.interval_percent[1] <= 5.0
    assert _cause(sev, "looseness")["probability"] < HEALTHY_LOOSENESS_MAX


@pytest.fixture(scope="module")
def ordinary():
    """The ordinary healthy gearbox's 30 s record at 12 rpm, 2000 kW, and its load-sharing factor."""
    result = simulate(Gearbox(errors=ORDINARY), torque_ripple=ORDINARY_RIPPLE, duration_s=30.0)
    return result.sensor_acceleration, result.load_sharing_factor


def test_an_ordinary_healthy_gearbox_is_normal(ordinary, bank_12rpm):
    """A healthy gearbox as built, not the ideal one (K_γ = 1.10 from errors on every planet, run-outs, 1 % 1P
    ripple: none of them a bank member), at 20 dB: normal, degree 0 and looseness improbable, on four noise
    draws. The ideal gearbox's lines are the simulator's numerical floor; these are the lines every real
    gearbox has, which a looseness detector must not mistake."""
    x, k_gamma = ordinary
    assert k_gamma == pytest.approx(1.10, abs=0.02)
    for seed in (21, 22, 23, 24):
        sev = _severity(_with_noise(x, 20.0, seed), bank_12rpm)
        assert sev.state == "normal" and sev.degree_percent == 0.0, seed
        assert _cause(sev, "looseness")["probability"] < HEALTHY_LOOSENESS_MAX, (seed, sev.causes[:2])


@pytest.mark.parametrize("name, k_gamma", [("kg125", 1.25), ("kg110", 1.10)])
def test_load_sharing_asymmetry_is_not_called_loose(records, bank_12rpm, name, k_gamma):
    """A healthy gearbox whose planets share the load unequally: the load-sharing cause, normal, and a K_γ
    interval that holds the true factor (the interval spans one planet light to one heavy)."""
    sev = _severity(_with_noise(records[name], 20.0, 2), bank_12rpm)
    assert sev.state == "normal"
    assert sev.causes[0]["cause"] == "load_sharing" and sev.causes[0]["probability"] > 0.6
    lo, hi = _cause(sev, "load_sharing")["parameter"]["k_gamma_interval"]
    assert lo <= k_gamma <= hi


def test_a_planet_that_may_be_loose_to_watch_level_is_watch(records, bank_12rpm):
    """32 % on planet 2 at 20 dB. One record cannot tell a loose planet from unequal load sharing (their line
    patterns are alike; they differ in size: docs/severity-notes.md § The state), so load sharing may keep much
    of the probability. What must be true of the verdict: it is not normal (a planet 32 % loose is past the watch
    threshold); the looseness cause's own 90 % interval holds the truth, beside its probability; and when the
    mixture's median is below the threshold, the watch is raised by the degree's probability of reaching it
    (≥ 0.3), and the evidence says so."""
    sev = _severity(_with_noise(records["loose32"], 20.0, 1), bank_12rpm)
    assert sev.state in ("watch", "alarm")
    lo, hi = sev.looseness["interval_percent"]
    assert lo <= 32.0 <= hi
    if sev.degree_percent < Thresholds().watch:
        assert sev.raised_by_risk and sev.exceedance["watch"] >= WATCH_PROBABILITY
        assert any("reaches it with probability" in sentence for sentence in sev.evidence)
    assert sev.as_dict()["exceedance"] == sev.exceedance


def test_torque_ripple_is_named_and_sized(records, bank_12rpm):
    """5 % 1P ripple: the torque-ripple cause, its size within 30 %, normal."""
    sev = _severity(_with_noise(records["1p5"], 20.0, 3), bank_12rpm)
    assert sev.causes[0]["cause"] == "torque_ripple" and sev.causes[0]["probability"] > 0.9
    assert _cause(sev, "torque_ripple")["parameter"]["ripple_1p_percent"] == pytest.approx(5.0, rel=0.3)
    assert sev.state == "normal"


def test_3p_ripple_cannot_masquerade_as_looseness(records, bank_12rpm):
    """A three-bladed rotor's main torque harmonic is 3P, which for three planets is N f_c itself (issue #22). A
    ripple common to every planet multiplies the whole mesh vibration by 1 + a₃ cos(2π·3 f_c t): it shifts every
    line by ±3 orders, which maps the healthy orders m N f_c onto themselves, so it makes no line at k f_c,
    k ∤ N, and cannot pass for a loose planet. 5 % 3P on the ideal gearbox: its fault lines stay at the
    simulator's numerical floor (measured 1.5e-4 of the planet-pass line, 6.5e-5 without 3P: the mesh's
    nonlinearity mixes a little), under a tenth of what the mildest asymmetry of the tests makes (K_γ 1.10, one
    planet heavy); the state is normal and looseness improbable; on a planet 35 % loose the
    looseness cause's own degree moves by at most 5 points (the 3P line at N f_c is part of the gain reference
    the planet-pass lines give, by a few per cent)."""
    plain = _severity(_with_noise(records["healthy"], 20.0, 1), bank_12rpm)
    sev = _severity(_with_noise(records["3p5"], 20.0, 1), bank_12rpm)
    assert sev.state == "normal" and _cause(sev, "looseness")["probability"] < HEALTHY_LOOSENESS_MAX
    fault = [observe(analyze(x, FS, Gearbox(), speed_rpm=12.0), 3) for x in (records["3p5"], records["kg110"])]
    ratio = [o.fault.max() / o.path[0] for o in fault]
    assert ratio[0] < 0.1 * ratio[1]
    assert sev.state == plain.state
    loose = _severity(_with_noise(records["loose35"], 20.0, 1), bank_12rpm)
    rippled = _severity(_with_noise(records["loose35_3p5"], 20.0, 1), bank_12rpm)
    assert abs(rippled.looseness["degree_percent"] - loose.looseness["degree_percent"]) <= 5.0
    assert rippled.state != "normal"


def test_every_planet_loose_is_not_called_healthy(records, bank_12rpm):
    """All three planets loose at 45 % (no k f_c lines by symmetry; between the family's members) at 30 dB: the
    transfer-path bands show it."""
    sev = _severity(_with_noise(records["all45"], 30.0, 4), bank_12rpm)
    assert sev.causes[0]["cause"] == "looseness" and sev.causes[0]["probability"] > 0.8
    assert sev.causes[0]["parameter"]["loose_planets"] == "all"
    assert sev.state != "normal"


def test_every_planet_loose_on_a_gearbox_as_built(records, bank_12rpm):
    """Every planet loose at 55 % on the ordinary gearbox (K_γ 1.10 of its own pin and tooth errors, run-outs, 1 %
    1P) at 20 dB: its k f_c lines are the errors', so it must not pass for one or two planets slightly loose (as it
    did while the every-planet family had no load asymmetry of its own). The family's degree is not observable
    (docs/notes/causes-exploration.md), so the interval spans most of the family's 10–70 %, and the verdict is watch,
    not alarm, on a degree the record cannot show."""
    sev = _severity(_with_noise(records["all55_ordinary"], 20.0, 6), bank_12rpm)
    loose = _cause(sev, "looseness")
    assert sev.causes[0]["cause"] == "looseness" and loose["probability"] > 0.8
    assert loose["parameter"]["loose_planets"] == "all"
    lo, hi = loose["parameter"]["interval_percent"]
    assert lo <= 15.0 and hi >= 60.0
    assert sev.state == "watch"


def test_a_noise_free_healthy_record_is_explained(records, bank_12rpm):
    """The ideal healthy record without noise: every fault line sits below the numerical floor. The broad model
    takes such lines as noise, as every family does, so the record is healthy and normal; with the broad model's
    density taken at the floor it was 'unexplained' at P 0.999, and watch (the console's fleet showed it)."""
    sev = _severity(records["healthy"], bank_12rpm)
    assert sev.causes[0]["cause"] == "healthy" and sev.causes[0]["probability"] > 0.9
    assert sev.state == "normal" and sev.quality["level"] == "good"


def test_a_record_no_family_explains_is_a_poor_fit_not_a_fault(records, bank_12rpm):
    """The healthy record, its envelope modulated at 5 and 7 f_c only (30 %), at 25 dB: strong k f_c lines in a
    pattern no cause of the bank makes (load sharing and looseness fall off from k = 1, 2; ripple sits at
    3m ± 1 around its f_c). The answer is ``unexplained``, which is a statement about the model: the quality says
    ``poor_fit`` (uncertain) and the evidence says why, and the state is the one the modelled causes give alone
    (the verdict of the same posterior without the broad model), not a watch raised by the poor fit (issue #22:
    a textbook healthy signal read watch at P(unexplained) 1.00). The same record unmodulated is normal and good."""
    x = records["healthy"]
    t = np.arange(x.size) / FS
    f_c = 12.0 / 60.0
    odd = x * (1.0 + 0.3 * np.cos(2 * np.pi * 5 * f_c * t) + 0.3 * np.cos(2 * np.pi * 7 * f_c * t + 1.0))
    noisy = _with_noise(odd, 25.0, 7)
    sev = _severity(noisy, bank_12rpm)
    assert sev.causes[0]["cause"] == "unexplained" and sev.causes[0]["probability"] >= 0.5
    assert sev.quality["level"] == "uncertain"
    assert [r["code"] for r in sev.quality["reasons"]] == ["poor_fit"]
    assert any("statement about the model" in sentence for sentence in sev.evidence)
    # the state without the broad model: the modelled causes' own verdict
    obs = observe(analyze(noisy, FS, Gearbox(), speed_rpm=12.0), 3)
    modelled = {k: v for k, v in FAMILY_PRIOR.items() if k != "unexplained"}
    alone = posterior(obs, [(2000.0, templates_of(bank_12rpm, obs))], priors=modelled)
    grid, mix = alone.degree_grid, alone.degree_posterior
    median = float(grid[np.searchsorted(np.cumsum(mix), 0.5)])
    expected = Thresholds().state(median)
    if expected == "normal" and mix[grid >= 20.0].sum() >= WATCH_PROBABILITY:
        expected = "watch"
    assert sev.state == expected
    assert abs(sev.degree_percent - median) <= 0.5
    plain = _severity(_with_noise(x, 25.0, 7), bank_12rpm)
    assert plain.state == "normal" and plain.quality["level"] == "good"
    assert plain.interval_percent[1] <= 5.0


def test_beyond_loss_of_contact_is_said(records, bank_12rpm):
    """85 % on planet 3 (beyond the bank's last degree): looseness, alarm, and the degree reported as beyond the
    loss of bore contact with an interval that reaches 100 %."""
    sev = _severity(_with_noise(records["loose85"], 25.0, 5), bank_12rpm)
    assert sev.causes[0]["cause"] == "looseness"
    assert sev.state == "alarm" and sev.beyond_loss_of_contact
    assert sev.interval_percent[1] == 100.0
    assert any("beyond loss of contact" in sentence for sentence in sev.evidence)


def _log_tilt(x, factor, band_hz=(10.0, 2000.0)):
    """x heard through a smooth transfer path: a zero-phase gain that rises (or falls) linearly in log frequency
    from 1 at the band's lower edge to ``factor`` at its upper edge, flat outside."""
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(x.size, 1.0 / FS)
    lo, hi = band_hz
    position = np.clip(np.log(np.maximum(f, lo) / lo) / math.log(hi / lo), 0.0, 1.0)
    return np.fft.irfft(spectrum * factor**position, n=x.size)


#: A first-order shelving path, flat below 200 Hz and 10× (+20 dB) above 2 kHz: it tips the mesh-band
#: resonances (400–800 Hz) against the low mesh harmonics by ×2–×4, far more than a sensor mount does.
_SHELF = signal.bilinear([1 / (2 * np.pi * 200), 1], [1 / (2 * np.pi * 2000), 1], fs=FS)

#: Path changes and how far each may move the looseness degree [percentage points] and probability. A gain, or a
#: smooth tilt by a factor of 2 across 10 Hz–2 kHz (a mount or cable that favours one end of the band), is what
#: the features cancel by construction (the fault lines are read against the planet-pass lines, the bands as
#: ratios of neighbours): 3 points, three times the largest shift measured (1 point on the 35 % and 65 %
#: records, two noise seeds each; the degree grid is 0.5 point), and 0.2 of probability. The shelf tips the mesh
#: bands the every-planet and load-sharing families read against each other, which nothing cancels: 10 points
#: and 0.25 of probability (measured on 2026-12-24: 2.0 and 4.5 points, 0.11 and 0.21 on the 35 % and 65 %
#: records; earlier estimators up to 7.5 points and 0.20), and beyond that what the
#: answer claims: the degree it reads lies within the reference's own 90 % interval and the reference's within
#: its, and a decided looseness stays the more probable side of 0.5.
_PATHS = {
    "gain 0.3": (lambda x: 0.3 * x, 3.0, 0.2),
    "tilt x2": (lambda x: _log_tilt(x, 2.0), 3.0, 0.2),
    "tilt x1/2": (lambda x: _log_tilt(x, 0.5), 3.0, 0.2),
    "gain 0.3, tilt x2": (lambda x: 0.3 * _log_tilt(x, 2.0), 3.0, 0.2),
    "shelf +20 dB": (lambda x: signal.lfilter(*_SHELF, x), 10.0, 0.25),
}


@pytest.mark.parametrize("name", ["loose35", "loose65"])
def test_gain_and_a_tilted_path_do_not_move_the_verdict(records, bank_12rpm, name):
    """The same vibration heard through another sensor gain or transfer path, with the sensor's own noise added
    after the path at one absolute level (30 dB below the unit-gain record: the gain of 0.3 puts its SNR at
    19.5 dB, so the scale does not cancel): the looseness probability and its degree move by less than each
    path's tolerances in _PATHS (the shelf also: each degree within the other's 90 % interval), and the state stays the
    reference's whenever the reference decided it (the shelf: one step lower at most, never normal).

    The state is the threshold class of the degree posterior's median, which jumps when the looseness
    probability crosses 0.5 (a competing cause puts its mass at 0 %). So it is an invariant only when the
    reference's probability lies further than the tolerated 0.2 from 0.5: on the 65 % record (0.93, alarm), not
    on the 35 % one (0.44, decided by the noise draw: a tilt ×2 gives 0.53 and watch).
    """
    x = records[name]
    sensor_noise = np.sqrt(np.mean(x**2)) / 10 ** (30.0 / 20)

    def heard(y):
        return y + np.random.default_rng(6).normal(size=y.size) * sensor_noise

    reference = _severity(heard(x), bank_12rpm)
    p_ref = _cause(reference, "looseness")["probability"]
    degree_ref = _cause(reference, "looseness")["parameter"]["degree_percent"]
    decided = abs(p_ref - 0.5) > 0.2
    if name == "loose65":
        assert decided and reference.state == "alarm", (p_ref, reference.state)  # so the state is checked
    order = ("normal", "watch", "alarm")
    interval_ref = _cause(reference, "looseness")["parameter"]["interval_percent"]
    for path, (through, tolerance, p_tolerance) in _PATHS.items():
        sev = _severity(heard(through(x)), bank_12rpm)
        loose = _cause(sev, "looseness")
        degree = loose["parameter"]["degree_percent"]
        assert abs(loose["probability"] - p_ref) < p_tolerance, (path, loose["probability"], p_ref)
        assert degree == pytest.approx(degree_ref, abs=tolerance), path
        if path.startswith("shelf"):  # and within each other's stated uncertainty; a state one step lower at most
            lo, hi = loose["parameter"]["interval_percent"]
            assert interval_ref[0] <= degree <= interval_ref[1] and lo <= degree_ref <= hi, (path, degree, degree_ref)
            if decided:
                assert (loose["probability"] > 0.5) == (p_ref > 0.5), (path, loose["probability"], p_ref)
                assert 0 <= order.index(reference.state) - order.index(sev.state) <= 1, (path, sev.state)
                assert sev.state != "normal", path
            continue
        if decided:
            assert sev.state == reference.state, (path, sev.state, reference.state)
            assert sev.degree_percent == pytest.approx(reference.degree_percent, abs=tolerance), path


def test_thresholds_are_configurable(records, bank_12rpm):
    x = _with_noise(records["loose85"], 30.0, 7)
    default = _severity(x, bank_12rpm)
    assert default.state == "alarm"
    assert _severity(x, bank_12rpm, thresholds=Thresholds(watch=90.0, alarm=99.0)).state == "normal"
    with pytest.raises(InputError):
        Thresholds(watch=60.0, alarm=50.0).validate()


def test_a_record_without_planetary_lines_is_refused(bank_12rpm):
    noise = np.random.default_rng(8).normal(size=int(30 * FS))
    with pytest.raises(InputError, match="planet-pass line"):
        _severity(noise, bank_12rpm)


def _noise_read_factor_expected(reads_per_order=6000, seed=2024):
    """RMS of a noise-only line read over the mean Rayleigh scale the floor reports, from the statistics of the
    window's bins alone: NOISE_READ_FACTOR's definition (the severity turns a floor σ̂ into the expected noise
    read as NOISE_READ_FACTOR σ̂), without the analysis chain that the constant serves.

    White noise under the periodic Hann window w = ½ − ½ cos(2πn/N) has DFT bins X_k = ½ Y_k − ¼ (Y_{k−1} +
    Y_{k+1}), Y_k independent circular Gaussian (unit variance per component; Y_0 = 0, the mean removed): every
    |X_k| is Rayleigh with σ² = ¼ + 1/16 + 1/16 = 3/8, neighbours correlated by −2/3 and 1/6. The line reader
    takes the largest of 2s + 1 correlated bins and divides by the Hann response at the Grandke offset; the
    expectation of that over the joint law has no closed form, so it is integrated by Monte Carlo with a fixed
    seed: the reads and floors of the carrier orders 1..10 at the analysis' resolution (30 s, f_c = 0.2 Hz: 6 bins
    per f_c), with the reader's search width of that spacing. 60 000 reads give the RMS to ±0.25 %.
    """
    rng = np.random.default_rng(seed)
    df, f_c, n_bins = 1.0 / 30.0, 0.2, 160
    freqs = np.arange(n_bins) * df
    y = rng.normal(size=(reads_per_order, n_bins + 1)) + 1j * rng.normal(size=(reads_per_order, n_bins + 1))
    y[:, 0] = 0.0
    bins = np.zeros((reads_per_order, n_bins))
    bins[:, 1:] = np.abs(0.5 * y[:, 1:n_bins] - 0.25 * y[:, : n_bins - 1] - 0.25 * y[:, 2:])
    search = search_width(freqs, f_c)
    reads, floors = [], []
    for spectrum in bins:
        for k in range(1, CARRIER_ORDERS + 1):
            reads.append(read_line(freqs, spectrum, k * f_c, search)[1])
            floors.append(noise_floor(freqs, spectrum, k * f_c, f_c))
    sigma = math.sqrt(3.0 / 8.0)
    return float(np.sqrt(np.mean(np.square(reads))) / np.mean(floors)), float(np.mean(floors) / sigma)


def test_noise_read_factor_of_the_line_reader():
    """NOISE_READ_FACTOR against the read a line gets on white noise, derived from the window's bin statistics
    (:func:`_noise_read_factor_expected`), to 2 %; and the analysis chain's own envelope noise (white-noise records
    it has never seen) reads as that derivation says, to 4 %.

    2 %: the derivation scatters by 0.25 % between seeds (2.210 ± 0.006 over eight), and the envelope noise of
    real records is nearly white and Gaussian (over ten seeds the chain's factor averaged 2.213 ± 0.007), so the
    constant may differ by its rounding and the envelope's slight slope (its level rises ~3 % in power from 0.1 to
    20 Hz); a constant for another search width (±1 bin: 1.99, −10 %; ±3 bins: 2.35, +6.6 %), or one that counts
    the floor's own scatter in (the RMS of read/σ̂: +4.5 %), fails. 4 % for the chain: its 4000 reads of 40
    records scatter by 1 % between seeds (measured over ten), so 4 % is four standard deviations.
    """
    expected, floor_bias = _noise_read_factor_expected()
    # premises of the derivation: the project's window is the periodic Hann, and its median floor nearly unbiased
    n = np.arange(64)
    np.testing.assert_allclose(window_of("hann", 64), 0.5 - 0.5 * np.cos(2 * np.pi * n / 64), atol=1e-15)
    assert floor_bias == pytest.approx(1.0, abs=0.02)
    assert NOISE_READ_FACTOR == pytest.approx(expected, rel=0.02)
    # the chain: orders 1..100 of each record's envelope, read and floored as the severity reads its lines
    rng = np.random.default_rng(11)
    reads, floors = [], []
    for _ in range(40):
        a = analyze(rng.normal(size=int(30 * FS)), FS, Gearbox(), speed_rpm=12.0)
        freqs, env = a.envelope
        f_c = a.operating_point["carrier_hz"]
        for line in lines(freqs, env, range(1, 101), f_c):
            reads.append(line["amplitude"])
            floors.append(noise_floor(freqs, env, line["order"] * f_c, f_c))
    assert np.sqrt(np.mean(np.square(reads))) / np.mean(floors) == pytest.approx(expected, rel=0.04)


def test_noise_alone_is_not_read_as_a_fault(records, bank_12rpm):
    """A healthy gearbox under heavy noise (10 dB): the fault-line reads are noise, and the noise model must
    say so. 12 noise draws: the healthy cause is the most probable and the state normal in every one."""
    for seed in range(12):
        sev = _severity(_with_noise(records["healthy"], 10.0, 100 + seed), bank_12rpm)
        assert sev.state == "normal", seed
        assert sev.causes[0]["cause"] == "healthy", (seed, sev.causes[:2])


@pytest.mark.parametrize("planet", [2, 3])
def test_keyphasor_tells_which_planet(planet, bank_12rpm):
    """With a tacho pulse at planet 1's passing, the angle profile names the planet that stands out (the loose
    one); without, it cannot."""
    result = simulate("paper-2mw", faults={planet: 60.0}, duration_s=30.0)
    angle = (result.carrier_angle_at_start_rad + 2 * math.pi * 0.2 * result.time_s - math.pi / 2) / (2 * math.pi)
    tacho = (np.mod(angle, 1.0) < 0.03).astype(float)
    x = _with_noise(result.sensor_acceleration, 20.0, planet)
    sev = estimate_severity(analyze(x, FS, Gearbox(), tacho=tacho), bank_12rpm)
    assert sev.planet["observable"] and sev.planet["planets"] == [planet]
    assert sev.planet["margin"] > 0.5
    assert any(f"planet {planet}" in sentence for sentence in sev.evidence)
    blind = _severity(x, bank_12rpm)
    assert blind.planet["observable"] is False and blind.planet["planets"] is None
