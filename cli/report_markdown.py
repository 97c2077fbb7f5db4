"""The report's tables and its self-contained ``report.md`` (figures linked beside it)."""

from __future__ import annotations

import math
import os
from datetime import datetime
from pathlib import Path
from typing import Any

from commsnav.cli.report_figures import FigureFile
from commsnav.runlog import safewrite
from commsnav.runlog.analysis import RunSet, event_description, event_intervals, recomputed_outcome
from commsnav.runlog.writer import versions


def fmt(value: Any, digits: int = 2) -> str:
    """A number for a table ('-' for missing or NaN)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def fmt_pair(pair: Any, digits: int = 2) -> str:
    """A (mean, sd) pair as ``mean ± sd``."""
    mean, sd = pair
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f} ± {sd:.{digits}f}"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def summary_table(summary: dict[str, dict[str, Any]]) -> str:
    """The per-system summary (from :func:`commsnav.cli.summary.summarise`) as markdown."""
    header = ["system", "goal reached", "time to goal (s)", "mean rate", "min rate", "worst min rate",
              "time below a_min (s)", "fraction above a_min", "delivered (frames/s)", "collisions", "a_min"]
    rows = []
    for system, row in summary.items():
        rows.append([
            system, f"{row['goal_reached']}/{row['trials']}", fmt_pair(row["time_to_goal"], 1),
            fmt_pair(row["mean_rate"]), fmt_pair(row["min_rate"]), fmt(row["worst_rate"]),
            fmt_pair(row["time_below"], 1), fmt_pair(row["fraction_above"]),
            fmt_pair(row.get("delivered_fps", (None, None)), 1), str(row["collisions"]),
            ", ".join(f"{a:g}" for a in row["a_min"]),
        ])
    text = table(header, rows)
    from commsnav.cli.summary import units_lines

    lines = units_lines(summary)
    if lines:
        text += "\n\n" + "\n".join(f"- {line}" for line in lines)
    for system, row in summary.items():
        for label, where in row.get("below_near", {}).items():
            from commsnav.core.patrol_metrics import below_summary

            text += f"\n\n{system}, {label}: {below_summary(where['seconds'], where['fraction_below'])}"
    return text


def trials_table(runs: list[RunSet]) -> str:
    """One row per trial, statistics recomputed from log.csv."""
    header = ["run", "system", "trial", "status", "goal", "time to goal (s)", "duration (s)",
              "distance (m)", "mean rate", "min rate", "below a_min (s)", "collisions", "events"]
    rows = []
    for run in runs:
        for trial in run.trials:
            out = recomputed_outcome(trial)
            flow = (out or {}).get("flows", [{}])[0]
            spans = ", ".join(f"{a:.0f}-{b:.0f} s" for a, b in event_intervals(trial))
            rows.append([
                run.label, trial.system, str(trial.trial), str(trial.meta.get("status", "?")),
                "yes" if out and out.get("task_done") else "no",
                fmt(out.get("time_to_goal") if out else None, 1), fmt(float(trial.t[-1]), 1),
                fmt(out.get("sensing_distance") if out else None, 1), fmt(flow.get("mean_rate")),
                fmt(flow.get("min_rate")), fmt(flow.get("time_below"), 1),
                str(out.get("collisions", "-")) if out else "-",
                f"{event_description(trial)} ({spans})" if spans else "",
            ])
    return table(header, rows)


def runs_table(runs: list[RunSet]) -> str:
    """What was read: one row per run directory."""
    rows = []
    for run in runs:
        kind = "patrol" if run.is_patrol else "goals"
        systems = ", ".join(f"{s} ({len(run.of(s))})" for s in run.systems)
        rows.append([run.label, f"`{run.directory}`", run.mission_name, kind, systems,
                     "yes" if run.has_events else "no"])
    return table(["run", "directory", "mission", "task", "systems (trials)", "events"], rows)


def write_report(
    path: Path,
    runs: list[RunSet],
    summary: dict[str, dict[str, Any]],
    figures: list[FigureFile],
    notes: list[str],
) -> None:
    """Write report.md with relative links to the figures next to it."""
    here = path.parent
    ver = versions()
    parts = [
        "# commsnav report",
        "",
        f"Generated {datetime.now().astimezone().isoformat(timespec='seconds')} by commsnav "
        f"{ver.get('commsnav', '?')} from {sum(len(r.trials) for r in runs)} trial(s). Statistics "
        "are recomputed from each trial's `log.csv` with `commsnav.core.metrics` (the functions "
        "that wrote `run.json`); goal, time to goal and collisions come from `run.json`. Rate "
        "statistics exclude the first `window` seconds (the rate window's warm-up).",
        "",
        "## Runs",
        "",
        runs_table(runs),
        "",
        "## Summary per system",
        "",
        "Mean ± standard deviation over trials.",
        "",
        summary_table(summary),
        "",
    ]
    if figures:
        parts += ["## Figures", ""]
        for fig in figures:
            rel = os.path.relpath(fig.path, here)
            parts += [f"### {fig.title}", "", f"![{fig.title}]({rel})", "", fig.caption, ""]
    parts += ["## Trials", "", trials_table(runs), ""]
    if notes:
        parts += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    safewrite.atomic_write(path, "\n".join(parts))
