"""The shared medium of the ``main`` branch (the slotted one), loaded from git for a "before" column.

    with old_medium():  # build_network now makes main's SharedMedium
        ...

:func:`load` reads ``core/sim/medium.py`` and ``core/sim/radio.py`` as they are on ``main``
(``git show``), imports them as private modules next to this package, and returns
``(SharedMedium, MediumConfig)`` of that version. Nothing is written to the repository.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def _module(name: str, source: str) -> types.ModuleType:
    mod = types.ModuleType(name)
    mod.__file__ = f"<git main:{name}>"
    sys.modules[name] = mod
    exec(compile(source, mod.__file__, "exec"), mod.__dict__)
    return mod


def load(ref: str = "main") -> tuple[Any, Any]:
    """``(SharedMedium, MediumConfig)`` of ``ref``'s core/sim/medium.py and radio.py."""
    def show(path: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), "show", f"{ref}:{path}"], check=True,
                              capture_output=True, text=True).stdout

    radio = _module("_old_radio", show("core/sim/radio.py"))
    medium_src = show("core/sim/medium.py").replace("commsnav.core.sim.radio", "_old_radio")
    medium = _module("_old_medium", medium_src)
    return medium.SharedMedium, radio.MediumConfig


@contextlib.contextmanager
def old_medium(ref: str = "main") -> Iterator[None]:
    """Within the block, the simulator's transport builds ``ref``'s medium."""
    from commsnav.core.sim import transport

    shared, config = load(ref)
    saved = transport.SharedMedium, transport.MediumConfig
    transport.SharedMedium, transport.MediumConfig = shared, config  # type: ignore[misc]
    try:
        yield
    finally:
        transport.SharedMedium, transport.MediumConfig = saved  # type: ignore[misc]
