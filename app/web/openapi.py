"""The service's OpenAPI document: FastAPI's, with the Bearer scheme, problem+json errors, the multipart
metadata's schema and the links between operations (:func:`customise`), rendered one way (:func:`render`).

``planetscope openapi --out openapi/openapi.json`` writes it; the committed ``openapi/openapi.json`` is that
output, and a test fails when it differs from what the running app serves at ``/openapi.json``.
"""

from __future__ import annotations

import json
from typing import Any


def _stores(method: str, path: str) -> bool:
    from app.core.diskspace import stores

    return stores(method, path)


def customise(app: Any) -> dict[str, Any]:
    """The generated document, with the Bearer scheme on every /v1 operation and problem+json errors."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        doc = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes)
        doc.setdefault("components", {})["securitySchemes"] = {
            "bearer": {"type": "http", "scheme": "bearer", "description": "an API key from `planetscope keys create`"}
        }
        for path, operations in doc["paths"].items():
            for method, operation in operations.items():
                if path.startswith("/v1/"):
                    operation["security"] = [{"bearer": []}]
                if _stores(method.upper(), path):  # app/core/diskspace.py: refused below the free-space floor
                    operation["responses"].setdefault(
                        "507",
                        {
                            "description": "the disk is below its free-space floor, or full: nothing stored "
                            "(with Retry-After)",
                            "content": {
                                "application/problem+json": {"schema": {"$ref": "#/components/schemas/ProblemDetail"}}
                            },
                        },
                    )
                # errors are problem documents: say so in their media type
                for code, response in operation.get("responses", {}).items():
                    content = response.get("content", {})
                    if code[0] in "45" and "application/json" in content:
                        content["application/problem+json"] = content.pop("application/json")
                operation.get("responses", {}).get("422", {}).setdefault(
                    "content", {"application/problem+json": {"schema": {"$ref": "#/components/schemas/ProblemDetail"}}}
                )
        add_links(doc)
        schemas = doc["components"].get("schemas", {})
        for unused in ("HTTPValidationError", "ValidationError"):
            schemas.pop(unused, None)
        add_metadata_schema(doc)
        app.openapi_schema = doc
    schema: dict[str, Any] = app.openapi_schema
    return schema


#: OpenAPI links from each POST's answers to the routes that follow it (poll, read, cancel): what a client
#: does next, and what schemathesis' stateful phase chains. (operation, status) -> {link: (operationId, {param:
#: runtime expression})}
LINKS: dict[tuple[str, str], dict[str, tuple[str, dict[str, str]]]] = {
    ("post_diagnosis", "202"): {
        "PollJob": ("get_job", {"job_id": "$response.body#/job_id"}),
        "CancelJob": ("cancel_job", {"job_id": "$response.body#/job_id"}),
        "GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/diagnosis_id"}),
    },
    ("post_diagnosis", "201"): {
        "GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/id"}),
        "GetEnvelope": ("get_envelope", {"diagnosis_id": "$response.body#/id"}),
        "GetRecord": ("get_record", {"diagnosis_id": "$response.body#/id"}),
        "CorrectDiagnosis": ("correct_diagnosis", {"diagnosis_id": "$response.body#/id"}),
    },
    ("post_diagnosis", "200"): {"GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/id"})},
    ("correct_diagnosis", "202"): {
        "PollJob": ("get_job", {"job_id": "$response.body#/job_id"}),
        "CancelJob": ("cancel_job", {"job_id": "$response.body#/job_id"}),
        "GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/diagnosis_id"}),
    },
    ("correct_diagnosis", "201"): {
        "GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/id"}),
        "GetSuperseded": ("get_diagnosis", {"diagnosis_id": "$response.body#/supersedes"}),
        "CorrectDiagnosis": ("correct_diagnosis", {"diagnosis_id": "$response.body#/id"}),
    },
    ("correct_diagnosis", "200"): {"GetDiagnosis": ("get_diagnosis", {"diagnosis_id": "$response.body#/id"})},
    ("post_simulation", "202"): {
        "PollJob": ("get_job", {"job_id": "$response.body#/job_id"}),
        "CancelJob": ("cancel_job", {"job_id": "$response.body#/job_id"}),
        "GetSimulation": ("get_simulation", {"simulation_id": "$response.body#/simulation_id"}),
    },
    ("post_simulation", "201"): {
        "GetSimulation": ("get_simulation", {"simulation_id": "$response.body#/id"}),
        "GetSignal": ("get_signal", {"simulation_id": "$response.body#/id"}),
        "PollJob": ("get_job", {"job_id": "$response.body#/job_id"}),
    },
    ("post_templates", "202"): {
        "PollJob": ("get_job", {"job_id": "$response.body#/job_id"}),
        "CancelJob": ("cancel_job", {"job_id": "$response.body#/job_id"}),
        "GetTemplate": ("get_template", {"template_set_id": "$response.body#/template_set_id"}),
    },
    ("post_templates", "201"): {"GetTemplate": ("get_template", {"template_set_id": "$response.body#/id"})},
    ("post_templates", "200"): {"GetTemplate": ("get_template", {"template_set_id": "$response.body#/id"})},
    ("get_job", "200"): {"CancelJob": ("cancel_job", {"job_id": "$response.body#/id"})},
}


def add_metadata_schema(doc: dict[str, Any]) -> None:
    """The multipart upload's ``metadata`` part is a JSON object in a string field: the document names its schema
    (``DiagnosisMetadata``, among the components, with the models it refers to) as the field's ``contentSchema``
    (JSON Schema 2020-12, OpenAPI 3.1), so that a generated client and a reader find what goes in it."""
    from app.web.schemas import DiagnosisMetadata

    schemas = doc["components"].setdefault("schemas", {})
    found = DiagnosisMetadata.model_json_schema(ref_template="#/components/schemas/{model}", mode="validation")
    for name, sub in found.pop("$defs", {}).items():
        schemas.setdefault(name, sub)
    schemas["DiagnosisMetadata"] = found
    body = schemas.get("Body_post_diagnosis", {}).get("properties", {}).get("metadata")
    if body is not None:
        body["contentMediaType"] = "application/json"
        body["contentSchema"] = {"$ref": "#/components/schemas/DiagnosisMetadata"}


def add_links(doc: dict[str, Any]) -> None:
    """Put :data:`LINKS` on the responses of the document's operations."""
    operations = {op.get("operationId"): op for ops in doc["paths"].values() for op in ops.values()}
    for (operation_id, status), links in LINKS.items():
        response = operations.get(operation_id, {}).get("responses", {}).get(status)
        if response is None:
            continue
        response["links"] = {
            name: {"operationId": target, "parameters": parameters}
            for name, (target, parameters) in links.items()
            if target in operations
        }


def render(doc: dict[str, Any]) -> str:
    return json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False) + "\n"
