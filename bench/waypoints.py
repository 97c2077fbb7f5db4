"""Waypoint generator benchmark: the paper's criterion (3.3) against the fixed step, one process.

    .venv/bin/python bench/waypoints.py [--missions levine-corner ...] [--steps 1 3 10] [--seed 0]

Plans every mission twice with the same seed, in the same process, side by side: once with
the generator of :mod:`commsnav.core.planner.waypoints` (farthest valid formation, at most
``planner.waypoint_step`` away), once with the fixed-step generator it replaced (the same
function with a motion check that accepts nothing: every path vertex a waypoint, a waypoint
every ``waypoint_step`` along each segment). The path before the waypoint stage is the same
in both (same seed; a plan whose stages hit a deadline is flagged). Prints the waypoints,
the waypoint stage's time and SOCP solves, the whole plan's time and SOCP solves, and the
schedule's duration for both, and the ratios.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from unittest import mock

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner import plan_mission
from commsnav.core.planner import waypoints as wp

ORIGINAL = wp.resample


def fixed_step(path, resolution, step, valid=None, keep=()):  # noqa: ANN001, ARG001
    """The fixed-step generator: the same candidates, no move across a path vertex."""
    return ORIGINAL(path, resolution, step, keep=keep)


def run(mission, seed: int) -> dict[str, float]:
    """Plan once; the waypoint stage's time and SOCPs from the progress reports."""
    marks: dict[str, tuple[float, int]] = {}

    def progress(p) -> None:  # noqa: ANN001
        marks.setdefault(p.stage, (p.elapsed, p.solves))
        if p.stage == "done":
            marks["done"] = (p.elapsed, p.solves)

    t0 = time.perf_counter()
    plan = plan_mission(mission, seed=seed, progress=progress)
    total = time.perf_counter() - t0
    start, done = marks.get("waypoints", marks["done"]), marks["done"]
    return {"W": len(plan.times), "stage_s": done[0] - start[0], "stage_socp": done[1] - start[1],
            "plan_s": total, "socp": plan.statistics.routing_solves, "schedule": plan.times[-1],
            "deadline": bool(plan.statistics.deadline_stages)}


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", nargs="*", default=["levine-corner", "levine-stall",
                                                          "lab-tee", "office-two-scouts",
                                                          "levine-patrol"])
    parser.add_argument("--steps", nargs="*", type=float, default=[1.0])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"{'mission':<18} {'step':>5}  {'W fixed':>7} {'W 3.3':>6}  {'stage s':>15}  "
          f"{'stage SOCPs':>11}  {'plan s':>13}  {'SOCPs':>11}  {'schedule s':>13}")
    for name in args.missions:
        base = load_mission(name)
        for step in args.steps:
            planner = base.spec.planner.model_copy(update={"waypoint_step": step})
            mission = replace(base, spec=base.spec.model_copy(update={"planner": planner}))
            with mock.patch.object(wp, "resample", fixed_step):
                old = run(mission, args.seed)
            new = run(mission, args.seed)
            flag = " (a stage hit its deadline)" if old["deadline"] or new["deadline"] else ""
            print(f"{name:<18} {step:5.1f}  {old['W']:7d} {new['W']:6d}  "
                  f"{old['stage_s']:6.2f} -> {new['stage_s']:5.2f}  "
                  f"{old['stage_socp']:4d} -> {new['stage_socp']:4d}  "
                  f"{old['plan_s']:5.2f} -> {new['plan_s']:5.2f}  "
                  f"{old['socp']:4d} -> {new['socp']:4d}  "
                  f"{old['schedule']:6.1f} -> {new['schedule']:6.1f}{flag}")


if __name__ == "__main__":
    main()
