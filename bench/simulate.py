"""Simulator benchmark: simulated seconds per CPU second, this code beside an older revision.

    .venv/bin/python bench/simulate.py [--old main] [--duration 40] [--repeats 3] [--sizes 5 20]

The older revision (``--old``, default ``main``) is checked out into a temporary ``git
worktree`` and run through a tree of links that maps its folders onto ``commsnav.*`` (as
.ci/mypy does), so both run the same benchmark function on the same plan, each in its own
process on one core; runs alternate old, new, old, new so that a loaded machine slows both
alike. Speed is simulated seconds per second of the process's CPU time (``time.process_time``),
which a loaded machine disturbs less than the wall clock (every process runs one trial, on
one core).

Rows: each system on levine-corner for ``--duration`` simulated seconds (or until the goal),
in the default world (the shared medium, control traffic on it), and the hybrid system on the
open room of bench/plan.py with N robots in all. Beside the speeds, where this run's CPU goes
in the new code: the team's controller round (every robot's controller step, the coordinator),
the radio medium and transport (``advance``, ``collect``, ``send``) and the rest (true channel,
bodies, world, events, logging). Targets: hybrid on levine-corner >= 100x real time, 20 robots
>= 25x, centralized and distributed no slower than the hybrid.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FOLDERS = ("core", "cli", "drivers", "runlog", "deploy", "missions", "maps")


def measure(case: dict[str, Any]) -> dict[str, float]:
    """One trial of a case in this process: speed and the CPU shares of team and medium."""
    from commsnav.core.control.configs import WaypointSchedule
    from commsnav.core.mission.loader import load_mission
    from commsnav.core.sim import runner
    from commsnav.core.sim.systems import make_team

    mission = load_mission(case["mission"])
    data = np.load(case["schedule"])
    wp = WaypointSchedule(data["times"], data["formations"], data["alphas"])
    spent = {"team": 0.0, "medium": 0.0}

    def timed(fn: Any, key: str) -> Any:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.process_time() - t0
        return wrapper

    build = runner.build_network

    def build_timed(*args: Any, **kwargs: Any) -> Any:
        medium, transport = build(*args, **kwargs)
        medium.advance = timed(medium.advance, "medium")
        transport.collect = timed(transport.collect, "medium")
        transport.send = timed(transport.send, "medium")
        return medium, transport

    runner.build_network = build_timed
    team = make_team(case["system"], mission, wp)
    team.round = timed(team.round, "team")  # type: ignore[method-assign]
    gen = runner.simulate(mission, team, np.random.default_rng(0), case["duration"])
    t0 = time.process_time()
    simulated = runner.run_to_end(gen).duration
    cpu = time.process_time() - t0
    return {"speed": simulated / cpu, "team": spent["team"] / cpu, "medium": spent["medium"] / cpu}


def link_tree(source: Path, into: Path) -> Path:
    """A directory whose ``commsnav`` package is ``source``'s folders (put it first on sys.path)."""
    pkg = into / "commsnav"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    for name in FOLDERS:
        if (source / name).is_dir():
            (pkg / name).symlink_to(source / name)
    return into


def run_case(case: dict[str, Any], path: Path | None) -> dict[str, float]:
    """:func:`measure` in a fresh process on this code (``path`` None) or on a link tree."""
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = str(path)
    code = (f"import sys, json; sys.path.insert(1, {str(HERE)!r}); import simulate; "
            f"print(json.dumps(simulate.measure(json.loads(sys.argv[1]))))")
    out = subprocess.run([sys.executable, "-c", code, json.dumps(case)], env=env, capture_output=True,
                         text=True, cwd=tempfile.gettempdir())
    if out.returncode != 0:
        raise SystemExit(f"{case} failed ({'old' if path else 'new'} code):\n{out.stderr[-3000:]}")
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def schedule_file(mission: str, into: Path) -> Path:
    """The plan of a mission (this code's planner, seed 0) as the arrays both codes read."""
    from commsnav.core.control.configs import WaypointSchedule
    from commsnav.core.mission.loader import load_mission
    from commsnav.core.planner import plan_mission

    wp = WaypointSchedule.from_plan(plan_mission(load_mission(mission), seed=0))
    path = into / f"{Path(mission).stem}-schedule.npz"
    np.savez(path, times=wp.times, formations=wp.formations, alphas=wp.alphas)
    return path


def compare(case: dict[str, Any], old: Path, repeats: int) -> tuple[dict[str, float], dict[str, float]]:
    """Median results (old code, new code) over alternating runs."""
    olds, news = [], []
    for _ in range(repeats):
        olds.append(run_case(case, old))
        news.append(run_case(case, None))

    def median(rows: list[dict[str, float]]) -> dict[str, float]:
        return {k: statistics.median(r[k] for r in rows) for k in rows[0]}

    return median(olds), median(news)


def row(label: str, old: dict[str, float], new: dict[str, float]) -> str:
    rest = 1.0 - new["team"] - new["medium"]
    return (f"{label:<14} {old['speed']:>8.1f} {new['speed']:>8.1f} {new['speed'] / old['speed']:>7.2f}x "
            f"{old['team']:>8.0%} {new['team']:>8.0%} {new['medium']:>8.0%} {rest:>6.0%}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--old", default="main", help="git revision to compare with (default main)")
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 20])
    args = parser.parse_args()

    sys.path.insert(0, str(HERE))
    from plan import open_mission

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        worktree = tmp / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(worktree), args.old],
                       check=True)
        try:
            old = link_tree(worktree, tmp / "old-tree")
            rev = subprocess.run(["git", "-C", str(worktree), "rev-parse", "--short", "HEAD"],
                                 capture_output=True, text=True, check=True).stdout.strip()
            head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                  capture_output=True, text=True, check=True).stdout.strip()
            load = os.getloadavg()
            print(f"## old = {args.old} ({rev}), new = this tree ({head}); CPU clock, one process per "
                  f"trial, median of {args.repeats}; load average {load[0]:.1f} on {os.cpu_count()} cores")
            header = (f"{'case':<14} {'old x':>8} {'new x':>8} {'speedup':>8} {'old team':>8} "
                      f"{'new team':>8} {'medium':>8} {'rest':>6}")
            print(f"\n### levine-corner, {args.duration:.0f} simulated s at most (x: simulated s per CPU s; "
                  f"team/medium/rest: shares of the CPU)")
            print(header)
            corner = schedule_file("levine-corner", tmp)
            speeds = {}
            for system in ("hybrid", "centralized", "distributed"):
                case = {"mission": "levine-corner", "schedule": str(corner), "system": system,
                        "duration": args.duration}
                o, n = compare(case, old, args.repeats)
                speeds[system] = n["speed"]
                print(row(system, o, n), flush=True)
            print(f"\n### hybrid, open 40 m x 12 m room, N robots in all ({args.duration:.0f} s)")
            print(header)
            big = {}
            for n_robots in args.sizes:
                room = open_mission(tmp, n_robots - 1)  # n - 1 mobile robots + the access point
                case = {"mission": str(room), "schedule": str(schedule_file(str(room), tmp)),
                        "system": "hybrid", "duration": args.duration}
                o, n = compare(case, old, args.repeats)
                big[n_robots] = n["speed"]
                print(row(f"N = {n_robots}", o, n), flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(worktree)],
                           check=False)
    hybrid = speeds["hybrid"]
    print(f"\ntargets: hybrid levine-corner >= 100x: {'OK' if hybrid >= 100 else 'MISSED'} ({hybrid:.1f}x); "
          + (f"20 robots >= 25x: {'OK' if big[20] >= 25 else 'MISSED'} ({big[20]:.1f}x); "
             if 20 in big else "")
          + "centralized, distributed no slower than hybrid: "
          + ("OK" if min(speeds["centralized"], speeds["distributed"]) >= hybrid else "MISSED"))


if __name__ == "__main__":
    main()
