"""Fixtures of the hostile-input suite (issue 13): a plan of lab-tee and a good run of it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hostile_kit import cli


@pytest.fixture(scope="session")
def tee_plan(tmp_path_factory) -> Path:
    """A plan of lab-tee, made once."""
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    assert cli("plan", "lab-tee", "-o", path, "--json") == 0
    return path


@pytest.fixture(scope="session")
def tee_run(tmp_path_factory, tee_plan) -> Path:
    """A short simulated run of lab-tee (hybrid, one trial)."""
    out = tmp_path_factory.mktemp("run") / "run"
    assert cli("simulate", "lab-tee", "--plan", tee_plan, "--duration", "4", "-o", out, "--json") == 0
    return out


@pytest.fixture
def run_copy(tee_run, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(tee_run, copy)
    return copy
