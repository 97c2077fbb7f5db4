"""The simulated physical world: robots propose, the world disposes.

A robot proposes its next position from its velocity command (its kinematics,
:mod:`.bodies`); the world validates the whole proposed formation before committing it
(pyrobosim's rule): a robot whose disc would leave free space, or overlap another robot, does
not move this step, and the contact is counted as a collision once, when it begins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import BoolArray, FloatArray
from commsnav.core.maps import Map


def integrate(x: FloatArray, u: FloatArray, dt: float, max_speed: FloatArray) -> FloatArray:
    """Single integrator x' = u with the speed saturated per robot (paper section 2).

    Args:
        x: (N, 2) positions.
        u: (N, 2) velocity commands.
        dt: time step, s.
        max_speed: (N,) speed limits, m/s.

    Returns:
        (N, 2) proposed positions.
    """
    speed = np.linalg.norm(u, axis=1)
    scale = np.where(speed > max_speed, max_speed / np.maximum(speed, 1e-12), 1.0)
    return np.asarray(x + u * scale[:, None] * dt, dtype=np.float64)


@dataclass(frozen=True)
class Contact:
    """Who touched what in a step: robot pairs (i < j) and robots against walls."""

    pairs: frozenset[tuple[int, int]]
    walls: frozenset[int]


@dataclass(frozen=True, eq=False)
class World:
    """The static part of the world: the map and the robots' bodies."""

    the_map: Map
    radius: FloatArray  # (N,)
    max_speed: FloatArray  # (N,)

    def step(
        self, x: FloatArray, u: FloatArray, dt: float, frozen: BoolArray, previous: Contact
    ) -> tuple[FloatArray, Contact, int]:
        """Advance one step of single integrators (:func:`integrate`), see :meth:`settle`."""
        proposed = integrate(x, np.where(frozen[:, None], 0.0, u), dt, self.max_speed)
        return self.settle(x, proposed, frozen, previous)

    def settle(
        self, x: FloatArray, proposed: FloatArray, frozen: BoolArray, previous: Contact
    ) -> tuple[FloatArray, Contact, int]:
        """Commit the valid part of a proposed formation.

        Args:
            x: (N, 2) current positions.
            proposed: (N, 2) where the robots' kinematics would take them.
            frozen: (N,) robots that cannot move (stalled or failed): they stay.
            previous: the contacts of the previous step (to count only new ones).

        Returns:
            New positions, this step's contacts, and how many contacts are new (collisions).
        """
        proposed = np.where(frozen[:, None], x, proposed)
        moving = ~frozen & np.any(proposed != x, axis=1)
        wall_hit = np.zeros(len(x), dtype=bool)
        for radius in np.unique(self.radius[moving]):
            group = np.flatnonzero(moving & (self.radius == radius))
            wall_hit[group] = ~self.the_map.discs_free(proposed[group], float(radius))
        proposed = np.where(wall_hit[:, None], x, proposed)
        pairs: set[tuple[int, int]] = set()
        need = self.radius[:, None] + self.radius[None, :]
        before = _distances(x)
        for _ in range(len(x)):  # revert colliding movers until the formation is consistent
            after = _distances(proposed)
            # a pair clashes when it would overlap and get closer (overlapping robots may part)
            clash = np.triu((after < need) & (after < before - 1e-12), k=1)
            if not clash.any():
                break
            for i, j in zip(*np.nonzero(clash), strict=True):
                pairs.add((int(i), int(j)))
                proposed[i] = x[i]
                proposed[j] = x[j]
        contact = Contact(frozenset(pairs), frozenset(np.flatnonzero(wall_hit).tolist()))
        new = len(contact.pairs - previous.pairs) + len(contact.walls - previous.walls)
        return proposed, contact, new


NO_CONTACT = Contact(frozenset(), frozenset())


def _distances(x: FloatArray) -> FloatArray:
    diff = x[:, None, :] - x[None, :, :]
    return np.asarray(np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)), dtype=np.float64)
