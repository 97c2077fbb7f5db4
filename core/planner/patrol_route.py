"""The patrol route: shortest collision-free paths through the sequence, sampled densely.

A patrol robot visits the locations of its sequence in order, lap after lap; a lap ends with
the closing leg back to the first location. Every leg is the shortest path between its two
locations in free space eroded by the robot's radius + clearance (+ a small tolerance, and
the controller's waypoint tolerance where the corridors allow, :func:`patrol_region`; a
visibility graph on the reflex vertices, :func:`commsnav.core.planner.goal.shortest_path`),
so it is a polyline. The approach leg leads from the robot's start (first onto that region)
to the first location.

The route is sampled exactly where the planner checks a motion (:func:`motion_fractions`):
every ``resolution`` metres along each straight segment, counted from its start, and at its
end. Those samples are the patrol points a support placement must serve; the approach is
sampled the same way (its placement may differ from the lap's).

Pure: no printing, no files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import nearest_points

from commsnav.core.arrays import BoolArray, FloatArray, IntArray
from commsnav.core.mission import Mission
from commsnav.core.planner.goal import shortest_path
from commsnav.core.planner.validity import motion_fractions

PATH_TOL = 0.02  # m; paths keep this much more clearance than the validity check needs


@dataclass(frozen=True)
class PatrolRoute:
    """The patrol robot's route and its sampled points.

    Attributes:
        robot: index of the patrol robot.
        names: the sequence's location names (L,).
        points: (L, 2) their positions.
        legs: L polylines (P_j, 2); leg j leads from location j to location j + 1 (mod L).
        approach: polyline from the robot's start to the first location.
        samples: (S, 2) the lap's checked positions, leg after leg, each leg's first vertex
            included (so the lap's first sample is the first location).
        sample_leg: (S,) leg of every sample.
        sample_arc: (S,) distance along the lap of every sample, m.
        tolerance: a location is visited within this distance, m.
        vertex: (S,) whether a sample is a vertex of its leg (where the robot may turn).
        approach_samples: (A, 2) the approach's checked positions, its start first.
        approach_vertex: (A,) whether an approach sample is a vertex of the approach.
        approach_arc: (A,) distance along the approach of every sample, m.
    """

    robot: int
    names: tuple[str, ...]
    points: FloatArray
    legs: tuple[FloatArray, ...]
    approach: FloatArray
    samples: FloatArray
    sample_leg: IntArray
    sample_arc: FloatArray
    tolerance: float
    vertex: BoolArray
    approach_samples: FloatArray
    approach_vertex: BoolArray
    approach_arc: FloatArray

    @property
    def lap_length(self) -> float:
        """Length of one lap, m."""
        return float(sum(polyline_length(leg) for leg in self.legs))

    def leg_name(self, j: int) -> str:
        """``"A -> B"`` for leg j."""
        return f"{self.names[j]} -> {self.names[(j + 1) % len(self.names)]}"

    def where(self, point: FloatArray) -> str:
        """Where a position is, for messages: ``patrol location A`` or a place on a leg."""
        p = np.asarray(point, dtype=np.float64)
        d = np.linalg.norm(self.points - p, axis=1)
        k = int(np.argmin(d))
        if d[k] <= self.tolerance:
            return f"patrol location {self.names[k]}"
        s = int(np.argmin(np.linalg.norm(self.samples - p, axis=1)))
        leg = int(self.sample_leg[s])
        return (f"patrol path near location {self.names[k]} ({d[k]:.1f} m away, on leg "
                f"{self.leg_name(leg)})")


def polyline_length(path: FloatArray) -> float:
    """Length of a polyline (P, 2), m."""
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def polyline_samples(path: FloatArray, resolution: float) -> tuple[FloatArray, BoolArray]:
    """The first vertex, then every checked point of each segment (motion fractions).

    Returns:
        (P, 2) points and (P,) whether each is a vertex of the path.
    """
    out, vertex = [path[:1]], [np.ones(1, dtype=bool)]
    for a, b in zip(path[:-1], path[1:], strict=True):
        if np.linalg.norm(b - a) <= 0.0:
            continue
        f = motion_fractions(a[None], b[None], resolution)
        out.append(a + f[:, None] * (b - a))
        vertex.append(f >= 1.0)
    return np.concatenate(out), np.concatenate(vertex)


def _arcs(points: FloatArray, offset: float = 0.0) -> FloatArray:
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.asarray(offset + np.concatenate([[0.0], np.cumsum(steps)]), dtype=np.float64)


def patrol_region(mission: Mission, robot: int, points: FloatArray) -> BaseGeometry:
    """The part of free space in which the patrol robot's paths are drawn.

    Free space eroded by the robot's radius + clearance + ``PATH_TOL`` + a margin: the
    controller's waypoint tolerance ``delta`` if every location is still in one part of it
    (a robot that turns towards its next waypoint once within ``delta`` of a corner waypoint
    then stays clear of the wall), else half of it, else none; without the discs around the
    static robots that the patrol robot must keep its separation from (+ ``PATH_TOL``),
    unless they cut a location off.
    """
    spec = mission.spec
    r = spec.robots[robot].radius + spec.planner.clearance + PATH_TOL
    delta = spec.controller.delta
    statics = shapely.union_all([
        shapely.Point(mission.starts[i]).buffer(max(spec.planner.safe_distance,
                                                    spec.robots[robot].radius + s.radius)
                                                + PATH_TOL, quad_segs=8)
        for i, s in enumerate(spec.robots) if s.is_static])
    for extra in (delta, 0.5 * delta, 0.0):
        part = _part_of(mission.map.eroded(r + extra), points[0])
        if part is not None and all(part.covers(shapely.points(points))):
            away = _part_of(part.difference(statics), points[0])
            if away is not None and all(away.covers(shapely.points(points))):
                return away
            return part
    return mission.map.eroded(r)


def _part_of(region: BaseGeometry, point: FloatArray) -> Polygon | None:
    for g in shapely.get_parts(region):
        if isinstance(g, Polygon) and g.covers(shapely.points(point)):
            return g
    return None


def patrol_route(mission: Mission) -> PatrolRoute:
    """The mission's patrol route (the mission must have a patrol task).

    Raises:
        ValueError: the mission has no patrol task.
    """
    task = mission.spec.task.patrol
    if task is None:
        raise ValueError("the mission has no patrol task")
    robot = mission.index(task.robot)
    pts = np.array([mission.point(n) for n in task.sequence], dtype=np.float64)
    region = patrol_region(mission, robot, pts)
    nxt = np.roll(pts, -1, axis=0)
    legs = tuple(_dedupe(shortest_path(region, a, b)) for a, b in zip(pts, nxt, strict=True))
    start = mission.starts[robot]
    entry = np.asarray(nearest_points(region, shapely.points(start))[0].coords[0])
    approach = _dedupe(np.concatenate([start[None], shortest_path(region, entry, pts[0])]))
    res = mission.spec.planner.resolution
    parts, leg_of, arcs, vertex, offset = [], [], [], [], 0.0
    for j, leg in enumerate(legs):
        s, v = polyline_samples(leg, res)
        parts.append(s)
        vertex.append(v)
        leg_of.append(np.full(len(s), j, dtype=np.int64))
        arcs.append(_arcs(s, offset))
        offset += polyline_length(leg)
    a_samples, a_vertex = polyline_samples(approach, res)
    return PatrolRoute(robot, tuple(task.sequence), pts, legs, approach, np.concatenate(parts),
                       np.concatenate(leg_of), np.concatenate(arcs), float(task.tolerance),
                       np.concatenate(vertex), a_samples, a_vertex, _arcs(a_samples))


def _dedupe(path: FloatArray) -> FloatArray:
    """Drop repeated vertices (a leg between two equal points is one vertex)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-12])
    return np.asarray(path[keep], dtype=np.float64)


class Geodesics:
    """Shortest-path distances inside a region, from any source to sets of targets.

    A visibility graph on the region's reflex vertices (built once per part), which vertices
    every target of a set sees (built once per set, kept under its name), then per source:
    the vertices and targets it sees, and for each target the best vertex it sees (or the
    straight line). A source outside the region is first moved onto it (the distance moved
    is added). Unreachable targets get ``inf``.
    """

    def __init__(self, region: BaseGeometry) -> None:
        """Take the region (its part nearest to each source is used)."""
        self.parts = [g for g in shapely.get_parts(region)
                      if isinstance(g, Polygon) and not g.is_empty]
        self._graphs: dict[int, tuple[FloatArray, BaseGeometry, FloatArray]] = {}
        self._seen: dict[tuple[int, str], FloatArray] = {}

    def _graph(self, k: int) -> tuple[FloatArray, BaseGeometry, FloatArray]:
        """Part k's reflex vertices, its fattened polygon and the vertices' distances."""
        if k not in self._graphs:
            part = self.parts[k]
            poly = orient(part, 1.0)
            verts = []
            for ring in [poly.exterior, *poly.interiors]:
                c = np.asarray(ring.coords)[:-1]
                u, w = c - np.roll(c, 1, axis=0), np.roll(c, -1, axis=0) - c
                verts.append(c[u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0] < 0])
            nodes = np.concatenate(verts).reshape(-1, 2)
            fat = part.buffer(1e-6)
            shapely.prepare(fat)
            n = len(nodes)
            i, j = np.triu_indices(n, k=1)
            ok = shapely.covered_by(shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1)),
                                    fat)
            w = np.linalg.norm(nodes[i] - nodes[j], axis=1)
            graph = coo_matrix((w[ok], (i[ok], j[ok])), shape=(n, n)).tocsr()
            between = dijkstra(graph, directed=False) if n else np.zeros((0, 0))
            self._graphs[k] = (nodes, fat, between)
        return self._graphs[k]

    def _costs(self, k: int, targets: FloatArray, name: str | None) -> FloatArray:
        """(T, V) metres from every target to every vertex it sees (inf where it does not)."""
        key = (k, name) if name is not None else None
        if key is not None and key in self._seen:
            return self._seen[key]
        nodes, fat, _ = self._graph(k)
        n = len(nodes)
        ti, ni = np.repeat(np.arange(len(targets)), n), np.tile(np.arange(n), len(targets))
        seen = shapely.covered_by(shapely.linestrings(np.stack([targets[ti], nodes[ni]], axis=1)),
                                  fat)
        cost = np.full(len(ti), np.inf)
        cost[seen] = np.linalg.norm(targets[ti[seen]] - nodes[ni[seen]], axis=1)
        out = cost.reshape(len(targets), n)
        if key is not None:
            self._seen[key] = out
        return out

    def distances(self, source: FloatArray, targets: FloatArray, name: str | None = None
                  ) -> FloatArray:
        """(T,) shortest-path metres from ``source`` to every target.

        Args:
            source: (2,) where the paths start.
            targets: (T, 2) where they end.
            name: give the same name to the same targets to reuse what they see.
        """
        tg = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        src = np.asarray(source, dtype=np.float64).reshape(2)
        k = int(np.argmin([shapely.distance(g, shapely.points(src)) for g in self.parts]))
        part = self.parts[k]
        extra = 0.0
        if not part.covers(shapely.points(src)):
            near = np.asarray(part.exterior.interpolate(part.exterior.project(
                shapely.points(src))).coords[0])
            extra, src = float(np.linalg.norm(near - src)), near
        nodes, fat, between = self._graph(k)
        direct = np.full(len(tg), np.inf)
        sees = shapely.covered_by(shapely.linestrings(np.stack(
            [np.broadcast_to(src, tg.shape), tg], axis=1)), fat)
        direct[sees] = np.linalg.norm(tg[sees] - src, axis=1)
        if not len(nodes):
            return np.asarray(direct + extra, dtype=np.float64)
        to_nodes = np.full(len(nodes), np.inf)
        sees = shapely.covered_by(shapely.linestrings(np.stack(
            [np.broadcast_to(src, nodes.shape), nodes], axis=1)), fat)
        to_nodes[sees] = np.linalg.norm(nodes[sees] - src, axis=1)
        to_nodes = np.min(to_nodes[:, None] + between, axis=0)
        via = np.min(to_nodes[None] + self._costs(k, tg, name), axis=1)
        return np.asarray(np.minimum(direct, via) + extra, dtype=np.float64)
