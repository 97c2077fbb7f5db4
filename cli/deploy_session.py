"""Running a deploy from the command line: the live view, Ctrl-C, and what is printed at the end.

:func:`with_live` runs the base station with the live table (the first Ctrl-C stops the team,
the second interrupts), :func:`as_robot` one robot (the first Ctrl-C ends the loop after the
round in progress), :func:`rehearse` the whole team on emulated hardware, and :func:`finish`
prints the summary and turns the result into the exit code (docs/deploy.md).
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from types import FrameType
from typing import Any

import typer

from commsnav.cli import common, interrupts
from commsnav.cli.common import console, err_console
from commsnav.cli.deploy_live import LiveView
from commsnav.core.mission import Mission
from commsnav.core.mission.team import flow_labels
from commsnav.core.planner.plan import Plan
from commsnav.deploy.agent import Agent
from commsnav.deploy.rehearsal import Rehearsal, RehearsalOptions
from commsnav.deploy.runs import RunResult


def with_live(mission: Mission, body: Any) -> RunResult:
    """Run the base with the live table; the first Ctrl-C stops the team, the second interrupts."""
    view = LiveView(flow_labels(mission)).start()
    interrupt = threading.Event()
    presses = 0

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        nonlocal presses
        presses += 1
        if view.base is not None:
            view.base.request_stop()
        if presses > 1 or view.base is None:
            interrupt.set()
            raise KeyboardInterrupt

    previous = _handle_sigint(on_sigint)
    try:
        result: RunResult = body(interrupt, view)
        return result
    finally:
        view.close()
        _restore_sigint(previous)


def as_robot(body: Any) -> RunResult:
    """Run a robot; the first Ctrl-C ends the loop after the round in progress, the second at once."""
    stop = threading.Event()
    presses = 0

    def on_sigint(signum: int, frame: FrameType | None) -> None:
        nonlocal presses
        presses += 1
        stop.set()
        if presses > 1:
            raise KeyboardInterrupt

    previous = _handle_sigint(on_sigint)
    try:
        result: RunResult = body(stop)
        return result
    finally:
        _restore_sigint(previous)


def rehearse(mission: Mission, mission_arg: str, plan: Plan, out: Path, opts: RehearsalOptions) -> RunResult:
    """Rehearse the team: its robots' processes on emulated hardware, the base here with the live view."""
    rehearsal = Rehearsal(mission, mission_arg, out, opts).set_plan(
        plan.times_array(), plan.formations_array()
    )
    rehearsal.start_hardware()
    try:
        rehearsal.spawn_all()
        console.print(
            f"rehearsal: base station {rehearsal.base_id} here, {', '.join(rehearsal.robots)} in their "
            f"own processes on emulated hardware (extra loss {opts.loss:g}); logging to {out}."
        )
        result = with_live(mission, lambda stop, view: _rehearsal_base(rehearsal, stop, view))
        codes = rehearsal.wait(timeout=30.0)
        failed = {r: c for r, c in codes.items() if c not in (0,)}
        if failed:
            err_console.print(f"warning: robot processes ended with {failed}; see {out}/ROBOT.out")
        return result
    finally:
        rehearsal.close()


def _rehearsal_base(rehearsal: Rehearsal, stop: threading.Event, view: LiveView) -> RunResult:
    rehearsal.stop = stop
    return rehearsal.run_base(lambda b: setattr(view, "base", b), lambda a: setattr(view, "agent", a))


def finish(result: RunResult, out: Path) -> None:
    """Print how the deploy ended; raise the exit code of an interrupted or failed one."""
    agent = result.agent
    if agent is not None:
        _summary(agent, result.status, out)
    if result.base is not None:
        times = result.base.summary()["dispatch_s"]
        console.print(
            "plan dispatch: "
            + ", ".join(f"{r} {v:.2f} s" if v is not None else f"{r} -" for r, v in times.items()),
            highlight=False,
        )
    if result.status == "interrupted" or interrupts.received():
        # a signal ends the command with 128 + its number, also when the team stopped cleanly on it
        err_console.print(f"interrupted: motors stopped, log kept in {out}")
        raise typer.Exit(interrupts.exit_code())
    if result.status == "failed":
        raise typer.Exit(common.EXIT_BAD_INPUT)


def _summary(agent: Agent, status: str, out: Path) -> None:
    s = agent.stats
    heard = ", ".join(
        f"{agent.ids[j]} {agent.radio.heard_ratio(j):.0%}" for j in range(len(agent.ids)) if j != agent.index
    )
    console.print(
        f"{agent.robot}: {status} at t = {agent.last_t:.1f} s, {s.rounds} rounds "
        f"({s.late} late, {s.held} held), waypoint {agent.waypoint}, {s.distance:.2f} m driven; "
        f"heard {heard or 'nobody'}; log in {out}",
        highlight=False,
    )
    counters = agent.radio.counters()
    if counters.get("impostors", 0):
        err_console.print(
            f"warning: {counters['impostors']} frames from another radio using the id {agent.robot}"
        )
    if counters.get("bad_tag", 0) or counters.get("replayed", 0):
        err_console.print(
            f"warning: dropped {counters['bad_tag']} payloads with a wrong tag (forged, corrupted "
            f"or another mission's) and {counters['replayed']} replayed ones"
        )


def _handle_sigint(handler: Any) -> Any:
    """Install ``handler`` for SIGINT and SIGTERM alike (counted for the exit code, 130 or 143)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def counted(signum: int, frame: FrameType | None) -> None:
        interrupts.record(signum)
        handler(signum, frame)

    return {s: signal.signal(s, counted) for s in interrupts.SIGNALS}


def _restore_sigint(previous: Any) -> None:
    for s, h in (previous or {}).items():
        signal.signal(s, h)
