"""Access control of the service (docs/api.md, "Access"): keys, scopes, asset grants, revocation, open mode, limits.

A few services are started, one per test class (class-scoped fixtures, so that
each one's two worker processes stop before the next class starts):

- ``keyed``: a keys file, a warm data directory (a 30 s record at 12 rpm is
  diagnosed synchronously in about a second): the 401 matrix over every
  ``/v1`` route, scopes, asset grants, revocation, keys never in clear;
- ``quota``: ``job_quota_per_key=1`` and ``sync_budget_s=0`` (every job
  answers 202 at once): the per-key job quota and who may cancel a job;
- ``limited``: ``rate_limit_per_minute=60, rate_burst=3`` over a keys file
  that starts with no keys: the rate limit, and an empty keys file;
- ``open``: no keys file: loopback clients served, other hosts refused.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import logging
import re
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.support import PROJECT_ROOT
from tests.support.service import post_record, wait_ready

#: a running service (its worker pool, receivers, nodes): the service tier, slow (tests/conftest.py)
pytestmark = pytest.mark.service

SHORT_SIMULATION = {"duration_s": 0.5, "fs_hz": 2048, "outputs": ["spectrum"]}
LONG_SIMULATION = {"duration_s": 20, "fs_hz": 5120, "outputs": ["spectrum"]}
OPERATIONS_ROUTES = ("/healthz", "/readyz", "/metrics")


# ------------------------------------------------------------------ helpers
@contextlib.contextmanager
def started_service(
    root: Path, *, warm_from: Path | None = None, client_host: str = "127.0.0.1", **overrides: Any
) -> Iterator[Any]:
    """A started TestClient on ``root/data`` (as ``make_service``, for class-scoped fixtures)."""
    from fastapi.testclient import TestClient

    from app.core.settings import Settings
    from app.web.application import create_app

    data_dir = root / "data"
    if warm_from is not None and not (data_dir / "templates").exists():
        shutil.copytree(warm_from / "templates", data_dir / "templates")
    # the TestClient's Host is "testserver": the one further name these services answer (app/web/origin.py)
    settings = Settings(data_dir=data_dir, **{"workers": 2, "allowed_hosts": "testserver", **overrides})
    app = create_app(settings)
    with TestClient(app, client=(client_host, 50000)) as client:
        client.settings = settings
        yield client


class KeyRing:
    """Keys created in one keys file; remembers every clear key (to look for it where it must not be)."""

    _serial = itertools.count()

    def __init__(self, path: Path):
        from app.access.keys import KeyStore

        self.path = path
        self.store = KeyStore(path)
        self.clear: dict[str, str] = {}

    def create(self, name: str, scopes: tuple | list, assets: tuple | list = ("*",)) -> dict[str, str]:
        """A new key's ``Authorization`` header (the name gets a serial, so a test may run again)."""
        name = f"{name}-{next(self._serial)}"
        key = self.store.create(name, tuple(scopes), tuple(assets))
        self.clear[name] = key
        return bearer(key)

    def name_of(self, headers: dict[str, str]) -> str:
        key = headers["Authorization"].split(" ", 1)[1]
        return next(n for n, k in self.clear.items() if k == key)


def bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def assert_problem(answer: Any, status: int) -> dict[str, Any]:
    assert answer.status_code == status, (answer.request.method, answer.request.url.path, answer.text)
    assert answer.headers["content-type"].startswith("application/problem+json"), answer.headers
    doc = answer.json()
    assert {"type", "title", "status", "detail"} <= set(doc), doc
    assert doc["status"] == status and doc["type"].startswith("/problems/") and doc["detail"], doc
    return doc


def v1_operations(app: Any) -> dict[tuple[str, str], str | None]:
    """Every /v1 operation of ``app``: (METHOD, path) -> the media type of its body (None: no body).

    Taken from the document the app generates from its own routes, so a new route is covered at once.
    """
    operations = {}
    for path, item in app.openapi()["paths"].items():
        if not path.startswith("/v1"):
            continue
        for method, operation in item.items():
            if method.lower() not in ("get", "put", "post", "delete", "patch", "head", "options"):
                continue
            content = (operation.get("requestBody") or {}).get("content") or {}
            operations[(method.upper(), path)] = next(iter(content), None)
    return operations


def _route_table() -> dict[tuple[str, str], str | None]:
    """The /v1 operations of an app built with default settings (not started, nothing written)."""
    from app.core.settings import Settings
    from app.web.application import create_app

    unused = Path(tempfile.gettempdir()) / "planetscope-auth-routes-never-created"
    return v1_operations(create_app(Settings(data_dir=unused, api_keys_file=None)))


OPERATIONS = _route_table()
ROUTES = sorted(OPERATIONS, key=lambda op: (op[1], op[0]))


def call(client: Any, method: str, path: str, headers: dict[str, str] | None = None) -> Any:
    """A well-formed request to ``path`` (path parameters filled with ids that do not exist), with a body of
    the kind the route reads, so that the only thing wrong with it is its key."""
    url = re.sub(r"\{[^}]+\}", "nonexistent-id", path)
    media = OPERATIONS[(method, path)]
    kwargs: dict[str, Any] = {}
    if media == "multipart/form-data":
        kwargs = {
            "files": {"record": ("r.npy", b"\x93NUMPY")},
            "data": {"metadata": json.dumps({"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z"})},
        }
    elif media is not None:
        kwargs = {"json": {}}
    return client.request(method, url, headers=headers or {}, **kwargs)


def post_json(client: Any, path: str, body: dict[str, Any], headers: dict[str, str]) -> Any:
    return client.post(path, json=body, headers=headers)


def template_request(bank: dict[str, Any]) -> dict[str, Any]:
    """The POST /v1/templates body of an existing template set (so that it is found, not built)."""
    return {
        "gearbox": {"preset": bank["gearbox"]},
        "speed_rpm": bank["speed_rpm"],
        "power_kw": bank["power_kw"],
        "fs_hz": bank["fs_hz"],
        "duration_s": bank["duration_s"],
        "degrees_percent": bank["degrees_percent"],
    }


def job_status(client: Any, job_id: str, headers: dict[str, str]) -> str:
    answer = client.get(f"/v1/jobs/{job_id}", headers=headers)
    assert answer.status_code == 200, answer.text
    return answer.json()["status"]


def wait_job(client: Any, job_id: str, headers: dict[str, str], timeout_s: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        job = client.get(f"/v1/jobs/{job_id}", headers=headers).json()
        if job.get("status") in ("done", "failed", "cancelled") or time.monotonic() > deadline:
            return job
        time.sleep(0.2)


# ------------------------------------------------------------------ the keyed service
@pytest.fixture(scope="class")
def keyed(tmp_path_factory, warm_data_dir):
    root = tmp_path_factory.mktemp("auth-keyed")
    ring = KeyRing(root / "keys.json")
    admin = ring.create("admin", ["admin"])
    with started_service(root, warm_from=warm_data_dir, api_keys_file=ring.path) as client:
        assert wait_ready(client)["status"] == "ready"
        client.ring, client.admin = ring, admin
        yield client


@pytest.fixture(scope="class")
def posted(keyed, record_bytes):
    """One diagnosis of WTG-01 and one of WTG-02, posted with an all-assets ingest key."""
    ingest = keyed.ring.create("ingest-all", ["ingest"])
    out = {}
    for asset, at in (("WTG-01", "2026-12-01T10:00:00Z"), ("WTG-02", "2026-12-01T11:00:00Z")):
        answer = post_record(keyed, record_bytes["npy_loose"], headers=ingest, asset_id=asset, measured_at=at)
        assert answer.status_code in (201, 202), answer.text
        if answer.status_code == 202:
            wait_job(keyed, answer.json()["job_id"], keyed.admin)
            answer = keyed.get(f"/v1/diagnoses/{answer.json()['diagnosis_id']}", headers=keyed.admin)
        doc = answer.json()
        assert doc["status"] == "done" and doc["asset_id"] == asset, doc
        out[asset] = doc
    return out


class TestKeyedService:
    # -------------------------------------------------------------- 401 on every /v1 route
    @pytest.mark.parametrize("method, path", ROUTES, ids=[f"{m} {p}" for m, p in ROUTES])
    def test_every_v1_route_needs_a_valid_key(self, keyed, method, path):
        valid = keyed.admin["Authorization"].split(" ", 1)[1]
        cases = {
            "no header": {},
            "unknown key": bearer("ps_" + "A" * 43),
            "valid key with a character changed": bearer(valid[:-1] + ("A" if valid[-1] != "A" else "B")),
            "empty bearer": {"Authorization": "Bearer "},
            "other scheme": {"Authorization": f"Basic {valid}"},
            "bare key": {"Authorization": valid},
        }
        for case, headers in cases.items():
            answer = call(keyed, method, path, headers)
            assert answer.status_code == 401, (case, answer.status_code, answer.text)
            doc = assert_problem(answer, 401)
            assert doc["type"] == "/problems/unauthorized", (case, doc)
            challenge = answer.headers.get("www-authenticate", "")
            assert challenge.lower().startswith("bearer"), (case, answer.headers)

    def test_route_table_covers_the_api(self):
        # the table the test above runs over is the app's own; make sure it is not empty or truncated
        paths = {p for _, p in ROUTES}
        assert {
            "/v1/diagnoses",
            "/v1/diagnoses/{diagnosis_id}",
            "/v1/jobs/{job_id}",
            "/v1/simulations",
            "/v1/templates",
            "/v1/assets",
            "/v1/assets/{asset_id}/trend",
            "/v1/kinematics",
        } <= paths
        assert ("DELETE", "/v1/jobs/{job_id}") in ROUTES and ("POST", "/v1/diagnoses") in ROUTES
        openapi = PROJECT_ROOT / "openapi" / "openapi.json"
        if openapi.exists():
            documented = {
                (m.upper(), p)
                for p, ops in json.loads(openapi.read_text())["paths"].items()
                if p.startswith("/v1")
                for m in ops
            }
            assert documented <= set(ROUTES), documented - set(ROUTES)

    def test_operations_routes_need_no_key(self, keyed):
        for path in OPERATIONS_ROUTES:
            answer = keyed.get(path)
            assert answer.status_code == 200, (path, answer.text)
        assert keyed.get("/metrics").headers["content-type"].startswith("text/plain")

    def test_scheme_is_case_insensitive(self, keyed):
        key = keyed.admin["Authorization"].split(" ", 1)[1]
        assert keyed.get("/v1/gearboxes/presets", headers={"Authorization": f"bearer {key}"}).status_code == 200
        assert keyed.get("/v1/gearboxes/presets", headers={"Authorization": f"BEARER {key}"}).status_code == 200

    # -------------------------------------------------------------- scopes
    def test_ingest_only_key_cannot_read(self, keyed, posted):
        ingest = keyed.ring.create("ingest-only", ["ingest"])
        for path in (
            "/v1/diagnoses",
            f"/v1/diagnoses/{posted['WTG-01']['id']}",
            "/v1/assets",
            "/v1/assets/WTG-01/trend",
            f"/v1/jobs/{posted['WTG-01']['job_id']}",
            "/v1/gearboxes/presets",
            "/v1/templates",
        ):
            doc = assert_problem(keyed.get(path, headers=ingest), 403)
            assert doc["type"] == "/problems/forbidden"
        assert_problem(post_json(keyed, "/v1/simulations", SHORT_SIMULATION, ingest), 403)

    def test_read_key_cannot_ingest_nor_simulate(self, keyed, posted, record_bytes):
        read = keyed.ring.create("read-only", ["read"])
        assert keyed.get("/v1/diagnoses", headers=read).status_code == 200
        assert_problem(
            post_record(
                keyed, record_bytes["npy_loose"], headers=read, asset_id="WTG-01", measured_at="2026-12-02T10:00:00Z"
            ),
            403,
        )
        assert_problem(post_json(keyed, "/v1/simulations", SHORT_SIMULATION, read), 403)
        assert_problem(post_json(keyed, "/v1/templates", {"speed_rpm": 12.0}, read), 403)
        # nothing was stored by the refused post
        items = keyed.get("/v1/diagnoses", params={"since": "2026-12-02T00:00:00Z"}, headers=keyed.admin).json()
        assert items["items"] == []

    def test_simulate_key_can_simulate_and_only_that(self, keyed, record_bytes):
        sim = keyed.ring.create("simulate-only", ["simulate"])
        answer = post_json(keyed, "/v1/simulations", SHORT_SIMULATION, sim)
        assert answer.status_code in (201, 202), answer.text
        if answer.status_code == 201:
            assert answer.json()["status"] == "done" and "spectrum" in answer.json()
        else:
            assert wait_job(keyed, answer.json()["job_id"], keyed.admin)["status"] == "done"
        # and ask for a template set (the warm bank: found, 200)
        bank = keyed.get("/v1/templates", headers=keyed.admin).json()["items"][0]
        answer = post_json(keyed, "/v1/templates", template_request(bank), sim)
        assert answer.status_code == 200 and answer.json()["id"] == bank["id"], answer.text
        assert_problem(keyed.get("/v1/diagnoses", headers=sim), 403)
        assert_problem(
            post_record(
                keyed, record_bytes["npy_loose"], headers=sim, asset_id="WTG-01", measured_at="2026-12-03T10:00:00Z"
            ),
            403,
        )

    def test_admin_can_do_everything(self, keyed, posted, record_bytes):
        admin = keyed.admin
        for path in (
            "/v1/diagnoses",
            f"/v1/diagnoses/{posted['WTG-02']['id']}",
            "/v1/assets",
            "/v1/assets/WTG-02/trend",
            f"/v1/jobs/{posted['WTG-02']['job_id']}",
            "/v1/gearboxes/presets",
            "/v1/templates",
            f"/v1/diagnoses/{posted['WTG-02']['id']}/envelope",
        ):
            answer = keyed.get(path, headers=admin)
            assert answer.status_code == 200, (path, answer.text)
        answer = post_record(
            keyed, record_bytes["npy_loose"], headers=admin, asset_id="WTG-03", measured_at="2026-12-04T10:00:00Z"
        )
        assert answer.status_code == 201, answer.text
        answer = post_json(keyed, "/v1/simulations", SHORT_SIMULATION, admin)
        assert answer.status_code in (201, 202), answer.text
        simulation_id = answer.json().get("id") or answer.json().get("simulation_id")
        assert keyed.get(f"/v1/simulations/{simulation_id}", headers=admin).status_code == 200
        assert post_json(keyed, "/v1/kinematics", {"speed_rpm": 12.0}, admin).status_code == 200
        # the warm bank: asking for it again is found (200), not rebuilt
        bank = keyed.get("/v1/templates", headers=admin).json()["items"][0]
        answer = post_json(keyed, "/v1/templates", template_request(bank), admin)
        assert answer.status_code == 200 and answer.json()["id"] == bank["id"], answer.text

    # -------------------------------------------------------------- asset grants
    def test_read_key_sees_only_its_assets(self, keyed, posted):
        mine, theirs = posted["WTG-01"], posted["WTG-02"]
        read1 = keyed.ring.create("read-wtg01", ["read"], ["WTG-01"])
        forbidden = [
            f"/v1/diagnoses/{theirs['id']}",
            f"/v1/diagnoses/{theirs['id']}/spectrum",
            f"/v1/diagnoses/{theirs['id']}/envelope",
            "/v1/assets/WTG-02/trend",
            f"/v1/jobs/{theirs['job_id']}",
            "/v1/diagnoses?asset_id=WTG-02",
        ]
        for path in forbidden:
            doc = assert_problem(keyed.get(path, headers=read1), 403)
            assert doc["type"] == "/problems/forbidden", path
            # the PNG variants too
            assert_problem(keyed.get(path, headers={**read1, "Accept": "image/png"}), 403)
        allowed = [
            f"/v1/diagnoses/{mine['id']}",
            f"/v1/diagnoses/{mine['id']}/spectrum?fmax_hz=500",
            f"/v1/diagnoses/{mine['id']}/envelope",
            "/v1/assets/WTG-01/trend",
            f"/v1/jobs/{mine['job_id']}",
            "/v1/diagnoses?asset_id=WTG-01",
        ]
        for path in allowed:
            answer = keyed.get(path, headers=read1)
            assert answer.status_code == 200, (path, answer.text)
        # nor may it cancel the other asset's job
        assert_problem(keyed.delete(f"/v1/jobs/{theirs['job_id']}", headers=read1), 403)

    def test_lists_show_only_granted_assets(self, keyed, posted):
        read1 = keyed.ring.create("read-wtg01-lists", ["read"], ["WTG-01"])
        every = keyed.get("/v1/diagnoses", params={"limit": 500}, headers=keyed.admin).json()["items"]
        assert {"WTG-01", "WTG-02"} <= {d["asset_id"] for d in every}  # the lists below are not vacuous
        seen = keyed.get("/v1/diagnoses", params={"limit": 500}, headers=read1).json()["items"]
        assert seen and {d["asset_id"] for d in seen} == {"WTG-01"}, seen
        assert posted["WTG-01"]["id"] in {d["id"] for d in seen}
        # page by page too
        ids, cursor = [], None
        while True:
            page = keyed.get(
                "/v1/diagnoses", params={"limit": 1, **({"cursor": cursor} if cursor else {})}, headers=read1
            ).json()
            ids += [(d["id"], d["asset_id"]) for d in page["items"]]
            cursor = page["next_cursor"]
            if not cursor:
                break
        assert {a for _, a in ids} == {"WTG-01"} and len(ids) == len(seen)
        fleet = keyed.get("/v1/assets", headers=read1)
        assert fleet.status_code == 200, fleet.text
        assert [a["asset_id"] for a in fleet.json()["items"]] == ["WTG-01"]
        everyone = keyed.get("/v1/assets", headers=keyed.admin).json()["items"]
        assert {"WTG-01", "WTG-02"} <= {a["asset_id"] for a in everyone}

    def test_ingest_key_posts_only_for_its_assets(self, keyed, posted, record_bytes):
        ingest1 = keyed.ring.create("ingest-wtg01", ["ingest"], ["WTG-01"])
        before = keyed.get("/v1/diagnoses", params={"asset_id": "WTG-02", "limit": 500}, headers=keyed.admin).json()
        doc = assert_problem(
            post_record(
                keyed, record_bytes["npy_loose"], headers=ingest1, asset_id="WTG-02", measured_at="2026-12-05T10:00:00Z"
            ),
            403,
        )
        assert doc["type"] == "/problems/forbidden"
        after = keyed.get("/v1/diagnoses", params={"asset_id": "WTG-02", "limit": 500}, headers=keyed.admin).json()
        assert len(after["items"]) == len(before["items"]), "a refused post stored a diagnosis"
        # a repeat of the WTG-02 record (same asset, time and content) is refused too, not answered from the store
        assert_problem(
            post_record(
                keyed, record_bytes["npy_loose"], headers=ingest1, asset_id="WTG-02", measured_at="2026-12-01T11:00:00Z"
            ),
            403,
        )
        # while its own asset is accepted
        answer = post_record(
            keyed, record_bytes["npy_loose"], headers=ingest1, asset_id="WTG-01", measured_at="2026-12-05T10:00:00Z"
        )
        assert answer.status_code == 201, answer.text

    # -------------------------------------------------------------- revocation
    def test_revoked_key_is_refused_without_a_restart(self, keyed):
        headers = keyed.ring.create("to-revoke", ["read"])
        name = keyed.ring.name_of(headers)
        assert keyed.get("/v1/diagnoses", headers=headers).status_code == 200
        other = keyed.ring.create("stays", ["read"])
        keyed.ring.store.revoke(name)
        answer = keyed.get("/v1/diagnoses", headers=headers)
        doc = assert_problem(answer, 401)
        assert doc["type"] == "/problems/unauthorized" and "www-authenticate" in answer.headers
        assert keyed.get("/v1/diagnoses", headers=other).status_code == 200
        # a new key under the same name is a new key: the old one stays refused
        key = keyed.ring.store.create(name, ("read",), ("*",))
        keyed.ring.clear[name + "-revoked"], keyed.ring.clear[name] = keyed.ring.clear[name], key
        assert keyed.get("/v1/diagnoses", headers=bearer(key)).status_code == 200
        assert_problem(keyed.get("/v1/diagnoses", headers=headers), 401)

    # -------------------------------------------------------------- no key in clear
    def test_keys_never_appear_in_clear(self, keyed, posted, record_bytes, capfd):
        from app.core import logs

        # JSON logs on stderr (captured by capfd) and a handler of our own on the service's logger
        saved = {
            name: (
                logging.getLogger(name).handlers[:],
                logging.getLogger(name).level,
                logging.getLogger(name).propagate,
            )
            for name in ("planetscope", "uvicorn", "uvicorn.error")
        }
        access_disabled = logging.getLogger("uvicorn.access").disabled
        buffer = io.StringIO()
        try:
            logs.configure("INFO")
            own = logging.StreamHandler(buffer)
            own.setFormatter(logs.JsonFormatter())
            logging.getLogger("planetscope").addHandler(own)
            answers = self._sweep(keyed, posted, record_bytes)
        finally:
            for name, (handlers, level, propagate) in saved.items():
                logger = logging.getLogger(name)
                logger.handlers[:] = handlers
                logger.setLevel(level)
                logger.propagate = propagate
            logging.getLogger("uvicorn.access").disabled = access_disabled
        captured = capfd.readouterr()
        log_text = captured.err + captured.out + buffer.getvalue()
        assert '"message": "request"' in log_text, "the request log was not captured; the check would be vacuous"

        secrets = {name: key for name, key in keyed.ring.clear.items()}
        secrets["wrong-key"] = self.WRONG_KEY
        needles = {name: [key, key[len("ps_") :]] for name, key in secrets.items()}

        for answer in answers:
            text = answer.text + "\n" + "\n".join(f"{k}: {v}" for k, v in answer.headers.items())
            for name, forms in needles.items():
                for form in forms:
                    assert form not in text, (
                        f"the key {name!r} is in the answer to {answer.request.method} {answer.request.url}"
                    )
        for name, forms in needles.items():
            for form in forms:
                assert form not in log_text, f"the key {name!r} is in the log output"

        data_dir = keyed.settings.data_dir
        database = [data_dir / "planetscope.db", data_dir / "planetscope.db-wal", data_dir / "planetscope.db-shm"]
        assert database[0].exists()
        files = [p for p in data_dir.rglob("*") if p.is_file()]
        assert set(p for p in database if p.exists()) <= set(files)
        for path in files:
            blob = path.read_bytes()
            for name, forms in needles.items():
                for form in forms:
                    assert form.encode() not in blob, f"the key {name!r} is stored in clear in {path}"

        from app.access.keys import key_digest

        text = keyed.ring.path.read_text()
        stored = json.loads(text)["keys"]
        assert stored, "no keys in the keys file?"
        for entry in stored:
            assert re.fullmatch(r"sha256:[0-9a-f]{64}", entry["hash"]), entry
            assert set(entry) <= {"id", "name", "hash", "scopes", "assets", "created_at"}, entry
        live = {e["name"]: e["hash"] for e in stored}
        for name, key in keyed.ring.clear.items():
            for form in (key, key[len("ps_") :]):
                assert form not in text, f"the key {name!r} is in clear in the keys file"
            if name in live:
                assert live[name] == key_digest(key)

    WRONG_KEY = "ps_" + "Zm9vYmFyYmF6cXV4cXV1eHhjb3JnZ3JhdWx0Z2FycGx5d2FsZG8"

    def _sweep(self, keyed, posted, record_bytes) -> list[Any]:
        """Requests with every key of the ring (and a wrong one) over routes that answer 2xx and 4xx."""
        answers = []
        mine, theirs = posted["WTG-01"], posted["WTG-02"]
        for key in list(keyed.ring.clear.values()) + [self.WRONG_KEY]:
            headers = {**bearer(key), "Idempotency-Key": "sweep-1"}
            for path in (
                "/v1/diagnoses",
                f"/v1/diagnoses/{mine['id']}",
                f"/v1/diagnoses/{theirs['id']}",
                "/v1/assets",
                "/v1/assets/WTG-02/trend",
                f"/v1/jobs/{theirs['job_id']}",
                "/v1/diagnoses/dg_nope",
                "/v1/diagnoses?limit=100000",
                "/v1/gearboxes/presets",
                "/v1/templates",
                "/v1/simulations/sim_nope",
            ):
                answers.append(keyed.get(path, headers=headers))
            answers.append(post_json(keyed, "/v1/kinematics", {"speed_rpm": 12.0}, headers))
            answers.append(post_json(keyed, "/v1/simulations", {"duration_s": -1}, headers))
            answers.append(keyed.delete(f"/v1/jobs/{mine['job_id']}", headers=headers))
            # a repeat of an earlier post (200 for an ingest key, 403 / 401 otherwise) and a WTG-02 one
            answers.append(
                post_record(
                    keyed,
                    record_bytes["npy_loose"],
                    headers=headers,
                    asset_id="WTG-01",
                    measured_at="2026-12-01T10:00:00Z",
                )
            )
            answers.append(
                post_record(
                    keyed, b"not a record", headers=headers, asset_id="WTG-02", measured_at="2026-12-06T10:00:00Z"
                )
            )
        assert {a.status_code for a in answers} >= {200, 401, 403, 404, 422}, {a.status_code for a in answers}
        return answers


# ------------------------------------------------------------------ quota and cancelling
@pytest.fixture(scope="class")
def quota(tmp_path_factory, warm_data_dir):
    root = tmp_path_factory.mktemp("auth-quota")
    ring = KeyRing(root / "keys.json")
    admin = ring.create("admin", ["admin"])
    with started_service(
        root, warm_from=warm_data_dir, api_keys_file=ring.path, job_quota_per_key=1, sync_budget_s=0
    ) as client:
        assert wait_ready(client)["status"] == "ready"
        client.ring, client.admin = ring, admin
        yield client


def start_long_job(client: Any, headers: dict[str, str]) -> str:
    answer = post_json(client, "/v1/simulations", LONG_SIMULATION, headers)
    assert answer.status_code == 202, answer.text
    job_id = answer.json()["job_id"]
    assert job_status(client, job_id, client.admin) in ("queued", "running")
    return job_id


def cancel_quietly(client: Any, job_id: str) -> None:
    client.delete(f"/v1/jobs/{job_id}", headers=client.admin)


class TestQuotaAndCancel:
    def test_second_job_of_a_key_over_its_quota_is_429(self, quota):
        sim = quota.ring.create("quota-sim", ["simulate"])
        other = quota.ring.create("quota-other", ["simulate"])
        first = start_long_job(quota, sim)
        others = []
        try:
            answer = post_json(quota, "/v1/simulations", SHORT_SIMULATION, sim)
            doc = assert_problem(answer, 429)
            assert doc["type"] == "/problems/too-many-requests"
            assert int(answer.headers["retry-after"]) >= 1
            # a template job counts against the same quota
            assert_problem(
                post_json(
                    quota, "/v1/templates", {"speed_rpm": 13.0, "duration_s": 30.0, "degrees_percent": [0, 50]}, sim
                ),
                429,
            )
            # the quota is per key: another key is still served
            answer = post_json(quota, "/v1/simulations", SHORT_SIMULATION, other)
            assert answer.status_code in (201, 202), answer.text
            others.append(answer.json().get("job_id"))
            assert job_status(quota, first, quota.admin) in ("queued", "running"), "the first job ended too soon"
        finally:
            cancel_quietly(quota, first)
        assert job_status(quota, first, quota.admin) == "cancelled"
        # a cancelled job no longer counts
        answer = post_json(quota, "/v1/simulations", SHORT_SIMULATION, sim)
        assert answer.status_code in (201, 202), answer.text
        others.append(answer.json().get("job_id"))
        for job_id in others:
            if job_id:
                assert wait_job(quota, job_id, quota.admin)["status"] in ("done", "cancelled")

    def test_only_the_creator_or_an_admin_may_cancel(self, quota):
        creator = quota.ring.create("creator", ["simulate", "read"])
        stranger = quota.ring.create("stranger", ["simulate", "read"])
        reader = quota.ring.create("reader", ["read"])
        job_id = start_long_job(quota, creator)
        try:
            for headers in (stranger, reader):
                doc = assert_problem(quota.delete(f"/v1/jobs/{job_id}", headers=headers), 403)
                assert doc["type"] == "/problems/forbidden"
                assert job_status(quota, job_id, quota.admin) in ("queued", "running")
            assert_problem(quota.delete(f"/v1/jobs/{job_id}"), 401)
            answer = quota.delete(f"/v1/jobs/{job_id}", headers=creator)
            assert answer.status_code == 200, answer.text
            assert answer.json()["status"] == "cancelled"
        finally:
            cancel_quietly(quota, job_id)
        # an admin may cancel anyone's job
        job_id = start_long_job(quota, creator)
        try:
            answer = quota.delete(f"/v1/jobs/{job_id}", headers=quota.admin)
            assert answer.status_code == 200 and answer.json()["status"] == "cancelled", answer.text
        finally:
            cancel_quietly(quota, job_id)

    def test_creator_with_only_the_simulate_scope_may_cancel_its_job(self, quota):
        # DELETE /v1/jobs/{id} is "its creator or an admin key"; a simulate key creates simulation jobs
        creator = quota.ring.create("simulate-creator", ["simulate"])
        job_id = start_long_job(quota, creator)
        try:
            answer = quota.delete(f"/v1/jobs/{job_id}", headers=creator)
            assert answer.status_code == 200, answer.text
            assert job_status(quota, job_id, quota.admin) == "cancelled"
        finally:
            cancel_quietly(quota, job_id)


# ------------------------------------------------------------------ rate limit and an empty keys file
@pytest.fixture(scope="class")
def limited(tmp_path_factory):
    root = tmp_path_factory.mktemp("auth-limited")
    keys_file = root / "keys.json"
    keys_file.write_text(json.dumps({"keys": []}))
    with started_service(root, api_keys_file=keys_file, rate_limit_per_minute=60, rate_burst=3, workers=1) as client:
        client.ring = KeyRing(keys_file)
        yield client


class TestRateLimitAndEmptyKeys:
    PROBES = ("/v1/diagnoses", "/v1/assets", "/v1/gearboxes/presets", "/v1/templates")

    def _refused(self, client: Any, statuses: tuple = (401,)) -> None:
        for path in self.PROBES:
            for headers in ({}, bearer("ps_" + "x" * 43), {"Authorization": "Bearer "}):
                answer = client.get(path, headers=headers)
                assert answer.status_code in statuses, (path, headers, answer.status_code, answer.text)
                assert_problem(answer, answer.status_code)

    def test_empty_keys_file_admits_nobody(self, limited):
        path = limited.ring.path
        saved = path.read_bytes()
        try:
            path.write_text(json.dumps({"keys": []}))
            self._refused(limited)
            assert limited.get("/healthz").status_code == 200
            # the file gone: still nobody
            path.unlink()
            self._refused(limited)
            # a zero-byte file: nobody either (401, or 503 for an unreadable file), never served
            path.write_bytes(b"")
            self._refused(limited, statuses=(401, 503))
            # revoking the last key does not open the service
            path.write_text(json.dumps({"keys": []}))
            headers = limited.ring.create("last", ["read"])
            assert limited.get("/v1/gearboxes/presets", headers=headers).status_code == 200
            limited.ring.store.revoke(limited.ring.name_of(headers))
            self._refused(limited)
            assert_problem(limited.get("/v1/gearboxes/presets", headers=headers), 401)
        finally:
            path.write_bytes(saved)

    def test_rate_limit_per_key(self, limited):
        first = limited.ring.create("rate-a", ["read"])
        second = limited.ring.create("rate-b", ["read"])
        for i in range(3):
            answer = limited.get("/v1/gearboxes/presets", headers=first)
            assert answer.status_code == 200, (i, answer.text)
        answer = limited.get("/v1/gearboxes/presets", headers=first)
        doc = assert_problem(answer, 429)
        assert doc["type"] == "/problems/too-many-requests"
        retry = int(answer.headers["retry-after"])
        assert 1 <= retry <= 60
        # another key is still served, at once
        assert limited.get("/v1/gearboxes/presets", headers=second).status_code == 200
        # other routes share the key's budget
        assert_problem(limited.get("/v1/diagnoses", headers=first), 429)
        # after the advertised wait the key is served again
        time.sleep(retry + 0.1)
        assert limited.get("/v1/gearboxes/presets", headers=first).status_code == 200


# ------------------------------------------------------------------ open mode (no keys file)
@pytest.fixture(scope="class")
def open_service(tmp_path_factory):
    root = tmp_path_factory.mktemp("auth-open")
    records: list[logging.LogRecord] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    logger = logging.getLogger("planetscope")
    handler, level = Collect(level=logging.DEBUG), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        with started_service(root, api_keys_file=None, workers=1) as client:
            client.startup_logs = [r.getMessage() for r in records]
            yield client
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


class TestOpenMode:
    def test_start_up_says_it_is_open(self, open_service):
        assert any("no API keys" in m for m in open_service.startup_logs), open_service.startup_logs

    def test_loopback_client_is_served_without_a_key(self, open_service):
        for path in ("/v1/diagnoses", "/v1/assets", "/v1/gearboxes/presets", "/v1/templates"):
            answer = open_service.get(path)
            assert answer.status_code == 200, (path, answer.text)
        assert post_json(open_service, "/v1/kinematics", {"speed_rpm": 12.0}, {}).status_code == 200
        assert_problem(open_service.get("/v1/jobs/job_nope"), 404)

    @pytest.mark.parametrize("host", ["10.1.2.3", "192.168.0.7", "2001:db8::1"])
    def test_non_loopback_client_is_refused(self, open_service, host):
        from fastapi.testclient import TestClient

        # another client of the same running app, from another address (requests only: no second start-up)
        remote = TestClient(open_service.app, client=(host, 50000))
        for method, path in ROUTES:
            for headers in ({}, bearer("ps_" + "y" * 43)):
                answer = call(remote, method, path, headers)
                doc = assert_problem(answer, 403)
                assert doc["type"] == "/problems/forbidden", (method, path)
        assert remote.get("/healthz").status_code == 200
