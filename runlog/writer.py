"""Run logs: a tidy CSV appended and flushed as the run goes, and a ``run.json``.

The same format is written by ``commsnav simulate`` and ``commsnav deploy`` and read by
``commsnav report`` (see docs/run-format.md). ``run.json`` is written when the run starts
(``status: running``) and rewritten when it ends, so a crash leaves a readable record.
"""

from __future__ import annotations

import csv
import json
import os
import platform
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

from commsnav.runlog.files import to_jsonable

BASE_COLUMNS = ("t", "robot", "role", "x", "y", "waypoint", "speed", "stalled", "failed")
ROUTE_COLUMNS = ("t", "flow", "source", "target", "alpha")
ROUTE_THRESHOLD = 0.01  # routing shares below this are not logged


def columns(flow_labels: Sequence[str]) -> list[str]:
    """CSV columns: the base ones, then per flow its delivered rate and believed margin."""
    cols = list(BASE_COLUMNS)
    for label in flow_labels:
        cols += [f"rate_{label}", f"margin_{label}"]
    return cols


def versions() -> dict[str, str]:
    """Versions of commsnav and the libraries that shape results."""
    out = {"python": platform.python_version()}
    for pkg in ("commsnav", "numpy", "scipy", "clarabel", "ompl", "shapely"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


class RunLog:
    """One run's directory: ``log.csv`` and ``run.json``.

    Rows are appended and flushed (and fsynced every ``sync_every`` writes) as they come, so
    nothing written is lost when the process dies.
    """

    def __init__(self, directory: Path, flow_labels: Sequence[str], meta: dict[str, Any]) -> None:
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        self.csv_path = directory / "log.csv"
        self.routes_path = directory / "routes.csv"
        self.json_path = directory / "run.json"
        self.meta = {**meta, "status": "running", "started": _now(), "versions": versions()}
        self._cols = columns(flow_labels)
        self._file: TextIO = self.csv_path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if self.csv_path.stat().st_size == 0:
            self._writer.writerow(self._cols)
            self._file.flush()
        self._routes_file: TextIO = self.routes_path.open("a", newline="")
        self._routes = csv.writer(self._routes_file)
        if self.routes_path.stat().st_size == 0:
            self._routes.writerow(ROUTE_COLUMNS)
            self._routes_file.flush()
        self._writes = 0
        self.write_meta()

    def append(self, rows: Iterable[Sequence[Any]], routes: Iterable[Sequence[Any]] = ()) -> None:
        """Append rows (in column order) and routing rows, and flush them to the files."""
        self._writer.writerows(rows)
        self._routes.writerows(routes)
        self._file.flush()
        self._routes_file.flush()
        self._writes += 1
        if self._writes % 20 == 0:
            os.fsync(self._file.fileno())
            os.fsync(self._routes_file.fileno())

    def write_meta(self) -> None:
        """(Re)write run.json atomically."""
        tmp = self.json_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(to_jsonable(self.meta), indent=2) + "\n")
        tmp.replace(self.json_path)

    def finish(self, status: str, outcome: dict[str, Any] | None = None, **extra: Any) -> None:
        """Close the CSV and record how the run ended."""
        for handle in (self._file, self._routes_file):
            handle.flush()
            os.fsync(handle.fileno())
            handle.close()
        self.meta.update(status=status, finished=_now(), **extra)
        if outcome is not None:
            self.meta["outcome"] = outcome
        self.write_meta()


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
