"""Per-asset Prometheus series (docs/api.md, "GET /metrics") and the example alert rules
(docs/prometheus/planetscope.rules.yml): the rules pass Debian's promtool (`check rules`, and `test rules` on
their unit tests), and a service with a fleet serves one series per asset and gauge that `promtool check
metrics` accepts."""

from __future__ import annotations

import datetime as dt
import shutil
import subprocess

import pytest
from prometheus_client.parser import text_string_to_metric_families
from sqlalchemy import update

from app.persistence.db import AssetRow, BaselineRow
from tests.support import PROJECT_ROOT
from tests.support.fleet import Asset, seed_fleet
from tests.support.service import start_service

RULES = PROJECT_ROOT / "docs" / "prometheus"


def _promtool() -> str:
    found = shutil.which("promtool")
    assert found, "promtool is not installed: Debian's prometheus package has it (.ci/run installs it)"
    return found


def test_the_example_rules_pass_promtool():
    for args in (["check", "rules", "planetscope.rules.yml"], ["test", "rules", "planetscope.rules.test.yml"]):
        done = subprocess.run([_promtool(), *args], cwd=RULES, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stdout + done.stderr
        assert "SUCCESS" in done.stdout, done.stdout


FLEET = [
    Asset("WTG-A1", state="alarm", degree_percent=61.0, cause="looseness", probability=0.93),
    Asset("WTG-W1", state="watch", degree_percent=24.0, cause="looseness", probability=0.55),
    Asset("WTG-N1", state="normal", degree_percent=1.0, cause="healthy", probability=0.97),
    Asset("WTG-P1", state="pending", degree_percent=None, cause=None),
    *[
        Asset(f"WTG-{i:04d}", latest=dt.datetime(2026, 12, 1, tzinfo=dt.UTC) + dt.timedelta(minutes=i))
        for i in range(400)
    ],
]


@pytest.mark.service
def test_every_asset_has_its_gauges_and_the_scrape_passes_promtool(tmp_path):
    with start_service(tmp_path / "data", workers=1) as client:
        seed_fleet(client.app.state.writer, FLEET)
        with client.app.state.writer() as session:  # a baseline for WTG-N1 (its classes do not matter here)
            session.add(
                BaselineRow(
                    id="bl_test",
                    asset_id="WTG-N1",
                    created_by="test",
                    gearbox_hash="0" * 64,
                    selection={},
                    classes={},
                    diagnosis_ids=[],
                )
            )
            session.commit()
            # the fused condition of two assets (computed from their evidence in the service; set here)
            for asset_id, condition in (("WTG-A1", "watch"), ("WTG-N1", "learning")):
                session.execute(update(AssetRow).where(AssetRow.asset_id == asset_id).values(condition_state=condition))
            session.commit()
        text = client.get("/metrics").text
    families = {f.name: f for f in text_string_to_metric_families(text)}
    by_asset = {
        name: {s.labels["asset_id"]: s.value for s in families[name].samples}
        for name in (
            "planetscope_asset_state",
            "planetscope_asset_degree_percent",
            "planetscope_asset_looseness_probability",
            "planetscope_asset_last_measurement_timestamp_seconds",
            "planetscope_asset_baseline",
            "planetscope_asset_condition_state",
        )
    }
    state = by_asset["planetscope_asset_state"]
    assert (state["WTG-A1"], state["WTG-W1"], state["WTG-N1"]) == (2.0, 1.0, 0.0)
    assert "WTG-P1" not in state  # pending: no state yet
    assert by_asset["planetscope_asset_degree_percent"]["WTG-A1"] == 61.0
    assert by_asset["planetscope_asset_looseness_probability"]["WTG-A1"] == pytest.approx(0.93)
    assert by_asset["planetscope_asset_looseness_probability"]["WTG-N1"] == pytest.approx(0.03)
    seen = by_asset["planetscope_asset_last_measurement_timestamp_seconds"]
    assert seen["WTG-0007"] == dt.datetime(2026, 12, 1, 0, 7, tzinfo=dt.UTC).timestamp()
    baseline = by_asset["planetscope_asset_baseline"]
    assert len(seen) == len(baseline) == len(FLEET) and baseline["WTG-N1"] == 1.0
    assert sum(baseline.values()) == 1.0
    # the record's alarm and the fused condition's watch side by side; learning has no sample
    assert by_asset["planetscope_asset_condition_state"] == {"WTG-A1": 1.0}
    # the lint Prometheus' own tool applies to a scrape
    done = subprocess.run([_promtool(), "check", "metrics"], input=text, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
