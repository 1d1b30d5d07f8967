"""The outbox (app/persistence/outbox.py): what is notified, decided on what the rows are when their transaction
commits, and written with it: a bad record once (not again at its re-analysis), a failed diagnosis and its job,
nothing of a transaction rolled back; and which webhooks a notification reaches."""

from __future__ import annotations

import datetime as dt

import pytest

from app.persistence import outbox
from app.persistence.db import DeliveryRow, DiagnosisRow, JobRow, WebhookRow, make_engine, migrate
from app.persistence.sessions import WriteSessions
from tests.app.test_webhook_delivery import _failed_diagnosis

AT = dt.datetime(2026, 12, 1, 10, 0, tzinfo=dt.UTC)
BAD = {
    "severity": {
        "quality": {
            "level": "bad",
            "reasons": [
                {"code": "clipping", "level": "bad", "message": "clipped at 30 % of its peak", "fix": "lower the gain"},
                {"code": "drift", "level": "uncertain", "message": "a drift", "fix": "-"},
            ],
        }
    }
}
GOOD = {"severity": {"quality": {"level": "good", "reasons": []}}}


@pytest.fixture
def writer(tmp_path):
    url = f"sqlite:///{tmp_path / 'outbox.db'}"
    migrate(url)
    engine = make_engine(url)
    yield WriteSessions(engine)
    engine.dispose()


def _notes(writer, kind=None):
    with writer() as session:
        return list(reversed(outbox.list_notifications(session, kind, None, None, 100)))


def _set(writer, diagnosis_id, **values):
    with writer() as session:
        row = session.get(DiagnosisRow, diagnosis_id)
        for name, value in values.items():
            setattr(row, name, value)
        session.commit()


def test_a_bad_record_is_notified_once_with_what_to_fix(writer):
    with writer() as session:
        _failed_diagnosis(session, 1, AT)
        session.commit()
    assert _notes(writer, "record.quality_bad") == []
    diagnosis = f"dg_{1:024x}"
    _set(writer, diagnosis, status="done", result=BAD, error=None)
    (note,) = _notes(writer, "record.quality_bad")
    assert note.asset_id == "WTG-S" and note.data["diagnosis_id"] == diagnosis
    assert note.data["reasons"] == [
        {"code": "clipping", "message": "clipped at 30 % of its peak", "fix": "lower the gain"}
    ]
    # re-analysed, still bad: nothing new; re-analysed good, then bad again: a new notification
    _set(writer, diagnosis, result={**BAD, "again": True})
    assert len(_notes(writer, "record.quality_bad")) == 1
    _set(writer, diagnosis, result=GOOD)
    _set(writer, diagnosis, result=BAD)
    assert len(_notes(writer, "record.quality_bad")) == 2


def test_a_failed_diagnosis_and_its_job_are_notified_and_a_rolled_back_one_is_not(writer):
    with writer() as session:
        _failed_diagnosis(session, 2, AT)  # written failed: a failure
        session.add(JobRow(id="job_a", kind="diagnosis", status="running", params={}, owner="t", asset_id="WTG-S"))
        session.commit()
    (failed,) = _notes(writer, "diagnosis.failed")
    assert failed.data["diagnosis_id"] == f"dg_{2:024x}" and failed.data["refused"] is False
    with writer() as session:
        job = session.get(JobRow, "job_a")
        job.status, job.error = "failed", {"title": "interrupted too often"}
        session.flush()
        session.rollback()  # the failure did not happen
    assert _notes(writer, "job.failed") == []
    with writer() as session:
        job = session.get(JobRow, "job_a")
        job.status, job.error = "failed", {"title": "interrupted too often"}
        session.commit()
    (note,) = _notes(writer, "job.failed")
    assert note.data == {
        "job_id": "job_a",
        "kind": "diagnosis",
        "asset_id": "WTG-S",
        "error": {"title": "interrupted too often"},
    }
    with writer() as session:  # a later, unrelated commit writes nothing more
        session.get(JobRow, "job_a").progress = 1.0
        session.commit()
    assert len(_notes(writer)) == 2


def _hook(events, asset_ids=None, min_state=None):
    return WebhookRow(id="wh_x", url="https://x", events=events, asset_ids=asset_ids, min_state=min_state)


@pytest.mark.parametrize(
    ("hook", "kind", "asset", "data", "reached"),
    [
        (_hook(["job.failed"]), "job.failed", None, {}, True),
        (_hook(["job.failed"], ["WTG-*"]), "job.failed", None, {}, False),  # of no asset: not an asset filter's
        (_hook(["asset.silent"], ["WTG-*"]), "asset.silent", "WTG-12", {}, True),
        (_hook(["asset.silent"], ["WTG-1"]), "asset.silent", "WTG-12", {}, False),  # an id is exact
        (_hook(["asset.silent"], ["FARM2-*", "WTG-12"]), "asset.silent", "WTG-12", {}, True),
        (_hook(["asset.silent"]), "job.failed", None, {}, False),
        (
            _hook(["asset.state_changed"], None, "watch"),
            "asset.state_changed",
            "A",
            {"from": "normal", "to": "watch"},
            True,
        ),
        (
            _hook(["asset.state_changed"], None, "watch"),
            "asset.state_changed",
            "A",
            {"from": "learning", "to": "normal"},
            False,
        ),
        (
            _hook(["asset.state_changed"], None, "alarm"),
            "asset.state_changed",
            "A",
            {"from": "alarm", "to": "normal"},
            True,
        ),
        (
            _hook(["asset.state_changed"], None, "alarm"),
            "asset.state_changed",
            "A",
            {"from": "normal", "to": "watch"},
            False,
        ),
        (_hook(["asset.silent"], None, "alarm"), "asset.silent", "A", {}, True),  # min_state is for state changes
    ],
)
def test_which_webhooks_a_notification_reaches(hook, kind, asset, data, reached):
    assert outbox.matches(hook, kind, asset, data) is reached


def test_a_disabled_webhook_gets_no_delivery_and_a_new_one_only_what_follows(writer):
    with writer() as session:
        on = outbox.create_webhook(session, "https://a.example", ["asset.silent"], None, None, None, "t")
        off = outbox.create_webhook(session, "https://b.example", ["asset.silent"], None, None, None, "t")
        outbox.update_webhook(session, off.id, {"enabled": False})
        outbox.notify(session, "asset.silent", "WTG-1", {"asset_id": "WTG-1"})
        session.commit()
        late = outbox.create_webhook(session, "https://c.example", ["asset.silent"], None, None, None, "t")
        rows = list(session.query(DeliveryRow))
    assert [r.webhook_id for r in rows] == [on.id] and late.id != on.id


def test_a_savepoint_rolled_back_forgets_only_what_it_took_back(writer):
    """A failure noted before a savepoint is still notified when the savepoint rolls back (the whole transaction's
    rollback forgets it: the test above)."""
    with writer() as session:
        session.add(JobRow(id="job_b", kind="template", status="running", params={}, owner="t"))
        session.commit()
        job = session.get(JobRow, "job_b")
        job.status, job.error = "failed", {"title": "build failed"}
        session.flush()
        with pytest.raises(RuntimeError):
            with session.begin_nested():
                session.add(JobRow(id="job_c", kind="template", status="queued", params={}, owner="t"))
                session.flush()
                raise RuntimeError("the savepoint's work is taken back")
        session.commit()
        assert session.get(JobRow, "job_c") is None
    (note,) = _notes(writer, "job.failed")
    assert note.data["job_id"] == "job_b" and note.asset_id is None
