"""Per-system summary of trials, from their run.json outcomes (shared by simulate and report)."""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np

from commsnav.core.metrics import RATE_UNIT_SLOT

UNFINISHED = ("failed", "interrupted")  # run.json statuses of trials that did not finish


def _mean_sd(values: list[float]) -> tuple[float, float]:
    vals = [v for v in values if v is not None and math.isfinite(v)]
    if not vals:
        return float("nan"), float("nan")
    return float(np.mean(vals)), float(np.std(vals))


def summarise(metas: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Aggregate run.json contents per system."""
    by_system: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for meta in metas:
        by_system[meta["system"]].append(meta)
    table: dict[str, dict[str, Any]] = {}
    for system, runs in sorted(by_system.items()):
        # a trial that failed or was interrupted is not finished, even with an outcome recorded
        done = [r["outcome"] for r in runs if r.get("outcome") and r.get("status") not in UNFINISHED]
        flows = [f for o in done for f in o["flows"]]
        table[system] = {
            "trials": len(runs),
            "finished": len(done),
            "goal_reached": sum(bool(o["task_done"]) for o in done),
            "time_to_goal": _mean_sd([o["time_to_goal"] for o in done if o["task_done"]]),
            "mean_rate": _mean_sd([f["mean_rate"] for f in flows]),
            "min_rate": _mean_sd([f["min_rate"] for f in flows]),
            "worst_rate": min((f["min_rate"] for f in flows if f["min_rate"] is not None),  # None: no rate
                              default=float("nan")),
            "time_below": _mean_sd([f["time_below"] for f in flows]),
            "fraction_above": _mean_sd([f["fraction_above"] for f in flows]),
            "collisions": sum(int(o["collisions"]) for o in done),
            "a_min": sorted({f["a_min"] for f in flows}),
            "control_share": _mean_sd([s for s in (_control_share(r) for r in runs) if s is not None]),
            "delivered_fps": _mean_sd([f.get("mean_delivered_fps") for f in flows]),
            "rate_units": _rate_units(runs),
        }
        if any("below_near" in o for o in done):
            table[system]["below_near"] = _below_near(done)
    return table


def _rate_units(runs: list[dict[str, Any]]) -> dict[str, str]:
    """Per flow label, the unit of its rate and a_min, and the load its source offered.

    E.g. ``{"sensing_ap": "share of the stream (15 frames/s offered)"}``; a run.json written
    before flows had a load says nothing, and its rates are frames per slot.
    """
    out: dict[str, str] = {}
    for meta in runs:
        for flow in meta.get("flows", []):
            unit = str(flow.get("rate_unit", RATE_UNIT_SLOT))
            load = flow.get("load_fps", "saturate")
            offered = "backlogged source" if isinstance(load, str) else f"{float(load):g} frames/s offered"
            out.setdefault(str(flow.get("label", "?")), f"{unit} ({offered})")
    return out


def _control_share(meta: dict[str, Any]) -> float | None:
    """Share of a trial's transmissions that carried control frames (None without a medium)."""
    medium = meta.get("medium")
    counters = medium.get("counters") if isinstance(medium, dict) else None
    if not isinstance(counters, dict) or not counters:
        return None  # no medium, or a run.json checked by runlog.meta has none
    control = sum(int(c.get("control_slots", 0)) for c in counters.values())
    total = control + sum(int(c.get("data_slots", 0)) for c in counters.values())
    return control / total if total else None


def _below_near(outcomes: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per flow, over trials: the share of time below a_min and its seconds by location."""
    out: dict[str, dict[str, Any]] = {}
    for o in outcomes:
        for label, seconds in o.get("below_near", {}).items():
            entry = out.setdefault(label, {"seconds": {}, "fractions": []})
            for name, sec in seconds.items():
                entry["seconds"][name] = entry["seconds"].get(name, 0.0) + float(sec)
            entry["fractions"] += [1.0 - f["fraction_above"] for f in o["flows"] if f["flow"] == label]
    return {label: {"seconds": e["seconds"], "fraction_below": _mean_sd(e["fractions"])[0]}
            for label, e in out.items()}
