"""``commsnav simulate``: plan once, then run trials of one or all systems and log them."""

from __future__ import annotations

import json
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.cli.summary import print_summary, summarise
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner.plan import Plan
from commsnav.core.sim.systems import SYSTEMS, SystemName
from commsnav.runlog.plans import read_plan
from commsnav.runlog.trials import TrialJob, run_trial

MissionArg = Annotated[
    str, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]
SystemChoice = Literal["hybrid", "centralized", "distributed", "all"]


def register(app: typer.Typer) -> None:
    """Add the simulate command to the app."""
    app.command("simulate")(simulate)


def simulate(
    mission: MissionArg,
    system: Annotated[
        SystemChoice, typer.Option("--system", help="Which architecture to run, or all three.")
    ] = "hybrid",
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="Use this plan.json instead of planning.")
    ] = None,
    trials: Annotated[int, typer.Option("--trials", min=1, help="Trials per system.")] = 1,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the planner and of every trial.")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Trials run in parallel processes.")] = 1,
    duration: Annotated[
        float | None, typer.Option("--duration", min=0.1, help="Simulated seconds at most per trial.")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Run directory (default runs/MISSION-TIME).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Simulate a mission with the hybrid, centralized or distributed system.

    Plans once (or reads --plan), then runs every trial in a seeded, fixed-step simulation
    with fading links and a packet-level network, writing DIR/SYSTEM/trial-NN/log.csv and
    run.json as it goes, and prints a summary per system. Ctrl-C keeps what was written.
    """
    loaded = load_mission(mission)
    if plan_file is not None:
        plan = read_plan(plan_file, loaded)
    else:
        plan = _plan(loaded, seed, show=not as_json)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    root = output or Path("runs") / f"{loaded.name}-{stamp}"
    root.mkdir(parents=True, exist_ok=True)
    plan_json = plan.model_dump_json()
    (root / "plan.json").write_text(json.dumps(plan.to_dict(), indent=1) + "\n")
    systems: tuple[SystemName, ...] = SYSTEMS if system == "all" else (system,)
    jobs = [
        TrialJob(loaded.source, plan_json, s, trial, seed, duration, str(root / s / f"trial-{trial:02d}"))
        for s in systems
        for trial in range(trials)
    ]
    metas, interrupted = _run_all(jobs, workers, show=not as_json)
    table = summarise(metas)
    (root / "summary.json").write_text(json.dumps(common.to_jsonable(table), indent=2) + "\n")
    if as_json:
        common.print_json({"directory": str(root), "systems": table})
    else:
        print_summary(table)
        console.print(f"runs written to {root}")
    if interrupted:
        err_console.print(f"interrupted: kept the {len(metas)} trial logs written so far in {root}")
        raise typer.Exit(common.EXIT_INTERRUPTED)


def _plan(loaded: Any, seed: int, show: bool) -> Plan:
    from commsnav.cli.commands_plan import plan_with_progress
    from commsnav.core.planner import plan_mission

    if show:
        return plan_with_progress(loaded, seed, None, None)
    return plan_mission(loaded, seed=seed)


def _run_all(jobs: list[TrialJob], workers: int, show: bool) -> tuple[list[dict[str, Any]], bool]:
    """Run the jobs (in processes when workers > 1) with a progress bar."""
    metas: list[dict[str, Any]] = []
    columns = (TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[info]}"))
    with Progress(*columns, console=err_console, transient=True, disable=not show) as bar:
        task = bar.add_task("trials", total=len(jobs), info="")
        try:
            if workers == 1:
                for job in jobs:
                    bar.update(task, info=f"{job.system} trial {job.trial}")
                    metas.append(run_trial(job))
                    bar.advance(task)
                    if metas[-1]["status"] == "interrupted":
                        return metas, True
                return metas, False
            with ProcessPoolExecutor(max_workers=workers) as pool:
                pending: set[Future[dict[str, Any]]] = {pool.submit(run_trial, job) for job in jobs}
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        metas.append(fut.result())
                        bar.advance(task)
        except KeyboardInterrupt:
            return metas, True
    return metas, any(m["status"] == "interrupted" for m in metas)

