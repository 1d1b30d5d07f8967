"""Fleet work (app/jobs/fleet.py): the banks of an operating envelope queued once as template jobs."""

from __future__ import annotations

import json
from typing import Any

import pytest

from app.jobs.fleet import envelope_points, parse_curve, queue_envelope


def test_parse_curve_and_its_refusals():
    assert parse_curve(["12:2000", "6:200,9:800"]) == [(6.0, 200.0), (9.0, 800.0), (12.0, 2000.0)]
    for bad in (["12"], ["a:b"], ["12:-5"], []):
        with pytest.raises(ValueError):
            parse_curve(bad)


def test_envelope_points_are_the_banks_records_on_the_curve_build():
    """Every point of the curve finds the bank its diagnosis would build among the envelope's; the grid is 1 %
    of speed, so a 10.8-12 rpm stretch needs a bank at about every 1 % of speed, and no two alike."""
    from model.diagnosis.templates import normalise_operating_point
    from model.physics.parameters import resolve_gearbox

    box = resolve_gearbox("paper-2mw")
    curve = [(10.8, 1500.0), (12.0, 2000.0)]
    points = envelope_points(box, curve)
    assert len(points) == len(set(points))
    speeds = sorted({s for s, _ in points})
    assert 11 <= len(speeds) <= 12  # ln(12 / 10.8) / ln(1.01) = 10.6 grid steps
    assert all(b / a > 1.009 for a, b in zip(speeds, speeds[1:], strict=False))
    for speed in (10.8, 11.1, 11.5, 11.93, 12.0):
        power = 1500.0 + (speed - 10.8) / 1.2 * 500.0
        assert normalise_operating_point(box, speed, power) in points


def test_queue_envelope_queues_each_bank_once(tmp_path):
    from app.persistence.db import JobRow, make_engine, migrate
    from app.persistence.sessions import WriteSessions
    from model.physics.parameters import resolve_gearbox

    url = f"sqlite:///{tmp_path / 'p.db'}"
    migrate(url)
    engine = make_engine(url)
    sessions = WriteSessions(engine)
    box = resolve_gearbox("paper-2mw")
    curve = [(11.5, 1800.0), (12.0, 2000.0)]
    first = queue_envelope(sessions, box, curve, 2048.0, [0, 40])
    assert first["banks"] == len(envelope_points(box, curve)) and first["queued"] == first["banks"]
    again = queue_envelope(sessions, box, curve, 2048.0, [0, 40])
    assert again["queued"] == 0 and sorted(again["jobs"]) == sorted(first["jobs"])
    with sessions() as session:
        jobs = session.query(JobRow).filter(JobRow.kind == "template").all()
        assert len(jobs) == first["banks"] and {j.status for j in jobs} == {"queued"}
        assert len({j.dedup_key for j in jobs}) == len(jobs)
    engine.dispose()


def test_cli_envelope(tmp_path, monkeypatch, capsys):
    """The command prints what it queued; a bad pair is an error naming --envelope (in this process)."""
    from app.cli import main

    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("PLANETSCOPE_DATABASE_URL", raising=False)

    def run(*args: str) -> tuple[int, str, str]:
        base = ["templates", "build", "--fs-hz", "2048", "--degrees-percent", "0", "40"]
        try:
            code = main([*base, *args])
        except SystemExit as exc:  # argparse's refusal
            code = int(exc.code or 0)
        out = capsys.readouterr()
        return code, out.out, out.err

    code, out, err = run("--envelope", "11.8:1900", "12:2000")
    assert code == 0, err
    queued = json.loads(out)
    assert queued["queued"] == queued["banks"] == queued["jobs"] > 0 and queued["built"] == 0
    code, _, err = run("--envelope", "12")
    assert code != 0 and "--envelope" in err
    code, _, err = run("--envelope", "12:2000", "--speed-rpm", "12")
    assert code != 0 and "--speed-rpm" in err


@pytest.mark.slow  # a service with its pool and two diagnoses (about 20 s)
def test_reanalyze_replaces_outdated_diagnoses_and_keeps_history(make_service, record_bytes, capsys, monkeypatch):
    """A diagnosis matched with templates of an older model version is re-run by `reanalyze` (the service's
    own workers run the job): the new outcome comes from the current bank, the old one is in its history;
    a current diagnosis is left alone, and a second run selects nothing. ``--wait`` follows the jobs with a
    progress bar and ends with a count."""
    import datetime as dt

    from sqlalchemy import select

    from app.jobs.fleet import queue_reanalysis
    from app.persistence.db import DiagnosisRow, TemplateSetRow
    from tests.support.service import poll_job, post_record

    with make_service(sync_budget_s=60) as client:

        def diagnosed(answer: Any) -> dict:
            """The diagnosis of a POST, once its job is done (a loaded machine can answer 202 first)."""
            body = answer.json()
            if answer.status_code == 202:
                assert poll_job(client, body["job_id"], timeout_s=300)["status"] == "done"
                body = client.get(f"/v1/diagnoses/{body['diagnosis_id']}").json()
            return body

        old = diagnosed(post_record(client, record_bytes["npy_loose"], asset_id="WTG-OLD"))
        current = diagnosed(post_record(client, record_bytes["npy_loose"], asset_id="WTG-NEW"))
        assert old["status"] == current["status"] == "done", (old, current)
        sessions = client.app.state.writer
        with sessions() as session:  # as if the first had been diagnosed under a previous model
            bank = session.get(TemplateSetRow, old["severity"]["template_set_id"])
            session.add(
                TemplateSetRow(
                    **{c.name: getattr(bank, c.name) for c in TemplateSetRow.__table__.columns}
                    | {"id": "old-bank", "model_version": "0.0-old"}
                )
            )
            session.get(DiagnosisRow, old["id"]).template_set_id = "old-bank"
            session.commit()
        queued = queue_reanalysis(sessions, since=dt.datetime(2000, 1, 1, tzinfo=dt.UTC), chunk=1)
        assert (queued["selected"], queued["queued"]) == (1, 1)
        client.app.state.runner.wake()
        job = poll_job(client, queued["jobs"][0], timeout_s=60)
        assert job["kind"] == "reanalysis" and job["status"] == "done", job
        from app import cli

        # the bar as a terminal shows it (main() draws it on a terminal only, tests/app/test_cli_first_hour.py)
        monkeypatch.setitem(cli._PROGRESS, "shown", True)
        assert cli._follow(sessions, queued["jobs"], "re-analyses", poll_s=0.01) == 0
        err = capsys.readouterr().err
        assert "re-analyses: 1 done, 0 failed, of 1" in err and "/1 [" in err  # the bar, then the summary
        again = client.get(f"/v1/diagnoses/{old['id']}").json()
        assert again["severity"]["template_set_id"] == bank.id
        assert again["severity"]["state"] == old["severity"]["state"]
        (entry,) = again["history"]
        assert entry["template_set_id"] == "old-bank" and entry["model_version"] == "0.0-old"
        assert entry["state"] == old["severity"]["state"]
        assert client.get(f"/v1/diagnoses/{current['id']}").json()["history"] == []
        assert queue_reanalysis(sessions)["selected"] == 0
        with sessions() as session:
            assert session.scalars(select(DiagnosisRow.status)).all() == ["done", "done"]
