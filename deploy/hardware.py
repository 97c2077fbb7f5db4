"""Opening one robot's hardware for the agent, and the emulated team of a dry run.

:func:`open_hardware` opens the radio, the motor controller and the pose source named on the
command line, through the real drivers, and closes whatever it opened if a later step fails.
:class:`EmulatedTeam` provides the same ports on emulated hardware (one XBee and, for mobile
robots, one RoboClaw per robot, an air and a kinematic world) and :class:`TeamRun` runs the
teammates' agents on it in background threads (tests); the rehearsal (:mod:`.rehearsal`) runs
each robot's agent in its own process on the same emulated hardware, so ``commsnav deploy
--dry-run`` and the tests exercise the very code path of a real robot.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from commsnav.core.arrays import FloatArray
from commsnav.core.control.codec import team_tag
from commsnav.core.errors import CommsnavError
from commsnav.core.kinematics import centre_pose
from commsnav.core.mission import Mission
from commsnav.core.planner.plan import Plan
from commsnav.deploy.agent import Agent, StaticBase
from commsnav.deploy.plans import plan_of
from commsnav.drivers.base import Geometry, RoboClawBase, Wiring
from commsnav.drivers.clock import Clock
from commsnav.drivers.errors import HardwareError
from commsnav.drivers.localisation import OdometryPose, PoseSource, UdpPose
from commsnav.drivers.radio import XBeeRadio

if TYPE_CHECKING:  # the testbed is only imported for dry runs and tests
    from commsnav.drivers.testbed import EmulatedRoboClaw, EmulatedXBee



def parse_pose(spec: str) -> tuple[str, int | None]:
    """``odometry`` or ``udp:PORT`` to (kind, port).

    Raises:
        ValueError: anything else.
    """
    if spec == "odometry":
        return "odometry", None
    kind, _, port = spec.partition(":")
    if kind == "udp" and port.isdigit() and 0 < int(port) < 65536:
        return "udp", int(port)
    raise ValueError(f"pose source must be 'odometry' or 'udp:PORT', got {spec!r}")


@dataclass(frozen=True)
class HardwareOptions:
    """Where one robot's hardware is and how to talk to it (the deploy command's options)."""

    radio_port: str
    motors_port: str | None
    pose: str = "odometry"
    heading: float = 0.0
    radio_baud: int = 115200
    motors_baud: int = 38400
    wiring: Wiring = field(default_factory=Wiring)
    timeout: float = 1.0
    motors_timeout: float = 0.2
    pose_wait: float = 5.0


@dataclass
class Hardware:
    """One robot's open devices."""

    radio: XBeeRadio
    base: RoboClawBase | StaticBase
    pose: PoseSource
    info: dict[str, Any]

    def close(self) -> None:
        """Stop the motors and release everything (never raises)."""
        if isinstance(self.base, RoboClawBase):
            self.base.close()
        self.radio.close()
        self.pose.close()


def start_pose(mission: Mission, index: int, heading: float) -> FloatArray:
    """The axle-centre pose a robot starts at: its point P on the mission start, facing ``heading``."""
    return centre_pose(mission.starts[index], heading, Geometry().offset)


def open_hardware(mission: Mission, robot: str, opts: HardwareOptions, clock: Clock, key: bytes) -> Hardware:
    """Open a robot's radio (authenticating with the mission ``key``), base and pose source.

    Raises:
        HardwareError: a device is missing or silent, or a mobile robot has no motors.
        ValueError: a bad pose specification.
    """
    index = mission.index(robot)
    spec = mission.spec.robots[index]
    kind, udp_port = parse_pose(opts.pose)
    if opts.motors_port is None and not spec.is_static:
        raise HardwareError("motor controller", "(none)", f"{robot} is mobile: give --motors PORT")
    k = len(mission.spec.flows)
    radio = XBeeRadio(
        opts.radio_port, index, len(mission.ids), k, team_tag(mission.digest), key, opts.radio_baud,
        opts.timeout, clock=clock.now,
    ).open()
    base: RoboClawBase | StaticBase = StaticBase()
    pose: PoseSource | None = None
    try:
        if opts.motors_port is not None:
            base = RoboClawBase(
                opts.motors_port, Geometry(), opts.wiring, opts.motors_baud, timeout=opts.motors_timeout
            ).open()
        if kind == "udp" and udp_port is not None:
            udp = UdpPose(udp_port, clock=clock.now).open()
            pose = udp
            udp.wait(opts.pose_wait, clock.sleep)
        else:
            pose = OdometryPose(base, start_pose(mission, index, opts.heading))
    except BaseException:
        if isinstance(base, RoboClawBase):
            base.close()
        radio.close()
        if pose is not None:
            pose.close()
        raise
    info = {
        "radio": {"port": opts.radio_port, "baud": opts.radio_baud, "protocol": radio.protocol_name,
                  "max_payload": radio.max_payload},
        "motors": None if not isinstance(base, RoboClawBase) else {
            "port": opts.motors_port, "baud": opts.motors_baud, "version": base.version,
            "watchdog_s": base.watchdog, "warnings": base.warnings,
        },
        "heading": opts.heading,
    }
    return Hardware(radio, base, pose, info)


class EmulatedTeam:
    """Emulated hardware for a whole team (see the module docstring).

    Args:
        mission: the mission (robots, starts).
        clock: the clock shared with the agents.
        loss: probability that a radio delivery fails (on top of the world's channel, if any).
        seed: seed of the losses (and of the world's shadowing and fading).
        heading: every robot's initial heading.
        udp_ports: robots whose true pose the world publishes over UDP, and on which port.
        wiring: how every emulated robot's wheels are wired to its RoboClaw.
        world_channel: frames arrive with the simulated world's probability for the robots'
            true positions (:class:`~.rehearsal_air.WorldLinks`) instead of a constant loss.
    """

    def __init__(
        self, mission: Mission, clock: Clock, loss: float = 0.0, seed: int = 0, heading: float = 0.0,
        udp_ports: dict[str, int] | None = None, wiring: Wiring | None = None, world_channel: bool = False,
    ) -> None:
        from commsnav.deploy.rehearsal_air import WorldLinks
        from commsnav.drivers.testbed import Air, EmulatedRoboClaw, EmulatedXBee, KinematicWorld

        self.mission, self.clock, self.heading = mission, clock, heading
        self.wiring = wiring or Wiring()
        self.world = KinematicWorld(clock=clock)
        self.links: WorldLinks | None = None
        if world_channel:
            self.links = WorldLinks(mission, self.world, clock, Geometry().offset, seed, loss)
            self.air = Air(seed=seed, success=self.links.success)
        else:
            self.air = Air(loss, seed)
        self.radios: dict[str, EmulatedXBee] = {}
        self.motors: dict[str, EmulatedRoboClaw] = {}
        self.udp_ports = dict(udp_ports or {})
        for i, spec in enumerate(mission.spec.robots):
            self.radios[spec.id] = EmulatedXBee(self.air, 0x0013A20041000000 + i + 1, spec.id)
            if not spec.is_static:
                motors = self.motors[spec.id] = EmulatedRoboClaw(clock=clock)
                start = start_pose(mission, i, heading)
                self.world.add(spec.id, motors, start, self.wiring, self.udp_ports.get(spec.id))
                if self.links is not None:
                    self.links.mobile.add(spec.id)

    def start(self) -> EmulatedTeam:
        """Start every emulated device and the world."""
        for dev in [*self.radios.values(), *self.motors.values()]:
            dev.start()
        self.world.start()
        return self

    def stop(self) -> None:
        """Stop the world and every device."""
        self.world.stop()
        for dev in [*self.radios.values(), *self.motors.values()]:
            dev.stop()

    def options(self, robot: str, timeout: float = 1.0) -> HardwareOptions:
        """The hardware options of a robot on this emulated team.

        The answer timeouts are generous: emulated devices share the CPU with the agents.
        """
        motors = self.motors.get(robot)
        pose = f"udp:{self.udp_ports[robot]}" if robot in self.udp_ports else "odometry"
        port = None if motors is None else motors.port
        return HardwareOptions(
            self.radios[robot].port, port, pose, self.heading, wiring=self.wiring, timeout=timeout,
            motors_timeout=timeout,
        )


@dataclass
class _Member:
    agent: Agent
    hardware: Hardware
    status: str = "running"
    error: str | None = None
    thread: threading.Thread | None = None


class TeamRun:
    """Agents of several robots on an :class:`EmulatedTeam`, each in its own thread.

    Args:
        mission: the mission; plan: the plan; team: the emulated hardware (started).
        clock: the shared clock; offset: the controlled point's offset, m.
    """

    def __init__(
        self, mission: Mission, plan: Plan, team: EmulatedTeam, clock: Clock, offset: float, key: bytes,
    ) -> None:
        self.mission, self.plan, self.team, self.clock = mission, plan, team, clock
        self.offset, self.key = offset, key
        self.members: dict[str, _Member] = {}
        self.stop_event = threading.Event()

    def open(self, robot: str, log_dir: Path | None, meta: dict[str, Any] | None = None) -> Agent:
        """Open a robot's hardware through the real drivers and build its agent."""
        hw = open_hardware(self.mission, robot, self.team.options(robot), self.clock, self.key)
        agent = Agent(
            self.mission, plan_of(self.plan, self.mission.index(robot)), robot, hw.radio, hw.base, hw.pose,
            self.clock, self.offset, log_dir,
            {**(meta or {}), "dry_run": True, "hardware": hw.info},
        )
        self.members[robot] = _Member(agent, hw)
        return agent

    def start(self, robots: list[str], duration: float) -> None:
        """Run the agents of ``robots`` (opened before) in background threads."""
        for robot in robots:
            member = self.members[robot]
            member.thread = threading.Thread(
                target=self._run, args=(member, duration), name=f"agent-{robot}", daemon=True
            )
            member.thread.start()

    def join(self, timeout: float | None = None) -> dict[str, str]:
        """Wait for the threads; returns every member's status."""
        for member in self.members.values():
            if member.thread is not None:
                member.thread.join(timeout)
        return {robot: m.status for robot, m in self.members.items()}

    def close(self) -> None:
        """Stop the threads and close every member's hardware."""
        self.stop_event.set()
        self.join(timeout=5.0)
        for member in self.members.values():
            member.hardware.close()

    def _run(self, member: _Member, duration: float) -> None:
        try:
            member.status = member.agent.run(duration, self.stop_event)
        except CommsnavError as exc:
            member.status, member.error = "failed", str(exc)
        member.agent.finish(member.status, **({"error": member.error} if member.error else {}))
