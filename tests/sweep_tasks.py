"""Task functions for the engine tests: importable by worker processes (``pythonpath = tests``)."""

from __future__ import annotations

import os
from pathlib import Path


def square_or_die(task: tuple[int, str | None, str | None]) -> int:
    """n * n; ``always`` kills the worker process every time, ``once`` the first time only.

    ``task`` is (n, kind, marker file); the marker file records that the first attempt died.
    """
    n, kind, marker = task
    if kind == "always":
        os._exit(3)
    if kind == "once" and marker is not None and not Path(marker).exists():
        Path(marker).write_text("died once")
        os._exit(3)
    return n * n
