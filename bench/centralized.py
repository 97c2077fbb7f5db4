"""What the centralized coordinator's re-solve costs: its routing options side by side.

    .venv/bin/python bench/centralized.py [--mission levine-corner] [--repeats 3] [--clock cpu]

Runs the centralized system on one plan (seed 0) with each ``centralized.routing``
(``planned`` is the coordinator without a re-solve, as it was before issue 11), the options
alternating ``--repeats`` times in this one process, and prints per option the median CPU (or
wall) seconds of a trial, the SOCP re-solves, the cost per re-solve and the ratio to
``planned``, with the trial's delivered rate beside it (the same seed: one world). Also with
``simulation.ideal_control: true`` (the coordinator's messages off the medium). The ratios
compare like with like on a loaded machine; the absolute seconds do not.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.variants import with_centralized, with_world
from commsnav.core.planner import plan_mission
from commsnav.core.sim.runner import run_to_end, simulate
from commsnav.core.sim.systems import CentralizedTeam, make_team

OPTIONS = ("planned", "slack_at_sources", "slack_everywhere")
CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}


def trial(mission: Mission, wp: WaypointSchedule, clock: str) -> tuple[float, int, float, float]:
    """One trial: (seconds of the clock, re-solves, mean delivered rate, simulated seconds)."""
    team = make_team("centralized", mission, wp)
    assert isinstance(team, CentralizedTeam)
    now = CLOCK[clock]
    t0 = now()
    out = run_to_end(simulate(mission, team, np.random.default_rng(0)))
    return now() - t0, int(team.coordinator.solves), out.flows[0].mean_rate, out.duration


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--mission", default="levine-corner")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--clock", choices=sorted(CLOCK), default="cpu")
    args = parser.parse_args()
    base = load_mission(args.mission)
    wp = WaypointSchedule.from_plan(plan_mission(base, seed=0))
    for ideal in (False, True):
        world = with_world(base, ideal_control=True) if ideal else base
        missions = {o: with_centralized(world, routing=o) for o in OPTIONS}
        runs: dict[str, list[tuple[float, int, float, float]]] = {o: [] for o in OPTIONS}
        for _ in range(args.repeats):
            for o in OPTIONS:
                runs[o].append(trial(missions[o], wp, args.clock))
        print(f"## {args.mission}, centralized, ideal_control={ideal}, median of {args.repeats}, "
              f"{args.clock} clock")
        print(f"{'routing':<17} {'s/trial':>8} {'solves':>7} {'ms/solve':>9} {'x planned':>10} "
              f"{'sim s':>6} {'mean rate':>10}")
        ref = statistics.median(r[0] for r in runs["planned"])
        for o in OPTIONS:
            sec = statistics.median(r[0] for r in runs[o])
            _, solves, rate, sim = runs[o][0]
            per = (sec - ref) / solves * 1e3 if solves else 0.0
            print(f"{o:<17} {sec:>8.2f} {solves:>7} {per:>9.2f} {sec / ref:>10.2f} {sim:>6.1f} {rate:>10.3f}")


if __name__ == "__main__":
    main()
