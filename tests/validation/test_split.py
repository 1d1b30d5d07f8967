"""The frozen split: no held-out seed is written anywhere a constant could have been tuned with it."""

import re
import shutil
from pathlib import Path

import pytest

from benchmarks.seeds import FLEET_HELD_OUT, HELD_OUT, TUNING, HeldOutSeed, check_tuning_seed

ROOT = Path(__file__).resolve().parents[2]
#: The two files allowed to name the held-out seeds: their definition, and this test (which imports them).
ALLOWED = {Path("benchmarks/seeds.py"), Path("tests/validation/test_split.py")}


def held_out_mentions(root: Path) -> list[str]:
    """Every ``path:line`` of a .py file under ``root``/benchmarks or ``root``/tests naming a held-out seed's value
    as a number of its own (so 1234 is not found inside 512345)."""
    patterns = [re.compile(rf"(?<![0-9_]){s}(?![0-9_])") for s in (*HELD_OUT, *FLEET_HELD_OUT)]
    found = []
    for folder in ("benchmarks", "tests"):
        for path in sorted((root / folder).rglob("*.py")):
            rel = path.relative_to(root)
            if rel in ALLOWED:
                continue
            for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
                if any(p.search(line) for p in patterns):
                    found.append(f"{rel}:{number}")
    return found


def test_no_held_out_seed_outside_its_definition():
    assert held_out_mentions(ROOT) == []


def test_a_planted_held_out_seed_is_found(tmp_path):
    # the check itself, on a scratch copy of benchmarks/ and tests/ with one held-out seed planted in a tuning
    # script: it must name that line (and a number merely containing the seed's digits must not count)
    for folder in ("benchmarks", "tests"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    target = tmp_path / "benchmarks" / "causes_explore.py"
    target.write_text(
        target.read_text() + f"\nSEED = {HELD_OUT[1]}\nOTHER = 9{HELD_OUT[0]}1\nFLEET = {FLEET_HELD_OUT[2]}\n"
    )
    lines = len(target.read_text().splitlines())
    assert held_out_mentions(tmp_path) == [
        f"benchmarks/causes_explore.py:{lines - 2}",
        f"benchmarks/causes_explore.py:{lines}",
    ]


def test_the_splits_are_disjoint_and_hold_the_seeds_past_sessions_tuned_on():
    assert not set(TUNING) & set(HELD_OUT)
    assert not (set(TUNING) | set(HELD_OUT)) & set(FLEET_HELD_OUT)
    assert len(set(FLEET_HELD_OUT)) == len(FLEET_HELD_OUT) >= 2
    assert {20261216, 7} <= set(TUNING)
    assert len(set(HELD_OUT)) == len(HELD_OUT) >= 2


def test_a_held_out_seed_is_refused_as_a_tuning_seed():
    assert check_tuning_seed(TUNING[0]) == TUNING[0]
    with pytest.raises(HeldOutSeed, match="held out"):
        check_tuning_seed(HELD_OUT[0])
    with pytest.raises(HeldOutSeed, match="held out"):
        check_tuning_seed(FLEET_HELD_OUT[0])
