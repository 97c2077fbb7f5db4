"""The rehearsal's air: each emulated frame arrives with the probability the simulated world gives.

:class:`WorldLinks` is the ``success(sender, receiver)`` of the emulated
:class:`~commsnav.drivers.testbed.xbee.Air`. It reads the emulated robots' true poses from the
:class:`~commsnav.drivers.testbed.world.KinematicWorld` (their point ``P``; a static robot
stays on its start) and asks the simulator's channel for the link's success probability,
through one narrow door: :func:`link_success`, the mission's channel model with the world's
correlated shadowing (:mod:`commsnav.core.sim.fading`, drawn once from ``seed``) and fast
fading redrawn every controller round (``1 / controller.rate_hz`` of the clock), as the
simulator does. ``loss`` is an extra, constant chance that a frame is lost on top (fault tests).
"""

from __future__ import annotations

import threading

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.channel import ChannelModel
from commsnav.core.kinematics import point_of
from commsnav.core.mission import Mission
from commsnav.core.sim.fading import ShadowingField, true_success
from commsnav.drivers.clock import Clock
from commsnav.drivers.testbed.world import KinematicWorld


def link_success(
    channel: ChannelModel,
    positions: FloatArray,
    shadow: ShadowingField,
    fast_std: float,
    rng: np.random.Generator,
) -> FloatArray:
    """(N, N) success probability of every link of a formation in the simulated world."""
    return true_success(channel, positions, shadow, fast_std, rng)


class WorldLinks:
    """Per-link success probability from the simulated world (see the module docstring).

    Args:
        mission: the mission (channel, simulation settings, starts).
        world: the emulated robots' true poses.
        clock: the rehearsal's clock.
        offset: the controlled point's offset ahead of the axle, m.
        seed: seed of the shadowing and fading.
        loss: extra chance that any frame is lost.
    """

    def __init__(
        self,
        mission: Mission,
        world: KinematicWorld,
        clock: Clock,
        offset: float,
        seed: int = 0,
        loss: float = 0.0,
    ) -> None:
        sim = mission.spec.simulation
        self.ids = list(mission.ids)
        self.index = {rid: i for i, rid in enumerate(self.ids)}
        self.starts = mission.starts.copy()
        self.world, self.clock, self.offset, self.loss = world, clock, offset, loss
        self.channel = mission.channel()
        self.rng = np.random.default_rng(seed)
        self.shadow = ShadowingField.create(
            len(self.ids), sim.shadowing_db, sim.correlation_distance, self.rng
        )
        self.fast = sim.fast_fading
        self.period = 1.0 / mission.spec.controller.rate_hz
        self._lock = threading.Lock()
        self._p: FloatArray | None = None
        self._at = -np.inf
        self.mobile = set()  # robots with a body in the world
        self.draws = 0

    def positions(self) -> FloatArray:
        """The robots' true points P now."""
        x = self.starts.copy()
        for rid in self.mobile:
            x[self.index[rid]] = point_of(self.world.pose(rid), self.offset)
        return x

    def success(self, sender: str, receiver: str) -> float:
        """Chance that a frame from ``sender`` reaches ``receiver`` now (node ids are robot ids)."""
        with self._lock:
            now = self.clock.now()
            if self._p is None or now - self._at >= self.period:
                self._p = link_success(self.channel, self.positions(), self.shadow, self.fast, self.rng)
                self._at = now
            self.draws += 1
            i, j = self.index.get(sender), self.index.get(receiver)
            if i is None or j is None:  # a radio that is not a robot (a test's intruder) hears everyone
                return 1.0 - self.loss
            return float(self._p[i, j]) * (1.0 - self.loss)
