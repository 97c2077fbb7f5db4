"""``commsnav deploy``: run one robot's onboard agent on its XBee radio and RoboClaw base.

A parser and a presenter around :mod:`commsnav.deploy.agent` (the loop) and
:mod:`commsnav.deploy.hardware` (opening hardware, the emulated team of ``--dry-run``).
Exit codes: 0 finished, 2 bad input or a hardware problem (missing port, silent device, a
device that stopped answering), 130 interrupted (Ctrl-C: the motors are stopped, the log
kept). See docs/deploy.md.
"""

from __future__ import annotations

import threading
from datetime import datetime
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.markup import escape

from commsnav.cli import common, interrupts
from commsnav.cli.common import console, err_console
from commsnav.core import safeio
from commsnav.core.errors import CommsnavError
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.spec import MAX_SIMULATED_SECONDS
from commsnav.core.planner.plan import Plan
from commsnav.deploy.agent import Agent
from commsnav.deploy.hardware import EmulatedTeam, HardwareOptions, TeamRun, open_hardware, parse_pose
from commsnav.drivers.base import Geometry, Wiring
from commsnav.drivers.clock import MonotonicClock, ScaledClock
from commsnav.runlog.plans import read_plan
from commsnav.runlog.rundir import check_run_dir, prepare_run_dir

MissionArg = Annotated[
    str, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]


def register(app: typer.Typer) -> None:
    """Add the deploy command to the app."""
    app.command("deploy")(deploy)


def deploy(
    mission: MissionArg,
    robot: Annotated[str, typer.Option("--robot", help="Id of the robot this agent drives.")],
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="The plan.json every robot of the team runs.")
    ] = None,
    ignore_digest: Annotated[
        bool, typer.Option("--ignore-digest", help="Accept a --plan made from other mission or map "
                           "bytes if its robots, starts, flows, channel and task kind match.")
    ] = False,
    radio: Annotated[str | None, typer.Option("--radio", help="XBee serial port, e.g. /dev/xbee0.")] = None,
    motors: Annotated[
        str | None, typer.Option("--motors", help="RoboClaw serial port (optional for a static robot).")
    ] = None,
    pose: Annotated[
        str, typer.Option("--pose", help="odometry, or udp:PORT for 't x y theta' lines.")
    ] = "odometry",
    duration: Annotated[
        float | None, typer.Option("--duration", min=0.1, max=MAX_SIMULATED_SECONDS,
                                   callback=common.check_finite,
                                   help="Seconds to run, at most a day (default: the mission's).")
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Log directory (default runs/deploy-...).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace the log that -o DIR holds already.")
    ] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Emulated radios, motor controllers and teammates, in-process.")
    ] = False,
    heading: Annotated[float, typer.Option("--heading", min=-100.0, max=100.0, callback=common.check_finite,
                                           help="Initial heading for odometry, rad.")] = 0.0,
    radio_baud: Annotated[int, typer.Option("--radio-baud", min=1200, max=4_000_000,
                                            help="XBee baud rate (its BD).")] = 115200,
    motors_baud: Annotated[int, typer.Option("--motors-baud", min=1200, max=4_000_000,
                                             help="RoboClaw baud rate.")] = 38400,
    wiring: Annotated[
        str, typer.Option("--wiring", help="Channels of the LEFT,RIGHT wheels, '-' reverses: m1,m2, -m2,m1.")
    ] = "m1,m2",
    loss: Annotated[
        float, typer.Option("--loss", min=0.0, max=1.0, callback=common.check_finite,
                            help="Dry run: chance an emulated delivery fails.")
    ] = 0.0,
    time_scale: Annotated[
        float, typer.Option("--time-scale", min=0.1, max=20.0, hidden=True, callback=common.check_finite,
                            help="Dry run: clock speed-up.")
    ] = 1.0,
) -> None:
    """Run one robot's agent: pose -> radio inbox -> controller step -> broadcast -> motors.

    The controller is the one the simulator runs; the log (DIR/log.csv, routes.csv, run.json,
    radio.csv) has the simulator's format with this robot's rows. Ctrl-C or SIGTERM stops the
    motors and keeps the log (exit 130 or 143). A DIR that holds a log already is refused
    unless --overwrite. --dry-run emulates the radios, the motor controllers and the
    teammates, so deploy can be tried with no hardware.
    """
    loaded = load_mission(mission)
    if robot not in loaded.ids:
        _bad(f"--robot {robot!r} is not in the mission; its robots are {', '.join(loaded.ids)}")
    try:
        wires = Wiring.parse(wiring)
        parse_pose(pose)
    except ValueError as exc:
        _bad(str(exc))
    if not dry_run and radio is None:
        _bad("give --radio PORT (the XBee), or --dry-run to try with emulated hardware")
    if not dry_run and (loss != 0.0 or time_scale != 1.0):
        _bad("--loss and --time-scale apply to --dry-run only")
    if not dry_run and plan_file is None:
        _bad("a deploy needs --plan plan.json: every robot of the team must run the same plan")
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out = output or Path("runs") / safeio.safe_name(f"deploy-{loaded.name}-{robot}-{stamp}")
    check_run_dir(out, overwrite)
    plan = read_plan(plan_file, loaded, ignore_digest) if plan_file is not None else _plan(loaded)
    prepare_run_dir(out, overwrite)
    seconds = float(duration if duration is not None else loaded.spec.simulation.duration)
    if dry_run:
        status, agent = _dry_run(loaded, plan, robot, out, seconds, pose, heading, wires, loss, time_scale)
    else:
        assert radio is not None
        opts = HardwareOptions(radio, motors, pose, heading, radio_baud, motors_baud, wires)
        status, agent = _real(loaded, plan, robot, out, seconds, opts)
    _summary(agent, status, out)
    if status == "interrupted":
        err_console.print(f"interrupted: motors stopped, log kept in {out}")
        raise typer.Exit(interrupts.exit_code())


def _real(
    mission: Mission, plan: Plan, robot: str, out: Path, seconds: float, opts: HardwareOptions
) -> tuple[str, Agent]:
    clock = MonotonicClock()
    hw = open_hardware(mission, robot, opts, clock)
    try:
        agent = Agent(
            mission, plan, robot, hw.radio, hw.base, hw.pose, clock, Geometry().offset, out,
            {"dry_run": False, "hardware": hw.info},
        )
        console.print(f"{robot}: radio {opts.radio_port} ({hw.radio.protocol_name}), "
                      f"motors {opts.motors_port}, pose {hw.pose.name}; logging to {out}. Ctrl-C stops.")
        return _loop(agent, seconds), agent
    finally:
        hw.close()


def _dry_run(
    mission: Mission, plan: Plan, robot: str, out: Path, seconds: float, pose: str, heading: float,
    wiring: Wiring, loss: float, scale: float,
) -> tuple[str, Agent]:
    clock = ScaledClock(scale)
    kind, port = parse_pose(pose)
    udp = {robot: port} if kind == "udp" and port else None
    team = EmulatedTeam(mission, clock, loss, 0, heading, udp, wiring).start()
    run = TeamRun(mission, plan, team, clock, Geometry().offset)
    try:
        mates = [r for r in mission.ids if r != robot]
        for mate in mates:
            run.open(mate, safeio.child(out / "teammates", mate))
        agent = run.open(robot, out)
        console.print(f"dry run: {robot} with emulated {', '.join(mates)} (loss {loss:g}); logging to {out}. "
                      "Ctrl-C stops.")
        run.start(mates, seconds)
        status = _loop(agent, seconds, run.stop_event)
        return status, agent
    finally:
        run.close()
        team.stop()


def _loop(agent: Agent, seconds: float, stop: threading.Event | None = None) -> str:
    """Run the agent; Ctrl-C or SIGTERM ends the loop after the round in progress.

    The agent stops the motors on every way out of its loop (a second signal abandons the
    round in progress, and still stops them); the log is closed with the run's status.
    """
    stop = stop or threading.Event()
    status, error = "failed", None
    try:
        with interrupts.stop_on_signal(stop):
            status = agent.run(seconds, stop)
        if interrupts.received():
            status = "interrupted"
        return status
    except KeyboardInterrupt:
        status = "interrupted"
        return status
    except CommsnavError as exc:
        error = str(exc)
        agent.notice(agent.last_t, f"stopped: {exc}")
        raise
    finally:
        stop.set()
        agent.finish(status, **({"error": error} if error else {}))


def _summary(agent: Agent, status: str, out: Path) -> None:
    s = agent.stats
    heard = ", ".join(f"{agent.ids[j]} {agent.radio.heard_ratio(j):.0%}" for j in range(len(agent.ids))
                      if j != agent.index)
    console.print(
        f"{agent.robot}: {status} after {agent.last_t:.1f} s, {s.rounds} rounds "
        f"({s.late} late, {s.held} held), waypoint {agent.state.curator.index}, {s.distance:.2f} m driven; "
        f"heard {heard or 'nobody'}; log in {out}",
        highlight=False,
    )
    impostors = agent.radio.counters().get("impostors", 0)
    if impostors:
        err_console.print(f"warning: {impostors} messages from another radio using the id {agent.robot}")


def _plan(loaded: Mission) -> Plan:
    from commsnav.cli.commands_plan import plan_with_progress

    err_console.print("no --plan: planning now (a real deploy must share one plan.json)")
    return plan_with_progress(loaded, 0, None, None)


def _bad(text: str) -> NoReturn:
    err_console.print(f"[bold red]error:[/] {escape(text)}", highlight=False)
    raise typer.Exit(common.EXIT_BAD_INPUT)
