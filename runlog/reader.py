"""Reading run directories written by ``commsnav simulate`` (docs/run-format.md).

A run directory is either a simulate output (``DIR/SYSTEM/trial-NN/``) or one trial directory
(``log.csv``, ``routes.csv``, ``run.json``). Every problem with a file is raised as
:class:`~commsnav.core.errors.DataError` naming the file and, where it is tied to one, the line.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from commsnav.core import safeio
from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.errors import DataError
from commsnav.core.metrics import RATE_UNIT_SLOT
from commsnav.runlog.files import read_json
from commsnav.runlog.meta import check_meta
from commsnav.runlog.writer import BASE_COLUMNS, ROUTE_COLUMNS

TRIAL_DIR = re.compile(r"trial-\d+$")
NUMERIC = ("t", "x", "y", "waypoint", "speed", "stalled", "failed")
DEFAULT_WINDOW = 2.0
COORDINATE_LIMIT = 1.0e5  # m, as in the mission schema
# the range of every numeric column that a report computes with
RANGES = {
    "t": (0.0, 1.0e7), "x": (-COORDINATE_LIMIT, COORDINATE_LIMIT), "y": (-COORDINATE_LIMIT, COORDINATE_LIMIT),
    "waypoint": (0.0, 1.0e7), "speed": (0.0, 1.0e3), "stalled": (0.0, 1.0), "failed": (0.0, 1.0),
    "rate": (0.0, 1.0e3),
    "fps": (0.0, 1.0e6),
}
FPS_PREFIXES = ("delivered_fps", "offered_fps")  # optional per-flow columns, frames per second


@dataclass(frozen=True)
class Routes:
    """The rows of a ``routes.csv`` as arrays (one entry per logged routing share).

    Attributes:
        t: (R,) time of the controller round.
        flow: (R,) flow index.
        source: (R,) robot index of the sender.
        target: (R,) robot index of the receiver.
        alpha: (R,) the time share.
    """

    t: FloatArray
    flow: IntArray
    source: IntArray
    target: IntArray
    alpha: FloatArray

    def at(self, t: float, n: int, k: int, tol: float = 1e-6) -> FloatArray:
        """The routing (N, N, K) in use at the logged round ``t`` (zeros if none was logged)."""
        lo = int(np.searchsorted(self.t, t - tol, side="left"))
        hi = int(np.searchsorted(self.t, t + tol, side="right"))
        alpha = np.zeros((n, n, k))
        alpha[self.source[lo:hi], self.target[lo:hi], self.flow[lo:hi]] = self.alpha[lo:hi]
        return alpha


@dataclass(frozen=True)
class TrialLog:
    """One trial: its run.json and the columns of its log.csv as arrays.

    Attributes:
        directory: the trial directory.
        meta: run.json's content.
        ids: robot ids in index order.
        roles: robot roles.
        labels: flow labels (``SRC_DST``).
        a_min: (K,) required rate of each flow.
        t: (T,) time of each controller round, s.
        positions: (T, N, 2) positions, m.
        waypoint: (T, N) waypoint indices.
        speed: (T, N) commanded speeds, m/s.
        stalled: (T, N) motor stall active.
        failed: (T, N) robot failed.
        rates: (T, K) delivered rate of each flow, in its ``rate_units``.
        margins: (T, N, K) believed margins.
        rate_units: (K,) unit of each flow's rate and a_min (run.json's ``rate_unit``; frames
            per slot for a log written before flows had a load).
        delivered_fps: (T, K) frames per second delivered over the window (NaN where the log
            has no ``delivered_fps_SRC_DST`` column).
        offered_fps: (T, K) frames per second offered over the window (NaN likewise).
    """

    directory: Path
    meta: dict[str, Any]
    ids: tuple[str, ...]
    roles: tuple[str, ...]
    labels: tuple[str, ...]
    a_min: FloatArray
    t: FloatArray
    positions: FloatArray
    waypoint: IntArray
    speed: FloatArray
    stalled: BoolArray
    failed: BoolArray
    rates: FloatArray
    margins: FloatArray
    rate_units: tuple[str, ...] = ()
    delivered_fps: FloatArray | None = None
    offered_fps: FloatArray | None = None
    _routes: list[Routes] = field(default_factory=list, repr=False, compare=False)

    @property
    def system(self) -> str:
        """The system that ran (hybrid, centralized, distributed)."""
        return str(self.meta["system"])

    @property
    def trial(self) -> int:
        """The trial number."""
        return int(self.meta.get("trial", 0))

    @property
    def window(self) -> float:
        """The delivered-rate window, s: the warm-up excluded from rate statistics."""
        return float(self.meta.get("window", DEFAULT_WINDOW))

    @property
    def task_index(self) -> int:
        """Index of the task (sensing) robot."""
        return self.ids.index(str(self.meta["task_robot"]))

    @property
    def event_flag(self) -> BoolArray:
        """(T,) whether any robot is stalled or failed."""
        return np.asarray((self.stalled | self.failed).any(axis=1), dtype=bool)

    def routes(self) -> Routes:
        """The routing shares of routes.csv (read once, on first use)."""
        if not self._routes:
            self._routes.append(read_routes(self.directory / "routes.csv", self.ids, self.labels))
        return self._routes[0]


def find_trials(run_dir: Path) -> list[Path]:
    """The trial directories of a run directory, sorted by system and trial.

    Raises:
        DataError: the directory is missing or holds no trial.
    """
    if not run_dir.exists():
        raise DataError(run_dir, 0, "no such directory")
    if not run_dir.is_dir():
        raise DataError(run_dir, 0, "not a directory (give a run directory written by commsnav simulate)")
    if (run_dir / "run.json").exists() or (run_dir / "log.csv").exists():
        return [run_dir]
    trials = sorted(
        p for p in run_dir.glob("*/trial-*") if p.is_dir() and TRIAL_DIR.search(p.name)
    )
    if not trials:
        raise DataError(
            run_dir, 0,
            "no trial found: expected SYSTEM/trial-NN/ directories with log.csv and run.json "
            "(docs/run-format.md), or a trial directory itself",
        )
    return trials


def read_meta(path: Path) -> dict[str, Any]:
    """Read and check a run.json (:mod:`commsnav.runlog.meta`).

    Raises:
        DataError: missing, not JSON, or a key a report needs missing or of the wrong type.
    """
    meta = read_json(path, "file not found (every trial directory has a run.json)")
    return check_meta(meta, path)


def read_trial(directory: Path) -> TrialLog:
    """Read one trial directory (run.json and log.csv; routes.csv is read when needed).

    Raises:
        DataError: a file is missing, truncated or garbled (naming the file and line).
    """
    meta = read_meta(directory / "run.json")
    ids = tuple(str(r["id"]) for r in meta["robots"])
    roles = tuple(str(r.get("role", "support")) for r in meta["robots"])
    labels = tuple(str(f["label"]) for f in meta["flows"])
    a_min = np.array([float(f["a_min"]) for f in meta["flows"]])
    units = tuple(str(f.get("rate_unit", RATE_UNIT_SLOT)) for f in meta["flows"])
    cols = _read_log(directory / "log.csv", ids, labels)
    n, k = len(ids), len(labels)
    ticks = len(cols["t"]) // n

    def grid(name: str) -> FloatArray:
        return np.asarray(cols[name].reshape(ticks, n), dtype=np.float64)

    return TrialLog(
        directory=directory, meta=meta, ids=ids, roles=roles, labels=labels, a_min=a_min,
        t=grid("t")[:, 0].copy(),
        positions=np.stack([grid("x"), grid("y")], axis=2),
        waypoint=grid("waypoint").astype(np.int64),
        speed=grid("speed"),
        stalled=grid("stalled") > 0.5,
        failed=grid("failed") > 0.5,
        rates=np.stack([grid(f"rate_{lab}")[:, 0] for lab in labels], axis=1).reshape(ticks, k),
        margins=np.stack([grid(f"margin_{lab}") for lab in labels], axis=2).reshape(ticks, n, k),
        rate_units=units,
        delivered_fps=_per_flow(cols, "delivered_fps", labels, ticks, n),
        offered_fps=_per_flow(cols, "offered_fps", labels, ticks, n),
    )


def _per_flow(cols: dict[str, FloatArray], prefix: str, labels: tuple[str, ...], ticks: int,
              n: int) -> FloatArray:
    """(T, K) an optional per-flow column (NaN for a flow whose column the log lacks)."""
    out = np.full((ticks, len(labels)), np.nan)
    for k, lab in enumerate(labels):
        name = f"{prefix}_{lab}"
        if name in cols:
            out[:, k] = cols[name].reshape(ticks, n)[:, 0]
    return out


def _lines(path: Path, what: str) -> list[str]:
    """The lines of a CSV (without newlines), refusing an incomplete last line."""
    missing = f"file not found (every trial directory has a {what})"
    text = safeio.read_text(path, safeio.LIMITS["log"], missing)
    if not text.strip():
        raise DataError(path, 1, "the file is empty (expected a header row)")
    lines = text.split("\n")
    if lines[-1] != "":
        raise DataError(path, len(lines), "the last line is incomplete: the file was cut short (truncated)")
    return [line.rstrip("\r") for line in lines[:-1]]


def _rows(path: Path, lines: list[str], required: list[str]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a CSV, every row with as many fields as the header."""
    reader = csv.reader(lines)
    try:  # csv.Error: a field over csv.field_size_limit() characters (a 10 MB line), a stray quote
        header = next(reader)
        missing = [c for c in required if c not in header]
        if missing:
            raise DataError(path, 1, f"missing column(s) {', '.join(missing)} (header: {','.join(header)})")
        rows = list(reader)
    except csv.Error as exc:
        raise DataError(path, reader.line_num, f"not a CSV row of a commsnav log: {exc}") from None
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise DataError(path, i + 2, f"expected {len(header)} fields, found {len(row)}")
    return header, rows


def _numbers(path: Path, header: list[str], rows: list[list[str]], name: str) -> FloatArray:
    """One column as floats; a value that is not a number is reported with its line."""
    c = header.index(name)
    values = [row[c] for row in rows]
    try:
        return np.asarray(values, dtype=np.float64)
    except ValueError:
        for i, value in enumerate(values):
            try:
                float(value)
            except ValueError:
                raise DataError(path, i + 2, f"column '{name}': {value!r} is not a number") from None
        raise  # pragma: no cover - numpy and float() disagree


def _read_log(path: Path, ids: tuple[str, ...], labels: tuple[str, ...]) -> dict[str, FloatArray]:
    """The numeric columns of a log.csv, checked row by row."""
    flow_cols = [f"{p}_{lab}" for lab in labels for p in ("rate", "margin")]
    header, rows = _rows(path, _lines(path, "log.csv"), list(BASE_COLUMNS) + flow_cols)
    n = len(ids)
    if not rows:
        raise DataError(path, 1, "no data rows after the header")
    c_robot = header.index("robot")
    for i, row in enumerate(rows):
        if row[c_robot] != ids[i % n]:
            raise DataError(
                path, i + 2,
                f"expected robot {ids[i % n]!r}, found {row[c_robot]!r} (one row per robot per round, "
                f"in run.json's robot order: {', '.join(ids)})",
            )
    if len(rows) % n:
        raise DataError(
            path, len(rows) + 1,
            f"the last round has {len(rows) % n} of {n} robots' rows: the file was cut short (truncated)",
        )
    flow_cols += [c for c in (f"{p}_{lab}" for lab in labels for p in FPS_PREFIXES) if c in header]
    cols = {name: _numbers(path, header, rows, name) for name in list(NUMERIC) + flow_cols}
    t = cols["t"].reshape(-1, n)
    bad = np.flatnonzero(np.any(t != t[:, :1], axis=1))
    if len(bad):
        i = int(bad[0])
        raise DataError(path, 2 + i * n, f"the rows of one round have different times ({t[i].tolist()})")
    back = np.flatnonzero(np.diff(t[:, 0]) <= 0)
    if len(back):
        i = int(back[0]) + 1
        raise DataError(path, 2 + i * n, f"time goes backwards or repeats: t={t[i, 0]} after {t[i - 1, 0]}")
    for name in flow_cols + list(NUMERIC):
        lo, hi = RANGES.get(name, (-math.inf, math.inf))
        if name.startswith("rate_"):
            lo, hi = RANGES["rate"]
        elif name.startswith(FPS_PREFIXES):
            lo, hi = RANGES["fps"]
        bad = np.flatnonzero(~(np.isfinite(cols[name]) & (cols[name] >= lo) & (cols[name] <= hi)))
        if len(bad):
            i = int(bad[0])
            within = f"a finite number in [{lo:g}, {hi:g}]" if math.isfinite(lo) else "finite"
            raise DataError(path, i + 2, f"column '{name}': {rows[i][header.index(name)]!r} is not {within}")
    return cols


def read_routes(path: Path, ids: tuple[str, ...], labels: tuple[str, ...]) -> Routes:
    """Read a routes.csv into arrays sorted by time.

    Raises:
        DataError: missing, truncated, garbled, or naming an unknown robot or flow.
    """
    header, rows = _rows(path, _lines(path, "routes.csv"), list(ROUTE_COLUMNS))
    index = {rid: i for i, rid in enumerate(ids)}
    flows = {lab: k for k, lab in enumerate(labels)}
    cols = {name: header.index(name) for name in ("flow", "source", "target")}
    coded: dict[str, list[int]] = {name: [] for name in cols}
    for i, row in enumerate(rows):
        for name, c in cols.items():
            table = flows if name == "flow" else index
            value = table.get(row[c])
            if value is None:
                kind = "flow" if name == "flow" else "robot"
                raise DataError(path, i + 2, f"column '{name}': unknown {kind} {row[c]!r}")
            coded[name].append(value)
    t = _numbers(path, header, rows, "t")
    alpha = _numbers(path, header, rows, "alpha")
    order = np.argsort(t, kind="stable")
    return Routes(
        t=t[order],
        flow=np.asarray(coded["flow"], dtype=np.int64)[order],
        source=np.asarray(coded["source"], dtype=np.int64)[order],
        target=np.asarray(coded["target"], dtype=np.int64)[order],
        alpha=alpha[order],
    )


def read_run(run_dir: Path) -> list[TrialLog]:
    """Every trial of a run directory.

    Raises:
        DataError: see :func:`find_trials` and :func:`read_trial`.
    """
    from commsnav.runlog.deployment import deployment_dirs, read_deployment

    if run_dir.is_dir() and not (run_dir / "run.json").exists() and deployment_dirs(run_dir):
        return [read_deployment(run_dir)]  # a deployment: one directory per robot, merged
    trials = find_trials(run_dir)
    if len(trials) == 1 and _is_robot_log(trials[0]):
        raise DataError(
            trials[0], 0,
            "one robot's log of a deployment: give the deployment's directory (every robot's ROBOT/ in it)",
        )
    return [read_trial(p) for p in trials]


def _is_robot_log(directory: Path) -> bool:
    try:
        meta = read_json(directory / "run.json", "")
    except DataError:
        return False
    return isinstance(meta, dict) and meta.get("mode") == "deploy"
