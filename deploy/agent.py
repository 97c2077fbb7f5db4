"""The onboard agent: one robot's real-time loop around the controller the simulator runs.

Every ``1 / controller.rate_hz`` seconds of a monotonic clock: read the pose -> drain the
radio inbox -> :func:`commsnav.core.control.controller.step` (built by
:func:`commsnav.core.control.configs.controller_configs`, the simulator's own configuration) ->
broadcast the outbox -> command the base. Each round is appended (and flushed) to the run
log in the simulator's format (docs/run-format.md) with this robot's rows only, plus
``radio.csv`` (docs/deploy.md). A round that overruns its period is not repeated: the loop
skips to the next tick and counts it.

The log's ``rate_SRC_DST`` columns are only filled on the flow's destination, with an
*estimate* from the control traffic (the deploy has no data plane to measure):
``min(sum_j alpha_j,dest^k * p_j, sum_m alpha_src,m^k)``, the routing shares the neighbours
announce towards this robot times the share ``p_j`` of their broadcasts heard, capped by the
airtime the source announces for the flow (relays cannot pass on more than it sends; the cap
is left out while the source has not been heard). Elsewhere they are ``nan``. ``stalled`` is 1 in the
rounds the robot was held still for want of a fresh pose; ``failed`` is always 0 (a hardware
fault ends the run with ``status: failed``).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.configs import WaypointSchedule, controller_configs
from commsnav.core.control.controller import ControllerConfig, ControllerState, start_state, step
from commsnav.core.mission import Mission
from commsnav.core.mission.task import resolve_task
from commsnav.core.mission.team import flow_labels, routing_spec
from commsnav.core.planner.plan import Plan
from commsnav.core.safeio import RowFile
from commsnav.drivers.base import centre_pose, point_of
from commsnav.drivers.clock import Clock
from commsnav.drivers.localisation import PoseSource
from commsnav.drivers.radio import RadioLink
from commsnav.runlog.writer import ROUTE_THRESHOLD, RunLog, csv_text

RADIO_COLUMNS = ("t", "robot", "heard", "rssi_dbm", "chunks", "late")


class Base(Protocol):
    """What the agent needs from a robot base."""

    def command(self, velocity: FloatArray, theta: float, dt: float) -> FloatArray:
        """Drive the controlled point at ``velocity``; return the velocity achieved."""
        ...

    def stop(self) -> None:
        """Stop the motors."""
        ...


class StaticBase:
    """The base of a robot without motors (an access point on a tripod)."""

    def command(self, velocity: FloatArray, theta: float, dt: float) -> FloatArray:
        """Do nothing: the robot stays put."""
        return np.zeros(2)

    def stop(self) -> None:
        """Nothing to stop."""

    def odometry(self, pose: FloatArray) -> FloatArray:
        """The pose never changes."""
        return np.asarray(pose, dtype=np.float64).copy()


@dataclass
class AgentStats:
    """What one run of the loop did (for run.json)."""

    rounds: int = 0
    late: int = 0
    held: int = 0
    sent: int = 0
    chunks: int = 0
    heard: int = 0
    rssi_dbm: float | None = None
    distance: float = 0.0
    notices: list[dict[str, Any]] = field(default_factory=list)


class Agent:
    """One robot's loop (see the module docstring).

    Args:
        mission: the mission.
        plan: the plan every robot of the team runs.
        robot: this robot's id.
        radio: the radio link.
        base: the robot base.
        pose: the pose source (axle-centre poses).
        clock: the time source (monotonic; a scaled one in tests and dry runs).
        offset: distance of the controlled point ahead of the axle, m.
        log_dir: where to write the run log (None: no log).
        meta: extra run.json entries.
    """

    def __init__(
        self, mission: Mission, plan: Plan, robot: str, radio: RadioLink, base: Base, pose: PoseSource,
        clock: Clock, offset: float, log_dir: Path | None = None, meta: dict[str, Any] | None = None,
    ) -> None:
        self.mission, self.robot, self.radio, self.base, self.pose_source = mission, robot, radio, base, pose
        self.clock, self.offset = clock, offset
        self.index = mission.index(robot)
        self.ids = mission.ids
        self.role = mission.spec.robots[self.index].role
        schedule = WaypointSchedule.from_plan(plan)
        self.config: ControllerConfig = controller_configs(mission, schedule)[self.index]
        self.state: ControllerState = start_state(self.config)
        self.period = 1.0 / mission.spec.controller.rate_hz
        self.labels = flow_labels(mission)
        spec = routing_spec(mission)
        self.destinations = [f.destination for f in spec.flows]
        self.sources = [f.source for f in spec.flows]
        self.rows: dict[int, FloatArray] = {}  # latest routing row (N, K) heard from each robot
        self.stats = AgentStats()
        self.last_t = 0.0
        self.last_pose: FloatArray | None = None
        self.last_point: FloatArray | None = None
        self.log: RunLog | None = None
        self._radio_file: RowFile | None = None
        if log_dir is not None:
            self.log = RunLog(log_dir, self.labels, self._meta(plan, meta or {}))
            self._radio_file = RowFile(log_dir / "radio.csv", csv_text([RADIO_COLUMNS]))

    def run(self, duration: float, stop: threading.Event | None = None) -> str:
        """Run rounds until ``duration`` seconds have passed or ``stop`` is set.

        The motors are stopped on the way out, also when an exception (a hardware fault,
        Ctrl-C) ends the loop; the log is closed by :meth:`finish`.

        Args:
            duration: seconds of the agent's clock to run for.
            stop: set by another thread (or a signal handler) to end the loop early.

        Returns:
            ``finished`` or ``interrupted``.

        Raises:
            HardwareError: a device stopped answering.
        """
        t0 = self.clock.now()
        k = 0
        try:
            while k * self.period <= duration + 1e-9:
                if stop is not None and stop.is_set():
                    return "interrupted"
                late = self.clock.now() - (t0 + k * self.period)
                self.round(self.clock.now() - t0, late)
                k += 1
                now = self.clock.now()
                if now - t0 > k * self.period + self.period:  # overran: skip the missed ticks
                    self.stats.late += 1
                    k = int((now - t0) / self.period) + 1
                self.clock.sleep(t0 + k * self.period - self.clock.now())
            return "finished"
        finally:
            self.base.stop()

    def round(self, t: float, late: float = 0.0) -> None:
        """One round: pose, inbox, controller step, broadcast, motors, log."""
        pose = self.pose_source.read()
        held = pose is None
        if pose is None:
            pose = self.last_pose if self.last_pose is not None else self._start_pose()
        point = point_of(pose, self.offset)
        inbox = self.radio.drain()
        for msg in inbox:
            self.rows[msg.sender] = msg.alpha
        self.state, velocity, outbox = step(self.config, self.state, t, point, inbox)
        self.stats.chunks += self.radio.broadcast(outbox)
        self.stats.sent += 1
        # the wheels had the time since the last command to change speed (late rounds: longer)
        dt = self.period if self.stats.rounds == 0 else min(max(t - self.last_t, 0.0), 5 * self.period)
        achieved = self.base.command(np.zeros(2) if held else velocity, float(pose[2]), dt)
        if self.last_point is not None:
            self.stats.distance += float(np.linalg.norm(point - self.last_point))
        self.last_t, self.last_pose, self.last_point = t, pose, point
        self.stats.rounds += 1
        self.stats.held += int(held)
        self.stats.heard += len(inbox)
        if inbox:
            self.stats.rssi_dbm = self.radio.rssi()
        if self.log is not None:
            self._write(t, point, float(np.linalg.norm(achieved)), held, inbox, late)

    def rates(self) -> FloatArray:
        """Estimated delivered rate of each flow at this robot (nan where not the destination)."""
        routing = self.state.routing
        fresh = routing.nb_age < self.config.dual.max_stale
        ratio = np.array([self._ratio(j) for j in range(len(self.ids))]) * fresh
        est = ratio @ routing.nb_alpha_in  # (K,)
        for k, source in enumerate(self.sources):
            if source in self.rows:
                est[k] = min(est[k], float(self.rows[source][:, k].sum()))
        return np.where(np.array(self.destinations) == self.index, est, np.nan)

    def finish(self, status: str, **extra: Any) -> None:
        """Close the log with the run's status and statistics."""
        if self._radio_file is not None:
            self._radio_file.close()
            self._radio_file = None
        if self.log is None:
            return
        s = self.stats
        routing = self.state.routing
        heard = {self.ids[j]: round(self._ratio(j), 3) for j in range(len(self.ids)) if j != self.index}
        self.log.finish(
            status, None, events=s.notices, final_t=round(self.last_t, 4), final_position=self.last_point,
            final_alpha=routing.alpha, final_waypoint=self.state.curator.index,
            deploy={
                "rounds": s.rounds, "late_rounds": s.late, "held_rounds": s.held, "messages_sent": s.sent,
                "chunks_sent": s.chunks, "messages_heard": s.heard, "heard_ratio": heard,
                "rssi_dbm_last": s.rssi_dbm, "distance": round(s.distance, 4), "radio": self.radio.counters(),
                **extra,
            },
        )

    def notice(self, t: float, text: str) -> None:
        """Record an event for run.json."""
        self.stats.notices.append({"t": round(t, 3), "event": text})

    def _ratio(self, j: int) -> float:
        return 0.0 if j == self.index else float(self.radio.heard_ratio(j))

    def _start_pose(self) -> FloatArray:
        return centre_pose(self.mission.starts[self.index], 0.0, self.offset)

    def _write(
        self, t: float, point: FloatArray, speed: float, held: bool, inbox: list[Any], late: float
    ) -> None:
        assert self.log is not None
        routing = self.state.routing
        row: list[Any] = [
            round(t, 4), self.robot, self.role, round(float(point[0]), 5), round(float(point[1]), 5),
            int(self.state.curator.index), round(speed, 4), int(held), 0,
        ]
        for k, rate in enumerate(self.rates()):
            row += ["nan" if math.isnan(rate) else round(float(rate), 5), round(float(routing.margin[k]), 5)]
        routes = [
            [round(t, 4), self.labels[k], self.robot, self.ids[j], round(float(routing.alpha[j, k]), 4)]
            for j, k in zip(*np.nonzero(routing.alpha > ROUTE_THRESHOLD), strict=True)
        ]
        self.log.append([row], routes, self.stats.rounds)
        if self._radio_file is not None:
            heard = " ".join(self.ids[m.sender] for m in inbox)
            rssi = "" if self.stats.rssi_dbm is None or not inbox else self.stats.rssi_dbm
            chunks = self.stats.chunks
            radio_row = [round(t, 4), self.robot, heard, rssi, chunks, round(late, 4)]
            self._radio_file.write(csv_text([radio_row]), self.stats.rounds)

    def _meta(self, plan: Plan, extra: dict[str, Any]) -> dict[str, Any]:
        m = self.mission
        task = resolve_task(m)
        return {
            "mission": m.name, "mission_file": m.source, "mission_digest": m.digest, "system": "hybrid",
            "mode": "deploy", "robot": self.robot, "role": self.role, "trial": 0, "seed": None,
            "plan_digest": plan.mission.digest,
            "flows": [
                {"label": lab, "source": f.source, "destination": f.destination, "a_min": f.a_min}
                for lab, f in zip(self.labels, m.spec.flows, strict=True)
            ],
            "robots": [{"id": r.id, "role": r.role} for r in m.spec.robots],
            "task_robot": self.ids[task.robots[0]], "window": m.spec.simulation.window,
            "rate_hz": m.spec.controller.rate_hz, "point_offset": self.offset, "pose": self.pose_source.name,
            **extra,
        }
