"""Planner suite benchmark: plan every generated building, re-verify every plan.

    .venv/bin/python bench/plan_suite.py [--count 48] [--seed 0] [--time-limit S] [--only K ...]

Generates the suite (bench/maps/suite.py; each instance's witness formation confirmed by the
cvxpy oracle), plans each instance with the mission's default time limit (seed 0), re-verifies
every plan with the independent oracle of the tests (tests/plan_oracle.py: geometry every
``resolution`` metres, cvxpy routing at every checked formation), and prints one line per
instance, then the success rate, the median and 95th-percentile planning time and the median
SOCP solves and waypoints per plan, and the failures by class of map. levine-corner is planned in the same
process before and after as the baseline (a loaded machine shows in both).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "maps"))
sys.path.insert(0, str(ROOT / "tests"))

from plan_oracle import oracle_check  # noqa: E402
from suite import instance  # noqa: E402

from commsnav.core.errors import CommsnavError  # noqa: E402
from commsnav.core.mission.loader import load_mission  # noqa: E402
from commsnav.core.planner import plan_mission  # noqa: E402


def baseline() -> float:
    """Median planning time of levine-corner over seeds 0-2 (printed with each plan's size)."""
    mission = load_mission("levine-corner")
    times = []
    for seed in range(3):
        t0 = time.perf_counter()
        plan = plan_mission(mission, seed=seed)
        times.append(time.perf_counter() - t0)
        print(f"  levine-corner seed {seed}: {times[-1]:.2f} s, {len(plan.times)} waypoints, "
              f"{plan.statistics.routing_solves} SOCPs, {plan.times[-1]:.1f} s schedule")
    return float(np.median(times))


def main() -> None:
    """Run the suite and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=None)
    parser.add_argument("--only", type=int, nargs="*", default=None)
    parser.add_argument("--no-verify", action="store_true", help="skip the oracle re-check")
    args = parser.parse_args()
    before = baseline()
    print(f"levine-corner (baseline, median of 3): {before:.2f} s")
    times, solves, counts, ok, fails = [], [], [], 0, Counter()
    total = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in args.only if args.only is not None else range(args.count):
            inst, path, _ = instance(args.seed, k, Path(tmp))
            mission = load_mission(path)
            kind = ("patrol " if mission.spec.task.patrol else "") + "+".join(inst.kinds)
            total += 1
            t0 = time.perf_counter()
            try:
                plan = plan_mission(mission, seed=0, time_limit=args.time_limit)
            except CommsnavError as exc:
                dt = time.perf_counter() - t0
                fails[kind] += 1
                print(f"{inst.name:<8} FAIL {dt:6.2f} s {kind:<32} {str(exc)[:150]}")
                continue
            dt = time.perf_counter() - t0
            verdict = "skipped"
            if not args.no_verify:
                try:
                    oracle_check(mission, plan)
                    verdict = "verified"
                except AssertionError as exc:
                    fails[kind + " (oracle)"] += 1
                    print(f"{inst.name:<8} ORACLE REJECTS {kind}: {exc}")
                    continue
            ok += 1
            times.append(dt)
            solves.append(plan.statistics.routing_solves)
            counts.append(len(plan.times))
            print(f"{inst.name:<8} ok   {dt:6.2f} s {kind:<32} {len(mission.mobile)} mobile, "
                  f"{len(mission.spec.flows)} flows, {plan.statistics.routing_solves} SOCPs, "
                  f"{len(plan.times)} waypoints, "
                  f"{verdict}, deadline stages {plan.statistics.deadline_stages or '-'}")
    after = baseline()
    print(f"levine-corner (baseline again): {after:.2f} s")
    print(f"success {ok}/{total} = {100.0 * ok / max(total, 1):.1f}%")
    if times:
        print(f"planning time median {np.median(times):.2f} s, p95 {np.percentile(times, 95):.2f} s "
              f"(x{np.median(times) / before:.1f} and x{np.percentile(times, 95) / before:.1f} "
              f"levine-corner); SOCP solves per plan median {np.median(solves):.0f} "
              f"(total {sum(solves)}); waypoints per plan median {np.median(counts):.0f} "
              f"(total {sum(counts)})")
    for kind, n in fails.most_common():
        print(f"  failed: {kind} x{n}")


if __name__ == "__main__":
    main()
