"""docker-compose.yml against what the service reads (no Docker engine is needed): every PLANETSCOPE_ variable is
a setting and parses, every command is one of the CLI's, and the parts name each other consistently (the
database URL and the PostgreSQL service, the blob URL's bucket and the one made, the S3 endpoint and the
store, its credentials)."""

from __future__ import annotations

import os
from typing import Any
from urllib.parse import urlparse

import pytest
import yaml
from sqlalchemy.engine import make_url

from app.core.settings import Settings
from tests.support import PROJECT_ROOT


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load((PROJECT_ROOT / "docker-compose.yml").read_text())


def planetscope_services(compose: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The services run from the project's image with a command (the API and worker nodes)."""
    return {name: s for name, s in compose["services"].items() if "build" in s and "command" in s}


def node_settings(service: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> Settings:
    for name in [n for n in os.environ if n.startswith("PLANETSCOPE_")]:
        monkeypatch.delenv(name)
    for name, value in service["environment"].items():
        monkeypatch.setenv(name, str(value))
    return Settings()


def test_every_planetscope_variable_is_a_setting(compose):
    fields = {f"PLANETSCOPE_{name.upper()}" for name in Settings.model_fields}
    for name, service in compose["services"].items():
        unknown = {k for k in service.get("environment", {}) if k.startswith("PLANETSCOPE_")} - fields
        assert not unknown, f"{name}: {sorted(unknown)} are not settings (app/core/settings.py)"


def test_the_nodes_commands_and_settings(compose, monkeypatch):
    from app.cli import build_parser

    nodes = planetscope_services(compose)
    commands = {name: s["command"][0] for name, s in nodes.items()}
    assert sorted(commands.values()) == ["serve", "serve", "worker", "worker", "worker"], commands
    ids = set()
    for name, service in nodes.items():
        build_parser().parse_args(service["command"])  # a command the CLI takes, with its options
        settings = node_settings(service, monkeypatch)
        assert settings.queue == "procrastinate", name
        assert make_url(settings.sqlalchemy_url).get_backend_name() == "postgresql", name
        assert (settings.blob_url or "").startswith("s3://"), name
        ids.add(settings.node_id)
        if service["command"][0] == "serve":
            # a node bound to 0.0.0.0 refuses to start without keys
            assert "0.0.0.0" in service["command"] and settings.api_keys_file is not None, name
        else:
            assert service.get("healthcheck") == {"disable": True}, f"{name}: the image's check calls /healthz"
        assert service.get("restart") == "on-failure", f"{name}: a worker exits 1 when it cannot go on"
    assert len(ids) == len(nodes) and None not in ids, "each node has its own PLANETSCOPE_NODE_ID"


def test_the_parts_name_each_other(compose, monkeypatch):
    services = compose["services"]
    node = next(iter(planetscope_services(compose).values()))
    env = node["environment"]
    settings = node_settings(node, monkeypatch)
    db = make_url(settings.sqlalchemy_url)
    pg = services[db.host]["environment"]
    assert (db.username, db.password, db.database, db.port) == (
        pg["POSTGRES_USER"],
        pg["POSTGRES_PASSWORD"],
        pg["POSTGRES_DB"],
        5432,
    )
    endpoint = urlparse(settings.s3_endpoint_url)
    store = services[endpoint.hostname]
    assert endpoint.port == 9000 and store["image"].startswith("minio/")
    assert (env["AWS_ACCESS_KEY_ID"], env["AWS_SECRET_ACCESS_KEY"]) == (
        store["environment"]["MINIO_ROOT_USER"],
        store["environment"]["MINIO_ROOT_PASSWORD"],
    )
    bucket = urlparse(settings.blob_url).netloc
    made = " ".join(services["bucket"]["entrypoint"])
    assert f"s3/{bucket}" in made and f"http://{endpoint.netloc}" in made and env["AWS_SECRET_ACCESS_KEY"] in made
    keys = services["keys"]
    assert keys["environment"]["PLANETSCOPE_API_KEYS_FILE"] == env["PLANETSCOPE_API_KEYS_FILE"]
    assert "keys:/keys" in keys["volumes"] and "keys:/keys" in node["volumes"]
