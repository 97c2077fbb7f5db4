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
from rich.text import Text

from commsnav.cli import interrupts, streams
from commsnav.core import safeio
from commsnav.core.errors import CommsnavError, DataError, InfeasibleError, MissionError, PlanningError
from commsnav.runlog import safewrite

# Tables stay readable when output is piped or captured (rich would assume 80 columns).
_WIDTH = None if streams.is_tty(sys.stdout) else 150
# Text from missions, plans, logs and sweep files is printed as it is: the consoles never read
# rich markup ("[/bold]") or emoji codes (":abc:") in what they print. Styling is explicit,
# with rich Text (styled()).
# stdout's write errors are bad input (exit 2), a broken pipe ends quietly (cli/streams.py).
console = Console(file=streams.stdout, width=_WIDTH, markup=False, emoji=False)
err_console = Console(stderr=True, width=None if streams.is_tty(sys.stderr) else 150, markup=False,
                      emoji=False)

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


def styled(*parts: str | tuple[str, str]) -> Text:
    """Text made of plain parts and ``(text, style)`` parts; no part is read as markup."""
    return Text.assemble(*parts)


def print_error(text: str, label: str = "error") -> None:
    """Print ``label: text`` on stderr, the label in bold red, the text as it is."""
    err_console.print(styled((f"{label}:", "bold red"), " ", text), highlight=False, soft_wrap=True)


def report_error(exc: CommsnavError) -> int:
    """Print an error for a person (no traceback) and return its exit code."""
    print_error(str(exc))
    return exit_code_of(exc)


def run_guarded(app: typer.Typer, argv: list[str] | None = None) -> int:
    """Run the typer app; known errors become messages and exit codes, never tracebacks.

    Usage errors are handled by typer itself (exit code 2); ``CommsnavError`` propagates out
    of the app and is reported here; an ``OSError`` naming a file (a full disk, a read-only
    directory) is bad input too (exit 2), and so is a stdout that cannot be written (full,
    closed, or an encoding that cannot show the text); a broken pipe ends the command quietly
    with 141 (:mod:`commsnav.cli.streams`). SIGTERM is handled like Ctrl-C
    (:mod:`commsnav.cli.interrupts`): exit 143 instead of 130.
    """
    streams.forgiving_stderr()
    with interrupts.handled():
        code = _run(app, argv)
        try:
            streams.flush_stdout()
        except (BrokenPipeError, streams.PipeClosed):
            return streams.quiet_broken_pipe()
        except CommsnavError as exc:  # what stayed buffered could not be written
            failed = report_error(exc)
            return code or failed
    return code


def _run(app: typer.Typer, argv: list[str] | None) -> int:
    """The app's exit code, every known error reported (see :func:`run_guarded`)."""
    try:
        app(args=argv, prog_name="commsnav")
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        return interrupts.exit_code() if code == EXIT_INTERRUPTED else code
    except (BrokenPipeError, streams.PipeClosed):
        return streams.quiet_broken_pipe()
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
    print_error(f"{type(exc).__name__}: {exc}\n"
                f"This is a bug in commsnav. {saved}; set COMMSNAV_DEBUG=1 to see it here.", "internal error")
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
    print_text(json.dumps(to_jsonable(value), indent=2))


def print_text(text: str) -> None:
    """Print text on stdout as it is, followed by a newline (errors: cli/streams.py)."""
    streams.stdout.write(text + "\n")


def output_path(value: str | Path) -> Path:
    """A typer parser of output paths: an empty or blank path is refused (it is not ".").

    Raises:
        typer.BadParameter: the path is empty or only white space.
    """
    if not str(value).strip():
        raise typer.BadParameter("an empty path; give a file or directory name")
    return Path(value)


def default_output(name: str, fallback: str) -> Path:
    """The default output directory ``runs/NAME`` of a name made from user data.

    Every default output path derived from a mission's, sweep's or robot's name goes through
    :func:`commsnav.core.safeio.safe_name`, so it is one component directly inside ``runs``.
    """
    return Path("runs") / safeio.safe_name(name, fallback)


def _same(path: Path, other: Path) -> bool:
    """The two paths name the same file or directory (after resolving links)."""
    try:
        return path.resolve() == other.resolve()
    except (OSError, RuntimeError):
        return False


def _same_or_inside(path: Path, other: Path) -> bool:
    """``path`` is ``other`` or lies inside it (after resolving links)."""
    try:
        a, b = path.resolve(), other.resolve()
    except (OSError, RuntimeError):
        return False
    return a == b or b in a.parents


def refuse_overlap(outputs: dict[str, Path | None], inputs: dict[str, Path | None],
                   cleared: list[Path] | None = None) -> None:
    """Refuse an output that is also an input, or an input that a run would clear.

    Args:
        outputs: option name -> output path (None: not given).
        inputs: what the input is (for the message) -> its path.
        cleared: the parts of an old run that ``--overwrite`` removes.

    Raises:
        DataError: an output is an input, or an input is (inside) a part to be cleared.
    """
    given_in = {what: p for what, p in inputs.items() if p is not None}
    given_out = {opt: p for opt, p in outputs.items() if p is not None}
    for what, source in given_in.items():
        for option, target in given_out.items():
            if _same(Path(target), Path(source)):
                raise DataError(target, 0, f"{option} is the {what} read by this command: give another path")
        for part in cleared or []:
            if _same_or_inside(Path(source), part):
                raise DataError(source, 0, f"the {what} is part of the run that --overwrite would remove: "
                                "move it, or give another -o")
    names = list(given_out.items())
    for i, (option, target) in enumerate(names):
        for other, second in names[i + 1:]:
            if _same(Path(target), Path(second)):
                raise DataError(target, 0, f"{option} and {other} name the same file")
