"""Issue #26, item 5, its second half: a record whose metadata was wrong needs a way to be corrected.

A record in g posted without ``units`` reads RMS 1.2 m/s² and zone A/B; posted again with ``units: "g"`` it
was the first diagnosis again (a repeat is recognised by asset, time and content), and under the same
Idempotency-Key it is now 422. ``POST /v1/diagnoses/{diagnosis_id}/corrections`` (and ``planetscope correct``)
makes a new diagnosis of the stored bytes with the corrected metadata: the record in g reads ~12 m/s² and its
zone changes; the old diagnosis stays readable and listed, marked superseded, and the new one says what it
supersedes and which fields it corrected; the asset's fleet entry and trend take the correction. The bytes are
stored once. A bad field is the upload's 422 naming it, a missing diagnosis 404, a key without ingest on the
asset 403, a cross-site browser request 403, and the per-key rate limit applies.

Each test here failed on the code before (no such route: 404 or 405, no such command). Each runs on SQLite
and on a real PostgreSQL server: one service of each, with keys, for the whole module.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from sqlalchemy import create_engine, text

from tests.support.service import npy_bytes, poll_job, post_record, start_service, wait_ready

G = 9.80665
CORRECT = "/v1/diagnoses/{}/corrections"


def correct(client, diagnosis_id: str, metadata: dict, headers: dict | None = None):
    return client.post(CORRECT.format(diagnosis_id), json={"metadata": metadata}, headers=headers or {})


def rows(url: str, sql: str, **params) -> list:
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            return list(connection.execute(text(sql), params).all())
    finally:
        engine.dispose()


@pytest.fixture(scope="module")
def g_record(record_bytes) -> bytes:
    """The session's loose record (60 %, 12 rpm, 2000 kW) in g: what a sensor scaled in g sends."""
    return npy_bytes(record_bytes["samples_loose"] / G)


#: every key's bucket: 10 requests a second after a burst of 100 (the spam key drains its own)
RATE_PER_MINUTE, BURST = 600, 100


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def service(request, tmp_path_factory, warm_data_dir):
    """A service with keys on SQLite or on a fresh PostgreSQL database, its keys' headers as ``service.keys``:
    ``owner`` (ingest and read on the assets posted here), ``read``, ``elsewhere`` (ingest and read on WTG-Z
    only) and ``spam`` (ingest on the owner's assets)."""
    from app.access.keys import KeyStore
    from tests.support.postgres import drop_database, fresh_database

    root = tmp_path_factory.mktemp(f"correct-{request.param}")
    keys = KeyStore(root / "keys.json")

    def bearer(name, scopes, assets=("*",)):
        return {"Authorization": f"Bearer {keys.create(name, tuple(scopes), tuple(assets))}"}

    mine = ("WTG-G", "WTG-K", "WTG-U", "WTG-S", "WTG-R")
    headers = {
        "owner": bearer("scada", ["ingest", "read"], mine),
        "read": bearer("analyst", ["read"]),
        "elsewhere": bearer("scada-z", ["ingest", "read"], ["WTG-Z"]),
        "spam": bearer("spammer", ["ingest"], mine),
    }
    overrides = {}
    if request.param == "postgresql":
        server = request.getfixturevalue("postgres_url")
        overrides["database_url"] = fresh_database(server)
    try:
        with start_service(
            root / "data",
            warm_from=warm_data_dir,
            api_keys_file=root / "keys.json",
            sync_budget_s=120,
            rate_limit_per_minute=RATE_PER_MINUTE,
            rate_burst=BURST,
            **overrides,
        ) as client:
            assert wait_ready(client)["status"] == "ready"
            client.data_dir, client.keys = root / "data", headers
            client.headers.update(headers["owner"])  # the owner's unless a test says otherwise
            yield client
    finally:
        if "database_url" in overrides:
            drop_database(overrides["database_url"], via=server)


@pytest.fixture(scope="module")
def in_g(service, g_record):
    """The record in g posted without ``units`` (read as m/s²): the wrong answer a correction mends."""
    answer = post_record(service, g_record, asset_id="WTG-G", headers={"Idempotency-Key": "scada-g-1"})
    assert answer.status_code == 201, answer.text[:300]
    return answer.json()


def test_a_record_in_g_is_corrected_by_a_new_diagnosis_that_supersedes_the_old(service, in_g, g_record):
    old = in_g
    assert old["features"]["rms"] == pytest.approx(1.26, abs=0.05)  # the record in g read as m/s²
    assert old["iso_10816_21"]["zone"] == "A/B"
    assert old["supersedes"] is None and old["superseded_by"] is None and old["corrected_fields"] == []

    answer = correct(service, old["id"], {"units": "g"})
    assert answer.status_code == 201, answer.text[:300]
    new = answer.json()
    assert answer.headers["location"] == f"/v1/diagnoses/{new['id']}"
    assert new["id"] != old["id"] and new["status"] == "done"
    assert new["features"]["rms"] == pytest.approx(old["features"]["rms"] * G, rel=1e-6)
    assert new["features"]["rms"] == pytest.approx(12.4, abs=0.5)
    assert new["iso_10816_21"]["zone"] not in ("A/B", None)
    assert (new["supersedes"], new["superseded_by"], new["corrected_fields"]) == (old["id"], None, ["units"])
    assert (new["asset_id"], new["measured_at"]) == (old["asset_id"], old["measured_at"])

    # the old diagnosis stays, as it was, marked superseded; both are the asset's history
    kept = service.get(f"/v1/diagnoses/{old['id']}").json()
    assert kept["superseded_by"] == new["id"]
    assert kept["features"] == old["features"] and kept["iso_10816_21"] == old["iso_10816_21"]
    listed = service.get("/v1/diagnoses", params={"asset_id": "WTG-G"}).json()["items"]
    assert {d["id"] for d in listed} == {old["id"], new["id"]}
    # the correction is the asset's reading: the fleet and the trend take it
    fleet = {a["asset_id"]: a for a in service.get("/v1/assets").json()["items"]}
    assert fleet["WTG-G"]["latest_diagnosis_id"] == new["id"] and fleet["WTG-G"]["diagnoses"] == 1
    trend = service.get("/v1/assets/WTG-G/trend").json()["points"]
    assert [p["diagnosis_id"] for p in trend] == [new["id"]]
    assert trend[0]["rms"] == pytest.approx(new["features"]["rms"])

    # the record's bytes are stored once, shared by both diagnoses
    sha = old["record"]["sha256"]
    assert new["record"]["sha256"] == sha
    url = service.settings.sqlalchemy_url
    assert rows(url, "select sha256 from records") == [(sha,)]
    assert rows(url, "select count(*) from diagnoses where record_sha256 = :sha", sha=sha) == [(2,)]
    assert [p.name for p in (service.data_dir / "records").glob("??/*")] == [sha]
    assert service.get(f"/v1/diagnoses/{new['id']}/record").content == g_record

    # a retry of the correction is that correction; another correction of the superseded one is a conflict
    again = correct(service, old["id"], {"units": "g"})
    assert again.status_code == 200 and again.json()["id"] == new["id"], again.text[:300]
    other = correct(service, old["id"], {"units": "g", "alarm_percent": 40.0})
    assert other.status_code == 409, other.text[:300]
    assert other.json()["type"] == "/problems/conflict" and new["id"] in other.json()["detail"]
    # a repost of the record without a key finds its current diagnosis; under its first key, its first answer
    repost = post_record(service, g_record, asset_id="WTG-G", units="g")
    assert repost.status_code == 200 and repost.json()["id"] == new["id"], repost.text[:300]
    retry = post_record(service, g_record, asset_id="WTG-G", headers={"Idempotency-Key": "scada-g-1"})
    assert retry.status_code == 200 and retry.json()["id"] == old["id"], retry.text[:300]
    assert rows(url, "select count(*) from diagnoses where asset_id = 'WTG-G'") == [(2,)]


@pytest.fixture(scope="module")
def plain(service, record_bytes):
    """A diagnosis made with the right metadata, for the refusals (which must leave it as it is)."""
    answer = post_record(service, record_bytes["npy_loose"], asset_id="WTG-K")
    assert answer.status_code == 201, answer.text[:300]
    return answer.json()


@pytest.mark.parametrize(
    ("metadata", "loc", "slug"),
    [
        ({"units": "furlongs"}, ["body", "metadata", "units"], "invalid-request"),
        ({"fs_hz": 0}, ["body", "metadata", "fs_hz"], "invalid-request"),
        ({"fs_hz": 250000.0}, ["body", "metadata", "fs_hz"], "invalid-request"),
        ({"speed_rpm": 300}, ["body", "metadata", "speed_rpm"], "invalid-request"),
        ({"speed_rpm": 0.5}, ["body", "record"], "invalid-record"),  # 30 s at 0.5 rpm: a quarter of a turn
        ({"watch_percent": 60.0}, ["body", "metadata", "alarm_percent"], "invalid-request"),
        ({"gearbox": {"preset": "no-such-gearbox"}}, ["body", "metadata", "gearbox", "preset"], "invalid-request"),
        ({"rotor_diameter_m": 120}, ["body", "metadata", "rotor_diameter_m"], "invalid-request"),
        ({"asset_id": "WTG-OTHER"}, ["body", "metadata", "asset_id"], "invalid-request"),
        ({"measured_at": "2026-12-01T11:00:00Z"}, ["body", "metadata", "measured_at"], "invalid-request"),
        ({}, ["body", "metadata"], "invalid-request"),  # nothing to correct
        ({"units": "m/s2"}, ["body", "metadata"], "invalid-request"),  # the diagnosis's own: nothing either
    ],
    ids=lambda v: json.dumps(v) if isinstance(v, dict) else None,
)
def test_a_bad_correction_is_the_uploads_422_naming_the_field_and_stores_nothing(service, plain, metadata, loc, slug):
    url = service.settings.sqlalchemy_url
    before = rows(url, "select id, superseded_by from diagnoses order by id")
    answer = correct(service, plain["id"], metadata)
    assert answer.status_code == 422, answer.text[:300]
    assert answer.headers["content-type"].startswith("application/problem+json")
    problem = answer.json()
    assert problem["type"] == f"/problems/{slug}", problem
    assert [e["loc"][: len(loc)] for e in problem["errors"]][:1] == [loc], problem
    assert rows(url, "select id, superseded_by from diagnoses order by id") == before
    assert service.get(f"/v1/diagnoses/{plain['id']}").json()["superseded_by"] is None


def test_a_bad_field_is_named_as_the_upload_names_it(service, plain, record_bytes):
    """The same wrong value in an upload's metadata and in a correction: the same problem, the same field."""
    for field, value in (("units", "furlongs"), ("fs_hz", 250000.0), ("speed_rpm", 0.5)):
        upload = post_record(service, record_bytes["npy_loose"], asset_id="WTG-U", **{field: value})
        corrected = correct(service, plain["id"], {field: value})
        assert upload.status_code == corrected.status_code == 422, (field, upload.text, corrected.text)
        first, second = upload.json(), corrected.json()
        assert first["type"] == second["type"], (first, second)
        assert [e["loc"] for e in first["errors"]] == [e["loc"] for e in second["errors"]], (first, second)


def test_a_correction_of_no_diagnosis_is_404_and_not_json_is_415(service, plain):
    missing = correct(service, "dg_000000000000000000000000", {"units": "g"})
    assert missing.status_code == 404 and missing.json()["type"] == "/problems/not-found", missing.text
    form = service.post(CORRECT.format(plain["id"]), data={"metadata": '{"units": "g"}'})
    assert form.status_code == 415, form.text


def test_a_cross_site_correction_is_refused_before_anything(service, record_bytes):
    posted = post_record(service, record_bytes["npy_loose"], asset_id="WTG-K", measured_at="2026-12-03T10:00:00Z")
    assert posted.status_code == 201, posted.text[:300]
    first = posted.json()["id"]
    url = service.settings.sqlalchemy_url
    before = rows(url, "select count(*) from diagnoses")
    for headers in ({"Sec-Fetch-Site": "cross-site"}, {"Origin": "https://evil.example"}):
        answer = correct(service, first, {"alarm_percent": 55.0}, headers=headers)
        assert answer.status_code == 403 and answer.json()["type"] == "/problems/cross-site", answer.text
    assert rows(url, "select count(*) from diagnoses") == before
    # the control: the console's own pages (same-origin) may correct
    same = correct(service, first, {"alarm_percent": 55.0}, headers={"Sec-Fetch-Site": "same-origin"})
    assert same.status_code == 201 and same.json()["supersedes"] == first, same.text[:300]


def test_a_record_refused_after_its_202_is_corrected_by_a_repost(service, record_bytes, monkeypatch):
    """A record the analysis refused after its 202 is not kept, so the correction route cannot re-read it (409,
    saying to post it again); posting it again with other metadata (found by its content) is its correction. A
    csv of the loose record and white noise, posted first by its noise column (refused), then by its loose one."""
    hiss = np.random.default_rng(11).normal(size=record_bytes["samples_loose"].size)
    pairs = zip(record_bytes["samples_loose"], hiss, strict=True)
    csv = ("loose,noise\n" + "\n".join(f"{a:.9e},{b:.9e}" for a, b in pairs)).encode()
    meta = {"asset_id": "WTG-R", "filename": "r.csv", "format": "csv"}
    monkeypatch.setattr(service.settings, "sync_budget_s", 0.0)
    accepted = post_record(service, csv, channel="noise", **meta)
    assert accepted.status_code == 202, accepted.text[:300]
    assert poll_job(service, accepted.json()["job_id"])["status"] == "failed"
    refused = service.get(f"/v1/diagnoses/{accepted.json()['diagnosis_id']}").json()
    assert refused["status"] == "failed" and refused["error"]["field"], refused
    assert service.get(f"/v1/diagnoses/{refused['id']}/record").status_code == 404
    gone = correct(service, refused["id"], {"channel": "loose"})
    assert gone.status_code == 409 and "post the record again" in gone.json()["detail"], gone.text[:300]
    # the same post (the noise column) is still its first answer
    monkeypatch.setattr(service.settings, "sync_budget_s", 120.0)
    same = post_record(service, csv, channel="noise", **meta)
    assert same.status_code == 200 and same.json()["id"] == refused["id"], same.text[:300]

    repost = post_record(service, csv, channel="loose", **meta)
    assert repost.status_code == 201, repost.text[:300]
    new = repost.json()
    assert (new["supersedes"], new["corrected_fields"], new["status"]) == (refused["id"], ["channel"], "done")
    assert new["severity"]["state"] == "alarm" and new["record"]["channel"] == "loose"
    assert service.get(f"/v1/diagnoses/{refused['id']}").json()["superseded_by"] == new["id"]
    assert service.get(f"/v1/diagnoses/{new['id']}/record").content == csv
    fleet = {a["asset_id"]: a for a in service.get("/v1/assets").json()["items"]}
    assert fleet["WTG-R"]["latest_diagnosis_id"] == new["id"] and fleet["WTG-R"]["diagnoses"] == 1


# ------------------------------------------------------------------ keys, the job path, the rate, the command
def test_a_correction_needs_ingest_on_the_asset(service, plain):
    url = service.settings.sqlalchemy_url
    before = rows(url, "select id, superseded_by from diagnoses order by id")
    assert correct(service, plain["id"], {"units": "g"}, headers={"Authorization": ""}).status_code == 401
    for who in ("read", "elsewhere"):
        answer = correct(service, plain["id"], {"units": "g"}, headers=service.keys[who])
        assert answer.status_code == 403 and answer.json()["type"] == "/problems/forbidden", (who, answer.text)
    # the scope is settled before the diagnosis is looked up: a missing one is 403 too for a read key
    assert correct(service, "dg_missing", {"units": "g"}, headers=service.keys["read"]).status_code == 403
    assert rows(url, "select id, superseded_by from diagnoses order by id") == before


def test_a_slow_correction_is_a_202_and_its_job(service, g_record, monkeypatch):
    """A correction whose job does not end within the synchronous budget is answered as an upload is: 202 with
    its job, which makes the diagnosis (here the budget is 0 s, as for a bank that must be built first)."""
    posted = post_record(service, g_record, asset_id="WTG-S")
    assert posted.status_code == 201, posted.text[:300]
    first = posted.json()
    monkeypatch.setattr(service.settings, "sync_budget_s", 0.0)
    answer = correct(service, first["id"], {"units": "g"})
    assert answer.status_code == 202, answer.text[:300]
    accepted = answer.json()
    assert answer.headers["location"] == f"/v1/diagnoses/{accepted['diagnosis_id']}"
    assert accepted["status_url"] == f"/v1/jobs/{accepted['job_id']}"
    job = poll_job(service, accepted["job_id"])
    assert (job["kind"], job["status"], job["result_url"]) == ("diagnosis", "done", answer.headers["location"]), job
    new = service.get(f"/v1/diagnoses/{accepted['diagnosis_id']}").json()
    assert new["supersedes"] == first["id"] and new["features"]["rms"] == pytest.approx(12.4, abs=0.5)
    old = service.get(f"/v1/diagnoses/{first['id']}").json()
    assert old["superseded_by"] == new["id"]
    # a baseline asked to rest on the superseded diagnosis names it: its correction is the asset's reading
    refused = service.put("/v1/assets/WTG-S/baseline", json={"diagnosis_ids": [old["id"]]})
    assert refused.status_code == 422 and "superseded" in refused.json()["detail"], refused.text[:300]
    assert ["body", "diagnosis_ids", old["id"]] in [e["loc"] for e in refused.json()["errors"]]


def test_the_rate_limit_covers_corrections(service):
    spam = service.keys["spam"]
    # a body the route's schema refuses (answered without the database), until the bucket is empty: at least the
    # burst passes, then 429 (the bucket refills at 10/s, so a slow machine needs a few more requests)
    answers = []
    while len(answers) < 20 * BURST and (not answers or answers[-1].status_code != 429):
        answers.append(correct(service, "dg_missing", {"units": "furlongs"}, headers=spam))
    statuses = [a.status_code for a in answers]
    assert len(statuses) > BURST and set(statuses[:-1]) == {422} and statuses[-1] == 429, statuses
    assert answers[0].json()["errors"][0]["loc"] == ["body", "metadata", "units"]  # the route's, until the limit
    limited = correct(service, "dg_missing", {"units": "g"}, headers=spam)
    assert limited.status_code == 429 and int(limited.headers["retry-after"]) >= 1
    # another key's bucket is its own
    assert service.get("/v1/assets", headers=service.keys["read"]).status_code == 200


def run_cli(monkeypatch, capsys, service, *argv: str) -> tuple[int, list[dict], str]:
    """``planetscope ARGV`` on the service's database and data directory."""
    from app.cli import main

    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(service.data_dir))
    monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", service.settings.sqlalchemy_url)
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, [json.loads(line) for line in out.splitlines() if line.strip()], err


def test_planetscope_correct(service, g_record, monkeypatch, capsys):
    """The command: a correction followed with --wait; refused options named by their flag; a superseded or
    missing diagnosis refused (exit 2), nothing stored by the refusals."""
    posted = post_record(service, g_record, asset_id="WTG-S", measured_at="2026-12-02T10:00:00Z")
    assert posted.status_code == 201, posted.text[:300]
    first = posted.json()["id"]
    code, out, err = run_cli(
        monkeypatch, capsys, service, "correct", first, "--units", "g", "--alarm-percent", "70", "--wait"
    )
    assert code == 0, err
    queued, finished = out
    assert queued["supersedes"] == first and queued["corrected_fields"] == ["units", "alarm_percent"], out
    assert finished["status"] == "done" and finished["rms"] == pytest.approx(12.4, abs=0.5), out
    assert finished["iso_10816_21_zone"] not in ("A/B", None), out
    old = service.get(f"/v1/diagnoses/{first}").json()
    assert old["superseded_by"] == queued["diagnosis_id"] and old["features"]["rms"] == pytest.approx(1.26, abs=0.05)

    url = service.settings.sqlalchemy_url
    before = rows(url, "select id, superseded_by from diagnoses order by id")
    for argv, flag in (
        (("--fs-hz", "-5"), "--fs-hz"),
        (("--fs-hz", "250000"), "--fs-hz"),
        (("--watch-percent", "80"), "--alarm-percent"),
        (("--speed-rpm", "0.5"), "record"),
        (("--gearbox", "no-such-gearbox"), "--gearbox.preset"),
        (("--unset", "rotor-size"), "--unset"),
        (("--units", "g"), "metadata"),  # the diagnosis's own: nothing to correct
        ((), "correct"),
    ):
        code, out, err = run_cli(monkeypatch, capsys, service, "correct", queued["diagnosis_id"], *argv)
        assert code == 2 and out == [] and err.startswith(f"error: {flag}: "), (argv, code, out, err)
    code, out, err = run_cli(monkeypatch, capsys, service, "correct", "dg_missing", "--units", "g")
    assert code == 2 and err.startswith("error: DIAGNOSIS_ID: no diagnosis 'dg_missing'"), err
    code, out, err = run_cli(monkeypatch, capsys, service, "correct", first, "--units", "m/s2")
    assert code == 2 and f"superseded by {queued['diagnosis_id']}" in err, err
    assert rows(url, "select id, superseded_by from diagnoses order by id") == before
