"""Simulator benchmark: simulated seconds per wall-clock second, per system and team size.

    .venv/bin/python bench/simulate.py [--duration 60] [--sizes 5 10 20]

Runs on one core (one process). For levine-corner it runs each system for ``--duration``
simulated seconds (or until the goal) on the same plan and prints the speed-up over real
time; then the hybrid system on the open room of bench/plan.py with N robots in all.
Target: hybrid with 5 robots at least 50x faster than real time. Every row is measured in
the same process, one after the other, so the ratios compare like with like.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plan import open_mission  # noqa: E402

from commsnav.core.control.configs import WaypointSchedule  # noqa: E402
from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.planner import plan_mission  # noqa: E402
from commsnav.core.sim.runner import run_to_end, simulate  # noqa: E402
from commsnav.core.sim.systems import SYSTEMS, make_team  # noqa: E402


def speed(
    mission_ref: str | Path, system: str, duration: float, plan_seed: int = 0
) -> tuple[float, float, float]:
    """(simulated seconds, wall seconds, speed-up) of one run."""
    mission = load_mission(mission_ref)
    plan = plan_mission(mission, seed=plan_seed)
    wp = WaypointSchedule.from_plan(plan)
    team = make_team(system, mission, wp)  # type: ignore[arg-type]
    gen = simulate(mission, team, np.random.default_rng(0), duration)
    t0 = time.perf_counter()
    simulated = run_to_end(gen).duration
    wall = time.perf_counter() - t0
    return simulated, wall, simulated / wall


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20])
    args = parser.parse_args()

    print(f"## levine-corner, {args.duration:.0f} simulated s at most, one core")
    print(f"{'system':<12} {'simulated s':>12} {'wall s':>8} {'x real time':>12}")
    base = None
    for system in SYSTEMS:
        sim_s, wall, x = speed("levine-corner", system, args.duration)
        base = x if system == "hybrid" else base
        print(f"{system:<12} {sim_s:>12.1f} {wall:>8.2f} {x:>12.1f}")
    assert base is not None
    print(f"target: hybrid >= 50x real time: {'OK' if base >= 50 else 'MISSED'} ({base:.1f}x)")

    print(f"\n## hybrid on an open 40 m x 12 m room, N robots in all ({args.duration:.0f} s)")
    print(f"{'N':>3} {'x real time':>12} {'vs N=5':>8}")
    first = None
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            path = open_mission(Path(tmp), n - 1)  # n - 1 mobile robots + the access point
            _, _, x = speed(path, "hybrid", args.duration)
            first = x if first is None else first
            print(f"{n:>3} {x:>12.1f} {x / first:>8.2f}")


if __name__ == "__main__":
    main()
