"""The tasks of a sweep, as a worker runs them: self-contained data in, data out.

A task carries the mission's files as bytes (:class:`~commsnav.core.mission.loader.MissionFiles`),
the point's parameters (applied as overrides before validation), and for a trial the plan's
text; a result carries everything the client writes: a plan's text or why there is none, a
trial's run.json content and its log.csv and routes.csv (zlib-compressed). A worker needs
commsnav installed and nothing else: no shared file system, no files written.
"""

from __future__ import annotations

import json
import time
import traceback
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Literal

from commsnav.core.errors import InfeasibleError, MissionError, PlanningError
from commsnav.core.mission.loader import MissionFiles, load_mission_files
from commsnav.core.mission.team import flow_labels
from commsnav.core.planner.plan import Plan
from commsnav.core.sim.systems import SystemName
from commsnav.runlog.files import to_jsonable
from commsnav.runlog.trials import execute_trial, extra_columns, trial_meta
from commsnav.runlog.writer import ROUTE_COLUMNS, columns, csv_text, versions

PlanStatus = Literal["planned", "infeasible", "no_plan", "invalid", "error"]
TrialStatus = Literal["finished", "interrupted", "error"]


@dataclass(frozen=True, eq=False)
class PlanTask:
    """Plan one sweep point."""

    point: int
    files: MissionFiles
    overrides: Mapping[str, Any]
    seed: int


@dataclass(frozen=True, eq=False)
class TrialTask:
    """Run one trial of one system at one sweep point."""

    point: int
    files: MissionFiles
    overrides: Mapping[str, Any]
    plan_text: str
    system: SystemName
    trial: int
    seed: int
    duration: float | None


@dataclass(frozen=True)
class PlanResult:
    """A point's plan, or why there is none.

    Attributes:
        point: the point.
        status: ``planned``; ``infeasible`` (the routing cannot carry a flow: ``detail`` has
            the flow, robot and shortfall); ``no_plan`` (none within the time limit);
            ``invalid`` (the mission with these parameters breaks a planner setting);
            ``error`` (a bug: ``detail`` has the traceback).
        plan_text: plan.json's text when planned.
        reason: one line for people.
        detail: machine-readable particulars.
        wall_time: seconds spent planning.
    """

    point: int
    status: PlanStatus
    plan_text: str | None
    reason: str
    detail: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0


@dataclass(frozen=True)
class TrialResult:
    """A trial's files, as data.

    Attributes:
        point, system, trial: which trial.
        status: ``finished``, ``interrupted`` (Ctrl-C reached the worker) or ``error``.
        meta: run.json's content (plain JSON types).
        log_csv: log.csv, zlib-compressed.
        routes_csv: routes.csv, zlib-compressed.
        reason: for an error, what happened.
    """

    point: int
    system: SystemName
    trial: int
    status: TrialStatus
    meta: dict[str, Any]
    log_csv: bytes
    routes_csv: bytes
    reason: str = ""


def run_task(task: PlanTask | TrialTask) -> PlanResult | TrialResult:
    """What a worker does with a task (the function submitted to the engine)."""
    if isinstance(task, PlanTask):
        return plan_point(task)
    return run_trial_task(task)


def plan_point(task: PlanTask) -> PlanResult:
    """Load the point's mission from the task's bytes and plan it."""
    from commsnav.core.planner import plan_mission

    started = time.perf_counter()

    def result(status: PlanStatus, text: str | None, reason: str, **detail: Any) -> PlanResult:
        return PlanResult(task.point, status, text, reason, detail, time.perf_counter() - started)

    try:
        mission = load_mission_files(task.files, task.overrides)
        plan = plan_mission(mission, seed=task.seed)
    except InfeasibleError as exc:
        return result("infeasible", None, str(exc), context=exc.context, flow=exc.flow, robot=exc.robot,
                      shortfall=exc.shortfall)
    except PlanningError as exc:
        return result("no_plan", None, str(exc))
    except MissionError as exc:
        return result("invalid", None, str(exc), key_path=exc.key_path)
    except Exception as exc:  # a bug: recorded with its traceback, the sweep goes on
        return result("error", None, f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
    return result("planned", json.dumps(plan.to_dict(), indent=1) + "\n", "")  # as simulate writes it


def run_trial_task(task: TrialTask) -> TrialResult:
    """Load the point's mission and plan from the task and simulate the trial in memory."""
    try:
        mission = load_mission_files(task.files, task.overrides)
        plan = Plan.model_validate_json(task.plan_text)
        labels = flow_labels(mission)
        meta = trial_meta(mission, plan, task.system, task.trial, task.seed)
        meta["overrides"] = dict(task.overrides)
        log = MemoryLog(meta)
        execute_trial(mission, plan, task.system, task.trial, task.seed, task.duration, log)
    except Exception as exc:  # a bug: recorded, the sweep goes on
        return TrialResult(task.point, task.system, task.trial, "error", {}, b"", b"",
                           f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    if log.meta["status"] == "failed":  # the trial recorded its error (execute_trial): as a bug above
        error = log.meta.get("error") or {}
        return TrialResult(task.point, task.system, task.trial, "error", {}, b"", b"",
                           f"{error.get('type')}: {error.get('message')}\n{error.get('traceback', '')}")
    status: TrialStatus = "finished" if log.meta["status"] == "finished" else "interrupted"
    return TrialResult(
        task.point, task.system, task.trial, status, to_jsonable(log.meta),
        pack_csv(columns(labels, extra_columns(labels)), log.rows), pack_csv(list(ROUTE_COLUMNS), log.routes),
    )


class MemoryLog:
    """A trial log kept in memory (the sink :func:`~commsnav.runlog.trials.execute_trial` fills).

    ``meta`` evolves as a :class:`~commsnav.runlog.writer.RunLog`'s does: ``running`` with the
    start time and versions, then the status, end time and outcome.
    """

    def __init__(self, meta: dict[str, Any]) -> None:
        self.meta = {**meta, "status": "running", "started": _now(), "versions": versions()}
        self.rows: list[Sequence[Any]] = []
        self.routes: list[Sequence[Any]] = []
        self._batch = -1

    def append(self, rows: Iterable[Sequence[Any]], routes: Iterable[Sequence[Any]] = (),
               batch: int | None = None) -> None:
        """Keep rows of log.csv and routes.csv (a batch number kept already is skipped)."""
        if batch is not None:
            if batch <= self._batch:
                return
            self._batch = batch
        self.rows.extend(rows)
        self.routes.extend(routes)

    def finish(self, status: str, outcome: dict[str, Any] | None = None, **extra: Any) -> None:
        """Record how the run ended."""
        self.meta.update(status=status, finished=_now(), **extra)
        if outcome is not None:
            self.meta["outcome"] = outcome


def pack_csv(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> bytes:
    """A CSV file's bytes, as :class:`~commsnav.runlog.writer.RunLog` writes them, compressed."""
    return zlib.compress((csv_text([header]) + csv_text(rows)).encode("utf-8"), 3)


def unpack_csv(data: bytes) -> bytes:
    """The CSV file's bytes from :func:`pack_csv`'s."""
    return zlib.decompress(data)


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
