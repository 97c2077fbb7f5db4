"""Run logs: a tidy CSV that grows by whole rows, flushed as the run goes, and a ``run.json``.

The same format is written by ``commsnav simulate`` and ``commsnav deploy`` and read by
``commsnav report`` (see docs/run-format.md). ``run.json`` is written when the run starts
(``status: running``) and rewritten when it ends, so a crash leaves a readable record.
"""

from __future__ import annotations

import csv
import io
import json
import platform
from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from commsnav.runlog import safewrite
from commsnav.runlog.files import to_jsonable

BASE_COLUMNS = ("t", "robot", "role", "x", "y", "waypoint", "speed", "stalled", "failed")
ROUTE_COLUMNS = ("t", "flow", "source", "target", "alpha")
ROUTE_THRESHOLD = 0.01  # routing shares below this are not logged


def columns(flow_labels: Sequence[str], extra: Sequence[str] = ()) -> list[str]:
    """CSV columns: the base ones, per flow its delivered rate and believed margin, then ``extra``."""
    cols = list(BASE_COLUMNS)
    for label in flow_labels:
        cols += [f"rate_{label}", f"margin_{label}"]
    return cols + list(extra)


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
    """One run's directory: ``log.csv``, ``routes.csv`` and ``run.json``.

    The CSVs are created new (an existing one is an error; ``resume`` continues it instead,
    for a robot agent restarted into its own directory) and grow by whole rows,
    flushed as they come and fsynced every ``SYNC_EVERY`` writes, so
    nothing written is lost when the process dies and a full disk never leaves half a row.
    ``run.json`` is replaced atomically each time it is written. ``extra_columns`` follow the
    flows' columns (the simulator's medium counters).

    Raises:
        DataError: the directory cannot be created, a log file exists already, or a write
            fails (naming the file).
    """

    SYNC_EVERY = 20

    def __init__(self, directory: Path, flow_labels: Sequence[str], meta: dict[str, Any],
                 resume: bool = False, extra_columns: Sequence[str] = ()) -> None:
        self.directory = directory
        safewrite.make_dirs(directory)
        self.csv_path = directory / "log.csv"
        self.routes_path = directory / "routes.csv"
        self.json_path = directory / "run.json"
        self.meta = {**meta, "status": "running", "started": _now(), "versions": versions()}
        self._cols = columns(flow_labels, extra_columns)
        self._file = safewrite.RowFile(self.csv_path, csv_text([self._cols]), resume)
        self._routes_file = safewrite.RowFile(self.routes_path, csv_text([ROUTE_COLUMNS]), resume)
        self._writes = 0
        self.write_meta()

    def append(self, rows: Iterable[Sequence[Any]], routes: Iterable[Sequence[Any]] = (),
               batch: int | None = None) -> None:
        """Append rows (in column order) and routing rows to the two CSVs, as whole rows.

        Args:
            rows: log.csv rows.
            routes: routes.csv rows.
            batch: the batch's number (increasing): a caller interrupted part way repeats the
                same batch, and what was written of it already is not written twice.
        """
        log_text, routes_text = csv_text(rows), csv_text(routes)
        self._file.write(log_text, batch)
        self._routes_file.write(routes_text, batch)
        self._writes += 1
        if self._writes % self.SYNC_EVERY == 0:
            self._file.sync()
            self._routes_file.sync()

    def write_meta(self) -> None:
        """(Re)write run.json atomically."""
        safewrite.atomic_write(self.json_path, json.dumps(to_jsonable(self.meta), indent=2) + "\n")

    def close(self) -> None:
        """Close the CSVs (fsynced); closing twice is fine."""
        self._file.close()
        self._routes_file.close()

    def finish(self, status: str, outcome: dict[str, Any] | None = None, **extra: Any) -> None:
        """Close the CSVs and record how the run ended in run.json.

        Raises:
            DataError: run.json cannot be written (the previous one is kept).
        """
        self.close()
        self.meta.update(status=status, finished=_now(), **extra)
        if outcome is not None:
            self.meta["outcome"] = outcome
        self.write_meta()


def csv_text(rows: Iterable[Sequence[Any]]) -> str:
    """Rows as CSV text (one newline per row), ready to be written whole."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
