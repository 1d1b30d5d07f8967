"""An asset's condition through the service (docs/api.md § Condition): learning until a baseline judges its
records, then fused over them; the same whatever order the records arrive in; restarted by a maintenance event;
listed by the fleet; kept on SQLite and PostgreSQL in the transaction that writes a diagnosis.

The turbine is test_baselines.py's (K_γ = 1.25, the nominal gearbox posted): five healthy records make its
baseline, then a healthy record and, two weeks later, four records of planet 2 20 % loose (a growth of about
1.4 %/day from the healthy one, inside the prior's range of rates).
"""

from __future__ import annotations

import pytest

from tests.app.test_baselines import _diagnose, turbine_records  # noqa: F401  (the module's records fixture)
from tests.support.service import start_service

LATER_DAYS = (6,)
LOOSE_DAYS = (20, 21, 22, 23)
COMPARED = ("state", "degree_percent", "interval_percent", "looseness_probability", "records", "since")


def _condition(client, asset: str) -> dict:
    answer = client.get(f"/v1/assets/{asset}/condition")
    assert answer.status_code == 200, answer.text
    return answer.json()


def _history(client, records, asset: str, order: list[tuple[bytes, float, int]]) -> list[str]:
    return [_diagnose(client, data, power, day=day, asset=asset)["id"] for data, power, day in order]


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def turbine_service(request, tmp_path_factory, warm_data_dir, turbine_records):  # noqa: F811
    """A service per backend with WTG-07's baseline set from its five healthy records."""
    from tests.support.postgres import drop_database, fresh_database

    overrides = {}
    if request.param == "postgresql":
        server = request.getfixturevalue("postgres_url")
        overrides["database_url"] = fresh_database(server)
    root = tmp_path_factory.mktemp(f"condition-{request.param}")
    try:
        with start_service(root / "data", warm_from=warm_data_dir, **overrides) as client:
            base = [(data, power, 1 + i) for i, (data, power) in enumerate(turbine_records["base"])]
            client.base_ids = _history(client, turbine_records, "WTG-07", base)
            yield client
    finally:
        if "database_url" in overrides:
            drop_database(overrides["database_url"], via=server)


def test_an_asset_without_a_baseline_is_learning_and_says_what_it_needs(turbine_service):
    """Five records and no baseline: learning, with what each class still needs and the rule it will follow."""
    doc = _condition(turbine_service, "WTG-07")
    assert doc["state"] == "learning" and doc["records"] == 0 and doc["degree_percent"] is None
    # five records of one class: the learned baseline needs three more of it (eight per class)
    assert doc["quality"]["learning"]["records_per_class"] == 8
    assert doc["quality"]["learning"]["classes"] == {"s+0p4": 3}
    assert "0.5" in doc["rule"] and "0.1" in doc["rule"]
    fleet = turbine_service.get("/v1/assets").json()
    (row,) = [a for a in fleet["items"] if a["asset_id"] == "WTG-07"]
    assert row["condition"]["state"] == "learning"


def test_the_condition_follows_the_change_and_is_the_same_in_any_order(turbine_service, turbine_records):  # noqa: F811
    client = turbine_service
    put = client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": client.base_ids})
    assert put.status_code in (200, 201), put.text
    # a baseline and no record judged against it yet: still learning, naming the baseline
    doc = _condition(client, "WTG-07")
    assert doc["state"] == "learning" and doc["quality"]["learning"]["baseline"] == put.json()["id"]
    later = [(*turbine_records["later"], day) for day in LATER_DAYS]
    loose = [(*turbine_records["loose20"], day) for day in LOOSE_DAYS]
    _history(client, turbine_records, "WTG-07", later)
    healthy = _condition(client, "WTG-07")
    assert healthy["state"] == "normal" and healthy["records"] == 1
    assert healthy["looseness_probability"] < 0.05 and healthy["baseline_id"] == put.json()["id"]
    _history(client, turbine_records, "WTG-07", loose)
    grown = _condition(client, "WTG-07")
    assert grown["records"] == 1 + len(LOOSE_DAYS)
    assert grown["looseness_probability"] > 0.9
    lo, hi = grown["interval_percent"]
    assert lo <= 20.0 <= hi
    assert grown["state"] in ("watch", "alarm") and grown["since"] is not None
    assert grown["history"][0]["from"] == "normal"
    # the same records of a twin turbine, the loose ones first and one twice: the same condition
    twin_base = [(data, power, 1 + i) for i, (data, power) in enumerate(turbine_records["base"])]
    twin_ids = _history(client, turbine_records, "WTG-07b", twin_base)
    assert client.put("/v1/assets/WTG-07b/baseline", json={"diagnosis_ids": twin_ids}).status_code in (200, 201)
    _history(client, turbine_records, "WTG-07b", [*reversed(loose), *later, loose[0]])
    twin = _condition(client, "WTG-07b")
    assert {k: twin[k] for k in COMPARED} == {k: grown[k] for k in COMPARED}
    fleet = client.get("/v1/assets").json()
    (row,) = [a for a in fleet["items"] if a["asset_id"] == "WTG-07"]
    assert row["condition"] == {k: grown[k] for k in COMPARED}


def test_a_maintenance_event_restarts_the_condition(turbine_service, turbine_records):  # noqa: F811
    client = turbine_service
    before = _condition(client, "WTG-07")
    assert before["records"] >= 1
    event = client.post("/v1/assets/WTG-07/events", json={"type": "maintenance", "at": "2026-11-24T08:00:00Z"})
    assert event.status_code == 201, event.text
    after = _condition(client, "WTG-07")
    assert after["state"] == "learning" and after["records"] == 0
    assert after["episode_start"] == "2026-11-24T08:00:00Z"
    data, power = turbine_records["later"]
    _diagnose(client, data, power, day=25, asset="WTG-07")
    fresh = _condition(client, "WTG-07")
    assert fresh["state"] == "normal" and fresh["records"] == 1 and fresh["history"] == []


def test_each_change_of_state_is_notified_once_in_its_transaction(turbine_service):
    """The outbox (docs/api.md § Notifications) holds one asset.state_changed per change of the fused state,
    written with the diagnosis or event that made it: for WTG-07, learning → normal → watch or alarm (its loose
    records), then back to learning at its maintenance, then normal; each one leaves the state the one before
    it entered."""
    answer = turbine_service.get("/v1/notifications", params={"type": "asset.state_changed", "asset_id": "WTG-07"})
    assert answer.status_code == 200, answer.text
    changes = [n["data"] for n in reversed(answer.json()["items"])]
    steps = [(c["from"], c["to"]) for c in changes]
    assert steps[0] == ("learning", "normal") and steps[-2:] == [(steps[-2][0], "learning"), ("learning", "normal")]
    assert steps[1][0] == "normal" and steps[1][1] in ("watch", "alarm")
    assert all(a[1] == b[0] for a, b in zip(steps, steps[1:], strict=False)), steps
    assert all(c["asset_id"] == "WTG-07" for c in changes)
    entered = [c for c in changes if c["to"] in ("watch", "alarm")]
    assert entered[0]["looseness_probability"] > 0.5 and entered[0]["since"] is not None


def test_planetscope_asset_show(turbine_service, monkeypatch, capsys):
    """The command prints the fleet row with the whole condition, as the route serves it; an asset without a
    diagnosis is exit 2, named."""
    import json

    from app.cli import main

    client = turbine_service
    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(client.settings.data_dir))
    monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", client.settings.sqlalchemy_url)
    assert main(["asset", "show", "WTG-07"]) == 0
    shown = json.loads(capsys.readouterr().out)
    served = _condition(client, "WTG-07")
    assert shown["asset_id"] == "WTG-07" and shown["condition"]["state"] == served["state"]
    assert shown["condition"]["records"] == served["records"] and shown["condition"]["rule"] == served["rule"]
    assert main(["asset", "show", "WTG-nobody"]) == 2
    assert "WTG-nobody" in capsys.readouterr().err


def _wait_condition(client, asset: str, records: int, timeout_s: float = 180.0) -> dict:
    """The asset's condition once it rests on ``records`` records (re-judged records are re-analyses that run
    after the posts were answered)."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        doc = _condition(client, asset)
        if doc["records"] == records or time.monotonic() > deadline:
            return doc
        time.sleep(0.3)


def test_an_asset_learns_its_baseline_and_any_arrival_order_ends_in_the_same_condition(
    turbine_service,
    turbine_records,  # noqa: F811
):
    """No baseline set by hand: WTG-L learns one from its first eight records of the class (the five healthy
    records and three more days of them), says what it still needs until then, and judges its later records
    against it. WTG-M gets the same records backwards (a SCADA backfill): the loose ones first, judged alone,
    then the healthy ones that make its baseline; the records after the learned window are judged again, and
    its condition ends where WTG-L's is."""
    client = turbine_service
    base = turbine_records["base"]
    window = [(*base[i % len(base)], 1 + i) for i in range(8)]
    later = [(*turbine_records["later"], day) for day in LATER_DAYS + (9,)]
    loose = [(*turbine_records["loose20"], day) for day in LOOSE_DAYS]
    _history(client, turbine_records, "WTG-L", window[:7])
    doc = _condition(client, "WTG-L")
    assert doc["state"] == "learning"
    assert doc["quality"]["learning"]["classes"] == {"s+0p4": 1}
    assert client.get("/v1/assets/WTG-L/baseline").status_code == 404
    _history(client, turbine_records, "WTG-L", window[7:])
    learned = client.get("/v1/assets/WTG-L/baseline")
    assert learned.status_code == 200 and learned.json()["selection"]["learned"] is True
    assert len(learned.json()["records"]) == 8
    assert _condition(client, "WTG-L")["state"] == "learning"  # the window itself is the reference
    _history(client, turbine_records, "WTG-L", later + loose)
    in_order = _condition(client, "WTG-L")
    assert in_order["records"] == len(later) + len(loose)
    assert in_order["state"] in ("watch", "alarm") and in_order["looseness_probability"] > 0.9
    # backwards
    _history(client, turbine_records, "WTG-M", [*reversed(loose), *reversed(later), *reversed(window)])
    backfilled = _wait_condition(client, "WTG-M", in_order["records"])
    assert {k: backfilled[k] for k in COMPARED} == {k: in_order[k] for k in COMPARED}
    # a hand-set baseline overrides the learned one (its records then need judging again to count: none do
    # yet); removing it learns the same baseline again, and the records count again
    learned_m = client.get("/v1/assets/WTG-M/baseline").json()
    assert learned_m["selection"]["learned"] is True
    five = [r["diagnosis_id"] for r in learned_m["records"]][:5]
    by_hand = client.put("/v1/assets/WTG-M/baseline", json={"diagnosis_ids": five})
    assert by_hand.status_code in (200, 201), by_hand.text
    later_m = _condition(client, "WTG-M")
    assert later_m["baseline_id"] == by_hand.json()["id"] and later_m["quality"]["learning"]["learned"] is False
    assert client.delete("/v1/assets/WTG-M/baseline").status_code == 204
    relearned = client.get("/v1/assets/WTG-M/baseline").json()
    assert relearned["selection"]["learned"] is True and relearned["id"] != learned_m["id"]
    assert {k: _condition(client, "WTG-M")[k] for k in COMPARED} == {k: in_order[k] for k in COMPARED}


def test_the_trend_draws_the_fused_band_and_the_events(turbine_service):
    """The trend's JSON carries the condition's band over time and the asset's events, oldest first; its PNG
    draws them (the image differs from the same trend without them)."""
    from app.web.plots import render_trend_png

    client = turbine_service
    doc = client.get("/v1/assets/WTG-L/trend").json()
    band = doc["condition"]["path"]
    assert band and band[-1]["degree_percent"] == _condition(client, "WTG-L")["degree_percent"]
    assert all(p["interval_percent"][0] <= p["degree_percent"] <= p["interval_percent"][1] for p in band)
    events = client.get("/v1/assets/WTG-07/trend").json()["events"]
    assert [(e["type"], e["at"]) for e in events] == [("maintenance", "2026-11-24T08:00:00Z")]
    png = client.get("/v1/assets/WTG-L/trend", headers={"Accept": "image/png"})
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    bare = render_trend_png(doc["points"], asset_id="WTG-L")
    drawn = render_trend_png(doc["points"], asset_id="WTG-L", condition=doc["condition"], events=events)
    assert drawn != bare


@pytest.mark.slow  # ten re-analyses per backend (a minute or more); CI runs it
def test_a_reanalysis_gives_stored_diagnoses_their_evidence_and_the_condition_back(
    turbine_service, monkeypatch, capsys
):
    """Diagnoses analysed before the condition existed carry no change likelihood (migration 0011): ``planetscope
    reanalyze`` gives them one, and the condition comes back to what the records say. Here the twin's results lose
    their likelihood as such a database would have them (its evidence and condition go with it, through the
    hooks)."""
    import copy
    import json

    from sqlalchemy import select

    from app.cli import main
    from app.persistence.db import ConditionEvidenceRow, DiagnosisRow

    client = turbine_service
    before = _condition(client, "WTG-07b")
    assert before["records"] >= 5 and before["state"] in ("watch", "alarm")
    with client.app.state.writer() as session:
        for row in session.scalars(select(DiagnosisRow).where(DiagnosisRow.asset_id == "WTG-07b")):
            old = copy.deepcopy(row.result)
            (old.get("severity", {}).get("baseline") or {}).pop("likelihood", None)
            row.result = old
        session.commit()
        assert session.scalar(select(ConditionEvidenceRow).where(ConditionEvidenceRow.asset_id == "WTG-07b")) is None
    assert _condition(client, "WTG-07b")["state"] == "learning"  # nothing counts: no record carries evidence
    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(client.settings.data_dir))
    monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", client.settings.sqlalchemy_url)
    assert main(["reanalyze", "--asset", "WTG-07b", "--all"]) == 0
    queued = json.loads(capsys.readouterr().out)
    assert queued["queued"] == queued["selected"] > before["records"]  # the baseline's own records too
    # re-analyses run after every other job: on a busy machine (CI) ten of them take minutes
    after = _wait_condition(client, "WTG-07b", before["records"], timeout_s=300.0)
    assert {k: after[k] for k in COMPARED} == {k: before[k] for k in COMPARED}
    fleet = {a["asset_id"]: a for a in client.get("/v1/assets").json()["items"]}
    assert fleet["WTG-07b"]["condition"] == {k: before[k] for k in COMPARED}
