"""The onboard agent: one robot's real-time loop around the controller the simulator runs.

Every ``1 / controller.rate_hz`` seconds of mission time: take the radio's control frames
(stop, flow packets, the base's requests) -> read the pose -> drain the neighbour messages ->
:func:`commsnav.core.control.controller.step` (built by
:func:`commsnav.core.control.configs.controller_configs`, the simulator's own configuration) ->
broadcast the outbox -> forward the flows' packets for this round's slots with the routing
just computed (:mod:`.traffic`) -> command the base. Each round is appended (and flushed) to
the run log (:mod:`.agent_log`). A round that overruns its period is not repeated: the loop
skips to the next tick and counts it.

Mission time is shared by the team: the base's START says when it is 0 (or, for a robot that
rejoins, what it is now), so every robot's ``t`` in the logs is the same clock. A STOP from the
base (or repeated by a teammate) stops the motors in the round it arrives, is repeated once,
and ends the loop (status ``stopped``); the log is kept.

The log's ``rate_SRC_DST`` columns are filled on the flow's destination with the delivered
rate *measured* on the flow's own packets (:class:`~.traffic.FlowTraffic`); ``flows.csv``
also has the old control-traffic *estimate*, ``min(sum_j alpha_j,dest^k * p_j, sum_m
alpha_src,m^k)``: the shares the neighbours announce towards this robot times the share
``p_j`` of their broadcasts heard, capped by what the source announces.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.control.configs import controller_configs
from commsnav.core.control.controller import ControllerConfig, ControllerState, start_state, step
from commsnav.core.control.curator import CuratorState
from commsnav.core.control.received import ReceivedMessage
from commsnav.core.kinematics import centre_pose, point_of
from commsnav.core.mission import Mission
from commsnav.core.mission.team import flow_labels, routing_spec
from commsnav.deploy.agent_log import AgentLog
from commsnav.deploy.plans import own_schedule
from commsnav.deploy.traffic import FlowTraffic
from commsnav.deploy.wire import FLOW, RUNNING, STATUS, STOP, RobotPlan, Status, Stop, WireError
from commsnav.drivers.clock import Clock
from commsnav.drivers.localisation import PoseSource
from commsnav.drivers.radio_link import ControlFrame, RadioLink

STATUS_EVERY = 1.0  # seconds between a robot's STATUS reports


class Base(Protocol):
    """What the agent needs from a robot base."""

    def command(self, velocity: FloatArray, theta: float, dt: float) -> FloatArray:
        """Drive the controlled point at ``velocity``; return the velocity achieved."""
        ...

    def stop(self) -> None:
        """Stop the motors."""
        ...


class Duties(Protocol):
    """Extra work a robot does in its rounds (the base station's, or a robot's plan re-acks)."""

    def on_frame(self, cf: ControlFrame, t: float) -> None:
        """A control frame this loop does not handle itself."""
        ...

    def on_round(self, t: float) -> None:
        """Once per round, after the controller step."""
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
    statuses_relayed: int = 0
    rssi_dbm: float | None = None
    distance: float = 0.0
    stopped_at: float | None = None
    notices: list[dict[str, Any]] = field(default_factory=list)


@dataclass(frozen=True)
class TrafficOptions:
    """How the flows' packets are made and delivered (the deploy command's options)."""

    packet_size: int | None = None
    udp_in: dict[int, int] = field(default_factory=dict)
    udp_out: dict[int, int] = field(default_factory=dict)
    seed: int | None = None


class Agent:
    """One robot's loop (see the module docstring).

    Args:
        mission: the mission.
        plan: this robot's waypoints and times.
        robot: this robot's id.
        radio: the radio link.
        base: the robot base.
        pose: the pose source (axle-centre poses).
        clock: the time source (monotonic; a scaled one in tests and dry runs).
        offset: distance of the controlled point ahead of the axle, m.
        log_dir: where to write the run log (None: no log).
        meta: extra run.json entries.
        traffic: the flows' packets (default: test patterns).
        duties: extra work per round and frame (the base station's).
    """

    def __init__(
        self,
        mission: Mission,
        plan: RobotPlan,
        robot: str,
        radio: RadioLink,
        base: Base,
        pose: PoseSource,
        clock: Clock,
        offset: float,
        log_dir: Path | None = None,
        meta: dict[str, Any] | None = None,
        traffic: TrafficOptions | None = None,
        duties: Duties | None = None,
    ) -> None:
        self.mission, self.robot, self.radio, self.base, self.pose_source = mission, robot, radio, base, pose
        self.clock, self.offset, self.plan, self.duties = clock, offset, plan, duties
        self.index = mission.index(robot)
        self.ids = mission.ids
        self.role = mission.spec.robots[self.index].role
        self.config: ControllerConfig = controller_configs(mission, own_schedule(mission, self.index, plan))[
            self.index
        ]
        self.state: ControllerState = start_state(self.config)
        self.period = 1.0 / mission.spec.controller.rate_hz
        self.labels = flow_labels(mission)
        spec = routing_spec(mission)
        self.destinations = [f.destination for f in spec.flows]
        self.sources = [f.source for f in spec.flows]
        opts = traffic or TrafficOptions()
        sim = mission.spec.simulation
        self.traffic = FlowTraffic(
            self.index,
            [(f.source, f.destination) for f in spec.flows],
            sim.packet_rate,
            sim.window,
            radio,
            np.random.default_rng(opts.seed),
            opts.packet_size,
            opts.udp_in,
            opts.udp_out,
            lag=int(np.ceil(sim.packet_rate / mission.spec.controller.rate_hz - 1e-9)),  # one round's slots
        )
        self.rows: dict[int, FloatArray] = {}  # latest routing row (N, K) heard from each robot
        self.received: list[ReceivedMessage] = []  # this round's messages with seq and RSSI
        self.stats = AgentStats()
        self.last_t = 0.0
        self.last_pose: FloatArray | None = None
        self.last_point: FloatArray | None = None
        self.stopped = False
        self._relayed: set[tuple[int, int]] = set()
        self._stops_seen: set[int] = set()
        self._status_seq = 0
        self._next_status = 0.0
        self._slot_t: float | None = None
        self.log = None if log_dir is None else AgentLog(log_dir, self, meta or {})

    @property
    def is_base(self) -> bool:
        """Whether this agent is the base station's (it collects STATUS instead of relaying it)."""
        return bool(getattr(self.duties, "is_base", False))

    @property
    def waypoint(self) -> int:
        """The curator's current waypoint."""
        return int(self.state.curator.index)

    def resume_at(self, waypoint: int, t: float) -> None:
        """Continue from ``waypoint`` (a robot that rejoins the mission), issued at mission time ``t``."""
        w = max(0, min(int(waypoint), len(self.plan.times) - 1))
        self.state = replace(self.state, curator=CuratorState(index=w, issued_at=float(t)))

    def run(self, duration: float, stop: threading.Event | None = None, t0: float | None = None) -> str:
        """Run rounds until mission time ``duration``, a STOP, or ``stop`` is set.

        The motors are stopped on the way out, also when an exception (a hardware fault,
        Ctrl-C) ends the loop; the log is closed by :meth:`finish`.

        Args:
            duration: mission time to run until, s.
            stop: set by another thread (or a signal handler) to end the loop early.
            t0: the clock's time at mission time 0 (default: now).

        Returns:
            ``finished``, ``stopped`` (a STOP from the base) or ``interrupted``.

        Raises:
            HardwareError: a device stopped answering.
        """
        t0 = self.clock.now() if t0 is None else t0
        k = max(
            0, int(np.ceil((self.clock.now() - t0) / self.period - 0.5))
        )  # a tick under half a period late runs
        try:
            while k * self.period <= duration + 1e-9:
                self.clock.sleep(t0 + k * self.period - self.clock.now())
                if stop is not None and stop.is_set():
                    return "interrupted"
                late = self.clock.now() - (t0 + k * self.period)
                self.round(k * self.period, late)
                if self.stopped:
                    return "stopped"
                k += 1
                now = self.clock.now()
                if now - t0 > k * self.period + self.period:  # overran: skip the missed ticks
                    self.stats.late += 1
                    k = int((now - t0) / self.period) + 1
            return "finished"
        finally:
            self.base.stop()

    def round(self, t: float, late: float = 0.0) -> None:
        """One round: control frames, pose, inbox, controller step, broadcast, flows, motors, log."""
        for cf in self.radio.take():
            self._on_frame(cf, t)
        if self.stopped:
            self.base.stop()
        pose = self.pose_source.read()
        held = pose is None or self.stopped
        if pose is None:
            pose = self.last_pose if self.last_pose is not None else self._start_pose()
        point = point_of(pose, self.offset)
        self.received = self.radio.drain()
        inbox = [r.message for r in self.received]
        for msg in inbox:
            self.rows[msg.sender] = msg.alpha
        self.state, velocity, outbox = step(self.config, self.state, t, point, self.received)
        if not self.stopped:
            self.stats.chunks += self.radio.broadcast(outbox)
            self.stats.sent += 1
            self.traffic.advance(t if self._slot_t is None else self._slot_t, t, self.state.routing.alpha)
            self._slot_t = t
        # the wheels had the time since the last command to change speed (late rounds: longer)
        dt = self.period if self.stats.rounds == 0 else min(max(t - self.last_t, 0.0), 5 * self.period)
        achieved = (
            np.zeros(2)
            if self.stopped
            else self.base.command(np.zeros(2) if held else velocity, float(pose[2]), dt)
        )
        if self.last_point is not None:
            self.stats.distance += float(np.linalg.norm(point - self.last_point))
        self.last_t, self.last_pose, self.last_point = t, pose, point
        self.stats.rounds += 1
        self.stats.held += int(held)
        self.stats.heard += len(inbox)
        if inbox:
            self.stats.rssi_dbm = self.radio.rssi()
        if not self.stopped:
            self._report(t)
            if self.duties is not None:
                self.duties.on_round(t)
        if self.log is not None:
            self.log.round(t, point, float(np.linalg.norm(achieved)), held, self.received, late)

    def measured(self) -> FloatArray:
        """Delivered rate of each flow at this robot, measured on its packets (nan elsewhere)."""
        return np.where(np.array(self.destinations) == self.index, self.traffic.rate(), np.nan)

    def estimate(self) -> FloatArray:
        """The control-traffic estimate of each flow's rate at this robot (nan where not the destination)."""
        routing = self.state.routing
        fresh = routing.nb_age < self.config.dual.max_stale
        ratio = np.array([self._ratio(j) for j in range(len(self.ids))]) * fresh
        est = ratio @ routing.nb_alpha_in  # (K,)
        for k, source in enumerate(self.sources):
            if source in self.rows:
                est[k] = min(est[k], float(self.rows[source][:, k].sum()))
        return np.where(np.array(self.destinations) == self.index, est, np.nan)

    def stop_now(self, t: float, origin: str) -> None:
        """Stop the motors at once and end the loop after this round."""
        if not self.stopped:
            self.base.stop()
            self.stopped = True
            self.stats.stopped_at = self.clock.now()
            self.notice(t, f"stop from {origin}")

    def finish(self, status: str, **extra: Any) -> None:
        """Close the log with the run's status and statistics."""
        self.traffic.close()
        if self.log is not None:
            self.log.finish(status, **extra)

    def notice(self, t: float, text: str) -> None:
        """Record an event for run.json."""
        self.stats.notices.append({"t": round(t, 3), "event": text})

    def heard_ratios(self) -> list[float]:
        """Share of each robot's recent broadcasts heard (0 for this robot)."""
        return [self._ratio(j) for j in range(len(self.ids))]

    def _on_frame(self, cf: ControlFrame, t: float) -> None:
        kind = cf.frame.kind
        try:
            if kind == FLOW:
                self.traffic.receive(cf)
            elif kind == STOP:
                stop = Stop.decode(cf.frame.body)
                if stop.stop_id not in self._stops_seen:
                    self._stops_seen.add(stop.stop_id)
                    self.radio.send(STOP, cf.frame.body)  # repeat it once for robots out of the base's range
                    self.stop_now(t, self.ids[stop.origin] if stop.origin < len(self.ids) else "?")
            elif kind == STATUS:
                self._relay_status(cf)
            elif self.duties is not None:
                self.duties.on_frame(cf, t)
        except WireError:
            self.notice(t, f"undecodable frame of kind {kind} from {cf.frame.sender}")

    def _relay_status(self, cf: ControlFrame) -> None:
        status = Status.decode(cf.frame.body)
        key = (status.origin, status.oseq)
        if self.is_base and self.duties is not None:
            self.duties.on_frame(cf, self.last_t)
        elif key not in self._relayed and status.origin != self.index:
            self._relayed.add(key)
            self.radio.send(STATUS, cf.frame.body)
            self.stats.statuses_relayed += 1
        if len(self._relayed) > 4096:
            self._relayed.clear()

    def _report(self, t: float) -> None:
        if t + 1e-9 < self._next_status or self.is_base:
            return
        self._next_status = t + STATUS_EVERY
        self._status_seq += 1
        point = self.last_point if self.last_point is not None else self.mission.starts[self.index]
        status = Status(
            self.index,
            self._status_seq,
            float(t),
            float(point[0]),
            float(point[1]),
            self.waypoint,
            RUNNING,
            None if self.stats.rssi_dbm is None else int(self.stats.rssi_dbm),
            tuple(float(m) for m in self.state.routing.margin),
            tuple(self.heard_ratios()),
        )
        self._relayed.add((self.index, self._status_seq & 0xFFFF))
        self.radio.send(STATUS, status.encode())

    def _ratio(self, j: int) -> float:
        return 0.0 if j == self.index else float(self.radio.heard_ratio(j))

    def _start_pose(self) -> FloatArray:
        return centre_pose(self.mission.starts[self.index], 0.0, self.offset)

