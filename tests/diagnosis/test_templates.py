"""Template banks: keys, on-disk cache, atomic writes, reuse across nearby operating points."""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np
import pytest

import model.diagnosis.templates as T
from model import Gearbox, simulate
from model.diagnosis.analysis import analyze
from model.diagnosis.templates import (
    TemplateCache,
    bank_key,
    build_bank,
    normalise_operating_point,
)
from model.errors import InputError

FAST = dict(fs_hz=5120.0, duration_s=10.0, degrees=(0.0, 40.0, 80.0))  # 30 rpm: 10 s = 5 carrier turns


def test_bank_key_depends_on_everything_that_determines_the_bank(monkeypatch):
    box = Gearbox()
    base = bank_key(box, 12.0, 2000.0, 5120.0, 30.0, (0, 10))
    assert base == bank_key(Gearbox(), 12.0, 2000.0, 5120.0, 30.0, (0, 10))
    variants = [
        bank_key(box, 12.1, 2000.0, 5120.0, 30.0, (0, 10)),
        bank_key(box, 12.0, 1900.0, 5120.0, 30.0, (0, 10)),
        bank_key(box, 12.0, 2000.0, 4096.0, 30.0, (0, 10)),
        bank_key(box, 12.0, 2000.0, 5120.0, 20.0, (0, 10)),
        bank_key(box, 12.0, 2000.0, 5120.0, 30.0, (0, 20)),
        bank_key(dataclasses.replace(box, planet_mass=2600.0), 12.0, 2000.0, 5120.0, 30.0, (0, 10)),
    ]
    monkeypatch.setattr(T, "MODEL_VERSION", "test-version")
    variants.append(bank_key(box, 12.0, 2000.0, 5120.0, 30.0, (0, 10)))
    assert len(set(variants)) == len(variants) and base not in variants


def test_build_caches_atomically_and_reads_back(tmp_path):
    cache = TemplateCache(tmp_path)
    progress = []
    started = time.perf_counter()
    bank = build_bank("paper-2mw", 30.0, 2000.0, cache=cache, progress=progress.append, **FAST)
    cold = time.perf_counter() - started
    members = T.BankSpec.make("paper-2mw", 30.0, 2000.0, degrees=FAST["degrees"]).members()
    assert progress[-1] == pytest.approx(1.0) and len(progress) == len(members)
    files = list(tmp_path.iterdir())
    assert [f.name for f in files] == [f"{bank.key}.json"], "no temporary file may be left behind"
    doc = json.loads(files[0].read_text())  # strict JSON: no NaN
    assert doc["key"] == bank.key and [m["name"] for m in doc["members"]] == [m.name for m in members]
    assert all(sorted(m["by_eta"], key=float) == [f"{e:g}" for e in T.ETA_GRID] for m in doc["members"])
    started = time.perf_counter()
    again = build_bank("paper-2mw", 30.0, 2000.0, cache=TemplateCache(tmp_path), **FAST)
    assert time.perf_counter() - started < 0.2 * cold  # a cache read, not a rebuild
    assert again.members == bank.members and again.created_at == bank.created_at
    # the features are those of analyze() on the simulated record, heard through each η
    loose = bank.member("looseness", 1, 40.0)[0]
    box = Gearbox()
    result = simulate(box, speed_rpm=30.0, power_kw=2000.0, faults={1: 40.0}, duration_s=10.0)
    direct = analyze(result.sensor_acceleration, 5120.0, box, speed_rpm=30.0).features
    assert loose["by_eta"][bank.nominal_eta]["fault_to_path_ratio"] == pytest.approx(
        direct["fault_to_path_ratio"], rel=1e-9
    )
    wide = dataclasses.replace(box, path=dataclasses.replace(box.path, tightness=1.0))
    result = simulate(wide, speed_rpm=30.0, power_kw=2000.0, faults={1: 40.0}, duration_s=10.0)
    direct = analyze(result.sensor_acceleration, 5120.0, wide, speed_rpm=30.0).features
    assert loose["by_eta"]["1"]["fault_to_path_ratio"] == pytest.approx(direct["fault_to_path_ratio"], rel=1e-9)
    # the members the estimator scales: a pin error that unshares the load, a 5 % 1P ripple
    load_sharing = bank.member("load_sharing")[0]
    assert load_sharing["k_gamma"] > 1.02 and load_sharing["asymmetry"] > 0.03
    assert bank.member("torque_ripple")[0]["ripple_p1"] == T.RIPPLE_P1
    assert len(bank.member("looseness", 3)) == len(T.ALL_DEGREES)
    # a corrupt file counts as absent: the next build replaces it
    files[0].write_text("{not json")
    assert TemplateCache(tmp_path).load(bank.key) is None
    rebuilt = build_bank("paper-2mw", 30.0, 2000.0, cache=TemplateCache(tmp_path), **FAST)
    # the same features to round-off: numpy's SIMD sums depend on the arrays' memory alignment, which differs
    # between processes, so the last bits may differ (rel. 1e-15 of the record's RMS)
    again_eta = rebuilt.member("looseness", 1, 40.0)[0]["by_eta"]
    assert again_eta.keys() == loose["by_eta"].keys()
    for eta, features in loose["by_eta"].items():
        assert again_eta[eta]["carrier_harmonics"] == [
            pytest.approx(line, rel=1e-9, abs=1e-12) for line in features["carrier_harmonics"]
        ]
        for name in ("rms", "kurtosis", "fault_to_path_ratio"):
            assert again_eta[eta][name] == pytest.approx(features[name], rel=1e-9)


def test_bank_rejects_bad_degree_sets(tmp_path):
    for degrees, _why in (((10.0, 20.0), "healthy"), ((0.0, 100.0), "[0, 100)"), ((0.0, 0.0), "distinct")):
        with pytest.raises(InputError) as err:
            build_bank("paper-2mw", 12.0, 2000.0, degrees=degrees, cache=TemplateCache(tmp_path))
        assert err.value.field == "degrees_percent"


def test_operating_point_grid():
    box = Gearbox()
    assert normalise_operating_point(box, 12.0, None) == (12.0, 2000.0)
    assert normalise_operating_point(box, 12.05, 1960.0) == (12.0, 2000.0)  # within half a step
    speed, power = normalise_operating_point(box, 12.1, 1940.0)
    assert speed == pytest.approx(12.12, rel=1e-4) and power == 1900.0
    for s in np.linspace(9.0, 16.0, 57):
        snapped, _ = normalise_operating_point(box, float(s), None)
        assert abs(snapped / s - 1) <= 0.5 * T.SPEED_REUSE_TOLERANCE + 1e-6


def test_banks_around_a_point_are_interpolated(bank_12rpm):
    """bank_weights: a point between two grid speeds takes both, weighted by their log distance; a point on a
    grid speed takes it alone; one bank alone is used however far (the nearest)."""
    from model.diagnosis.chain import bank_weights, neighbour_grid_points

    fake = dataclasses.replace(bank_12rpm, key="other", speed_rpm=12.12)
    parts = bank_weights([bank_12rpm, fake], 12.06, 2000.0, 2000.0)
    weights = {b.speed_rpm: w for b, w in parts}
    expected = np.log(12.06 / 12.0) / np.log(12.12 / 12.0)
    assert weights[12.12] == pytest.approx(expected) and weights[12.0] == pytest.approx(1 - expected)
    assert [(b.speed_rpm, w) for b, w in bank_weights([bank_12rpm, fake], 12.0, 2000.0, 2000.0)] == [(12.0, 1.0)]
    assert [w for _, w in bank_weights([bank_12rpm], 12.05, 1960.0, 2000.0)] == [1.0]
    points = neighbour_grid_points(Gearbox(), 12.05, 1960.0)
    assert (12.0, 2000.0) in points and (12.12, 2000.0) in points and (12.0, 1900.0) in points


def test_the_neighbouring_grid_points_are_grid_points_to_the_digit():
    """A neighbour one grid step from the rounded grid speed missed the grid's own rounding (10.7558 against
    10.7559 rpm) for 9 % of speeds, so its bank's key was never found and the record used the nearest bank
    alone. Every neighbour is now a point the grid itself gives, on both sides of the record."""
    from model.diagnosis.chain import neighbour_grid_points

    box = Gearbox()
    for s in np.linspace(5.0, 16.0, 500):
        for power in (130.0, 990.0, 1960.0, 2040.0):
            points = neighbour_grid_points(box, float(s), power)
            assert all(normalise_operating_point(box, sp, pw) == (sp, pw) for sp, pw in points), (s, points)
            speeds = sorted({sp for sp, _ in points})
            assert len(speeds) == 2 and speeds[0] < speeds[1], (s, points)


@pytest.mark.slow
def test_features_insensitive_within_the_reuse_tolerance():
    """Within half a grid step (0.5 % speed, 2.5 % of rated power) the fault/path line ratios move < 5 %.

    5 % is a third of the severity's common model error (15 %), so reusing a
    bank there adds little to the stated uncertainty. (Measured while choosing
    the grid: +0.5 % speed moved them ≤ 3.2 % at 10, 40 and 70 %; ±5 % power
    ≤ 5.7 %, nearly all of it a common scale.)
    """
    from concurrent.futures import ProcessPoolExecutor

    cases = [(12.0, 2000.0), (12.06, 2000.0), (12.0, 1950.0)]
    with ProcessPoolExecutor(2) as pool:
        ratios = list(pool.map(_fault_to_path_lines, cases))
    for other in ratios[1:]:
        change = np.abs(other / ratios[0] - 1.0)
        assert change.max() < 0.05, np.round(change, 3)


def _fault_to_path_lines(case):
    speed, power = case
    result = simulate("paper-2mw", speed_rpm=speed, power_kw=power, faults={1: 40.0}, duration_s=30.0)
    feat = analyze(result.sensor_acceleration, 5120.0, Gearbox(), speed_rpm=speed).features
    lines = np.array([line["amplitude"] for line in feat["carrier_harmonics"] if line["order"] % 3])
    return lines / feat["planet_pass_harmonics"][0]["amplitude"]
