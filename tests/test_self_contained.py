"""The project stands on its own: nothing it ships or serves points outside the repository.

What a user can read — README.md, LICENSE, pyproject.toml, the Dockerfile, docs/, the code and its docstrings
in app/ and model/, the benchmarks, the committed OpenAPI document, the command line's help (run for real)
and the OpenAPI document the app serves — must not name a file beside the repository (the design folder
next to it, its reference texts, its upper-case model, API and style notes: the project's physics and contract
are ``docs/model.md`` and ``docs/api.md``), nor tell how the product was made (an earlier draft, what a prototype
did, who asked for what). The kurtogram's filter *prototype* is signal-processing language and is left alone.

Also here: ``model`` (the simulator and the analysis) imports nothing of the web stack, so it can be used
without the service.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What is scanned: single files and folders (every text file below them).
SHIPPED_FILES = ("README.md", "LICENSE", "pyproject.toml", "Dockerfile")
SHIPPED_DIRS = ("docs", "app", "model", "benchmarks", "openapi")
TEXT_SUFFIXES = {
    ".md",
    ".py",
    ".json",
    ".js",
    ".html",
    ".css",
    ".sh",
    ".mako",
    ".txt",
    ".toml",
    ".svg",
    ".cfg",
    ".ini",
    ".yaml",
    ".yml",
    ".csv",
    "",
}
SKIP_PARTS = {"__pycache__", ".pytest_cache", ".ruff_cache", ".mypy_cache"}

#: Names of files outside the repository, matched case-sensitively; the notes only as whole file names, so
#: ``docs/api.md``, or an upper-case name that only ends like the API note, is not it. They are assembled here
#: rather than spelled out, so that this file does not name them either.
DESIGN_FOLDER = "/".join(("..", "sha" + "red"))
REFERENCE_FOLDER = "/".join(("sha" + "red", "reference"))
DESIGN_NOTES = tuple(f"{stem}.md" for stem in ("MODEL", "API", "STYLE"))
OUTSIDE = (
    (DESIGN_FOLDER, re.compile(re.escape(DESIGN_FOLDER))),
    (REFERENCE_FOLDER, re.compile(re.escape(REFERENCE_FOLDER))),
    *((name, re.compile(r"(?<![A-Za-z0-9_.-])" + re.escape(name) + r"(?![A-Za-z0-9_])")) for name in DESIGN_NOTES),
)
MODEL_NOTE, API_NOTE, STYLE_NOTE = DESIGN_NOTES
#: Prose that tells how the product was made rather than what it is (case-insensitive).
HOW_MADE = (
    ("an earlier draft", re.compile(r"\b(?:earlier|first|previous) draft\b", re.I)),
    (
        "what the prototype did",
        re.compile(r"\bthe prototype(?:'s|\s+(?:did|had|used|was|gave|quoted|figures?)\b)", re.I),
    ),
    ("who asked", re.compile(r"\bwho asked\b", re.I)),
    ("what an issue asked", re.compile(r"\b(?:as )?the issue asks\b", re.I)),
    ("the session it was written in", re.compile(r"\bthis session\b", re.I)),
)


def offences(text: str) -> list[str]:
    """What in ``text`` names a file outside the repository or tells how the product was made."""
    found = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for label, pattern in (*OUTSIDE, *HOW_MADE):
            if pattern.search(line):
                found.append(f"line {lineno}: {label}: {line.strip()[:160]}")
    return found


def shipped_files() -> list[Path]:
    files = [ROOT / name for name in SHIPPED_FILES if (ROOT / name).is_file()]
    for folder in SHIPPED_DIRS:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and path.suffix in TEXT_SUFFIXES and not SKIP_PARTS & set(path.parts):
                files.append(path)
    return files


def read_text(path: Path) -> str | None:
    data = path.read_bytes()
    if b"\0" in data[:8192]:
        return None  # binary (fonts, images)
    return data.decode("utf-8", errors="replace")


# ---------------------------------------------------------------- the scanner itself
@pytest.mark.parametrize(
    "text",
    [
        f"see {DESIGN_FOLDER}/{MODEL_NOTE} for the physics",
        f"the contract is {API_NOTE}",
        f"`{MODEL_NOTE}` Eq. 40",
        f"({STYLE_NOTE})",
        f"copied from {REFERENCE_FOLDER}/run.py",
        f"0.401 of the planet-pass energy ({MODEL_NOTE} V6 ratio)",
        "In an earlier draft the band was fixed.",
        "the prototype's figures quoted in section 8",
        "The prototype did this differently.",
        "as the issue asks",
        "Measured this session on 2 cores.",
        "written for the engineer who asked for it",
    ],
)
def test_the_scanner_flags_an_offender(text):
    assert offences(text), text


@pytest.mark.parametrize(
    "text",
    [
        "the physics is docs/model.md §8",
        "the contract is `docs/api.md`",
        "[model](model.md#81-what-is-read)",
        f"OPEN{API_NOTE}",
        "a 16-tap low-pass prototype h0 with cut-off f_s/8",
        "2-band prototype length",
        "the filter prototype of the kurtogram",
        "shared template jobs",
        "the caller asked for fewer",
        "the session's template cache",
    ],
)
def test_the_scanner_leaves_the_projects_own_words_alone(text):
    assert not offences(text), text


# ---------------------------------------------------------------- what is shipped
def test_the_scan_covers_what_is_shipped():
    names = {path.relative_to(ROOT).as_posix() for path in shipped_files()}
    for expected in (
        "README.md",
        "LICENSE",
        "docs/model.md",
        "docs/api.md",
        "docs/validation.md",
        "benchmarks/validate.py",
        "app/cli.py",
        "model/diagnosis/evidence.py",
        "openapi/openapi.json",
        "app/web/console/static/js/main.js",
    ):
        assert expected in names, expected


def test_nothing_shipped_points_outside_the_repository():
    found = []
    for path in shipped_files():
        text = read_text(path)
        if text is not None:
            found += [f"{path.relative_to(ROOT).as_posix()} {o}" for o in offences(text)]
    assert not found, "\n".join(found)


def _console_script() -> str | None:
    return shutil.which("planetscope", path=str(Path(sys.executable).parent)) or shutil.which("planetscope")


#: Prints, as JSON, the help of the command and of every subcommand (found level by level from the
#: subcommands each help lists) as ``app.cli.main([..., "--help"])`` gives it: one interpreter for all.
_ALL_HELPS = r"""
import contextlib, io, json, re, sys
from app.cli import main
helps, level = {}, [[]]
while level and len(level[0]) <= 3:
    deeper = []
    for args in level:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                main([*args, "--help"])
            except SystemExit as stop:
                assert stop.code == 0, (args, stop.code)
        text = out.getvalue()
        helps[" ".join(["planetscope", *args])] = text
        choices = re.search(r"^positional arguments:\n +\{([a-z0-9_,-]+)\}", text, re.M)
        if choices:
            deeper += [[*args, c] for c in choices.group(1).split(",")]
    level = deeper
print(json.dumps(helps))
"""


def cli_helps() -> dict[str, str]:
    """``--help`` of the command, run as the installed ``planetscope`` script, and of every subcommand."""
    answer = subprocess.run([sys.executable, "-c", _ALL_HELPS], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert answer.returncode == 0, answer.stderr
    helps = json.loads(answer.stdout.strip().splitlines()[-1])
    script = _console_script()
    if script is not None:  # the entry point itself prints the same help
        run = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert run.returncode == 0, run.stderr
        assert run.stdout == helps["planetscope"], run.stdout
        helps["planetscope (script)"] = run.stdout
    return helps


def test_the_command_line_help_stays_inside_the_repository():
    helps = cli_helps()
    for command in (
        "planetscope",
        "planetscope serve",
        "planetscope simulate",
        "planetscope templates build",
        "planetscope keys create",
        "planetscope baseline set",
    ):
        assert command in helps, sorted(helps)
    found = [f"{command}: {o}" for command, text in helps.items() for o in offences(text)]
    assert not found, "\n".join(found)


def test_the_served_openapi_document_stays_inside_the_repository(tmp_path):
    from fastapi.testclient import TestClient

    from app.core.settings import Settings
    from app.web.application import create_app

    client = TestClient(create_app(Settings(data_dir=tmp_path, allowed_hosts="testserver")))
    served = client.get("/openapi.json")
    assert served.status_code == 200
    strings: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                strings.append(str(key))
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)
        elif isinstance(node, str):
            strings.append(node)

    walk(served.json())
    found = [o for s in strings for o in offences(s)]
    assert not found, "\n".join(found)
    # the problem types the documents point to are served too
    from app.core.problems import PROBLEM_TYPES

    for slug in PROBLEM_TYPES:
        assert not offences(json.dumps(client.get(f"/problems/{slug}").json())), slug


# ---------------------------------------------------------------- the model without the service
WEB_STACK = (
    "fastapi",
    "starlette",
    "uvicorn",
    "sqlalchemy",
    "alembic",
    "pydantic",
    "pydantic_settings",
    "multipart",
    "python_multipart",
    "psycopg",
    "prometheus_client",
    "httpx",
    "pebble",
)


def test_the_model_imports_nothing_of_the_web_stack():
    """``model`` (simulate, analyze, diagnose and their subpackages) loads without any of the service's
    libraries, so the core dependencies are enough for the simulator and the analysis."""
    code = (
        "import sys, json\n"
        "import model\n"
        "from model import simulate, analyze, diagnose\n"
        "import model.physics, model.signal, model.io, model.diagnosis\n"
        "import model.diagnosis.chain, model.diagnosis.severity, model.diagnosis.templates, model.io.records\n"
        f"web = {WEB_STACK!r}\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & set(web))))\n"
    )
    answer = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert answer.returncode == 0, answer.stderr
    loaded = json.loads(answer.stdout.strip().splitlines()[-1])
    assert loaded == [], f"importing model loaded the web stack: {loaded}"
