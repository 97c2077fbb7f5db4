"""What an onboard agent writes: the run log in the simulator's format, plus radio.csv and flows.csv.

``log.csv``, ``routes.csv`` and ``run.json`` are :class:`commsnav.runlog.writer.RunLog`'s
(docs/run-format.md) with this robot's rows only; ``radio.csv`` has one row per round (who was
heard, RSSI, frames sent, lateness) and ``flows.csv`` one row per flow per round (the packet
counters of :class:`~.traffic.FlowTraffic`, the measured and the estimated rate). Every row is
appended and flushed in the round that made it, as whole rows. A log directory that already
holds a log (an agent restarted with the same ``-o``) is appended to, never overwritten: an
incomplete last row is cut off first, and a file that is a link or not a regular file is
refused.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.received import ReceivedMessage
from commsnav.core.metrics import RATE_UNIT_SLOT
from commsnav.core.mission.task import resolve_task
from commsnav.deploy.traffic import FLOW_COLUMNS
from commsnav.runlog.safewrite import RowFile
from commsnav.runlog.writer import ROUTE_THRESHOLD, RunLog, csv_text

if TYPE_CHECKING:
    from commsnav.deploy.agent import Agent

RADIO_COLUMNS = ("t", "robot", "heard", "rssi_dbm", "chunks", "late")


class _Csv:
    """A CSV that grows by whole rows (:class:`~commsnav.runlog.safewrite.RowFile`, resumed)."""

    def __init__(self, path: Path, header: tuple[str, ...]) -> None:
        self.file = RowFile(path, csv_text([header]), resume=True)

    def write(self, rows: list[list[Any]], batch: int | None = None) -> None:
        self.file.write(csv_text(rows), batch)

    def close(self) -> None:
        self.file.close()


class AgentLog:
    """An agent's log directory (see the module docstring)."""

    def __init__(self, directory: Path, agent: Agent, meta: dict[str, Any]) -> None:
        self.agent = agent
        self.directory = directory
        self.run = RunLog(directory, agent.labels, self._meta(meta), resume=True)
        self._radio = _Csv(directory / "radio.csv", RADIO_COLUMNS)
        self._flows = _Csv(directory / "flows.csv", FLOW_COLUMNS)

    def round(
        self,
        t: float,
        point: FloatArray,
        speed: float,
        held: bool,
        received: list[ReceivedMessage],
        late: float,
    ) -> None:
        """Append one round's rows to every file."""
        a = self.agent
        routing = a.state.routing
        row: list[Any] = [
            round(t, 4),
            a.robot,
            a.role,
            round(float(point[0]), 5),
            round(float(point[1]), 5),
            a.waypoint,
            round(speed, 4),
            int(held),
            0,
        ]
        for k, rate in enumerate(a.measured()):
            row += ["nan" if math.isnan(rate) else round(float(rate), 5), round(float(routing.margin[k]), 5)]
        routes = [
            [round(t, 4), a.labels[k], a.robot, a.ids[j], round(float(routing.alpha[j, k]), 4)]
            for j, k in zip(*np.nonzero(routing.alpha > ROUTE_THRESHOLD), strict=True)
        ]
        self.run.append([row], routes)
        heard = " ".join(a.ids[r.message.sender] for r in received)
        rssi = "" if a.stats.rssi_dbm is None or not received else a.stats.rssi_dbm
        self._radio.write([[round(t, 4), a.robot, heard, rssi, a.stats.chunks, round(late, 4)]])
        self._flows.write(a.traffic.rows(t, a.robot, a.labels, a.estimate()))

    def finish(self, status: str, **extra: Any) -> None:
        """Close the files with the run's status and statistics."""
        self._radio.close()
        self._flows.close()
        a = self.agent
        s = a.stats
        heard = {a.ids[j]: round(v, 3) for j, v in enumerate(a.heard_ratios()) if j != a.index}
        self.run.finish(
            status,
            None,
            events=s.notices,
            final_t=round(a.last_t, 4),
            final_position=a.last_point,
            final_alpha=a.state.routing.alpha,
            final_waypoint=a.waypoint,
            deploy={
                "rounds": s.rounds,
                "late_rounds": s.late,
                "held_rounds": s.held,
                "messages_sent": s.sent,
                "chunks_sent": s.chunks,
                "messages_heard": s.heard,
                "heard_ratio": heard,
                "rssi_dbm_last": s.rssi_dbm,
                "distance": round(s.distance, 4),
                "radio": a.radio.counters(),
                "statuses_relayed": s.statuses_relayed,
                "stopped_at_clock": s.stopped_at,
                "flows": a.traffic.summary(),
                **extra,
            },
        )

    def _meta(self, extra: dict[str, Any]) -> dict[str, Any]:
        a = self.agent
        m = a.mission
        task = resolve_task(m)
        return {
            "mission": m.name,
            "mission_file": m.source,
            "mission_digest": m.digest,
            "system": "hybrid",
            "mode": "deploy",
            "robot": a.robot,
            "role": a.role,
            "trial": 0,
            "seed": None,
            "plan_digest": a.plan.digest().hex(),
            "flows": [
                {"label": lab, "source": f.source, "destination": f.destination, "a_min": f.a_min,
                 "load_fps": f.load_fps, "rate_unit": RATE_UNIT_SLOT, "offered": "backlogged test pattern"}
                for lab, f in zip(a.labels, m.spec.flows, strict=True)
            ],
            "robots": [{"id": r.id, "role": r.role} for r in m.spec.robots],
            "task_robot": a.ids[task.robots[0]],
            "window": m.spec.simulation.window,
            "packet_rate": m.spec.simulation.packet_rate,
            "rate_hz": m.spec.controller.rate_hz,
            "point_offset": a.offset,
            "pose": a.pose_source.name,
            **extra,
        }
