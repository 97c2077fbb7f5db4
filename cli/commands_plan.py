"""``commsnav plan``: run the global planner and write plan.json."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import Plan, plan_mission
from commsnav.core.planner import Progress as PlanProgress
from commsnav.runlog import safewrite

MissionArg = Annotated[
    str, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]
_STAGES = {
    "start": "checking the start formation",
    "charts": "building free-space charts",
    "goal": "searching goal formations",
    "placement": "placing the support robots' stations",
    "rrt": "planning (OMPL)",
    "shortcut": "shortcutting",
    "waypoints": "waypoints and routing",
    "done": "done",
}


def register(app: typer.Typer) -> None:
    """Add the plan command to the app."""
    app.command("plan")(plan)


def plan(
    mission: MissionArg,
    output: Annotated[Path, typer.Option("-o", "--output", parser=common.output_path,
                     help="Plan file to write.")] = Path(
        "plan.json"
    ),
    seed: Annotated[int, typer.Option("--seed", min=0, max=common.SEED_MAX,
                                      help="Planner seed. The same mission and seed "
                                      "give the same plan whenever no stage stopped on its "
                                      "deadline (statistics.deadline_stages is empty).")] = 0,
    time_limit: Annotated[
        float | None,
        typer.Option("--time-limit", min=0.01, max=86400.0, callback=common.check_finite,
                     help="Seconds for the whole plan, "
                     "at most a day (default: the mission's planner.time_limit)."),
    ] = None,
    algorithm: Annotated[
        Literal["rrtconnect", "rrtstar"] | None,
        typer.Option("--algorithm", help="Override the mission's planner.algorithm."),
    ] = None,
    plot: Annotated[
        Path | None, typer.Option("--plot", parser=common.output_path,
                     help="Also draw the plan to this PNG.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON summary on stdout, no progress.")
    ] = False,
) -> None:
    """Plan a mission: RRT over the team's formations with robust routing at every step.

    Writes timed waypoints with the routing (alpha, slack) at each to the plan file (see
    docs/plan-format.md). Exits 2 on a bad mission, 3 when a goal cannot be reached (naming
    robot and goal), when the start or every goal formation cannot carry the flows (naming
    flow, robot, shortfall and the best slack found) or when no plan is found in time (saying
    how far the search got and what to try). Same seed, same plan: a stage that stops on its
    deadline (a short --time-limit, planner.simplify_time) depends on the machine's speed,
    so the plan is reproducible from its seed exactly when statistics.deadline_stages is
    empty. Ctrl-C stops planning within a second.
    """
    for target in (output, plot):
        if target is not None:
            safewrite.check_target(target)  # before planning, not after
    started = time.monotonic()  # the time limit covers loading (building the map) too
    loaded = load_mission(mission)
    common.refuse_overlap({"-o": output, "--plot": plot}, {"mission file": Path(loaded.source)})
    if as_json:
        result = plan_mission(loaded, seed=seed, time_limit=time_limit, algorithm=algorithm,
                              started=started)
    else:
        result = plan_with_progress(loaded, seed, time_limit, algorithm, started)
    common.write_text(output, json.dumps(result.to_dict(), indent=1) + "\n")
    if plot is not None:
        from commsnav.cli.plot_plan import plot_plan

        plot_plan(loaded, result, plot)
    info = summary(result, output, plot)
    if as_json:
        common.print_json(info)
    else:
        _print_summary(info)


def plan_with_progress(loaded: Any, seed: int, time_limit: float | None,
                       algorithm: str | None, started: float | None = None) -> Plan:
    """Plan a mission with a transient progress bar on stderr (used by plan, simulate, deploy)."""
    columns = (TextColumn("{task.description}", markup=False), BarColumn(), TimeElapsedColumn(),
               TextColumn("{task.fields[info]}", markup=False))
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task("planning", total=1.0, info="")

        def show(p: PlanProgress) -> None:
            bar.update(task, description=_STAGES.get(p.stage, p.stage),
                       completed=min(p.elapsed / p.time_limit, 1.0),
                       info=f"{p.formations} formations, {p.solves} SOCPs")

        return plan_mission(loaded, seed=seed, time_limit=time_limit, algorithm=algorithm,
                            progress=show, started=started)


def summary(result: Plan, output: Path, plot: Path | None) -> dict[str, Any]:
    """What the command reports, as plain data."""
    forms = result.formations_array()
    travelled = np.linalg.norm(np.diff(forms, axis=0), axis=-1).sum(axis=0)
    return {
        "plan": str(output),
        "plot": str(plot) if plot is not None else None,
        "mission": result.mission.name,
        "digest": result.mission.digest,
        "seed": result.planner.seed,
        "algorithm": result.planner.algorithm,
        "waypoints": len(result.times),
        "duration": result.times[-1],
        "min_slack": min(result.slack),
        "final_slack": result.slack[-1],
        "distance": {rid: float(d) for rid, d in zip(result.ids, travelled, strict=True)},
        "final": {rid: list(p) for rid, p in zip(result.ids, forms[-1].tolist(), strict=True)},
        "statistics": result.statistics.model_dump(),
        "patrol": result.patrol.model_dump(exclude={"legs"}) if result.patrol else None,
    }


def _print_summary(info: dict[str, Any]) -> None:
    s = info["statistics"]
    console.print(common.styled(
        (str(info["mission"]), "bold"), f": planned {info['waypoints']} waypoints, "
        f"{info['duration']:.1f} s of motion, in {s['planning_time']:.2f} s "
        f"({info['algorithm']}, seed {info['seed']})"
    ))
    robots = Table(title="robots", title_justify="left")
    for col in ("id", "distance (m)", "final position"):
        robots.add_column(col, justify="right" if col != "id" else "left")
    for rid, dist in info["distance"].items():
        x, y = info["final"][rid]
        robots.add_row(rid, f"{dist:.2f}", f"({x:.2f}, {y:.2f})")
    console.print(robots)
    table = Table(title="planning", title_justify="left")
    table.add_column("")
    table.add_column("value", justify="right")
    rows = [
        ("time: charts / goal / rrt / shortcut (s)",
         f"{s['chart_time']:.2f} / {s['goal_time']:.2f} / {s['rrt_time']:.2f} / "
         f"{s['simplify_time']:.2f}"),
        ("routing slack: goal search / min over waypoints",
         f"{s['goal_slack']:.3f} / {info['min_slack']:.3f}"),
        ("formations checked", str(s["formations_checked"])),
        ("motions checked", str(s["motions_checked"])),
        ("routing checks / SOCP solves", f"{s['routing_checks']} / {s['routing_solves']}"),
        ("cheap rejections / acceptances", f"{s['cheap_rejections']} / {s['cheap_acceptances']}"),
        ("path length, all robots (m)", f"{s['raw_path_length']:.1f} -> {s['path_length']:.1f}"),
        ("stages stopped on their deadline", ", ".join(s["deadline_stages"]) or "none"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    if info["patrol"]:
        console.print(patrol_line(info["patrol"]))
    console.print(f"wrote {info['plan']}" + (f" and {info['plot']}" if info["plot"] else ""))


def patrol_line(patrol: dict[str, Any]) -> str:
    """One paragraph on a patrol plan's stations (``summary()['patrol']``)."""
    groups = patrol["stations"]
    kind = "fixed stations" if patrol["fixed"] else f"{len(groups)} station sets (moved between legs)"
    lines = [f"patrol: {patrol['laps']} laps of {patrol['lap_length']:.1f} m "
             f"({' '.join(patrol['sequence'])}) by {patrol['robot']}; {kind}, placed in "
             f"{patrol['placement_time']:.2f} s ({patrol['candidates']} candidates, checked at "
             f"{patrol['samples']} route samples)"]
    for g in groups:
        where = ", ".join(f"{rid} ({x:.2f}, {y:.2f})"
                          for rid, (x, y) in zip(patrol["support"], g["positions"], strict=True))
        legs = ",".join(str(j) for j in g["legs"])
        lines.append(f"  legs {legs}: {where}; travel {g['travel']:.1f} m, lowest slack "
                     f"{g['slack']:.3f}")
    return "\n".join(lines)
