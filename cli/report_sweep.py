"""``commsnav report`` on a sweep directory: outcome against each varied parameter, with 95% intervals."""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.cli.report_figures import DPI, FigureFile, save, system_colour
from commsnav.cli.report_markdown import fmt, table
from commsnav.core.confidence import Estimate
from commsnav.core.errors import DataError
from commsnav.runlog import safewrite
from commsnav.runlog.sweep.results import Group, SweepResults, by_parameter, read_sweep
from commsnav.runlog.writer import versions

PANELS = (
    ("goal", "goal reached (share of trials)", "Wilson"),
    ("kept", "never below a_min (share of trials)", "Wilson"),
    ("time_below", "time below a_min (s)", "t"),
    ("mean_rate", "mean delivered rate", "t"),
    ("min_rate", "minimum delivered rate", "t"),
)
FLOW_STYLES = ("-", "--", ":", "-.")
JITTER = 0.008  # share of the x span between systems' markers


@dataclass
class SweepReport:
    """What a sweep report wrote."""

    output: Path
    markdown: Path
    results: SweepResults
    groups: dict[str, list[Group]]
    figures: list[FigureFile] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json`` and summary.json."""
        return {
            "output": str(self.output), "report": str(self.markdown), "sweep": str(self.results.root),
            "parameters": {key: [_group_json(g) for g in groups] for key, groups in self.groups.items()},
            "trials": _counts([t.status for t in self.results.trials]),
            "figures": [str(f.path) for f in self.figures], "notes": self.results.notes,
        }


def sweep_report(run_dirs: list[Path], output: Path | None, as_json: bool) -> None:
    """The report command on a sweep directory: report.md, figures, summary.json, a table on stdout.

    Raises:
        DataError: more than one directory given with a sweep, or a sweep file is garbled.
    """
    if len(run_dirs) != 1:
        raise DataError(run_dirs[0], 0, "a sweep directory is reported alone: give it as the only RUN_DIR")
    root = run_dirs[0]
    output = output or root / "report"
    columns = (TextColumn("reading trials"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err_console, transient=True, disable=as_json) as bar:
        task = bar.add_task("trials", total=None)
        report = build_sweep_report(
            root, output, lambda done, total: bar.update(task, completed=done, total=total))
    data = common.to_jsonable(report.to_json())
    common.write_json(output / "summary.json", data)
    if as_json:
        common.print_json(data)
        return
    for key, groups in report.groups.items():
        out = Table(title=f"outcome against {key} (95% intervals: Wilson, t)", title_justify="left")
        for col in ("value", "system", "trials", "goal reached", "never below a_min", "below a_min (s)",
                    "mean rate", "min rate"):
            out.add_column(col, justify="left" if col == "system" else "right")
        for g in groups:
            out.add_row(g.level.label, g.system + (f" {g.flow}" if len({x.flow for x in groups}) > 1 else ""),
                        str(g.trials), _est(g.goal, share=True), _est(g.kept, share=True),
                        _est(g.time_below, 1), _est(g.mean_rate), _est(g.min_rate))
        console.print(out)
    for note in report.results.notes:
        err_console.print(f"note: {note}", highlight=False)
    console.print(f"report written to {report.markdown} ({len(report.figures)} figures)")


def build_sweep_report(root: Path, output: Path, on_trial: Any = None) -> SweepReport:
    """Read a sweep directory and write report.md with a figure per varied parameter.

    Raises:
        DataError: a file of the sweep is missing or garbled.
    """
    results = read_sweep(root, on_trial)
    safewrite.make_dirs(output)
    groups = {key: by_parameter(results, key) for key in results.parameters}
    report = SweepReport(output, output / "report.md", results, groups)
    for n, (key, rows) in enumerate(groups.items()):
        path = output / f"sweep-{n}-{_slug(key)}.png"
        report.figures.append(_figure(key, rows, results, path))
    _write_markdown(report)
    return report


def _figure(key: str, groups: list[Group], results: SweepResults, path: Path) -> FigureFile:
    fig, grid = plt.subplots(2, 3, figsize=(14, 7.5), dpi=DPI, sharex=True)
    axes = list(grid.flat)
    levels = list(dict.fromkeys(g.level for g in groups))
    numeric = all(lv.x is not None for lv in levels)
    xs = {lv: (lv.x if numeric and lv.x is not None else float(i)) for i, lv in enumerate(levels)}
    span = (max(xs.values()) - min(xs.values())) or 1.0
    flows = list(dict.fromkeys(g.flow for g in groups))
    for ax, (name, title, kind) in zip(axes, PANELS, strict=False):
        for s, system in enumerate(results.systems):
            shift = JITTER * span * (s - (len(results.systems) - 1) / 2)  # side by side, not on top
            for f, flow in enumerate(flows if name != "goal" else flows[:1]):
                mine = [g for g in groups if g.system == system and g.flow == flow and g.trials > 0]
                label = system if len(flows) == 1 or name == "goal" else f"{system} {flow}"
                _line(ax, [xs[g.level] + shift for g in mine], [getattr(g, name) for g in mine],
                      system_colour(system), FLOW_STYLES[f % len(FLOW_STYLES)], label)
        if name in ("mean_rate", "min_rate"):
            a_min = [(xs[g.level], g.a_min) for g in groups
                     if math.isfinite(g.a_min) and g.system == results.systems[0]]
            if a_min:
                ax.plot(*zip(*sorted(set(a_min)), strict=True), "k--", lw=1, label="a_min")
        unplanned = [lv for lv in levels if all(g.trials == 0 for g in groups if g.level == lv)
                     and any(g.unplanned for g in groups if g.level == lv)]
        for lv in unplanned:
            ax.plot(xs[lv], 0.0, "x", color="#d62728", ms=9, mew=2)
        if unplanned and name in ("goal", "kept"):
            ax.plot([], [], "x", color="#d62728", ms=9, mew=2, label="no plan (infeasible)")
        ax.set_title(f"{title}, 95% {kind} interval", fontsize=10)
        ax.grid(alpha=0.3)
        if name in ("goal", "kept"):
            ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=8)
    axes[-1].axis("off")
    axes[-1].text(0.0, 0.9, _caption_text(results, key), va="top", fontsize=9, wrap=True,
                  transform=axes[-1].transAxes)
    for ax in axes[3:]:
        ax.set_xlabel(key)
        if not numeric:
            ax.set_xticks([xs[lv] for lv in levels], [lv.label for lv in levels], rotation=30, ha="right")
    others = [k for k in results.parameters if k != key]
    pooled = f" (pooled over {', '.join(others)})" if others else ""
    fig.suptitle(f"{results.record.get('name', 'sweep')}: outcome against {key}{pooled}")
    save(fig, path)
    return FigureFile(path, f"Outcome against {key}",
                      f"Each marker is the trials at that value of {key}{pooled}, per system: the share "
                      "that reached the goal and the share whose delivered rate never fell below a_min "
                      "(Wilson 95% interval), time below a_min and the per-trial mean and minimum "
                      "delivered rate (mean, Student-t 95% interval, cut at 0); a_min dashed; a red x: "
                      "every point at that value has no plan (infeasible or none found), so no trial ran.")


def _caption_text(results: SweepResults, key: str) -> str:
    spec = results.record.get("sweep", {})
    return (f"mission {results.record.get('mission')}\n{len(results.points)} points, "
            f"{spec.get('trials')} trials per point and system\nseed {spec.get('seed')}\n\n"
            "goal and never-below: Wilson 95%\nseconds and rates: mean, t 95%\n(cut at 0)\n"
            "markers shifted apart per system")


def _line(ax: Axes, x: list[float], est: list[Estimate], colour: str, style: str, label: str) -> None:
    if not x:
        return
    y = np.array([e.value for e in est])
    low = np.array([max(0.0, e.value - e.low) if math.isfinite(e.low) else 0.0 for e in est])
    high = np.array([max(0.0, e.high - e.value) if math.isfinite(e.high) else 0.0 for e in est])
    ax.errorbar(x, y, yerr=[low, high], color=colour, ls=style, marker="o", ms=4, capsize=3, label=label)


def _write_markdown(report: SweepReport) -> None:
    res = report.results
    rec = res.record
    spec = rec.get("sweep", {})
    here = report.output
    parts = [
        f"# commsnav sweep report: {rec.get('name', '')}", "",
        f"Generated {datetime.now().astimezone().isoformat(timespec='seconds')} by commsnav "
        f"{versions().get('commsnav', '?')} from `{res.root}`: mission {rec.get('mission')}, "
        f"{spec.get('design', 'grid')} design over {', '.join(f'`{p}`' for p in res.parameters)}, "
        f"{len(res.points)} point(s), systems {', '.join(res.systems)}, {spec.get('trials')} trial(s) "
        f"per point and system, seed {spec.get('seed')}. Trials: "
        + ", ".join(f"{n} {s}" for s, n in _counts([t.status for t in res.trials]).items()) + ".",
        "",
        "Statistics are recomputed from each trial's `log.csv` (as `commsnav report` does for a run). "
        "Intervals are 95%: Wilson's score interval for the shares of trials that reached the goal "
        "and whose rate never fell below a_min, Student's t interval (mean ± t(n-1) s / sqrt(n), "
        "its lower end cut at 0) for time below a_min and for the per-trial mean and minimum "
        "delivered rate; no interval from a single trial. Points without a plan "
        "(infeasible, none found) ran no trials and are counted apart, not as failures to reach the goal.",
        "",
    ]
    for fig in report.figures:
        link = os.path.relpath(fig.path, here)
        parts += [f"## {fig.title}", "", f"![{fig.title}]({link})", "", fig.caption, ""]
        key = fig.title.removeprefix("Outcome against ")
        parts += [_group_table(report.groups[key]), ""]
    parts += ["## Points", "", _points_table(res), ""]
    failed = [t for t in res.trials if t.status == "failed"]
    if failed:
        parts += ["## Failed trials", "", table(["point", "system", "trial", "reason"],
                  [[str(t.point), t.system, str(t.trial), t.reason] for t in failed]), ""]
    if res.notes:
        parts += ["## Notes", ""] + [f"- {n}" for n in res.notes] + [""]
    safewrite.atomic_write(report.markdown, "\n".join(parts))


def _group_table(groups: list[Group]) -> str:
    several = len({g.flow for g in groups}) > 1
    header = ["value", "system", *(["flow"] if several else []), "trials", "points without plan",
              "goal reached [95% CI]", "never below a_min [95% CI]", "time below a_min (s) [95% CI]",
              "mean rate [95% CI]", "min rate [95% CI]"]
    rows = []
    for g in groups:
        rows.append([g.level.label, g.system, *([g.flow] if several else []), str(g.trials),
                     f"{g.unplanned}/{g.points}", _est(g.goal, share=True), _est(g.kept, share=True),
                     _est(g.time_below, 1), _est(g.mean_rate), _est(g.min_rate)])
    return table(header, rows)


def _points_table(res: SweepResults) -> str:
    rows = [[str(p["point"]), *[str(p.get("parameters", {}).get(k)) for k in res.parameters],
             str(p.get("seed")), str(p.get("status")), str(p.get("reason", "")) or "-"] for p in res.points]
    return table(["point", *res.parameters, "seed", "plan", "reason"], rows)


def _est(e: Estimate, digits: int = 2, share: bool = False) -> str:
    if e.n == 0 or not math.isfinite(e.value):
        return "-"
    ci = f" [{fmt(e.low, digits)}, {fmt(e.high, digits)}]" if math.isfinite(e.low) else ""
    if share:
        return f"{round(e.value * e.n)}/{e.n} = {e.value:.2f}{ci}"
    return f"{e.value:.{digits}f}{ci}"


def _group_json(g: Group) -> dict[str, Any]:
    def est(e: Estimate) -> dict[str, Any]:
        return {"value": e.value, "low": e.low, "high": e.high, "n": e.n}

    return {"value": g.level.label, "x": g.level.x, "system": g.system, "flow": g.flow, "trials": g.trials,
            "points": g.points, "unplanned": g.unplanned, "goal": est(g.goal), "kept": est(g.kept),
            "time_below": est(g.time_below), "mean_rate": est(g.mean_rate), "min_rate": est(g.min_rate),
            "a_min": g.a_min}


def _counts(items: list[str]) -> dict[str, int]:
    return dict(Counter(items))


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "-" for c in text)
