"""An asset's kept condition filter (app/persistence/conditions.py, ``condition_filters``): a record arriving after
the newest one costs one step of the filter, and the condition stays what fusing the whole history gives, to the
last digit, on SQLite and PostgreSQL; whatever changes what the filter took (a record out of order, a
re-analysis of an old record, a maintenance event, evidence removed behind the service's back) has it rebuilt.

The diagnoses are written as the service writes them (rows through the sessions that keep the fleet table and
the evidence in step), with results carrying synthetic readings of change (tests/diagnosis/test_condition.py's):
the filter's arithmetic is tested there; here, when it is kept, used and dropped.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from sqlalchemy import delete, select

from app.jobs.store import Claim, JobStore
from app.persistence import conditions
from app.persistence.db import (
    AssetEventRow,
    AssetRow,
    BaselineRow,
    ConditionEvidenceRow,
    ConditionFilterRow,
    DiagnosisRow,
    JobRow,
    RecordRow,
    make_engine,
    migrate,
)
from app.persistence.jobrows import JobKind
from app.persistence.sessions import make_sessionmaker
from model.diagnosis import condition as cond

GRID = np.arange(0.0, 100.0 + 1e-9, 0.5)
EPOCH = dt.datetime(2026, 6, 1, tzinfo=dt.UTC)
ASSET = "WTG-F1"
REFERENCE = "s+0p4:ref"


@pytest.fixture(params=["sqlite", "postgresql"])
def sessions(request, tmp_path, monkeypatch):
    """Sessions on a migrated database with the asset's baseline; its one class's reference patched in (the
    readings are synthetic, so no class baseline of the model stands behind them)."""
    if request.param == "postgresql":
        url = request.getfixturevalue("fresh_postgres_url")
    else:
        url = f"sqlite:///{tmp_path}/filters.db"
    migrate(url)
    engine = make_engine(url)
    monkeypatch.setattr(conditions, "class_windows", lambda session, baseline: {"s+0p4": (REFERENCE, -np.inf)})
    factory = make_sessionmaker(engine)
    with factory() as s:
        s.add(RecordRow(sha256="0" * 64, size_bytes=1))
        s.add(
            BaselineRow(
                id="bl", asset_id=ASSET, created_by="t", gearbox_hash="x", selection={}, classes={}, diagnosis_ids=[]
            )
        )
        s.commit()
    yield factory
    engine.dispose()


def _result(centre: float, unexplained: float = -6.0) -> dict:
    log = -0.5 * ((GRID - centre) / 12.0) ** 2
    return {
        "severity": {
            "quality": {"level": "good"},
            "baseline": {
                "covered": True,
                "baseline_id": "bl",
                "operating_class": "s+0p4",
                "reference": REFERENCE,
                "likelihood": {"degree_percent": GRID.tolist(), "log": log.tolist(), "unexplained_log": unexplained},
            },
        }
    }


def _post(sessions, i: int, day: float, centre: float) -> None:
    """One done diagnosis in its own transaction, as a job finishing writes it."""
    with sessions() as s:
        s.add(
            DiagnosisRow(
                id=f"d{i:05d}",
                asset_id=ASSET,
                measured_at=EPOCH + dt.timedelta(days=day),
                status="done",
                record_sha256="0" * 64,
                record_info={},
                request_metadata={},
                result=_result(centre),
                dedup_key=f"k{i:05d}",
                idempotency_owner="t",
                owner="t",
            )
        )
        s.commit()


def _stored(sessions) -> dict:
    with sessions() as s:
        return s.scalar(select(AssetRow.condition).where(AssetRow.asset_id == ASSET))


def _whole(sessions) -> dict:
    """The condition fused from every record, no filter kept (a read after the table is emptied)."""
    with sessions() as s:
        s.execute(delete(ConditionFilterRow))
        doc = conditions.compute(s, ASSET)
        s.rollback()
    return doc


def _filter(sessions) -> ConditionFilterRow | None:
    with sessions() as s:
        return s.scalar(select(ConditionFilterRow).where(ConditionFilterRow.asset_id == ASSET))


def _centre(day: float) -> float:
    """A fit loose from day 6 at 3 %/day, read with a spread of 12 points (seeded by the day)."""
    true = 0.0 if day < 6.0 else 3.0 * (day - 6.0)
    return true + np.random.default_rng(int(day * 100)).normal(0.0, 12.0)


def test_a_kept_filter_gives_the_whole_history_s_condition_and_is_rebuilt_when_its_records_change(
    sessions, monkeypatch
):
    built = []
    start_filter = cond.start_filter
    monkeypatch.setattr(cond, "start_filter", lambda *a, **k: built.append(1) or start_filter(*a, **k))
    days = np.arange(0.0, 14.0, 0.25)
    for i, day in enumerate(days):
        before = len(built)
        _post(sessions, i, float(day), _centre(float(day)))
        # only the first record's recompute fuses from nothing; every later one steps the kept filter
        assert len(built) - before == (1 if i == 0 else 0), i
        if i in (0, 15, 16, 40, len(days) - 1):
            # each recompute stepped a kept filter (written when it had taken 16 records since it was kept)
            assert _stored(sessions) == _whole(sessions)
    kept = _filter(sessions)
    assert kept is not None and kept.rows <= len(days) and kept.rows > len(days) - conditions.KEEP_EVERY_RECORDS
    stepped = _stored(sessions)
    assert stepped["records"] == len(days) and stepped["state"] == "watch"

    # a record that arrives out of order (before the filter's newest): the filter goes, the condition is the
    # whole history's again, and a filter is kept anew
    before = len(built)
    _post(sessions, 900, 3.1, 80.0)
    assert len(built) - before == 1
    assert _stored(sessions) == _whole(sessions) and _stored(sessions)["records"] == len(days) + 1
    again = _filter(sessions)
    assert again is not None and again.rows == len(days) + 1

    # a re-analysis of an old record changes what the filter took
    with sessions() as s:
        row = s.get(DiagnosisRow, "d00002")
        row.result = _result(95.0, unexplained=40.0)
        s.commit()
    assert _stored(sessions) == _whole(sessions)
    assert _stored(sessions)["looseness_probability"] != stepped["looseness_probability"]

    # evidence removed behind the service's back: the kept filter's count no longer matches, so a read fuses anew
    with sessions() as s:
        s.execute(delete(ConditionEvidenceRow).where(ConditionEvidenceRow.diagnosis_id == "d00010"))
        s.commit()
        read = conditions.compute(s, ASSET)
    assert read == _whole(sessions) and read["records"] == len(days)

    # a maintenance event begins a new episode: the filter built for the old one is not used
    with sessions() as s:
        s.add(
            AssetEventRow(
                id="ev1", asset_id=ASSET, type="maintenance", at=EPOCH + dt.timedelta(days=12.0), created_by="t"
            )
        )
        s.commit()
    _post(sessions, 901, 14.5, 0.0)
    after = _stored(sessions)
    assert after == _whole(sessions) and after["records"] == int(np.sum(days >= 12.0)) + 1


def test_the_filter_follows_constants_it_was_not_built_under(sessions, monkeypatch):
    """A filter kept under other constants of the model (a release that changed one) is not read: the condition
    is fused from the history again under the new ones."""
    for i, day in enumerate(np.arange(0.0, 5.0, 0.25)):
        _post(sessions, i, float(day), 0.0)
    assert _filter(sessions) is not None
    monkeypatch.setattr(cond, "UNEXPLAINED_MARGIN", 3.0)
    _post(sessions, 500, 5.5, 0.0)
    assert _stored(sessions) == _whole(sessions)
    with sessions() as s:
        assert s.get(ConditionFilterRow, ASSET).key == conditions.filter_key(
            "bl", {"s+0p4": (REFERENCE, -np.inf)}, None
        )


def test_an_episode_that_outgrows_the_filter_s_onset_grid_is_fused_again_on_a_coarser_one(sessions, monkeypatch):
    """A record every ten days: past 1000 days the onset grid's step doubles (model/diagnosis/condition.py
    onset_step_days), so the kept filter, built on half-day onsets, is not stepped but rebuilt on one-day ones."""
    built = []
    start_filter = cond.start_filter
    monkeypatch.setattr(cond, "start_filter", lambda *a, **k: built.append(1) or start_filter(*a, **k))
    days = np.arange(0.0, 1000.0, 10.0)
    for i, day in enumerate(days):
        _post(sessions, i, float(day), 0.0)
    assert len(built) == 1 and _filter(sessions) is not None
    _post(sessions, len(days), 1005.0, 0.0)
    assert len(built) == 2
    assert _stored(sessions) == _whole(sessions)
    with sessions() as s:
        assert cond.PathFilter.from_bytes(s.get(ConditionFilterRow, ASSET).state).step == 1.0


def test_fleet_refresh_drops_every_kept_filter(sessions):
    """``planetscope fleet refresh`` (after a rolling upgrade, or evidence written by hand: changes that never went
    through the service's sessions) drops the kept filters, so each asset's next record fuses its history again."""
    from app.persistence.assets import rebuild_assets

    for i, day in enumerate(np.arange(0.0, 3.0, 0.25)):
        _post(sessions, i, float(day), 0.0)
    assert _filter(sessions) is not None
    rebuild_assets(sessions)
    assert _filter(sessions) is None
    _post(sessions, 99, 3.5, 0.0)
    assert _filter(sessions) is not None and _stored(sessions) == _whole(sessions)


def _reanalysis_job(sessions, i: int, diagnosis_id: str, status: str = "running") -> Claim:
    """A re-analysis job of one of the asset's diagnoses, as queue_reanalysis makes it and a worker claims it."""
    with sessions() as s:
        s.add(
            JobRow(
                id=f"job-re-{i}",
                kind=JobKind.REANALYSIS,
                status=status,
                progress=0.0,
                params={"diagnosis_id": diagnosis_id},
                dedup_key=f"re:{diagnosis_id}",
                owner="cli:reanalyze",
                asset_id=ASSET,
                attempts=1,
            )
        )
        s.commit()
    return Claim(f"job-re-{i}", JobKind.REANALYSIS, {"diagnosis_id": diagnosis_id}, "cli:reanalyze", ASSET, 1)


def _reanalysed(centre: float) -> dict:
    """A re-analysis's outcome, as app.jobs.tasks gives it to the store."""
    result = _result(centre)
    result["severity"].update(state="normal", degree_percent=0.0)
    result["severity"]["baseline"]["change"] = {"degree_percent": centre}
    result["operating_point"] = {"speed_rpm": 12.0}
    return result


def test_an_asset_s_reanalyses_fuse_its_history_once_when_the_last_of_them_ends(sessions, monkeypatch):
    """Re-analysing n of an asset's records fuses its history once, not n times: while others of its re-analyses
    are queued or running, the one that ends leaves the condition as it was, marked with how many are left; the
    last to end (done, failed or cancelled) fuses the history, which then is what fusing it from nothing gives."""
    built = []
    start_filter = cond.start_filter
    monkeypatch.setattr(cond, "start_filter", lambda *a, **k: built.append(1) or start_filter(*a, **k))
    days = np.arange(0.0, 10.0, 0.25)
    for i, day in enumerate(days):
        _post(sessions, i, float(day), _centre(float(day)))
    before = _stored(sessions)
    assert before["records"] == len(days) and "reanalysis_pending" not in before
    store = JobStore(sessions)
    targets = ["d00001", "d00003", "d00005", "d00007", "d00009", "d00011"]
    claims = [_reanalysis_job(sessions, k, d, "queued" if k == 5 else "running") for k, d in enumerate(targets)]
    fused = len(built)

    for k in range(5):
        if k == 3:
            assert store.diagnosis_failed(claims[k], targets[k], {"title": "boom"}) == [claims[k].id]
        else:
            assert store.diagnosis_done(claims[k], targets[k], _reanalysed(95.0), None) == [claims[k].id]
        waiting = _stored(sessions)
        assert waiting["reanalysis_pending"] == 5 - k, k
        assert {key: v for key, v in waiting.items() if key != "reanalysis_pending"} == before
        assert len(built) == fused  # nothing fused yet
        assert _filter(sessions) is None  # what the filter took changed: it is gone

    status, kind, _ = store.cancel(claims[5].id)  # the last one ends without running
    assert (status, kind) == ("cancelled", "reanalysis")
    after = _stored(sessions)
    assert len(built) == fused + 1  # fused once
    assert "reanalysis_pending" not in after and after == _whole(sessions)
    assert after["looseness_probability"] != before["looseness_probability"]  # four records now read 95 %


@pytest.mark.parametrize("fuse", ["works", "raises"])
@pytest.mark.parametrize("how", ["claim", "claim_id"])
def test_a_reanalysis_given_up_by_a_claim_settles_the_condition_after_the_claim(sessions, monkeypatch, how, fuse):
    """A re-analysis interrupted too often is failed by the claim that finds it (app/jobs/store.py): being its
    asset's last, the condition that waited for it is fused, in a transaction of its own after the claim's, so
    that a fuse that raises leaves the condition waiting (a read computes it) and the claim made."""
    from app.persistence.jobrows import MAX_INTERRUPTIONS

    for i, day in enumerate(np.arange(0.0, 6.0, 0.25)):
        _post(sessions, i, float(day), _centre(float(day)))
    store = JobStore(sessions)
    first = _reanalysis_job(sessions, 0, "d00001")
    last = _reanalysis_job(sessions, 1, "d00003", status="queued")
    with sessions() as s:
        s.get(JobRow, last.id).attempts = MAX_INTERRUPTIONS
        s.commit()
    assert store.diagnosis_done(first, "d00001", _reanalysed(95.0), None) == [first.id]
    assert _stored(sessions)["reanalysis_pending"] == 1  # waiting for the one queued
    if fuse == "raises":
        monkeypatch.setattr(conditions, "compute", lambda *a, **k: 1 / 0)
    if how == "claim":
        claimed, failed = store.claim(4, node="n1")
    else:
        claimed, failed = store.claim_id(last.id, "n1")
    assert (claimed or None, failed) == (None, [last.id])
    with sessions() as s:
        assert s.get(JobRow, last.id).status == "failed"
    after = _stored(sessions)
    if fuse == "raises":
        assert after["reanalysis_pending"] == 1  # still marked: the read computes it (the next test)
    else:
        assert "reanalysis_pending" not in after and after == _whole(sessions)


def test_the_condition_says_how_many_reanalyses_are_pending_when_read(make_service, monkeypatch):
    """GET /v1/assets/{id}/condition counts the asset's queued and running re-analyses as it is read; a condition
    left waiting for re-analyses that have all ended (one ended on a node from before the deferral) is computed
    from what is stored when read."""
    import datetime as dt

    monkeypatch.setattr(conditions, "class_windows", lambda session, baseline: {"s+0p4": (REFERENCE, -np.inf)})
    with make_service(warm=False) as client:
        writer = client.app.state.writer
        with writer() as s:
            s.add(RecordRow(sha256="0" * 64, size_bytes=1))
            s.add(
                BaselineRow(
                    id="bl",
                    asset_id=ASSET,
                    created_by="t",
                    gearbox_hash="x",
                    selection={},
                    classes={},
                    diagnosis_ids=[],
                )
            )
            s.commit()
        for i, day in enumerate(np.arange(0.0, 4.0, 0.25)):
            _post(writer, i, float(day), _centre(float(day)))
        url = f"/v1/assets/{ASSET}/condition"
        read = client.get(url).json()
        assert read["reanalysis_pending"] == 0 and read["records"] == 16
        now = dt.datetime.now(dt.UTC)
        with writer() as s:  # two running on another node (their heartbeat fresh: no one takes them meanwhile)
            for k in range(2):
                s.add(
                    JobRow(
                        id=f"job-re-{k}", kind=JobKind.REANALYSIS, status="running", progress=0.0, params={},
                        dedup_key=f"re:x{k}", owner="t", asset_id=ASSET, attempts=1, node_id="elsewhere",
                        started_at=now, heartbeat_at=now,
                    )
                )  # fmt: skip
            row = s.get(AssetRow, ASSET)
            row.condition = {**row.condition, "records": 999, "reanalysis_pending": 3}  # as a waiting one left it
            s.commit()
        waiting = client.get(url).json()
        assert (waiting["reanalysis_pending"], waiting["records"]) == (2, 999)  # the stored one, the count now
        with writer() as s:  # both ended on nodes that did not compute it
            for k in range(2):
                s.get(JobRow, f"job-re-{k}").status = "done"
            s.commit()
        settled = client.get(url).json()
        assert (settled["reanalysis_pending"], settled["records"]) == (0, 16)


def test_the_count_of_an_asset_s_reanalyses_reads_their_partial_index(tmp_path):
    """The count each ending re-analysis makes under its asset's lock reads ix_jobs_active_reanalysis (migration
    0014), not every active job of the fleet: SQLite's plan of the statement as the session sends it."""
    from sqlalchemy import func

    url = f"sqlite:///{tmp_path}/plan.db"
    migrate(url)
    engine = make_engine(url)
    query = select(func.count()).select_from(JobRow).where(JobRow.asset_id == ASSET, conditions._ACTIVE_REANALYSIS)
    compiled = query.compile(engine)
    with engine.connect() as conn:
        plan = conn.exec_driver_sql(f"EXPLAIN QUERY PLAN {compiled}", tuple(compiled.params.values())).all()
    engine.dispose()
    assert any("ix_jobs_active_reanalysis" in str(step) for step in plan), plan
