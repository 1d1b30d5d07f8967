"""The public simulation entry point: several loose planets, results, progress, PSD of the signal."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from model import MODEL_VERSION, simulate
from model.signal.spectra import power_spectral_density
from tests.physics.bore_friction import assert_matches_report, bore_from_states


@pytest.fixture(scope="module")
def two_loose():
    progress = []
    result = simulate("paper-2mw", faults={1: 40.0, 3: 10.0}, duration_s=2.0, progress=progress.append, state_stride=16)
    return result, progress


def test_several_planets_loose_at_once(two_loose):
    result, _ = two_loose
    k = result.static.support_stiffness
    # planet 1 at 40 %, planet 3 at 10 %, planet 2 tight (docs/model.md §8 figures at 40 / 10 %: 5.7e7, 2.3e8)
    assert k[0] < k[2] < k[1]
    assert k[0] == pytest.approx(5.7e7, rel=0.15)
    assert k[1] > 5e8
    assert result.faults == {1: 40.0, 3: 10.0}


def test_several_loose_rings_each_rub_by_their_own_clearance(two_loose):
    """With two rings loose at different degrees, each bore contact is the one of its own clearance and creep:
    G_N, G_T and the friction power into the vibration recomputed from the saved states (Eqs. 9–13b, 75, 77, 78;
    tests/physics/bore_friction.py) equal the reported ones for every planet, to 1e-9 of each planet's largest
    value (a planet index or clearance crossed between the two loose rings moves them by order one). Both loose
    rings touch their bores and lose energy to friction on average; the tight ring 2 carries G_N but no G_T."""
    result, _ = two_loose
    bore = bore_from_states(result)
    assert_matches_report(result, bore)
    assert np.all(bore.total_power <= 0.0)
    assert np.all(bore.contact)  # 4 mm and 1 mm clearances both closed by the load
    assert np.all(result.friction_power.mean(axis=0)[[0, 2]] < 0)
    assert np.all(result.bore_friction_force[:, 1] == 0) and np.all(result.friction_power[:, 1] == 0)
    # the looser ring (planet 1, 40 %) takes a smaller share of the load, so it bears less on its bore than
    # the 10 % ring (docs/model.md §5.3, §8: support stiffness 5.7e7 against 2.3e8 N/m)
    gn = result.bore_normal_force.mean(axis=0)
    assert gn[0] < 0.7 * gn[2]


def test_result_arrays_and_metadata(two_loose):
    result, _ = two_loose
    n = 2 * 5120
    assert result.time_s.shape == (n,) and result.time_s[1] == pytest.approx(1 / 5120)
    assert result.sensor_acceleration.shape == (n,)
    assert result.ring_acceleration.shape == (n, 2)
    assert result.mesh_forces.shape == (n, 6)
    assert result.planet_loads.shape == (n, 3) and np.all(result.planet_loads > 0)
    assert result.support_stiffness_series.shape == (n, 3)
    assert result.model_version == MODEL_VERSION
    assert result.settle_s == pytest.approx(1.0)
    assert len(result.dof_names) == 30 and result.states.shape[1] == 60
    summary = result.summary()
    assert summary["faults"] == {"1": 40.0, "3": 10.0}
    assert summary["samples"] == n


def test_progress_is_monotone_to_one(two_loose):
    _, progress = two_loose
    assert progress and progress[-1] == pytest.approx(1.0)
    assert np.all(np.diff(progress) > 0)


def test_psd_is_scipys_welch_and_keeps_parseval(two_loose):
    result, _ = two_loose
    x = result.sensor_acceleration
    f, p = power_spectral_density(x, 5120.0, segment_s=0.5)
    f_ref, p_ref = signal.welch(x, fs=5120.0, nperseg=2560, noverlap=1280)
    np.testing.assert_allclose(p, p_ref)
    np.testing.assert_allclose(f, f_ref)
    # Parseval as scipy keeps it: ∫ PSD df = variance for stationary noise (10 s, 39 averaged
    # segments: the estimate scatters by ~2 %)
    noise = np.random.default_rng(0).normal(scale=3.0, size=51200)
    f, p = power_spectral_density(noise, 5120.0, segment_s=0.5)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(9.0, rel=0.05)


def test_segments_balance_the_work_at_multiples_of_the_stride():
    from model.physics.segments import Segment, plan_segments

    settle, run_in, stride = 5120, 10240, 256
    two = plan_segments(settle, 153600, run_in, stride, 2)
    assert [(s.first, s.last, s.run_in) for s in two] == [(0, 79360, settle), (79360, 153600, run_in)]
    work = [s.run_in + s.last - s.first for s in two]
    assert abs(work[0] - work[1]) <= stride  # equal work, to the stride the boundary is rounded to
    four = plan_segments(settle, 153600, run_in, stride, 4)
    assert len(four) == 4 and four[-1].last == 153600
    assert all(a.last == b.first and b.first % stride == 0 for a, b in zip(four, four[1:], strict=False))
    # a record too short for a later segment to record as much as its run-in is not split
    assert plan_segments(settle, 10240, run_in, stride, 2) == [Segment(0, 10240, settle)]
    assert plan_segments(settle, 153600, run_in, stride, 1) == [Segment(0, 153600, settle)]


@pytest.fixture(scope="module")
def split_record():
    """An 8 s, 40 % loose record serially and as two time-parallel segments."""
    kwargs = {"faults": {1: 40.0}, "duration_s": 8.0, "state_stride": 64}
    return simulate("paper-2mw", **kwargs), simulate("paper-2mw", processes=2, **kwargs), kwargs


def test_time_parallel_segments_match_the_serial_record(split_record):
    from model.physics.segments import SEGMENT_RUN_IN_S, plan_segments

    serial, split, _ = split_record
    if not hasattr(__import__("os"), "fork"):
        pytest.skip("no fork here")
    first, second = plan_segments(5120, serial.time_s.size, int(SEGMENT_RUN_IN_S * 5120), 64, 2)
    k = second.first
    # the first segment is the serial run itself; the second started from the static state 2 s before its rows
    assert np.array_equal(split.sensor_acceleration[:k], serial.sensor_acceleration[:k])
    assert not np.array_equal(split.sensor_acceleration[k:], serial.sensor_acceleration[k:])
    rel = np.linalg.norm(split.sensor_acceleration - serial.sensor_acceleration)
    assert rel / np.linalg.norm(serial.sensor_acceleration) < 1e-5  # the run-in's residual (docs/model.md §10.5)
    for name in ("mesh_forces", "chain_forces", "ring_acceleration", "bore_normal_force"):
        a, b = getattr(split, name), getattr(serial, name)
        assert a.shape == b.shape and np.allclose(a, b, rtol=1e-4, atol=1e-6 * np.abs(b).max())
    assert split.states.shape == serial.states.shape and np.array_equal(
        split.states[: k // 64], serial.states[: k // 64]
    )


def test_a_segment_whose_child_cannot_start_is_integrated_here(split_record, monkeypatch):
    import os

    _, split, kwargs = split_record
    if not hasattr(os, "fork"):
        pytest.skip("no fork here")

    def no_fork():
        raise OSError("no processes left")

    monkeypatch.setattr(os, "fork", no_fork)
    alone = simulate("paper-2mw", processes=2, **kwargs)
    # the same segments, integrated one after the other in this process: the same numbers
    assert np.array_equal(alone.sensor_acceleration, split.sensor_acceleration)
    assert np.array_equal(alone.states, split.states)
