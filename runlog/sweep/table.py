"""The sweep's table: one row per trial, the point's parameters and the trial's outcome.

Written as ``trials.csv`` (``pandas.read_csv`` reads it without options) and, when pyarrow is
installed (``pip install 'commsnav[cluster]'``), ``trials.parquet`` with the same columns.
Every trial the sweep asks for has a row, also those that did not run: ``status`` says
``finished``, ``infeasible`` / ``no_plan`` / ``invalid`` (the point has no plan; ``reason``
says why), ``failed`` (its worker died twice, or a bug) or ``pending`` (not run yet).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from commsnav.core.sweep import Sweep
from commsnav.runlog.sweep.store import SweepStore, write_atomic

POINT_COLUMNS = ("point", "design", "replicate", "seed")
OUTCOME_COLUMNS = ("system", "trial", "status", "reason", "goal_reached", "time_to_goal", "duration",
                   "collisions", "sensing_distance", "wall_time")
FLOW_COLUMNS = ("a_min", "mean_rate", "min_rate", "time_below", "fraction_above")
# per flow, what the rates are in: the stream's load (or saturate), the unit, frames/s delivered
UNIT_COLUMNS = ("load_fps", "rate_unit", "mean_delivered_fps")


def flow_columns(labels: list[str]) -> list[str]:
    """Per flow: ``a_min_LABEL``, ``mean_rate_LABEL``, ... (LABEL as in log.csv, e.g. sensing_ap).

    ``rate_unit_LABEL`` says what ``a_min``, ``mean_rate`` and ``min_rate`` are in (docs/run-format.md).
    """
    return [f"{name}_{label}" for label in labels for name in FLOW_COLUMNS + UNIT_COLUMNS]


def trial_rows(sweep: Sweep, store: SweepStore, labels: list[str]) -> list[dict[str, Any]]:
    """A row for every trial the sweep asks for, from the directory's files."""
    rows = []
    for point in sweep.points:
        record = store.point_record(point)
        plan_status = record["status"]
        for system in sweep.spec.systems:
            for trial in range(sweep.spec.trials):
                row: dict[str, Any] = {
                    "point": point.index, "design": point.design, "replicate": point.replicate,
                    "seed": point.seed, **{k: cell(v) for k, v in point.values.items()},
                    "system": system, "trial": trial,
                }
                meta = store.finished_trial(point.index, system, trial) if plan_status == "planned" else None
                if meta is not None:
                    row.update(status="finished", reason=None, **outcome_cells(meta, labels))
                elif plan_status in ("infeasible", "no_plan", "invalid", "failed", "error"):
                    row.update(status="failed" if plan_status == "error" else plan_status,
                               reason=record.get("reason") or None)
                else:
                    reason = store.failure(point, system, trial)
                    row.update(status="failed" if reason else "pending",
                               reason=reason.splitlines()[0] if reason else None)
                rows.append(row)
    return rows


def outcome_cells(meta: dict[str, Any], labels: list[str]) -> dict[str, Any]:
    """The outcome columns of a finished trial's run.json."""
    out = meta.get("outcome") or {}
    cells: dict[str, Any] = {
        "goal_reached": int(bool(out.get("task_done"))), "time_to_goal": out.get("time_to_goal"),
        "duration": out.get("duration"), "collisions": out.get("collisions"),
        "sensing_distance": out.get("sensing_distance"), "wall_time": meta.get("wall_time"),
    }
    flows = {f.get("flow"): f for f in out.get("flows", [])}
    declared = {f.get("label"): f for f in meta.get("flows", [])}
    for label in labels:
        stats = flows.get(label, {})
        flow = declared.get(label, {})
        cells[f"a_min_{label}"] = flow.get("a_min")
        for name in FLOW_COLUMNS[1:]:
            cells[f"{name}_{label}"] = stats.get(name)
        cells[f"load_fps_{label}"] = flow.get("load_fps")
        cells[f"rate_unit_{label}"] = flow.get("rate_unit")
        fps = stats.get("mean_delivered_fps")
        cells[f"mean_delivered_fps_{label}"] = fps if isinstance(fps, float) and math.isfinite(fps) else None
    return cells


def cell(value: Any) -> Any:
    """A parameter value as a table cell: numbers and text as they are, anything else as JSON."""
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    return json.dumps(value)


def header(sweep: Sweep, labels: list[str]) -> list[str]:
    """The table's columns, in order."""
    return [*POINT_COLUMNS, *sweep.spec.parameters, *OUTCOME_COLUMNS, *flow_columns(labels)]


def write_table(root: Path, columns: list[str], rows: list[dict[str, Any]]) -> list[Path]:
    """Write trials.csv, and trials.parquet when pyarrow is installed; returns what was written."""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows([{k: _csv_cell(row.get(k)) for k in columns} for row in rows])
    written = [root / "trials.csv"]
    write_atomic(written[0], text.getvalue().encode("utf-8"))
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        return written
    arrays = {}
    for k in columns:
        kind = _arrow_type(pa, rows, k)
        values = [_parquet_cell(row.get(k)) for row in rows]
        if kind == pa.string():
            values = [v if v is None or isinstance(v, str) else str(v) for v in values]
        arrays[k] = pa.array(values, type=kind)
    tmp = root / "trials.parquet.tmp"
    pq.write_table(pa.table(arrays), tmp)
    tmp.replace(root / "trials.parquet")
    written.append(root / "trials.parquet")
    return written


def _csv_cell(value: Any) -> Any:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return value


def _parquet_cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _arrow_type(pa: Any, rows: list[dict[str, Any]], key: str) -> Any:
    """One type per column: int64, float64, bool or string (as the CSV would be read)."""
    values = [row.get(key) for row in rows if row.get(key) is not None]
    if values and all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()
