"""What ``commsnav report`` computes from a sweep's directory: every trial, then outcome by parameter.

Trials are read like any run (:func:`~commsnav.runlog.reader.read_trial`) and their
statistics recomputed from log.csv (:func:`~commsnav.runlog.analysis.recomputed_outcome`).
:func:`by_parameter` groups them by one varied parameter (all other parameters pooled), per
system and flow: goal reached with Wilson's interval, time below a_min and the mean and
minimum delivered rate with t intervals (:mod:`commsnav.core.confidence`).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core.confidence import Estimate, t_mean, wilson
from commsnav.core.errors import DataError
from commsnav.runlog.analysis import recomputed_outcome, statistics_mismatches
from commsnav.runlog.files import read_json
from commsnav.runlog.reader import read_trial

MAX_LEVELS = 12  # a numeric parameter with more distinct values is binned
BINS = 8  # equal-count bins of a binned parameter


@dataclass(frozen=True)
class SweepTrial:
    """One trial the sweep asked for.

    Attributes:
        point: its point; values: the point's parameters.
        system, trial: which trial.
        status: ``finished``, the point's plan status (``infeasible``, ``no_plan``,
            ``invalid``, ``failed``), ``failed`` (the trial's task) or ``pending``.
        reason: why it did not finish.
        outcome: run.json's outcome with the statistics recomputed from log.csv.
    """

    point: int
    values: dict[str, Any]
    system: str
    trial: int
    status: str
    reason: str = ""
    outcome: dict[str, Any] | None = None


@dataclass
class SweepResults:
    """A sweep directory, read.

    Attributes:
        root: the directory; record: its sweep.json.
        parameters: the varied key paths; systems: the systems.
        points: each point.json.
        trials: every trial asked for.
        labels: the flows' labels.
        notes: statistics that disagree with run.json, and the like.
    """

    root: Path
    record: dict[str, Any]
    parameters: list[str]
    systems: list[str]
    points: list[dict[str, Any]]
    trials: list[SweepTrial]
    labels: list[str]
    notes: list[str] = field(default_factory=list)


def read_sweep(root: Path, on_trial: Callable[[int, int], None] | None = None) -> SweepResults:
    """Read a sweep directory, recomputing every finished trial's statistics from its log.

    Raises:
        DataError: sweep.json, a point.json or a finished trial's files are missing or garbled.
    """
    record = read_json(root / "sweep.json")
    if not isinstance(record, dict) or not isinstance(record.get("sweep"), dict):
        raise DataError(root / "sweep.json", 0, "not a commsnav sweep.json (no 'sweep')")
    spec = record["sweep"]
    systems, trials = list(spec.get("systems", [])), int(spec.get("trials", 0))
    paths = sorted(root.glob("point-*/point.json"))
    points = [_point(p) for p in paths]
    out = SweepResults(root, record, list(record.get("parameters", [])), systems, points, [], [])
    total, done = len(points) * len(systems) * trials, 0
    for path, point in zip(paths, points, strict=True):
        folder = path.parent
        failed = {(f.get("system"), f.get("trial")): f.get("reason", "")
                  for f in point.get("failed_trials", [])}
        for system in systems:
            for trial in range(trials):
                out.trials.append(_trial(folder, point, system, trial, failed, out))
                done += 1
                if on_trial is not None:
                    on_trial(done, total)
    return out


def _point(path: Path) -> dict[str, Any]:
    point = read_json(path)
    if not isinstance(point, dict) or not isinstance(point.get("point"), int):
        raise DataError(path, 0, "not a sweep point.json (no 'point')")
    return point


def _trial(folder: Path, point: dict[str, Any], system: str, trial: int, failed: dict[Any, str],
           out: SweepResults) -> SweepTrial:
    base = {"point": point["point"], "values": dict(point.get("parameters", {})), "system": system,
            "trial": trial}
    if point.get("status") != "planned":
        return SweepTrial(**base, status=str(point.get("status")), reason=str(point.get("reason", "")))
    directory = folder / system / f"trial-{trial:02d}"
    meta_path = directory / "run.json"
    if meta_path.is_file() and (read_json(meta_path) or {}).get("status") == "finished":
        log = read_trial(directory)
        out.notes += statistics_mismatches([log])
        for label in log.labels:
            if label not in out.labels:
                out.labels.append(label)
        return SweepTrial(**base, status="finished", outcome=recomputed_outcome(log))
    if (system, trial) in failed:
        return SweepTrial(**base, status="failed", reason=failed[(system, trial)].splitlines()[0])
    return SweepTrial(**base, status="pending")


@dataclass(frozen=True)
class Level:
    """One value (or bin of values) of a parameter: how it is shown and which values it holds."""

    label: str
    x: float | None
    values: tuple[str, ...]


@dataclass(frozen=True)
class Group:
    """The outcome of one system (and flow) at one level of a parameter, 95% intervals.

    Attributes:
        level: the parameter's value or bin.
        system: the system; flow: the flow's label.
        trials: finished trials; points: points at this level; unplanned: of them, without a plan.
        goal: share of finished trials that reached the goal (Wilson).
        kept: share of finished trials whose rate never fell below a_min (Wilson).
        time_below: seconds below a_min (t); mean_rate, min_rate: per-trial mean and minimum
            delivered rate (t).
        a_min: the flow's required rate (mean over the trials; NaN without any).
    """

    level: Level
    system: str
    flow: str
    trials: int
    points: int
    unplanned: int
    goal: Estimate
    kept: Estimate
    time_below: Estimate
    mean_rate: Estimate
    min_rate: Estimate
    a_min: float


def levels(values: list[Any]) -> list[Level]:
    """The levels of a parameter: its distinct values (numeric ones in order), or bins of many numbers."""
    keys = list(dict.fromkeys(_key(v) for v in values))
    numbers = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if len(numbers) != len(values):
        return [Level(_text(k), None, (k,)) for k in keys]
    distinct = sorted({float(v) for v in numbers})
    if len(distinct) <= MAX_LEVELS:
        return [Level(f"{x:g}", x, _given(numbers, [x])) for x in distinct]
    edges = np.quantile(distinct, np.linspace(0, 1, BINS + 1))
    out = []
    for i in range(BINS):
        inside = [x for x in distinct if edges[i] <= x and (x < edges[i + 1] or i == BINS - 1)]
        if inside:
            out.append(Level(f"{inside[0]:.4g} to {inside[-1]:.4g}", float(np.median(inside)),
                             _given(numbers, inside)))
    return out


def by_parameter(results: SweepResults, key: str) -> list[Group]:
    """The outcome at each level of one parameter, per system and flow (other parameters pooled)."""
    groups = []
    points_at: dict[str, list[dict[str, Any]]] = {}
    for point in results.points:
        points_at.setdefault(_key(point.get("parameters", {}).get(key)), []).append(point)
    for level in levels([p.get("parameters", {}).get(key) for p in results.points]):
        points = [p for v in level.values for p in points_at.get(v, [])]
        unplanned = sum(p.get("status") != "planned" for p in points)
        for system in results.systems:
            done = [t for t in results.trials if t.system == system and t.status == "finished"
                    and _key(t.values.get(key)) in level.values and t.outcome is not None]
            goal = wilson(sum(bool(t.outcome and t.outcome.get("task_done")) for t in done), len(done))
            for label in results.labels or [""]:
                flows = [f for t in done for f in (t.outcome or {}).get("flows", [])
                         if f.get("flow") == label]
                groups.append(Group(
                    level, system, label, len(done), len(points), unplanned, goal,
                    wilson(sum(f["time_below"] == 0 for f in flows), len(flows)),
                    t_mean([f["time_below"] for f in flows], floor=0.0),
                    t_mean([f["mean_rate"] for f in flows], floor=0.0),
                    t_mean([f["min_rate"] for f in flows], floor=0.0),
                    t_mean([f["a_min"] for f in flows]).value,
                ))
    return groups


def _key(value: Any) -> str:
    """A parameter value as a grouping key (JSON text, so 0.5 and 0.50 are one value)."""
    return json.dumps(value, sort_keys=True)


def _text(key: str) -> str:
    """A grouping key for people: text as it is, anything else as JSON."""
    value = json.loads(key)
    return value if isinstance(value, str) else key


def _given(numbers: list[Any], xs: list[float]) -> tuple[str, ...]:
    """The keys of the values as given (1 and 1.0 alike) that equal one of ``xs``."""
    wanted = set(xs)
    return tuple(dict.fromkeys(_key(v) for v in numbers if float(v) in wanted))
