"""The true world of a trial: the channel the robots really have, drawn from the trial's seed.

The mission's ``channel`` is what the planner and the controllers believe. The world adds, in
dB on every link's path loss (docs/channel.md):

1. **mismatch** (``world.mismatch: gaussian``): per-trial offsets of L0, of the path-loss
   exponent n and of the loss per wall, drawn once from zero-mean Gaussians with the
   mission's standard deviations (n + dn is kept >= 1, the wall loss >= 0). A link of length
   d crossing w walls loses ``-dL0 + 10 dn log10(d) + dw w`` dB more than the model says:
   for the M1 model exactly the model with ``L0 + dL0``, ``n + dn`` and ``wall + dw``;
2. **shadowing**: the spatially correlated field of :mod:`.fading` (a property of places);
3. **fast fading**: zero-mean noise on the success probability, redrawn every round.

:meth:`TrueWorld.create` draws the shadowing field first and the mismatch second, before the
trial's generator serves anything a system does, so every system of a trial meets the same
world (``world.mismatch: none`` draws nothing: the trial's later draws are as without the
section).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.channel import FinkChannel, PolynomialChannel, pair_distances, wall_crossings
from commsnav.core.mission import Mission
from commsnav.core.sim.fading import ShadowingField

_MIN_DISTANCE = 0.05  # the channel models' closest distance, m
_MIN_EXPONENT = 1.0


@dataclass(frozen=True)
class WorldDraw:
    """The mismatch of one trial: offsets added to the model's L0, exponent and wall loss."""

    mismatch: str = "none"
    l0_offset_db: float = 0.0
    exponent_offset: float = 0.0
    wall_offset_db: float = 0.0

    def extra_loss_db(self, distance: FloatArray, walls_crossed: FloatArray) -> FloatArray:
        """Extra path loss of links (dB) of the given lengths (m) and wall counts."""
        d = np.maximum(distance, _MIN_DISTANCE)
        loss = -self.l0_offset_db + 10.0 * self.exponent_offset * np.log10(d)
        return np.asarray(loss + self.wall_offset_db * walls_crossed, dtype=np.float64)


def draw_mismatch(mission: Mission, rng: np.random.Generator) -> WorldDraw:
    """The trial's mismatch (no draw at all for ``mismatch: none``)."""
    spec = mission.spec.world
    if spec.mismatch == "none":
        return WorldDraw()
    ch = mission.spec.channel
    dl0, dn, dw = rng.normal(0.0, 1.0, size=3) * [
        spec.l0_std_db, spec.path_loss_exponent_std, spec.wall_loss_std_db
    ]
    return WorldDraw(
        mismatch=spec.mismatch,
        l0_offset_db=float(dl0),
        exponent_offset=float(max(dn, _MIN_EXPONENT - ch.path_loss_exponent)),
        wall_offset_db=float(max(dw, -ch.wall_loss_db)),
    )


@dataclass(frozen=True)
class LinkState:
    """Every ordered link of the team at one round (N robots).

    Attributes:
        mean: (N, N) mean success probability with shadowing and mismatch, no fading.
        fading: (N, N) this round's fast-fading draw, added to the success probability.
        success: (N, N) ``clip(mean + fading, 0, 1)``: the success probability a frame has when
            nothing else is on the air (zero diagonal).
        snr: (N, N) linear signal-to-noise ratio of every link (``mean`` is the channel's rate
            at it), for carrier sensing and interference.
    """

    mean: FloatArray
    fading: FloatArray
    success: FloatArray
    snr: FloatArray


@dataclass(frozen=True, eq=False)
class TrueWorld:
    """The channel of the simulated world in one trial.

    Attributes:
        channel: the mission's channel model (the model the world departs from).
        shadow: the trial's shadowing field.
        draw: the trial's mismatch.
        fast_std: standard deviation of the fast fading on the success probability.
    """

    channel: FinkChannel | PolynomialChannel
    shadow: ShadowingField
    draw: WorldDraw
    fast_std: float

    @classmethod
    def create(cls, mission: Mission, rng: np.random.Generator) -> TrueWorld:
        """Draw the trial's world: the shadowing field, then the mismatch."""
        sim = mission.spec.simulation
        shadow = ShadowingField.create(len(mission.ids), sim.shadowing_db, sim.correlation_distance, rng)
        return cls(mission.channel(), shadow, draw_mismatch(mission, rng), sim.fast_fading)

    def links(self, positions: FloatArray, rng: np.random.Generator) -> LinkState:
        """The links of a formation (N, 2) now: draws this round's fast fading."""
        x = np.asarray(positions, dtype=np.float64)
        n = x.shape[0]
        dist = pair_distances(x[None])[0]
        crossed = wall_crossings(x[None], self.channel.walls, self.channel.wall_weights)[0]
        extra = self.shadow.loss_db(x)
        if self.draw.mismatch != "none":
            extra = extra + self.draw.extra_loss_db(dist, crossed)
        mean, _ = self.channel.rate_of(dist, crossed, extra)
        snr = 10.0 ** (self.channel.snr_db(dist, crossed, extra) / 10.0)
        diag = np.arange(n)
        mean[diag, diag] = 0.0
        snr[diag, diag] = 0.0
        fading = rng.normal(0.0, self.fast_std, size=(n, n)) if self.fast_std > 0.0 else np.zeros((n, n))
        success = np.clip(mean + fading, 0.0, 1.0)
        success[diag, diag] = 0.0
        return LinkState(mean, fading, success, snr)

    def record(self) -> dict[str, Any]:
        """What run.json records of the world that was drawn."""
        ch = self.channel
        true: dict[str, float] = {
            "path_loss_exponent": ch.path_loss_exponent + self.draw.exponent_offset,
            "wall_loss_db": ch.wall_loss_db + self.draw.wall_offset_db,
        }
        if isinstance(ch, FinkChannel):
            true = {"l0_dbm": ch.l0_dbm + self.draw.l0_offset_db, **true}
        return {
            "mismatch": self.draw.mismatch,
            "offsets": {
                "l0_db": self.draw.l0_offset_db,
                "path_loss_exponent": self.draw.exponent_offset,
                "wall_loss_db": self.draw.wall_offset_db,
            },
            "true": true,
            "shadowing_db": self.shadow.sigma_db,
            "correlation_distance": self.shadow.correlation_distance,
            "fast_fading": self.fast_std,
        }

