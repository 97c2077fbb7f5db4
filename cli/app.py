"""The ``commsnav`` command: a thin typer app; each command lives in its own module.

A command's module is imported only when that command runs (or its own ``--help`` is asked
for): ``commsnav --help`` lists the commands from :data:`COMMANDS` without importing any of
them, so neither it nor a command pays for another command's dependencies (the planner and
OMPL, the routing solver, matplotlib, Dask). tests/cli/test_startup.py checks both, and that
the listing says what the commands' own docstrings say.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup

# name -> (module under commsnav.cli, the first line of the command's docstring)
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("commands_mission",
                 "Load and check a mission; print its robots, flows, map and start formation's links."),
    "show": ("commands_mission",
             "Draw a mission: map, locations, robots by role, the task and the start links."),
    "schema": ("commands_mission",
               "Print the JSON Schema of mission files, or with --sweep of sweep files (for editors)."),
    "plan": ("commands_plan",
             "Plan a mission: RRT over the team's formations with robust routing at every step."),
    "simulate": ("commands_simulate",
                 "Simulate a mission with the hybrid, centralized or distributed system."),
    "sweep": ("commands_sweep",
              "Run a parameter sweep: every point of a grid or random design, planned, then its trials."),
    "report": ("commands_report",
               "Summarise runs: tables, PNG figures and a report.md that embeds them."),
    "deploy": ("commands_deploy",
               "Deploy a team: the base station (--base), one robot (--robot), or a rehearsal (--dry-run)."),
}

_SETTINGS: dict[str, Any] = {
    "no_args_is_help": True,
    "add_completion": False,
    "pretty_exceptions_enable": False,
    "rich_markup_mode": "markdown",
}


def load_commands(module_name: str) -> dict[str, Any]:
    """The click commands that ``commsnav.cli.<module_name>`` registers, built as the app would."""
    module = importlib.import_module(f"commsnav.cli.{module_name}")
    sub = typer.Typer(**_SETTINGS)
    module.register(sub)
    return dict(typer.main.get_group(sub).commands)


class LazyCommands(TyperGroup):
    """The app's group: it knows its commands by name and imports a command's module on use.

    While it formats its own help it answers with a light command that carries only the
    name and the one-line help of :data:`COMMANDS`.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        # the names typer's "did you mean" suggestions draw on; get_command gives the commands
        self.commands = {name: TyperCommand(name=name, help=short) for name, (_, short) in COMMANDS.items()}
        self._loaded: dict[str, dict[str, Any]] = {}
        self._listing = False

    def list_commands(self, ctx: Any) -> list[str]:
        """Every command, in the order of :data:`COMMANDS`."""
        return list(COMMANDS)

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        """The command ``cmd_name`` (its module imported now), or None if there is none."""
        if cmd_name not in COMMANDS:
            return None
        module_name, short = COMMANDS[cmd_name]
        if self._listing:
            return TyperCommand(name=cmd_name, help=short)
        if module_name not in self._loaded:
            self._loaded[module_name] = load_commands(module_name)
        return self._loaded[module_name].get(cmd_name)

    def format_help(self, ctx: Any, formatter: Any) -> None:
        """The app's help, listing the commands without importing them."""
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False


app = typer.Typer(
    name="commsnav",
    help=(
        "Communication-aware multi-robot navigation: plan, simulate and deploy a robot team "
        "that keeps its end-to-end data rates over the multi-hop network it forms."
    ),
    cls=LazyCommands,
    **_SETTINGS,
)


@app.callback()
def _root() -> None:
    """The app's group (its help is the app's)."""


def main() -> None:
    """Console entry point: run the app and turn known errors into messages and exit codes."""
    from commsnav.cli import common

    sys.exit(common.run_guarded(app))


if __name__ == "__main__":
    main()
