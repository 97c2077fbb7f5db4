"""The Scarab's differential drive, driven as a single integrator: pure kinematics.

The controllers command the velocity ``u = (vx, vy)`` of a point; a differential drive cannot
move sideways, so the base controls the point ``P`` at distance ``d`` (``offset``) ahead of
the axle centre ``C`` on the robot's heading ``theta``::

    P = C + d (cos theta, sin theta)
    dP/dt = R(theta) [v, d omega]        (v forward speed, omega turn rate)

which is invertible for ``d > 0`` (feedback linearisation):

    v     =  cos(theta) vx + sin(theta) vy
    omega = (-sin(theta) vx + cos(theta) vy) / d

so P moves exactly as commanded whenever the wheels can follow. Wheels: ``v_left = v - omega
L / 2``, ``v_right = v + omega L / 2`` (axle L); both wheel speeds are scaled by one factor to
stay within the maximum wheel speed, then the change from the previous command by one factor
to stay within the maximum acceleration. The robot's base (``commsnav.drivers.base``) and the
simulator (``commsnav.core.sim.bodies``) call these same functions.

Every function takes scalars or arrays (one value per robot) and broadcasts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from commsnav.core.arrays import FloatArray

Num = Any  # a float or an array of floats (numpy broadcasts both)


@dataclass(frozen=True)
class DriveGeometry:
    """The Scarab's drive (field notes section 4) and the linearisation offset, SI units."""

    axle: float = 0.255
    max_wheel_speed: float = 0.8
    max_accel: float = 1.0
    offset: float = 0.20


def point_to_unicycle(velocity: FloatArray, theta: Num, offset: float) -> tuple[Num, Num]:
    """Point velocity (..., 2) of P to (v, omega) (the feedback linearisation)."""
    u = np.asarray(velocity, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    vx, vy = u[..., 0], u[..., 1]
    return c * vx + s * vy, (-s * vx + c * vy) / offset


def unicycle_to_point(v: Num, omega: Num, theta: Num, offset: float) -> FloatArray:
    """(v, omega) to the velocity (..., 2) of P (the forward map)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v - s * offset * omega, s * v + c * offset * omega], axis=-1)


def unicycle_to_wheels(v: Num, omega: Num, axle: float) -> tuple[Num, Num]:
    """(v, omega) to (left, right) wheel speeds, m/s."""
    return v - 0.5 * axle * omega, v + 0.5 * axle * omega


def wheels_to_unicycle(left: Num, right: Num, axle: float) -> tuple[Num, Num]:
    """(left, right) wheel speeds to (v, omega)."""
    return 0.5 * (left + right), (right - left) / axle


def saturate_wheels(
    target: tuple[Num, Num], previous: tuple[Num, Num], dt: float, max_speed: float, max_accel: float
) -> tuple[Num, Num]:
    """Limit wheel speeds to ``max_speed`` and their change to ``max_accel * dt``.

    Each limit scales the two wheels by one factor (the speed limit scales the target, the
    acceleration limit the step from ``previous``), so the turn's curvature is kept by the
    speed limit and the step's direction by the acceleration limit.
    """
    left, right = np.asarray(target[0], dtype=np.float64), np.asarray(target[1], dtype=np.float64)
    peak = np.maximum(np.abs(left), np.abs(right))
    with np.errstate(divide="ignore", over="ignore"):
        scale = np.where(peak > max_speed, max_speed / peak, 1.0)
    left, right = left * scale, right * scale
    dl, dr = left - previous[0], right - previous[1]
    step = np.maximum(np.abs(dl), np.abs(dr))
    room = max_accel * dt
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        scale = np.where(step > room, room / step, 1.0)
    out_l, out_r = previous[0] + dl * scale, previous[1] + dr * scale
    if np.ndim(out_l) == 0:
        return float(out_l), float(out_r)
    return out_l, out_r


def integrate_odometry(pose: FloatArray, left: Num, right: Num, axle: float) -> FloatArray:
    """Move axle-centre poses (..., 3) = (x, y, theta) by wheel travels ``left``, ``right`` (m), on arcs."""
    p = np.asarray(pose, dtype=np.float64)
    x, y, theta = p[..., 0], p[..., 1], p[..., 2]
    ds, dtheta = 0.5 * (left + right), (right - left) / axle
    straight = np.abs(dtheta) < 1e-9
    safe = np.where(straight, 1.0, dtheta)
    radius = ds / safe
    end, mid = theta + dtheta, theta + 0.5 * dtheta
    dx = np.where(straight, ds * np.cos(mid), radius * (np.sin(end) - np.sin(theta)))
    dy = np.where(straight, ds * np.sin(mid), -radius * (np.cos(end) - np.cos(theta)))
    heading = np.arctan2(np.sin(end), np.cos(end))
    return np.stack([x + dx, y + dy, heading], axis=-1)


def point_of(pose: FloatArray, offset: float) -> FloatArray:
    """Position (..., 2) of the controlled point P of axle-centre poses (..., 3)."""
    p = np.asarray(pose, dtype=np.float64)
    return np.stack([p[..., 0] + offset * np.cos(p[..., 2]), p[..., 1] + offset * np.sin(p[..., 2])], axis=-1)


def centre_pose(point: FloatArray, theta: Num, offset: float) -> FloatArray:
    """The axle-centre poses (..., 3) whose controlled point P is at ``point`` (..., 2)."""
    q = np.asarray(point, dtype=np.float64)
    th = np.broadcast_to(np.asarray(theta, dtype=np.float64), q.shape[:-1])
    return np.stack([q[..., 0] - offset * np.cos(th), q[..., 1] - offset * np.sin(th), th], axis=-1)
