"""Simulator benchmark: simulated seconds per wall-clock second, new world against the old one.

    .venv/bin/python bench/simulate.py [--duration 60] [--repeats 3] [--sizes 5 10 20]

Runs on one core (one process). For levine-corner it runs each system for ``--duration``
simulated seconds (or until the goal) on the same plan, in the default world (the shared
medium, control traffic on it, the trial's mismatch) and in the old one
(``commsnav.core.mission.variants.old_world``: the ideal network, free control, no mismatch),
``--repeats`` times interleaved, and prints the median speed-up over real time of each and
their ratio (``--clock cpu`` divides by the process's CPU time instead of the wall clock,
which a loaded machine disturbs less). Targets: the new world costs at most 2x the old one,
and hybrid on levine-corner stays at or above 40x real time. Then the hybrid system in both
worlds on the open room of bench/plan.py with N robots in all. Every row is measured in the
same process, the old and new runs alternating, so the ratios compare like with like on a
loaded machine. Last, the hybrid on levine-corner in the default world with the medium of the
``main`` branch (the slotted one, loaded from git by ``bench/old_medium.py``) against this
tree's event-driven medium, with the events the new one handled per simulated second (the
cost of its finer timing). Target: the new medium at no less than the old one's speed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from old_medium import old_medium  # noqa: E402
from plan import open_mission  # noqa: E402

from commsnav.core.control.configs import WaypointSchedule  # noqa: E402
from commsnav.core.mission import Mission  # noqa: E402
from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.mission.variants import old_world  # noqa: E402
from commsnav.core.planner import plan_mission  # noqa: E402
from commsnav.core.sim import runner  # noqa: E402
from commsnav.core.sim.runner import run_to_end, simulate  # noqa: E402
from commsnav.core.sim.systems import SYSTEMS, make_team  # noqa: E402

CLOCK = {"wall": time.perf_counter, "cpu": time.process_time}


def speed(mission: Mission, wp: WaypointSchedule, system: str, duration: float, clock: str) -> float:
    """Simulated seconds per second of the clock (wall, or this process's CPU time) of one run."""
    team = make_team(system, mission, wp)  # type: ignore[arg-type]
    gen = simulate(mission, team, np.random.default_rng(0), duration)
    now = CLOCK[clock]
    t0 = now()
    simulated = run_to_end(gen).duration
    return simulated / (now() - t0)


def compare(mission: Mission, wp: WaypointSchedule, system: str, duration: float, repeats: int,
            clock: str) -> tuple[float, float]:
    """Median speed-ups (old world, new world), runs alternating."""
    old, new = old_world(mission), mission
    xs_old, xs_new = [], []
    for _ in range(repeats):
        xs_old.append(speed(old, wp, system, duration, clock))
        xs_new.append(speed(new, wp, system, duration, clock))
    return statistics.median(xs_old), statistics.median(xs_new)


def medium_speed(mission: Mission, wp: WaypointSchedule, duration: float, clock: str) -> tuple[float, float]:
    """Speed-up over real time of the hybrid, and the medium's events per simulated second."""
    from commsnav.core.sim import transport

    made: list[Any] = []
    build = transport.build_network

    def keep(*args: Any, **kwargs: Any) -> Any:
        medium, carrier = build(*args, **kwargs)
        made.append(medium)
        return medium, carrier

    transport.build_network = keep  # type: ignore[assignment]
    runner.build_network = keep  # type: ignore[attr-defined]
    try:
        team = make_team("hybrid", mission, wp)
        gen = simulate(mission, team, np.random.default_rng(0), duration)
        now = CLOCK[clock]
        t0 = now()
        simulated = run_to_end(gen).duration
        x = simulated / (now() - t0)
    finally:
        transport.build_network = build  # type: ignore[assignment]
        runner.build_network = build  # type: ignore[attr-defined]
    events = getattr(made[0], "events", 0) if made else 0
    return x, events / simulated


def compare_media(mission: Mission, wp: WaypointSchedule, duration: float, repeats: int,
                  clock: str) -> tuple[float, float, float]:
    """Median speed-ups (main's medium, this medium) and this medium's events per second."""
    xs_old, xs_new, rates = [], [], []
    for _ in range(repeats):
        with old_medium():
            xs_old.append(medium_speed(mission, wp, duration, clock)[0])
        x, rate = medium_speed(mission, wp, duration, clock)
        xs_new.append(x)
        rates.append(rate)
    return statistics.median(xs_old), statistics.median(xs_new), statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20])
    parser.add_argument("--clock", choices=sorted(CLOCK), default="wall",
                        help="wall: simulated s per wall s; cpu: per s of this process's CPU time "
                             "(steadier on a loaded machine)")
    args = parser.parse_args()

    corner = load_mission("levine-corner")
    wp = WaypointSchedule.from_plan(plan_mission(corner, seed=0))
    print(f"## levine-corner, {args.duration:.0f} simulated s at most, one core, median of {args.repeats}, "
          f"{args.clock} clock")
    print(f"{'system':<12} {'old x real':>11} {'new x real':>11} {'cost new/old':>13}")
    hybrid = (0.0, 0.0)
    for system in SYSTEMS:
        x_old, x_new = compare(corner, wp, system, args.duration, args.repeats, args.clock)
        hybrid = (x_old, x_new) if system == "hybrid" else hybrid
        print(f"{system:<12} {x_old:>11.1f} {x_new:>11.1f} {x_old / x_new:>13.2f}")
    x_old, x_new = hybrid
    ok_cost, ok_speed = x_old / x_new <= 2.0, x_new >= 40.0
    print(f"target: new world costs <= 2x the old: {'OK' if ok_cost else 'MISSED'} ({x_old / x_new:.2f}x); "
          f"hybrid >= 40x real time: {'OK' if ok_speed else 'MISSED'} ({x_new:.1f}x; on a loaded machine "
          f"read it with the old world's {x_old:.1f}x, ~50x unloaded)")

    print(f"\n## hybrid on an open 40 m x 12 m room, N robots in all ({args.duration:.0f} s)")
    print(f"{'N':>3} {'old x real':>11} {'new x real':>11} {'cost new/old':>13}")
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            room = load_mission(open_mission(Path(tmp), n - 1))  # n - 1 mobile robots + the access point
            room_wp = WaypointSchedule.from_plan(plan_mission(room, seed=0))
            x_old, x_new = compare(room, room_wp, "hybrid", args.duration, args.repeats, args.clock)
            print(f"{n:>3} {x_old:>11.1f} {x_new:>11.1f} {x_old / x_new:>13.2f}")

    print(f"\n## hybrid on levine-corner, default world: main's slotted medium against this one "
          f"({args.duration:.0f} s)")
    x_old, x_new, rate = compare_media(corner, wp, args.duration, args.repeats, args.clock)
    print(f"{'old medium x real':>18} {'new medium x real':>18} {'new/old speed':>14} "
          f"{'events per sim s':>17}")
    print(f"{x_old:>18.1f} {x_new:>18.1f} {x_new / x_old:>14.2f} {rate:>17.0f}")
    verdict = "OK" if x_new >= x_old else "MISSED"
    print(f"target: the new medium at no less than the old one's speed: {verdict}")


if __name__ == "__main__":
    main()
