"""A deployment's output directory read as one trial of the whole team (``commsnav report DIR``).

A deploy writes one directory per robot: ``DIR/ROBOT/`` with that robot's own rows of
``log.csv`` and ``routes.csv`` and a ``run.json`` whose ``mode`` is ``deploy`` (a rehearsal
writes them side by side; after a real deployment, copy each robot's directory beside the
base's). :func:`read_deployment` merges them into one :class:`~.reader.TrialLog` in the
simulator's layout, so the report is the one a simulation gets:

* the rounds are every time any robot logged (the team shares one mission clock, and rounds
  fall on multiples of the controller period); a robot's value at a round is its own row of
  that round, else its latest earlier row (a skipped, late round), else its first;
* a robot with no row within :data:`MAX_GAP` seconds of a round (its agent not running: killed,
  restarting, not yet started) is marked ``failed`` for that round, as the simulator marks a
  failed robot;
* each flow's delivered rate comes from its destination's log (the measured rate, filled there
  only); each robot's margins and routing from its own;
* the outcome is recomputed from the merged log with the simulator's own functions: the task's
  progress (:func:`commsnav.core.mission.task.update_progress` on the logged positions), the
  duration, the task robot's distance and the flow statistics. Collisions are not measured on
  robots: the outcome says 0 and ``collisions_measured`` is false (the report notes it).
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core import metrics
from commsnav.core.arrays import FloatArray
from commsnav.core.errors import CommsnavError, DataError
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.task import resolve_task, start_progress, update_progress
from commsnav.runlog.files import read_json
from commsnav.runlog.meta import check_meta
from commsnav.runlog.reader import (
    NUMERIC,
    RANGES,
    Routes,
    TrialLog,
    _lines,
    _numbers,
    _rows,
    read_routes,
)
from commsnav.runlog.writer import BASE_COLUMNS

MAX_GAP = 1.0  # s without a row of its own after which a robot counts as not running
PER_ROBOT = ("final_alpha", "final_position", "final_formation")  # shaped for one robot, not a team


def deployment_dirs(run_dir: Path) -> dict[str, Path]:
    """The robots' directories of a deployment directory, by robot id (empty when it is not one)."""
    out: dict[str, Path] = {}
    try:
        subdirs = sorted(p for p in run_dir.iterdir() if p.is_dir() and (p / "run.json").is_file())
    except OSError:
        return out
    for sub in subdirs:
        try:
            meta = read_json(sub / "run.json", "")
        except DataError:
            continue
        if isinstance(meta, dict) and meta.get("mode") == "deploy" and isinstance(meta.get("robot"), str):
            out[meta["robot"]] = sub
    return out


def read_deployment(run_dir: Path) -> TrialLog:
    """Merge a deployment's robots' logs into one trial (see the module docstring).

    Raises:
        DataError: a robot's directory is missing, or one of its files is truncated or garbled.
    """
    dirs = deployment_dirs(run_dir)
    metas = {rid: _robot_meta(d / "run.json") for rid, d in dirs.items()}
    first = next(iter(metas.values()))
    ids = tuple(str(r["id"]) for r in first["robots"])
    missing = [rid for rid in ids if rid not in dirs]
    if missing:
        raise DataError(
            run_dir, 0,
            f"no log of {', '.join(missing)}: copy every robot's directory (ROBOT/ with run.json and "
            "log.csv) into the deployment's directory",
        )
    roles = tuple(str(r.get("role", "support")) for r in first["robots"])
    labels = tuple(str(f["label"]) for f in first["flows"])
    logs = {rid: _robot_log(dirs[rid] / "log.csv", rid, labels) for rid in ids}
    t = np.unique(np.concatenate([log["t"] for log in logs.values()]))
    n, k, ticks = len(ids), len(labels), len(t)
    grid = {name: np.zeros((ticks, n)) for name in ("x", "y", "waypoint", "speed", "stalled", "failed")}
    margins = np.zeros((ticks, n, k))
    rates = np.full((ticks, k), np.nan)
    dest = [str(f.get("destination")) for f in first["flows"]]
    if not set(dest) <= set(ids):
        where = dirs[next(iter(dirs))] / "run.json"
        raise DataError(where, 0, f"a flow's destination is not one of the robots: {dest}")
    for i, rid in enumerate(ids):
        log = logs[rid]
        row = np.clip(np.searchsorted(log["t"], t, side="right") - 1, 0, len(log["t"]) - 1)
        for name in grid:
            grid[name][:, i] = log[name][row]
        grid["failed"][:, i] = np.maximum(grid["failed"][:, i], np.abs(log["t"][row] - t) > MAX_GAP)
        for f, lab in enumerate(labels):
            margins[:, i, f] = log[f"margin_{lab}"][row]
            if dest[f] == rid:
                rates[:, f] = log[f"rate_{lab}"][row]
    for f, lab in enumerate(labels):
        if not np.isfinite(rates[:, f]).all():
            path = dirs[dest[f]] / "log.csv"
            raise DataError(path, 0, f"column 'rate_{lab}': not a number on the flow's destination {dest[f]}")
    routes = _merged_routes([dirs[rid] / "routes.csv" for rid in ids], ids, labels)
    positions = np.stack([grid["x"], grid["y"]], axis=2)
    meta = _team_meta(first, metas, ids, labels, t, positions, rates, routes)
    return TrialLog(
        directory=run_dir, meta=meta, ids=ids, roles=roles, labels=labels,
        a_min=np.array([float(f["a_min"]) for f in first["flows"]]), t=t, positions=positions,
        waypoint=grid["waypoint"].astype(np.int64), speed=grid["speed"], stalled=grid["stalled"] > 0.5,
        failed=grid["failed"] > 0.5, rates=rates, margins=margins, _routes=[routes],
    )


def _robot_meta(path: Path) -> dict[str, Any]:
    meta = read_json(path, "file not found")
    if not isinstance(meta, dict):
        raise DataError(path, 0, f"expected a JSON object, got {type(meta).__name__}")
    check_meta({key: v for key, v in meta.items() if key not in PER_ROBOT}, path)
    return meta


def _robot_log(path: Path, robot: str, labels: tuple[str, ...]) -> dict[str, FloatArray]:
    """One robot's log.csv: its own rows, times increasing (a rate is NaN where it is not measured)."""
    flow_cols = [f"{p}_{lab}" for lab in labels for p in ("rate", "margin")]
    header, rows = _rows(path, _lines(path, "log.csv"), list(BASE_COLUMNS) + flow_cols)
    if not rows:
        raise DataError(path, 1, "no data rows after the header")
    c_robot = header.index("robot")
    for i, row in enumerate(rows):
        if row[c_robot] != robot:
            raise DataError(path, i + 2, f"expected robot {robot!r} (its own log), found {row[c_robot]!r}")
    cols = {name: _numbers(path, header, rows, name) for name in list(NUMERIC) + flow_cols}
    for name, values in cols.items():
        lo, hi = (-math.inf, math.inf) if name.startswith("margin_") else RANGES[
            "rate" if name.startswith("rate_") else name]
        ok = (values >= lo) & (values <= hi) & np.isfinite(values)
        if name.startswith("rate_"):
            ok |= np.isnan(values)
        bad = np.flatnonzero(~ok)
        if len(bad):
            i = int(bad[0])
            raise DataError(path, i + 2, f"column '{name}': {rows[i][header.index(name)]!r} is out of range")
    back = np.flatnonzero(np.diff(cols["t"]) <= 0)
    if len(back):
        i = int(back[0]) + 1
        when = f"t={cols['t'][i]} after {cols['t'][i - 1]}"
        raise DataError(path, i + 2, f"time goes backwards or repeats: {when}")
    return cols


def _merged_routes(paths: list[Path], ids: tuple[str, ...], labels: tuple[str, ...]) -> Routes:
    parts = [read_routes(p, ids, labels) for p in paths]
    t = np.concatenate([r.t for r in parts])
    order = np.argsort(t, kind="stable")
    return Routes(
        t=t[order],
        flow=np.concatenate([r.flow for r in parts])[order],
        source=np.concatenate([r.source for r in parts])[order],
        target=np.concatenate([r.target for r in parts])[order],
        alpha=np.concatenate([r.alpha for r in parts])[order],
    )


def _team_meta(
    first: dict[str, Any], metas: dict[str, dict[str, Any]], ids: tuple[str, ...], labels: tuple[str, ...],
    t: FloatArray, positions: FloatArray, rates: FloatArray, routes: Routes,
) -> dict[str, Any]:
    """The merged trial's run.json: the robots' shared keys, their statuses, the recomputed outcome."""
    statuses = {rid: metas[rid].get("status") for rid in ids}
    a_min = [float(f["a_min"]) for f in first["flows"]]
    window = float(first.get("window", 2.0))
    task_index = ids.index(str(first["task_robot"]))
    done = _task_done_at(first, t, positions)
    outcome: dict[str, Any] = {} if done is None else {  # no mission to judge the task: no outcome
        "task_done": math.isfinite(done), "time_to_goal": done if math.isfinite(done) else None,
        "duration": float(t[-1]), "collisions": 0,
        "sensing_distance": metrics.path_length(positions[:, task_index]),
        "flows": [asdict(metrics.flow_statistics(t, rates[:, f], a_min[f], window, lab))
                  for f, lab in enumerate(labels)],
    }
    meta = {key: v for key, v in first.items() if key not in PER_ROBOT and key not in ("robot", "role")}
    last = routes.at(float(routes.t[-1]), len(ids), len(labels)) if len(routes.t) else None
    meta.update(
        trial=0,
        system=str(first.get("system", "hybrid")),
        status="finished" if all(s == "finished" for s in statuses.values()) else "partial",
        robot_status=statuses,
        outcome=outcome or None,
        collisions_measured=False,
        final_t=float(t[-1]),
        final_formation=positions[-1].tolist(),
        final_alpha=None if last is None else last.tolist(),
        robot_meta={rid: {key: metas[rid].get(key) for key in ("status", "final_waypoint", "events")}
                    for rid in ids},
    )
    return meta


def _task_done_at(meta: dict[str, Any], t: FloatArray, positions: FloatArray) -> float | None:
    """When the merged log's positions complete the mission's task (inf: never; None: no mission)."""
    mission = None
    for source in (meta.get("mission_file"), meta.get("mission")):
        if source:
            try:
                mission = load_mission(str(source))
                break
            except CommsnavError:
                continue
    if mission is None:
        return None
    task = resolve_task(mission)
    progress = start_progress(task)
    for i in range(len(t)):
        progress = update_progress(task, progress, float(t[i]), positions[i])
        if progress.done:
            return float(progress.done_at)
    return math.inf
