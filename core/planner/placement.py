"""Support placement for a patrol (paper section 5): stations that serve the whole route.

The patrol robot follows its route (:mod:`.patrol_route`); the support robots should barely
move. A *placement* gives every support robot a station; it serves a set of legs when, with
the supports at their stations and the static robots at their starts, the robust routing is
feasible (mission confidence, ``s >= planner.margin``) at every sample of those legs (every
``resolution`` metres along every straight segment: exactly the formations the planner's
motion check evaluates), and the stations keep ``safe_distance`` from one another, from the
static robots and from every point of the route (discs of radius + clearance in free space).

Candidates: points of the free space (eroded for the supports' radius + clearance) at least
``safe_distance`` + ``PATH_GAP`` from the route (approach included) and from static robots:
the named locations' nearest such points, the supports' starts, points every
``CANDIDATE_SPACING`` metres along the region's boundary and on a grid inside it; only
points the supports' chart covers exactly are kept (the RRT can reach them).

The search minimises the supports' travel (shortest-path metres from where they are to their
stations, robots assigned to stations optimally) subject to serving the legs:

1. seeds: every combination of named-location candidates, the supports' starts, and relays
   evenly spaced along the shortest path from the flows' static end to the farthest sample;
2. if no seed serves the legs, an ascent on the lowest routing slack over the hardest
   samples (moves to candidates within ``NEIGHBOUR_RADIUS``) until one does;
3. from the cheapest feasible seeds, a descent: move one station at a time to the cheapest
   candidate that keeps the placement feasible, re-assign robots, repeat until stable.

Feasibility is decided lazily: a few recently failing samples, then a sample every metre and
at every vertex, then all samples, each with one batched channel evaluation
(``matrices_batch``) and the exact cheap checks (:func:`feasible_batch`). A placement is only
accepted after the check of all samples. The result is feasible by construction; minimal
travel is a local optimum, not a proven one.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.ops import nearest_points

from commsnav.core.arrays import FloatArray, IntArray
from commsnav.core.planner.budget import Budget
from commsnav.core.planner.patrol_route import PATH_TOL, PatrolRoute, geodesic_distances
from commsnav.core.planner.rrt import TeamChart
from commsnav.core.planner.validity import Validity
from commsnav.core.routing.solver import feasible_batch

CANDIDATE_SPACING = 0.5  # m
PATH_GAP = 0.02  # m kept beyond safe_distance from the route and the static robots
COARSE_STEP = 1.0  # m; the second stage of the lazy check
NEIGHBOUR_RADIUS = 3.0  # m; ascent moves
DESCENT_SEEDS = 2  # cheapest feasible seeds descended from
_FRONT = 16  # recently failing samples checked first


@dataclass(frozen=True)
class Placement:
    """Stations of the support robots for some legs of the lap.

    Attributes:
        stations: (M, 2) station of every support robot (in ``PlacementResult.support``
            order).
        legs: the legs of the lap it serves.
        slack: lowest routing slack over those legs' samples (SOCP).
        travel: shortest-path metres from where the supports were to these stations.
    """

    stations: FloatArray
    legs: tuple[int, ...]
    slack: float
    travel: float


@dataclass(frozen=True)
class PlacementResult:
    """The placements of a patrol, in leg order (one when the stations are fixed).

    Attributes:
        support: indices of the support robots (the mobile robots but the patrol robot).
        placements: placements covering the legs 0..L-1 in order.
        candidates: candidate stations considered.
        evaluations: placement feasibility evaluations.
        samples: patrol samples checked.
    """

    support: tuple[int, ...]
    placements: tuple[Placement, ...]
    candidates: int
    evaluations: int
    samples: int

    @property
    def fixed(self) -> bool:
        """True when one placement serves the whole patrol (the supports never move)."""
        return len(self.placements) == 1


@dataclass(frozen=True)
class Unserved:
    """The best placement found for legs that no placement serves.

    Attributes:
        stations: (M, 2) the placement with the highest lowest slack found.
        sample: index of its worst sample.
        timed_out: the search stopped at its deadline, not at a local optimum.
    """

    stations: FloatArray
    sample: int
    timed_out: bool = False


def candidate_stations(validity: Validity, route: PatrolRoute, support: tuple[int, ...],
                       team: TeamChart) -> FloatArray:
    """Candidate stations (C, 2), see the module docstring."""
    mission = validity.mission
    spec = mission.spec
    radius = max(spec.robots[i].radius for i in support) + spec.planner.clearance
    region = mission.map.eroded(radius + PATH_TOL)
    sep = spec.planner.safe_distance + PATH_GAP
    statics = [i for i, r in enumerate(spec.robots) if r.is_static]
    sep_static = [max(sep, spec.robots[i].radius + radius + PATH_GAP) for i in statics]
    lines = [shapely.LineString(p) if len(p) > 1 else shapely.Point(p[0])
             for p in (*route.legs, route.approach)]
    keep_out = shapely.union_all([g.buffer(sep, quad_segs=8) for g in lines]
                                 + [shapely.Point(mission.starts[i]).buffer(s, quad_segs=8)
                                    for i, s in zip(statics, sep_static, strict=True)])
    ok = region.difference(keep_out)
    pts = [mission.starts[list(support)]]
    for ring in shapely.get_rings(shapely.get_parts(ok)):
        at = np.arange(0.0, ring.length, CANDIDATE_SPACING)
        pts.append(shapely.get_coordinates(shapely.line_interpolate_point(ring, at)))
    x0, y0, x1, y1 = ok.bounds
    gx, gy = np.meshgrid(np.arange(x0, x1, CANDIDATE_SPACING), np.arange(y0, y1, CANDIDATE_SPACING))
    pts.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
    for name in sorted(mission.map.locations):
        near = nearest_points(ok, shapely.Point(mission.point(name)))[0]
        pts.append(np.asarray(near.coords, dtype=np.float64))
    cand = np.concatenate(pts)
    # exact checks (the eroded region and its difference are polygon approximations)
    geoms = shapely.points(cand)
    free = mission.map.free
    clear = shapely.contains_xy(free, cand[:, 0], cand[:, 1]) & ~shapely.dwithin(
        free.boundary, geoms, radius)
    far = shapely.distance(shapely.union_all(lines), geoms) >= sep - 1e-9
    d = np.linalg.norm(cand[:, None] - mission.starts[statics][None], axis=2)
    cand = cand[clear & far & np.all(d >= np.asarray(sep_static)[None] - 1e-9, axis=1)]
    cand = _dedupe(cand, 0.25 * CANDIDATE_SPACING)
    chart = team.chart_of(support[0])  # keep what the RRT can reach exactly
    return np.array([p for p in cand if chart.from_world(p)[1] <= 1e-6]).reshape(-1, 2)


def _dedupe(points: FloatArray, spacing: float) -> FloatArray:
    """Drop points closer than ``spacing`` to an earlier point (first ones win)."""
    keep: list[int] = []
    for i, p in enumerate(points):
        if not keep or np.min(np.linalg.norm(points[keep] - p, axis=1)) >= spacing:
            keep.append(i)
    return np.asarray(points[keep], dtype=np.float64)


class PlacementSearch:
    """Placement search over a fixed candidate set (see the module docstring).

    Attributes:
        evaluations: feasibility evaluations so far.
        budget: after its deadline an ascent gives up (no placement found).
        finish_by: after this budget's deadline a descent stops improving.
    """

    def __init__(self, validity: Validity, route: PatrolRoute, support: tuple[int, ...],
                 candidates: FloatArray, budget: Budget) -> None:
        """Precompute what every evaluation shares.

        Args:
            validity: the mission's validity checker (channel, solver, margin).
            route: the patrol route and its samples.
            support: indices of the support robots.
            candidates: (C, 2) candidate stations.
            budget: the time budget after which searches stop improving.
        """
        mission = validity.mission
        self.v, self.route, self.support, self.cand = validity, route, support, candidates
        self.budget = self.finish_by = budget
        self.base = mission.starts.copy()
        radius = np.array([r.radius for r in mission.spec.robots])
        sep = max(mission.spec.planner.safe_distance, 2 * float(radius[list(support)].max()))
        d = np.linalg.norm(candidates[:, None] - candidates[None], axis=2)
        self.sep_ok = d >= sep
        self.evaluations = 0
        self._front: list[int] = []
        self._distances: dict[tuple[float, float], FloatArray] = {}

    # -- evaluations ----------------------------------------------------------------------

    def formations(self, stations: FloatArray, idx: IntArray) -> FloatArray:
        """Formations (B, N, 2) with the supports at ``stations``, the robot at samples idx."""
        f = np.repeat(self.base[None], len(idx), axis=0)
        f[:, list(self.support)] = stations
        f[:, self.route.robot] = self.route.samples[idx]
        return f

    def first_failure(self, choice: tuple[int, ...], idx: IntArray) -> int | None:
        """The first sample of ``idx`` whose routing is infeasible, None if all are feasible."""
        if len(idx) == 0:
            return None
        self.evaluations += 1
        means, variances = self.v.channel.matrices_batch(self.formations(self.cand[list(choice)],
                                                                         idx))
        ok = feasible_batch(self.v.solver, means, variances, self.v.margin, stop_early=True)
        bad = np.flatnonzero(~ok)
        return int(idx[bad[0]]) if bad.size else None

    def slacks(self, stations: FloatArray, idx: IntArray) -> FloatArray:
        """Routing slack s (SOCP) at the samples idx; -inf where the solver fails."""
        means, variances = self.v.channel.matrices_batch(self.formations(stations, idx))
        out = np.array([self.v.solver.solve(m, var, self.v.margin).slack
                        for m, var in zip(means, variances, strict=True)])
        return np.where(np.isfinite(out), out, -np.inf)

    def separated(self, choice: tuple[int, ...]) -> bool:
        """Whether the stations keep the robots' separation from one another."""
        c = list(choice)
        return len(set(c)) == len(c) and bool(self.sep_ok[np.ix_(c, c)].sum() == len(c) ** 2
                                              - len(c))

    def serves(self, choice: tuple[int, ...], idx: IntArray, coarse: IntArray) -> bool:
        """Lazy feasibility: recent failures, then the coarse samples, then all of ``idx``."""
        if not self.separated(choice):
            return False
        members = set(idx.tolist())
        front = np.array([s for s in self._front if s in members], dtype=np.int64)
        for stage in (front, coarse, idx):
            fail = self.first_failure(choice, stage)
            if fail is not None:
                if fail in self._front:
                    self._front.remove(fail)
                self._front = [fail, *self._front][:_FRONT]
                return False
        return True

    # -- the search -----------------------------------------------------------------------

    def search(self, legs: tuple[int, ...], origins: FloatArray, seeds: list[tuple[int, ...]]
               ) -> tuple[int, ...] | Unserved:
        """The cheapest placement found that serves ``legs``, or the best failure.

        Args:
            legs: legs of the lap to serve.
            origins: (M, 2) where the supports are before moving to their stations.
            seeds: extra seed choices (candidate indices per support).
        """
        idx = np.flatnonzero(np.isin(self.route.sample_leg, legs)).astype(np.int64)
        coarse = self._coarse(idx)
        travel = self._travel(origins)
        seeds = [self._assign(s, travel) for s in seeds + self._seeds(idx, origins)]
        seeds = sorted(set(seeds), key=lambda s: self._cost(s, travel))
        good: list[tuple[int, ...]] = []
        for s in seeds:
            if len(good) < DESCENT_SEEDS and self.serves(s, idx, coarse):
                good.append(s)
        if not good:
            climbed = self._ascend(seeds, idx, coarse, travel)
            if isinstance(climbed, Unserved):
                return climbed
            good = [climbed]
        best = [self._descend(s, idx, coarse, travel) for s in good]
        return min(best, key=lambda s: self._cost(s, travel))

    def travel_of(self, choice: tuple[int, ...], origins: FloatArray) -> float:
        """Shortest-path metres from ``origins`` to the stations of ``choice``."""
        return self._cost(choice, self._travel(origins))

    def _travel(self, origins: FloatArray) -> FloatArray:
        """(M, C) shortest-path metres from every origin to every candidate (cached)."""
        region = self.v.mission.map.eroded(float(self.v.radius.max()) + PATH_TOL)
        rows = []
        for o in np.asarray(origins, dtype=np.float64):
            key = (float(o[0]), float(o[1]))
            if key not in self._distances:
                self._distances[key] = geodesic_distances(region, o, self.cand)
            rows.append(self._distances[key])
        return np.stack(rows)

    def _coarse(self, idx: IntArray) -> IntArray:
        arc = self.route.sample_arc[idx]
        step = np.floor(arc / COARSE_STEP)
        first = np.concatenate([[True], np.diff(step) > 0])
        vertex = np.zeros(len(idx), dtype=bool)
        for leg in self.route.legs:
            for p in leg:
                vertex |= np.linalg.norm(self.route.samples[idx] - p, axis=1) < 1e-9
        return idx[first | vertex]

    def _cost(self, choice: tuple[int, ...], travel: FloatArray) -> float:
        return float(travel[np.arange(len(choice)), list(choice)].sum())

    def _assign(self, choice: tuple[int, ...], travel: FloatArray) -> tuple[int, ...]:
        """The same stations, robots re-assigned to them with the least total travel."""
        cost = travel[:, list(choice)]
        rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e9))
        out = [0] * len(choice)
        for r, c in zip(rows, cols, strict=True):
            out[r] = choice[c]
        return tuple(out)

    def _nearest(self, point: FloatArray) -> int:
        return int(np.argmin(np.linalg.norm(self.cand - point, axis=1)))

    def _seeds(self, idx: IntArray, origins: FloatArray) -> list[tuple[int, ...]]:
        m = len(self.support)
        mission = self.v.mission
        named = sorted({self._nearest(np.asarray(mission.point(n)))
                        for n in mission.map.locations})
        seeds = [tuple(c) for c in itertools.combinations(named, m)] if len(named) >= m else []
        seeds.append(tuple(self._nearest(o) for o in origins))
        statics = [i for i in range(len(self.base)) if i not in mission.mobile]
        if statics:
            from commsnav.core.planner.goal import shortest_path

            region = mission.map.eroded(float(self.v.radius.max()) + PATH_TOL)
            ends = [f.destination for f in self.v.solver.spec.flows if f.destination in statics]
            anchor = self.base[ends[0] if ends else statics[0]]
            far = self.route.samples[idx][int(np.argmax(geodesic_distances(
                region, anchor, self.route.samples[idx])))]
            path = shortest_path(region, anchor, far)
            seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
            arc = np.concatenate([[0.0], np.cumsum(seg)])
            at = np.arange(1, m + 1) * arc[-1] / (m + 1)
            pts = np.stack([np.interp(at, arc, path[:, 0]), np.interp(at, arc, path[:, 1])], 1)
            seeds.append(tuple(self._nearest(p) for p in pts))
        return seeds

    def _ascend(self, seeds: list[tuple[int, ...]], idx: IntArray, coarse: IntArray,
                travel: FloatArray) -> tuple[int, ...] | Unserved:
        """Raise the lowest slack over the hardest samples until a placement serves idx.

        Each round scores moves of one station to a candidate within ``NEIGHBOUR_RADIUS`` by
        the lowest slack over the ``_FRONT`` hardest coarse samples of the current placement
        (and the recent failures), and takes the best move if it raises the lowest slack
        over all coarse samples.
        """
        def low(choice: tuple[int, ...], at: IntArray) -> float:
            if not self.separated(choice):
                return -np.inf
            self.evaluations += 1
            return float(self.slacks(self.cand[list(choice)], at).min())

        best = max(seeds, key=lambda c: low(c, coarse))
        while not (late := self.budget.expired("placement")):
            s = self.slacks(self.cand[list(best)], coarse)
            if s.min() >= self.v.margin and self.serves(best, idx, coarse):
                return self._assign(best, travel)
            if s.min() >= self.v.margin:  # a sample between the coarse ones fails
                coarse = np.unique(np.concatenate([coarse, self._front[:1]])).astype(np.int64)
                continue
            work = np.unique(np.concatenate([coarse[np.argsort(s)[:_FRONT]], self._front]))
            work = work.astype(np.int64)
            moves = []
            for slot in range(len(best)):
                d = np.linalg.norm(self.cand - self.cand[best[slot]], axis=1)
                for c in np.flatnonzero((d > 0) & (d <= NEIGHBOUR_RADIUS)):
                    moves.append(best[:slot] + (int(c),) + best[slot + 1:])
            if not moves:
                break
            top = max(moves, key=lambda mv: low(mv, work))
            if low(top, coarse) <= float(s.min()) + 1e-6:
                break
            best = top
        stations = self.cand[list(best)]
        worst = self.slacks(stations, idx)
        return Unserved(stations, int(idx[int(np.argmin(worst))]), late)

    def _descend(self, choice: tuple[int, ...], idx: IntArray, coarse: IntArray,
                 travel: FloatArray) -> tuple[int, ...]:
        """Move stations to cheaper candidates while the placement stays feasible."""
        improved = True
        while improved and not self.finish_by.expired("placement"):
            improved = False
            for slot in np.argsort(-travel[np.arange(len(choice)), list(choice)]):
                here = travel[slot, choice[slot]]
                cheaper = np.flatnonzero(travel[slot] < here - 1e-6)
                for c in cheaper[np.argsort(travel[slot, cheaper], kind="stable")]:
                    trial = choice[:slot] + (int(c),) + choice[slot + 1:]
                    if self.serves(trial, idx, coarse):
                        choice, improved = self._assign(trial, travel), True
                        break
                if improved or self.finish_by.expired("placement"):
                    break
        return choice
