"""``commsnav sweep``: a parameter sweep on local processes or a Dask cluster."""

from __future__ import annotations

from collections import Counter, defaultdict
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.core.sweep import Sweep, load_sweep
from commsnav.runlog.sweep.engine import DaskEngine, Engine, LocalEngine
from commsnav.runlog.sweep.run import LoadedPoint, SweepOutcome, load_points, run_sweep

CHECK_BAR_FROM = 50  # points: show a bar while checking at least this many


def register(app: typer.Typer) -> None:
    """Add the sweep command to the app."""
    app.command("sweep")(sweep)


def sweep(
    sweep_file: Annotated[
        str, typer.Argument(help="Sweep file, or the name of a bundled sweep (e.g. corner-amin).",
                            metavar="SWEEP")
    ],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", parser=common.output_path,
                     help="Sweep directory (default runs/sweep-NAME); "
                                  "running again into it resumes.")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", min=1, help="Local worker processes (default 1).")
    ] = None,
    cluster: Annotated[
        str | None, typer.Option("--cluster", help="Start a local Dask cluster of N worker processes "
                                 "(local:N) and run on it; needs commsnav[cluster].", metavar="local:N")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Run on the Dask cluster of this scheduler (e.g. "
                                 "tcp://10.0.0.5:8786); every worker needs the same commsnav.",
                                 metavar="ADDRESS")
    ] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", min=0.1, help="Simulated seconds at most per trial "
                                   "(default: the sweep file's, else the mission's).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the outcome as JSON.")] = False,
) -> None:
    """Run a parameter sweep: every point of a grid or random design, planned, then its trials.

    The sweep file names a base mission, the parameters to vary by key path (e.g.
    flows.0.a_min), the systems and the trials per point (docs/sweep.md). Every point's
    mission is checked first (a bad value: exit 2, naming its key path). Plans and trials
    run as self-contained tasks on local processes (default) or a Dask cluster; the results
    are written as they come: one simulate run directory per point, sweep.json and
    trials.csv (and trials.parquet with the cluster extra). Running again into the same
    directory runs only what is missing. An infeasible point, or a task whose worker died
    twice, is recorded and the sweep goes on.
    """
    if cluster is not None and scheduler is not None:
        raise typer.BadParameter("give --cluster or --scheduler, not both")
    if workers is not None and (cluster is not None or scheduler is not None):
        raise typer.BadParameter("--workers is for local processes; --cluster local:N sets Dask's workers")
    loaded = load_sweep(sweep_file)
    points = _check_points(loaded, show=not as_json)
    root = output or common.default_output(f"sweep-{loaded.name}", "sweep")
    common.refuse_overlap({"-o": root}, {"sweep file": loaded.path})
    engine: Engine = (DaskEngine(cluster, scheduler) if cluster is not None or scheduler is not None
                      else LocalEngine(workers or 1))
    interrupted = False
    try:
        outcome = _run(loaded, points, root, engine, duration, show=not as_json)
    except KeyboardInterrupt:
        interrupted = True
        err_console.print(f"interrupted: kept every result written so far in {root}; "
                          "run the same command again to resume")
        raise typer.Exit(common.EXIT_INTERRUPTED) from None
    finally:
        engine.close(cancel=interrupted)
    if as_json:
        common.print_json(_as_json(outcome))
    else:
        _print_outcome(loaded, outcome)


def _check_points(loaded: Sweep, show: bool) -> list[LoadedPoint]:
    columns = (TextColumn("checking points"), BarColumn(), MofNCompleteColumn())
    big = show and len(loaded.points) >= CHECK_BAR_FROM
    if big and not err_console.is_terminal:  # a bar is drawn on a terminal only: say what takes the time
        err_console.print(f"checking {len(loaded.points)} points (loading and checking each one's mission)")
    with Progress(*columns, console=err_console, transient=True, disable=not big) as bar:
        task = bar.add_task("points", total=len(loaded.points))
        return load_points(loaded, lambda _: bar.advance(task))


def _run(loaded: Sweep, points: list[LoadedPoint], root: Path, engine: Engine, duration: float | None,
         show: bool) -> SweepOutcome:
    columns = (TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[info]}", markup=False))
    total = len(points) * (1 + len(loaded.spec.systems) * loaded.spec.trials)
    with Progress(*columns, console=err_console, transient=True, disable=not show) as bar:
        task = bar.add_task("tasks", total=total, info=f"on {engine.description['engine']}")

        def progress(done: int, what: str) -> None:
            bar.update(task, advance=done, info=what)

        return run_sweep(loaded, points, root, engine, duration, progress)


def _as_json(outcome: SweepOutcome) -> dict[str, Any]:
    return {
        "directory": str(outcome.root), "tasks": outcome.total, "ran": outcome.ran,
        "resumed": outcome.resumed, "skipped": outcome.skipped, "points": outcome.points,
        "trials": outcome.trials, "failed": [{"task": t, "reason": r} for t, r in outcome.failed],
        "files": [str(f) for f in outcome.files], "wall_time": outcome.wall_time,
    }


def _print_outcome(loaded: Sweep, outcome: SweepOutcome) -> None:
    """One row per point and system: its parameters, plan status, goal reached, rates."""
    groups: dict[tuple[int, str], list[dict[str, Any]]] = defaultdict(list)
    for row in outcome.rows:
        groups[(row["point"], row["system"])].append(row)
    table = Table(title=f"sweep {loaded.name}: per point and system", title_justify="left")
    keys = list(loaded.spec.parameters)
    for col in ("point", *keys, "system", "status", "goal", "mean rate", "min rate"):
        table.add_column(col, justify="left" if col in ("system", "status") else "right")
    for (point, system), rows in groups.items():
        done = [r for r in rows if r["status"] == "finished"]
        status = ", ".join(f"{n} {s}" for s, n in _counts(rows).items())
        means = _flow_stat(done, "mean_rate_")
        mins = _flow_stat(done, "min_rate_")
        goal = f"{sum(int(r['goal_reached']) for r in done)}/{len(done)}" if done else "-"
        table.add_row(str(point), *[str(rows[0][k]) for k in keys], system, status, goal, means, mins)
    console.print(table)
    console.print(f"{outcome.ran} tasks run, {outcome.resumed} already done, {outcome.skipped} trials "
                  f"skipped (no plan) in {outcome.wall_time:.1f} s; written to {outcome.root}")
    for task, reason in outcome.failed:
        err_console.print(f"failed: {task}: {reason}", highlight=False)


def _counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    return dict(Counter(str(r["status"]) for r in rows))


def _flow_stat(rows: list[dict[str, Any]], prefix: str) -> str:
    values = [v for r in rows for k, v in r.items() if k.startswith(prefix) and v is not None]
    return f"{sum(values) / len(values):.2f}" if values else "-"
