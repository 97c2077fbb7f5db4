"""The robot base: a differential-drive Scarab behind a RoboClaw, driven as a single integrator.

The controller commands the velocity ``u = (vx, vy)`` of a point; a differential drive cannot
move sideways, so the base controls the point ``P`` at distance ``d`` (``offset``, 0.20 m by
default) ahead of the axle centre ``C`` on the robot's heading ``theta``::

    P = C + d (cos theta, sin theta)
    dP/dt = R(theta) [v, d omega]        (v forward speed, omega turn rate)

which is invertible for ``d > 0`` (feedback linearisation):

    v     =  cos(theta) vx + sin(theta) vy
    omega = (-sin(theta) vx + cos(theta) vy) / d

so P moves exactly as commanded whenever the wheels can follow. ``P`` is what the agent
reports to the controller and logs as the robot's position, and what is placed on the
mission's start (it lies inside the 0.23 m footprint). Why 0.20 m: a sideways command needs
``omega = v_side / d``, and with the wheels' 1 m/s^2 the drive could not follow the quick
sideways reversals the navigation function commands along walls at d = 0.10 m (in a dry run
of lab-tee the relay stalled near x = 3 m where the simulator's reached 5.6 m at 10 s); at
0.20 m it keeps within about 0.7 m of the simulator.

Wheels: ``v_left = v - omega L / 2``, ``v_right = v + omega L / 2`` (axle L = 0.255 m).
Both wheel speeds are scaled by one factor to stay within the maximum wheel speed (0.8 m/s),
which keeps the direction of P's velocity and only slows it, then the change from the
previous command is scaled by one factor to stay within the maximum acceleration (1 m/s^2
times the round's duration). A wheel speed becomes encoder counts per second for
the RoboClaw's SpeedM1M2 as ``QPPS = v / (pi D) * gear * ppr`` (D = 0.10 m, gear 38.35,
2000 pulses per motor revolution: 1 m/s is 244,144 QPPS, 0.8 m/s 195,315).

Odometry integrates the encoder increments along arcs (exact for constant wheel speeds).
The pure kinematics live in :mod:`commsnav.core.kinematics` (the simulator's differential
drive calls the same functions); :class:`RoboClawBase` is the thin I/O class.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial
from basicmicro import Basicmicro
from basicmicro.exceptions import BasicmicroError

from commsnav.core.arrays import FloatArray
from commsnav.core.kinematics import (
    DriveGeometry,
    integrate_odometry,
    point_to_unicycle,
    saturate_wheels,
    unicycle_to_point,
    unicycle_to_wheels,
    wheels_to_unicycle,
)
from commsnav.drivers.errors import HardwareError

# basicmicro logs every failed attempt; the errors raised here say what matters
logging.getLogger("basicmicro").addHandler(logging.NullHandler())
DEFAULT_ADDRESS = 0x80
DEFAULT_BAUD = 38400


@dataclass(frozen=True)
class Geometry(DriveGeometry):
    """The Scarab's drive and linearisation offset (``DriveGeometry``), and its encoders."""

    wheel_diameter: float = 0.10
    gear: float = 38.35
    ppr: float = 2000.0

    @property
    def counts_per_metre(self) -> float:
        """Encoder counts per metre of wheel travel."""
        return self.gear * self.ppr / (math.pi * self.wheel_diameter)


@dataclass(frozen=True)
class Wiring:
    """Which RoboClaw channel drives which wheel, and with which sign.

    ``parse("m1,m2")`` (the default): left wheel on M1, right on M2, both forward-positive;
    ``"-m2,m1"``: left wheel on M2 reversed, right on M1.
    """

    left: int = 1
    right: int = 2
    left_sign: int = 1
    right_sign: int = 1

    @classmethod
    def parse(cls, text: str) -> Wiring:
        """Read ``LEFT,RIGHT`` with each ``[-]m1`` or ``[-]m2``.

        Raises:
            ValueError: anything else.
        """
        parts = [p.strip().lower() for p in text.split(",")]
        if len(parts) != 2 or {p.lstrip("-") for p in parts} != {"m1", "m2"}:
            raise ValueError(f"wiring must be LEFT,RIGHT of m1, m2, e.g. 'm1,m2' or '-m2,m1'; got {text!r}")
        sign = [-1 if p.startswith("-") else 1 for p in parts]
        chan = [int(p.lstrip("-")[1]) for p in parts]
        return cls(chan[0], chan[1], sign[0], sign[1])

    def to_channels(self, left: float, right: float) -> tuple[float, float]:
        """Wheel values (left, right) to channel values (M1, M2)."""
        out = [0.0, 0.0]
        out[self.left - 1] = self.left_sign * left
        out[self.right - 1] = self.right_sign * right
        return out[0], out[1]

    def from_channels(self, m1: float, m2: float) -> tuple[float, float]:
        """Channel values (M1, M2) to wheel values (left, right)."""
        ch = (m1, m2)
        return self.left_sign * ch[self.left - 1], self.right_sign * ch[self.right - 1]


def wheel_to_qpps(speed: float, geometry: Geometry) -> int:
    """Wheel speed (m/s) to encoder counts per second, rounded."""
    return int(round(speed * geometry.counts_per_metre))


def _signed32(value: int) -> int:
    return value - (1 << 32) if value & 0x80000000 else value


def _delta32(new: int, old: int) -> int:
    """Encoder increment across a possible 32-bit wrap."""
    return _signed32((new - old) & 0xFFFFFFFF)


class RoboClawBase:
    """The Scarab's RoboClaw through basicmicro: velocity commands in, odometry out.

    Args:
        port: serial port (e.g. ``/dev/roboclaw0``).
        geometry: drive geometry and limits.
        wiring: channel-to-wheel mapping.
        baud: packet serial baud rate.
        address: packet serial address.
        timeout: seconds to wait for each answer.
        watchdog: RoboClaw serial timeout, s: the controller stops both motors by itself when
            no command came for that long (0 disables it).
    """

    def __init__(
        self, port: str, geometry: Geometry | None = None, wiring: Wiring | None = None,
        baud: int = DEFAULT_BAUD, address: int = DEFAULT_ADDRESS, timeout: float = 0.2,
        watchdog: float = 0.5,
    ) -> None:
        self.port, self.baud, self.address = port, baud, address
        self.timeout, self.watchdog = timeout, watchdog
        self.geometry = geometry or Geometry()
        self.wiring = wiring or Wiring()
        self.version = ""
        self.wheels = (0.0, 0.0)  # last commanded (left, right), m/s
        self.warnings: list[str] = []
        self._dev: Basicmicro | None = None
        self._last_counts: tuple[int, int] | None = None

    def open(self) -> RoboClawBase:
        """Open the port, check the controller answers, arm its watchdog, stop the motors.

        Raises:
            HardwareError: the port is missing or the controller does not answer.
        """
        if not os.path.exists(self.port):
            raise HardwareError("motor controller", self.port, "no such port (is the RoboClaw plugged in?)")
        dev = Basicmicro(self.port, self.baud, timeout=0.01, retries=2)
        if not dev.Open():
            raise HardwareError("motor controller", self.port, "cannot open the port (busy? permissions?)")
        port = getattr(dev, "_port", None)
        if isinstance(port, serial.Serial):
            port.timeout = self.timeout  # basicmicro opens with a 1 s read timeout
        self._dev = dev
        ok, version = self._call(dev.ReadVersion, self.address)
        if not ok:
            dev.close()
            self._dev = None
            raise HardwareError(
                "motor controller", self.port,
                f"no answer at address {self.address:#x}: check power, packet serial mode and --motors-baud",
            )
        self.version = str(version).strip()
        if self.watchdog > 0.0 and not self._try(dev.SetTimeout, self.address, self.watchdog):
            self.warnings.append("the RoboClaw refused the serial timeout (older firmware?): no watchdog")
        self.stop()
        self._last_counts = self._counts()
        return self

    @property
    def dev(self) -> Basicmicro:
        """The open basicmicro controller."""
        if self._dev is None:
            raise HardwareError("motor controller", self.port, "not open")
        return self._dev

    def command(self, velocity: FloatArray, theta: float, dt: float) -> FloatArray:
        """Drive P at ``velocity`` (vx, vy) given the heading; returns the velocity achieved.

        The result is P's velocity after the wheel speed and acceleration limits.

        Raises:
            HardwareError: the controller stopped answering.
        """
        g = self.geometry
        v, omega = point_to_unicycle(velocity, theta, g.offset)
        target = unicycle_to_wheels(v, omega, g.axle)
        self.wheels = saturate_wheels(target, self.wheels, dt, g.max_wheel_speed, g.max_accel)
        m1, m2 = self.wiring.to_channels(*self.wheels)
        self._send_speeds(m1, m2)
        return unicycle_to_point(*wheels_to_unicycle(*self.wheels, g.axle), theta, g.offset)

    def odometry(self, pose: FloatArray) -> FloatArray:
        """Advance an axle-centre pose by the wheel travel since the last call.

        Raises:
            HardwareError: the controller stopped answering.
        """
        counts = self._counts()
        last = self._last_counts or counts
        self._last_counts = counts
        d1, d2 = _delta32(counts[0], last[0]), _delta32(counts[1], last[1])
        left, right = self.wiring.from_channels(d1, d2)
        per_metre = self.geometry.counts_per_metre
        return integrate_odometry(pose, left / per_metre, right / per_metre, self.geometry.axle)

    def stop(self) -> None:
        """Command zero speed on both wheels (the controller holds them still).

        Raises:
            HardwareError: the controller stopped answering.
        """
        self.wheels = (0.0, 0.0)
        self._send_speeds(0.0, 0.0)

    def close(self) -> None:
        """Stop the motors if possible and close the port (safe to call twice; never raises)."""
        if self._dev is None:
            return
        self.wheels = (0.0, 0.0)
        self._try(self._dev.SpeedM1M2, self.address, 0, 0)
        self._try(self._dev.DutyM1M2, self.address, 0, 0)
        try:
            self._dev.close()
        finally:
            self._dev = None

    def __enter__(self) -> RoboClawBase:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _send_speeds(self, m1: float, m2: float) -> None:
        g = self.geometry
        ok = self._call(self.dev.SpeedM1M2, self.address, wheel_to_qpps(m1, g), wheel_to_qpps(m2, g))
        if not ok:
            raise HardwareError("motor controller", self.port, "speed command not acknowledged")

    def _counts(self) -> tuple[int, int]:
        ok, m1, m2 = self._call(self.dev.GetEncoders, self.address)
        if not ok:
            raise HardwareError("motor controller", self.port, "encoder read failed")
        return int(m1), int(m2)

    def _call(self, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            return fn(*args)
        except (BasicmicroError, serial.SerialException, OSError) as exc:
            raise HardwareError("motor controller", self.port, f"{fn.__name__} failed: {exc}") from None

    def _try(self, fn: Callable[..., Any], *args: Any) -> bool:
        try:
            return bool(fn(*args))
        except (BasicmicroError, serial.SerialException, OSError):
            return False
