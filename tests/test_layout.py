"""The house: the README's Layout table names what the tree holds, and the import rules of pyproject.toml hold.

The table is the one place that says what each package and module is for (docs/service-notes.md defers to
it), so it must not drift: every module and subpackage of ``app/`` and ``model/`` is named in the row of its
package, and nothing named there is missing. The import rules are import-linter's contracts
(``[tool.importlinter]``): ``app``'s layers one way down, ``model`` apart from ``app``, no import circles.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("app", "model")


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
