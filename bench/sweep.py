"""Sweep throughput: simulations per minute on local processes and on a local Dask cluster.

    .venv/bin/python bench/sweep.py [--trials 8] [--short 40]

1. Throughput: a levine-corner sweep of one point, hybrid and centralized, ``--trials`` each
   (the plan is made once, first), run in this process one task after the other (the
   baseline: no engine at all), then with 1 and 2 local worker processes and on a 2-worker
   local Dask cluster (its start-up timed apart). Simulations per minute and the ratio to
   the baseline are printed side by side.
2. Overhead per task: ``--short`` lab-tee trials of 0.2 simulated seconds (so the work is
   almost nothing), in this process and on each engine; (engine wall x workers - baseline
   wall) / tasks is what a task costs beyond its work.
3. The client's cost per result: writing one levine-corner trial's files (decompress, three
   atomic writes), and the pickled size of a task and a result.

Run it on a quiet machine; on a shared one, read the ratios (measured minutes apart, they
still move with the load).
"""

from __future__ import annotations

import argparse
import pickle
import tempfile
import time
from pathlib import Path

import yaml

from commsnav.core.sweep import load_sweep
from commsnav.runlog.sweep.engine import DaskEngine, Engine, LocalEngine
from commsnav.runlog.sweep.run import load_points, run_sweep
from commsnav.runlog.sweep.store import SweepStore
from commsnav.runlog.sweep.tasks import PlanTask, TrialTask, plan_point, run_task, run_trial_task


def sweep_file(folder: Path, mission: str, trials: int, systems: list[str], duration: float | None) -> Path:
    data = {"name": f"bench-{mission}", "mission": mission, "parameters": {"flows.0.a_min": [0.5]},
            "systems": systems, "trials": trials, "duration": duration}
    path = folder / f"{mission}-{trials}-{duration}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def tasks_of(path: Path) -> tuple[PlanTask, list[TrialTask]]:
    """The plan task and, with its plan, every trial task of a one-point sweep."""
    sweep = load_sweep(path)
    lp = load_points(sweep)[0]
    plan = PlanTask(0, lp.files, lp.point.values, lp.point.seed)
    text = plan_point(plan).plan_text
    assert text is not None
    trials = [TrialTask(0, lp.files, lp.point.values, text, s, t, lp.point.seed, sweep.spec.duration)
              for s in sweep.spec.systems for t in range(sweep.spec.trials)]
    return plan, trials


def in_process(path: Path) -> float:
    """Wall seconds to run every task of the sweep here, one after the other (plan included)."""
    t0 = time.perf_counter()
    _, trials = tasks_of(path)
    for task in trials:
        run_task(task)
    return time.perf_counter() - t0


def on_engine(path: Path, engine: Engine) -> float:
    sweep = load_sweep(path)
    points = load_points(sweep)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        run_sweep(sweep, points, Path(out) / "sweep", engine)
        return time.perf_counter() - t0


def engines() -> list[tuple[str, int, object]]:
    return [("1 local process", 1, lambda: LocalEngine(1)),
            ("2 local processes", 2, lambda: LocalEngine(2)),
            ("Dask local:2", 2, lambda: DaskEngine(cluster="local:2"))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=8, help="levine-corner trials per system")
    parser.add_argument("--short", type=int, default=40, help="0.2 s lab-tee trials for the overhead")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp())
    corner = sweep_file(folder, "levine-corner", args.trials, ["hybrid", "centralized"], None)
    short = sweep_file(folder, "lab-tee", args.short, ["hybrid"], 0.2)
    sims = 2 * args.trials

    print(f"## throughput: levine-corner, {sims} simulations (hybrid and centralized) + 1 plan")
    base = in_process(corner)
    print(f"{'engine':<20} {'start s':>8} {'wall s':>8} {'sims/min':>9} {'x baseline':>11}")
    print(f"{'this process':<20} {0.0:>8.1f} {base:>8.1f} {60 * sims / base:>9.1f} {1.0:>11.2f}")
    short_base = in_process(short)
    overheads = []
    for name, workers, make in engines():
        t0 = time.perf_counter()
        engine = make()  # type: ignore[operator]
        start = time.perf_counter() - t0
        try:
            wall = on_engine(corner, engine)
            short_wall = on_engine(short, engine)
        finally:
            engine.close(cancel=False)
        print(f"{name:<20} {start:>8.1f} {wall:>8.1f} {60 * sims / wall:>9.1f} {base / wall:>11.2f}")
        overheads.append((name, workers, short_wall))

    print(f"\n## overhead per task: lab-tee, {args.short} trials of 0.2 simulated s + 1 plan")
    per = short_base / (args.short + 1)
    print(f"this process: {short_base:.2f} s, {1000 * per:.1f} ms per task (the work itself)")
    for name, workers, wall in overheads:
        extra = (wall * workers - short_base) / (args.short + 1)
        print(f"{name:<20} wall {wall:6.2f} s, overhead {1000 * extra:7.1f} ms per task per worker")

    print("\n## the client's work per result (levine-corner trial)")
    _, trials = tasks_of(corner)
    result = run_trial_task(trials[0])
    sweep = load_sweep(corner)
    with tempfile.TemporaryDirectory() as out:
        store = SweepStore(Path(out), sweep)
        t0 = time.perf_counter()
        rounds = 20
        for _ in range(rounds):
            store.save_trial(sweep.points[0], result)
        write = (time.perf_counter() - t0) / rounds
    size = len(pickle.dumps(trials[0])) / 1024
    print(f"writing its files: {1000 * write:.1f} ms; task pickled {size:.0f} KiB, "
          f"result pickled {len(pickle.dumps(result)) / 1024:.0f} KiB "
          f"(log.csv {len(result.log_csv) / 1024:.0f} KiB compressed)")
    print(f"simulation wall time of that trial: {result.meta['wall_time']:.2f} s ({result.system})")


if __name__ == "__main__":
    main()
