"""The asset's condition fused over its records (model/diagnosis/condition.py, docs/model.md § 8.5).

The records here are readings of change with a Gaussian likelihood of 12 points about a reading drawn about the
true degree: the per-record spread the field validation measured against each turbine's own baseline (the
change's MAE 11–15 points, docs/validation-field.md). Eight records a day, as a SCADA integration posts them.
What is asserted is what an operator reads: the state, when it rose, the degree with its interval.
"""

from __future__ import annotations

import numpy as np
import pytest

from model.diagnosis import condition as c

GRID = np.arange(0.0, 100.0 + 1e-9, 0.5)
DAY = 86400.0
SPREAD = 12.0


@pytest.fixture(autouse=True)
def exact_reading(monkeypatch):
    """The records here read the true degree on average, each turbine alike: the reading of Eq. 116 that matches
    them is the exact one (σ_s = 0). The tests of the reading scale set their own."""
    monkeypatch.setattr(c, "READING_SCALE_SIGMA", 0.0)


def _evidence(t_days: float, true: float, rng: np.random.Generator, i: int, spread: float = SPREAD) -> c.Evidence:
    centre = true + rng.normal(0.0, spread)
    return c.Evidence(
        at_s=t_days * DAY,
        diagnosis_id=f"d{i:05d}",
        degree_percent=GRID,
        log_likelihood=-0.5 * ((GRID - centre) / spread) ** 2,
        unexplained_log_evidence=-6.0,
    )


def _path(onset_day: float, rate: float):
    return lambda t: 0.0 if t < onset_day else min(rate * (t - onset_day), 100.0)


def _stream(days: float, path, seed: int, per_day: int = 8) -> list[c.Evidence]:
    rng = np.random.default_rng(seed)
    return [_evidence(t, path(t), rng, i) for i, t in enumerate(np.arange(0.0, days, 1.0 / per_day))]


def _first(cond: c.Condition, state: str) -> float | None:
    import datetime as dt

    for h in cond.history:
        if h["to"] == state or (state == "watch" and h["to"] == "alarm"):
            return dt.datetime.fromisoformat(h["at"].replace("Z", "+00:00")).timestamp() / DAY
    return None


def test_no_record_yet_is_learning():
    cond = c.fuse([], learning={"records_needed": 5})
    assert cond.state == "learning" and cond.degree_percent is None
    assert cond.quality["learning"] == {"records_needed": 5}


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_healthy_year_stays_normal(seed):
    """A year of healthy records, each with a 12-point spread: never watch, and P(looseness) stays at its prior."""
    cond = c.fuse(_stream(365.0, _path(1e9, 0.0), seed))
    assert cond.state == "normal" and cond.history == []
    assert cond.degree_percent == 0.0
    assert cond.looseness_probability < 0.05
    assert cond.since is None and cond.projected_alarm_at is None


@pytest.mark.parametrize("rate", [0.3, 1.0, 3.0])
def test_a_growing_fit_is_watch_by_20_and_alarm_by_50_within_a_week(rate):
    """Onset at day 60 growing at ``rate`` %/day: watch no later than 7 days after the true degree reaches 20 %,
    alarm no later than 7 days after it reaches 50 %, and neither before the onset."""
    onset = 60.0
    cond = c.fuse(_stream(onset + 60.0 / rate + 10.0, _path(onset, rate), 5))
    watch, alarm = _first(cond, "watch"), _first(cond, "alarm")
    assert watch is not None and onset < watch <= onset + 20.0 / rate + 7.0
    assert alarm is not None and onset < alarm <= onset + 50.0 / rate + 7.0
    assert cond.state == "alarm"
    assert {h["reason"] for h in cond.history} == {"degree"}  # the degree raised it, not the second channel


def test_the_degree_its_interval_growth_and_projection_follow_the_path():
    """Onset at day 30, 1 %/day, read at day 60 (true 30 %), ten draws: the fused degree's MAE within 3 points;
    its 90 % interval covering the truth in at least 6 of 10 (measured 7: the growth grid's 6.7 % steps make
    the narrow intervals of independent records a little short; the field's correlated records are the fleet
    validation's); the growth's interval covering 30 %/30 d and the projected alarm (day 80) within 10 days."""
    errors, covered = [], 0
    for seed in range(10):
        cond = c.fuse(_stream(60.0, _path(30.0, 1.0), seed))
        errors.append(abs(cond.degree_percent - 30.0))
        lo, hi = cond.interval_percent
        covered += lo <= 30.0 <= hi
        assert hi - lo < 15.0
        assert cond.looseness_probability > 0.99
        glo, ghi = cond.growth_interval_percent_per_30d
        assert glo <= 30.0 * 1.07 and ghi >= 30.0 / 1.07
        assert abs(cond.projected_alarm_at / DAY - 80.0) <= 10.0
        assert cond.projected_alarm_interval[0] <= cond.projected_alarm_at <= cond.projected_alarm_interval[1]
        assert abs(cond.onset_at / DAY - 30.0) <= 5.0
    assert np.mean(errors) <= 3.0
    assert covered >= 6


def test_one_wild_record_neither_raises_nor_clears_the_state():
    """A healthy stream with one record that reads 80 % (a bad day) stays normal; a watch stream with one record
    that reads 0 % stays watch."""
    healthy = _stream(30.0, _path(1e9, 0.0), 11)
    wild = c.Evidence(15.01 * DAY, "wild", GRID, -0.5 * ((GRID - 80.0) / SPREAD) ** 2, -6.0)
    assert c.fuse([*healthy, wild]).state == "normal"
    loose = _stream(60.0, _path(0.0, 0.5), 12)
    clear = c.Evidence(59.99 * DAY, "clear", GRID, -0.5 * (GRID / SPREAD) ** 2, -6.0)
    assert c.fuse(loose).state == c.fuse([*loose, clear]).state == "watch"


def test_a_record_no_cause_fits_moves_nothing():
    """A record whose broad-model evidence dwarfs every degree's (it is unexplained) leaves the condition as it
    was, to a hair."""
    base = _stream(20.0, _path(1e9, 0.0), 13)
    odd = c.Evidence(19.9 * DAY, "odd", GRID, -0.5 * ((GRID - 90.0) / 3.0) ** 2, 60.0)
    a, b = c.fuse(base), c.fuse([*base, odd])
    assert a.state == b.state == "normal"
    assert b.looseness_probability == pytest.approx(a.looseness_probability, abs=1e-6)


def test_any_arrival_order_twice_over_gives_the_same_condition():
    """The records shuffled, and some twice: the same answer, to the last digit."""
    records = _stream(90.0, _path(40.0, 0.8), 17)
    shuffled = list(records)
    np.random.default_rng(0).shuffle(shuffled)
    shuffled += shuffled[:50]
    assert c.fuse(shuffled).as_dict() == c.fuse(records).as_dict()


def test_records_before_the_episode_do_not_count():
    """A maintenance event at day 50 (the episode's start): a fit loose before it does not carry over."""
    records = _stream(50.0, _path(10.0, 1.0), 19) + _stream(80.0, _path(1e9, 0.0), 20)[400:]
    assert [h["to"] for h in c.fuse(records[:400]).history] == ["watch"]
    after = c.fuse(records, episode_start_s=50.0 * DAY)
    assert after.state == "normal" and after.history == [] and after.records == len(records) - 400


def test_bad_records_are_not_evidence():
    records = _stream(30.0, _path(1e9, 0.0), 23)
    bad = [
        c.Evidence(e.at_s + 1.0, e.diagnosis_id + "b", GRID, -0.5 * ((GRID - 70.0) / 5.0) ** 2, quality="bad")
        for e in records[-40:]
    ]
    cond = c.fuse([*records, *bad])
    assert cond.state == "normal" and cond.records == len(records)


def test_the_evidence_quality_says_when_records_are_few():
    cond = c.fuse(_stream(30.0, _path(1e9, 0.0), 29, per_day=1))
    assert cond.quality["level"] == "uncertain" and "few_recent_records" in cond.quality["reasons"]
    cond = c.fuse(_stream(30.0, _path(1e9, 0.0), 29, per_day=8))
    assert cond.quality["level"] == "good"


def test_the_fused_band_over_time_ends_at_the_condition_and_rises_with_the_fit():
    """The band the trend draws: at most PATH_POINTS points, oldest first, its last the condition's own degree and
    interval; on a growing fit its median rises from 0 past 20 %, on a healthy turbine it stays at 0."""
    grown = c.fuse(_stream(90.0, _path(30.0, 1.0), 31))
    doc = grown.as_dict()
    path = doc["path"]
    assert 2 <= len(path) <= c.PATH_POINTS
    assert [p["at"] for p in path] == sorted(p["at"] for p in path)
    assert path[-1]["degree_percent"] == grown.degree_percent
    assert path[-1]["interval_percent"] == list(grown.interval_percent)
    medians = [p["degree_percent"] for p in path]
    assert medians[0] == 0.0 and max(medians) > 20.0
    assert all(p["interval_percent"][0] <= p["degree_percent"] <= p["interval_percent"][1] for p in path)
    healthy = c.fuse(_stream(90.0, _path(1e9, 0.0), 32)).as_dict()["path"]
    assert {p["degree_percent"] for p in healthy} == {0.0}


def _unexplained(t_days: float, i: int) -> c.Evidence:
    """A record no modelled cause describes: its broad-model evidence 30 above every degree's (the literature
    world's clearance impacts against our change families read so, docs/notes/fleet-validation-2026-12-24.md)."""
    return c.Evidence(t_days * DAY, f"u{i:05d}", GRID, -0.5 * (GRID / SPREAD) ** 2, 30.0)


def test_a_sustained_unexplained_change_is_watch_but_never_alarm():
    """Thirty healthy days, then every record unexplained: watch within a day of the change (Eq. 115), for the
    unexplained change and not for a degree; never alarm (an alarm needs a degree); the degree stays at 0."""
    healthy = _stream(30.0, _path(1e9, 0.0), 21)
    changed = [_unexplained(t, i) for i, t in enumerate(np.arange(30.0, 60.0, 1.0 / 8))]
    cond = c.fuse([*healthy, *changed])
    watch = _first(cond, "watch")
    assert watch is not None and 30.0 <= watch <= 31.0
    assert cond.state == "watch" and _first(cond, "alarm") is None
    assert cond.history[0]["reason"] == "unexplained"
    assert cond.unexplained_change_probability > 0.99
    assert cond.degree_percent == 0.0 and cond.exceedance["watch"] < 0.01


def test_scattered_unexplained_records_are_not_a_change():
    """A healthy year in which one record in twenty, scattered, is unexplained (a gust, a passing artefact):
    normal throughout, and P(unexplained change) low."""
    records = _stream(365.0, _path(1e9, 0.0), 22)
    rng = np.random.default_rng(22)
    odd = sorted(rng.choice(len(records), len(records) // 20, replace=False))
    for j in odd:
        records[j] = _unexplained(records[j].at_s / DAY, int(j))
    cond = c.fuse(records)
    assert cond.state == "normal" and cond.history == []
    assert cond.unexplained_change_probability < 0.1


@pytest.mark.parametrize("seed", [23, 24, 25])
def test_a_turbine_that_reads_its_degree_low_is_covered_by_its_reading_scale(monkeypatch, seed):
    """A turbine whose every record reads 0.75 of its true degree (its own model error, shared by its records):
    with the reading scale's σ = 0 (records weighed as exact readings) the 90 % interval at a true 40 % misses the
    truth; with σ = 0.25 (Eq. 116) it covers it. ln s is centred on 0, so the median stays where the records put
    it: only the interval and the growth's interval widen, and the state is the records' own."""
    onset, rate = 20.0, 1.0
    rng = np.random.default_rng(seed)
    ts = np.arange(0.0, onset + 40.0, 1.0 / 8)
    records = [_evidence(t, 0.75 * _path(onset, rate)(t), rng, i) for i, t in enumerate(ts)]
    monkeypatch.setattr(c, "READING_SCALE_SIGMA", 0.0)
    exact = c.fuse(records)
    monkeypatch.setattr(c, "READING_SCALE_SIGMA", 0.25)
    scaled = c.fuse(records)
    assert not exact.interval_percent[0] <= 40.0 <= exact.interval_percent[1]
    assert scaled.interval_percent[0] <= 40.0 <= scaled.interval_percent[1]
    assert scaled.degree_percent == exact.degree_percent
    width = lambda lo_hi: lo_hi[1] - lo_hi[0]  # noqa: E731
    assert width(scaled.interval_percent) > width(exact.interval_percent) + 10.0
    assert width(scaled.growth_interval_percent_per_30d) > width(exact.growth_interval_percent_per_30d)
    assert scaled.state == exact.state == "watch"


def test_the_reading_scale_leaves_a_healthy_turbine_healthy(monkeypatch):
    """σ = 0.25 changes nothing of a healthy year's verdict: a degree of 0 scales to 0."""
    monkeypatch.setattr(c, "READING_SCALE_SIGMA", 0.25)
    cond = c.fuse(_stream(365.0, _path(1e9, 0.0), 1))
    assert cond.state == "normal" and cond.history == [] and cond.degree_percent == 0.0


def _same(a: c.Condition, b: c.Condition) -> None:
    """Two conditions equal to the last digit: the answer, and the posterior behind it."""
    assert a.as_dict() == b.as_dict()
    assert a.history == b.history
    assert np.array_equal(a.posterior, b.posterior)


@pytest.mark.parametrize("kept_after", [1, 37, 400, 719])
def test_a_filter_kept_and_given_the_rest_gives_what_the_whole_history_gives(kept_after):
    """The service keeps an asset's filter between records (its stored form: no pickle) and gives it only the new
    ones: after any number of records, kept, read back and given the rest, it answers what fusing the whole
    history answers, to the last digit, the unexplained channel and the state's history included."""
    records = _stream(90.0, _path(40.0, 1.5), 33)
    for j in range(0, len(records), 9):
        records[j] = _unexplained(records[j].at_s / DAY, j)
    whole = c.fuse(records)
    f = c.start_filter(records)
    for e in records[:kept_after]:
        f.add(e)
    kept = f.to_bytes()
    g = c.PathFilter.from_bytes(kept)
    for e in records[kept_after:]:
        g.add(e)
    _same(g.condition(), whole)
    assert whole.state == "alarm" and [h["to"] for h in whole.history] == ["watch", "alarm"]


def test_a_filter_takes_records_in_order_and_refuses_another_constants_form(monkeypatch):
    """A record at or before the newest one given is refused (the service then fuses the whole history again),
    and so is a kept filter read under other constants or damaged."""
    records = _stream(10.0, _path(1e9, 0.0), 34)
    f = c.start_filter(records)
    for e in records[:20]:
        f.add(e)
    with pytest.raises(ValueError, match="in order"):
        f.add(records[5])
    kept = f.to_bytes()
    with pytest.raises(ValueError, match="damaged|not a kept filter"):
        c.PathFilter.from_bytes(kept[: len(kept) // 2])
    for damaged in _damaged_forms(kept):
        with pytest.raises(ValueError, match="not a kept filter"):
            c.PathFilter.from_bytes(damaged)
    monkeypatch.setattr(c, "UNEXPLAINED_MARGIN", 12.0)
    with pytest.raises(ValueError, match="other constants"):
        c.PathFilter.from_bytes(kept)


def _damaged_forms(kept: bytes) -> list[bytes]:
    """A kept filter's stored form damaged as a writer's bug or another version might: not an archive of ours, a
    description that is not an object, arrays of the wrong shapes or lengths."""
    import io
    import json

    def archive(**changes) -> bytes:
        with np.load(io.BytesIO(kept), allow_pickle=False) as z:
            parts = {k: z[k] for k in z.files}
        parts.update(changes)
        buf = io.BytesIO()
        np.savez(buf, **parts)
        return buf.getvalue()

    with np.load(io.BytesIO(kept), allow_pickle=False) as z:
        meta, log_path, channel = json.loads(str(z["meta"])), z["log_path"], z["channel"]
    plain = io.BytesIO()
    np.save(plain, np.zeros(3))
    return [
        plain.getvalue(),
        archive(meta=np.array(json.dumps([1, 2]))),
        archive(meta=np.array(json.dumps({k: v for k, v in meta.items() if k != "last_id"}))),
        archive(scalars=np.zeros(())),
        archive(log_path=log_path[:, :10]),
        archive(channel=channel[:, :-1]),
        archive(path=np.zeros(5)),
        archive(path=np.zeros((0, 5))),
        archive(last_mass=np.zeros(7)),
    ]


def test_no_record_s_state_depends_on_the_records_after_it():
    """The state after a record is what was known then: the history of the first 100 days is the same whether the
    history ends there or goes on to day 120 (the onset grid ends at each record, Eq. 113)."""
    records = _stream(120.0, _path(50.0, 0.5), 35)
    upto = [e for e in records if e.at_s < 100.0 * DAY]
    short, long = c.fuse(upto), c.fuse(records)
    assert short.history and long.history[: len(short.history)] == short.history
    assert short.as_dict()["path"][0] == long.as_dict()["path"][0]


def test_the_onset_step_doubles_when_an_episode_outgrows_its_points():
    """Half a day for up to 1000 days, then a day, then two: never more than ONSET_POINTS_MAX onsets."""
    assert c.onset_step_days(0.0) == c.onset_step_days(1000.0) == 0.5
    assert c.onset_step_days(1000.5) == c.onset_step_days(2000.0) == 1.0
    assert c.onset_step_days(2001.0) == 2.0
    records = _stream(12.0, _path(1e9, 0.0), 36, per_day=2)
    f = c.start_filter(records)
    assert f.step == 0.5 and f.reached(records[-1].at_s) == 24
