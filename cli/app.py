"""The ``commsnav`` command: a thin typer app; each command lives in its own module."""

from __future__ import annotations

import sys

import typer

from commsnav.cli import common

app = typer.Typer(
    name="commsnav",
    help=(
        "Communication-aware multi-robot navigation: plan, simulate and deploy a robot team "
        "that keeps its end-to-end data rates over the multi-hop network it forms."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)


def _register() -> None:
    from commsnav.cli import commands_mission

    commands_mission.register(app)
    commands = ("commands_plan", "commands_simulate", "commands_sweep", "commands_report", "commands_deploy")
    for name in commands:
        try:
            module = __import__(f"commsnav.cli.{name}", fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != f"commsnav.cli.{name}":
                raise
            continue
        module.register(app)


_register()


def main() -> None:
    """Console entry point: run the app and turn known errors into messages and exit codes."""
    sys.exit(common.run_guarded(app))


if __name__ == "__main__":
    main()
