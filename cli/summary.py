"""Printing the per-system summary of trials (shared by ``simulate`` and ``report``)."""

from __future__ import annotations

import math
from typing import Any

from rich.table import Table

from commsnav.cli.common import console
from commsnav.core.patrol_metrics import below_summary
from commsnav.runlog.summary import summarise

__all__ = ["print_summary", "summarise", "units_lines"]
nan = float("nan")


def _fmt(pair: tuple[float, float], digits: int = 2) -> str:
    mean, sd = pair
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}±{sd:.{digits}f}"


def units_lines(table: dict[str, dict[str, Any]]) -> list[str]:
    """What the rate columns are in, one line per flow (mean, min, worst rate and a_min share it)."""
    units: dict[str, str] = {}
    for row in table.values():
        for label, unit in row.get("rate_units", {}).items():
            units.setdefault(label, unit)
    return [f"rates of {label} (mean, min, worst, a_min): {unit}" for label, unit in units.items()]


def print_summary(table: dict[str, dict[str, Any]]) -> None:
    """A rich table, one row per system."""
    out = Table(title="summary per system (mean ± sd over trials)", title_justify="left")
    for col in ("system", "goal", "t goal (s)", "mean rate", "min rate",
                "worst", "below a_min (s)", "above", "delivered fr/s", "coll.", "control tx"):
        out.add_column(col, justify="right" if col != "system" else "left")
    for system, row in table.items():
        out.add_row(
            system, f"{row['goal_reached']}/{row['trials']}", _fmt(row["time_to_goal"], 1),
            _fmt(row["mean_rate"]), _fmt(row["min_rate"]), _fmt((row["worst_rate"], 0.0)).split("±")[0],
            _fmt(row["time_below"], 1), _fmt(row["fraction_above"]),
            _fmt(row.get("delivered_fps", (nan, 0.0)), 1), str(row["collisions"]),
            _fmt(row.get("control_share", (nan, 0.0))),
        )
    console.print(out)
    for line in units_lines(table):
        console.print(line)
    for system, row in table.items():
        for label, where in row.get("below_near", {}).items():
            text = below_summary(where["seconds"], where["fraction_below"])
            console.print(f"{system}, {label}: {text}")
