"""Shortest paths in a region on a grid roadmap, pulled taut against the exact polygon.

A visibility graph over every reflex vertex of a rasterised free space has thousands of
vertices and tests all their pairs (quadratic); a roadmap's size grows with the building's
area instead:

1. nodes: the centres of a square grid of spacing h inside the region (h at least
   ``MIN_SPACING``, larger when the bounding box would hold more than ``MAX_CELLS`` cells);
2. edges: each node to its 8 neighbours when both are inside and so is the edge: an edge
   through cells the boundary does not pass through (sampled every h / 4) is, any other is
   tested exactly (:class:`Sight`: a thin wall between two nodes cuts their edge); each
   node's clearance (distance to the nearest grid cell outside the region,
   ``scipy.ndimage.distance_transform_edt``) is kept for callers that prefer the middle;
3. a path: Dijkstra (``scipy.sparse.csgraph``) from the node nearest a that sees a, to the
   node nearest b that sees b, then pulled taut: from each vertex, the furthest later vertex
   in sight is the next one.

Sight is exact: both ends inside and no edge of the region's boundary crossed, found in
bulk with an STRtree over the boundary's edges.

Cost: O(C + B log E) to build for C <= ``MAX_CELLS`` grid cells, B edges near the boundary
and E boundary edges (point-in-polygon tests and sight queries cut into chunks of about
``CHUNK``, each a short native call); O(N log N) per Dijkstra over N <= C nodes; O(P W log E)
sight tests to pull a path of P grid vertices taut (W <= ``_PULL_WINDOW`` per vertex kept).
The path is at most the grid's detour (about 8 % plus a few spacings) longer than the
shortest one, and never shorter (it lies in the region).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from shapely import STRtree
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from commsnav.core.arrays import FloatArray, IntArray

MIN_SPACING = 0.1  # m; finest grid of a roadmap
MAX_CELLS = 400_000  # grid cells of a roadmap's bounding box at most
CHUNK = 200_000  # points per vectorised point-in-polygon call
_SEE = 12  # nearest nodes tried when joining an end point to the roadmap
_PULL_WINDOW = 512  # later vertices tried from each vertex when pulling a path taut


@dataclass(frozen=True, eq=False)
class Sight:
    """Line of sight in a region.

    A segment is in sight when both ends are inside and it crosses no edge of the region's
    boundary (an STRtree over the edges: O(log E) per segment, in bulk).
    """

    region: BaseGeometry
    tree: STRtree

    @staticmethod
    def of(region: BaseGeometry) -> Sight:
        """The sight test of ``region`` (prepared)."""
        shapely.prepare(region)
        rings = shapely.get_rings(shapely.get_parts(region))
        coords, ring = shapely.get_coordinates(rings, return_index=True)
        same = ring[:-1] == ring[1:]
        edges = shapely.linestrings(np.stack([coords[:-1][same], coords[1:][same]], axis=1))
        return Sight(region, STRtree(edges))

    def sees(self, a: FloatArray, b: FloatArray) -> np.ndarray:
        """Whether each segment a[i] b[i] ((K, 2) each) lies in the region, in chunks."""
        a = np.broadcast_to(np.asarray(a, dtype=np.float64), np.shape(b))
        b = np.asarray(b, dtype=np.float64)
        out = np.zeros(len(b), dtype=bool)
        for k in range(0, len(b), CHUNK // 4):
            pa, pb = a[k:k + CHUNK // 4], b[k:k + CHUNK // 4]
            ok = (shapely.contains_xy(self.region, pa[:, 0], pa[:, 1])
                  & shapely.contains_xy(self.region, pb[:, 0], pb[:, 1]))
            lines = shapely.linestrings(np.stack([pa, pb], axis=1))
            hit = self.tree.query(lines, predicate="intersects")[0]
            ok[hit] = False
            out[k:k + CHUNK // 4] = ok
        return out


@dataclass(frozen=True, eq=False)
class Roadmap:
    """A grid roadmap of a region.

    Attributes:
        region: the polygon (prepared).
        spacing: grid spacing h, m.
        nodes: (N, 2) node positions.
        clearance: (N,) distance from each node to the nearest grid cell outside, m.
        graph: (N, N) sparse edge lengths.
    """

    region: BaseGeometry
    spacing: float
    nodes: FloatArray
    clearance: FloatArray
    graph: csr_matrix
    _tree: cKDTree
    sight: Sight

    def attach(self, point: FloatArray) -> int:
        """The nearest node that sees ``point`` in the region.

        Else the nearest node if it is within two grid steps; else -1 (not near the roadmap).
        """
        k = min(_SEE, len(self.nodes))
        dist, idx = self._tree.query(np.asarray(point, dtype=np.float64), k=k)
        idx, dist = np.atleast_1d(idx), np.atleast_1d(dist)
        seen = np.flatnonzero(self.sight.sees(np.asarray(point, dtype=np.float64),
                                              self.nodes[idx]))
        if seen.size:
            return int(idx[seen[0]])
        return int(idx[0]) if dist[0] <= 2.0 * self.spacing else -1

    def paths_from(self, a: FloatArray, targets: list[FloatArray]) -> list[FloatArray]:
        """Taut paths (P, 2) from ``a`` to each target; a straight segment if none joins them.

        One Dijkstra for all targets.
        """
        src = self.attach(a)
        if src < 0:
            return [np.stack([np.asarray(a, float), np.asarray(b, float)]) for b in targets]
        _, pred = dijkstra(self.graph, directed=False, indices=src, return_predecessors=True)
        out = []
        for b in targets:
            dst = self.attach(b)
            if dst < 0:
                out.append(np.stack([np.asarray(a, float), np.asarray(b, float)]))
                continue
            seq = [dst]
            while seq[-1] != src and pred[seq[-1]] >= 0:
                seq.append(int(pred[seq[-1]]))
            if seq[-1] != src:
                out.append(np.stack([np.asarray(a, float), np.asarray(b, float)]))
                continue
            pts = np.vstack([np.asarray(a, float)[None], self.nodes[seq[::-1]],
                             np.asarray(b, float)[None]])
            out.append(pull_taut(self.sight, pts))
        return out

    def path(self, a: FloatArray, b: FloatArray) -> FloatArray:
        """The taut path from a to b (see :meth:`paths_from`)."""
        return self.paths_from(a, [b])[0]


def build_roadmap(region: BaseGeometry, spacing: float | None = None) -> Roadmap:
    """The grid roadmap of ``region`` (module docstring); ``spacing`` overrides h."""
    shapely.prepare(region)
    xmin, ymin, xmax, ymax = (float(v) for v in region.bounds)
    area = max((xmax - xmin) * (ymax - ymin), 1e-9)
    h = spacing if spacing is not None else max(MIN_SPACING, float(np.sqrt(area / MAX_CELLS)))
    nx, ny = max(1, int(np.ceil((xmax - xmin) / h))), max(1, int(np.ceil((ymax - ymin) / h)))
    cx = xmin + (np.arange(nx) + 0.5) * h
    cy = ymin + (np.arange(ny) + 0.5) * h
    inside = _contains_grid(region, cx, cy)
    clearance = ndimage.distance_transform_edt(np.pad(inside, 1))[1:-1, 1:-1] * h
    index = np.full(inside.shape, -1, dtype=np.int64)
    index[inside] = np.arange(int(inside.sum()))
    gy, gx = np.nonzero(inside)
    nodes = np.stack([cx[gx], cy[gy]], axis=1)
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    lens: list[FloatArray] = []
    sight = Sight.of(region)
    near = _boundary_cells(region, xmin, ymin, h, inside.shape)
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a, b = _pairs(index, dy, dx)
        ra, ca = gy[a], gx[a]
        # an edge through cells the boundary does not touch stays inside; others are tested
        risky = near[ra, ca] | near[ra + dy, ca + dx] | near[ra + dy, ca] | near[ra, ca + dx]
        ok = ~risky
        ok[risky] = sight.sees(nodes[a[risky]], nodes[b[risky]])
        rows.append(a[ok])
        cols.append(b[ok])
        lens.append(np.full(int(ok.sum()), h * float(np.hypot(dx, dy))))
    n = len(nodes)
    graph = csr_matrix((np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    if n == 0:
        nodes = np.asarray(region.representative_point().coords, dtype=np.float64)[:1]
        graph = csr_matrix((1, 1))
        clearance_n = np.zeros(1)
    else:
        clearance_n = clearance[inside]
    return Roadmap(region, h, nodes, clearance_n, graph, cKDTree(nodes), sight)


def _boundary_cells(region: BaseGeometry, x0: float, y0: float, h: float,
                    shape: tuple[int, ...]) -> np.ndarray:
    """(ny, nx) cells the region's boundary passes through (sampled every h / 4)."""
    pts = shapely.get_coordinates(shapely.segmentize(region.boundary, h / 4.0))
    out = np.zeros(shape, dtype=bool)
    c = np.clip(np.floor((pts[:, 0] - x0) / h).astype(np.int64), 0, shape[1] - 1)
    r = np.clip(np.floor((pts[:, 1] - y0) / h).astype(np.int64), 0, shape[0] - 1)
    out[r, c] = True
    return out


def _pairs(index: IntArray, dy: int, dx: int) -> tuple[IntArray, IntArray]:
    """Node pairs (i, j) with j at row offset dy, column offset dx from i, both nodes."""
    ny, nx = index.shape
    r0, r1 = 0, ny - dy
    c0, c1 = max(0, -dx), nx - max(0, dx)
    a = index[r0:r1, c0:c1]
    b = index[r0 + dy:r1 + dy, c0 + dx:c1 + dx]
    both = (a >= 0) & (b >= 0)
    return a[both], b[both]


def _contains_grid(region: BaseGeometry, cx: FloatArray, cy: FloatArray) -> np.ndarray:
    """(ny, nx) whether each grid centre is inside, rows in chunks of about CHUNK points."""
    out = np.zeros((len(cy), len(cx)), dtype=bool)
    step = max(1, CHUNK // max(len(cx), 1))
    for r in range(0, len(cy), step):
        gx, gy = np.meshgrid(cx, cy[r:r + step])
        out[r:r + step] = shapely.contains_xy(region, gx, gy)
    return out


def pull_taut(sight: Sight | BaseGeometry, pts: FloatArray) -> FloatArray:
    """The path through a subsequence of ``pts``: from each kept vertex the furthest in sight.

    ``sight``: a :class:`Sight` or the region itself. A segment of the input that leaves
    the region is kept as it is.
    """
    see = sight if isinstance(sight, Sight) else Sight.of(sight)
    out = [0]
    i, n = 0, len(pts)
    while i < n - 1:
        later = np.arange(i + 1, min(n, i + 1 + _PULL_WINDOW))
        seen = later[see.sees(pts[i], pts[later])]
        i = int(seen.max()) if seen.size else i + 1
        out.append(i)
    return np.asarray(pts[out], dtype=np.float64)


def polygon_parts(region: BaseGeometry) -> list[Polygon]:
    """The non-empty polygons of a (multi)polygon."""
    return [g for g in shapely.get_parts(region) if isinstance(g, Polygon) and not g.is_empty]
