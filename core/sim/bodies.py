"""How the simulated robots move and where they believe they are.

The mission's ``simulation.kinematics`` and ``simulation.localisation`` sections:

* :class:`PointBodies`: the paper's single integrators, ``x' = u`` with the speed saturated.
* :class:`DriveBodies`: the Scarab's differential drive. The commanded point velocity goes
  through the feedback linearisation of :mod:`commsnav.core.kinematics` (the function the
  robot's base calls), the wheel-speed and acceleration limits, and an exact arc per motion
  step. The position the world, the logs and the controllers use is the controlled point P,
  ``offset`` ahead of the axle (as on the robot); the robot's disc is checked at P.

Both propose a formation; the :class:`~.world.World` accepts or refuses each robot's move, and
:meth:`commit` keeps the accepted ones (a refused robot stays put, and a drive stops its
wheels).

:class:`Localisation` gives the position a robot believes: the true one plus a first-order
Gauss-Markov error per robot and axis (stationary std ``std``; correlation time ``tau``, 0:
independent at every controller round), drawn at the rounds. The heading is known exactly.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray
from commsnav.core.kinematics import (
    centre_pose,
    integrate_odometry,
    point_of,
    point_to_unicycle,
    saturate_wheels,
    unicycle_to_wheels,
)
from commsnav.core.mission.world_spec import KinematicsSpec, LocalisationSpec
from commsnav.core.sim.world import integrate


class Bodies(Protocol):
    """The robots' kinematics in the world."""

    def propose(self, x: FloatArray, u: FloatArray, dt: float, frozen: BoolArray) -> FloatArray:
        """(N, 2) positions the commands ``u`` (N, 2) would reach from ``x`` in ``dt``."""
        ...

    def commit(self, accepted: BoolArray) -> None:
        """The world let these robots make their proposed move; the others stayed."""
        ...


class PointBodies:
    """Single integrators with a speed limit per robot."""

    def __init__(self, max_speed: FloatArray) -> None:
        self.max_speed = np.asarray(max_speed, dtype=np.float64)

    def propose(self, x: FloatArray, u: FloatArray, dt: float, frozen: BoolArray) -> FloatArray:
        """``x + u dt`` with ``|u|`` capped."""
        return integrate(x, np.where(frozen[:, None], 0.0, u), dt, self.max_speed)

    def commit(self, accepted: BoolArray) -> None:
        """Single integrators have no state of their own."""


class DriveBodies:
    """Differential drives controlled at the point ``offset`` ahead of the axle."""

    def __init__(self, starts: FloatArray, max_speed: FloatArray, spec: KinematicsSpec) -> None:
        self.spec = spec
        self.max_speed = np.asarray(max_speed, dtype=np.float64)
        n = len(starts)
        self.pose = centre_pose(np.asarray(starts, dtype=np.float64), np.full(n, spec.heading), spec.offset)
        self.wheels = np.zeros((n, 2))
        self._next_pose = self.pose
        self._next_wheels = self.wheels

    def propose(self, x: FloatArray, u: FloatArray, dt: float, frozen: BoolArray) -> FloatArray:
        """Linearise, saturate the wheels, drive one arc; frozen robots brake to a stop."""
        g = self.spec
        speed = np.linalg.norm(u, axis=1)
        cap = np.where(speed > self.max_speed, self.max_speed / np.maximum(speed, 1e-12), 1.0)
        command = np.where(frozen[:, None], 0.0, u * cap[:, None])
        v, omega = point_to_unicycle(command, self.pose[:, 2], g.offset)
        target = unicycle_to_wheels(v, omega, g.axle)
        left, right = saturate_wheels(target, (self.wheels[:, 0], self.wheels[:, 1]), dt, g.max_wheel_speed,
                                      g.max_accel)
        left, right = np.where(frozen, 0.0, left), np.where(frozen, 0.0, right)
        self._next_wheels = np.stack([left, right], axis=1)
        self._next_pose = np.where(frozen[:, None], self.pose,
                                   integrate_odometry(self.pose, left * dt, right * dt, g.axle))
        return point_of(self._next_pose, g.offset)

    def commit(self, accepted: BoolArray) -> None:
        """Accepted robots take their new pose; refused ones stay with their wheels stopped."""
        self.pose = np.where(accepted[:, None], self._next_pose, self.pose)
        self.wheels = np.where(accepted[:, None], self._next_wheels, 0.0)


def make_bodies(spec: KinematicsSpec, starts: FloatArray, max_speed: FloatArray) -> Bodies:
    """The bodies a kinematics section asks for."""
    if spec.model == "differential_drive":
        return DriveBodies(starts, max_speed, spec)
    return PointBodies(max_speed)


class Localisation:
    """The error between where each robot is and where it believes it is."""

    def __init__(self, spec: LocalisationSpec, n: int, round_time: float) -> None:
        self.std = spec.std
        self.decay = math.exp(-round_time / spec.correlation_time) if spec.correlation_time > 0.0 else 0.0
        self.error = np.zeros((n, 2))
        self._started = False

    def believed(self, x: FloatArray, rng: np.random.Generator) -> FloatArray:
        """The positions the robots believe at this round (draws only when ``std`` > 0)."""
        if self.std == 0.0:
            return np.asarray(x, dtype=np.float64).copy()
        fresh = rng.normal(0.0, self.std, size=self.error.shape)
        if self._started:
            self.error = self.decay * self.error + math.sqrt(1.0 - self.decay**2) * fresh
        else:
            self.error, self._started = fresh, True  # start from the stationary distribution
        return np.asarray(x + self.error, dtype=np.float64)
