"""Shared fixtures: run the CLI in-process, paths to test data and bundled files."""

from __future__ import annotations

import os
from dataclasses import dataclass

import pytest
from hypothesis import settings

# CI runs the same examples every time (a red CI must mean a regression, not a new draw);
# local runs draw new examples and keep what fails in .hypothesis/ (docs/testing.md).
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def run_cli(capsys: pytest.CaptureFixture[str]):
    """Run ``commsnav ARGS`` in-process through the real entry point's error handling."""
    from commsnav.cli.app import app
    from commsnav.cli.common import run_guarded

    def run(*args: str) -> CliResult:
        capsys.readouterr()
        code = run_guarded(app, [str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
