"""Clocks for the real-time agent and the emulators: monotonic, optionally sped up.

The onboard agent keeps real time with :class:`MonotonicClock`. Tests and dry runs may share
one :class:`ScaledClock` between the agents and the emulated hardware, so a mission runs
``scale`` times faster than the wall clock while every piece agrees on what "one second" is
(the emulated wheels turn ``scale`` times faster, the loops sleep ``scale`` times shorter).
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic time source that can also sleep in its own units."""

    def now(self) -> float:
        """Seconds since an arbitrary origin, never going backwards."""
        ...

    def sleep(self, seconds: float) -> None:
        """Sleep for ``seconds`` of this clock's time."""
        ...


class MonotonicClock:
    """Wall-clock seconds from :func:`time.monotonic` (the real robots)."""

    def now(self) -> float:
        """Seconds from :func:`time.monotonic`."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Sleep for ``seconds`` (nothing when not positive)."""
        if seconds > 0.0:
            time.sleep(seconds)


class ScaledClock:
    """Monotonic time running ``scale`` times faster than the wall clock (tests, dry runs).

    Args:
        scale: clock seconds per wall-clock second (> 0).
        origin: the :func:`time.monotonic` value at clock time 0 (default: now). Processes on
            one machine given the same origin and scale share one clock (the rehearsal).
    """

    def __init__(self, scale: float = 1.0, origin: float | None = None) -> None:
        if not scale > 0.0:
            raise ValueError(f"clock scale must be positive, got {scale}")
        self.scale = float(scale)
        self.origin = time.monotonic() if origin is None else float(origin)

    def now(self) -> float:
        """Clock seconds since the clock was made."""
        return (time.monotonic() - self.origin) * self.scale

    def sleep(self, seconds: float) -> None:
        """Sleep for ``seconds`` clock seconds."""
        if seconds > 0.0:
            time.sleep(seconds / self.scale)
