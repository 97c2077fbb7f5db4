"""Sweep throughput: simulations per minute on local processes and on a local Dask cluster.

    .venv/bin/python bench/sweep.py [--trials 8] [--short 40]

1. Throughput: a levine-corner sweep of one point, hybrid and centralized, ``--trials`` each
   (the plan is made once, first), run in this process one task after the other (the
   baseline: no engine at all), then with 1 and 2 local worker processes and on a 2-worker
   local Dask cluster (its start-up timed apart). Simulations per minute and the ratio to
   the baseline are printed side by side.
2. Overhead per task: ``--short`` lab-tee trials of 0.2 simulated seconds (so the work is
   almost nothing), in this process and on each engine; (engine CPU - baseline CPU) / tasks
   is what a task costs beyond its work, the engine's start-up included.
3. The client's cost per result: writing one levine-corner trial's files (decompress, three
   atomic writes), and the pickled size of a task and a result.

CPU seconds (this process, and its reaped children: the worker processes, the Dask nanny,
scheduler-side work in this process) are printed beside wall seconds: on a shared machine the
wall time of N workers depends on how many cores the others leave, the CPU per simulation
much less. The 1-minute load average at the end of each run is printed too.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from commsnav.core.sweep import load_sweep
from commsnav.runlog.sweep.engine import DaskEngine, Engine, LocalEngine
from commsnav.runlog.sweep.run import load_points, run_sweep
from commsnav.runlog.sweep.store import SweepStore
from commsnav.runlog.sweep.tasks import PlanTask, TrialTask, plan_point, run_task, run_trial_task

IDLE = 10.0  # s an idle engine is kept alive to measure what it burns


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


@dataclass
class Measure:
    """Wall seconds, CPU seconds of this process (the client) and of its children (the workers)."""

    wall: float
    client_cpu: float
    worker_cpu: float
    load: float  # 1-minute load average at the end

    @property
    def cpu(self) -> float:
        return self.client_cpu + self.worker_cpu


class Clock:
    def __enter__(self) -> Clock:
        self.t0, self.c0, self.w0 = time.perf_counter(), time.process_time(), _children()
        return self

    def __exit__(self, *exc: object) -> None:
        self.measure = Measure(time.perf_counter() - self.t0, time.process_time() - self.c0,
                               _children() - self.w0, os.getloadavg()[0])


def _children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # reaped children: the pool's, the cluster's
    return usage.ru_utime + usage.ru_stime


def in_process(path: Path) -> Measure:
    """Every task of the sweep run here, one after the other (plan included): no engine."""
    with Clock() as clock:
        _, trials = tasks_of(path)
        for task in trials:
            run_task(task)
    return clock.measure


def on_engine(path: Path, make: Callable[[], Engine]) -> tuple[Measure, float]:
    """The sweep through run_sweep on a fresh engine (closed, so its workers are reaped); its start-up."""
    sweep = load_sweep(path)
    points = load_points(sweep)
    with Clock() as clock, tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        engine = make()
        start = time.perf_counter() - t0
        try:
            run_sweep(sweep, points, Path(out) / "sweep", engine)
        finally:
            engine.close(cancel=False)
    return clock.measure, start


def engines() -> list[tuple[str, int, Callable[[], Engine]]]:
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
    print("each engine right after a baseline run of the same tasks in this process; CPU = client + workers")
    print(f"{'engine':<18} {'start s':>7} {'wall s':>7} {'sims/min':>8} {'CPU s':>7} {'client s':>8} "
          f"{'CPU s/sim':>9} {'wall vs base':>12} {'CPU vs base':>11} {'load':>5}")
    rows = []
    for name, _workers, make in engines():
        base = in_process(corner)
        print(f"{'  baseline':<18} {0.0:>7.1f} {base.wall:>7.1f} {60 * sims / base.wall:>8.1f} "
              f"{base.cpu:>7.1f} {base.client_cpu:>8.1f} {base.cpu / sims:>9.2f} {1.0:>12.2f} {1.0:>11.2f} "
              f"{base.load:>5.1f}")
        run, start = on_engine(corner, make)
        print(f"{name:<18} {start:>7.1f} {run.wall:>7.1f} {60 * sims / run.wall:>8.1f} {run.cpu:>7.1f} "
              f"{run.client_cpu:>8.1f} {run.cpu / sims:>9.2f} {base.wall / run.wall:>12.2f} "
              f"{run.cpu / base.cpu:>11.2f} {run.load:>5.1f}")
        short_base = in_process(short)
        short_run, _ = on_engine(short, make)
        with Clock() as idle:  # start and stop an engine with no task: its fixed cost
            make().close(cancel=False)
        with Clock() as alive:  # the same, kept alive IDLE seconds: what it burns while it waits
            engine = make()
            time.sleep(IDLE)
            engine.close(cancel=False)
        rows.append((name, short_base, short_run, idle.measure, alive.measure))

    tasks = args.short + 1
    print(f"\n## overhead per task: lab-tee, {args.short} trials of 0.2 simulated s + 1 plan")
    print("(CPU of the engine run, client + workers, minus an idle engine's start and stop, minus the "
          "baseline's) / tasks")
    for name, base, run, idle, alive in rows:
        burn = (alive.cpu - idle.cpu) / IDLE
        client = (alive.client_cpu - idle.client_cpu) / IDLE
        print(f"{name:<18} idle: {burn * 100:4.1f}% of a core while it waits (client {100 * client:3.1f}%)")
        extra = run.cpu - idle.cpu - base.cpu
        print(f"{name:<18} start+stop {idle.cpu:5.2f} s CPU ({idle.wall:4.1f} s wall); baseline "
              f"{1000 * base.cpu / tasks:5.1f} ms CPU per task; engine {1000 * run.cpu / tasks:5.1f} ms "
              f"(client {1000 * run.client_cpu / tasks:4.1f}); "
              f"overhead {1000 * extra / tasks:5.1f} ms per task")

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
