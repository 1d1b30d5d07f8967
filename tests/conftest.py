import pytest

from tests.support.physics_sweep import run_sweep

# the service's fixtures, imported so that every test can name them
from tests.support.postgres import fresh_postgres_url, postgres_url  # noqa: F401
from tests.support.service import make_service, record_bytes, wait_ready, warm_data_dir  # noqa: F401


@pytest.fixture(scope="session")
def sweep():
    """Features of the 0, 10, …, 90 % sweep (docs/model.md §8), simulated once per test session."""
    return run_sweep()


@pytest.fixture(scope="session")
def template_data_dir(tmp_path_factory):
    """A data directory whose template cache holds the paper-2mw bank at 12 rpm, 2000 kW, 5120 Hz (the bank a
    record at that point needs: template_duration(12) = 15 s)."""
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TemplateCache, build_bank

    root = tmp_path_factory.mktemp("data")
    build_bank(
        "paper-2mw",
        12.0,
        2000.0,
        fs_hz=5120.0,
        duration_s=template_duration(12.0),
        cache=TemplateCache(root / "templates"),
    )
    return root


@pytest.fixture(scope="session")
def bank_12rpm(template_data_dir):
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TemplateCache, build_bank

    return build_bank(
        "paper-2mw",
        12.0,
        2000.0,
        fs_hz=5120.0,
        duration_s=template_duration(12.0),
        cache=TemplateCache(template_data_dir / "templates"),
    )


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test of the multi-node proofs (the ``cluster`` fixture, tests/support/cluster.py) shows the end
    of every node's log with its failure, whatever its assertion printed."""
    outcome = yield
    report = outcome.get_result()
    cluster = getattr(item, "funcargs", {}).get("cluster")
    if report.failed and cluster is not None and hasattr(cluster, "logs"):
        report.sections.append(("cluster node logs", cluster.logs(limit=20000)))
