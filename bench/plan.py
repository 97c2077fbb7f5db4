"""Planner benchmark: time and routing solves, bundled missions and an open map of N robots.

    .venv/bin/python bench/plan.py [--seeds 5] [--sizes 3 5 8 12 20]

For every bundled goal mission and for an open 40 m x 12 m room with N mobile robots (one
sensing robot, N - 1 support robots in a block 1.5 m apart beside the access point, goal
34 m away) it plans with seeds 0..S-1 and prints the median planning time (goal-formation
search included),
the median number of SOCP solves and routing checks, and the growth exponent b of
time ~ N^b fitted on the open-map medians. Target: levine-corner median <= 2 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from commsnav.core.errors import CommsnavError
from commsnav.core.mission.loader import bundled_missions, load_mission
from commsnav.core.planner import plan_mission


def open_mission(root: Path, n_mobile: int) -> Path:
    """An open room with an access point, one sensing robot and n_mobile - 1 relays."""
    (root / "room.yaml").write_text(yaml.safe_dump(
        {"name": "room", "free": [[0.0, 0.0, 40.0, 12.0]], "locations": {"goal": [36.0, 6.0]}}))
    robots = [{"id": "ap", "role": "access_point", "start": [1.0, 6.0]},
              {"id": "sensing", "role": "sensing", "start": [2.5, 6.0]}]
    for k in range(1, n_mobile):  # 1.5 m apart: a robot fits between two others
        col, row = divmod(k - 1, 7)
        robots.append({"id": f"relay{k}", "role": "support",
                       "start": [4.0 + 1.5 * col, 1.5 + 1.5 * row]})
    path = root / f"open-{n_mobile}.yaml"
    path.write_text(yaml.safe_dump({
        "name": f"open-{n_mobile}", "map": "room.yaml", "robots": robots,
        "flows": [{"source": "sensing", "destination": "ap", "a_min": 0.5, "confidence": 0.8}],
        "task": {"goals": [{"robot": "sensing", "at": "goal", "tolerance": 0.5}]},
        "channel": {"model": "fink", "l0_dbm": -43.0, "variance": "saturating"},
        "planner": {"time_limit": 60.0},
    }, sort_keys=False))
    return path


def run(mission_ref: str | Path, seeds: int) -> dict[str, float]:
    """Median time, solves and checks over the seeds; failures counted."""
    mission = load_mission(mission_ref)
    times, solves, checks, fails = [], [], [], 0
    for seed in range(seeds):
        t0 = time.perf_counter()
        try:
            plan = plan_mission(mission, seed=seed)
        except CommsnavError:
            fails += 1
            continue
        times.append(time.perf_counter() - t0)
        solves.append(plan.statistics.routing_solves)
        checks.append(plan.statistics.routing_checks)

    def med(x: list[float]) -> float:
        return float(np.median(x)) if x else float("nan")

    return {"time": med(times), "solves": med(solves), "checks": med(checks),
            "fails": fails, "mobile": len(mission.mobile)}


def main() -> None:
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 5, 8, 12, 20])
    args = parser.parse_args()
    print(f"{'mission':<16} {'mobile':>6} {'median s':>9} {'SOCPs':>7} {'checks':>7} {'fails':>5}")
    for name in bundled_missions():
        if load_mission(name).spec.task.goals is None:
            print(f"{name:<16} (patrol task: placed, not planned)")
            continue
        r = run(name, args.seeds)
        print(f"{name:<16} {r['mobile']:>6} {r['time']:>9.2f} {r['solves']:>7.0f} "
              f"{r['checks']:>7.0f} {r['fails']:>5}")
    sizes, medians = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            r = run(open_mission(Path(tmp), n), args.seeds)
            print(f"{'open-' + str(n):<16} {n:>6} {r['time']:>9.2f} {r['solves']:>7.0f} "
                  f"{r['checks']:>7.0f} {r['fails']:>5}")
            if np.isfinite(r["time"]):
                sizes.append(n)
                medians.append(r["time"])
    if len(sizes) >= 2:
        slope = np.polyfit(np.log(sizes), np.log(medians), 1)[0]
        print(f"growth exponent (open map): time ~ N^{slope:.2f}")


if __name__ == "__main__":
    main()
