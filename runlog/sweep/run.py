"""Running a sweep: plan every point, then its trials, as tasks of an engine; write as results come.

The client (this process) validates every point's mission before anything runs
(:func:`load_points`), sends self-contained tasks (:mod:`.tasks`) to the engine (:mod:`.engine`),
and writes each result into the sweep's directory (:mod:`.store`) as it comes back; at the
end, or at Ctrl-C, it writes the per-point summaries, the table (:mod:`.table`) and sweep.json.
What is already in the directory is not run again (resume).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from commsnav.core.mission import Mission
from commsnav.core.mission.loader import MissionFiles
from commsnav.core.mission.team import flow_labels
from commsnav.core.sweep import Sweep, SweepPoint, load_point
from commsnav.runlog.summary import summarise
from commsnav.runlog.sweep.engine import Engine, run_tasks
from commsnav.runlog.sweep.store import SWEEP_FORMAT, SWEEP_VERSION, SweepStore, write_json
from commsnav.runlog.sweep.table import header, trial_rows, write_table
from commsnav.runlog.sweep.tasks import PlanResult, PlanTask, TrialResult, TrialTask, run_task
from commsnav.runlog.writer import versions

Progress = Callable[[int, str], None]  # (tasks done now, what), for a progress bar


@dataclass(frozen=True, eq=False)
class LoadedPoint:
    """A point and its mission, checked in the client before anything runs."""

    point: SweepPoint
    mission: Mission
    files: MissionFiles


@dataclass
class SweepOutcome:
    """What a run of a sweep did.

    Attributes:
        root: the sweep's directory.
        total: tasks of the sweep (plans and trials).
        ran: tasks run now; resumed: tasks found done; skipped: trials of points with no plan.
        points: point status -> count.
        trials: trial status -> count (the table's ``status``).
        failed: (task, reason) of the tasks that failed now.
        interrupted: whether Ctrl-C ended it.
        files: the table files written.
        rows: the table's rows.
        wall_time: seconds.
    """

    root: Path
    total: int
    ran: int = 0
    resumed: int = 0
    skipped: int = 0
    points: dict[str, int] = field(default_factory=dict)
    trials: dict[str, int] = field(default_factory=dict)
    failed: list[tuple[str, str]] = field(default_factory=list)
    interrupted: bool = False
    files: list[Path] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)
    wall_time: float = 0.0


def load_points(sweep: Sweep, on_point: Callable[[int], None] | None = None) -> list[LoadedPoint]:
    """Every point's mission, loaded and checked with its parameters.

    Raises:
        MissionError: at ``parameters.KEY`` of the sweep file for a value the mission cannot take.
    """
    out = []
    for point in sweep.points:
        mission, files = load_point(sweep, point)
        out.append(LoadedPoint(point, mission, files))
        if on_point is not None:
            on_point(point.index)
    return out


def fingerprint(points: list[LoadedPoint], duration: float | None) -> str:
    """What makes a sweep's results what they are: each point's mission (with its parameters) and seed."""
    key = [[p.point.index, p.point.seed, p.mission.digest] for p in points]
    return hashlib.sha256(json.dumps({"points": key, "duration": duration}).encode()).hexdigest()


def run_sweep(sweep: Sweep, points: list[LoadedPoint], root: Path, engine: Engine,
              duration: float | None = None, progress: Progress | None = None) -> SweepOutcome:
    """Run (or resume) a sweep into ``root``.

    Args:
        sweep: the loaded sweep.
        points: its points, from :func:`load_points`.
        root: the sweep's directory (created; resumed when it holds this sweep).
        engine: where the tasks run.
        duration: simulated seconds at most per trial (default: the sweep file's, else the mission's).
        progress: called with (tasks done, description) as tasks finish.

    Raises:
        DataError: ``root`` holds another sweep.
        KeyboardInterrupt: after the results back so far are written, the table included.
    """
    spec = sweep.spec
    duration = duration if duration is not None else spec.duration
    per_point = len(spec.systems) * spec.trials
    outcome = SweepOutcome(root, len(points) * (1 + per_point))
    store = SweepStore(root, sweep)
    started = time.perf_counter()
    run_info = {"started": _now(), **engine.description}
    store.open({
        "format": SWEEP_FORMAT, "version": SWEEP_VERSION, "name": sweep.name, "sweep_file": str(sweep.path),
        "mission": points[0].mission.name, "mission_file": str(sweep.mission),
        "sweep": spec.model_dump(mode="json"), "duration": duration,
        "fingerprint": fingerprint(points, duration),
        "parameters": list(spec.parameters), "points": len(points), "status": "running", "runs": [run_info],
        "versions": versions(),
    })
    by_index = {p.point.index: p for p in points}
    tell = progress or (lambda n, what: None)

    def trials_of(lp: LoadedPoint, plan_text: str) -> list[TrialTask]:
        todo = []
        for system in spec.systems:
            for trial in range(spec.trials):
                if store.finished_trial(lp.point.index, system, trial) is None:
                    todo.append(TrialTask(lp.point.index, lp.files, lp.point.values, plan_text, system,
                                          trial, lp.point.seed, duration))
        return todo

    first: list[PlanTask | TrialTask] = []
    for lp in points:
        if not store.plan_done(lp.point):
            first.append(PlanTask(lp.point.index, lp.files, lp.point.values, lp.point.seed))
            continue
        outcome.resumed += 1
        if _planned(store, lp):
            todo = trials_of(lp, store.plan_text(lp.point))
            outcome.resumed += per_point - len(todo)
            first += todo
        else:
            outcome.skipped += per_point
    tell(outcome.resumed + outcome.skipped, "resumed")

    def on_result(task: PlanTask | TrialTask,
                  result: PlanResult | TrialResult) -> Iterable[PlanTask | TrialTask]:
        lp = by_index[task.point]
        if isinstance(result, PlanResult):
            store.save_plan(lp.point, result)
            outcome.ran += 1
            if result.status == "error":
                outcome.failed.append((_name(task), result.reason))
            if result.plan_text is None:
                outcome.skipped += per_point
                tell(1 + per_point, f"point {task.point}: {result.status}")
                return []
            tell(1, f"point {task.point} planned")
            return trials_of(lp, result.plan_text)
        if result.status == "finished":
            store.save_trial(lp.point, result)
        elif result.status == "error":
            store.save_failure(lp.point, result.system, result.trial, result.reason)
            outcome.failed.append((_name(task), result.reason.splitlines()[0]))
        else:
            return []  # interrupted: not done, run again next time
        outcome.ran += 1
        tell(1, _name(task))
        return []

    def on_failure(task: PlanTask | TrialTask, reason: str) -> None:
        lp = by_index[task.point]
        outcome.failed.append((_name(task), reason))
        outcome.ran += 1
        if isinstance(task, PlanTask):
            store.save_failure(lp.point, None, None, reason)
            outcome.skipped += per_point
            tell(1 + per_point, f"point {task.point}: failed")
        else:
            store.save_failure(lp.point, task.system, task.trial, reason)
            tell(1, f"{_name(task)}: failed")

    broken = False  # an error ended the sweep: sweep.json says "failed", never "running"
    try:
        run_tasks(engine, run_task, first, on_result, on_failure)
    except KeyboardInterrupt:
        outcome.interrupted = True
        raise
    except BaseException:
        broken = True
        raise
    finally:
        try:
            _write_results(sweep, store, points, outcome)
        except BaseException:
            broken = True
            raise
        finally:
            outcome.wall_time = time.perf_counter() - started
            run_info.update(finished=_now(), wall_time=outcome.wall_time, ran=outcome.ran,
                            resumed=outcome.resumed)
            status = "interrupted" if outcome.interrupted else "failed" if broken else "finished"
            store.save_record(status=status, point_status=outcome.points, trial_status=outcome.trials,
                              failed=[{"task": t, "reason": r} for t, r in outcome.failed])
    return outcome


def _planned(store: SweepStore, lp: LoadedPoint) -> bool:
    return bool(store.point_record(lp.point)["status"] == "planned")


def _write_results(sweep: Sweep, store: SweepStore, points: list[LoadedPoint], outcome: SweepOutcome) -> None:
    """Per-point summary.json, the table, and the counts."""
    labels = list(dict.fromkeys(label for lp in points for label in flow_labels(lp.mission)))
    for lp in points:
        if store.point_record(lp.point)["status"] != "planned":
            continue
        metas = [m for s in sweep.spec.systems for t in range(sweep.spec.trials)
                 if (m := store.finished_trial(lp.point.index, s, t)) is not None]
        if metas:
            write_json(store.point_dir(lp.point.index) / "summary.json", summarise(metas))
    rows = outcome.rows = trial_rows(sweep, store, labels)
    outcome.files = write_table(store.root, header(sweep, labels), rows)
    outcome.points = dict(Counter(str(store.point_record(lp.point)["status"]) for lp in points))
    outcome.trials = dict(Counter(str(r["status"]) for r in rows))


def _name(task: PlanTask | TrialTask) -> str:
    if isinstance(task, PlanTask):
        return f"point {task.point} plan"
    return f"point {task.point} {task.system} trial {task.trial}"


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
