"""A turbine's own baseline (model/diagnosis/baseline.py, docs/severity-notes.md § Baselines).

The turbine here is not the ideal gearbox: its pins and teeth are off so that one planet carries 25 % more
than its share (K_γ = 1.25), which puts lines at f_c and 2 f_c into every record. Its baseline records are
taken at four powers about rated, each with its own noise. Every assertion is about what the operator sees.
"""

from __future__ import annotations

import numpy as np
import pytest

from model import Gearbox, ManufacturingErrors, simulate
from model.diagnosis import baseline as bl
from model.diagnosis.analysis import analyze
from model.diagnosis.severity import estimate_severity

FS = 5120.0
SPREAD_125 = ManufacturingErrors(
    pin_tangential_error_m=(0.000242, -0.000726, 0.000484), mesh_error_offset_m=(0.000242, -0.000726, 0.000484)
)
TURBINE = Gearbox(errors=SPREAD_125)
NOMINAL = Gearbox()
BASE_POWERS = (1850.0, 1900.0, 1950.0, 2000.0, 2000.0)


def _noisy(x: np.ndarray, snr_db: float, seed: int) -> np.ndarray:
    return x + np.random.default_rng(seed).normal(size=x.size) * np.sqrt(np.mean(x**2)) / 10 ** (snr_db / 20)


def _result(x: np.ndarray, power_kw: float) -> dict:
    """A stored diagnosis result as the baseline reads it (features and operating point). The operator's
    gearbox is the nominal design: nobody knows the turbine's pin errors."""
    a = analyze(x, FS, NOMINAL, speed_rpm=12.0, power_kw=power_kw)
    return {"features": a.features, "operating_point": {"speed_rpm": 12.0, "power_kw": power_kw}}, a


@pytest.fixture(scope="module")
def turbine():
    """The turbine's records: five healthy ones for its baseline, a later healthy one, one with planet 2 20 %
    loose, and one with planet 1 40 % loose slipped into a baseline period."""
    sims = {p: simulate(TURBINE, power_kw=p, duration_s=30.0).sensor_acceleration for p in sorted(set(BASE_POWERS))}
    base = [_result(_noisy(sims[p], 20.0, 10 + i), p) for i, p in enumerate(BASE_POWERS)]
    later = _result(_noisy(simulate(TURBINE, power_kw=1975.0, duration_s=30.0).sensor_acceleration, 20.0, 30), 1975.0)
    loose20 = _result(
        _noisy(simulate(TURBINE, power_kw=1975.0, faults={2: 20.0}, duration_s=30.0).sensor_acceleration, 20.0, 31),
        1975.0,
    )
    loose40 = _result(
        _noisy(simulate(TURBINE, power_kw=2000.0, faults={1: 40.0}, duration_s=30.0).sensor_acceleration, 20.0, 32),
        2000.0,
    )
    return {"base": base, "later": later, "loose20": loose20, "loose40": loose40}


def _readings(results, prefix="b"):
    return [bl.reading(f"{prefix}{i}", r, 3, 12.0, 2000.0) for i, (r, _) in enumerate(results)]


def _baseline_doc(classes):
    return {"id": "bl_test", "classes": {k: v.to_json() for k, v in classes.items()}}


def test_rated_power_is_one_operating_class():
    """Records at 1990 kW and 2010 kW (a turbine hovering at rated) fall in one class; 10 % below rated speed is
    another class, as is half power."""
    at = lambda s, p: bl.operating_class(s, p, 12.0, 2000.0)  # noqa: E731
    assert at(12.0, 1990.0) == at(12.0, 2010.0) == at(12.1, 1700.0)
    assert at(10.8, 2000.0) != at(12.0, 2000.0)
    assert at(12.0, 1000.0) != at(12.0, 2000.0)


def test_fewer_records_than_a_baseline_needs_are_refused_by_name(turbine):
    readings = _readings(turbine["base"][: bl.MIN_RECORDS - 1])
    with pytest.raises(bl.BaselineRefused) as refused:
        bl.build(readings, 3)
    assert f"at least {bl.MIN_RECORDS}" in refused.value.message
    assert refused.value.diagnosis_ids == [r.diagnosis_id for r in readings]


def test_a_loose_record_in_the_baseline_period_is_named(turbine):
    """Planet 1 40 % loose among the healthy records: the baseline is refused and that record named (only it)."""
    readings = _readings(turbine["base"]) + [bl.reading("intruder", turbine["loose40"][0], 3, 12.0, 2000.0)]
    with pytest.raises(bl.BaselineRefused) as refused:
        bl.build(readings, 3)
    assert refused.value.diagnosis_ids == ["intruder"]


def test_a_later_healthy_record_shows_no_change(turbine, bank_12rpm):
    """Against its own baseline the asymmetric turbine's next healthy record changes by no more than the
    baseline's scatter: not significant, change near 0 %, state normal."""
    classes = bl.build(_readings(turbine["base"]), 3)
    _, analysis = turbine["later"]
    sev = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    assert sev.baseline["covered"] and not sev.baseline["significant"]
    assert sev.baseline["change"]["degree_percent"] <= 5.0
    assert sev.state == "normal"


def test_looseness_on_an_asymmetric_turbine_is_found_by_its_change(turbine, bank_12rpm):
    """Planet 2 20 % loose on the K_γ = 1.25 turbine: a significant change, sized 20 % within 8 points (the
    validation's MAE goal), its interval holding 20 %, and the state follows the change (not normal)."""
    classes = bl.build(_readings(turbine["base"]), 3)
    _, analysis = turbine["loose20"]
    sev = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    change = sev.baseline["change"]
    assert sev.baseline["significant"]
    assert change["degree_percent"] == pytest.approx(20.0, abs=8.0)
    lo, hi = change["interval_percent"]
    assert lo <= 20.0 <= hi
    assert sev.state != "normal"
    assert any("baseline" in sentence for sentence in sev.evidence)


def test_a_change_carries_its_likelihood_of_each_degree(turbine, bank_12rpm):
    """What the asset's condition fuses (Eq. 112): the later healthy record's change is most likely at 0 %; the
    20 % loose one's at a degree within 8 points of 20 %, where 0 % is e⁵ times less likely at least; both on
    the answer's degree grid, the broad model's evidence beside them."""
    classes = bl.build(_readings(turbine["base"]), 3)
    for name, peak in (("later", 0.0), ("loose20", 20.0)):
        _, analysis = turbine[name]
        lk = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes)).baseline["likelihood"]
        grid = np.array(lk["degree_percent"])
        ll = np.array([-np.inf if v is None else v for v in lk["log"]])
        assert grid[0] == 0.0 and grid.size == ll.size and np.all(np.diff(grid) > 0)
        assert max(ll.max(), lk["unexplained_log"]) == 0.0
        assert grid[int(np.argmax(ll))] == pytest.approx(peak, abs=8.0)
        if peak:
            assert ll[0] < ll.max() - 5.0


def test_a_record_identical_to_its_baseline_reads_no_change(turbine, bank_12rpm):
    """A baseline of five copies of one record, and that record again (a test rig replaying one file): its change
    is exactly nothing, where every family's Rice density vanishes. The diagnosis is made, normal, no change, its
    probabilities finite and its likelihood highest at 0 % (the 300-post cluster test failed its diagnoses, and
    then their answers, on this before)."""
    result, analysis = turbine["later"]
    readings = [bl.reading(f"c{i}", result, 3, 12.0, 2000.0) for i in range(5)]
    classes = bl.build(readings, 3)
    sev = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    assert sev.baseline["covered"] and not sev.baseline["significant"]
    assert sev.baseline["change"]["degree_percent"] == 0.0 and sev.state == "normal"
    assert all(np.isfinite(list(sev.exceedance.values()))) and np.all(np.isfinite(sev.baseline["turn_probabilities"]))
    lk = sev.baseline["likelihood"]
    ll = np.array([-np.inf if v is None else v for v in lk["log"]])
    assert ll[0] == ll.max() == 0.0


def test_a_class_the_baseline_does_not_cover_is_said(turbine, bank_12rpm):
    """A record at half power against a baseline of rated-power records: not covered, the reason names the
    classes it covers, and the verdict is the single-record one."""
    classes = bl.build(_readings(turbine["base"]), 3)
    analysis = analyze(
        _noisy(simulate(TURBINE, power_kw=1000.0, duration_s=30.0).sensor_acceleration, 20.0, 40),
        FS,
        NOMINAL,
        speed_rpm=12.0,
        power_kw=1000.0,
    )
    sev = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    assert sev.baseline["covered"] is False
    assert next(iter(classes)) in sev.baseline["reason"]


def test_a_baseline_holding_fewer_bands_than_the_record_is_compared_in_its_own(turbine, bank_12rpm):
    """A baseline period where one transfer-path band was not read (at the noise floor then) has fewer bands
    than a later record: the change is weighed in the bands both hold (this raised a broadcasting error once,
    found by the field validation), and a healthy record still shows no significant change."""
    classes = bl.build(_readings(turbine["base"]), 3)
    doc = _baseline_doc(classes)
    for cls in doc["classes"].values():
        dropped = sorted(cls["bands_mean"])[0]
        del cls["bands_mean"][dropped], cls["bands_scatter"][dropped]
    _, analysis = turbine["later"]
    sev = estimate_severity(analysis, bank_12rpm, baseline=doc)
    assert sev.baseline["covered"] and not sev.baseline["significant"]
    assert sev.state == "normal"


def test_a_noisier_healthy_record_is_not_refused_from_a_baseline(turbine):
    """One healthy record at 8 dB among records at 20 dB (a windier day, a loose cable): its lines scatter by its
    own noise, not because the gearbox changed, so the baseline takes it. Before the record's own noise entered
    the outlier test, a field validation's turbines were refused three times in four for this."""
    x = simulate(TURBINE, power_kw=1975.0, duration_s=30.0).sensor_acceleration
    noisy = _result(_noisy(x, 8.0, 77), 1975.0)
    classes = bl.build(_readings(turbine["base"][:4] + [noisy]), 3)
    assert len(next(iter(classes.values())).diagnosis_ids) == bl.MIN_RECORDS


def test_a_significant_change_does_not_clear_what_the_record_raises(turbine, bank_12rpm, monkeypatch):
    """The state rule with a baseline: when the record has changed beyond the baseline's scatter but the change
    reads as no looseness (as a loose planet's change read as a ripple change did in the field validation), a
    record that alone is watch or alarm stays at least watch, and says why; a change within the scatter still
    clears it (the turbine's fixed asymmetry is what the baseline is for)."""
    from model.diagnosis import severity as severity_module

    classes = bl.build(_readings(turbine["base"]), 3)
    _, analysis = turbine["loose40"]
    assert estimate_severity(analysis, bank_12rpm).state != "normal"
    real = severity_module.compare_with_baseline

    def change_read_as(significant: bool):
        def compare(*args, **kwargs):
            out = real(*args, **kwargs)
            mix = np.zeros_like(out["_grid"])
            mix[0] = 1.0
            out.update(
                significant=significant,
                change={"degree_percent": 0.0, "interval_percent": [0.0, 0.0]},
                looseness_probability=0.0,
                _posterior=mix,
            )
            return out

        return compare

    monkeypatch.setattr(severity_module, "compare_with_baseline", change_read_as(True))
    kept = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    assert kept.state == "watch" and kept.baseline["kept_by_record"]
    assert any("does not clear" in sentence for sentence in kept.evidence)
    monkeypatch.setattr(severity_module, "compare_with_baseline", change_read_as(False))
    cleared = estimate_severity(analysis, bank_12rpm, baseline=_baseline_doc(classes))
    assert cleared.state == "normal" and not cleared.baseline.get("kept_by_record")


RIPPLE_1P = {"p1": 0.04, "p1_phase_rad": 1.0}


def test_a_loose_planet_is_sized_by_its_change_whichever_planet_it_is(bank_12rpm):
    """On a turbine with its own asymmetry (K_γ = 1.25) and a 4 % 1P ripple, planet 1, 2 or 3 loose at 35 %:
    each change is looseness, sized within 10 points of 35 % with an interval holding it. Without a keyphasor
    the record's lines are turned onto the baseline's only to 1/N rev, so the N turns are weighed by their
    evidence: the nearest turn alone read planet 2's change as 9 % [0, 69.5] (a loose planet passed for a
    smaller change of another shape)."""
    powers = sorted(set(BASE_POWERS))
    sims = {
        p: simulate(TURBINE, power_kw=p, duration_s=30.0, torque_ripple=RIPPLE_1P).sensor_acceleration for p in powers
    }
    base = [_result(_noisy(sims[p], 20.0, 10 + i), p) for i, p in enumerate(BASE_POWERS)]
    doc = _baseline_doc(bl.build(_readings(base), 3))
    for planet in (1, 2, 3):
        x = simulate(TURBINE, power_kw=2000.0, faults={planet: 35.0}, duration_s=30.0, torque_ripple=RIPPLE_1P)
        _, analysis = _result(_noisy(x.sensor_acceleration, 20.0, 40 + planet), 2000.0)
        sev = estimate_severity(analysis, bank_12rpm, baseline=doc)
        change = sev.baseline["change"]
        lo, hi = change["interval_percent"]
        assert sev.baseline["looseness_probability"] > 0.9, planet
        assert change["degree_percent"] == pytest.approx(35.0, abs=10.0), planet
        assert lo <= 35.0 <= hi, planet
        assert sev.state != "normal", planet
        assert len(sev.baseline.get("turn_probabilities", [])) == 3
