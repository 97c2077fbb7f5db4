"""Where each robot can go, and one route chart per moving robot from its start to its goal.

The goal planner's joint state is, per moving robot, its progress along its own route and a
lateral offset from it (a :class:`~.chart.Chart` of the route, not of a tour of the whole
building): the route is the path on the free space's medial axis (:mod:`.chart`'s skeleton)
from the robot's start to its place in the goal formation. So a robot that waits keeps its
progress while others change theirs, two robots pass each other in a corridor with opposite
lateral offsets, and the search space grows with the length of the routes, not with the size
of the building or its number of branches.

A robot's *region* is the part of free space, eroded by its radius + clearance
(+ ``CHART_TOL``), that holds its start: a goal outside it cannot be reached (walls cut it
off, or a passage on the way is too narrow for the robot's disc), which
:func:`check_reachable` reports before any search.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from commsnav.core.arrays import FloatArray
from commsnav.core.errors import PlanningError
from commsnav.core.maps import Map
from commsnav.core.mission import Mission
from commsnav.core.planner.chart import (
    CHART_TOL,
    OPEN_FILL,
    BoxChart,
    Chart,
    Skeleton,
    build_skeleton,
    polyline_chart,
    region_of,
)
from commsnav.core.planner.rrt import TeamChart


@dataclass(eq=False)
class Regions:
    """Each mobile robot's region, and the skeletons of those regions (built when needed).

    Attributes:
        the_map: the map.
        parts: robot index -> (radius key, part index, region polygon).
    """

    the_map: Map
    parts: dict[int, tuple[float, int, BaseGeometry]]
    _skeletons: dict[tuple[float, int], Skeleton] = field(default_factory=dict)

    def region(self, robot: int) -> BaseGeometry:
        """The robot's region."""
        return self.parts[robot][2]

    def snap(self, robot: int, point: FloatArray) -> FloatArray:
        """The point of the robot's region nearest to ``point`` (itself when inside)."""
        region = self.region(robot)
        p = np.asarray(point, dtype=np.float64).reshape(2)
        if region.covers(Point(p)):
            return p.copy()
        return np.asarray(nearest_points(region, Point(p))[0].coords[0], dtype=np.float64)

    def skeleton(self, robot: int) -> Skeleton:
        """The medial-axis skeleton of the robot's region (shared by robots of one region)."""
        r, k, region = self.parts[robot]
        if (r, k) not in self._skeletons:
            self._skeletons[(r, k)] = build_skeleton(region)
        return self._skeletons[(r, k)]

    def route(self, robot: int, a: FloatArray, b: FloatArray) -> FloatArray:
        """The robot's route from a to b: along the skeleton between the nodes nearest them."""
        sk = self.skeleton(robot)
        pa, pb = self.snap(robot, a), self.snap(robot, b)
        u, w = sk.nearest_node(pa), sk.nearest_node(pb)
        if u == w or len(sk.edges) == 0:
            nodes = np.zeros((0, 2))
        else:
            e = sk.edges
            n = len(sk.nodes)
            length = np.linalg.norm(sk.nodes[e[:, 0]] - sk.nodes[e[:, 1]], axis=1)
            graph = coo_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
            _, pred = dijkstra(graph, directed=False, indices=u, return_predecessors=True)
            seq = [w]
            while seq[-1] != u and pred[seq[-1]] >= 0:
                seq.append(int(pred[seq[-1]]))
            nodes = sk.nodes[np.asarray(seq[::-1])]
        if len(nodes) == 0:
            pts = np.stack([pa, pb])
        else:  # along the medial axis even in sight: the chart then spans the corridor
            pts = np.vstack([pa, nodes, pb])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        return np.asarray(pts[keep], dtype=np.float64)

    def chart(self, robot: int, a: FloatArray, b: FloatArray) -> Chart | BoxChart:
        """The robot's chart for a move from a to b: its route's, or its open region's."""
        region = self.region(robot)
        if region.area >= OPEN_FILL * region.envelope.area:
            return BoxChart(region)
        return polyline_chart(region, self.route(robot, a, b))


def robot_regions(the_map: Map, starts: FloatArray, mobile: tuple[int, ...],
                  radii: FloatArray) -> Regions:
    """The regions of the mobile robots (``radii``: radius + clearance of each, (M,))."""
    parts = {}
    for j, i in enumerate(mobile):
        r = round(float(radii[j]) + CHART_TOL, 6)
        k, region = region_of(the_map.eroded(r), starts[i])
        parts[i] = (r, k, region)
    return Regions(the_map, parts)


def route_team(regions: Regions, starts: FloatArray, goal: FloatArray,
               movers: tuple[int, ...]) -> TeamChart:
    """The joint chart of ``movers``: each one's route from ``starts`` to ``goal``."""
    charts = tuple(regions.chart(i, starts[i], goal[i]) for i in movers)
    return TeamChart(charts, movers, np.asarray(starts, dtype=np.float64).copy())


def check_reachable(mission: Mission, regions: Regions) -> None:
    """Every goal robot's region comes within its goal's tolerance of the goal.

    Raises:
        PlanningError: a goal no disc of the robot can reach; names the robot, the goal and
            why (walls cut it off, or a passage is too narrow for its disc).
    """
    spec = mission.spec
    for g in spec.task.goals or []:
        i = mission.index(g.robot)
        if i not in regions.parts:
            continue
        p = np.asarray(mission.point(g.at), dtype=np.float64)
        region = regions.region(i)
        gap = float(region.distance(Point(p)))
        if gap <= g.tolerance:
            continue
        disc = spec.robots[i].radius + spec.planner.clearance
        free = mission.map.free
        start_part = _part_index(free, mission.starts[i])
        goal_part = _part_index(free, p)
        if goal_part is None:
            why = "the goal is not in free space"
        elif start_part != goal_part:
            why = "walls separate it from the robot's start"
        else:
            why = (f"a passage on the way is narrower than the robot's disc "
                   f"({2 * disc:.2f} m: radius + planner.clearance, twice)")
        raise PlanningError(
            f"robot {g.robot} cannot reach its goal '{g.at}' at ({p[0]:.2f}, {p[1]:.2f}): "
            f"{why}; the nearest reachable point is {gap:.2f} m away (tolerance "
            f"{g.tolerance} m)")


def _part_index(geom: BaseGeometry, point: FloatArray) -> int | None:
    for k, part in enumerate(shapely.get_parts(geom)):
        if part.covers(Point(point)):
            return k
    return None
