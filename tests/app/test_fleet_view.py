"""The fleet view (issue #26 item 1): ``GET /v1/assets`` sorted, filtered, paged and counted by the service over the
whole fleet, ``GET /v1/assets/trends`` for a page's sparklines, and the ``assets`` table behind them, kept in step
with the diagnoses (app/jobs/fleet.py), on SQLite and on a real PostgreSQL server.

The fleets are written straight into the database (tests/support/fleet.py): 3 012 assets in about a second,
where posting them would be 3 012 diagnoses. The console's side, 10 000 assets in Chromium, is in
tests/app/test_console_browser.py; the load time is measured by benchmarks/fleet_console.py.
"""

from __future__ import annotations

import concurrent.futures
import datetime as dt
import threading
from collections import Counter
from typing import Any

import pytest
from sqlalchemy import event, select

from app.persistence.assets import NO_DEGREE, STATE_RANK
from tests.support.fleet import LATEST, Asset, big_fleet, seed_fleet

BIG = 3012
#: the one alarm of the big fleet: beyond the 2000 assets the console read, and in the middle of the id order
BIG_ALARM = "WTG-02711"


def _day(n: int) -> dt.datetime:
    return LATEST - dt.timedelta(days=n)


#: a small fleet for the sorts and filters: every state (no verdict, pending and failed among them), every cause,
#: ties of degree and of time, a negative degree (a change since a baseline), histories of 1 to 4 diagnoses
SMALL = [
    Asset("T-00", "alarm", 62.0, "looseness", 0.95, history=2),
    Asset("T-01", "alarm", 62.0, "looseness", 0.91, history=1, latest=_day(2)),
    Asset("T-02", "alarm", 80.0, "looseness", 0.97, history=4),
    Asset("T-03", "watch", 25.0, "looseness", 0.55, history=3, latest=_day(1)),
    Asset("T-04", "watch", 30.0, "load_sharing", 0.60),
    Asset("T-05", "watch", 30.0, "torque_ripple", 0.50, history=2, latest=_day(5)),
    Asset("T-06", "watch", 41.0, "unexplained", 0.70),
    Asset("T-07", None, 5.0, "unexplained", 0.80, latest=_day(3)),
    Asset("T-08", None, None, None),
    Asset("T-09", "pending", None, None, history=2),
    Asset("T-10", "pending", None, None, latest=_day(7)),
    Asset("T-11", "failed", None, None, history=3),
    Asset("T-12", "failed", None, None, latest=_day(1)),
    *[
        Asset(f"T-{i}", "normal", float(i % 4), ("healthy", "load_sharing")[i % 2], 0.8, history=1 + i % 3)
        for i in range(13, 27)
    ],
    Asset("T-27", "normal", -3.0, "healthy", 0.9, latest=_day(2)),
    Asset("T_ONE", "normal", 1.0, "healthy", 0.9),  # `_` is a LIKE wildcard: the prefix "T_" is this asset alone
    Asset("t-lower", "watch", 22.0, "looseness", 0.6),
]
SORTS = ["state", "degree", "asset_id", "latest_measured_at", "diagnoses", "cause"]


# ------------------------------------------------------------------ the services, one per database
@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def fleet_service(request, tmp_path_factory):
    """A keyed service on SQLite or PostgreSQL holding the small fleet and the 3 012-asset one; its default key is
    an admin's, ``client.two`` the headers of a read key granted T-00 and T_ONE only."""
    from app.access.keys import KeyStore
    from tests.support.postgres import drop_database, fresh_database
    from tests.support.service import start_service

    root = tmp_path_factory.mktemp(f"fleet-{request.param}")
    store = KeyStore(root / "keys.json")
    admin = store.create("admin", ["admin"], ["*"])
    two = store.create("two", ["read"], ["T-00", "T_ONE"])
    url, server = None, None
    if request.param == "postgresql":
        server = request.getfixturevalue("postgres_url")
        url = fresh_database(server)
    try:
        with start_service(root / "data", workers=1, api_keys_file=root / "keys.json", database_url=url) as client:
            client.headers["Authorization"] = f"Bearer {admin}"
            client.two = {"Authorization": f"Bearer {two}"}
            client.backend = request.param
            seed_fleet(client.app.state.writer, SMALL)
            seed_fleet(client.app.state.writer, big_fleet(BIG, alarm_at=int(BIG_ALARM[4:])))
            yield client
    finally:
        if url is not None:
            drop_database(url, via=server)


class Statements:
    """The SQL statements the service's engine runs that name ``needle`` (the job runner's own polling aside)."""

    def __init__(self, engine: Any, needle: str):
        self.engine, self.needle, self.seen = engine, needle, []

    def _record(self, _conn, _cursor, statement, _params, _context, _many) -> None:
        if self.needle in statement:
            self.seen.append(statement)

    def __enter__(self) -> list[str]:
        event.listen(self.engine, "before_cursor_execute", self._record)
        return self.seen

    def __exit__(self, *_: Any) -> None:
        event.remove(self.engine, "before_cursor_execute", self._record)


def _all_pages(client: Any, headers: dict | None = None, **params: Any) -> tuple[list[dict], list[dict]]:
    """Every item of ``GET /v1/assets`` with ``params``, page by page; (items, the answers)."""
    items, answers, cursor = [], [], None
    while True:
        answer = client.get("/v1/assets", params={**params, **({"cursor": cursor} if cursor else {})}, headers=headers)
        assert answer.status_code == 200, answer.text
        body = answer.json()
        answers.append(body)
        items += body["items"]
        cursor = body["next_cursor"]
        if not cursor:
            return items, answers


# ------------------------------------------------------------------ the regression
def test_a_fleet_of_3012_assets_puts_its_one_alarm_first_and_counts_every_asset(fleet_service):
    """3 012 assets, one in alarm: the console showed 2000 rows, "2000 assets: 2000 normal", and no alarm (it read
    the fleet in the id order, 2000 at most, and counted what it had read). The fleet is now sorted and counted
    by the service: the alarm is the first item of the first page, the counts are exact over every page, and the
    alarm filter lists it; each page is one query, and the counts one more."""
    client = fleet_service
    engine = client.app.state.engine
    with Statements(engine, "assets") as statements:
        first = client.get("/v1/assets", params={"asset_prefix": "WTG-"})
    assert first.status_code == 200, first.text
    body = first.json()
    assert body["items"][0]["asset_id"] == BIG_ALARM and body["items"][0]["state"] == "alarm"
    assert body["items"][0]["degree_percent"] == 62.0 and body["items"][0]["cause"] == "looseness"
    assert body["total"] == BIG
    assert body["counts"] == {"alarm": 1, "watch": 0, "normal": BIG - 1, "no_verdict": 0, "pending": 0, "failed": 0}
    assert len(body["items"]) == 100 and body["next_cursor"]
    assert len(statements) == 2, statements  # the page, and the counts

    alarms = client.get("/v1/assets", params={"asset_prefix": "WTG-", "state": "alarm"}).json()
    assert [a["asset_id"] for a in alarms["items"]] == [BIG_ALARM] and alarms["next_cursor"] is None
    assert alarms["total"] == 1 and alarms["counts"] == body["counts"]

    items, answers = _all_pages(client, asset_prefix="WTG-", limit=500)
    ids = [a["asset_id"] for a in items]
    assert len(ids) == len(set(ids)) == BIG and len(answers) == 7
    assert all(a["total"] == BIG and a["counts"] == body["counts"] for a in answers)
    # after the alarm, the normal assets by degree (highest first), then by id
    rest = sorted((a for a in big_fleet(BIG) if a.asset_id != BIG_ALARM), key=lambda a: (-a.degree_percent, a.asset_id))
    assert ids == [BIG_ALARM, *[a.asset_id for a in rest]]


# ------------------------------------------------------------------ sorting and paging
def _expected(sort: str, fleet: list[Asset]) -> list[str]:
    """The order of ``sort`` worked out here: its key, then the ties (most severe state, highest degree, id)."""
    name, descending = sort.lstrip("-"), sort.startswith("-")

    def value(asset: Asset, key: str) -> Any:
        state = (asset.state or "no_verdict") if asset.state not in ("pending", "failed") else asset.state
        done = asset.state not in ("pending", "failed")
        return {
            "state": STATE_RANK[state],
            "degree": asset.degree_percent if done and asset.degree_percent is not None else NO_DEGREE,
            "asset_id": asset.asset_id,
            "latest_measured_at": asset.latest,
            "diagnoses": asset.history,
            "cause": (asset.cause or "") if done else "",
        }[key]

    keys = [
        (name, descending),
        *((k, d) for k, d in (("state", True), ("degree", True), ("asset_id", False)) if k != name),
    ]
    ordered = list(fleet)
    for key, desc in reversed(keys):  # stable sorts, the last key first
        ordered.sort(key=lambda a, key=key: value(a, key), reverse=desc)
    return [a.asset_id for a in ordered]


@pytest.mark.parametrize("sort", [*SORTS, *(f"-{s}" for s in SORTS)])
def test_every_sort_pages_through_the_fleet_in_its_order(fleet_service, sort):
    """Pages of 4 in each order, ascending and descending, follow one another without a gap or a repeat across
    ties, absent causes and degrees, and a negative degree; each page is one query."""
    client = fleet_service
    with Statements(client.app.state.engine, "assets") as statements:
        items, answers = _all_pages(client, asset_prefix="T", sort=sort, limit=4)
    assert [a["asset_id"] for a in items] == _expected(sort, SMALL)
    assert len(answers) == -(-len(SMALL) // 4) and len(statements) == 2 * len(answers)
    assert {a["total"] for a in answers} == {len(SMALL)}


@pytest.mark.parametrize("sort", ["condition", "-condition"])
def test_the_condition_sort_pages_through_the_fleet_in_its_order(fleet_service, sort):
    """By the fused condition's state (alarm, watch, normal, learning, not computed), ties as every sort's: pages
    of 4 without a gap or a repeat, in the order worked out here from what the service serves."""
    from sqlalchemy import update

    from app.persistence.conditions import CONDITION_RANK
    from app.persistence.db import AssetRow

    client = fleet_service
    # conditions as the service keeps them (the seeded diagnoses carry no change likelihood): one watch, a few
    # learning, the rest not computed
    with client.app.state.writer() as session:
        for asset_id, state in (("T-05", "watch"), ("T-00", "learning"), ("T-03", "learning"), ("T-11", "normal")):
            session.execute(
                update(AssetRow)
                .where(AssetRow.asset_id == asset_id)
                .values(
                    condition={"state": state, "records": 0},
                    condition_state=state,
                    condition_rank=CONDITION_RANK[state],
                )
            )
        session.commit()
    items, _ = _all_pages(client, asset_prefix="T", sort=sort, limit=4)
    assert len(items) == len(SMALL)
    by_default = {a["asset_id"]: i for i, a in enumerate(_all_pages(client, asset_prefix="T", limit=100)[0])}

    def rank(a: dict) -> int:
        return CONDITION_RANK.get((a.get("condition") or {}).get("state"), 0)

    # the default order is the ties' order (state, degree, id): within a condition rank the pages keep it
    expected = sorted(items, key=lambda a: (-rank(a) if sort.startswith("-") else rank(a), by_default[a["asset_id"]]))
    assert [a["asset_id"] for a in items] == [a["asset_id"] for a in expected]
    assert {rank(a) for a in items} == {0, 1, 2, 3}
    assert (items[0]["asset_id"] if sort.startswith("-") else items[-1]["asset_id"]) == "T-05"


def test_the_default_sort_is_the_most_severe_first(fleet_service):
    items, _ = _all_pages(fleet_service, asset_prefix="T")
    assert [a["asset_id"] for a in items] == _expected("-state", SMALL)
    assert [a["state"] for a in items[:4]] == ["alarm"] * 3 + ["watch"]
    served = {a["asset_id"]: a for a in items}
    assert served["T-07"]["state"] is None and served["T-07"]["degree_percent"] == 5.0  # no verdict
    assert served["T-09"]["state"] == "pending" and served["T-09"]["degree_percent"] is None
    assert served["T-02"]["diagnoses"] == 4 and served["T-02"]["interval_percent"] == [75.0, 85.0]
    assert served["T-02"]["cause"] == "looseness" and served["T-02"]["cause_probability"] == 0.97
    assert served["T-11"]["cause"] is None and served["T-11"]["latest_diagnosis_id"].startswith("dg_")


def test_a_cursor_serves_its_own_sort_only(fleet_service):
    """A cursor of one sort passed with another, or one this service did not give, is a 422 naming ``cursor``."""
    import base64
    import json

    client = fleet_service
    cursor = client.get("/v1/assets", params={"sort": "-degree", "limit": 2}).json()["next_cursor"]
    other = client.get("/v1/assets", params={"sort": "asset_id", "cursor": cursor})
    assert other.status_code == 422 and other.json()["errors"][0]["loc"] == ["query", "cursor"]

    def forged(values: Any, sort: str = "-state") -> str:
        raw = json.dumps({"s": sort, "k": values}).encode()
        return base64.urlsafe_b64encode(raw).decode().rstrip("=")

    when = "latest_measured_at"
    for bad, sort in (
        (forged([3, 1.0]), "-state"),  # too few values
        (forged([2**70, 1.0, "T-00"]), "-state"),  # an integer no database column holds
        (forged(["3", 1.0, "T-00"]), "-state"),  # a string for the state's rank
        (forged([3, float("nan"), "T-00"]), "-state"),
        (forged([3, 1.0, "T-\u000000"]), "-state"),  # a NUL, which PostgreSQL refuses in a string
        (forged(["gremlins", 3, 1.0, "T-00"], "cause"), "cause"),
        (forged(["2026-12-01T10:00:00", 3, 1.0, "T-00"], when), when),  # a time without a zone
        (forged(["0001-01-01T00:00:00+01:00", 3, 1.0, "T-00"], when), when),  # before the service's years
        (forged(["yesterday", 3, 1.0, "T-00"], when), when),
        ("not-a-cursor", "-state"),
    ):
        answer = client.get("/v1/assets", params={"cursor": bad, "sort": sort})
        assert answer.status_code == 422, (bad, answer.text)
        assert answer.json()["errors"][0]["loc"] == ["query", "cursor"]


# ------------------------------------------------------------------ filters and counts
def _counts(fleet: list[Asset]) -> dict[str, int]:
    names = Counter((a.state or "no_verdict") for a in fleet)
    return {s: names.get(s, 0) for s in STATE_RANK}


@pytest.mark.parametrize(
    ("params", "selected"),
    [
        ({"state": "watch"}, lambda a: a.state == "watch"),
        ({"state": ["alarm", "watch"]}, lambda a: a.state in ("alarm", "watch")),
        ({"state": "no_verdict"}, lambda a: a.state is None),
        ({"state": "failed"}, lambda a: a.state == "failed"),
        ({"cause": "looseness"}, lambda a: a.cause == "looseness"),
        ({"cause": ["load_sharing", "torque_ripple"]}, lambda a: a.cause in ("load_sharing", "torque_ripple")),
        ({"min_degree_percent": 30}, lambda a: a.degree_percent is not None and a.degree_percent >= 30),
        ({"min_degree_percent": -5}, lambda a: a.degree_percent is not None),
        ({"state": "watch", "min_degree_percent": 30}, lambda a: a.state == "watch" and a.degree_percent >= 30),
        ({"cause": "looseness", "state": "alarm"}, lambda a: a.cause == "looseness" and a.state == "alarm"),
    ],
)
def test_filters_select_and_count_over_the_whole_filtered_fleet(fleet_service, params, selected):
    """Each filter lists exactly the assets it names, in the default order; ``total`` is their number and
    ``counts`` the states of the assets the other filters select (the state filter set aside)."""
    answer = fleet_service.get("/v1/assets", params={"asset_prefix": "T", "limit": 500, **params})
    assert answer.status_code == 200, answer.text
    body = answer.json()
    wanted = [a for a in SMALL if selected(a)]
    assert [a["asset_id"] for a in body["items"]] == [
        i for i in _expected("-state", SMALL) if i in {a.asset_id for a in wanted}
    ]
    assert body["total"] == len(wanted)
    others = {k: v for k, v in params.items() if k != "state"}
    beside = [a for a in SMALL if not others or all(_one(a, k, v) for k, v in others.items())]
    assert body["counts"] == _counts(beside)


def _one(asset: Asset, name: str, value: Any) -> bool:
    if name == "cause":
        return asset.cause in (value if isinstance(value, list) else [value])
    return asset.degree_percent is not None and asset.degree_percent >= value


def test_the_prefix_is_a_prefix_in_any_case_and_its_characters_are_literal(fleet_service):
    client = fleet_service

    def ids(prefix: str) -> list[str]:
        return sorted(a["asset_id"] for a in _all_pages(client, asset_prefix=prefix, limit=500)[0])

    assert ids("t-1") == [f"T-{i}" for i in range(10, 20)]
    assert ids("T-LOW") == ids("t-lower") == ["t-lower"]
    assert ids("T_") == ["T_ONE"]  # not T-… : `_` is not a wildcard
    assert ids("t") == sorted(a.asset_id for a in SMALL)
    assert ids("WTG-0271") == [f"WTG-0271{i}" for i in range(10)]
    assert client.get("/v1/assets", params={"asset_prefix": "ZZ"}).json() == {
        "items": [],
        "next_cursor": None,
        "total": 0,
        "counts": dict.fromkeys(STATE_RANK, 0),
    }


def test_a_key_sees_and_counts_its_own_assets_only(fleet_service):
    client = fleet_service
    body = client.get("/v1/assets", headers=client.two).json()
    assert [a["asset_id"] for a in body["items"]] == ["T-00", "T_ONE"]
    assert body["total"] == 2 and body["counts"]["alarm"] == 1 and body["counts"]["normal"] == 1
    assert sum(body["counts"].values()) == 2


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"state": "broken"}, "state"),
        ({"cause": "gremlins"}, "cause"),
        ({"min_degree_percent": "nan"}, "min_degree_percent"),
        ({"min_degree_percent": "inf"}, "min_degree_percent"),
        ({"min_degree_percent": 101}, "min_degree_percent"),
        ({"asset_prefix": "WTG 0"}, "asset_prefix"),
        ({"asset_prefix": "%"}, "asset_prefix"),
        ({"asset_prefix": "A" * 65}, "asset_prefix"),
        ({"asset_prefix": ""}, "asset_prefix"),
        ({"sort": "severity"}, "sort"),
        ({"limit": 0}, "limit"),
        ({"limit": 501}, "limit"),
    ],
)
def test_a_bad_fleet_query_is_a_422_naming_its_field(fleet_service, params, field):
    answer = fleet_service.get("/v1/assets", params=params)
    assert answer.status_code == 422, answer.text
    assert answer.headers["content-type"].startswith("application/problem+json")
    assert answer.json()["errors"][0]["loc"][:2] == ["query", field]


# ------------------------------------------------------------------ the sparklines, in one request
def test_the_recent_trends_of_a_page_come_in_one_query(fleet_service):
    client = fleet_service
    with Statements(client.app.state.engine, "ORDER BY measured_at DESC, id DESC LIMIT") as statements:
        answer = client.get(
            "/v1/assets/trends", params={"asset_id": ["T-02", "T-08", "NOPE", "T-02", "T-09"], "limit": 3}
        )
    assert answer.status_code == 200, answer.text
    items = answer.json()["items"]
    assert [t["asset_id"] for t in items] == ["T-02", "T-08", "NOPE", "T-09"]  # as asked, each once
    assert len(statements) == 1
    t02 = items[0]["points"]
    assert [p["measured_at"] for p in t02] == [f"2026-11-{d}T10:00:00Z" for d in (29, 30)] + ["2026-12-01T10:00:00Z"]
    assert t02[-1]["state"] == "alarm" and t02[-1]["degree_percent"] == 80.0 and t02[0]["state"] == "normal"
    assert items[1]["points"][0]["state"] is None and items[1]["points"][0]["status"] == "done"
    assert items[2]["points"] == []
    assert [p["status"] for p in items[3]["points"]] == ["done", "pending"]
    page = client.get("/v1/assets", params={"limit": 100}).json()["items"]
    everyone = client.get("/v1/assets/trends", params={"asset_id": [a["asset_id"] for a in page]})
    assert everyone.status_code == 200 and len(everyone.json()["items"]) == 100
    assert all(t["points"] for t in everyone.json()["items"])


def test_the_recent_trends_are_bounded_and_granted(fleet_service):
    client = fleet_service
    too_many = client.get("/v1/assets/trends", params={"asset_id": [f"WTG-{i:05d}" for i in range(101)]})
    assert too_many.status_code == 422 and too_many.json()["errors"][0]["loc"] == ["query", "asset_id"]
    bad = client.get("/v1/assets/trends", params={"asset_id": ["T-00", "../etc"]})
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"] == ["query", "asset_id", 1]
    for params in ({}, {"asset_id": "T-00", "limit": 0}, {"asset_id": "T-00", "limit": 101}):
        answer = client.get("/v1/assets/trends", params=params)
        assert answer.status_code == 422, (params, answer.text)
    refused = client.get("/v1/assets/trends", params={"asset_id": ["T-00", "T-01"]}, headers=client.two)
    assert refused.status_code == 403 and "T-01" in refused.json()["detail"]
    mine = client.get("/v1/assets/trends", params={"asset_id": ["T_ONE", "T-00"]}, headers=client.two)
    assert mine.status_code == 200 and [len(t["points"]) for t in mine.json()["items"]] == [1, 2]


# ------------------------------------------------------------------ the assets table follows the diagnoses
@pytest.fixture(params=["sqlite", "postgresql"])
def sessions(request, tmp_path):
    """Writer sessions on a migrated, empty database (SQLite or PostgreSQL)."""
    from app.persistence.db import make_engine, migrate
    from app.persistence.sessions import WriteSessions

    url = (
        request.getfixturevalue("fresh_postgres_url") if request.param == "postgresql" else f"sqlite:///{tmp_path}/f.db"
    )
    migrate(url)
    engine = make_engine(url)
    yield WriteSessions(engine)
    engine.dispose()


def _row(sessions: Any, asset_id: str) -> Any:
    from app.persistence.db import AssetRow

    with sessions() as session:
        return session.get(AssetRow, asset_id)


def _accept(sessions: Any, asset_id: str, at: dt.datetime, content: str) -> tuple[str, str]:
    """A post's diagnosis and job, as ``POST /v1/diagnoses`` stores them: (diagnosis id, job id)."""
    import hashlib

    from app.persistence import repository as repo
    from app.persistence.db import RecordRow, utcnow

    sha = hashlib.sha256(content.encode()).hexdigest()
    with sessions() as session:
        if session.get(RecordRow, sha) is None:
            session.add(RecordRow(sha256=sha, size_bytes=1, created_at=utcnow()))
            session.commit()
        row, created = repo.accept_diagnosis(
            session,
            owner="tester",
            idempotency_key=None,
            dedup=repo.dedup_key(asset_id, at, sha),
            sha=sha,
            size=1,
            meta={"asset_id": asset_id},
            record_info={},
            asset_id=asset_id,
            measured_at=at,
        )
        assert created
        return row.id, row.job_id


def _result(state: str, degree: float, cause: str, probability: float) -> dict[str, Any]:
    return {
        "severity": {
            "state": state,
            "degree_percent": degree,
            "interval_percent": [degree - 4, degree + 4],
            "causes": [
                {"cause": "healthy", "probability": 1 - probability},
                {"cause": cause, "probability": probability},
            ],
            "baseline": None,
        },
        "operating_point": {"speed_rpm": 12.0},
    }


def test_the_fleet_row_follows_every_write_of_the_assets_diagnoses(sessions):
    """Through the service's own writes: a post (pending), its job's outcome (done, then the state, degree, interval
    and most probable cause), an older record (the count moves, the latest stays), a failed newer one, its rerun,
    the discard of a refused post (the latest goes back), and the last discard (the asset leaves the fleet)."""
    from app.jobs.store import JobStore
    from app.persistence import repository as repo

    store = JobStore(sessions)
    first, job = _accept(sessions, "WTG-01", LATEST, "a")
    row = _row(sessions, "WTG-01")
    assert (row.diagnoses, row.state, row.state_rank, row.latest_diagnosis_id) == (1, "pending", 2, first)
    assert row.degree_percent is None and row.degree_rank == NO_DEGREE

    claim, _ = store.claim_id(job, "node-a")
    store.diagnosis_done(claim, first, _result("alarm", 57.0, "looseness", 0.8), "bank")
    row = _row(sessions, "WTG-01")
    assert (row.state, row.state_rank, row.degree_percent, row.degree_rank) == ("alarm", 5, 57.0, 57.0)
    assert row.interval_percent == [53.0, 61.0] and (row.cause, row.cause_probability) == ("looseness", 0.8)

    older, _ = _accept(sessions, "WTG-01", _day(3), "b")
    row = _row(sessions, "WTG-01")
    assert (row.diagnoses, row.latest_diagnosis_id, row.state) == (2, first, "alarm")

    newer, newer_job = _accept(sessions, "WTG-01", LATEST + dt.timedelta(hours=1), "c")
    claim, _ = store.claim_id(newer_job, "node-a")
    store.diagnosis_failed(claim, newer, {"title": "internal error", "detail": "worker died"})
    row = _row(sessions, "WTG-01")
    assert (row.diagnoses, row.latest_diagnosis_id, row.state, row.cause) == (3, newer, "failed", None)
    with sessions() as session:
        assert repo.rerun_diagnosis(session, newer) is not None
    assert _row(sessions, "WTG-01").state == "pending"

    with sessions() as session:
        repo.discard_diagnosis(session, newer)
    row = _row(sessions, "WTG-01")
    assert (row.diagnoses, row.latest_diagnosis_id, row.state) == (2, first, "alarm")
    for gone in (first, older):
        with sessions() as session:
            repo.discard_diagnosis(session, gone)
    assert _row(sessions, "WTG-01") is None


def test_a_failed_commit_leaves_the_fleet_as_it_was(sessions):
    """A post that loses a race on its dedup key (IntegrityError at the commit) adds nothing to the fleet row."""
    from app.persistence.db import DiagnosisRow

    first, _ = _accept(sessions, "WTG-02", LATEST, "x")
    with sessions() as session:
        copy = session.get(DiagnosisRow, first)
        session.add(
            DiagnosisRow(
                **{c.name: getattr(copy, c.name) for c in DiagnosisRow.__table__.columns}
                | {"id": "dg_copy", "measured_at": LATEST + dt.timedelta(days=1), "job_id": None}
            )
        )
        with pytest.raises(Exception, match="(?i)unique"):
            session.commit()
        session.rollback()
    row = _row(sessions, "WTG-02")
    assert (row.diagnoses, row.latest_diagnosis_id) == (1, first)


def test_a_savepoint_rolled_back_keeps_the_refresh_of_what_came_before(fresh_postgres_url):
    """A transaction that writes a diagnosis, then rolls a savepoint back (as a template job's insert does when
    another node inserted it first, PostgreSQL only), still refreshes the asset's row at its commit."""
    from app.persistence.db import DiagnosisRow, JobRow, make_engine, migrate
    from app.persistence.sessions import WriteSessions

    migrate(fresh_postgres_url)
    engine = make_engine(fresh_postgres_url)
    try:
        sessions = WriteSessions(engine)
        first, _ = _accept(sessions, "WTG-04", LATEST, "s")
        with sessions() as session:
            copy = session.get(DiagnosisRow, first)
            fields = {c.name: getattr(copy, c.name) for c in DiagnosisRow.__table__.columns}
            session.add(DiagnosisRow(**fields | {"id": "dg_later", "measured_at": LATEST, "dedup_key": "d" * 64}))
            session.flush()
            with pytest.raises(Exception, match="(?i)unique"), session.begin_nested():
                session.add(JobRow(id=copy.job_id, kind="diagnosis", status="queued", params={}, owner="x"))
            session.commit()
        row = _row(sessions, "WTG-04")
        assert (row.diagnoses, row.latest_diagnosis_id) == (2, "dg_later")
    finally:
        engine.dispose()


def test_concurrent_posts_of_one_asset_are_all_counted(sessions):
    """Posts of one asset from 12 threads at once, 6 rounds of 12 transactions that commit together: the fleet
    row counts every one and names the newest. On PostgreSQL each refresh reads the asset's diagnoses under the
    asset's advisory lock, once the other transactions of the asset have committed; without the lock, refreshes
    that each counted without the others' rows left the count short (seen in most runs of this test)."""
    threads, rounds = 12, 6
    start = threading.Barrier(threads)

    def post(thread: int) -> None:
        for i in range(rounds):
            start.wait()
            _accept(sessions, "WTG-03", _day(0) - dt.timedelta(minutes=threads * i + thread), f"{thread}-{i}")

    with concurrent.futures.ThreadPoolExecutor(threads) as pool:
        list(pool.map(post, range(threads)))
    row = _row(sessions, "WTG-03")
    assert row.diagnoses == threads * rounds
    assert row.latest_measured_at == _day(0)


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_the_migration_fills_the_fleet_from_the_diagnoses_already_stored(backend, request, tmp_path):
    """A database at revision 0006 with diagnoses of every kind, upgraded: the fleet table holds what the service's
    own refresh makes of the same diagnoses."""
    from alembic import command
    from sqlalchemy import create_engine

    from app.persistence.assets import refresh_assets
    from app.persistence.db import AssetRow, DiagnosisRow, RecordRow, alembic_config, make_engine, migrate
    from app.persistence.sessions import make_sessionmaker
    from tests.support.fleet import SHA, diagnosis_rows

    url = request.getfixturevalue("fresh_postgres_url") if backend == "postgresql" else f"sqlite:///{tmp_path}/m.db"
    command.upgrade(alembic_config(url), "0006")
    plain = create_engine(url)
    with plain.begin() as conn:  # written as the service before this revision wrote them: no fleet table yet
        conn.execute(RecordRow.__table__.insert(), [{"sha256": SHA, "size_bytes": 1, "created_at": LATEST}])
        conn.execute(DiagnosisRow.__table__.insert(), [r for a in SMALL for r in diagnosis_rows(a)])
    plain.dispose()
    migrate(url)
    engine = make_engine(url)
    columns = list(AssetRow.__table__.columns)
    try:
        with make_sessionmaker(engine)() as session:
            migrated = session.execute(select(*columns).order_by(AssetRow.asset_id)).all()
            refresh_assets(session, [a.asset_id for a in SMALL])
            refreshed = session.execute(select(*columns).order_by(AssetRow.asset_id)).all()
            session.rollback()
    finally:
        engine.dispose()
    assert len(migrated) == len(SMALL)
    assert migrated == refreshed
    assert {r.asset_id: r.state for r in migrated}["T-07"] is None and migrated[0].diagnoses == 2


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_fleet_refresh_rebuilds_rows_that_older_nodes_left_stale(backend, request, tmp_path, monkeypatch):
    """A rolling upgrade: nodes still on a version before the fleet table write diagnoses without refreshing it
    (here, plain INSERTs), and a row outlives its asset's last diagnosis. ``planetscope fleet refresh`` makes the
    table what the service's own refresh makes of the diagnoses, stale row gone."""
    from sqlalchemy import create_engine

    from app.cli import main
    from app.persistence.db import AssetRow, DiagnosisRow, RecordRow, make_engine, migrate
    from app.persistence.sessions import make_sessionmaker
    from tests.support.fleet import SHA, diagnosis_rows

    url = request.getfixturevalue("fresh_postgres_url") if backend == "postgresql" else f"sqlite:///{tmp_path}/r.db"
    migrate(url)
    assets = [Asset("OLD-1", "alarm", 61.0, "looseness", 0.95, history=2), Asset("OLD-2"), Asset("OLD-3", None)]
    plain = create_engine(url)
    with plain.begin() as conn:
        conn.execute(RecordRow.__table__.insert(), [{"sha256": SHA, "size_bytes": 1, "created_at": LATEST}])
        conn.execute(DiagnosisRow.__table__.insert(), [r for a in assets for r in diagnosis_rows(a)])
        conn.execute(
            AssetRow.__table__.insert(),
            [
                {
                    "asset_id": "GONE-1",
                    "diagnoses": 1,
                    "latest_diagnosis_id": "dg_gone",
                    "latest_measured_at": LATEST,
                    "state": "watch",
                    "state_rank": STATE_RANK["watch"],
                    "degree_rank": 30.0,
                }
            ],
        )
    plain.dispose()
    engine = make_engine(url)
    try:
        with make_sessionmaker(engine)() as session:
            assert [r.asset_id for r in session.scalars(select(AssetRow))] == ["GONE-1"]  # the writes left it stale
        monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", url)
        assert main(["fleet", "refresh"]) == 0
        with make_sessionmaker(engine)() as session:
            rows = {r.asset_id: r for r in session.scalars(select(AssetRow))}
    finally:
        engine.dispose()
    assert sorted(rows) == ["OLD-1", "OLD-2", "OLD-3"]
    assert rows["OLD-1"].state == "alarm" and rows["OLD-1"].diagnoses == 2 and rows["OLD-1"].degree_percent == 61.0
    assert rows["OLD-3"].state is None and rows["OLD-3"].state_rank == STATE_RANK["no_verdict"]
