"""Helpers for tests that drive the `tangleidx` command in-process (click's CliRunner)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from tangleidx_cli.main import main


def run(args, input=None):
    """Invoke the CLI; re-raise any exception other than a clean exit; never a traceback."""
    result = CliRunner().invoke(main, [str(a) for a in args], input=input)
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    return result


def one_line_error(result, *fragments: str, code: int = 2, usage: bool = False) -> str:
    """The single stderr line of a failed command, checked: exit ``code``, one line starting
    ``tangleidx: error: `` (or click's ``Error: `` for a usage error when ``usage``), holding
    every fragment. Returns the line."""
    assert result.exit_code == code, (result.exit_code, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    prefixes = ("tangleidx: error: ", "Error: ") if usage else ("tangleidx: error: ",)
    assert lines[0].startswith(prefixes), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def tangleidx_executable() -> str:
    """The installed `tangleidx` command of the interpreter running the tests (a venv's own
    script beside its python), else the one on PATH; skips the test when there is none.
    `make test` runs the venv's python without the venv on PATH, so PATH alone would find
    another installation, or none and skip."""
    beside = Path(sys.executable).with_name("tangleidx")
    exe = str(beside) if beside.is_file() else shutil.which("tangleidx")
    if exe is None:
        pytest.skip("the tangleidx command is not installed (pip install -e .)")
    return exe
