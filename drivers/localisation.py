"""Pose input: dead reckoning from the wheel encoders, or an external localiser over UDP.

Every source gives the pose of the axle centre ``(x, y, theta)`` in the mission's map frame
(metres, radians, theta from the x axis); the agent derives the controlled point from it
(:func:`commsnav.drivers.base.point_of`).

``odometry``: :class:`OdometryPose` integrates the RoboClaw's encoders from the start pose
(the mission's start position and the ``--heading`` given). It drifts; fine for short runs.

``udp:PORT``: :class:`UdpPose` listens on ``127.0.0.1:PORT`` for UDP datagrams holding lines
``t x y theta`` (ASCII numbers separated by spaces or commas; ``#`` starts a comment; several
lines per datagram allowed), e.g. from a small bridge that republishes AMCL's
``/amcl_pose`` (docs/deploy.md has one). ``t`` is the localiser's timestamp in any clock; it is
only used to keep the newest pose when datagrams arrive out of order (after a silence of
``max_age`` any pose is taken, so a restarted localiser is followed). A pose is *stale* when
no new one arrived for ``max_age`` seconds (local clock); the agent then holds the robot still.
Malformed lines are counted and ignored.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.drivers.errors import HardwareError


class Odometer(Protocol):
    """What odometry needs from a base: advance a pose by the wheel travel since last call."""

    def odometry(self, pose: FloatArray) -> FloatArray:
        """Return the pose moved by the wheel travel since the last call."""
        ...


class PoseSource(Protocol):
    """Where the agent reads its pose each round."""

    name: str

    def read(self) -> FloatArray | None:
        """The newest axle-centre pose (x, y, theta), or None if it is stale."""
        ...

    def close(self) -> None:
        """Release the source."""
        ...


class OdometryPose:
    """Dead reckoning from a base's encoders.

    Args:
        base: the robot base.
        start: initial axle-centre pose (x, y, theta).
    """

    name = "odometry"

    def __init__(self, base: Odometer, start: FloatArray) -> None:
        self.base = base
        self.pose = np.asarray(start, dtype=np.float64).reshape(3).copy()

    def read(self) -> FloatArray:
        """Integrate the encoder increments since the last read."""
        self.pose = self.base.odometry(self.pose)
        return self.pose.copy()

    def close(self) -> None:
        """Nothing to release (the base is closed by its owner)."""


def parse_pose_line(line: str) -> tuple[float, FloatArray] | None:
    """Parse ``t x y theta``; None for blank or comment lines.

    Raises:
        ValueError: not four finite numbers.
    """
    text = line.split("#", 1)[0].replace(",", " ").strip()
    if not text:
        return None
    fields = text.split()
    if len(fields) != 4:
        raise ValueError(f"expected 't x y theta', got {line!r}")
    t, x, y, theta = (float(f) for f in fields)
    if not all(math.isfinite(v) for v in (t, x, y, theta)):
        raise ValueError(f"non-finite pose {line!r}")
    return t, np.array([x, y, theta])


class UdpPose:
    """Poses from a localiser as text lines in UDP datagrams on localhost.

    Args:
        port: UDP port to listen on (127.0.0.1 only).
        max_age: seconds after which the last pose is stale.
        clock: local time source (seconds).
        host: address to bind (keep localhost unless the localiser runs elsewhere).
    """

    def __init__(
        self, port: int, max_age: float = 0.5, clock: Callable[[], float] | None = None,
        host: str = "127.0.0.1",
    ) -> None:
        self.port, self.max_age, self.host = port, max_age, host
        self.name = f"udp:{port}"
        self._clock = clock or time.monotonic
        self.malformed = 0
        self.received = 0
        self._stamp: float | None = None
        self._pose: FloatArray | None = None
        self._arrived = -math.inf
        self._sock: socket.socket | None = None

    def open(self) -> UdpPose:
        """Bind the socket.

        Raises:
            HardwareError: the port is in use or not valid.
        """
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as exc:
            sock.close()
            raise HardwareError("pose source", self.name, f"cannot listen: {exc}") from None
        sock.setblocking(False)
        self._sock = sock
        return self

    def read(self) -> FloatArray | None:
        """Take every datagram waiting; return the newest pose, or None if it is stale."""
        if self._sock is None:
            raise HardwareError("pose source", self.name, "not open")
        while True:
            try:
                data = self._sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            self._take(data.decode("ascii", "replace"))
        if self._pose is None or self._clock() - self._arrived > self.max_age:
            return None
        return self._pose.copy()

    def wait(self, timeout: float, sleep: Callable[[float], None] | None = None) -> FloatArray:
        """Block until a first pose arrives.

        Raises:
            HardwareError: none came within ``timeout`` seconds.
        """
        pause = sleep or time.sleep
        deadline = self._clock() + timeout
        while True:
            pose = self.read()
            if pose is not None:
                return pose
            if self._clock() > deadline:
                raise HardwareError(
                    "pose source", self.name,
                    f"no pose ('t x y theta' lines over UDP to {self.host}:{self.port}) within {timeout:g} s",
                )
            pause(0.01)

    def close(self) -> None:
        """Close the socket."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _take(self, text: str) -> None:
        for line in text.splitlines():
            try:
                parsed = parse_pose_line(line)
            except ValueError:
                self.malformed += 1
                continue
            if parsed is None:
                continue
            stamp, pose = parsed
            self.received += 1
            now = self._clock()
            # newest stamp wins; after a silence any pose is taken (the localiser restarted)
            if self._stamp is None or stamp >= self._stamp or now - self._arrived > self.max_age:
                self._stamp, self._pose, self._arrived = stamp, pose, now


def send_pose(port: int, t: float, pose: FloatArray, host: str = "127.0.0.1") -> None:
    """Send one pose line to a :class:`UdpPose` (for bridges and tests)."""
    line = f"{t:.4f} {pose[0]:.5f} {pose[1]:.5f} {pose[2]:.6f}\n".encode("ascii")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(line, (host, port))
