"""Asset events (docs/api.md, "POST /v1/assets/{asset_id}/events"): what was done to a turbine, recorded once per
asset, type and time, on SQLite and PostgreSQL, through the API and the command line."""

from __future__ import annotations

import concurrent.futures
import datetime as dt

import pytest

from tests.app.test_service_auth import KeyRing
from tests.support.service import start_service

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

EVENT = {"type": "bearing_replaced", "at": "2026-11-03T08:00:00Z", "note": "planet 2 bearing, work order 4471"}


@pytest.fixture(params=["sqlite", "postgresql"])
def keyed(request, tmp_path):
    """A keyed service (no pool needed: events are rows) with ``admin``, ``ingest`` on WTG-07, ``other`` (ingest on
    WTG-08) and ``reader`` (read on WTG-07)."""
    backend = {} if request.param == "sqlite" else {"database_url": request.getfixturevalue("fresh_postgres_url")}
    ring = KeyRing(tmp_path / "keys.json")
    keys = {
        "admin": ring.create("admin", ["admin"]),
        "ingest": ring.create("scada-07", ["ingest", "read"], ["WTG-07"]),
        "other": ring.create("scada-08", ["ingest", "read"], ["WTG-08"]),
        "reader": ring.create("viewer", ["read"], ["WTG-07"]),
    }
    with start_service(tmp_path / "data", api_keys_file=ring.path, workers=1, **backend) as client:
        client.keys = keys
        yield client


def _post(client, body, key="ingest", asset="WTG-07"):
    return client.post(f"/v1/assets/{asset}/events", json=body, headers=client.keys[key])


def test_an_event_is_recorded_once_and_listed_newest_first(keyed):
    first = _post(keyed, EVENT)
    assert first.status_code == 201, first.text
    event = first.json()
    assert event["id"].startswith("ev_") and event["created_by"].startswith("scada-07")  # the key's name
    assert event["type"] == "bearing_replaced" and event["note"] == EVENT["note"]
    assert dt.datetime.fromisoformat(event["at"]) == dt.datetime(2026, 11, 3, 8, tzinfo=dt.UTC)
    # the same event again, with the time in another zone: the same row, 200
    again = _post(keyed, {**EVENT, "at": "2026-11-03T09:00:00+01:00"}, key="admin")
    assert again.status_code == 200 and again.json()["id"] == event["id"]
    later = _post(keyed, {"type": "maintenance", "at": "2026-12-01T07:30:00Z"})
    assert later.status_code == 201
    listed = keyed.get("/v1/assets/WTG-07/events", headers=keyed.keys["reader"])
    assert listed.status_code == 200
    assert [e["type"] for e in listed.json()["items"]] == ["maintenance", "bearing_replaced"]
    since = keyed.get(
        "/v1/assets/WTG-07/events", params={"since": "2026-11-15T00:00:00Z"}, headers=keyed.keys["reader"]
    ).json()
    assert [e["type"] for e in since["items"]] == ["maintenance"]
    assert keyed.get("/v1/assets/WTG-08/events", headers=keyed.keys["other"]).json() == {"items": []}


def test_the_same_event_with_another_note_is_a_conflict(keyed):
    assert _post(keyed, EVENT).status_code == 201
    clash = _post(keyed, {**EVENT, "note": "another note"})
    assert clash.status_code == 409 and clash.headers["content-type"].startswith("application/problem+json")
    assert "another note" in clash.json()["detail"]


def test_concurrent_posts_of_one_event_record_one_row(keyed):
    with concurrent.futures.ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(lambda _: _post(keyed, EVENT), range(16)))
    assert sorted(a.status_code for a in answers) == [200] * 15 + [201]
    assert len({a.json()["id"] for a in answers}) == 1
    assert len(keyed.get("/v1/assets/WTG-07/events", headers=keyed.keys["reader"]).json()["items"]) == 1


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({**EVENT, "type": "repainted"}, "type"),
        ({**EVENT, "at": "2026-11-03T08:00:00"}, "at"),  # no zone
        ({**EVENT, "at": "2999-01-01T00:00:00Z"}, "at"),  # in the future
        ({**EVENT, "note": "x" * 501}, "note"),
        ({"type": "maintenance"}, "at"),
        ({**EVENT, "by": "me"}, "by"),
    ],
)
def test_a_bad_event_is_422_naming_its_field_and_stores_nothing(keyed, body, field):
    answer = _post(keyed, body)
    assert answer.status_code == 422, answer.text
    assert field in answer.json()["detail"], answer.json()
    assert keyed.get("/v1/assets/WTG-07/events", headers=keyed.keys["reader"]).json() == {"items": []}


def test_who_may_record_and_read_events(keyed):
    assert _post(keyed, EVENT, key="reader").status_code == 403  # read only
    assert _post(keyed, EVENT, key="other").status_code == 403  # another asset
    assert keyed.get("/v1/assets/WTG-07/events", headers=keyed.keys["other"]).status_code == 403
    assert keyed.post("/v1/assets/WTG-07/events", json=EVENT).status_code == 401
    assert _post(keyed, EVENT, key="admin", asset="bad id").status_code == 422  # the path pattern of an asset id


def test_planetscope_events_add_and_list(tmp_path, monkeypatch, capsys):
    import json

    from app.cli import EXIT_BAD_INPUT, main

    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("PLANETSCOPE_DATABASE_URL", raising=False)
    add = ["events", "add", "WTG-07", "--type", "sensor_replaced", "--at", "2026-10-01T12:00:00Z"]
    assert main([*add, "--note", "new accelerometer"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["created"] is True and first["created_by"] == "command line"
    assert main([*add, "--note", "new accelerometer"]) == 0
    assert json.loads(capsys.readouterr().out) == {**first, "created": False}
    assert main([*add, "--note", "other"]) == EXIT_BAD_INPUT
    assert "another note" in capsys.readouterr().err
    assert main(["events", "add", "WTG-07", "--type", "maintenance", "--at", "2999-01-01T00:00:00Z"]) == EXIT_BAD_INPUT
    assert "--at" in capsys.readouterr().err
    assert main(["events", "list", "WTG-07"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [e["id"] for e in listed] == [first["id"]]
