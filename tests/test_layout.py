"""The house: the README's Layout table names what the tree holds, the import rules of pyproject.toml hold,
and the pages' links lead somewhere.

The table is the one place that says what each package and module is for (docs/service-notes.md defers to
it), so it must not drift: every module and subpackage of ``app/`` and ``model/`` is named in the row of its
package, and nothing named there is missing. The import rules are import-linter's contracts
(``[tool.importlinter]``): ``app``'s layers one way down, ``model`` apart from ``app``, no import circles.
The pages: every relative link of README.md and docs/ names a file of the tree (and, with ``#``, one of its
headings), and the reference pages directly in docs/ carry no issue's history in their headings; that goes to
docs/notes/, each note saying at its top what it was for.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("app", "model")
DOCS = ROOT / "docs"
NOTES = DOCS / "notes"


def layout_rows() -> dict[str, str]:
    """The Layout table of README.md: path → its 'what' column."""
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0].startswith("`"):
            rows[cells[0].strip("`")] = cells[1]
    return rows


def children(folder: Path) -> set[str]:
    """A package's direct modules (``name``) and subpackages (``name/``, also a folder of data like migrations)."""
    out = set()
    for path in folder.iterdir():
        if path.name.startswith(("_", ".")):
            continue
        if path.is_dir() and (path / "__init__.py").exists():
            out.add(path.name + "/")
        elif path.suffix == ".py":
            out.add(path.stem)
    return out


def test_the_layout_table_names_every_package_and_module_of_the_tree():
    rows = layout_rows()
    for path in rows:
        assert (ROOT / path).exists(), f"README's Layout table names {path}, which is not in the tree"
    packages = [p for top in PACKAGES for p in [ROOT / top, *(ROOT / top).rglob("*")] if (p / "__init__.py").exists()]
    for package in packages:
        rel = package.relative_to(ROOT).as_posix() + "/"
        if any(part in ("migrations", "routes", "console") for part in Path(rel).parts[1:]):
            continue  # named as a whole in its parent's row
        assert rel in rows, f"README's Layout table has no row for {rel}"
        named = set(re.findall(r"`([a-z_0-9]+/?)`", rows[rel]))
        own_rows = {
            Path(r).name + "/" for r in rows if r != rel and r.startswith(rel) and r.count("/") == rel.count("/") + 1
        }
        expected = children(package) - own_rows
        assert not expected - named, f"README's row {rel} does not name {sorted(expected - named)}"
        assert not named - expected - own_rows, f"README's row {rel} names {sorted(named - expected)}, not in {rel}"


def test_the_import_rules_hold():
    """import-linter's contracts (pyproject.toml), as ``lint-imports`` checks them in ``.ci/run``: a broken one is
    named in the report with the import that breaks it."""
    lint = Path(sys.executable).parent / "lint-imports"
    done = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count(" KEPT") == 4, done.stdout


# ---------------------------------------------------------------- the pages
def markdown_pages() -> list[Path]:
    """README.md and every page under docs/, the notes included."""
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


def prose_lines(text: str) -> list[str]:
    """The lines of a Markdown page outside its fenced code blocks (a ``# comment`` in a shell block is no heading)."""
    lines, fence = [], None
    for line in text.splitlines():
        opening = re.match(r"\s{0,3}(`{3,}|~{3,})", line)
        if fence is None and opening:
            fence = opening.group(1)
        elif fence is not None and line.strip().startswith(fence):
            fence = None
        elif fence is None:
            lines.append(line)
    return lines


def headings(text: str) -> list[str]:
    """The ATX headings of a page (``## Title``: at least one space after the hashes), without the hashes."""
    out = []
    for line in prose_lines(text):
        found = re.match(r" {0,3}#{1,6}\s+(.*?)(?:\s+#+)?\s*$", line)
        if found:
            out.append(found.group(1))
    return out


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation but ``-`` and ``_`` dropped, spaces
    to ``-``; a repeated one gets ``-1``, ``-2``, ..."""
    seen: dict[str, int] = {}
    out = set()
    for heading in headings(text):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        out.add(slug if count == 0 else f"{slug}-{count}")
    return out


def relative_links(text: str) -> list[str]:
    """The targets of a page's inline links and images that are not URLs (code spans and blocks left out)."""
    prose = "\n".join(re.sub(r"`[^`]*`", "", line) for line in prose_lines(text))
    targets = re.findall(r"(?<!\\)\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)", prose)  # not an escaped \]
    return [t for t in targets if not re.match(r"[A-Za-z][A-Za-z0-9+.-]*:", t)]


def broken_links(page: Path) -> list[str]:
    """The relative links of ``page`` whose file does not exist, or whose ``#anchor`` is none of its headings."""
    from urllib.parse import unquote

    broken = []
    for target in relative_links(page.read_text(encoding="utf-8")):
        name, _, anchor = unquote(target).partition("#")
        path = (page.parent / name).resolve() if name else page
        if not path.exists():
            broken.append(target)
        elif anchor and path.suffix == ".md" and anchor not in anchors(path.read_text(encoding="utf-8")):
            broken.append(target)
    return broken


#: A heading that names an issue: ``#27``, ``issue 16``, ``issues #24, #25`` (not ``§8`` nor a ``C#`` word).
ISSUE_IN_HEADING = re.compile(r"(?<![\w&#])#\d+\b|\bissues?\s+#?\d+", re.I)


def test_the_link_checker_sees_what_it_should(tmp_path):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.md").write_text("# A\n\n## Dated round (2026-12-16)\n\n## Dated round (2026-12-16)\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n## Figures — `python -m benchmarks.x`\n\n```sh\n# not a heading](nowhere.md)\n```\n"
        "[ok](notes/a.md#dated-round-2026-12-16-1) [self](#figures--python--m-benchmarksx) [web](https://x.org/y)\n"
        "`[code](gone.md)` [gone](gone.md) [bad anchor](notes/a.md#nowhere) ![img](notes/a.md) H\\[x\\](t)\n"
    )
    assert broken_links(page) == ["gone.md", "notes/a.md#nowhere"]
    assert headings(page.read_text()) == ["Page", "Figures — `python -m benchmarks.x`"]
    for named in ("Speed to the limit (issue #16)", "The second probe (#26)", "Issue 27: x", "issues 24 and 25"):
        assert ISSUE_IN_HEADING.search(named), named
    for plain in ("8.4 How the diagnosis uses the model", "GET /v1/assets/{asset_id}/trend", "V1 to V8", "C# ok"):
        assert not ISSUE_IN_HEADING.search(plain), plain


def test_every_relative_link_of_the_pages_leads_somewhere():
    """Every relative link of README.md and of docs/ (notes included) names a file or folder of the tree, and,
    with ``#``, a heading of that page: a page moved to docs/notes/ takes its links with it."""
    pages = markdown_pages()
    assert ROOT / "docs" / "benchmarks.md" in pages and any(p.parent == NOTES for p in pages)
    broken = [f"{p.relative_to(ROOT).as_posix()}: {t}" for p in pages for t in broken_links(p)]
    assert not broken, "links that lead nowhere:\n" + "\n".join(broken)


def test_the_reference_pages_name_no_issue_in_their_headings():
    """A page directly in docs/ says what is true now; an issue's history (its rounds, before and after) is a
    note under docs/notes/, which the page links to."""
    found = [
        f"{page.relative_to(ROOT).as_posix()}: {heading}"
        for page in sorted(DOCS.glob("*.md"))
        for heading in headings(page.read_text(encoding="utf-8"))
        if ISSUE_IN_HEADING.search(heading)
    ]
    assert not found, "headings of reference pages that name an issue (move the history to docs/notes/):\n" + (
        "\n".join(found)
    )


def test_every_note_says_at_its_top_what_it_was_for():
    """A note under docs/notes/ opens with its title and, before its first section, a paragraph saying what it was
    for and when (a date)."""
    missing = []
    for note in sorted(NOTES.glob("*.md")):
        text = note.read_text(encoding="utf-8")
        head = text.split("\n## ", 1)[0]
        if not text.startswith("# ") or not re.search(r"\b20\d\d-\d\d-\d\d\b", head) or len(head.split("\n\n")) < 2:
            missing.append(note.relative_to(ROOT).as_posix())
    assert not missing, "notes without a dated opening paragraph: " + ", ".join(missing)


def module_rows(text: str) -> list[str]:
    """Table rows of a page whose first cell names a module or package of ``app/`` or ``model/`` in backticks
    (``causes.py``, ``model/physics/``): a layout table. A route (``/console/``) or a test file is not one."""
    modules = {p.name for top in PACKAGES for p in (ROOT / top).rglob("*") if p.suffix == ".py" or p.is_dir()}
    rows = []
    for line in prose_lines(text):
        first = re.match(r"\s*\|\s*`([^`/][^`]*)`\s*\|", line)
        if not first or not first.group(1).endswith((".py", "/")):
            continue
        name = first.group(1)
        if name.startswith(PACKAGES) or (Path(name.rstrip("/")).name in modules and not name.startswith("tests/")):
            rows.append(name)
    return rows


def test_the_layout_table_is_the_only_one():
    """The README's Layout table is the one place that says what each module holds: no page of docs/ keeps a table
    of modules of its own (it would drift, as one did), though a page may name modules in its prose."""
    assert module_rows("| module | what |\n|---|---|\n| `causes.py` | x |\n| `model/physics/` | y |\n") == [
        "causes.py",
        "model/physics/",
    ]
    assert module_rows("| `/console/` | x |\n| `tests/app/test_origin.py` | y |\n| `type` | z |\n") == []
    found = {
        page.relative_to(ROOT).as_posix(): rows
        for page in sorted(DOCS.rglob("*.md"))
        if (rows := module_rows(page.read_text(encoding="utf-8")))
    }
    assert not found, f"tables of modules beside the README's Layout table: {found}"
