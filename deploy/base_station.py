"""The base station: dispatch every robot's plan over the radio, start the team, watch it, stop it.

The base station is the access point's agent with extra duties (:class:`BaseStation`):

1. **Dispatch** (:meth:`BaseStation.dispatch`): each robot's own waypoints and times
   (:class:`~.wire.RobotPlan`) go to it as PLAN_CHUNK unicasts, as soon as its HELLO has been
   heard (which also gives its radio's address). The robot answers with PLAN_ACKs listing the
   chunks it holds; missing chunks are sent again after ``retry`` seconds without progress;
   a robot is done when its acknowledgement carries the digest of its plan. After
   ``timeout`` seconds the robots not done are named (:class:`DispatchError`).
2. **Start** (:meth:`BaseStation.start`): START is broadcast every ``START_EVERY`` seconds
   over ``lead`` seconds, each carrying the mission time at the moment it leaves (negative,
   counting up to 0), so robots that miss some still start together.
3. **Run**: as the access point's :class:`~.agent.Duties`, it records every STATUS it hears
   (the live table), and a robot that announces itself again while the mission runs (a
   restarted agent) gets its plan again and a START for it alone with the current mission time
   and the waypoint it last reported.
4. **Stop** (:meth:`BaseStation.request_stop`, from any thread): in the next round STOP is
   broadcast ``STOP_REPEATS`` times and the base's own loop ends; robots stop their motors in
   the round the STOP reaches them and repeat it once.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from commsnav.core.control.auth import OVERHEAD
from commsnav.core.errors import CommsnavError
from commsnav.core.mission import Mission
from commsnav.deploy.wire import (
    ALL,
    HELLO,
    PLAN_ACK,
    PLAN_CHUNK,
    RUNNING,
    START,
    STATE_NAMES,
    STATUS,
    STOP,
    WAITING,
    Hello,
    RobotPlan,
    Start,
    Status,
    Stop,
    plan_chunks,
    read_ack,
)
from commsnav.drivers.clock import Clock
from commsnav.drivers.radio_link import ControlFrame, RadioLink
from commsnav.runlog.safewrite import RowFile
from commsnav.runlog.writer import csv_text

if TYPE_CHECKING:
    from commsnav.deploy.agent import Agent

START_EVERY = 0.25
FRAME_BYTES = 18  # API framing of a transmit request around its payload (start, length, header, checksum)
STOP_REPEATS = 3
TEAM_COLUMNS = ("t", "robot", "state", "x", "y", "waypoint", "rssi_dbm", "margins", "heard")


class DispatchError(CommsnavError):
    """Robots that did not get their plan in time (exit code 2)."""

    def __init__(self, silent: list[str], incomplete: list[str], timeout: float) -> None:
        self.silent, self.incomplete = silent, incomplete
        parts = []
        if silent:
            parts.append(f"never heard {', '.join(silent)} (powered? same --key and mission file? in range?)")
        if incomplete:
            parts.append(f"no complete acknowledgement from {', '.join(incomplete)}")
        super().__init__(f"plan dispatch gave up after {timeout:g} s: " + "; ".join(parts))


@dataclass
class RobotLink:
    """What the base knows of one robot."""

    index: int
    id: str
    plan: RobotPlan
    chunks: list[bytes]
    digest: bytes
    heard_at: float | None = None
    state: int = WAITING
    have: set[int] = field(default_factory=set)
    acked: bool = False
    sent_at: dict[int, float] = field(default_factory=dict)
    progress_at: float = -1e9
    started_at: float | None = None
    dispatched_in: float | None = None
    status: Status | None = None
    status_at: float | None = None
    needs_start: bool = False
    start_sent: float = -1e9


class BaseStation:
    """The base station's duties (see the module docstring).

    Args:
        mission: the mission; plans: every robot's part of the plan, by index.
        radio: the base's radio; clock: its clock; index: the base's robot index.
        retry: seconds without progress before missing chunks are sent again.
        team_log: where to append what the base hears of each robot (team.csv), or None.
    """

    is_base = True

    def __init__(
        self,
        mission: Mission,
        plans: list[RobotPlan],
        radio: RadioLink,
        clock: Clock,
        index: int,
        retry: float = 0.3,
        team_log: Path | None = None,
    ) -> None:
        self.mission, self.radio, self.clock, self.index, self.retry = mission, radio, clock, index, retry
        room = radio.max_payload - OVERHEAD
        self.links: dict[int, RobotLink] = {}
        for i, rid in enumerate(mission.ids):
            if i == index:
                continue
            plan = plans[i]
            self.links[i] = RobotLink(
                i, rid, plan, plan_chunks(i, plan.encode(), plan.digest(), room), plan.digest()
            )
        self.run_id = int(clock.now() * 1000) & 0xFFFFFFFF
        self.t0: float | None = None
        self.agent: Agent | None = None
        self.stop_requested = threading.Event()
        self.stop_requested_at: float | None = None
        self.stop_sent_at: float | None = None
        self.events: list[dict[str, Any]] = []
        self._stop_id = int(clock.now() * 10) & 0xFFFF
        baud = float(getattr(radio, "baud", 115200))
        self._frame_rate = baud / 10.0 / (radio.max_payload + FRAME_BYTES)  # frames/s the serial line carries
        self._budget, self._paced_at = 1.0, clock.now()
        self._team_file: RowFile | None = None
        if team_log is not None:  # whole rows; a restarted base continues its team.csv
            self._team_file = RowFile(team_log, csv_text([TEAM_COLUMNS]), resume=True)

    # --- before the start -------------------------------------------------------------
    def dispatch(self, timeout: float, stop: threading.Event | None = None, poll: float = 0.01) -> float:
        """Get every robot its plan; returns the seconds it took.

        Raises:
            DispatchError: some robots were not done within ``timeout``.
        """
        began = self.clock.now()
        while not all(link.acked for link in self.links.values()):
            if stop is not None and stop.is_set():
                break
            now = self.clock.now()
            if now - began > timeout:
                raise DispatchError(
                    [lk.id for lk in self.links.values() if lk.heard_at is None],
                    [lk.id for lk in self.links.values() if lk.heard_at is not None and not lk.acked],
                    timeout,
                )
            self._frames(now)
            self._send_chunks(now)
            self.clock.sleep(poll)
        return self.clock.now() - began

    def start(self, lead: float, stop: threading.Event | None = None) -> float:
        """Broadcast START over ``lead`` seconds; returns the clock time of mission time 0."""
        t0 = self.clock.now() + lead
        self.t0 = t0
        while True:
            now = self.clock.now()
            if now >= t0 or (stop is not None and stop.is_set()):
                return t0
            self.radio.send(START, Start(ALL, self.run_id, now - t0, 0).encode())
            end = min(t0, now + START_EVERY)
            while self.clock.now() < end:
                self._frames(self.clock.now())
                self.clock.sleep(0.01)

    def waiting(self) -> list[str]:
        """Robots not done with their plan yet, with what the base knows of them."""
        out = []
        for lk in self.links.values():
            if not lk.acked:
                what = "not heard" if lk.heard_at is None else f"{len(lk.have)}/{len(lk.chunks)} chunks"
                out.append(f"{lk.id} ({what})")
        return out

    # --- during the run (Duties of the access point's agent) ---------------------------
    def on_frame(self, cf: ControlFrame, t: float) -> None:
        """HELLO, PLAN_ACK and STATUS frames."""
        self._handle(cf, self.clock.now())

    def on_round(self, t: float) -> None:
        """Re-dispatch to restarted robots, start them, and carry out a requested stop."""
        now = self.clock.now()
        if self.stop_requested.is_set() and self.stop_sent_at is None:
            self._send_stop(t)
            return
        self._send_chunks(now)
        for lk in self.links.values():
            if lk.acked and lk.needs_start and now - lk.start_sent > 0.5:
                lk.start_sent = now
                waypoint = lk.status.waypoint if lk.status is not None else 0
                self.radio.send(START, Start(lk.index, self.run_id, t, waypoint).encode(), lk.index)

    def request_stop(self) -> None:
        """Ask for a stop (the key press); safe from any thread."""
        if self.stop_requested_at is None:
            self.stop_requested_at = self.clock.now()
        self.stop_requested.set()

    def send_stop_now(self) -> None:
        """Broadcast STOP outside the run loop (before the start, or after the loop ended)."""
        self._send_stop(0.0)

    def rows(self) -> list[dict[str, Any]]:
        """What the live table shows of each robot."""
        now = self.clock.now()
        out = []
        for lk in self.links.values():
            s = lk.status
            out.append(
                {
                    "robot": lk.id,
                    "state": self._state(lk),
                    "age": None if lk.status_at is None else now - lk.status_at,
                    "x": None if s is None else s.x,
                    "y": None if s is None else s.y,
                    "waypoint": None if s is None else s.waypoint,
                    "waypoints": len(lk.plan.times),
                    "margins": () if s is None else s.margins,
                    "heard": {}
                    if s is None
                    else {self.mission.ids[j]: h for j, h in enumerate(s.heard) if j != lk.index and h > 0},
                    "rssi": None if s is None else s.rssi_dbm,
                }
            )
        return out

    def _state(self, lk: RobotLink) -> str:
        if lk.status is not None and not lk.needs_start:
            return STATE_NAMES.get(lk.status.state, "?")
        if lk.acked:
            return "plan held"
        return "not heard" if lk.heard_at is None else f"dispatching {len(lk.have)}/{len(lk.chunks)}"

    def summary(self) -> dict[str, Any]:
        """The dispatch and stop figures for the base's run.json."""
        return {
            "dispatch_s": {
                lk.id: None if lk.dispatched_in is None else round(lk.dispatched_in, 4)
                for lk in self.links.values()
            },
            "chunks": {lk.id: len(lk.chunks) for lk in self.links.values()},
            "stop_requested_at_clock": self.stop_requested_at,
            "stop_sent_at_clock": self.stop_sent_at,
            "t0_clock": self.t0,
            "events": self.events,
        }

    def close(self) -> None:
        """Close team.csv."""
        if self._team_file is not None:
            self._team_file.close()
            self._team_file = None

    # --- internals -------------------------------------------------------------------
    def _frames(self, now: float) -> None:
        for cf in self.radio.take():
            if cf.frame.kind in (HELLO, PLAN_ACK, STATUS):
                self._handle(cf, now)

    def _handle(self, cf: ControlFrame, now: float) -> None:
        kind, sender = cf.frame.kind, cf.frame.sender
        if kind == STATUS:
            status = Status.decode(cf.frame.body)
            lk = self.links.get(status.origin)
            if lk is None:
                return
            if lk.status is None or status.oseq != lk.status.oseq:
                lk.status, lk.status_at, lk.heard_at = status, now, now
                if status.state == RUNNING:
                    lk.needs_start = False
                self._log_status(lk, status)
            return
        lk = self.links.get(sender)
        if lk is None:
            return
        lk.heard_at = now
        if kind == HELLO:
            hello = Hello.decode(cf.frame.body)
            rejoining = self.t0 is not None and now > self.t0 and hello.state != RUNNING
            if rejoining and not lk.needs_start:
                self.events.append({"t_clock": now, "event": f"{lk.id} announced itself again: dispatching"})
                lk.needs_start, lk.start_sent = True, -1e9
                lk.acked = hello.digest == lk.digest
                lk.have = set(range(len(lk.chunks))) if lk.acked else set()
            lk.state = hello.state
        elif kind == PLAN_ACK:
            digest, count, complete, have = read_ack(cf.frame.body)
            if digest != lk.digest or count != len(lk.chunks):
                return
            if len(have - lk.have) or complete:
                lk.progress_at = now
            lk.have |= have
            if complete and not lk.acked:
                lk.acked = True
                lk.dispatched_in = None if lk.started_at is None else now - lk.started_at

    def _send_chunks(self, now: float) -> None:
        """Send missing chunks not sent in the last ``retry`` s, paced at the serial line's frame rate."""
        self._budget = min(self._budget + (now - self._paced_at) * self._frame_rate, 8.0)
        self._paced_at = now
        for lk in self.links.values():
            if lk.acked or lk.heard_at is None or not self.radio.knows(lk.index):
                continue
            if lk.started_at is None:
                lk.started_at = now
            for i, chunk in enumerate(lk.chunks):
                if self._budget < 1.0:
                    return
                if i not in lk.have and now - max(lk.sent_at.get(i, -1e9), lk.progress_at) >= self.retry:
                    lk.sent_at[i] = now
                    self._budget -= 1.0
                    self.radio.send(PLAN_CHUNK, chunk, lk.index)

    def _send_stop(self, t: float) -> None:
        self.stop_sent_at = self.clock.now()
        body = Stop(self._stop_id, self.index).encode()
        for _ in range(STOP_REPEATS):
            self.radio.send(STOP, body)
        if self.agent is not None:
            self.agent.stop_now(t, "the base station (key press)")

    def _log_status(self, lk: RobotLink, s: Status) -> None:
        if self._team_file is None:
            return
        heard = " ".join(f"{self.mission.ids[j]}:{h:.2f}" for j, h in enumerate(s.heard) if j != lk.index)
        self._team_file.write(csv_text([
            [
                round(s.t, 3),
                lk.id,
                STATE_NAMES.get(s.state, "?"),
                round(s.x, 4),
                round(s.y, 4),
                s.waypoint,
                "" if s.rssi_dbm is None else s.rssi_dbm,
                " ".join(f"{m:.4f}" for m in s.margins),
                heard,
            ]
        ]))
