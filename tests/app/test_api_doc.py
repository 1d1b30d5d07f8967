"""docs/api.md and the OpenAPI document the app generates describe the same contract.

The convention of docs/api.md: each operation has a heading ``### METHOD /path``, with the path exactly as the
OpenAPI document writes it, and the text under the heading (up to the next heading of any level) describes that
operation. HEAD and OPTIONS are served on every route but are not operations of the OpenAPI document; the page
names them in prose only.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
API_DOC = ROOT / "docs" / "api.md"
METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE", "HEAD", "OPTIONS")
OPERATION_HEADING = re.compile(r"^### (?P<method>[A-Z]+) (?P<path>/\S*)\s*$")
HEADING = re.compile(r"^#{1,6} ")


def documented_operations(text: str) -> dict[tuple[str, str], str]:
    """``(method, path)`` -> the text of its section, for every ``### METHOD /path`` heading of the page."""
    sections: dict[tuple[str, str], str] = {}
    current: tuple[str, str] | None = None
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
        if not in_code and HEADING.match(line):
            match = OPERATION_HEADING.match(line)
            current = None
            if match:
                key = (match["method"], match["path"])
                assert key not in sections, f"docs/api.md documents {key[0]} {key[1]} twice"
                sections[key] = ""
                current = key
            continue
        if current is not None:
            sections[current] += line + "\n"
    return sections


@pytest.fixture(scope="module")
def openapi(tmp_path_factory) -> dict:
    """The document the app generates (not the committed file, which tests/app/test_openapi.py holds to it)."""
    from app.core.settings import Settings
    from app.web.application import create_app

    return create_app(Settings(data_dir=tmp_path_factory.mktemp("data"))).openapi()


@pytest.fixture(scope="module")
def page() -> str:
    return API_DOC.read_text(encoding="utf-8")


def served_operations(openapi: dict) -> dict[tuple[str, str], dict]:
    return {
        (method.upper(), path): operation
        for path, operations in openapi["paths"].items()
        for method, operation in operations.items()
        if method.upper() in METHODS
    }


def test_the_convention_is_parsed(page):
    sections = documented_operations(page)
    assert ("POST", "/v1/diagnoses") in sections
    assert "multipart/form-data" in sections[("POST", "/v1/diagnoses")]
    # a heading inside a code block is not a heading
    assert documented_operations("```\n### GET /nowhere\n```\n") == {}
    # a section ends at the next heading of any level
    parsed = documented_operations("### GET /a\nfirst\n## Other\nsecond\n### DELETE /a\nthird\n")
    assert parsed == {("GET", "/a"): "first\n", ("DELETE", "/a"): "third\n"}


def test_every_served_operation_is_documented(openapi, page):
    missing = sorted(set(served_operations(openapi)) - set(documented_operations(page)))
    assert not missing, (
        "operations served but not documented in docs/api.md (add a `### METHOD /path` section): "
        + ", ".join(f"{m} {p}" for m, p in missing)
    )


def test_every_documented_operation_is_served(openapi, page):
    extra = sorted(set(documented_operations(page)) - set(served_operations(openapi)))
    assert not extra, "docs/api.md documents operations the OpenAPI document does not have: " + ", ".join(
        f"{m} {p}" for m, p in extra
    )


def test_each_section_names_its_parameters_and_success_statuses(openapi, page):
    """The query, header and path parameters of an operation, and each 2xx it answers, appear in its section."""
    sections = documented_operations(page)
    problems = []
    for key, operation in sorted(served_operations(openapi).items()):
        text = sections.get(key)
        if text is None:
            continue  # reported by test_every_served_operation_is_documented
        for parameter in operation.get("parameters", []):
            if parameter["in"] == "path":
                continue  # in the heading
            if f"`{parameter['name']}`" not in text:
                problems.append(f"{key[0]} {key[1]}: {parameter['in']} parameter `{parameter['name']}`")
        for status in operation.get("responses", {}):
            if status.startswith("2") and not re.search(rf"\b{status}\b", text):
                problems.append(f"{key[0]} {key[1]}: status {status}")
    assert not problems, "docs/api.md does not describe: " + "; ".join(problems)


def test_every_schema_field_is_described(openapi, page):
    """Every property of every schema of the OpenAPI document is named (in backticks) somewhere in docs/api.md."""
    named = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)", page))
    missing = sorted(
        {
            f"{schema}.{field}"
            for schema, body in openapi["components"]["schemas"].items()
            for field in body.get("properties", {})
            if field not in named
        }
    )
    assert not missing, "fields of the OpenAPI schemas that docs/api.md does not name: " + ", ".join(missing)


def test_the_drift_checks_can_fail(openapi, page):
    """The checks above see a removed section, an invented operation and a renamed parameter."""
    sections = documented_operations(page)
    without = page.replace("### GET /v1/jobs/{job_id}\n", "### GET /v1/jobs/{id}\n")
    changed = documented_operations(without)
    assert ("GET", "/v1/jobs/{job_id}") in set(served_operations(openapi)) - set(changed)
    assert ("GET", "/v1/jobs/{id}") in set(changed) - set(served_operations(openapi))
    assert "`fmax_hz`" in sections[("GET", "/v1/diagnoses/{diagnosis_id}/spectrum")]


def _slug(heading: str) -> str:
    """The anchor a Markdown renderer (GitHub's rule) gives a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def test_the_pages_links_lead_somewhere(page):
    """Every relative link of docs/api.md names a file of the repository and, with ``#``, one of its headings."""
    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", page):
        if re.match(r"[a-z]+:", target):
            continue  # not a file of the repository
        name, _, anchor = target.partition("#")
        path = (API_DOC.parent / name) if name else API_DOC
        if not path.is_file():
            broken.append(target)
            continue
        if anchor:
            headings = [
                line.lstrip("#") for line in path.read_text(encoding="utf-8").splitlines() if re.match(r"#{1,6} ", line)
            ]
            if anchor not in {_slug(h) for h in headings}:
                broken.append(target)
    assert not broken, "links of docs/api.md that lead nowhere: " + ", ".join(sorted(set(broken)))
