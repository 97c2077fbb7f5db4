"""Patrol benchmark (paper section 5): placement and planning time, and simulation speed.

    .venv/bin/python bench/patrol.py [--seeds 5] [--mission levine-patrol] [--laps 20]

Plans the patrol with seeds 0..S-1 and prints the median (and range) of the placement time
(``patrol.placement_time``) and of the whole planning time, with the stations found; then
runs the hybrid system on the seed-0 plan for every lap (``--laps`` overrides the mission's)
and prints simulated seconds per wall-clock second, laps done and the rate summary.
``--mission bench/maps/office-ring.yaml`` is the office floor of issue 12.5 (three rooms off
a ring corridor, three supports), which no fixed placement serves: its lap is served in runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.mission.loader import load_mission, resolve_mission
from commsnav.core.mission.task import resolve_task, start_progress, update_progress
from commsnav.core.patrol_metrics import below_summary, time_below_near
from commsnav.core.planner import plan_mission
from commsnav.core.sim.runner import run_to_end, simulate
from commsnav.core.sim.systems import make_team


def with_laps(ref: str, laps: int | None, root: Path) -> Path:
    """The mission file, with its laps replaced when asked."""
    path = Path(resolve_mission(ref))
    if laps is None:
        return path
    data = yaml.safe_load(path.read_text())
    data["map"] = str((path.parent / data["map"]).resolve())
    data["task"]["patrol"]["laps"] = laps
    out = root / path.name
    out.write_text(yaml.safe_dump(data))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--mission", default="levine-patrol")
    parser.add_argument("--laps", type=int, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        mission = load_mission(with_laps(args.mission, args.laps, Path(tmp)))
        placement, planning, plans = [], [], []
        for seed in range(args.seeds):
            plan = plan_mission(mission, seed=seed)
            assert plan.patrol is not None
            placement.append(plan.patrol.placement_time)
            planning.append(plan.statistics.planning_time)
            plans.append(plan)
        patrol = plans[0].patrol
        assert patrol is not None
        print(f"{mission.name}: {patrol.laps} laps of {patrol.lap_length:.1f} m, "
              f"{len(plans[0].times)} waypoints, {patrol.samples} route samples, "
              f"{patrol.candidates} candidate stations")
        for name, values in (("placement", placement), ("planning (all stages)", planning)):
            print(f"  {name:22s} median {np.median(values):6.2f} s over {args.seeds} seeds "
                  f"(min {min(values):.2f}, max {max(values):.2f})")
        for group in patrol.stations:
            where = ", ".join(f"{rid} ({x:.2f}, {y:.2f})"
                              for rid, (x, y) in zip(patrol.support, group.positions, strict=True))
            span = "fixed" if patrol.fixed else (f"lap {group.start:.1f}-{group.end or 0:.1f} m, "
                                                 f"legs {group.legs}")
            print(f"  stations ({span}): {where}; lowest slack {group.slack:.3f}, "
                  f"travel {group.travel:.1f} m")
        for group in patrol.approach:
            print(f"  approach stations ({group.start:.1f}-{group.end or 0:.1f} m): "
                  + ", ".join(f"{rid} ({x:.2f}, {y:.2f})" for rid, (x, y) in
                              zip(patrol.support, group.positions, strict=True)))
        wp = WaypointSchedule.from_plan(plans[0])
        team = make_team("hybrid", mission, wp)
        task = resolve_task(mission)
        progress = start_progress(task)
        t, rate, xy = [], [], []
        laps = [progress]

        def record(tick) -> None:  # noqa: ANN001
            laps[0] = update_progress(task, laps[0], tick.t, tick.positions)
            t.append(tick.t)
            rate.append(tick.rates[0])
            xy.append(tick.positions[task.robots[0]])

        start = time.perf_counter()
        outcome = run_to_end(simulate(mission, team, np.random.default_rng(0)), record)
        progress = laps[0]
        wall = time.perf_counter() - start
        (flow,) = outcome.flows[:1]
        print(f"hybrid: {outcome.duration:.0f} simulated s in {wall:.1f} s wall = "
              f"{outcome.duration / wall:.1f} simulated s per wall s; laps done "
              f"{progress.laps_done}/{task.laps}, task done {outcome.task_done}, "
              f"collisions {outcome.collisions}")
        below = time_below_near(np.array(t), np.array(rate), flow.a_min,
                                mission.spec.simulation.window, np.array(xy), task.goals,
                                task.names)
        print(f"  {flow.flow}: mean rate {flow.mean_rate:.3f}, min {flow.min_rate:.3f}, above "
              f"a_min {100 * flow.fraction_above:.1f}% of the time; "
              f"{below_summary(below, 1.0 - flow.fraction_above)}")


if __name__ == "__main__":
    main()
