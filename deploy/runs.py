"""One deploy from start to end: a robot that waits for the base, or the base station itself.

:func:`run_robot` is what ``commsnav deploy --robot ID`` does on a robot: with a plan given, run
it at once (every robot started by hand); without one, announce itself and wait for the base's
plan and START (:func:`~.onboard.wait_for_start`), resuming from the waypoint it last logged
when it was restarted. :func:`run_base` is ``commsnav deploy --base`` at the access point:
dispatch, start, then run the access point's own agent with the base station's duties. Both
stop the motors and close the log whatever ends them.
"""

from __future__ import annotations

import csv
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from commsnav.core.errors import CommsnavError
from commsnav.core.mission import Mission
from commsnav.deploy.agent import Agent, TrafficOptions
from commsnav.deploy.base_station import BaseStation
from commsnav.deploy.hardware import Hardware
from commsnav.deploy.onboard import RobotDuties, wait_for_start
from commsnav.deploy.plans import robot_plans
from commsnav.deploy.wire import RobotPlan
from commsnav.drivers.clock import Clock


@dataclass
class RunResult:
    """How a deploy ended."""

    status: str
    agent: Agent | None = None
    base: BaseStation | None = None
    error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def logged_waypoint(log_dir: Path) -> int:
    """The waypoint of the last row of ``log_dir/log.csv`` (0 if there is none)."""
    path = log_dir / "log.csv"
    if not path.exists():
        return 0
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("waypoint", "").strip()]
    try:
        return int(float(rows[-1]["waypoint"])) if rows else 0
    except ValueError:
        return 0


def run_robot(
    mission: Mission,
    robot: str,
    hw: Hardware,
    clock: Clock,
    offset: float,
    out: Path,
    duration: float,
    stop: threading.Event,
    plan: RobotPlan | None,
    meta: dict[str, Any],
    traffic: TrafficOptions,
    on_agent: Any = None,
) -> RunResult:
    """Run one robot (see the module docstring); ``on_agent(agent)`` is called once it exists."""
    index = mission.index(robot)
    t0: float | None = None
    resume = 0
    extra: dict[str, Any] = {}
    if plan is None:
        waypoint = logged_waypoint(out)
        order = wait_for_start(hw.radio, index, clock, stop, waypoint)
        if order is None:
            return RunResult("interrupted" if stop.is_set() else "stopped")
        plan, t0, resume = order.plan, order.t0, order.waypoint
        extra = {
            "waited_for_base": True,
            "t0_clock": t0,
            "resumed_at_waypoint": resume,
            "ready_at_mission_t": round(clock.now() - t0, 4),
        }
    duties = RobotDuties(hw.radio, index, clock, plan)
    agent = Agent(
        mission,
        plan,
        robot,
        hw.radio,
        hw.base,
        hw.pose,
        clock,
        offset,
        out,
        {**meta, **extra},
        traffic,
        duties,
    )
    if on_agent is not None:
        on_agent(agent)
    if resume:
        agent.resume_at(resume, 0.0 if t0 is None else clock.now() - t0)
        agent.notice(0.0 if t0 is None else clock.now() - t0, f"rejoined at waypoint {resume}")
    return _run(agent, duration, stop, t0, None)


def run_base(
    mission: Mission,
    robot: str,
    hw: Hardware,
    clock: Clock,
    offset: float,
    out: Path,
    duration: float,
    stop: threading.Event,
    times: Any,
    formations: Any,
    meta: dict[str, Any],
    traffic: TrafficOptions,
    dispatch_timeout: float,
    lead: float,
    on_base: Any = None,
    on_agent: Any = None,
) -> RunResult:
    """Dispatch, start and run the team from the access point (see the module docstring).

    Raises:
        DispatchError: robots that did not get their plan within ``dispatch_timeout``.
    """
    index = mission.index(robot)
    plans = robot_plans(times, formations)
    out.mkdir(parents=True, exist_ok=True)
    base = BaseStation(mission, plans, hw.radio, clock, index, team_log=out / "team.csv")
    if on_base is not None:
        on_base(base)
    try:
        seconds = base.dispatch(dispatch_timeout, base.stop_requested)
        if base.stop_requested.is_set():
            base.send_stop_now()
            return RunResult("stopped", base=base)
        agent = Agent(  # built before the countdown: its first round is at mission time 0
            mission,
            plans[index],
            robot,
            hw.radio,
            hw.base,
            hw.pose,
            clock,
            offset,
            out,
            {**meta, "base_station": True, "dispatch_s": round(seconds, 4)},
            traffic,
            base,
        )
        base.agent = agent
        if on_agent is not None:
            on_agent(agent)
        t0 = base.start(lead, base.stop_requested)
        if base.stop_requested.is_set():
            base.send_stop_now()
        return _run(agent, duration, stop, t0, base)
    finally:
        base.close()


def _run(
    agent: Agent, duration: float, stop: threading.Event, t0: float | None, base: BaseStation | None
) -> RunResult:
    status, error = "failed", None
    try:
        status = agent.run(duration, stop, t0)
        return RunResult(status, agent, base)
    except CommsnavError as exc:
        error = str(exc)
        agent.notice(agent.last_t, f"stopped: {exc}")
        raise
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        extra: dict[str, Any] = {"error": error} if error else {}
        if base is not None:
            extra["base"] = base.summary()
        agent.finish(status, **extra)
