"""A sweep's directory: the run layout of ``commsnav simulate`` once per point, and the sweep's state.

::

    DIR/sweep.json                       the sweep, its engine, its state (docs/sweep.md)
    DIR/sweep.yaml                       the sweep file as given
    DIR/trials.csv, DIR/trials.parquet   one row per trial (runlog/sweep/table.py)
    DIR/point-000/point.json             the point's parameters, seed, plan status and failures
    DIR/point-000/plan.json              its plan (when it has one)
    DIR/point-000/summary.json           per-system summary, as simulate writes it
    DIR/point-000/SYSTEM/trial-NN/       log.csv, routes.csv, run.json (docs/run-format.md)

Every file is written whole to a temporary name and renamed, and a trial's run.json last, so
a sweep killed at any moment leaves finished files or none: running it again (resume) skips
the points planned or found infeasible and the trials whose run.json says ``finished``, and
runs the rest.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from commsnav.core.errors import DataError
from commsnav.core.sweep import Sweep, SweepPoint
from commsnav.runlog import safewrite
from commsnav.runlog.files import read_json, to_jsonable
from commsnav.runlog.sweep.tasks import PlanResult, TrialResult, unpack_csv

SWEEP_FORMAT = "commsnav-sweep"
SWEEP_VERSION = 1
PLAN_DONE = ("planned", "infeasible", "no_plan", "invalid")  # a point in one of these is not planned again


def write_atomic(path: Path, data: bytes) -> None:
    """Write a file whole, or leave the previous one (:func:`commsnav.runlog.safewrite.atomic_write`)."""
    safewrite.atomic_write(path, data)


def write_json(path: Path, value: Any) -> None:
    """Write JSON atomically (numpy values made plain)."""
    write_atomic(path, (json.dumps(to_jsonable(value), indent=2) + "\n").encode("utf-8"))


def is_sweep_dir(path: Path) -> bool:
    """Whether a directory holds a sweep (its sweep.json)."""
    return (path / "sweep.json").is_file()


class SweepStore:
    """Reading and writing one sweep's directory."""

    def __init__(self, root: Path, sweep: Sweep) -> None:
        self.root = root
        self.sweep = sweep
        self.width = max(3, len(str(len(sweep.points) - 1)))
        self.points: dict[int, dict[str, Any]] = {}

    def point_dir(self, index: int) -> Path:
        """``DIR/point-NNN``."""
        return self.root / f"point-{index:0{self.width}d}"

    def trial_dir(self, index: int, system: str, trial: int) -> Path:
        """``DIR/point-NNN/SYSTEM/trial-NN``, as simulate names trials."""
        return self.point_dir(index) / system / f"trial-{trial:02d}"

    def open(self, record: dict[str, Any]) -> None:
        """Start or resume: check that DIR holds this sweep (or nothing), and write sweep.json.

        Raises:
            DataError: DIR holds another sweep, or is not a sweep's directory.
        """
        path = self.root / "sweep.json"
        if path.exists():
            old = read_json(path)
            if not isinstance(old, dict) or old.get("format") != SWEEP_FORMAT:
                raise DataError(path, 0, "not a commsnav sweep.json")
            if old.get("fingerprint") != record["fingerprint"]:
                raise DataError(
                    path, 0, f"{self.root} holds another sweep ({old.get('name')}, or the same file changed "
                    "in its mission, parameters, design, seed or duration): give another -o DIR",
                )
            record = {**old, **record, "runs": [*old.get("runs", []), *record["runs"]]}
        elif self.root.exists() and any(self.root.iterdir()):
            raise DataError(self.root, 0, "exists and is not a sweep directory: give another -o DIR")
        self.root.mkdir(parents=True, exist_ok=True)
        write_atomic(self.root / "sweep.yaml", self.sweep.path.read_bytes())
        self.record = record
        write_json(path, record)

    def save_record(self, **changes: Any) -> None:
        """Update sweep.json."""
        self.record.update(changes)
        write_json(self.root / "sweep.json", self.record)

    def point_record(self, point: SweepPoint) -> dict[str, Any]:
        """The point's point.json (read once), or a fresh record."""
        if point.index not in self.points:
            path = self.point_dir(point.index) / "point.json"
            found = read_json(path) if path.is_file() else None
            fresh = {"point": point.index, "design": point.design, "replicate": point.replicate,
                     "seed": point.seed, "parameters": dict(point.values), "status": "pending",
                     "reason": "", "failed_trials": []}
            self.points[point.index] = found if isinstance(found, dict) else fresh
        return self.points[point.index]

    def plan_done(self, point: SweepPoint) -> bool:
        """Whether the point was planned, or found unplannable, in an earlier run."""
        record = self.point_record(point)
        if record["status"] == "planned":
            return (self.point_dir(point.index) / "plan.json").is_file()
        return record["status"] in PLAN_DONE

    def plan_text(self, point: SweepPoint) -> str:
        """The point's plan.json text."""
        return (self.point_dir(point.index) / "plan.json").read_text(encoding="utf-8")

    def finished_trial(self, point: int, system: str, trial: int) -> dict[str, Any] | None:
        """The run.json of a finished trial, or None."""
        path = self.trial_dir(point, system, trial) / "run.json"
        if not path.is_file():
            return None
        try:
            meta = read_json(path)
        except DataError:
            return None  # cut short: run it again
        return meta if isinstance(meta, dict) and meta.get("status") == "finished" else None

    def save_plan(self, point: SweepPoint, result: PlanResult) -> None:
        """Write the plan (if any), then point.json."""
        folder = self.point_dir(point.index)
        folder.mkdir(parents=True, exist_ok=True)
        if result.plan_text is not None:
            write_atomic(folder / "plan.json", result.plan_text.encode("utf-8"))
        record = self.point_record(point)
        record.update(status=result.status, reason=result.reason, detail=result.detail,
                      plan_wall_time=result.wall_time)
        write_json(folder / "point.json", record)

    def save_trial(self, point: SweepPoint, result: TrialResult) -> None:
        """Write a finished trial's log.csv, routes.csv and, last, run.json."""
        folder = self.trial_dir(point.index, result.system, result.trial)
        folder.mkdir(parents=True, exist_ok=True)
        write_atomic(folder / "log.csv", unpack_csv(result.log_csv))
        write_atomic(folder / "routes.csv", unpack_csv(result.routes_csv))
        write_json(folder / "run.json", result.meta)
        self._forget_failure(point, result.system, result.trial)

    def save_failure(self, point: SweepPoint, system: str | None, trial: int | None, reason: str) -> None:
        """Record in point.json that the point's plan (no system) or a trial failed."""
        folder = self.point_dir(point.index)
        folder.mkdir(parents=True, exist_ok=True)
        record = self.point_record(point)
        if system is None:
            record.update(status="failed", reason=reason)
        else:
            self._forget_failure(point, system, trial, write=False)
            record["failed_trials"].append({"system": system, "trial": trial, "reason": reason})
        write_json(folder / "point.json", record)

    def _forget_failure(self, point: SweepPoint, system: str, trial: int | None, write: bool = True) -> None:
        record = self.point_record(point)
        kept = [f for f in record["failed_trials"] if (f["system"], f["trial"]) != (system, trial)]
        if len(kept) != len(record["failed_trials"]):
            record["failed_trials"] = kept
            if write:
                write_json(self.point_dir(point.index) / "point.json", record)

    def failure(self, point: SweepPoint, system: str, trial: int) -> str | None:
        """Why a trial failed, if point.json says it did."""
        for f in self.point_record(point)["failed_trials"]:
            if (f["system"], f["trial"]) == (system, trial):
                return str(f["reason"])
        return None
