"""``commsnav report``: summary tables, figures and a report.md from run directories."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.cli.report_figures import FigureFile, event_pairs_figure, rate_vs_distance, run_map
from commsnav.cli.report_markdown import write_report
from commsnav.cli.report_patrol import patrol_rate_map, patrol_rate_vs_distance
from commsnav.cli.summary import print_summary, summarise
from commsnav.core import safeio
from commsnav.runlog import safewrite
from commsnav.runlog.analysis import RunSet, event_pairs, load_runs, recomputed_meta
from commsnav.runlog.sweep.store import is_sweep_dir


def register(app: typer.Typer) -> None:
    """Add the report command to the app."""
    app.command("report")(report)


@dataclass
class ReportResult:
    """What a report wrote.

    Attributes:
        output: the report directory.
        markdown: report.md.
        runs: the run directories read.
        summary: per-system summary over every run (keys ``RUN/SYSTEM`` when several runs).
        per_run: per run label, its per-system summary.
        figures: the figures written.
        notes: warnings (skipped figures, statistics that disagree with run.json, ...).
    """

    output: Path
    markdown: Path
    runs: list[RunSet]
    summary: dict[str, dict[str, Any]]
    per_run: dict[str, dict[str, dict[str, Any]]]
    figures: list[FigureFile] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "output": str(self.output),
            "report": str(self.markdown),
            "runs": [
                {"label": r.label, "directory": str(r.directory), "mission": r.mission_name,
                 "patrol": r.is_patrol, "events": r.has_events, "systems": self.per_run[r.label]}
                for r in self.runs
            ],
            "summary": self.summary,
            "figures": [str(f.path) for f in self.figures],
            "notes": self.notes,
        }


def slug(text: str) -> str:
    """A file-name-safe version of a label (names from run.json never leave the directory)."""
    return safeio.safe_name(text, "run")


def summaries(runs: list[RunSet]) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, dict[str, Any]]]]:
    """The summary over all runs, and each run's, from statistics recomputed from the CSVs."""
    several = len(runs) > 1
    combined = summarise([
        recomputed_meta(t, f"{r.label}/{t.system}" if several else None, r.mission)
        for r in runs for t in r.trials
    ])
    per_run = {r.label: summarise([recomputed_meta(t, None, r.mission) for t in r.trials]) for r in runs}
    order = [f"{r.label}/{s}" if several else s for r in runs for s in r.systems]
    return {key: combined[key] for key in order if key in combined}, per_run


def build_report(
    run_dirs: list[Path], output: Path, animate: bool = False, show_progress: bool = True,
    animate_runs: list[str] | None = None, animate_systems: list[str] | None = None,
) -> ReportResult:
    """Read the runs, write the figures and report.md into ``output``.

    Args:
        run_dirs: simulate output directories or single trial directories.
        output: the report directory (created).
        animate: also write an animation of the first trial of each system of each run.
        show_progress: show a progress bar on stderr while animating.
        animate_runs: animate only these run labels (all when None).
        animate_systems: animate only these systems (all when None).

    Raises:
        DataError: a run file is missing, truncated or garbled.
    """
    runs = load_runs(run_dirs)
    safewrite.make_dirs(output)
    summary, per_run = summaries(runs)
    result = ReportResult(output, output / "report.md", runs, summary, per_run)
    for run in runs:
        result.notes += run.warnings
        name = slug(run.label)
        if run.is_patrol:
            result.figures.append(patrol_rate_map(run, output / f"{name}-patrol-map.png"))
            result.figures.append(patrol_rate_vs_distance(run, output / f"{name}-patrol-laps.png"))
            continue
        result.figures.append(rate_vs_distance(run, output / f"{name}-rate-distance.png"))
        if run.mission is not None:
            result.figures.append(run_map(run, output / f"{name}-map.png"))
    pairs = event_pairs(runs)
    for label in dict.fromkeys(p.event_label for p in pairs):
        mine = [p for p in pairs if p.event_label == label]
        result.figures.append(event_pairs_figure(mine, output / f"{slug(label)}-rate-time.png"))
    paired = {(p.event_label, p.system) for p in pairs}
    for run in runs:
        for system in run.systems:
            if any(t.event_flag.any() for t in run.of(system)) and (run.label, system) not in paired:
                result.notes.append(f"{run.label}/{system} had an event but no run of {system} without "
                                    "events was given to compare it with (rate-time figure skipped)")
    if animate:
        targets = [r for r in runs if r.mission is not None
                   and (animate_runs is None or r.label in animate_runs)]
        result.figures += _animate(targets, output, show_progress, animate_systems)
    write_report(result.markdown, runs, summary, result.figures, result.notes)
    return result


def _animate(runs: list[RunSet], output: Path, show: bool, systems: list[str] | None) -> list[FigureFile]:
    from commsnav.cli.report_animation import animate_trial

    jobs = [(run, run.of(system)[0]) for run in runs for system in run.systems
            if systems is None or system in systems]
    columns = (TextColumn("animating {task.fields[info]}", markup=False), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())
    figures: list[FigureFile] = []
    with Progress(*columns, console=err_console, transient=True, disable=not show) as bar:
        for run, trial in jobs:
            task = bar.add_task("frames", total=None, info=f"{run.label} {trial.system}")

            def step(done: int, total: int, task: Any = task) -> None:
                bar.update(task, completed=done, total=total)

            assert run.mission is not None
            path = output / slug(f"{run.label}-{trial.system}-trial-{trial.trial:02d}.gif")
            figures += animate_trial(run.mission, trial, path, step)
            bar.remove_task(task)
    return figures


def report(
    run_dirs: Annotated[
        list[Path], typer.Argument(help="Run directories (commsnav simulate -o DIR) or trial directories.",
                                   metavar="RUN_DIR")
    ],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", parser=common.output_path,
                     help="Report directory (default RUN_DIR/report, or "
                                  "./report for several runs).")
    ] = None,
    animate: Annotated[
        bool, typer.Option("--animate", help="Also write a GIF of the first trial of each system.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Summarise runs: tables, PNG figures and a report.md that embeds them.

    Reads every trial's log.csv and run.json (docs/run-format.md), recomputes the statistics
    from the CSV, prints a summary per system and writes, into the report directory: rate
    against distance (mean and one-sigma band per system), rate against time of a run with an
    event beside the same system's run without it, the map with paths and final formations,
    patrol rate maps and lap profiles, and with --animate a GIF per system. A sweep directory
    (commsnav sweep -o DIR) gets the outcome against each varied parameter instead, per system
    with 95% intervals (docs/sweep.md).
    """
    if any(is_sweep_dir(d) for d in run_dirs):
        from commsnav.cli.report_sweep import sweep_report

        sweep_report(run_dirs, output, as_json)
        return
    if output is None:
        output = run_dirs[0] / "report" if len(run_dirs) == 1 else Path("report")
    common.refuse_overlap({"-o": output}, {f"run directory {d}": d for d in run_dirs})
    result = build_report(run_dirs, output, animate=animate, show_progress=not as_json)
    common.write_json(output / "summary.json", result.to_json())
    if as_json:
        common.print_json(result.to_json())
        return
    print_summary(result.summary)
    for note in result.notes:
        err_console.print(f"note: {note}", highlight=False)
    console.print(f"report written to {result.markdown} ({len(result.figures)} figures)")
