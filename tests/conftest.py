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
    record at that point needs: template_duration(12) = 15 s).

    Built once per run: under pytest-xdist the workers share the run's temporary folder, and the first to get its
    lock builds the bank there (about 9 s on 2 cores) while the others wait; each worker then gets its own copy."""
    import fcntl
    import os
    import shutil

    root = tmp_path_factory.mktemp("data")
    base = tmp_path_factory.getbasetemp()
    shared = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "shared-session-bank"
    shared.mkdir(exist_ok=True)
    with open(shared / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        session_bank(shared / "templates")  # found in the shared cache when another worker built it first
        shutil.copytree(shared / "templates", root / "templates")
    return root


def session_bank(folder):
    """The session's bank (paper-2mw, 12 rpm, 2000 kW, 5120 Hz, template_duration(12) = 15 s), from the template
    cache in ``folder``, built there if it is not."""
    from model.diagnosis.chain import template_duration
    from model.diagnosis.templates import TemplateCache, build_bank

    return build_bank(
        "paper-2mw", 12.0, 2000.0, fs_hz=5120.0, duration_s=template_duration(12.0), cache=TemplateCache(folder)
    )


@pytest.fixture(scope="session")
def bank_12rpm(template_data_dir):
    return session_bank(template_data_dir / "templates")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test of the multi-node proofs (the ``cluster`` fixture, tests/support/cluster.py) shows the end
    of every node's log with its failure, whatever its assertion printed."""
    outcome = yield
    report = outcome.get_result()
    cluster = getattr(item, "funcargs", {}).get("cluster")
    if report.failed and cluster is not None and hasattr(cluster, "logs"):
        report.sections.append(("cluster node logs", cluster.logs(limit=20000)))


def pytest_collection_modifyitems(items):
    """Every item under its own node id. Schemathesis 4 under pytest 9 gives each operation of a
    ``schema.parametrize()`` test its test's id, without the ``[GET /healthz]`` of its name; pytest-xdist schedules
    by id, so under it 39 of the 40 operations of tests/app/test_fuzz_openapi.py were never fuzzed. Such an item
    takes the id its name makes; any id still shared is an error here, before anything runs."""
    import collections

    from _pytest.nodeid import coerce_node_id  # pytest 9's structured node ids

    counts = collections.Counter(item.nodeid for item in items)
    for item in items:
        own = f"{item.parent.nodeid}::{item.name}"
        if counts[item.nodeid] > 1 and own != item.nodeid:
            item._id = coerce_node_id(own)
    shared = sorted(n for n, c in collections.Counter(item.nodeid for item in items).items() if c > 1)
    if shared:
        raise pytest.UsageError(f"several tests share a node id (pytest-xdist would run one of them): {shared[:5]}")
    for item in items:
        if runs_on_postgresql(item):
            item.add_marker(pytest.mark.postgresql)
            item.add_marker(pytest.mark.slow)
        if SERVICE_FIXTURES & set(getattr(item, "fixturenames", ())) or item.get_closest_marker("service"):
            item.add_marker(pytest.mark.service)
            item.add_marker(pytest.mark.slow)


#: The fixtures a running service is made of (tests/support/service.py): its warm data directory, or the service;
#: and the modules' own fixtures that start one for all their tests.
SERVICE_FIXTURES = frozenset({"warm_data_dir", "make_service", "fleet_service", "server", "servers", "cluster"})
#: The fixtures that start or hand out the session's real PostgreSQL server (tests/support/postgres.py).
POSTGRESQL_FIXTURES = frozenset({"postgres_url", "fresh_postgres_url"})


def runs_on_postgresql(item: pytest.Item) -> bool:
    """Whether a test runs against the real PostgreSQL server: it needs one of its fixtures, or one of its
    parameters (a test's own or a fixture's, such as a ``backend`` of ``["sqlite", "postgresql"]``) is
    ``"postgresql"``. Such tests are the ``postgresql`` tier, and slow: the developer's loop (``-m "not slow"``)
    runs the embedded default, SQLite, and CI runs both."""
    if POSTGRESQL_FIXTURES & set(getattr(item, "fixturenames", ())):
        return True
    callspec = getattr(item, "callspec", None)
    return callspec is not None and any(
        isinstance(value, str) and value == "postgresql" for value in callspec.params.values()
    )


_REPORTED: set[str] = set()


def pytest_runtest_logreport(report):
    """The tests this process was told the outcome of (under pytest-xdist, the controller: every worker's)."""
    if report.when == "call" or (report.when == "setup" and not report.passed):
        _REPORTED.add(report.nodeid)


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    """Under pytest-xdist, a run that did not report every collected test fails, whatever else passed: a lost
    test looks like a passed run otherwise (as 39 fuzzed operations did, each under one shared id)."""
    if hasattr(session.config, "workerinput") or not session.config.pluginmanager.has_plugin("dsession"):
        return
    if exitstatus != pytest.ExitCode.OK or session.shouldstop or session.shouldfail:
        return
    if len(_REPORTED) < session.testscollected:
        missing = session.testscollected - len(_REPORTED)
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line(
                f"ERROR: {missing} of {session.testscollected} collected tests reported no outcome", red=True
            )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
