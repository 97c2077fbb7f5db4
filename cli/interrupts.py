"""SIGINT and SIGTERM, handled alike by every command.

The first signal raises :class:`KeyboardInterrupt` in the main thread (:class:`Terminated`
for SIGTERM), so every command's Ctrl-C path runs for a ``kill`` too: logs flushed, run.json
marked ``interrupted``, the motors stopped. While that clean-up runs a second signal is
ignored (a note says so on stderr); a third ends the process at once. The command then exits
with ``128 + signal``: 130 for SIGINT, 143 for SIGTERM.

A command with its own loop (``deploy``) installs :func:`stop_on_signal` instead, which sets
an event on the first signal so the loop ends after the round in progress. Worker processes
install :func:`install_in_worker`. A process forked from the command's (a library's worker
pool) inherits the handlers but not their meaning: there a signal has its default action.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)
FORCE_AFTER = 3


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C would raise KeyboardInterrupt."""


_received: list[int] = []


def received() -> list[int]:
    """The signals received since :func:`handled` was entered."""
    return list(_received)


def exit_code(default: int = 128 + signal.SIGINT) -> int:
    """``128 + the first signal received``, or ``default`` when none was."""
    return 128 + _received[0] if _received else default


def _note(text: str) -> None:
    try:
        os.write(2, text.encode())
    except OSError:
        pass


_owner: list[int] = []  # the process that installed the handlers (a forked child inherits them)


def _not_ours(signum: int) -> bool:
    """In a process forked from the one that installed the handlers: act as if there were none."""
    if _owner and os.getpid() != _owner[-1]:
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return True
    return False


def _count(signum: int, quiet: bool = False) -> int:
    _received.append(signum)
    if len(_received) >= FORCE_AFTER:
        if not quiet:
            _note(f"\n{signal.Signals(signum).name} again: stopping now, without clean-up\n")
        os._exit(128 + signum)
    return len(_received)


def record(signum: int) -> int:
    """Count a signal that a command's own handler took (a third one ends the process).

    In a process forked from the command's, the signal gets its default action instead.
    """
    if _not_ours(signum):
        return 0
    return _count(signum)


def _interrupt(signum: int) -> KeyboardInterrupt:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _raise_first(signum: int, frame: FrameType | None) -> None:
    if _not_ours(signum):
        return
    n = _count(signum)
    if n == 1:
        raise _interrupt(signum)
    _note(f"\n{signal.Signals(signum).name}: finishing the clean-up (once more to stop at once)\n")


def _raise_first_quietly(signum: int, frame: FrameType | None) -> None:
    if _not_ours(signum):
        return
    if _count(signum, quiet=True) == 1:
        raise _interrupt(signum)


def _install(handler: Callable[[int, FrameType | None], Any]) -> dict[int, Any]:
    if threading.current_thread() is not threading.main_thread():
        return {}
    _owner.append(os.getpid())
    return {s: signal.signal(s, handler) for s in SIGNALS}


def _restore(previous: dict[int, Any]) -> None:
    for s, h in previous.items():
        signal.signal(s, h)
    if previous and _owner:
        _owner.pop()


@contextmanager
def handled() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise KeyboardInterrupt once (see the module)."""
    _received.clear()
    previous = _install(_raise_first)
    try:
        yield
    finally:
        _restore(previous)


@contextmanager
def stop_on_signal(stop: threading.Event) -> Iterator[None]:
    """Within the block, the first SIGINT or SIGTERM sets ``stop``; the second raises.

    The second raises KeyboardInterrupt (a round that hangs on a device is abandoned, and
    the agent's clean-up still stops the motors); a third ends the process at once.
    """

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if _not_ours(signum):
            return
        n = _count(signum)
        stop.set()
        if n == 2:
            raise _interrupt(signum)

    previous = _install(on_signal)
    try:
        yield
    finally:
        _restore(previous)


def install_in_worker() -> None:
    """In a worker process: the first SIGINT or SIGTERM interrupts the trial, later ones wait."""
    _received.clear()
    _install(_raise_first_quietly)
