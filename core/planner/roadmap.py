"""Shortest paths in a region on a grid roadmap, pulled taut against the exact polygon.

A visibility graph over every reflex vertex of a rasterised free space has thousands of
vertices and tests all their pairs (quadratic); a roadmap's size grows with the building's
area instead:

1. nodes: the centres of a square grid of spacing h inside the region (h at least
   ``MIN_SPACING``, larger when the bounding box would hold more than ``MAX_CELLS`` cells);
2. edges: each node to its 8 neighbours when both and the edge's midpoint are inside;
   the clearance of each node (distance to the nearest grid cell outside the region,
   ``scipy.ndimage.distance_transform_edt``) is kept for callers that prefer the middle;
3. a path: Dijkstra (``scipy.sparse.csgraph``) from the node nearest a that sees a, to the
   node nearest b that sees b, then pulled taut: from each vertex, the furthest later vertex
   in sight (an exact ``covered_by`` test against the polygon) is the next one.

Cost: O(C) to build for C <= ``MAX_CELLS`` grid cells (the point-in-polygon tests cut into
chunks of ``CHUNK`` points, each a short native call), O(N log N) per Dijkstra over N <= C
nodes, O(P K) line tests to pull a path of P grid vertices with K corners taut. The path is
at most the grid's detour (about 8 % plus a few spacings) longer than the shortest one, and
never shorter (it lies in the region).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from commsnav.core.arrays import FloatArray, IntArray

MIN_SPACING = 0.1  # m; finest grid of a roadmap
MAX_CELLS = 400_000  # grid cells of a roadmap's bounding box at most
CHUNK = 200_000  # points per vectorised point-in-polygon call
_SEE = 12  # nearest nodes tried when joining an end point to the roadmap
_PULL_WINDOW = 512  # later vertices tried from each vertex when pulling a path taut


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

    def attach(self, point: FloatArray) -> int:
        """The nearest node that sees ``point`` in the region (else the nearest node)."""
        k = min(_SEE, len(self.nodes))
        _, idx = self._tree.query(np.asarray(point, dtype=np.float64), k=k)
        idx = np.atleast_1d(idx)
        lines = shapely.linestrings(np.stack(
            [np.broadcast_to(point, (len(idx), 2)), self.nodes[idx]], axis=1))
        seen = np.flatnonzero(shapely.covered_by(lines, self.region))
        return int(idx[seen[0]] if seen.size else idx[0])

    def paths_from(self, a: FloatArray, targets: list[FloatArray]) -> list[FloatArray]:
        """Taut paths (P, 2) from ``a`` to each target; a straight segment if none joins them.

        One Dijkstra for all targets.
        """
        src = self.attach(a)
        _, pred = dijkstra(self.graph, directed=False, indices=src, return_predecessors=True)
        out = []
        for b in targets:
            dst = self.attach(b)
            seq = [dst]
            while seq[-1] != src and pred[seq[-1]] >= 0:
                seq.append(int(pred[seq[-1]]))
            if seq[-1] != src:
                out.append(np.stack([np.asarray(a, float), np.asarray(b, float)]))
                continue
            pts = np.vstack([np.asarray(a, float)[None], self.nodes[seq[::-1]],
                             np.asarray(b, float)[None]])
            out.append(pull_taut(self.region, pts))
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
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a, b = _pairs(index, dy, dx)
        mid = 0.5 * (nodes[a] + nodes[b])
        ok = _contains(region, mid)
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
    return Roadmap(region, h, nodes, clearance_n, graph, cKDTree(nodes))


def _pairs(index: IntArray, dy: int, dx: int) -> tuple[IntArray, IntArray]:
    """Node pairs (i, j) with j at row offset dy, column offset dx from i, both nodes."""
    ny, nx = index.shape
    r0, r1 = 0, ny - dy
    c0, c1 = max(0, -dx), nx - max(0, dx)
    a = index[r0:r1, c0:c1]
    b = index[r0 + dy:r1 + dy, c0 + dx:c1 + dx]
    both = (a >= 0) & (b >= 0)
    return a[both], b[both]


def _contains(region: BaseGeometry, pts: FloatArray) -> np.ndarray:
    out = np.zeros(len(pts), dtype=bool)
    for k in range(0, len(pts), CHUNK):
        p = pts[k:k + CHUNK]
        out[k:k + CHUNK] = shapely.contains_xy(region, p[:, 0], p[:, 1])
    return out


def _contains_grid(region: BaseGeometry, cx: FloatArray, cy: FloatArray) -> np.ndarray:
    """(ny, nx) whether each grid centre is inside, rows in chunks of about CHUNK points."""
    out = np.zeros((len(cy), len(cx)), dtype=bool)
    step = max(1, CHUNK // max(len(cx), 1))
    for r in range(0, len(cy), step):
        gx, gy = np.meshgrid(cx, cy[r:r + step])
        out[r:r + step] = shapely.contains_xy(region, gx, gy)
    return out


def pull_taut(region: BaseGeometry, pts: FloatArray) -> FloatArray:
    """The path through a subsequence of ``pts``: from each kept vertex the furthest in sight.

    A vertex sees a later one when the segment between them is covered by the region; a
    segment of the input that leaves the region is kept as it is.
    """
    out = [0]
    i, n = 0, len(pts)
    while i < n - 1:
        later = np.arange(i + 1, min(n, i + 1 + _PULL_WINDOW))
        lines = shapely.linestrings(np.stack([np.broadcast_to(pts[i], (len(later), 2)),
                                              pts[later]], axis=1))
        seen = later[shapely.covered_by(lines, region)]
        i = int(seen.max()) if seen.size else i + 1
        out.append(i)
    return np.asarray(pts[out], dtype=np.float64)


def polygon_parts(region: BaseGeometry) -> list[Polygon]:
    """The non-empty polygons of a (multi)polygon."""
    return [g for g in shapely.get_parts(region) if isinstance(g, Polygon) and not g.is_empty]
