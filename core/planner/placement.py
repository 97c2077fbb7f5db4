"""Support placement for a patrol (paper section 5): candidate stations and what a run is.

The patrol robot follows its route (:mod:`.patrol_route`); the support robots stand at
*stations* and should barely move. A placement gives every support robot a station; it
serves a *run* (consecutive samples of the lap, or of the approach) when, with the supports
at their stations and the static robots at their starts, the robust routing is feasible
(mission confidence, ``s >= planner.margin``) at every sample of the run (every
``resolution`` metres along every straight segment: exactly the formations the planner's
motion check evaluates), the stations keep ``max(safe_distance, r_i + r_j)`` + ``PATH_GAP``
from every point of the run's route pieces and ``safe_distance`` from one another and from
the static robots, and every station's disc of radius + clearance lies in free space.

Candidates: points of the free space eroded for the supports' radius + clearance
(+ ``PATH_TOL``) inside every support robot's region (so the route charts reach them), far
enough from the static robots: the supports' starts, the named locations' nearest such
points, points every ``CANDIDATE_SPACING`` metres on a grid and along the boundaries of that
space and of what is left of it beside the lap and the approach (in a corridor the band
beside the route is often only a few centimetres wide, which a grid would miss).
:class:`Clearance` says, for any run, which candidates keep clear of its route pieces (exact
point-to-segment distances, prefix sums over the samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.ops import nearest_points

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.planner.patrol_route import PATH_TOL, PatrolRoute
from commsnav.core.planner.routes import Regions
from commsnav.core.planner.validity import Validity

CANDIDATE_SPACING = 0.5  # m
PATH_GAP = 0.02  # m kept beyond the separation from the route and the static robots


@dataclass(frozen=True)
class Placement:
    """Stations of the support robots for one run of the lap (or of the approach).

    Attributes:
        stations: (M, 2) station of every support robot (in ``PlacementResult.support``
            order).
        first: index of the run's first sample (lap samples, then approach samples).
        last: index of its last sample; the next run starts at this sample (the patrol
            robot waits there while the supports move).
        legs: the legs of the lap the run touches (empty for the approach).
        slack: lowest routing slack over the run's samples (SOCP).
        travel: shortest-path metres from where the supports were to these stations.
    """

    stations: FloatArray
    first: int
    last: int
    legs: tuple[int, ...]
    slack: float
    travel: float


@dataclass(frozen=True)
class PlacementResult:
    """The placements of a patrol: the lap's runs in order, and the approach's.

    Attributes:
        support: indices of the support robots (the mobile robots but the patrol robot).
        placements: the lap's runs, covering its samples in order (one when fixed).
        approach: the approach's runs; empty when the lap's first stations serve it.
        candidates: candidate stations considered.
        evaluations: placement feasibility evaluations.
        samples: route samples checked (lap and approach).
    """

    support: tuple[int, ...]
    placements: tuple[Placement, ...]
    approach: tuple[Placement, ...]
    candidates: int
    evaluations: int
    samples: int

    @property
    def fixed(self) -> bool:
        """True when one placement serves the whole lap (the supports never move in laps)."""
        return len(self.placements) == 1


@dataclass(frozen=True)
class Unserved:
    """The best placement found for a run that no placement was found to serve.

    Attributes:
        choice: candidate index per support robot of that placement.
        sample: index of its worst sample.
        timed_out: the search stopped at its deadline, not at a local optimum.
    """

    choice: tuple[int, ...]
    sample: int
    timed_out: bool = False


def candidate_stations(validity: Validity, route: PatrolRoute, support: tuple[int, ...],
                       regions: Regions) -> FloatArray:
    """Candidate stations (C, 2), see the module docstring."""
    mission = validity.mission
    spec = mission.spec
    radius = max(spec.robots[i].radius for i in support) + spec.planner.clearance
    region = mission.map.eroded(radius + PATH_TOL)
    sep = leader_separation(validity, support)
    statics = [i for i, r in enumerate(spec.robots) if r.is_static]
    sep_static = [max(spec.planner.safe_distance, spec.robots[i].radius + radius) + PATH_GAP
                  for i in statics]
    near_static = shapely.union_all([shapely.Point(mission.starts[i]).buffer(s, quad_segs=8)
                                     for i, s in zip(statics, sep_static, strict=True)])
    space = region.difference(near_static)

    def band(paths: list[FloatArray]) -> shapely.Geometry:
        lines = [shapely.LineString(p) if len(p) > 1 else shapely.Point(p[0]) for p in paths]
        return shapely.union_all([g.buffer(sep, quad_segs=8) for g in lines])

    lap, approach = list(route.legs), [route.approach]
    pts = [mission.starts[list(support)]]
    for keep in (space, space.difference(band(lap)), space.difference(band(lap + approach)),
                 space.difference(band(approach))):
        for ring in shapely.get_rings(shapely.get_parts(keep)):
            at = np.arange(0.0, ring.length, CANDIDATE_SPACING)
            pts.append(shapely.get_coordinates(shapely.line_interpolate_point(ring, at)))
    x0, y0, x1, y1 = space.bounds
    gx, gy = np.meshgrid(np.arange(x0, x1, CANDIDATE_SPACING),
                         np.arange(y0, y1, CANDIDATE_SPACING))
    pts.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
    for name in sorted(mission.map.locations):
        near = nearest_points(space, shapely.Point(mission.point(name)))[0]
        pts.append(np.asarray(near.coords, dtype=np.float64))
    cand = np.concatenate(pts)
    # exact checks (the eroded region and its differences are polygon approximations)
    free = mission.map.free
    clear = shapely.contains_xy(free, cand[:, 0], cand[:, 1]) & ~shapely.dwithin(
        free.boundary, shapely.points(cand), radius)
    d = np.linalg.norm(cand[:, None] - mission.starts[statics][None], axis=2)
    clear &= np.all(d >= np.asarray(sep_static)[None] - PATH_GAP - 1e-9, axis=1)
    for i in support:  # the route charts of every support robot reach the station
        clear &= shapely.covered_by(shapely.points(cand), regions.region(i))
    return _dedupe(cand[clear], 0.25 * CANDIDATE_SPACING)


def leader_separation(validity: Validity, support: tuple[int, ...]) -> float:
    """Distance a station keeps from the patrol route: the pair separation + PATH_GAP."""
    spec = validity.mission.spec
    task = spec.task.patrol
    r_leader = spec.robots[validity.mission.index(task.robot)].radius if task else 0.0
    r_support = max(spec.robots[i].radius for i in support)
    return max(spec.planner.safe_distance, r_leader + r_support) + PATH_GAP


def _dedupe(points: FloatArray, spacing: float) -> FloatArray:
    """Drop points closer than ``spacing`` to an earlier point (first ones win)."""
    keep: list[int] = []
    for i, p in enumerate(points):
        if not keep or np.min(np.linalg.norm(points[keep] - p, axis=1)) >= spacing:
            keep.append(i)
    return np.asarray(points[keep], dtype=np.float64).reshape(-1, 2)


class Clearance:
    """Which candidates keep clear of the route pieces of a run (exact distances).

    Samples are the lap's then the approach's (one index space); a run is a range of
    consecutive samples of one of them, and its route pieces are the segments between
    consecutive samples (each sample is on the route, so they are the route itself).
    """

    def __init__(self, candidates: FloatArray, samples: FloatArray, breaks: IntArray,
                 separation: float) -> None:
        """Distances of every candidate to every route piece.

        Args:
            candidates: (C, 2) candidate stations.
            samples: (P, 2) route samples, the lap's then the approach's.
            breaks: indices of samples that start a new polyline (no piece leads to them).
            separation: the distance a station keeps from the route.
        """
        n = len(samples)
        nxt = np.minimum(np.arange(n) + 1, n - 1)
        last = np.zeros(n, dtype=bool)
        last[np.asarray(breaks, dtype=np.int64) - 1] = True
        last[-1] = True
        nxt[last] = np.flatnonzero(last)  # the last sample of a polyline: the point itself
        a, ab = samples, samples[nxt] - samples
        den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        blocked = np.zeros((len(candidates), n), dtype=bool)
        self._point = np.zeros((len(candidates), n), dtype=bool)
        for lo in range(0, len(candidates), 128):
            c = candidates[lo:lo + 128, None, :]
            t = np.clip(np.einsum("cij,ij->ci", c - a, ab) / den, 0.0, 1.0)
            blocked[lo:lo + 128] = np.linalg.norm(c - (a + t[..., None] * ab), axis=2) < separation
            self._point[lo:lo + 128] = np.linalg.norm(c - a, axis=2) < separation
        self._prefix = np.concatenate([np.zeros((len(candidates), 1), dtype=np.int32),
                                       np.cumsum(blocked, axis=1, dtype=np.int32)], axis=1)

    def allowed(self, first: int, last: int) -> BoolArray:
        """(C,) candidates clear of the route from sample ``first`` to ``last``."""
        if last <= first:
            return np.asarray(~self._point[:, first])
        return np.asarray(self._prefix[:, last] - self._prefix[:, first] == 0)
