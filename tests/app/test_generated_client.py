"""Issue #23, "An integrator's first hour": a client generated from the committed OpenAPI document works.

``openapi-python-client`` (a test extra) generates a client from openapi/openapi.json, as an integrator would.
The generator must say nothing: any warning of its (a schema it could not make a model of, a response it
cannot parse, an endpoint it skips) names a part of the document that a generated client lacks, and every
schema of ``components.schemas`` must have become a model class.

Then, against a real ``planetscope serve`` on loopback (keys, a warm template bank, a synchronous budget of 0
so that every post is a job), the generated client alone posts a diagnosis (a multipart record and its
metadata, built with the generated ``DiagnosisMetadata``), follows its job, reads the diagnosis back, posts a
simulation and reads it back. Every answer must be parsed into the model the document names for it: a
``parsed`` of None with a 200 is the generated client failing to read the answer (as the inline simulation
request once made it drop the whole ``Simulation`` model); the model must give back all of the answer; and no
field may land untyped in ``additional_properties`` of a schema that does not declare itself open
(``additionalProperties: true``, as SeverityOut and Features do).
"""

from __future__ import annotations

import datetime as dt
import importlib
import io
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.access.keys import KeyStore
from tests.app import test_service_e2e as e2e
from tests.support.service import FS_HZ, SPEED_RPM

OPENAPI = e2e.OPENAPI
# the end-to-end test's real server: a data dir with the warm templates, a keys file and a synchronous budget of
# 0 (service_env), and the servers it starts, each killed at teardown (servers)
service_env = e2e.service_env
servers = e2e.servers

#: the generated package's name (its folder in the temporary directory)
PACKAGE = "planetscope_client"
#: the generator's console script, installed with the test extra beside this interpreter
GENERATOR = Path(sys.executable).with_name("openapi-python-client")
#: what the generator prints above its warnings (or errors) of a document it could not wholly generate
GENERATOR_TROUBLE = ("Warning(s) encountered while generating", "Error(s) encountered while generating")
#: the generator's lines that name a part of the document it could not generate (openapi_python_client.parser)
GENERATOR_WARNINGS = (
    "Cannot parse response",
    "Could not generate",
    "Unable to",
    "Failure to process",
    "WARNING parsing",
    "Problem creating",
    "Found conflicting",
    "Conflicting property",
    "Unsupported",
    "Invalid",
    "Could not find",
    "Skipping",
    "failed",
)
POWER_KW = 2000.0
#: the simulation's length [s] (short: its job runs the simulator)
SIMULATION_S = 8.0
JOB_TIMEOUT_S = 180.0


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Iterator[dict[str, Any]]:
    """The client generated from openapi/openapi.json: {"returncode" and "output": the generator's exit code and
    what it printed, "root": the folder holding the package, "package": the imported package, or None}. The
    package is imported from a temporary folder and forgotten again at the end of the module."""
    assert GENERATOR.exists(), f"no {GENERATOR}: openapi-python-client is a test extra (pip install -e '.[test]')"
    root = tmp_path_factory.mktemp("generated-client")
    env = dict(os.environ)
    # the generator's formatting hooks call ruff (a test extra, beside this interpreter) through PATH
    env["PATH"] = os.pathsep.join([str(GENERATOR.parent), env.get("PATH", "")])
    done = subprocess.run(
        [
            str(GENERATOR),
            "generate",
            "--path",
            str(OPENAPI),
            "--output-path",
            str(root / PACKAGE),
            "--meta",
            "none",
            "--fail-on-warning",
        ],
        cwd=root,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=300,
    )
    output = done.stdout + done.stderr
    sys.path.insert(0, str(root))
    try:
        package = importlib.import_module(PACKAGE) if (root / PACKAGE / "__init__.py").exists() else None
        yield {"returncode": done.returncode, "output": output, "root": root, "package": package}
    finally:
        sys.path.remove(str(root))
        for name in [name for name in sys.modules if name == PACKAGE or name.startswith(PACKAGE + ".")]:
            del sys.modules[name]


def generator_warnings(output: str) -> list[str]:
    """The lines of the generator's output that name something it could not generate."""
    return [line.strip() for line in output.splitlines() if any(mark in line for mark in GENERATOR_WARNINGS)]


def test_the_generator_builds_every_model_without_a_warning(generated):
    output = generated["output"]
    trouble = [mark for mark in GENERATOR_TROUBLE if mark in output]
    assert generated["returncode"] == 0 and not trouble, (
        f"openapi-python-client could not wholly generate a client from {OPENAPI.name} (exit "
        f"{generated['returncode']}):\n" + "\n".join(generator_warnings(output)) + f"\n\nits whole output:\n{output}"
    )
    assert generated["package"] is not None, output

    from openapi_python_client.strings import ClassName

    models = importlib.import_module(f"{PACKAGE}.models")
    schemas = json.loads(OPENAPI.read_text())["components"]["schemas"]
    # the generator's own name of each schema's class ("Body_post_diagnosis" is BodyPostDiagnosis)
    missing = {name: ClassName(name, "field_") for name in schemas if not hasattr(models, ClassName(name, "field_"))}
    assert not missing, f"schemas with no model class in the generated client: {missing}"
    for name in schemas:
        model = getattr(models, ClassName(name, "field_"))
        # every schema of this document is an object: a model the client parses answers with
        assert callable(getattr(model, "from_dict", None)), (name, model)


# ---------------------------------------------------------------- the integrator's calls
def read(response: Any, status: int | tuple[int, ...], *types: type) -> Any:
    """The parsed body of a generated client's ``Response``, checked: the ``status`` (one of them), parsed (not
    None) into one of ``types``, every field of it named by the document (``undocumented``), and all of the
    answer held by the model (``lost_in_parsing``)."""
    statuses = (status,) if isinstance(status, int) else status
    assert response.status_code in statuses, (response.status_code, response.content[:2000])
    model = response.parsed
    assert model is not None, (
        f"the generated client did not parse a {response.status_code} answer: {response.content[:2000]!r}"
    )
    assert isinstance(model, types), (type(model), types, response.content[:2000])
    fields = undocumented(model)
    assert not fields, f"fields of the answer that the document does not name (untyped in the client): {fields}"
    lost = lost_in_parsing(model.to_dict(), json.loads(response.content))
    assert not lost, f"the {type(model).__name__} model does not give back what it read: {lost}"
    return model


def undocumented(value: Any, where: str = "") -> list[str]:
    """The fields of a parsed answer that the document does not name (``additional_properties`` of a model of a
    component schema that does not declare ``additionalProperties: true``), as paths."""
    from openapi_python_client.strings import ClassName

    schemas = json.loads(OPENAPI.read_text())["components"]["schemas"]
    closed = {ClassName(name, "field_") for name, s in schemas.items() if s.get("additionalProperties") is not True}
    found: list[str] = []
    if isinstance(value, list):
        for i, item in enumerate(value):
            found += undocumented(item, f"{where}[{i}]")
    elif hasattr(value, "additional_properties") and hasattr(value, "__attrs_attrs__"):
        # inline objects (SimulationSpectrumType0, ...) are free-form: only component schemas name their fields
        if type(value).__name__ in closed:
            found += [f"{where}.{key} ({type(value).__name__})" for key in value.additional_properties]
        for attribute in value.__attrs_attrs__:
            if attribute.name != "additional_properties":
                found += undocumented(getattr(value, attribute.name), f"{where}.{attribute.name}")
    return found


def lost_in_parsing(model: Any, raw: Any, where: str = "") -> list[str]:
    """Where a parsed answer's ``to_dict()`` differs from the JSON it was parsed from (empty: the model holds all
    of it). A date-time is compared as one (the service writes UTC as ``Z``, the model as ``+00:00``)."""
    if isinstance(raw, dict) and isinstance(model, dict):
        keys = sorted(set(raw) | set(model))
        return [
            path
            for k in keys
            for path in lost_in_parsing(model.get(k, "<absent>"), raw.get(k, "<absent>"), f"{where}.{k}")
        ]
    if isinstance(raw, list) and isinstance(model, list) and len(raw) == len(model):
        return [
            path
            for i, (m, r) in enumerate(zip(model, raw, strict=True))
            for path in lost_in_parsing(m, r, f"{where}[{i}]")
        ]
    if isinstance(raw, str) and isinstance(model, str) and raw != model:
        try:
            if dt.datetime.fromisoformat(raw) == dt.datetime.fromisoformat(model):
                return []
        except ValueError:
            pass
    return [] if model == raw else [f"{where}: {raw!r} read as {model!r}"]


def follow_job(client: Any, job_id: str) -> Any:
    """GET /v1/jobs/{id} through the generated client until the job has ended; its last ``Job``."""
    from planetscope_client.api.jobs import get_job
    from planetscope_client.models import Job, JobStatus

    deadline = time.monotonic() + JOB_TIMEOUT_S
    while True:
        job = read(get_job.sync_detailed(job_id, client=client), 200, Job)
        assert isinstance(job.status, JobStatus), job
        if job.status in (JobStatus.DONE, JobStatus.FAILED, JobStatus.CANCELLED) or time.monotonic() > deadline:
            return job
        time.sleep(0.25)


@pytest.mark.slow  # a real server, a template bank and two jobs
def test_an_integrator_posts_a_diagnosis_and_a_simulation_and_reads_both_back(
    generated, service_env, servers, record_bytes, tmp_path
):
    assert generated["package"] is not None, generated["output"]
    from planetscope_client import AuthenticatedClient
    from planetscope_client.api.diagnoses import get_diagnosis, post_diagnosis
    from planetscope_client.api.simulations import get_simulation, post_simulation
    from planetscope_client.models import (
        Accepted,
        BodyPostDiagnosis,
        Diagnosis,
        DiagnosisMetadata,
        DiagnosisStatus,
        Fault,
        JobKind,
        JobStatus,
        OperatingPointOut,
        RecordInfo,
        SeverityOut,
        SeverityOutStateType0,
        Simulation,
        SimulationAsPosted,
        SimulationRequest,
        SimulationRequestOutputsItem,
        SimulationSpectrumType0,
        SimulationStatus,
    )
    from planetscope_client.types import File

    env, _ = service_env
    # the integrator's key: the e2e key (ingest, read) cannot post a simulation
    key = KeyStore(Path(env["PLANETSCOPE_API_KEYS_FILE"])).create("integrator", ["ingest", "read", "simulate"], ["*"])
    # the session's 30 s record, planet 1 60 % loose (a record must span 4 carrier turns: 20 s at 12 rpm)
    record = record_bytes["npy_loose"]
    measured_at = dt.datetime(2026, 12, 1, 10, 0, tzinfo=dt.UTC)

    server = servers.start(env, tmp_path / "serve.log")
    with httpx.Client(timeout=30) as probe:
        server.wait_ready(probe)
    client = AuthenticatedClient(base_url=server.base_url, token=key, timeout=httpx.Timeout(60.0))
    with client:
        # ---- a diagnosis: the record and its metadata, multipart
        metadata = DiagnosisMetadata(
            asset_id="WTG-23", measured_at=measured_at, fs_hz=FS_HZ, speed_rpm=SPEED_RPM, power_kw=POWER_KW
        )
        body = BodyPostDiagnosis(
            metadata=json.dumps(metadata.to_dict()),
            record=File(payload=io.BytesIO(record), file_name="record.npy", mime_type="application/octet-stream"),
        )
        answer = read(post_diagnosis.sync_detailed(client=client, body=body), (201, 202), Diagnosis, Accepted)
        if isinstance(answer, Accepted):
            assert isinstance(answer.diagnosis_id, str) and answer.status_url == f"/v1/jobs/{answer.job_id}", answer
            job = follow_job(client, answer.job_id)
            assert job.status == JobStatus.DONE and job.kind == JobKind.DIAGNOSIS, (job, server.log())
            diagnosis_id = answer.diagnosis_id
        else:
            diagnosis_id = answer.id

        diagnosis = read(get_diagnosis.sync_detailed(diagnosis_id, client=client), 200, Diagnosis)
        assert diagnosis.id == diagnosis_id and diagnosis.asset_id == "WTG-23"
        assert diagnosis.status == DiagnosisStatus.DONE, diagnosis
        assert diagnosis.measured_at == measured_at
        assert isinstance(diagnosis.record, RecordInfo) and diagnosis.record.format_ == "npy", diagnosis.record
        assert isinstance(diagnosis.operating_point, OperatingPointOut), diagnosis.operating_point
        assert abs(diagnosis.operating_point.speed_rpm / SPEED_RPM - 1.0) < 1e-3, diagnosis.operating_point
        severity = diagnosis.severity
        assert isinstance(severity, SeverityOut), severity
        assert isinstance(severity.state, SeverityOutStateType0), severity
        assert isinstance(severity.degree_percent, float), severity
        assert severity.state == SeverityOutStateType0.ALARM, severity
        assert 45.0 <= severity.degree_percent <= 75.0, severity  # as test_service_e2e reads it

        # ---- a simulation
        request = SimulationRequest(
            speed_rpm=SPEED_RPM,
            power_kw=POWER_KW,
            fs_hz=FS_HZ,
            duration_s=SIMULATION_S,
            fault=Fault(planet=1, degree_percent=40.0),
            outputs=[SimulationRequestOutputsItem.SPECTRUM],
        )
        answer = read(post_simulation.sync_detailed(client=client, body=request), (201, 202), Simulation, Accepted)
        if isinstance(answer, Accepted):
            assert isinstance(answer.simulation_id, str), answer
            job = follow_job(client, answer.job_id)
            assert job.status == JobStatus.DONE and job.kind == JobKind.SIMULATION, (job, server.log())
            simulation_id = answer.simulation_id
        else:
            simulation_id = answer.id

        simulation = read(get_simulation.sync_detailed(simulation_id, client=client), 200, Simulation)
        assert simulation.id == simulation_id and simulation.status == SimulationStatus.DONE, simulation
        assert isinstance(simulation.created_at, dt.datetime)
        assert isinstance(simulation.request, SimulationAsPosted), simulation.request
        posted = simulation.request.additional_properties
        assert posted["speed_rpm"] == SPEED_RPM and posted["duration_s"] == SIMULATION_S, posted
        assert posted["fault"] == {"planet": 1, "degree_percent": 40.0}, posted
        assert isinstance(simulation.spectrum, SimulationSpectrumType0), simulation.spectrum
        assert simulation.spectrum.additional_properties, simulation.spectrum
        assert isinstance(simulation.signal_url, str), simulation
