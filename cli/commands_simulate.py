"""``commsnav simulate``: plan once, then run trials of one or all systems and log them."""

from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from commsnav.cli import common, interrupts
from commsnav.cli.common import console, err_console
from commsnav.cli.summary import print_summary, summarise
from commsnav.cli.trial_pool import PoolResult, run_jobs
from commsnav.core.errors import DataError
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.spec import MAX_SIMULATED_SECONDS, MAX_STEPS
from commsnav.core.planner.plan import Plan
from commsnav.core.sim.systems import SYSTEMS, SystemName
from commsnav.runlog.plans import read_plan
from commsnav.runlog.rundir import check_run_dir, prepare_run_dir
from commsnav.runlog.trials import TrialJob

MissionArg = Annotated[
    str, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]
SystemChoice = Literal["hybrid", "centralized", "distributed", "all"]
MAX_TRIALS = 10_000
MAX_WORKERS = 64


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
    ignore_digest: Annotated[
        bool, typer.Option("--ignore-digest", help="Accept a --plan made from other mission or map "
                           "bytes if its robots, starts, flows, channel and task kind match.")
    ] = False,
    trials: Annotated[int, typer.Option("--trials", min=1, max=MAX_TRIALS, help="Trials per system.")] = 1,
    seed: Annotated[int, typer.Option("--seed", min=0, max=common.SEED_MAX,
                                      help="Seed of the planner and of every trial.")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, max=MAX_WORKERS,
                                         help="Trials run in parallel processes.")] = 1,
    duration: Annotated[
        float | None, typer.Option("--duration", min=0.1, max=MAX_SIMULATED_SECONDS,
                                   callback=common.check_finite,
                                   help="Simulated seconds at most per trial (at most a day).")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", parser=common.output_path,
                     help="Run directory (default runs/MISSION-TIME).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the run that -o DIR holds already.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
) -> None:
    """Simulate a mission with the hybrid, centralized or distributed system.

    Plans once (or reads --plan, which must be a sound plan of this mission), then runs every
    trial in a seeded, fixed-step simulation with fading links and a packet-level network,
    writing DIR/SYSTEM/trial-NN/log.csv and run.json as it goes, and prints a summary per
    system. A DIR that holds a run already is refused unless --overwrite. Ctrl-C or SIGTERM
    keeps what was written (exit 130 or 143); a trial that fails is recorded as failed with
    its reason in run.json, and the exit code says so.
    """
    loaded = load_mission(mission)
    steps = (duration or loaded.spec.simulation.duration) / loaded.spec.simulation.dt
    if steps > MAX_STEPS:
        raise DataError("--duration", 0, f"{steps:.3g} motion steps of simulation.dt, at most "
                        f"{MAX_STEPS:.0e}")
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    root = output or common.default_output(f"{loaded.name}-{stamp}", f"run-{stamp}")
    cleared = check_run_dir(root, overwrite)  # before planning: a refused directory costs nothing
    common.refuse_overlap({"-o": root}, {"mission file": Path(loaded.source), "plan": plan_file}, cleared)
    if plan_file is not None:
        plan = read_plan(plan_file, loaded, ignore_digest)
    else:
        plan = _plan(loaded, seed, show=not as_json)
    prepare_run_dir(root, overwrite)  # the old run goes only once the new one can start
    plan_json = plan.model_dump_json()
    common.write_text(root / "plan.json", json.dumps(plan.to_dict(), indent=1) + "\n")
    systems: tuple[SystemName, ...] = SYSTEMS if system == "all" else (system,)
    jobs = [
        TrialJob(loaded.source, plan_json, s, trial, seed, duration, str(root / s / f"trial-{trial:02d}"))
        for s in systems
        for trial in range(trials)
    ]
    result = _run_all(jobs, workers, show=not as_json)
    table = summarise(result.metas)
    common.write_json(root / "summary.json", table)
    if as_json:
        common.print_json({"directory": str(root), "systems": table})
    else:
        print_summary(table)
        console.print(f"runs written to {root}")
    _finish(result, root, len(jobs))


def _finish(result: PoolResult, root: Path, total: int) -> None:
    """Say how the run ended and exit with the code that says it."""
    failed = [m for m in result.metas if m.get("status") == "failed"]
    for meta in failed:
        error = meta.get("error") or {}
        bug = int(error.get("exit_code", 1)) == 1
        common.print_error(
            f"{meta.get('system')} trial {meta.get('trial')} failed: {error.get('type', '?')}: "
            f"{error.get('message', '?')} "
            f"({'a bug in commsnav; the traceback is' if bug else 'recorded'} in its run.json)",
            "internal error" if bug else "error",
        )
    signalled = [m for m in result.metas if m.get("status") == "interrupted"]
    if result.interrupted or signalled:
        # the counts are read from the disk: a trial stopped before its log began has none
        logged = sum(1 for _ in root.glob("*/trial-*/log.csv"))
        never = total - logged
        skipped = f"; {never} trial(s) not started" if never else ""
        err_console.print(f"interrupted: kept the {logged} trial logs written so far in {root}{skipped}")
        codes = [int((m.get("error") or {}).get("exit_code", 0)) for m in signalled]
        raise typer.Exit(interrupts.exit_code(max([c for c in codes if c > 128], default=130)))
    if failed:
        codes = [int((m.get("error") or {}).get("exit_code", 1)) for m in failed]
        raise typer.Exit(1 if 1 in codes else max(codes))


def _plan(loaded: Any, seed: int, show: bool) -> Plan:
    from commsnav.cli.commands_plan import plan_with_progress
    from commsnav.core.planner import plan_mission

    if show:
        return plan_with_progress(loaded, seed, None, None)
    return plan_mission(loaded, seed=seed)


def _run_all(jobs: list[TrialJob], workers: int, show: bool) -> PoolResult:
    """Run the jobs (in processes when workers > 1) with a progress bar."""
    columns = (TextColumn("simulating"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[info]}", markup=False))
    with Progress(*columns, console=err_console, transient=True, disable=not show) as bar:
        task = bar.add_task("trials", total=len(jobs), info="")
        return run_jobs(
            jobs, workers,
            on_start=lambda job: bar.update(task, info=f"{job.system} trial {job.trial}"),
            on_done=lambda meta: bar.advance(task),
        )
