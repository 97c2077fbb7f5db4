"""What every command shares: consoles, error reporting, JSON output."""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape

from commsnav.cli import interrupts
from commsnav.core.errors import CommsnavError, DataError, InfeasibleError, MissionError, PlanningError
from commsnav.runlog import safewrite

# Tables stay readable when output is piped or captured (rich would assume 80 columns).
_WIDTH = None if sys.stdout.isatty() else 150
console = Console(width=_WIDTH)
err_console = Console(stderr=True, width=None if sys.stderr.isatty() else 150)

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130  # 143 after SIGTERM: see interrupts.exit_code()
SEED_MAX = 2**63 - 1  # --seed is a non-negative 64-bit integer


def exit_code_of(exc: CommsnavError) -> int:
    """The documented exit code of an error."""
    if isinstance(exc, InfeasibleError | PlanningError):
        return EXIT_INFEASIBLE
    if isinstance(exc, MissionError | DataError):
        return EXIT_BAD_INPUT
    return EXIT_BAD_INPUT


def report_error(exc: CommsnavError) -> int:
    """Print an error for a person (no traceback) and return its exit code."""
    err_console.print(f"[bold red]error:[/] {escape(str(exc))}", markup=True, highlight=False, soft_wrap=True)
    return exit_code_of(exc)


def run_guarded(app: typer.Typer, argv: list[str] | None = None) -> int:
    """Run the typer app; known errors become messages and exit codes, never tracebacks.

    Usage errors are handled by typer itself (exit code 2); ``CommsnavError`` propagates out
    of the app and is reported here; an ``OSError`` naming a file (a full disk, a read-only
    directory) is bad input too (exit 2). SIGTERM is handled like Ctrl-C
    (:mod:`commsnav.cli.interrupts`): exit 143 instead of 130.
    """
    with interrupts.handled():
        try:
            app(args=argv, prog_name="commsnav")
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            return interrupts.exit_code() if code == EXIT_INTERRUPTED else code
        except CommsnavError as exc:
            return report_error(exc)
        except KeyboardInterrupt:
            err_console.print("interrupted")
            return interrupts.exit_code()
        except OSError as exc:
            if exc.filename is None or os.environ.get("COMMSNAV_DEBUG"):
                return _internal_error(exc)
            return report_error(DataError(exc.filename, 0, exc.strerror or type(exc).__name__))
        except Exception as exc:  # a bug: say so briefly, keep the traceback in a file
            return _internal_error(exc)
    return EXIT_OK


def _internal_error(exc: Exception) -> int:
    if os.environ.get("COMMSNAV_DEBUG"):
        raise exc
    where = write_crash_dump(traceback.format_exc())
    saved = f"The traceback is in {where}" if where else "The traceback could not be saved"
    err_console.print(
        f"[bold red]internal error:[/] {type(exc).__name__}: {escape(str(exc))}\n"
        f"This is a bug in commsnav. {saved}; set COMMSNAV_DEBUG=1 to see it here.",
        highlight=False,
    )
    return EXIT_INTERNAL


def write_crash_dump(text: str) -> Path | None:
    """Write a traceback to a new private file in the temporary directory; None if it fails.

    The file is created by ``tempfile.mkstemp`` (a random name, ``O_EXCL``, mode 0600), so a
    file or link planted under a predictable name is never followed or overwritten.
    """
    try:
        fd, name = tempfile.mkstemp(prefix="commsnav-crash-", suffix=".txt")
    except OSError:
        return None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
    except OSError:
        return None
    return Path(name)


def write_text(path: Path, text: str) -> None:
    """Replace a file whole with text (:func:`commsnav.runlog.safewrite.atomic_write`).

    Raises:
        DataError: the path cannot be written; a previous file is left as it was.
    """
    safewrite.atomic_write(path, text)


def to_jsonable(value: Any) -> Any:
    """:func:`commsnav.runlog.files.to_jsonable`, imported on use (it loads numpy)."""
    from commsnav.runlog.files import to_jsonable as convert

    return convert(value)


def write_json(path: Path, value: Any) -> None:
    """Replace a file whole with a value as indented JSON."""
    write_text(path, json.dumps(to_jsonable(value), indent=2) + "\n")


def check_finite(value: float | None) -> float | None:
    """A typer callback: refuse NaN and infinities (click's ranges let NaN through)."""
    if value is not None and not math.isfinite(value):
        raise typer.BadParameter(f"expected a finite number, got {value}")
    return value


def print_json(value: Any) -> None:
    """Print a value as JSON on stdout (nothing else goes to stdout with --json)."""
    typer.echo(json.dumps(to_jsonable(value), indent=2))
