"""``commsnav deploy``: the base station, one robot's onboard agent, or a rehearsal of the team.

A parser and a presenter around :mod:`commsnav.deploy` (the loop, the base station, the
hardware, the rehearsal). Exit codes: 0 finished or stopped by the base, 2 bad input or a
hardware problem (missing port, silent device, a device that stopped answering, a robot that
never got its plan), 130 interrupted (Ctrl-C on a robot: the motors are stopped, the log
kept). See docs/deploy.md.
"""

from __future__ import annotations

import os
from datetime import datetime
from pathlib import Path
from typing import Annotated, NoReturn

import typer

from commsnav.cli import common
from commsnav.cli.common import console, err_console
from commsnav.cli.deploy_session import as_robot, finish, rehearse, with_live
from commsnav.core.mission import Mission
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.spec import MAX_SIMULATED_SECONDS
from commsnav.core.mission.team import flow_labels
from commsnav.core.planner.plan import Plan
from commsnav.deploy.agent import TrafficOptions
from commsnav.deploy.hardware import HardwareOptions, open_hardware, parse_pose
from commsnav.deploy.plans import plan_of
from commsnav.deploy.rehearsal import RehearsalOptions, base_robot
from commsnav.deploy.runs import run_base, run_robot
from commsnav.drivers.base import Geometry, Wiring
from commsnav.drivers.clock import Clock, MonotonicClock, ScaledClock
from commsnav.drivers.keyfile import new_key, read_key
from commsnav.runlog.plans import read_plan
from commsnav.runlog.rundir import check_run_dir, prepare_run_dir

MissionArg = Annotated[
    str | None, typer.Argument(help="Mission file, or the name of a bundled mission (e.g. levine-corner).")
]


def register(app: typer.Typer) -> None:
    """Add the deploy command to the app."""
    app.command("deploy")(deploy)


def deploy(
    mission: MissionArg = None,
    robot: Annotated[
        str | None,
        typer.Option("--robot", help="Id of the robot this agent drives (with --base: the access point)."),
    ] = None,
    plan_file: Annotated[
        Path | None,
        typer.Option("--plan", help="plan.json: the base dispatches it; a robot given it runs it at once."),
    ] = None,
    ignore_digest: Annotated[
        bool, typer.Option("--ignore-digest", help="Accept a --plan made from other mission or map "
                           "bytes if its robots, starts, flows, channel and task kind match.")
    ] = False,
    base: Annotated[
        bool,
        typer.Option(
            "--base", help="Run the base station at the access point: dispatch, start, watch, stop."
        ),
    ] = False,
    radio: Annotated[str | None, typer.Option("--radio", help="XBee serial port, e.g. /dev/xbee0.")] = None,
    motors: Annotated[
        str | None, typer.Option("--motors", help="RoboClaw serial port (optional for a static robot).")
    ] = None,
    key: Annotated[
        Path | None,
        typer.Option("--key", help="The mission's radio key file (every payload is authenticated)."),
    ] = None,
    new_key_file: Annotated[
        Path | None,
        typer.Option("--new-key", parser=common.output_path,
                     help="Write a new random mission key to FILE (mode 0600) and exit."),
    ] = None,
    pose: Annotated[
        str, typer.Option("--pose", help="odometry, or udp:PORT for 't x y theta' lines.")
    ] = "odometry",
    duration: Annotated[
        float | None,
        typer.Option("--duration", min=0.1, max=MAX_SIMULATED_SECONDS, callback=common.check_finite,
                     help="Mission seconds to run, at most a day (default: the mission's)."),
    ] = None,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", parser=common.output_path,
                     help="Log directory (default runs/deploy-...).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Rehearsal: replace the run that -o DIR holds already.")
    ] = False,
    dry_run: Annotated[
        bool,
        typer.Option(
            "--dry-run",
            help="Rehearse the whole team: the base here, one agent process per "
            "robot, emulated radios, motor controllers and channel.",
        ),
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
    dispatch_timeout: Annotated[
        float, typer.Option("--dispatch-timeout", min=1.0, max=3600.0, callback=common.check_finite,
                            help="Base: seconds to get every robot its plan.")
    ] = 60.0,
    lead: Annotated[
        float,
        typer.Option("--lead", min=0.5, max=600.0, callback=common.check_finite,
                     help="Base: seconds between the START broadcast and mission time 0."),
    ] = 2.0,
    packet_size: Annotated[
        int | None,
        typer.Option("--packet-size", min=1, max=65536,
                     help="Data bytes per flow test packet (default: a full frame)."),
    ] = None,
    flow_in: Annotated[
        list[str] | None,
        typer.Option(
            "--flow-in",
            help="FLOW=PORT: at the source, send the datagrams of local "
            "UDP port PORT instead of the test pattern (FLOW as SRC_DST).",
        ),
    ] = None,
    flow_out: Annotated[
        list[str] | None,
        typer.Option(
            "--flow-out", help="FLOW=PORT: at the destination, write the flow's data to local UDP port PORT."
        ),
    ] = None,
    loss: Annotated[
        float,
        typer.Option("--loss", min=0.0, max=1.0, callback=common.check_finite,
                     help="Dry run: extra chance an emulated frame is lost."),
    ] = 0.0,
    seed: Annotated[int, typer.Option("--seed", min=0, max=common.SEED_MAX,
                                      help="Dry run: seed of the emulated channel.")] = 0,
    time_scale: Annotated[
        float, typer.Option("--time-scale", min=0.1, max=20.0, hidden=True, callback=common.check_finite,
                            help="Dry run: clock speed-up.")
    ] = 1.0,
    clock_scale: Annotated[
        float | None,
        typer.Option("--clock-scale", min=0.1, max=20.0, hidden=True, callback=common.check_finite,
                     help="Rehearsal robots: the shared clock's speed."),
    ] = None,
    clock_origin: Annotated[
        float | None,
        typer.Option("--clock-origin", hidden=True, callback=common.check_finite,
                     help="Rehearsal robots: the shared clock's origin."),
    ] = None,
) -> None:
    """Deploy a team: the base station (--base), one robot (--robot), or a rehearsal (--dry-run).

    The base station at the access point sends every robot its own waypoints over the radio,
    starts the team together, shows a live table and stops every robot on q or Ctrl-C. A robot
    without --plan waits for the base. Every robot runs the controller the simulator runs and
    forwards the flows' packets as its routing decides; logs (log.csv, routes.csv, run.json,
    radio.csv, flows.csv) have the simulator's format. Every radio payload is authenticated
    with the key of --key (write one with --new-key FILE). --dry-run rehearses the whole team
    on emulated hardware.
    """
    if new_key_file is not None:
        new_key(new_key_file)
        console.print(
            f"wrote a new mission key to {new_key_file} (mode 0600): copy it to the base and every robot"
        )
        return
    if mission is None:
        _bad("give a MISSION (a file or a bundled name)")
    loaded = load_mission(mission)
    try:
        wires = Wiring.parse(wiring)
        parse_pose(pose)
        traffic = _traffic(loaded, flow_in or [], flow_out or [], packet_size)
    except ValueError as exc:
        _bad(str(exc))
    if robot is not None and robot not in loaded.ids:
        _bad(f"--robot {robot!r} is not in the mission; its robots are {', '.join(loaded.ids)}")
    seconds = float(duration if duration is not None else loaded.spec.simulation.duration)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    if dry_run:
        out = output or common.default_output(f"rehearsal-{loaded.name}-{stamp}", f"rehearsal-{stamp}")
        cleared = check_run_dir(out, overwrite)
        common.refuse_overlap({"-o": out}, {"mission file": Path(loaded.source), "plan": plan_file}, cleared)
        plan = read_plan(plan_file, loaded, ignore_digest) if plan_file is not None else _plan(loaded)
        prepare_run_dir(out, overwrite)
        opts = RehearsalOptions(seconds, loss, seed, time_scale, lead, dispatch_timeout, packet_size)
        finish(rehearse(loaded, mission, plan, out, opts), out)
        return
    if loss != 0.0 or time_scale != 1.0:
        _bad("--loss and --time-scale apply to --dry-run only")
    if radio is None:
        _bad("give --radio PORT (the XBee), or --dry-run to rehearse with emulated hardware")
    if key is None:
        _bad(
            "give --key FILE: every radio payload is authenticated "
            "(commsnav deploy --new-key FILE writes one)"
        )
    secret, warning = read_key(key)
    if warning:
        err_console.print(f"warning: {warning}")
    clock: Clock = MonotonicClock() if clock_scale is None else ScaledClock(clock_scale, clock_origin)
    if base:
        robot = robot or base_robot(loaded)
        if plan_file is None:
            _bad("the base station needs --plan plan.json (commsnav plan MISSION -o plan.json)")
        plan = read_plan(plan_file, loaded, ignore_digest)
    elif robot is None:
        _bad("give --robot ID (the robot this agent drives), or --base at the access point")
    out = output or common.default_output(f"deploy-{loaded.name}-{robot}-{stamp}", f"deploy-{stamp}")
    common.refuse_overlap({"-o": out}, {"mission file": Path(loaded.source), "plan": plan_file})
    if os.path.lexists(out) and not out.is_dir():
        _bad(f"-o {out} exists and is not a directory")
    robot_plan = None
    if not base and plan_file is not None:
        robot_plan = plan_of(read_plan(plan_file, loaded, ignore_digest), loaded.index(robot))
    opts_hw = HardwareOptions(radio, motors, pose, heading, radio_baud, motors_baud, wires)
    hw = open_hardware(loaded, robot, opts_hw, clock, secret)
    meta = {"dry_run": clock_scale is not None, "hardware": hw.info}
    try:
        if base:
            console.print(
                f"base station {robot}: radio {radio} ({hw.radio.protocol_name}); logging to {out}."
            )
            result = with_live(
                loaded,
                lambda stop, view: run_base(
                    loaded,
                    robot,
                    hw,
                    clock,
                    Geometry().offset,
                    out,
                    seconds,
                    stop,
                    plan.times_array(),
                    plan.formations_array(),
                    meta,
                    traffic,
                    dispatch_timeout,
                    lead,
                    lambda b: setattr(view, "base", b),
                    lambda a: setattr(view, "agent", a),
                ),
            )
        else:
            console.print(
                f"{robot}: radio {radio} ({hw.radio.protocol_name}), motors {motors}, pose "
                f"{hw.pose.name}; {'running its plan' if robot_plan else 'waiting for the base'}; "
                f"logging to {out}. Ctrl-C stops."
            )
            result = as_robot(
                lambda stop: run_robot(
                    loaded,
                    robot,
                    hw,
                    clock,
                    Geometry().offset,
                    out,
                    seconds,
                    stop,
                    robot_plan,
                    meta,
                    traffic,
                )
            )
    finally:
        hw.close()
    finish(result, out)


def _traffic(mission: Mission, flow_in: list[str], flow_out: list[str], size: int | None) -> TrafficOptions:
    labels = flow_labels(mission)

    def parse(items: list[str], option: str) -> dict[int, int]:
        out: dict[int, int] = {}
        for item in items:
            label, _, port = item.partition("=")
            if label not in labels or not port.isdigit() or not 0 < int(port) < 65536:
                raise ValueError(
                    f"{option} expects FLOW=PORT with FLOW one of {', '.join(labels)}, got {item!r}"
                )
            out[labels.index(label)] = int(port)
        return out

    return TrafficOptions(size, parse(flow_in, "--flow-in"), parse(flow_out, "--flow-out"))


def _plan(loaded: Mission) -> Plan:
    from commsnav.cli.commands_plan import plan_with_progress

    err_console.print("no --plan: planning now (a real deploy must share one plan.json)")
    return plan_with_progress(loaded, 0, None, None)


def _bad(text: str) -> NoReturn:
    common.print_error(text)
    raise typer.Exit(common.EXIT_BAD_INPUT)
