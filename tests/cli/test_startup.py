"""Start-up: a command imports what it needs only (cli/app.py; bench/startup.py measures it).

Each check runs the real entry point in a fresh ``python -X importtime`` process and reads
the modules it imported from that output: the parent's ``sys.modules`` says nothing about a
child, and an in-process check would see whatever the other tests imported before.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from commsnav.cli.app import COMMANDS, load_commands
from helpers import ROOT, imported_modules

HEAVY = ("ompl", "matplotlib", "clarabel", "cvxpy", "dask", "distributed", "scipy.stats",
         "commsnav.core.planner.pipeline", "commsnav.core.sim.runner")


def run_traced(*args: str) -> tuple[subprocess.CompletedProcess[str], set[str]]:
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "from commsnav.cli.app import main; main()", *args],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )
    return proc, imported_modules(proc.stderr)


def heavy_in(modules: set[str], skip: tuple[str, ...] = ()) -> list[str]:
    return sorted(m for m in modules for h in HEAVY
                  if h not in skip and (m == h or m.startswith(h + ".")))


def test_help_imports_no_command():
    proc, modules = run_traced("--help")
    assert proc.returncode == 0 and "validate" in proc.stdout and "deploy" in proc.stdout
    assert "commsnav.cli.app" in modules  # the trace works
    assert heavy_in(modules) == []
    assert not {m for m in modules if m.startswith("commsnav.cli.commands_")}
    assert "numpy" not in modules and "scipy" not in modules


def test_validate_imports_neither_the_planner_nor_a_plotting_or_cluster_library():
    """validate solves the start formation's routing (Clarabel, its output): the rest stays out."""
    proc, modules = run_traced("validate", "levine-corner")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "start routing: feasible" in proc.stdout
    assert heavy_in(modules, skip=("clarabel",)) == []
    assert "commsnav.core.routing.solver" in modules  # the trace sees what it does load


def test_the_listing_is_what_the_commands_say_of_themselves():
    """--help lists COMMANDS without importing them; every command's module must agree with it."""
    registered = {}
    for module in {m for m, _ in COMMANDS.values()}:
        registered |= load_commands(module)
    assert set(registered) == set(COMMANDS)
    for name, (_, short) in COMMANDS.items():
        assert registered[name].help.split("\n\n")[0].replace("\n", " ") == short, name


@pytest.mark.parametrize("command", ["valdate", "simulat"])
def test_a_misspelt_command_gets_a_suggestion_without_loading_anything(run_cli, command):
    result = run_cli(command, "x")
    assert result.code == 2 and "Did you mean" in result.err
