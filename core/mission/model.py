"""The loaded mission: its spec, its map, and the id <-> index mapping core works with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.channel import FinkChannel, PolynomialChannel
from commsnav.core.maps import Map
from commsnav.core.mission.spec import ChannelSpec, MissionSpec, Point


@dataclass(frozen=True, eq=False)
class Mission:
    """A loaded, checked mission: the spec, its map and the id <-> index mapping.

    Attributes:
        spec: the validated file content.
        map: the environment.
        source: the mission file.
        digest: SHA-256 of the mission file and map file contents.
    """

    spec: MissionSpec
    map: Map
    source: str
    digest: str

    @property
    def name(self) -> str:
        """The mission's name."""
        return self.spec.name

    @property
    def ids(self) -> tuple[str, ...]:
        """Robot ids in index order."""
        return tuple(r.id for r in self.spec.robots)

    def index(self, robot_id: str) -> int:
        """Index of a robot id."""
        return self.ids.index(robot_id)

    @property
    def starts(self) -> FloatArray:
        """Start formation (N, 2)."""
        return np.array([r.start for r in self.spec.robots], dtype=np.float64)

    @property
    def mobile(self) -> tuple[int, ...]:
        """Indices of the robots that move."""
        return tuple(i for i, r in enumerate(self.spec.robots) if not r.is_static)

    def point(self, where: Point | str) -> tuple[float, float]:
        """A point given as coordinates or a named location (already checked to exist)."""
        if isinstance(where, str):
            x, y = self.map.locations[where]
            return (float(x), float(y))
        return (float(where[0]), float(where[1]))

    def channel(self) -> FinkChannel | PolynomialChannel:
        """The mission's channel model, with the map's walls for the multi-wall loss."""
        return build_channel(self.spec.channel, self.map)


def build_channel(c: ChannelSpec, the_map: Map) -> FinkChannel | PolynomialChannel:
    """The channel model a channel section describes, with the map's walls (multi-wall loss)."""
    walls, weights = the_map.walls, the_map.wall_weights
    if c.model == "polynomial":
        return PolynomialChannel(
            l=c.l,
            u=c.u,
            var_max=c.var_max,
            path_loss_exponent=c.path_loss_exponent,
            wall_loss_db=c.wall_loss_db,
            walls=walls,
            wall_weights=weights,
        )
    return FinkChannel(
        l0_dbm=c.l0_dbm,
        path_loss_exponent=c.path_loss_exponent,
        noise_dbm=c.noise_dbm,
        sigma_f2=c.sigma_f2,
        variance=c.variance,
        var_a=c.var_a,
        var_b=c.var_b,
        wall_loss_db=c.wall_loss_db,
        walls=walls,
        wall_weights=weights,
    )
