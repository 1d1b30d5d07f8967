"""Property-based fuzzing of every route of the COMMITTED OpenAPI document against a real service.

One ``planetscope serve`` process for the module (free loopback port, the
session's warm templates, 2 workers, sync budget 0 so no post waits, simulations
of at most 2 s, one key with ingest/read/simulate on every asset, a rate limit
the fuzzer cannot reach). Schemathesis loads ``openapi/openapi.json`` (not the
served document: the committed contract is what clients code against), and for
every operation runs about ``FUZZ_EXAMPLES`` generated requests (positive and
negative data, plus the schema's examples and its coverage cases) with the
properties of the issue "Reliability and security, proven":

- no 5xx ever (``not_a_server_error``, and :func:`problem_violations`);
- every answer has a documented status, media type and schema
  (``status_code_conformance``, ``content_type_conformance``,
  ``response_schema_conformance``);
- every 4xx/5xx answer is an RFC 9457 problem document: ``application/problem+json``
  with ``type``, ``title``, ``status`` (the answer's) and ``detail``
  (:func:`problem_document`).

Path parameters sometimes name real resources: before fuzzing, one record is
posted and one short simulation run, and a ``flatmap_path_parameters`` hook
swaps the generated id for a real one about half of the time. The hand-written
requests of :func:`test_known_resources_hold_the_properties` hit every read route
at those ids for sure, checked by the same functions. Two more tests, last (they
disturb the service and undo it): an accepted simulation must end without taking
the worker pool down, and an unavailable service (keys file unreadable) must still
answer documented problem documents. The unit tests at the end show that the
property function flags a 500 and a non-problem 4xx.

``PLANETSCOPE_FUZZ_EXAMPLES`` changes the examples per operation (default 25, about
40-55 s for the file on 2 cores, most of it the session's template bank); the
longer run is ``python benchmarks/fuzz.py --examples 500``.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any

import pytest

# schemathesis and hypothesis are test extras (pyproject.toml): CI installs them, and a missing one is an error
import requests  # schemathesis' transport; installed with it
import schemathesis
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from tests.support import PROJECT_ROOT as ROOT
from tests.support.process import Server, node_env

OPENAPI = ROOT / "openapi" / "openapi.json"
FUZZ_EXAMPLES = int(os.environ.get("PLANETSCOPE_FUZZ_EXAMPLES", "25"))
READY_TIMEOUT_S = 90.0
REQUEST_TIMEOUT_S = 60.0
PROBLEM_FIELDS = {"type": str, "title": str, "status": int, "detail": str}


# ------------------------------------------------------------------ the property of error answers
def problem_violations(
    status: int, content_type: str | None, body: bytes, *, server_errors_allowed: bool = False
) -> list[str]:
    """What is wrong with an answer under the error contract (empty: nothing).

    Any 5xx is wrong (nothing a client sends may produce one) unless
    ``server_errors_allowed`` (a service made unavailable on purpose). A 4xx
    or 5xx must be an RFC 9457 problem document: media type
    ``application/problem+json`` and a JSON object with ``type``, ``title``,
    ``status`` (equal to the answer's) and ``detail``, of the right types.
    """
    found: list[str] = []
    if status >= 500 and not server_errors_allowed:
        found.append(f"the service answered {status}: nothing a client sends may produce a 5xx")
    if status < 400:
        return found
    media = (content_type or "").split(";")[0].strip().lower()
    if media != "application/problem+json":
        found.append(f"a {status} answer has the media type {content_type!r}, not application/problem+json")
    try:
        doc = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        found.append(f"a {status} answer's body is not JSON: {body[:200]!r}")
        return found
    if not isinstance(doc, dict):
        found.append(f"a {status} answer's body is not a JSON object: {body[:200]!r}")
        return found
    for name, kind in PROBLEM_FIELDS.items():
        value = doc.get(name)
        if not isinstance(value, kind) or isinstance(value, bool):
            found.append(f"a {status} problem document lacks {name!r} as a {kind.__name__} (got {value!r})")
    if isinstance(doc.get("status"), int) and doc["status"] != status:
        found.append(f"a {status} problem document says status {doc['status']}")
    return found


def problem_document(ctx: Any, response: Any, case: Any) -> None:
    """Schemathesis check: :func:`problem_violations` of the answer, raised as one failure."""
    content_type = response.headers.get("content-type")
    if isinstance(content_type, list):
        content_type = content_type[0] if content_type else None
    violations = problem_violations(response.status_code, content_type, response.content)
    if violations:
        raise AssertionError("; ".join(violations))
    return None


CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    problem_document,
]


# ------------------------------------------------------------------ the schema, and real ids for path parameters
SCHEMA = schemathesis.openapi.from_path(OPENAPI)
# the key is sent on every request (below); generating Authorization values would only test the 401 path
SCHEMA.config.generation.update(with_security_parameters=False)
SEEDED: dict[str, list[str]] = {}  # path parameter name -> real ids, filled by the `service` fixture


@SCHEMA.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any]) -> Any:
    """Half of the time, a path parameter with a known name takes one of the real ids."""
    names = [name for name in (path_parameters or {}) if SEEDED.get(name)]
    if not names:
        return st.just(path_parameters)
    real = st.fixed_dictionaries({name: st.sampled_from(SEEDED[name]) for name in names})
    return st.one_of(st.just(path_parameters), real.map(lambda ids: {**path_parameters, **ids}))


# ------------------------------------------------------------------ the service
class Service(Server):
    """A ``planetscope serve`` process (tests/support/process.py), its key and the ids seeded into it."""

    def __init__(self, env: dict[str, str], key: str, log_path: Path):
        super().__init__(env, log_path)
        self.key = key
        self.auth = {"Authorization": f"Bearer {key}"}
        self.keys_file = Path(env["PLANETSCOPE_API_KEYS_FILE"])
        self.session = requests.Session()  # for the fixture's own requests
        # for schemathesis: a session's default headers (Accept: */*, ...) would override the case's own
        self.fuzz_session = requests.Session()
        self.fuzz_session.headers.clear()
        self.ids: dict[str, list[str]] = {}

    def wait_job(self, job_id: str, timeout_s: float = 120.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            job = self.session.get(f"{self.base_url}/v1/jobs/{job_id}", headers=self.auth, timeout=10).json()
            if job.get("status") in ("done", "failed", "cancelled") or time.monotonic() > deadline:
                return job
            time.sleep(0.1)

    def stop(self) -> None:
        if self.alive():
            self.terminate(30)
        self.close()  # the worker pool too
        self.session.close()
        self.fuzz_session.close()


def service_env(data_dir: Path, keys_file: Path) -> dict[str, str]:
    return node_env(
        data_dir,
        workers=2,
        sync_budget_s=0,
        max_simulation_s=2,
        api_keys_file=keys_file,
        rate_limit_per_minute=600000,
        rate_burst=100000,
        log_level="WARNING",
    )


def seed(service: Service, record: bytes) -> dict[str, list[str]]:
    """Post one record and one 1 s simulation, wait for both; the real ids by path parameter name."""
    base, auth = service.base_url, service.auth
    metadata = {
        "asset_id": "WTG-01",
        "measured_at": "2026-12-01T10:00:00Z",
        "fs_hz": 5120,
        "speed_rpm": 12,
        "power_kw": 2000,
    }
    posted = service.session.post(
        f"{base}/v1/diagnoses",
        headers=auth,
        files={"record": ("r.f32le", record)},
        data={"metadata": json.dumps(metadata)},
        timeout=REQUEST_TIMEOUT_S,
    )
    assert posted.status_code in (201, 202), posted.text
    diagnosis = posted.json()
    diagnosis_id = diagnosis.get("diagnosis_id") or diagnosis["id"]
    simulated = service.session.post(
        f"{base}/v1/simulations",
        headers=auth,
        timeout=REQUEST_TIMEOUT_S,
        json={"duration_s": 1.0, "fault": {"planet": 1, "degree_percent": 30}, "outputs": ["signal", "spectrum"]},
    )
    assert simulated.status_code in (201, 202), simulated.text
    simulation = simulated.json()
    simulation_id = simulation.get("simulation_id") or simulation["id"]
    jobs = [j for j in (diagnosis.get("job_id"), simulation.get("job_id")) if j]
    for job_id in jobs:
        job = service.wait_job(job_id)
        assert job["status"] == "done", job
    templates = service.session.get(f"{base}/v1/templates", headers=auth, timeout=10).json()["items"]
    assert templates, "the warm template bank is not indexed"
    from app.core.problems import PROBLEM_TYPES

    return {
        "diagnosis_id": [diagnosis_id],
        "simulation_id": [simulation_id],
        "job_id": jobs,
        "template_set_id": [t["id"] for t in templates],
        "asset_id": ["WTG-01"],
        "slug": sorted(PROBLEM_TYPES),
    }


@pytest.fixture(scope="module")
def service(tmp_path_factory, warm_data_dir, record_bytes):
    from app.access.keys import KeyStore

    root = tmp_path_factory.mktemp("fuzz")
    data_dir = root / "data"
    shutil.copytree(warm_data_dir / "templates", data_dir / "templates")
    keys_file = root / "keys.json"
    key = KeyStore(keys_file).create("fuzz", ["ingest", "read", "simulate"], ["*"])
    server = Service(service_env(data_dir, keys_file), key, root / "serve.log")
    try:
        server.wait_ready()
        server.ids = seed(server, record_bytes["f32le_loose"])
        SEEDED.clear()
        SEEDED.update(server.ids)
        yield server
    finally:
        SEEDED.clear()
        server.stop()


# ------------------------------------------------------------------ the fuzz
@SCHEMA.parametrize()
@settings(
    max_examples=FUZZ_EXAMPLES, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_every_operation_holds_the_properties(case, service):
    case.call_and_validate(
        base_url=service.base_url,
        session=service.fuzz_session,
        headers=service.auth,
        checks=CHECKS,
        timeout=REQUEST_TIMEOUT_S,
    )


# ------------------------------------------------------------------ the stateful phase
#: steps per scenario and scenarios: POST (diagnosis, simulation, templates) then the linked poll, read and
#: cancel (the OpenAPI links of app/web/openapi.py), so that cancels meet running jobs and reads meet fresh ids
STATEFUL_EXAMPLES = int(os.environ.get("PLANETSCOPE_FUZZ_STATEFUL_EXAMPLES", "15"))


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_stateful_post_poll_cancel_chains_hold_the_properties(service):
    """schemathesis' stateful phase over the committed document's links: every step holds the properties."""
    links = sum(
        len(r.get("links", {}))
        for ops in json.loads(OPENAPI.read_text())["paths"].values()
        for op in ops.values()
        for r in op.get("responses", {}).values()
    )
    assert links >= 10, "the OpenAPI document lost its links (app/web/openapi.py LINKS)"
    # POST /v1/assets/{asset_id}/events answers 201 the first time and 200 for the same event again, so which of
    # its bundles fills depends on what earlier test cases of the run posted: Hypothesis replays a choice
    # sequence and meets another bundle (FlakyStrategyDefinition, seen once in CI). Its chains end there (no
    # operation takes an event id); the stateless phases above and tests/app/test_asset_events.py cover it.
    Machine = SCHEMA.exclude(method="POST", path="/v1/assets/{asset_id}/events").as_state_machine()

    class Workflow(Machine):  # type: ignore[misc, valid-type]
        def get_call_kwargs(self, case: Any) -> dict[str, Any]:
            return {
                "base_url": service.base_url,
                "session": service.fuzz_session,
                "headers": service.auth,
                "timeout": REQUEST_TIMEOUT_S,
            }

        def validate_response(self, response: Any, case: Any, additional_checks: Any = None, **kwargs: Any) -> None:
            case.validate_response(response, checks=CHECKS)

    Workflow.run(
        settings=settings(
            max_examples=STATEFUL_EXAMPLES,
            stateful_step_count=6,
            deadline=None,
            database=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
        )
    )


def _known(label: str, method: str, path: str, **kwargs: Any) -> Any:
    """A hand-written request; string values ``{diagnosis_id}`` etc. are filled with the seeded ids."""
    return pytest.param(method, path, kwargs, id=label)


def _cursor(values: dict[str, Any]) -> str:
    import base64

    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode().rstrip("=")


#: times that are valid ISO 8601 but whose UTC form overflows (the probe's 500s)
OUT_OF_RANGE_TIMES = [("year-1-east", "0001-01-01T00:00:00+01:00"), ("year-9999-west", "9999-12-31T23:59:59-01:00")]
REENCODED_CURSORS = [
    ("zone-less", _cursor({"m": "2026-12-01T00:00:00", "i": "dg_x"})),
    ("out-of-range", _cursor({"m": "0001-01-01T00:00:00+01:00", "i": "dg_x"})),
    ("id-not-text", _cursor({"m": "2026-12-01T00:00:00+00:00", "i": 7})),
]
#: integers beyond a float, unphysical values, objects where a name belongs
UNPHYSICAL_GEARBOXES = [
    ("int-beyond-float", {"planet_mass": 10**400}),
    ("fourier-terms-1e400", {"gears": {"fourier_terms": 10**400}}),
    ("rollers-24000", {"bearing": {"rollers": 24000}}),
    ("planets-50", {"gears": {"planets": 50}}),
    ("planets-overlap", {"gears": {"planets": 5}}),
    ("planet-mass-1e-300", {"planet_mass": 1e-300}),
    ("name-object", {"name": {"a": 1}}),
    ("name-500kB", {"name": "x" * 500_000}),
]

PNG = {"Accept": "image/png"}
HTML = {"Accept": "text/html"}
D, S, T, J = (
    {"diagnosis_id": "{diagnosis_id}"},
    {"simulation_id": "{simulation_id}"},
    {"template_set_id": "{template_set_id}"},
    {"job_id": "{job_id}"},
)
KNOWN = [
    _known("diagnosis", "GET", "/v1/diagnoses/{diagnosis_id}", path_parameters=D),
    _known("spectrum-json", "GET", "/v1/diagnoses/{diagnosis_id}/spectrum", path_parameters=D, query={"fmax_hz": 400}),
    _known("spectrum-png", "GET", "/v1/diagnoses/{diagnosis_id}/spectrum", path_parameters=D, headers=PNG),
    _known("envelope-json", "GET", "/v1/diagnoses/{diagnosis_id}/envelope", path_parameters=D),
    _known("envelope-html-406", "GET", "/v1/diagnoses/{diagnosis_id}/envelope", path_parameters=D, headers=HTML),
    _known("diagnoses-of-asset", "GET", "/v1/diagnoses", query={"asset_id": "WTG-01", "limit": 1}),
    _known("diagnoses-bad-cursor", "GET", "/v1/diagnoses", query={"cursor": "not-a-cursor"}),
    _known("assets", "GET", "/v1/assets"),
    _known("trend-json", "GET", "/v1/assets/{asset_id}/trend", path_parameters={"asset_id": "WTG-01"}),
    _known("trend-png", "GET", "/v1/assets/{asset_id}/trend", path_parameters={"asset_id": "WTG-01"}, headers=PNG),
    _known(
        "trend-html-406", "GET", "/v1/assets/{asset_id}/trend", path_parameters={"asset_id": "WTG-01"}, headers=HTML
    ),
    _known("trend-unknown-asset", "GET", "/v1/assets/{asset_id}/trend", path_parameters={"asset_id": "WTG-99"}),
    _known("simulation", "GET", "/v1/simulations/{simulation_id}", path_parameters=S),
    *[
        _known(f"signal-{f}", "GET", "/v1/simulations/{simulation_id}/signal", path_parameters=S, query={"format": f})
        for f in ("csv", "npy", "wav")
    ],
    _known("template-set", "GET", "/v1/templates/{template_set_id}", path_parameters=T),
    _known("templates-at-12rpm", "GET", "/v1/templates", query={"gearbox": "paper-2mw", "speed_rpm": 12}),
    _known(
        "templates-over-max-duration",
        "POST",
        "/v1/templates",
        body={"speed_rpm": 12, "duration_s": 30},
        media_type="application/json",
    ),
    _known("job", "GET", "/v1/jobs/{job_id}", path_parameters=J),
    _known("cancel-done-job", "DELETE", "/v1/jobs/{job_id}", path_parameters=J),
    _known("kinematics", "POST", "/v1/kinematics", body={"speed_rpm": 12}, media_type="application/json"),
    _known("problem-type", "GET", "/problems/{slug}", path_parameters={"slug": "not-found"}),
    _known("problem-type-unknown", "GET", "/problems/{slug}", path_parameters={"slug": "no-such-problem"}),
    _known("readyz", "GET", "/readyz"),
    _known("metrics", "GET", "/metrics"),
    # the classes of input the adversarial probe found (docs/reliability.md): each must be a 4xx problem
    *[
        _known(f"diagnoses-{name}-{label}", "GET", "/v1/diagnoses", query={name: stamp})
        for name in ("since", "until")
        for label, stamp in OUT_OF_RANGE_TIMES
    ],
    *[
        _known(
            f"trend-since-{label}",
            "GET",
            "/v1/assets/{asset_id}/trend",
            path_parameters={"asset_id": "WTG-01"},
            query={"since": stamp},
        )
        for label, stamp in OUT_OF_RANGE_TIMES
    ],
    *[
        _known(f"diagnoses-cursor-{label}", "GET", "/v1/diagnoses", query={"cursor": cursor})
        for label, cursor in REENCODED_CURSORS
    ],
    *[
        _known(
            f"kinematics-gearbox-{label}",
            "POST",
            "/v1/kinematics",
            media_type="application/json",
            body={"speed_rpm": 12, "gearbox": {"preset": "paper-2mw", **gearbox}},
        )
        for label, gearbox in UNPHYSICAL_GEARBOXES
    ],
    *[
        _known(
            f"templates-gearbox-{label}",
            "POST",
            "/v1/templates",
            media_type="application/json",
            body={"speed_rpm": 12, "gearbox": {"preset": "paper-2mw", **gearbox}},
        )
        for label, gearbox in UNPHYSICAL_GEARBOXES
    ],
    *[
        _known(
            f"correction-gearbox-{label}",
            "POST",
            "/v1/diagnoses/{diagnosis_id}/corrections",
            path_parameters=D,
            media_type="application/json",
            body={"metadata": {"gearbox": {"preset": "paper-2mw", **gearbox}}},
        )
        for label, gearbox in UNPHYSICAL_GEARBOXES
    ],
    # last: it supersedes the posted diagnosis (which stays readable); a second one is the first's retry
    *[
        _known(
            f"correction-units-{n}",
            "POST",
            "/v1/diagnoses/{diagnosis_id}/corrections",
            path_parameters=D,
            media_type="application/json",
            body={"metadata": {"units": "g"}},
        )
        for n in (1, 2)
    ],
]


def _fill(value: Any, ids: dict[str, list[str]]) -> Any:
    if isinstance(value, dict):
        return {k: _fill(v, ids) for k, v in value.items()}
    if isinstance(value, str) and value.startswith("{") and value.endswith("}") and value[1:-1] in ids:
        return ids[value[1:-1]][-1]
    return value


@pytest.mark.parametrize("method, path, kwargs", KNOWN)
@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_known_resources_hold_the_properties(service, method, path, kwargs):
    """Every read route at a real id (and a few refusals), checked by the same properties as the fuzz."""
    case = SCHEMA[path][method].Case(**_fill(kwargs, service.ids))
    case.call_and_validate(
        base_url=service.base_url,
        session=service.fuzz_session,
        headers=service.auth,
        checks=CHECKS,
        timeout=REQUEST_TIMEOUT_S,
    )


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_an_accepted_simulation_finishes(service):
    """A simulation the service accepts reaches ``done`` or ``failed``; it never takes the worker pool down.

    0.1 rpm passes the request schema (``speed_rpm > 0``) but lies below the model's range (0.5-200 rpm):
    the answer must be a 4xx, or a job that ends (failed, naming ``speed_rpm``) within seconds.
    """
    case = SCHEMA["/v1/simulations"]["POST"].Case(
        body={"speed_rpm": 0.1, "duration_s": 1.0}, media_type="application/json"
    )
    answer = case.call_and_validate(
        base_url=service.base_url,
        session=service.fuzz_session,
        headers=service.auth,
        checks=CHECKS,
        timeout=REQUEST_TIMEOUT_S,
    )
    if answer.status_code >= 400:
        return  # refused up front: as good
    job_id = json.loads(answer.content)["job_id"]
    job = service.wait_job(job_id, timeout_s=15.0)
    if job["status"] not in ("done", "failed", "cancelled"):
        service.session.delete(f"{service.base_url}/v1/jobs/{job_id}", headers=service.auth, timeout=10)
    crashes = service.log().count("a worker process died")
    assert job["status"] in ("done", "failed"), (
        f"POST /v1/simulations {{'speed_rpm': 0.1, 'duration_s': 1.0}} was accepted ({answer.status_code}) but its "
        f"job is still {job['status']!r} after 15 s, attempt {job.get('attempts')}; the service log has "
        f"{crashes} 'a worker process died' lines"
    )
    assert crashes == 0, f"{crashes} worker pool crashes in the service log"


@pytest.mark.slow  # among the longest of the fast loop; CI runs it
def test_an_unavailable_service_answers_problem_documents(service):
    """With the keys file unreadable the service is unavailable (503): still documented problem documents.

    Runs last against the service (it restores the file): ``/readyz`` and a ``/v1`` route.
    """
    good = service.keys_file.read_bytes()
    service.keys_file.write_text("{ this is not json")
    try:
        failures = []
        for path, method in (("/readyz", "GET"), ("/v1/assets", "GET")):
            answer = service.session.request(method, f"{service.base_url}{path}", headers=service.auth, timeout=10)
            if answer.status_code != 503:
                failures.append(f"{method} {path}: {answer.status_code}, not 503, with the keys file unreadable")
                continue
            case = SCHEMA[path][method].Case()
            try:
                case.validate_response(
                    answer, checks=[status_code_conformance, content_type_conformance, response_schema_conformance]
                )
            except (AssertionError, BaseExceptionGroup) as exc:  # schemathesis' FailureGroup: collected
                failures.append(f"{method} {path}: {exc}")
            for violation in problem_violations(
                answer.status_code, answer.headers.get("content-type"), answer.content, server_errors_allowed=True
            ):
                failures.append(f"{method} {path}: {violation}; body {answer.text[:300]}")
    finally:
        service.keys_file.write_bytes(good)
    assert service.session.get(f"{service.base_url}/readyz", timeout=10).status_code == 200
    assert not failures, "\n\n".join(failures)


# ------------------------------------------------------------------ the property function can fail
def _problem(code: int, **overrides: Any) -> bytes:
    doc = {"type": "/problems/x", "title": "X", "status": code, "detail": "what to change", **overrides}
    return json.dumps({k: v for k, v in doc.items() if v is not None}).encode()


@pytest.mark.parametrize(
    "status, content_type, body, expect",
    [
        (500, "application/problem+json", _problem(500), "5xx"),
        (503, "application/json", b'{"status": "unavailable"}', "5xx"),
        (404, "application/json", _problem(404), "media type"),
        (422, "application/json", b'{"detail": [{"loc": ["body"], "msg": "field required"}]}', "media type"),
        (404, "text/plain; charset=utf-8", b"Not Found", "not JSON"),
        (400, "application/problem+json", b"[1, 2]", "not a JSON object"),
        (409, "application/problem+json", _problem(409, title=None), "'title'"),
        (409, "application/problem+json", _problem(409, detail=None), "'detail'"),
        (413, "application/problem+json", _problem(413, type=7), "'type'"),
        (429, "application/problem+json", _problem(400), "says status 400"),
        (401, "application/problem+json", _problem(401, status="401"), "'status'"),
    ],
)
def test_the_property_flags_bad_answers(status, content_type, body, expect):
    violations = problem_violations(status, content_type, body)
    assert violations and any(expect in v for v in violations), violations


@pytest.mark.parametrize(
    "status, content_type, body",
    [
        (200, "application/json", b'{"status": "ok"}'),
        (201, "image/png", b"\x89PNG"),
        (404, "application/problem+json", _problem(404)),
        (422, "application/problem+json; charset=utf-8", _problem(422, errors=[{"loc": ["query", "x"], "msg": "m"}])),
    ],
)
def test_the_property_passes_good_answers(status, content_type, body):
    assert problem_violations(status, content_type, body) == []


def test_a_deliberate_503_is_still_held_to_the_problem_format():
    assert problem_violations(503, "application/problem+json", _problem(503), server_errors_allowed=True) == []
    assert problem_violations(503, "application/json", b'{"status": "unavailable"}', server_errors_allowed=True)


def test_the_check_raises_on_a_fake_response():
    """The schemathesis check itself (not only the function under it) fails on a 500 and a non-problem 4xx."""

    class Fake:
        def __init__(self, status: int, content_type: str, content: bytes):
            self.status_code, self.headers, self.content = status, {"content-type": [content_type]}, content

    with pytest.raises(AssertionError, match="5xx"):
        problem_document(None, Fake(500, "application/problem+json", _problem(500)), None)
    with pytest.raises(AssertionError, match="application/problem\\+json"):
        problem_document(None, Fake(404, "application/json", b'{"detail": "Not Found"}'), None)
    assert problem_document(None, Fake(404, "application/problem+json", _problem(404)), None) is None
