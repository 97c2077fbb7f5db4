"""A small kinematic world for emulated robots: the ground truth behind the emulated wheels.

Each robot is a differential drive whose wheels are the channels of an
:class:`~commsnav.drivers.testbed.roboclaw.EmulatedRoboClaw`. A background thread polls the
encoder counts every ``period`` seconds and integrates the axle-centre pose with small
midpoint steps (its own integration, independent of the odometry under test), and may
publish each robot's pose as ``t x y theta`` lines over UDP for agents using ``--pose
udp:PORT``, as a laser localiser bridge would.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.drivers.base import Geometry, Wiring
from commsnav.drivers.clock import Clock, MonotonicClock
from commsnav.drivers.localisation import send_pose
from commsnav.drivers.testbed.roboclaw import EmulatedRoboClaw


@dataclass
class _Robot:
    motors: EmulatedRoboClaw
    pose: FloatArray
    wiring: Wiring
    counts: tuple[float, float]
    udp_port: int | None
    published: float = -math.inf


class KinematicWorld:
    """True poses of emulated robots, from their wheel motion.

    Args:
        geometry: the robots' drive.
        clock: the clock the emulated wheels turn in.
        period: wall-clock seconds between polls.
        publish_every: clock seconds between UDP pose messages.
    """

    def __init__(
        self, geometry: Geometry | None = None, clock: Clock | None = None, period: float = 0.005,
        publish_every: float = 0.05,
    ) -> None:
        self.geometry = geometry or Geometry()
        self.clock = clock or MonotonicClock()
        self.period, self.publish_every = period, publish_every
        self._robots: dict[str, _Robot] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="kinematic-world", daemon=True)

    def add(
        self, name: str, motors: EmulatedRoboClaw, start: FloatArray, wiring: Wiring | None = None,
        udp_port: int | None = None,
    ) -> None:
        """Add a robot with its axle centre at ``start`` (x, y, theta)."""
        with self._lock:
            self._robots[name] = _Robot(
                motors, np.asarray(start, dtype=np.float64).reshape(3).copy(), wiring or Wiring(),
                motors.encoders(), udp_port,
            )

    def pose(self, name: str) -> FloatArray:
        """True axle-centre pose (x, y, theta) of a robot, brought up to date."""
        with self._lock:
            robot = self._robots[name]
            self._update(robot)
            return robot.pose.copy()

    def start(self) -> KinematicWorld:
        """Start the background thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            now = self.clock.now()
            with self._lock:
                robots = list(self._robots.values())
                for robot in robots:
                    self._update(robot)
            for robot in robots:
                if robot.udp_port is not None and now - robot.published >= self.publish_every:
                    robot.published = now
                    send_pose(robot.udp_port, now, robot.pose)

    def _update(self, robot: _Robot) -> None:
        counts = robot.motors.encoders()
        d1, d2 = counts[0] - robot.counts[0], counts[1] - robot.counts[1]
        robot.counts = counts
        left, right = robot.wiring.from_channels(d1, d2)
        per_metre = self.geometry.counts_per_metre
        left, right = left / per_metre, right / per_metre
        steps = max(1, int(max(abs(left), abs(right)) / 1e-3))  # sub-millimetre midpoint steps
        x, y, theta = robot.pose
        ds, dth = 0.5 * (left + right) / steps, (right - left) / self.geometry.axle / steps
        for _ in range(steps):
            mid = theta + 0.5 * dth
            x, y, theta = x + ds * math.cos(mid), y + ds * math.sin(mid), theta + dth
        robot.pose = np.array([x, y, math.atan2(math.sin(theta), math.cos(theta))])
