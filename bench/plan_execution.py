"""How the hybrid inner loop follows the planner's plans: lag, task time, robots passing.

    .venv/bin/python bench/plan_execution.py [--count 48] [--seed 0] [--only K ...]

For every goal instance of the generated suite (bench/maps/suite.py; patrols are skipped:
their laps make long runs) and the bundled goal missions it plans (seed 0), counts in the
plan the *close passes* (pairs of mobile robots whose order along the line joining them
flips while they are within ``CLOSE`` metres, i.e. one gets round the other) and the
closest approach of two robots, then simulates the hybrid system once (simulation seed 0)
and prints the plan's duration, the time the task took (inf: not done within the
mission's duration), and the largest lag of a robot
behind its timed plan position (metres). The last lines split the instances by whether
their plan has a close pass and compare the median ratio of task time to plan duration and
the median largest lag of the two groups. For every run it also gives the mean commanded
speed (share of the maximum) of the robots while their plan has them moving, near another
robot (within ``CLOSE``) and apart: what passing costs the inner loop.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench" / "maps"))

from suite import instance  # noqa: E402

from commsnav.core.control.configs import WaypointSchedule  # noqa: E402
from commsnav.core.errors import CommsnavError  # noqa: E402
from commsnav.core.mission.loader import bundled_missions, load_mission  # noqa: E402
from commsnav.core.planner import Plan, plan_mission  # noqa: E402
from commsnav.core.sim.runner import run_to_end, simulate  # noqa: E402
from commsnav.core.sim.systems import make_team  # noqa: E402

CLOSE = 1.2  # m; two robots nearer than this are close (corridors are 1.8-2.4 m wide)


def close_passes(plan: Plan, mobile: tuple[int, ...]) -> tuple[int, float]:
    """Close passes in a plan and the closest approach of two robots (one of them mobile).

    A pass of robots i and j: between two waypoints at which both are within CLOSE of each
    other, the component of x_i - x_j along the direction of motion of the faster one
    changes sign (one robot gets round the other). Waypoints are 1 m apart at most; each
    motion is also sampled at 10 points.
    """
    f = plan.formations_array()
    t = np.linspace(0.1, 1.0, 10)[:, None, None]
    dense = np.concatenate([f[:1]] + [f[w] + t * (f[w + 1] - f[w]) for w in range(len(f) - 1)])
    passes, closest = 0, np.inf
    n = f.shape[1]
    for i in range(n):
        for j in range(i + 1, n):
            if i not in mobile and j not in mobile:
                continue
            d = dense[:, i] - dense[:, j]
            dist = np.linalg.norm(d, axis=1)
            closest = min(closest, float(dist.min()))
            step = np.diff(dense[:, [i, j]], axis=0)  # (T-1, 2, 2)
            lead = np.where((np.linalg.norm(step[:, 0], axis=1)
                             >= np.linalg.norm(step[:, 1], axis=1))[:, None],
                            step[:, 0], step[:, 1])
            ahead = np.einsum("tk,tk->t", d[:-1], lead)
            near = (dist[:-1] < CLOSE) & (dist[1:] < CLOSE)
            flips = near & (np.sign(ahead) != np.sign(np.einsum("tk,tk->t", d[1:], lead)))
            flips &= np.linalg.norm(lead, axis=1) > 1e-9
            passes += int(np.count_nonzero(np.diff(np.flatnonzero(flips)) > 1)
                          + (1 if flips.any() else 0))
    return passes, closest


def execute(mission, plan: Plan) -> tuple[float, float, float, float]:
    """One hybrid run: task time, largest lag, and the robots' speed near others and apart.

    The speeds are the mean commanded speed of the mobile robots, as a share of their
    maximum, over the rounds in which their plan has them moving, split by whether another
    robot is within CLOSE of them.
    """
    times, forms = plan.times_array(), plan.formations_array()
    mobile = list(mission.mobile)
    vmax = np.array([r.max_speed for r in mission.spec.robots])[mobile]
    lags: list[float] = []
    near: list[float] = []
    apart: list[float] = []

    def on_tick(tick) -> None:
        t = min(tick.t, float(times[-1]))
        want = np.stack([[np.interp(t, times, forms[:, i, 0]), np.interp(t, times, forms[:, i, 1])]
                         for i in range(forms.shape[1])])
        lags.append(float(np.linalg.norm(tick.positions - want, axis=1).max()))
        w = min(int(np.searchsorted(times, t, side="right")), len(times) - 1)
        moving = np.linalg.norm(forms[w, mobile] - forms[w - 1, mobile], axis=1) > 1e-6
        d = np.linalg.norm(tick.positions[:, None] - tick.positions[None], axis=2)
        d[np.arange(len(d)), np.arange(len(d))] = np.inf
        close = d[mobile].min(axis=1) < CLOSE
        share = tick.speed[mobile] / vmax
        near.extend(share[moving & close])
        apart.extend(share[moving & ~close])

    team = make_team("hybrid", mission, WaypointSchedule.from_plan(plan))
    outcome = run_to_end(simulate(mission, team, np.random.default_rng(0)), on_tick)
    task = float(outcome.time_to_goal) if outcome.task_done else np.inf
    return (task, max(lags), float(np.mean(near)) if near else np.nan,
            float(np.mean(apart)) if apart else np.nan)


def main() -> None:
    """Plan, simulate and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=48)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", type=int, nargs="*", default=None)
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        refs: list[tuple[str, str | Path]] = [(n, n) for n in bundled_missions()]
        for k in args.only if args.only is not None else range(args.count):
            inst, path, _ = instance(args.seed, k, Path(tmp))
            refs.append((inst.name, path))
        for name, ref in refs:
            mission = load_mission(ref)
            if mission.spec.task.goals is None:
                continue
            try:
                plan = plan_mission(mission, seed=0)
            except CommsnavError as exc:
                print(f"{name:<18} no plan: {str(exc)[:80]}")
                continue
            passes, closest = close_passes(plan, mission.mobile)
            task, lag, near, apart = execute(mission, plan)
            rows.append((passes, task / plan.times[-1], lag, near, apart))
            print(f"{name:<18} plan {plan.times[-1]:6.1f} s  task {task:6.1f} s  "
                  f"(x{task / plan.times[-1]:.2f})  largest lag {lag:5.2f} m  "
                  f"close passes {passes}  closest {closest:.2f} m  speed near others "
                  f"{near:.2f}, apart {apart:.2f} of max", flush=True)
    for label, group in (("with a close pass", [r for r in rows if r[0] > 0]),
                         ("without", [r for r in rows if r[0] == 0])):
        if group:
            print(f"{label:<18} {len(group):3d} plans: task / plan median "
                  f"{np.median([r[1] for r in group]):.2f}, largest lag median "
                  f"{np.median([r[2] for r in group]):.2f} m, speed near others "
                  f"{np.nanmedian([r[3] for r in group]):.2f}, apart "
                  f"{np.nanmedian([r[4] for r in group]):.2f} of max")


if __name__ == "__main__":
    main()
