"""Cleaning an occupancy grid as SLAM makes it, and turning its free cells into a polygon.

A SLAM map (gmapping, cartographer, slam_toolbox) has laser rays leaking through doors and
windows into unknown space, ragged walls and many small free islands. :func:`clean_free`
keeps only free space a robot can use; every step removes free cells and none adds one, so
the cleaned free space lies inside the raw one:

1. slivers: a morphological opening with a disc of diameter ``sliver_width`` removes every
   part of free space narrower than it (laser-ray slivers, ragged spikes); a passage at
   least that wide (a door at robot width) stays;
2. islands and specks: 4-connected free components smaller than ``min_area`` are dropped
   (a robot's disc does not fit in them);
3. polygon: the free cells are united row run by row run, collinear vertices merged: the
   exact cells, so the polygon lies inside them. With ``simplify`` > 0 (at most one cell)
   the cells are eroded by one cell first, the polygon simplified with that tolerance and
   cut back to the exact cells (:func:`cells_polygon`): about a third of the vertices on a
   ragged 0.1 m map, but every passage one cell narrower on each side, which closes real
   doors on such maps; so the default is 0 (docs/maps.md).

Occupied specks inside free space are kept: they may be real obstacles (a chair's leg), and
filling them would put free space where the raw map has none.

The morphology is scipy.ndimage's (a dependency already; see docs/maps.md), imported when
a grid is cleaned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPolygon, Polygon, box
from shapely.geometry.base import BaseGeometry

BoolGrid = npt.NDArray[np.bool_]
ROW_CHUNK = 64  # rows united per native call (each well under a second)


@dataclass(frozen=True)
class CleanSettings:
    """How a grid map is cleaned (the map YAML's ``clean:`` section; docs/maps.md).

    Attributes:
        enabled: clean at all (False: the raw free cells, polygon at cell precision).
        sliver_width: m; free parts narrower than this are removed (0: none).
        min_area: m^2; free components smaller than this are dropped.
        simplify: m; tolerance of the polygon's simplification (at most one cell; 0: the
            exact cells with collinear vertices merged).
    """

    enabled: bool = True
    sliver_width: float = 0.3
    min_area: float = 0.2
    simplify: float = 0.0


@dataclass(frozen=True)
class CleanReport:
    """What cleaning removed, in cells and square metres.

    Attributes:
        resolution: m per cell.
        raw_cells: free cells of the raw grid.
        sliver_cells: removed as narrower than the sliver width.
        island_cells: removed with the components smaller than the minimum area.
        islands: how many such components.
        kept_components: free components left.
        cells: free cells left.
        polygon_vertices: vertices of the simplified free polygon.
    """

    resolution: float
    raw_cells: int
    sliver_cells: int
    island_cells: int
    islands: int
    kept_components: int
    cells: int
    polygon_vertices: int = 0

    def as_dict(self) -> dict[str, float | int]:
        """Cells and areas (m^2) as a plain dict, for ``validate --json``."""
        a = self.resolution**2
        return {
            "raw_free_m2": self.raw_cells * a, "slivers_removed_m2": self.sliver_cells * a,
            "islands_removed_m2": self.island_cells * a, "islands_removed": self.islands,
            "components_kept": self.kept_components, "free_m2": self.cells * a,
            "polygon_vertices": self.polygon_vertices,
        }


def disc(radius_cells: float) -> BoolGrid:
    """A disc structuring element of the given radius in cells (at least the centre)."""
    r = int(np.floor(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return np.asarray(x * x + y * y <= radius_cells * radius_cells + 1e-9)


def clean_free(free: BoolGrid, resolution: float, settings: CleanSettings
               ) -> tuple[BoolGrid, CleanReport]:
    """The cleaned free cells (a subset of ``free``) and what was removed (module docstring).

    Cost: O(H W k^2) for the opening with a disc of k cells across, O(H W) for the labels.
    """
    from scipy import ndimage  # here, not at the top: loading a polygon map needs no scipy

    raw = np.asarray(free, dtype=bool)
    out = raw
    if settings.enabled and settings.sliver_width > resolution:
        element = disc(0.5 * settings.sliver_width / resolution)
        out = ndimage.binary_opening(raw, structure=element) & raw  # eq: opening <= raw
    sliver = int(np.count_nonzero(raw) - np.count_nonzero(out))
    labels, n = ndimage.label(out)  # 4-connected: a robot does not pass a diagonal touch
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    small = (sizes > 0) & (sizes * resolution**2 < settings.min_area) if settings.enabled else (
        np.zeros(n + 1, dtype=bool))
    small[0] = False
    cleaned = out & ~small[labels]
    report = CleanReport(resolution, int(raw.sum()), sliver, int(sizes[small].sum()),
                         int(small.sum()), int(n - small.sum()), int(cleaned.sum()))
    return cleaned, report


def free_runs(free: BoolGrid) -> int:
    """Runs of free cells along the rows."""
    padded = np.zeros((free.shape[0], free.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = free
    return int(np.count_nonzero(np.diff(padded, axis=1) == 1))


def cells_polygon(free: BoolGrid, resolution: float, origin: tuple[float, float],
                  simplify: float) -> BaseGeometry:
    """The free cells as a (multi)polygon in world coordinates, inside the cells' union.

    Row 0 is the top of the map. With ``simplify`` > 0 the cells are first eroded by one
    cell (8-neighbourhood) and the polygon of those is simplified (within ``simplify`` <= one
    cell of the eroded cells, so inside the given cells but for rare slivers at corners),
    then intersected with the exact polygon of the given cells: it lies inside them. Rows are
    united ``ROW_CHUNK`` at a time, then the strips, so no single union is long. Cost:
    O(R log R) for R runs of free cells.
    """
    from scipy import ndimage

    tol = min(max(float(simplify), 0.0), resolution)
    space = shapely.simplify(_runs_union(free), 0.0)  # collinear vertices merged
    if tol > 0 and not space.is_empty:
        inner = _runs_union(ndimage.binary_erosion(free, structure=np.ones((3, 3), bool)))
        simple = shapely.simplify(inner, tol / resolution, preserve_topology=True)
        # the topology-preserving simplifier can cut a corner by a sliver more than the
        # tolerance; the intersection with the exact cells removes it (rarely adds vertices)
        shapely.prepare(space)
        parts = shapely.get_parts(simple)
        inside = shapely.covers(space, parts)
        fixed = [shapely.intersection(g, space) for g in parts[~inside]]
        space = shapely.union_all([*parts[inside], *fixed]) if len(fixed) else simple
    space = shapely.transform(space, lambda xy: xy * resolution + np.asarray(origin))
    space = shapely.make_valid(space)
    polys = [g for g in shapely.get_parts(space) if isinstance(g, Polygon) and g.area > 0]
    if len(polys) == 1:
        return polys[0]
    return MultiPolygon(polys) if polys else Polygon()


def _runs_union(cells: BoolGrid) -> BaseGeometry:
    """The union of the cells (cell units, row 0 at the top), ROW_CHUNK rows per union."""
    height = cells.shape[0]
    strips: list[BaseGeometry] = []
    for top in range(0, height, ROW_CHUNK):
        boxes: list[BaseGeometry] = []
        for row in range(top, min(top + ROW_CHUNK, height)):
            line = np.concatenate([[False], cells[row], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(line))
            y0 = height - 1 - row
            boxes.extend(box(s, y0, e, y0 + 1) for s, e in zip(edges[::2], edges[1::2], strict=True))
        if boxes:
            strips.append(shapely.union_all(boxes))
    return _union_tree(strips) if strips else Polygon()


def _union_tree(parts: list[BaseGeometry]) -> BaseGeometry:
    """Union neighbours pairwise, level by level (each union joins two adjacent strips)."""
    while len(parts) > 1:
        parts = [shapely.union(parts[i], parts[i + 1]) if i + 1 < len(parts) else parts[i]
                 for i in range(0, len(parts), 2)]
    return parts[0]
