"""Regression tests of the second adversarial probe's baseline, date and small findings (issue #26, round two;
each finding in docs/notes/reliability-history.md, "The second probe, 2026-12-24: baselines, dates and the small
findings"; what they hold in docs/reliability.md, "The adversarial probes"). Each failed on the code the probe
broke."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.app.test_baselines import SPREAD_125, _diagnose, _noisy
from tests.support import PROJECT_ROOT

FAR_TIMES = ["0001-01-01T00:00:00+01:00", "9999-12-31T23:59:59-01:00"]


def _main(monkeypatch, capsys, data_dir, *args: str) -> tuple[int, str]:
    """The command run in this process on ``data_dir`` (its SQLite database): (exit status, stderr)."""
    from app.cli import main

    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(data_dir))
    monkeypatch.delenv("PLANETSCOPE_DATABASE_URL", raising=False)
    capsys.readouterr()
    code = main(list(args))
    return code, capsys.readouterr().err


def _cli(data_dir, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PLANETSCOPE_DATA_DIR": str(data_dir)}
    env.pop("PLANETSCOPE_DATABASE_URL", None)
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        env=env,
        cwd=PROJECT_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize("option", ["--since", "--until"])
def test_the_commands_take_times_by_the_routes_rule(tmp_path, option, monkeypatch, capsys):
    """`baseline set` printed an OverflowError traceback for a time whose UTC form leaves the calendar; it, and
    `reanalyze`, now say which option and why (exit 2), as the routes do (app/core/times.py). In this process:
    a traceback would be the exception itself."""
    for stamp in FAR_TIMES:
        code, err = _main(monkeypatch, capsys, tmp_path, "baseline", "set", "WTG-01", option, stamp)
        assert code == 2, err
        assert f"error: {option}: {stamp} is outside the years 1900-8999 (in UTC)" in err
    code, err = _main(monkeypatch, capsys, tmp_path, "baseline", "set", "WTG-01", option, "2026-12-01T00:00:00")
    assert code == 2 and f"{option}: give a zone" in err
    if option == "--since":
        code, err = _main(monkeypatch, capsys, tmp_path, "reanalyze", "--since", FAR_TIMES[0])
        assert code == 2 and "outside the years" in err


def _baseline_row(asset_id: str):
    """A baseline row as make_baseline makes it (its classes do not matter to how it is stored)."""
    import datetime as dt

    from app.persistence.db import BaselineRow
    from app.persistence.jobrows import new_id

    return BaselineRow(
        id=new_id("bl"),
        asset_id=asset_id,
        created_at=dt.datetime.now(dt.UTC),
        created_by="probe",
        gearbox_hash="0" * 64,
        selection={"diagnosis_ids": ["dg_x"]},
        classes={},
        diagnosis_ids=["dg_x"],
    )


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_concurrent_baseline_puts_replace_one_another(backend, request, tmp_path):
    """160 PUTs of one asset's baseline from 16 threads: on PostgreSQL 44 failed with UniqueViolation on
    ``uq_baselines_asset`` (delete-then-insert without a lock: two transactions that both found no row both
    inserted). Every one succeeds now, one baseline stands, and each one it replaced is retired, not lost."""
    import concurrent.futures
    import threading

    from sqlalchemy import func, select

    from app.persistence import repository as repo
    from app.persistence.db import BaselineRow, RetiredBaselineRow, make_engine, migrate
    from app.persistence.sessions import WriteSessions

    url = request.getfixturevalue("fresh_postgres_url") if backend == "postgresql" else f"sqlite:///{tmp_path}/b.db"
    migrate(url)
    engine = make_engine(url)
    sessions = WriteSessions(engine)
    start = threading.Barrier(16)

    def put_ten(_: int) -> list[str]:
        start.wait()
        ids = []
        for _ in range(10):
            with sessions() as session:
                ids.append(repo.put_baseline(session, _baseline_row("WTG-01")).id)
        return ids

    try:
        with concurrent.futures.ThreadPoolExecutor(16) as pool:
            put = [i for ids in pool.map(put_ten, range(16)) for i in ids]
        with sessions() as session:
            current = session.scalars(select(BaselineRow)).all()
            retired = set(session.scalars(select(RetiredBaselineRow.id)).all())
            assert session.scalar(select(func.count()).select_from(BaselineRow)) == 1
        assert len(put) == 160
        assert retired | {current[0].id} == set(put) and current[0].id not in retired
        # and a removal retires it too: the asset has none, the retired ones are all 160
        with sessions() as session:
            assert repo.delete_baseline(session, "WTG-01")
        with sessions() as session:
            assert not repo.delete_baseline(session, "WTG-01")
            assert repo.get_baseline(session, "WTG-01") is None
            assert repo.baseline_by_id(session, current[0].id).id == current[0].id
            assert session.scalar(select(func.count()).select_from(RetiredBaselineRow)) == 160
    finally:
        engine.dispose()


# ------------------------------------------------------------------ a baseline's diagnoses: items 2 and 10
FOUR_PLANETS = {"preset": "paper-2mw", "gears": {"planets": 4, "sun_teeth": 20, "ring_teeth": 88, "planet_teeth": 34}}


@pytest.fixture(scope="module")
def turbine_records():
    """tests/app/test_baselines.py's turbine (K_γ = 1.25): five baseline records, a later healthy one and one with
    planet 2 20 % loose, all at rated power (the session's one bank serves them)."""
    from model import Gearbox, ManufacturingErrors, simulate

    box = Gearbox(errors=ManufacturingErrors(**SPREAD_125))
    healthy = simulate(box, power_kw=2000.0, duration_s=30.0).sensor_acceleration
    loose = simulate(box, power_kw=2000.0, faults={2: 20.0}, duration_s=30.0).sensor_acceleration
    return {
        "base": [(_noisy(healthy, 10 + i), 2000.0) for i in range(5)],
        "later": (_noisy(healthy, 30), 2000.0),
        "loose20": (_noisy(loose, 31), 2000.0),
    }


@pytest.fixture(scope="module")
def judged(tmp_path_factory, warm_data_dir, turbine_records):
    """One service with WTG-07's five baseline diagnoses done (``client.base_ids``) and its baseline set from
    them (``client.baseline``)."""
    from tests.support.service import start_service

    root = tmp_path_factory.mktemp("judged")
    with start_service(root / "data", warm_from=warm_data_dir, sync_budget_s=60) as client:
        client.base_ids = [
            _diagnose(client, data, power, day=1 + i)["id"] for i, (data, power) in enumerate(turbine_records["base"])
        ]
        answer = client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": client.base_ids})
        assert answer.status_code == 201, answer.text
        client.baseline = answer.json()["id"]
        yield client


def test_a_reanalysis_after_the_baseline_is_removed_keeps_what_it_was_judged_against(judged, turbine_records):
    """DELETE the baseline, then `reanalyze`: the past diagnoses lost their `severity.baseline` (docs/api.md
    says they keep it) and the trend's degree of the loose record moved from its change (42.5 %) to its
    single-record degree (28.0 %). A re-analysis now judges each record against the baseline its outcome was
    judged against (retired, not deleted), and the records judged alone stay alone."""
    from app.jobs.fleet import queue_reanalysis
    from tests.support.service import poll_job

    client = judged
    later = _diagnose(client, *turbine_records["later"], day=15)
    loose = _diagnose(client, *turbine_records["loose20"], day=20)
    before = loose["severity"]["baseline"]
    assert before["baseline_id"] == client.baseline and before["covered"] and before["significant"]
    trend_before = {p["diagnosis_id"]: p for p in client.get("/v1/assets/WTG-07/trend").json()["points"]}
    assert client.delete("/v1/assets/WTG-07/baseline").status_code == 204

    queued = queue_reanalysis(client.app.state.writer, asset_id="WTG-07", everything=True)
    assert queued["queued"] == 7
    client.app.state.runner.wake()
    for job_id in queued["jobs"]:
        assert poll_job(client, job_id, timeout_s=600)["status"] == "done"

    again = client.get(f"/v1/diagnoses/{loose['id']}").json()
    assert len(again["history"]) == 1  # it was re-run
    after = again["severity"]["baseline"]
    assert after is not None and after["baseline_id"] == client.baseline and after["covered"]
    # the same record, the same model and the same baseline: the same change (floating-point equal)
    assert after["change"]["degree_percent"] == pytest.approx(before["change"]["degree_percent"], abs=1e-9)
    assert again["severity"]["state"] == loose["severity"]["state"]
    assert client.get(f"/v1/diagnoses/{later['id']}").json()["severity"]["baseline"]["baseline_id"] == client.baseline
    for base_id in client.base_ids:  # diagnosed before the baseline existed: judged alone, then and now
        assert client.get(f"/v1/diagnoses/{base_id}").json()["severity"]["baseline"] is None
    trend_after = {p["diagnosis_id"]: p for p in client.get("/v1/assets/WTG-07/trend").json()["points"]}
    for d, point in trend_before.items():
        assert trend_after[d]["degree_percent"] == pytest.approx(point["degree_percent"], abs=1e-9), d
        assert trend_after[d]["baseline_id"] == point["baseline_id"]
    assert trend_after[loose["id"]]["baseline_id"] == client.baseline
    assert trend_after[client.base_ids[0]]["baseline_id"] is None


def test_a_baseline_applies_only_to_records_of_its_own_gearbox(judged, turbine_records):
    """A baseline of another gearbox was applied to the record: with the same planet count silently (`covered:
    true` against another gearbox's asymmetries), with another planet count a failed diagnosis ("internal
    error: ValueError", shapes (8,) vs (7,)) on every repost. The baseline records the gearbox it was built for
    (its parameters' hash); a record of another gearbox is judged alone, and `reason` says why."""
    from app.persistence.db import BaselineRow
    from model.diagnosis.templates import gearbox_hash
    from model.physics.parameters import resolve_gearbox

    client = judged
    answer = client.put("/v1/assets/WTG-07/baseline", json={"diagnosis_ids": client.base_ids})
    assert answer.status_code == 201, answer.text
    baseline_id = answer.json()["id"]
    # the baseline as if built from records of the same design with heavier planets (planet_mass 3750 kg): the
    # probe's second case; posting such records here would need their own template bank (a minute's build)
    heavier = resolve_gearbox({"preset": "paper-2mw", "planet_mass": 3750})
    with client.app.state.writer() as session:
        session.get(BaselineRow, baseline_id).gearbox_hash = gearbox_hash(heavier)
        session.commit()
    doc = _diagnose(client, *turbine_records["later"], day=25)
    comparison = doc["severity"]["baseline"]
    assert comparison["baseline_id"] == baseline_id
    assert comparison["covered"] is False and comparison["change"] is None and not comparison["significant"]
    assert "another gearbox" in comparison["reason"] and "judged alone" in comparison["reason"]
    assert any("Not compared with the asset's baseline" in s for s in doc["evidence"])

    # the first case, the rule itself: a three-planet baseline and a four-planet record
    from app.jobs.tasks import baseline_set_aside

    base = {"id": baseline_id, "gearbox_hash": gearbox_hash(resolve_gearbox({"preset": "paper-2mw"}))}
    reason = baseline_set_aside(base, resolve_gearbox(FOUR_PLANETS))
    assert reason is not None and "4 planets" in reason
    assert baseline_set_aside(base, resolve_gearbox({"preset": "paper-2mw", "name": "renamed"})) is None


def test_a_baseline_refusal_tells_nothing_of_other_assets_and_a_failed_record_does_not_block_a_period(judged):
    """Two small findings. The 422 said "no such diagnoses" of an id that does not exist and "not of asset …" of
    one that exists on another asset, so a key granted one asset could probe the ids of others: both are now
    the same answer. And one failed diagnosis in a period refused the whole period's baseline ("not done"): a
    period takes its done diagnoses and leaves the others out (ids asked for by name must still be done)."""
    import datetime as dt

    from app.persistence.db import DiagnosisRow

    client = judged
    elsewhere = client.put("/v1/assets/WTG-99/baseline", json={"diagnosis_ids": [client.base_ids[0]]})
    nowhere = client.put("/v1/assets/WTG-99/baseline", json={"diagnosis_ids": ["dg_nope"]})
    assert elsewhere.status_code == nowhere.status_code == 422
    assert elsewhere.json()["detail"].replace(client.base_ids[0], "ID") == nowhere.json()["detail"].replace(
        "dg_nope", "ID"
    )
    assert "not diagnoses of asset WTG-99" in nowhere.json()["detail"]

    with client.app.state.writer() as session:  # a record of the period whose analysis failed
        first = session.get(DiagnosisRow, client.base_ids[0])
        session.add(
            DiagnosisRow(
                **{c.name: getattr(first, c.name) for c in DiagnosisRow.__table__.columns}
                | {
                    "id": "dg_failed_in_period",
                    "measured_at": first.measured_at + dt.timedelta(hours=12),
                    "status": "failed",
                    "state": None,
                    "degree_percent": None,
                    "result": None,
                    "error": {"title": "record cannot be analysed", "field": "record", "detail": "probe"},
                    "dedup_key": "f" * 64,
                    "idempotency_key": None,
                    "job_id": None,
                    "history": None,
                }
            )
        )
        session.commit()
    period = {"since": "2026-11-01T00:00:00Z", "until": "2026-11-10T00:00:00Z"}
    answer = client.put("/v1/assets/WTG-07/baseline", json=period)
    assert answer.status_code == 201, answer.text
    assert sorted(r["diagnosis_id"] for r in answer.json()["records"]) == sorted(client.base_ids)
    by_name = client.put(
        "/v1/assets/WTG-07/baseline", json={"diagnosis_ids": [*client.base_ids, "dg_failed_in_period"]}
    )
    assert by_name.status_code == 422 and "not done" in by_name.json()["detail"]


# ------------------------------------------------------------------ the small findings
def test_a_put_with_a_compressed_body_is_415_like_a_post(make_service):
    """ "No compressed request body is accepted (415)" held for POSTs only: a PUT of a baseline with
    `Content-Encoding: gzip` was read as it came."""
    import gzip
    import json

    body = json.dumps({"diagnosis_ids": ["dg_x"]}).encode()
    with make_service(warm=False) as client:
        for content in (body, gzip.compress(body)):
            answer = client.put(
                "/v1/assets/WTG-01/baseline",
                content=content,
                headers={"content-type": "application/json", "content-encoding": "gzip"},
            )
            assert answer.status_code == 415, answer.text
            assert answer.headers["content-type"].startswith("application/problem+json")
            assert "Content-Encoding 'gzip'" in answer.json()["detail"]
        # identity is no compression; the route answers as it does (no such diagnosis: 422)
        plain = client.put(
            "/v1/assets/WTG-01/baseline",
            content=body,
            headers={"content-type": "application/json", "content-encoding": "identity"},
        )
        assert plain.status_code == 422


def test_a_console_bookmark_with_a_trailing_slash_finds_its_page(make_service):
    """`/console/upload/` answered 404 (the shell's "no such page"): a page's path with a slash is a 308 to the
    page, its Location the path alone (not built from the Host, here another name the service is reached by;
    a Host it is not reached by is refused before, 421: tests/app/test_origin.py); an unknown page is still the
    404 shell."""
    with make_service(warm=False, allowed_hosts="testserver,turbines.example") as client:
        for path, page in [
            ("/console/upload/", "/console/upload"),
            ("/console/reference/", "/console/reference"),
            ("/console/assets/WTG-01/", "/console/assets/WTG-01"),
            ("/console/diagnoses/dg_x//", "/console/diagnoses/dg_x"),
        ]:
            answer = client.get(path, headers={"host": "turbines.example"}, follow_redirects=False)
            assert answer.status_code == 308, path
            assert answer.headers["location"] == page
            assert client.get(path).status_code == 200
        assert client.get("/console/upload/?a=1", follow_redirects=False).headers["location"] == "/console/upload?a=1"
        assert client.get("/console/nothing/", follow_redirects=False).status_code == 404


def test_an_empty_keys_file_variable_refuses_to_start(tmp_path, monkeypatch, capsys):
    """`PLANETSCOPE_API_KEYS_FILE=` (set, empty) started a server that answered 503 to every call (the empty
    path is the working directory, not a keys file); it now refuses to start, naming the variable. In this
    process, with a uvicorn that fails the test if the service would start."""
    import uvicorn

    def started(*_args, **_kwargs):
        raise AssertionError("serve started with an unusable PLANETSCOPE_API_KEYS_FILE")

    monkeypatch.setattr(uvicorn, "run", started)
    for value in ("", "  ", str(tmp_path)):
        monkeypatch.setenv("PLANETSCOPE_API_KEYS_FILE", value)
        code, err = _main(monkeypatch, capsys, tmp_path / "data", "serve", "--port", "0")
        assert code == 2, (value, err)
        assert "error: PLANETSCOPE_API_KEYS_FILE:" in err


def test_waiting_for_builds_that_nothing_runs_ends_at_once(tmp_path, monkeypatch, capsys):
    """`planetscope templates build --envelope … --wait` with no service or worker on the database waited for
    ever (`queued=4, running=0`). When none of the jobs has started after FOLLOW_IDLE_S and no node holds a
    live lease on the database, it says so and exits 3; the jobs stay queued for a service to run. (In this
    process, with the 15 s of FOLLOW_IDLE_S made 1 s.)"""
    from sqlalchemy import create_engine, text

    from app import cli

    monkeypatch.setattr(cli, "FOLLOW_IDLE_S", 1.0)
    args = ["templates", "build", "--fs-hz", "2048", "--degrees-percent", "0", "40", "--envelope", "11.8:1900"]
    code, err = _main(monkeypatch, capsys, tmp_path, *args, "12:2000", "--wait")
    assert code == 3, err
    assert "none of the 4 jobs started in 1 s" in err
    assert "planetscope serve" in err
    engine = create_engine(f"sqlite:///{tmp_path}/planetscope.db")
    try:
        with engine.connect() as connection:
            statuses = connection.execute(text("select status from jobs")).scalars().all()
    finally:
        engine.dispose()
    assert statuses == ["queued"] * 4
