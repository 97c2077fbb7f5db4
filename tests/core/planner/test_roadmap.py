"""Shortest paths on the grid roadmap (core/planner/roadmap.py) against a brute-force oracle."""

from __future__ import annotations

import heapq
import itertools

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.planner.goal import shortest_path
from commsnav.core.planner.roadmap import build_roadmap, pull_taut


def _exact_length(region: shapely.Geometry, a: np.ndarray, b: np.ndarray) -> float:
    """Brute force: a visibility graph over a, b and every vertex of the polygon, all pairs
    tested for sight (covered by the region, slightly grown), Dijkstra by hand."""
    verts = [tuple(a), tuple(b)]
    for ring in [region.exterior, *region.interiors]:
        verts.extend(tuple(c) for c in np.asarray(ring.coords)[:-1])
    pts = np.asarray(verts, dtype=float)
    fat = region.buffer(1e-7)
    n = len(pts)
    adj: dict[int, list[tuple[int, float]]] = {i: [] for i in range(n)}
    for i, j in itertools.combinations(range(n), 2):
        if fat.covers(shapely.LineString([pts[i], pts[j]])):
            d = float(np.linalg.norm(pts[i] - pts[j]))
            adj[i].append((j, d))
            adj[j].append((i, d))
    dist = {0: 0.0}
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if i == 1:
            return d
        if d > dist.get(i, np.inf):
            continue
        for j, w in adj[i]:
            if d + w < dist.get(j, np.inf):
                dist[j] = d + w
                heapq.heappush(heap, (d + w, j))
    return np.inf


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


@st.composite
def _buildings(draw):
    """A 10 x 8 m floor with 1-4 rectangular blocks in it, and two free points."""
    region = shapely.box(0.0, 0.0, 10.0, 8.0)
    for _ in range(draw(st.integers(1, 4))):
        x, y = draw(st.floats(0.5, 8.0)), draw(st.floats(0.5, 6.0))
        w, h = draw(st.floats(0.3, 3.0)), draw(st.floats(0.3, 3.0))
        region = region.difference(shapely.box(x, y, min(x + w, 9.5), min(y + h, 7.5)))
    region = max(shapely.get_parts(region), key=lambda g: g.area)
    xs = draw(st.lists(st.floats(0.05, 0.95), min_size=4, max_size=4))
    a = np.array([xs[0] * 10, xs[1] * 8])
    b = np.array([xs[2] * 10, xs[3] * 8])
    return region, a, b


@settings(max_examples=30, deadline=None)
@given(_buildings())
def test_roadmap_paths_are_near_shortest_and_never_shorter(case):
    region, a, b = case
    if not (region.covers(shapely.Point(a)) and region.covers(shapely.Point(b))):
        return  # an end inside a block: not a query the planner makes
    exact = _exact_length(region, a, b)
    path = shortest_path(region, a, b)
    assert np.allclose(path[0], a) and np.allclose(path[-1], b)
    got = _length(path)
    assert got >= exact - 1e-6  # a path in the region is never shorter than the shortest
    assert got <= 1.08 * exact + 0.5  # the grid's detour, pulled taut
    inside = region.buffer(1e-7).covers(shapely.LineString(path))
    assert inside or len(path) == 2


def test_a_u_turn_bends_at_both_inner_corners():
    region = shapely.box(0, 0, 10, 6).difference(shapely.box(0, 2, 8, 4))
    path = shortest_path(region, np.array([1.0, 1.0]), np.array([1.0, 5.0]))
    exact = 2 * np.hypot(7.0, 1.0) + 2.0  # (1,1) -> (8,2) -> (8,4) -> (1,5), by the corners
    assert exact - 1e-9 <= _length(path) <= exact + 0.3
    corners = np.array([[8.0, 2.0], [8.0, 4.0]])
    assert all(np.min(np.linalg.norm(path - c, axis=1)) < 0.3 for c in corners)


def test_roadmap_size_grows_with_the_area_not_the_vertex_count():
    plain = shapely.box(0, 0, 20, 10)
    ragged = plain.difference(shapely.union_all(  # 400 teeth along the south wall
        [shapely.box(x, 0, x + 0.025, 0.05) for x in np.arange(0.0, 20.0, 0.05)]))
    assert shapely.get_num_coordinates(ragged) > 1000
    a, b = build_roadmap(plain), build_roadmap(ragged)
    assert a.spacing == b.spacing and abs(len(a.nodes) - len(b.nodes)) <= len(a.nodes) * 0.01


def test_a_large_bounding_box_gets_a_coarser_grid():
    small, large = build_roadmap(shapely.box(0, 0, 10, 10)), build_roadmap(shapely.box(0, 0, 300, 300))
    assert small.spacing == pytest.approx(0.1)
    assert large.spacing > 0.1 and len(large.nodes) <= 400_000


def test_pull_taut_keeps_a_vertex_where_the_corner_blocks_sight():
    region = shapely.box(0, 0, 4, 4).difference(shapely.box(1, 1, 4, 4))
    pts = np.array([[3.5, 0.5], [2.5, 0.5], [0.5, 0.5], [0.5, 2.5], [0.5, 3.5]])
    out = pull_taut(region, pts)
    assert len(out) == 3 and np.allclose(out[1], [0.5, 0.5])


def test_paths_between_separate_parts_fall_back_to_the_segment():
    region = shapely.MultiPolygon([shapely.box(0, 0, 2, 2), shapely.box(5, 0, 7, 2)])
    path = shortest_path(region, np.array([1.0, 1.0]), np.array([6.0, 1.0]))
    assert len(path) == 2
