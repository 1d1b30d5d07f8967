"""The committed OpenAPI document is the one the app generates (docs/api.md: a test fails when the two differ)."""

import json
from pathlib import Path

from app.web.openapi import render

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"


def test_committed_openapi_matches_the_app(tmp_path):
    from fastapi.testclient import TestClient

    from app.core.settings import Settings
    from app.web.application import create_app

    app = create_app(Settings(data_dir=tmp_path, allowed_hosts="testserver"))
    # no lifespan needed: /openapi.json is served from the routes alone
    served = TestClient(app).get("/openapi.json").json()
    committed = json.loads(DEFAULT_PATH.read_text())
    assert served == committed, "openapi/openapi.json is stale: run `planetscope openapi --out openapi/openapi.json`"
    assert render(served) == DEFAULT_PATH.read_text()


def test_every_v1_operation_documents_bearer_and_problems():
    doc = json.loads(DEFAULT_PATH.read_text())
    assert doc["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    for path, operations in doc["paths"].items():
        for method, operation in operations.items():
            if path.startswith("/v1/"):
                assert operation["security"] == [{"bearer": []}], (method, path)
                assert "401" in operation["responses"] and "403" in operation["responses"], (method, path)
            assert operation.get("summary"), (method, path)


def test_diagnosis_schema_carries_the_api_fields():
    schemas = json.loads(DEFAULT_PATH.read_text())["components"]["schemas"]
    diagnosis = schemas["Diagnosis"]["properties"]
    for field in (
        "id",
        "asset_id",
        "measured_at",
        "received_at",
        "status",
        "record",
        "operating_point",
        "features",
        "severity",
        "evidence",
        "iso_10816_21",
    ):
        assert field in diagnosis
    assert set(schemas["SeverityOut"]["properties"]) >= {
        "degree_percent",
        "interval_percent",
        "eccentric_distance_mm",
        "state",
        "confidence",
        "method",
        "template_set_id",
    }
    assert set(schemas["Job"]["properties"]) >= {"id", "kind", "status", "progress", "result_url", "error"}


def test_every_schema_the_document_names_is_in_it_and_the_upload_metadata_has_one():
    """A client generated from the document found no ``DiagnosisMetadata`` (the multipart ``metadata`` field named
    it in words only, issue #23): every ``$ref`` and every schema a description names resolves, and the field
    carries its schema as ``contentSchema``, one that validates the metadata the service accepts."""
    import re

    from jsonschema import Draft202012Validator

    doc = json.loads(DEFAULT_PATH.read_text())
    schemas = doc["components"]["schemas"]
    text = json.dumps(doc)
    refs = set(re.findall(r"#/components/schemas/([A-Za-z0-9_.-]+)", text))
    assert refs and refs <= set(schemas), refs - set(schemas)
    named = set(re.findall(r"see ([A-Z][A-Za-z]+)\)", text))
    assert named <= set(schemas), named - set(schemas)
    field = schemas["Body_post_diagnosis"]["properties"]["metadata"]
    assert field["contentMediaType"] == "application/json"
    assert field["contentSchema"] == {"$ref": "#/components/schemas/DiagnosisMetadata"}
    validator = Draft202012Validator(schemas["DiagnosisMetadata"])
    assert validator.is_valid({"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hz": 5120})
    assert not validator.is_valid({"asset_id": "WTG-01", "measured_at": "2026-12-01T10:00:00Z", "fs_hzz": 5120})


def test_no_inline_object_takes_the_name_a_generated_client_gives_a_component():
    """openapi-python-client names an inline object property after its parent and itself (Simulation.request →
    ``SimulationRequest``); when that is a component's name too it drops the parent model, and the client's
    ``post_simulation`` no longer imported (issue #23). No inline object may collide so."""
    doc = json.loads(DEFAULT_PATH.read_text())
    schemas = doc["components"]["schemas"]

    def camel(name: str) -> str:
        return "".join(part[:1].upper() + part[1:] for part in name.split("_"))

    def inline_objects(schema: dict) -> list[dict]:
        found = [schema] if schema.get("type") == "object" and "$ref" not in schema else []
        for branch in schema.get("anyOf", []) + schema.get("oneOf", []):
            found += inline_objects(branch)
        return found

    collisions = [
        (parent, prop)
        for parent, schema in schemas.items()
        for prop, sub in schema.get("properties", {}).items()
        if inline_objects(sub) and parent + camel(prop) in schemas
    ]
    assert not collisions, collisions
