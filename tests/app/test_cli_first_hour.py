"""An integrator's first hour with the command line (issue #23): every bad option is refused before any work, with
exit status 2 and the option's name; a database that cannot be reached is one line and status 1; ``--version``
answers; progress bars are drawn on a terminal only."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from app.cli import EXIT_BAD_INPUT, EXIT_FAILED, main


@pytest.fixture()
def record_csv(tmp_path):
    path = tmp_path / "r.csv"
    np.savetxt(path, np.random.default_rng(1).normal(size=5000))
    return path


def test_version_answers_with_the_package_and_model_versions(capsys):
    with pytest.raises(SystemExit) as ended:
        main(["--version"])
    assert ended.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("planetscope ") and "model " in out


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["serve", "--port", "-1"], "--port"),
        (["serve", "--port", "70000"], "--port"),
        (["reanalyze", "--chunk", "0"], "--chunk"),
        (["analyze", "r.csv", "--power-kw", "-10"], "--power-kw"),
        (["analyze", "r.csv", "--fs-hz", "0"], "--fs-hz"),
        (["analyze", "r.csv", "--speed-uncertainty-percent", "-1"], "--speed-uncertainty-percent"),
        (["diagnose", "r.csv", "--alarm-percent", "150"], "--alarm-percent"),
        (["diagnose", "r.csv", "--power-uncertainty-kw", "-5"], "--power-uncertainty-kw"),
    ],
)
def test_a_bad_option_is_refused_by_its_name_with_status_2(argv, flag, capsys):
    with pytest.raises(SystemExit) as ended:
        main(argv)
    assert ended.value.code == EXIT_BAD_INPUT
    assert f"argument {flag}" in capsys.readouterr().err


def test_thresholds_are_refused_before_any_bank_is_built(record_csv, tmp_path, monkeypatch, capsys):
    """``diagnose --watch-percent 60 --alarm-percent 50`` built banks for 83 s before refusing the thresholds."""
    data = tmp_path / "data"
    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(data))
    argv = ["diagnose", str(record_csv), "--fs-hz", "5120", "--watch-percent", "60", "--alarm-percent", "50"]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: --watch-percent, --alarm-percent:")
    assert not (data / "templates").exists() or not any((data / "templates").iterdir())


def test_the_models_messages_name_the_flags(record_csv, capsys):
    """The model names its inputs as the API does (``fs_hz``, ``format=f32le``); the command says the flags."""
    assert main(["analyze", str(record_csv)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: --fs-hz:") and "fs_hz" not in err and "metadata" not in err
    junk = record_csv.with_name("junk.bin")
    junk.write_bytes(bytes(range(100)))
    assert main(["analyze", str(junk)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: --format:") and "--format f32le" in err and "format=" not in err


def test_a_database_that_cannot_be_reached_is_one_line_and_status_1(monkeypatch, capsys):
    monkeypatch.setenv("PLANETSCOPE_DATABASE_URL", "postgresql+psycopg://u:p@127.0.0.1:1/x")
    assert main(["reanalyze"]) == EXIT_FAILED
    err = capsys.readouterr().err
    assert err.startswith("error: PLANETSCOPE_DATABASE_URL: the database cannot be reached") and "Traceback" not in err
    assert err.count("\n") == 1


def test_a_failure_while_working_is_one_line_and_status_1_and_debug_shows_the_traceback(tmp_path, monkeypatch, capsys):
    """A data directory that is a file: the database cannot be made there. One line, exit 1, no traceback; with
    --debug the exception itself (for a bug report)."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file")
    monkeypatch.setenv("PLANETSCOPE_DATA_DIR", str(blocker))
    monkeypatch.delenv("PLANETSCOPE_DATABASE_URL", raising=False)
    assert main(["reanalyze"]) == EXIT_FAILED
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err and err.count("\n") == 1
    assert "not-a-folder" in err and "--debug" in err
    with pytest.raises(OSError):
        main(["--debug", "reanalyze"])


def test_progress_bars_are_not_drawn_into_a_pipe(tmp_path):
    """A bar in a log or a docker build's output is a screenful of carriage returns: off a terminal, none. A
    120 s simulation (about 2.5 s) lasts past the bar's one-second delay, so a bar would be drawn without the rule."""
    exe = shutil.which("planetscope") or sys.executable
    argv = [exe] if exe.endswith("planetscope") else [exe, "-m", "app.cli"]
    out = tmp_path / "r.npy"
    done = subprocess.run(
        [*argv, "simulate", "--degree-percent", "0", "--duration-s", "120", "--processes", "1", "--out", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert out.exists()
    assert "%|" not in done.stderr and "\r" not in done.stderr
