"""Imported first by the fork server of simulate's worker processes: SIGINT is ignored there.

The fork server imports its preload modules before it forks any worker, and every worker
starts with the signal handlers the server had then. Importing this module sets SIGINT to
``SIG_IGN``, so a Ctrl-C that reaches the whole process group while a worker is still starting
(unpickling its job, importing) cannot kill it with a traceback; the worker takes the signals
over once its trial runs (:func:`commsnav.cli.interrupts.install_in_worker`), and the parent
stops every worker it started, whatever moment the signal came (:mod:`commsnav.cli.trial_pool`).
A worker whose parent stopped before it sent the job (its pipe ends) exits without a
traceback. Nothing else imports this module.
"""

from __future__ import annotations

import signal
import sys
from types import TracebackType

signal.signal(signal.SIGINT, signal.SIG_IGN)
# The server may start while its parent holds SIGINT and SIGTERM back (trial_pool); a held
# mask survives exec, and the workers must get the parent's SIGTERM.
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def _quiet_if_orphaned(kind: type[BaseException], value: BaseException, tb: TracebackType | None) -> None:
    """A worker whose parent stopped before sending its job ends without a traceback."""
    if issubclass(kind, EOFError | BrokenPipeError | ConnectionResetError):
        return
    sys.__excepthook__(kind, value, tb)


sys.excepthook = _quiet_if_orphaned
