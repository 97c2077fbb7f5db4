"""Running one simulated trial and logging it: what each worker process does."""

from __future__ import annotations

import time
import traceback
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from commsnav.core.control.configs import WaypointSchedule
from commsnav.core.errors import CommsnavError, DataError, InfeasibleError, PlanningError
from commsnav.core.metrics import rate_unit
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.task import TaskSpecResolved, resolve_task
from commsnav.core.mission.team import flow_labels, flow_payloads
from commsnav.core.patrol_metrics import time_below_near
from commsnav.core.planner.plan import Plan
from commsnav.core.sim.radio import MediumCounters, mac_constants
from commsnav.core.sim.runner import Tick, run_to_end, simulate
from commsnav.core.sim.systems import CentralizedTeam, SystemName, make_team
from commsnav.core.sim.truth import TrueWorld
from commsnav.runlog.writer import ROUTE_THRESHOLD, RunLog

MEDIUM_COLUMNS = MediumCounters.NAMES  # cumulative per robot, after the flows' columns
FPS_COLUMNS = ("delivered_fps", "offered_fps")  # per flow, frames per second over the window


def extra_columns(labels: Sequence[str]) -> tuple[str, ...]:
    """The simulator's columns after the flows' rate and margin: frames per second, medium counters."""
    return tuple(f"{p}_{lab}" for lab in labels for p in FPS_COLUMNS) + MEDIUM_COLUMNS

ROWS_PER_WRITE = 10  # ticks buffered between appends (1 s of simulated time at 10 Hz)


@dataclass(frozen=True)
class TrialJob:
    """Everything a worker needs to run one trial (picklable)."""

    mission: str
    plan_json: str
    system: SystemName
    trial: int
    seed: int
    duration: float | None
    directory: str


def trial_seed(seed: int, trial: int) -> np.random.Generator:
    """The generator of a trial: the same for every system, so they meet the same world."""
    return np.random.default_rng(np.random.SeedSequence([seed, trial]))


def tick_rows(tick: Tick, ids: tuple[str, ...], roles: tuple[str, ...]) -> list[list[Any]]:
    """One CSV row per robot for a tick (columns of :func:`commsnav.runlog.writer.columns`).

    The flows' frames per second (``FPS_COLUMNS``, same on every robot's row) and the medium's
    counters (``MEDIUM_COLUMNS``) follow the flows' columns.
    """
    k = tick.rates.shape[0]
    nan = np.full(k, np.nan)
    delivered = nan if tick.delivered_fps is None else tick.delivered_fps
    offered = nan if tick.offered_fps is None else tick.offered_fps
    fps: list[Any] = []
    for f in range(k):
        fps += [round(float(delivered[f]), 3), round(float(offered[f]), 3)]
    rows = []
    for i, rid in enumerate(ids):
        row: list[Any] = [
            round(tick.t, 4), rid, roles[i], round(float(tick.positions[i, 0]), 5),
            round(float(tick.positions[i, 1]), 5), int(tick.waypoint[i]), round(float(tick.speed[i]), 4),
            int(tick.stalled[i]), int(tick.failed[i]),
        ]
        for k in range(tick.rates.shape[0]):
            row += [round(float(tick.rates[k]), 5), round(float(tick.margins[i, k]), 5)]
        row += fps
        row += [int(getattr(tick.medium, name)[i]) for name in MEDIUM_COLUMNS]
        rows.append(row)
    return rows


def route_rows(tick: Tick, ids: tuple[str, ...], labels: tuple[str, ...]) -> list[list[Any]]:
    """Rows of routes.csv for a tick: every routing share above the threshold."""
    ii, jj, kk = np.nonzero(tick.alpha > ROUTE_THRESHOLD)
    return [
        [round(tick.t, 4), labels[k], ids[i], ids[j], round(float(tick.alpha[i, j, k]), 4)]
        for i, j, k in zip(ii.tolist(), jj.tolist(), kk.tolist(), strict=True)
    ]


class TrialLogSink(Protocol):
    """Where a trial's rows go: a :class:`~commsnav.runlog.writer.RunLog`, or memory."""

    meta: dict[str, Any]

    def append(self, rows: Iterable[Sequence[Any]], routes: Iterable[Sequence[Any]] = (),
               batch: int | None = None) -> None:
        """Take rows of log.csv and routes.csv (a batch number seen before: skip it)."""

    def finish(self, status: str, outcome: dict[str, Any] | None = None, **extra: Any) -> None:
        """Record how the run ended."""


def run_trial(job: TrialJob) -> dict[str, Any]:
    """Run one trial, logging as it goes into ``job.directory``; returns run.json's content.

    See :func:`execute_trial` for how a trial ends (finished, interrupted, failed).

    Raises:
        CommsnavError: the mission or plan cannot be read, the trial directory cannot be
            created, or run.json cannot be written (a full disk: the last good one is kept).
    """
    mission = load_mission(job.mission)
    plan = Plan.model_validate_json(job.plan_json)
    meta = trial_meta(mission, plan, job.system, job.trial, job.seed)
    labels = flow_labels(mission)
    log = RunLog(Path(job.directory), labels, meta, extra_columns=extra_columns(labels))
    return execute_trial(mission, plan, job.system, job.trial, job.seed, job.duration, log)


def trial_meta(mission: Mission, plan: Plan, system: SystemName, trial: int, seed: int) -> dict[str, Any]:
    """What run.json says about a trial before it runs, the world it will meet included."""
    labels = flow_labels(mission)
    sim = mission.spec.simulation
    return {
        "mission": mission.name, "mission_file": mission.source, "mission_digest": mission.digest,
        "system": system,
        "trial": trial, "seed": seed, "plan_digest": plan.mission.digest,
        "flows": [
            {"label": lab, "source": f.source, "destination": f.destination, "a_min": f.a_min,
             "load_fps": f.load_fps, "payload_bytes": size, "rate_unit": rate_unit(f.load_fps)}
            for lab, f, size in zip(labels, mission.spec.flows, flow_payloads(mission), strict=True)
        ],
        "robots": [{"id": r.id, "role": r.role} for r in mission.spec.robots],
        "task_robot": mission.ids[resolve_task(mission).robots[0]],
        "window": mission.spec.simulation.window,
        # the trial's first draws, the same for every system (execute_trial draws them again)
        "world": TrueWorld.create(mission, trial_seed(seed, trial)).record(),
        "medium": {**sim.medium.model_dump(), "ideal_control": sim.control_is_ideal,
                   "packet_rate": sim.packet_rate, "mac": mac_constants()},
        "kinematics": sim.kinematics.model_dump(),
        "localisation": sim.localisation.model_dump(),
    }


def execute_trial(mission: Mission, plan: Plan, system: SystemName, trial: int, seed: int,
                  duration: float | None, log: TrialLogSink) -> dict[str, Any]:
    """Simulate one trial into ``log`` (rows appended as it goes); returns run.json's content.

    A KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one) ends the trial early: what was
    logged is kept and run.json says ``status: interrupted``. An error ends it too, with
    ``status: failed`` and ``error`` (its type, message, the exit code it stands for and, for
    a bug, the traceback) in run.json.

    Raises:
        CommsnavError: run.json cannot be written (naming the file; the last good one is kept).
    """
    labels = flow_labels(mission)
    ids = mission.ids
    roles = tuple(r.role for r in mission.spec.robots)
    task = resolve_task(mission)
    recorder = _Recorder(log, ids, roles, labels, task.robots[0])
    started = time.perf_counter()
    status = "finished"
    outcome = None
    error: dict[str, Any] | None = None
    team = None
    try:
        team = make_team(system, mission, WaypointSchedule.from_plan(plan))
        rng = trial_seed(seed, trial)
        world = TrueWorld.create(mission, rng)  # drawn first: every system of the trial meets it
        result = run_to_end(simulate(mission, team, rng, duration, world=world), recorder.on_tick)
        outcome = result.to_dict()
        if mission.spec.task.patrol is not None:
            outcome["below_near"] = _below_near(mission, task, recorder.track)
        recorder.flush()
    except KeyboardInterrupt:
        status = "interrupted"
    except Exception as exc:  # recorded in run.json: the command's exit code says so
        status, error = "failed", failure(exc)
    if error is None or error["type"] != "DataError":  # keep what was logged, unless the log broke
        for attempt in range(2):  # a first signal landing here: the batch is written once, whole
            try:
                recorder.flush()
                break
            except KeyboardInterrupt:
                if attempt:
                    raise
            except CommsnavError as exc:
                status, error, outcome = "failed", error or failure(exc), None
                break
    wall = time.perf_counter() - started
    last = recorder.last
    final = {} if last is None else {
        "final_formation": last.positions, "final_alpha": last.alpha, "final_t": last.t
    }
    if last is not None and "medium" in log.meta:
        log.meta["medium"]["counters"] = last.medium.per_robot(ids)
    extra: dict[str, Any] = {"error": error} if error else {}
    if isinstance(team, CentralizedTeam):  # re-solves and infeasible ones (docs/systems.md)
        extra["coordinator"] = team.record()
    for attempt in range(2):  # a first signal that lands in finish() must not lose the record
        try:
            log.finish(status, outcome, wall_time=wall, events=recorder.notices, **final, **extra)
            break
        except KeyboardInterrupt:
            if attempt:
                raise
        except DataError as exc:
            if error is None:
                raise
            detail = f"{exc.detail}; the trial had failed: {error['message']}"
            raise DataError(exc.file, exc.line, detail) from None
    return log.meta


def failure(exc: BaseException) -> dict[str, Any]:
    """How an error that ended a trial is recorded in run.json's ``error``.

    ``exit_code`` is what the command exits with for it: 2 for bad input or a file that
    cannot be written, 3 for an infeasible problem, 1 for a bug (with its traceback).
    """
    out: dict[str, Any] = {"type": type(exc).__name__, "message": str(exc)}
    if isinstance(exc, InfeasibleError | PlanningError):
        out["exit_code"] = 3
    elif isinstance(exc, CommsnavError):
        out["exit_code"] = 2
    else:
        out["exit_code"] = 1
        out["traceback"] = "".join(traceback.format_exception(exc))
    return out


@dataclass
class _Batch:
    """Ticks not yet handed to the log, and the number their batch will be written as."""

    number: int
    ticks: list[tuple[Tick, list[list[Any]], list[list[Any]]]] = field(default_factory=list)


class _Recorder:
    """Turns ticks into log rows, appended every ``ROWS_PER_WRITE`` ticks.

    A tick is added in one step and a written batch replaced in one step, so an interrupt
    at any point leaves every tick either in the log once or still in the batch, and
    :attr:`last` is always the last tick of the log plus the batch: nothing lost or doubled.
    """

    def __init__(self, log: TrialLogSink, ids: tuple[str, ...], roles: tuple[str, ...],
                 labels: tuple[str, ...], task_robot: int) -> None:
        self.log, self.ids, self.roles, self.labels = log, ids, roles, labels
        self.task_robot = task_robot
        self.batch = _Batch(0)
        self.notices: list[dict[str, Any]] = []
        self.track: list[tuple[float, np.ndarray, np.ndarray]] = []  # t, task robot, rates
        self._written_last: Tick | None = None

    @property
    def last(self) -> Tick | None:
        """The last tick recorded."""
        return self.batch.ticks[-1][0] if self.batch.ticks else self._written_last

    def on_tick(self, tick: Tick) -> None:
        rows = tick_rows(tick, self.ids, self.roles)
        routes = route_rows(tick, self.ids, self.labels)
        self.batch.ticks.append((tick, rows, routes))
        self.track.append((tick.t, tick.positions[self.task_robot], tick.rates))
        self.notices.extend({"t": tick.t, "event": text} for text in tick.notices)
        if len(self.batch.ticks) >= ROWS_PER_WRITE:
            self.flush()

    def flush(self) -> None:
        batch = self.batch
        if not batch.ticks:
            return
        self.log.append([r for _, rows, _ in batch.ticks for r in rows],
                        [r for _, _, routes in batch.ticks for r in routes], batch.number)
        self._written_last = batch.ticks[-1][0]
        self.batch = _Batch(batch.number + 1)


def _below_near(mission: Any, task: TaskSpecResolved, track: list[tuple[float, np.ndarray, np.ndarray]]
                ) -> dict[str, dict[str, float]]:
    """Per flow: seconds below a_min by the patrol location nearest to the task robot."""
    t = np.array([x[0] for x in track])
    xy = np.array([x[1] for x in track]).reshape(-1, 2)
    rates = np.array([x[2] for x in track]).reshape(len(track), -1)
    window = mission.spec.simulation.window
    return {
        label: time_below_near(t, rates[:, k], flow.a_min, window, xy, task.goals, task.names)
        for k, (label, flow) in enumerate(zip(flow_labels(mission), mission.spec.flows, strict=True))
    }
