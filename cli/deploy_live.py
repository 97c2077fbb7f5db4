"""The base station's live table and keyboard: what the base hears of each robot, and `q` to stop.

:class:`LiveView` redraws a rich table twice a second from
:meth:`commsnav.deploy.base_station.BaseStation.rows` and the base's own measured rates; with
a terminal on stdin (or the terminal ``key_fd`` names), a key thread reads single keys (``q``
or ``Q``: stop the team; the key press time is what the 0.5 s emergency-stop promise is
measured from). Ctrl-C is handled by the command (it stops the team too).
"""

from __future__ import annotations

import math
import os
import select
import sys
import threading
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from commsnav.cli.common import console


def _num(value: float | None, fmt: str = ".2f") -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


def _stdin_fd() -> int:
    """The file descriptor of stdin, or -1 when it has none (a test runner's replacement)."""
    try:
        return sys.stdin.fileno()
    except (OSError, ValueError, AttributeError):
        return -1


def team_table(rows: list[dict[str, Any]], labels: list[str]) -> Table:
    """The table of robots (one row each)."""
    table = Table(title="team (as heard at the base)", expand=False)
    for col in (
        "robot",
        "state",
        "heard",
        "x",
        "y",
        "waypoint",
        *[f"margin {lab}" for lab in labels],
        "links (share of broadcasts heard)",
        "rssi",
    ):
        table.add_column(col)
    for r in rows:
        age = r["age"]
        stale = age is not None and age > 3.0
        style = "yellow" if stale or age is None else ""
        margins = list(r["margins"]) + [None] * (len(labels) - len(r["margins"]))
        table.add_row(
            r["robot"],
            r["state"],
            "-" if age is None else f"{age:.1f} s ago",
            _num(r["x"]),
            _num(r["y"]),
            "-" if r["waypoint"] is None else f"{r['waypoint']}/{r['waypoints'] - 1}",
            *[_num(m, "+.3f") for m in margins],
            " ".join(f"{k} {v:.0%}" for k, v in r["heard"].items()) or "-",
            _num(r["rssi"], ".0f"),
            style=style,
        )
    return table


def delivered_line(agent: Any) -> str:
    """The base's measured delivered rates, in their unit: frames per slot, and frames per second.

    On the robots every source is a backlogged test pattern (deploy/traffic.py), whatever load a
    flow states, so the rate is what the routing carries per slot, not a share of a stream.
    """
    rates = agent.measured()
    per_second = float(agent.mission.spec.simulation.packet_rate)
    flows = [f"{lab} {rates[k]:.3f} ({rates[k] * per_second:.1f} frames/s)"
             for k, lab in enumerate(agent.labels) if not math.isnan(rates[k])]
    return (f"t = {agent.last_t:.1f} s   delivered rate at the base (measured, frames per slot of a "
            f"backlogged source): {', '.join(flows) or '-'}")


class LiveView:
    """Redraws the base station's view while the team runs (see the module docstring)."""

    def __init__(
        self, labels: list[str], keys: bool = True, key_fd: int | None = None, out: Console | None = None
    ) -> None:
        """``key_fd``: the terminal to read keys from (default stdin); ``out``: where to draw."""
        self.labels = labels
        self.base: Any = None
        self.agent: Any = None
        self._stop = threading.Event()
        self._fd = _stdin_fd() if key_fd is None else key_fd
        self._keys = keys and self._fd >= 0 and os.isatty(self._fd)
        self._out = console if out is None else out
        self._threads: list[threading.Thread] = []

    def start(self) -> LiveView:
        """Start drawing (and reading keys, on a terminal)."""
        self._threads.append(threading.Thread(target=self._draw, name="live-table", daemon=True))
        if self._keys:
            self._threads.append(threading.Thread(target=self._read_keys, name="keys", daemon=True))
        for t in self._threads:
            t.start()
        return self

    def close(self) -> None:
        """Stop drawing and reading keys."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)

    def _render(self) -> Group:
        parts: list[Any] = []
        if self.base is None:
            parts.append(Text("starting the base station..."))
            return Group(*parts)
        if self.agent is None:
            parts.append(Text("dispatching plans: " + (", ".join(self.base.waiting()) or "done, starting")))
        parts.append(team_table(self.base.rows(), self.labels))
        if self.agent is not None:
            parts.append(Text(delivered_line(self.agent)))
        parts.append(Text("q or Ctrl-C: stop every robot", style="bold"))
        return Group(*parts)

    def _draw(self) -> None:
        with Live(self._render(), console=self._out, refresh_per_second=4, transient=False) as live:
            while not self._stop.wait(0.5):
                live.update(self._render())
            live.update(self._render())
        if not self._out.is_terminal:  # a terminal's Live ends its last line itself, a file's does not
            self._out.line()

    def _read_keys(self) -> None:
        import termios
        import tty

        fd = self._fd
        try:
            saved = termios.tcgetattr(fd)
        except termios.error:
            return
        try:
            tty.setcbreak(fd)
            while not self._stop.is_set():
                ready, _, _ = select.select([fd], [], [], 0.1)
                if not ready:
                    continue
                key = os.read(fd, 1)
                if key in (b"q", b"Q") and self.base is not None:
                    self.base.request_stop()
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
