"""Standard output and error as the commands use them: a write that fails is bad input, not a bug.

* :data:`stdout` stands for ``sys.stdout`` (looked up at every write, so a redirected or
  captured stdout is used). A write or flush that fails raises
  :class:`~commsnav.core.errors.DataError` naming ``standard output`` (exit 2): a full disk
  or device (``> /dev/full``), a closed stdout (``>&-``), or a character its encoding cannot
  show (an ASCII-only terminal). A broken pipe (``| head``) raises :class:`PipeClosed` (not
  ``BrokenPipeError``, which rich would turn into exit 1): :func:`quiet_broken_pipe` then
  ends the command without a message, as Unix tools do (exit 141, 128 + SIGPIPE).
* stderr is for people and never fails on a character: what its encoding cannot show is
  written as a backslash escape (:func:`forgiving_stderr`).
"""

from __future__ import annotations

import os
import sys
from typing import Any

from commsnav.core.errors import DataError
from commsnav.core.safeio import problem_of

WHERE = "standard output"
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a Unix tool killed by the signal exits with


def _failed(exc: BaseException, text: str = "") -> DataError:
    if isinstance(exc, UnicodeEncodeError):
        shown = text[exc.start:exc.end] if text else "a character"
        return DataError(WHERE, 0, f"its encoding {exc.encoding} cannot show {shown!r}: use a UTF-8 "
                         "terminal (e.g. LANG=C.UTF-8) or PYTHONIOENCODING=utf-8, or --json")
    if isinstance(exc, OSError):
        return DataError(WHERE, 0, f"cannot write: {problem_of(exc)}")
    return DataError(WHERE, 0, "cannot write: it is closed")


class PipeClosed(Exception):  # noqa: N818 (a condition, not an error)
    """The reader of stdout has gone (a broken pipe); the command ends quietly."""


class _Stdout:
    """``sys.stdout`` whose write errors become :class:`DataError` (a broken pipe excepted)."""

    def write(self, text: str) -> int:
        try:
            return int(sys.stdout.write(text))
        except BrokenPipeError:
            raise PipeClosed from None
        except (OSError, UnicodeEncodeError, ValueError, AttributeError) as exc:
            raise _failed(exc, text) from None

    def flush(self) -> None:
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            raise PipeClosed from None
        except (OSError, ValueError, AttributeError) as exc:
            raise _failed(exc) from None

    def isatty(self) -> bool:
        return is_tty(sys.stdout)

    def __getattr__(self, name: str) -> Any:
        return getattr(sys.stdout, name)


stdout = _Stdout()


def is_tty(stream: Any) -> bool:
    """The stream is a terminal (False for a closed or missing stream)."""
    try:
        return bool(stream is not None and stream.isatty())
    except (ValueError, OSError):
        return False


def forgiving_stderr() -> None:
    """Make stderr write what its encoding cannot show as backslash escapes."""
    try:
        sys.stderr.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
    except (AttributeError, ValueError, OSError):
        pass


def flush_stdout() -> None:
    """Flush stdout now (what is still buffered fails here, not silently at exit)."""
    if sys.stdout is not None:
        stdout.flush()


def quiet_broken_pipe() -> int:
    """After a broken pipe: stdout goes to /dev/null (nothing fails at exit); exit 141."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    return EXIT_BROKEN_PIPE
