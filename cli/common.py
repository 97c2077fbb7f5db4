"""What every command shares: consoles, error reporting, JSON output."""

from __future__ import annotations

import json
import os
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from commsnav.core.errors import CommsnavError, DataError, InfeasibleError, MissionError, PlanningError
from commsnav.runlog.files import to_jsonable

# Tables stay readable when output is piped or captured (rich would assume 80 columns).
_WIDTH = None if sys.stdout.isatty() else 150
console = Console(width=_WIDTH)
err_console = Console(stderr=True, width=None if sys.stderr.isatty() else 150)

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130


def exit_code_of(exc: CommsnavError) -> int:
    """The documented exit code of an error."""
    if isinstance(exc, InfeasibleError | PlanningError):
        return EXIT_INFEASIBLE
    if isinstance(exc, MissionError | DataError):
        return EXIT_BAD_INPUT
    return EXIT_BAD_INPUT


def report_error(exc: CommsnavError) -> int:
    """Print an error for a person (no traceback) and return its exit code."""
    err_console.print(f"[bold red]error:[/] {exc}", markup=True, highlight=False, soft_wrap=True)
    return exit_code_of(exc)


def run_guarded(app: typer.Typer, argv: list[str] | None = None) -> int:
    """Run the typer app; known errors become messages and exit codes, never tracebacks.

    Usage errors are handled by typer itself (exit code 2); ``CommsnavError`` propagates out
    of the app and is reported here.
    """
    try:
        app(args=argv, prog_name="commsnav")
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except CommsnavError as exc:
        return report_error(exc)
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:  # a bug: say so briefly, keep the traceback in a file
        if os.environ.get("COMMSNAV_DEBUG"):
            raise
        crash = Path(tempfile.gettempdir()) / f"commsnav-crash-{os.getpid()}.txt"
        crash.write_text(traceback.format_exc())
        err_console.print(
            f"[bold red]internal error:[/] {type(exc).__name__}: {exc}\n"
            f"This is a bug in commsnav. The traceback is in {crash}; "
            "set COMMSNAV_DEBUG=1 to see it here.",
            highlight=False,
        )
        return EXIT_INTERNAL
    return EXIT_OK


def print_json(value: Any) -> None:
    """Print a value as JSON on stdout (nothing else goes to stdout with --json)."""
    typer.echo(json.dumps(to_jsonable(value), indent=2))
