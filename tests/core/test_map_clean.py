"""Cleaning SLAM grids (core/map_clean.py): slivers, islands, doors, containment."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.map_clean import CleanSettings, cells_polygon, clean_free, disc
from commsnav.core.maps import map_from_grid

RES = 0.05


def _room() -> np.ndarray:
    """A 4 x 3 m room (80 x 60 cells) with a 1-cell wall around it, free inside."""
    free = np.zeros((60, 80), dtype=bool)
    free[1:-1, 1:-1] = True
    return free


def _cells(free: np.ndarray) -> shapely.Geometry:
    """The exact union of the free cells (row 0 at the top), an oracle independent of
    cells_polygon: one box per cell."""
    h = free.shape[0]
    rows, cols = np.nonzero(free)
    return shapely.union_all(shapely.box(cols * RES, (h - 1 - rows) * RES, (cols + 1) * RES,
                                         (h - rows) * RES))


def test_a_ray_sliver_into_unknown_space_is_closed():
    free = np.zeros((60, 160), dtype=bool)
    free[1:-1, 1:79] = True  # the room
    free[30:32, 79:150] = True  # a 2-cell (0.1 m) laser ray through the wall into the unknown
    cleaned, report = clean_free(free, RES, CleanSettings())
    assert not cleaned[:, 80:].any()
    assert report.sliver_cells >= 2 * 70
    assert cleaned[5:55, 5:75].all()  # the room itself is untouched


def test_an_island_is_dropped_and_counted():
    free = _room()
    free[:, 40] = False  # a wall splits off ...
    free[20:26, 50:56] = True
    free[1:-1, 41:79] = False  # ... and the east part is unknown but for a 0.3 m island
    free[20:26, 50:56] = True
    cleaned, report = clean_free(free, RES, CleanSettings(min_area=0.2))
    assert not cleaned[20:26, 50:56].any()
    assert report.islands == 1 and report.island_cells == 36
    assert report.kept_components == 1


def test_a_door_at_robot_width_stays_open():
    free = _room()
    free[:, 40] = False  # a wall across the room
    free[30:40, 40] = True  # a 0.5 m door: a 0.46 m disc passes it
    cleaned, _ = clean_free(free, RES, CleanSettings())
    assert cleaned[30:40, 40].all()
    poly = cells_polygon(cleaned, RES, (0.0, 0.0), 0.0)
    west, east = shapely.Point(1.0, 1.5), shapely.Point(3.0, 1.5)
    part = [g for g in shapely.get_parts(poly) if g.covers(west)]
    assert len(part) == 1 and part[0].covers(east)  # one component through the door
    # and a 0.46 m disc still passes it: the eroded polygon joins the two sides
    fits = part[0].buffer(-0.23)
    assert any(g.covers(shapely.Point(1.0, 1.5)) and g.covers(shapely.Point(3.0, 1.5))
               for g in shapely.get_parts(fits))


def test_a_gap_narrower_than_the_sliver_width_is_closed_wider_is_not():
    for width, kept in ((4, False), (8, True)):  # 0.2 m and 0.4 m passages, 0.3 m setting
        free = _room()
        free[:, 40] = False
        free[30:30 + width, 38:43] = True
        cleaned, _ = clean_free(free, RES, CleanSettings(sliver_width=0.3))
        assert bool(cleaned[30:30 + width, 40].any()) is kept


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 0.5), st.floats(0.0, 0.3))
def test_cleaned_free_space_lies_inside_the_raw_one(seed, sliver, area):
    rng = np.random.default_rng(seed)
    free = rng.uniform(size=(30, 40)) < 0.7  # ragged, speckled free space
    free[5:25, 5:35] |= rng.uniform(size=(20, 30)) < 0.9
    cleaned, report = clean_free(free, RES, CleanSettings(sliver_width=sliver, min_area=area))
    assert not (cleaned & ~free).any()
    assert report.cells == int(cleaned.sum())
    raw = _cells(free)
    for tol in (0.0, RES):
        poly = cells_polygon(cleaned, RES, (0.0, 0.0), tol)
        assert poly.is_empty or raw.buffer(1e-9).covers(poly)


def test_the_simplified_polygon_stays_inside_a_ragged_wall():
    rng = np.random.default_rng(3)
    free = _room()
    edge = rng.integers(0, 3, size=80)  # a wall with 0-2 cell teeth
    for c, e in enumerate(edge):
        free[1:1 + e, c] = False
    exact = cells_polygon(free, RES, (0.0, 0.0), 0.0)
    assert exact.equals(_cells(free))
    poly = cells_polygon(free, RES, (0.0, 0.0), RES)
    assert _cells(free).buffer(1e-9).covers(poly)
    # simplified: fewer vertices than the exact cells' polygon
    assert shapely.get_num_coordinates(poly) < shapely.get_num_coordinates(exact) / 2


def test_a_map_keeps_the_grid_and_the_report():
    free = _room()
    free[30:32, 79] = False
    occ = np.where(free, 0.0, 1.0)
    the_map = map_from_grid("m", occ, RES, (1.0, 2.0), 0.196, {})
    assert the_map.grid is not None and the_map.grid.report.cells == int(the_map.grid.cleaned.sum())
    assert the_map.grid.extent == (1.0, 1.0 + 80 * RES, 2.0, 2.0 + 60 * RES)
    off = map_from_grid("m", occ, RES, (1.0, 2.0), 0.196, {}, clean=CleanSettings(enabled=False))
    assert off.free.area == pytest.approx(np.count_nonzero(free) * RES**2)


def test_disc_element():
    assert disc(0.0).tolist() == [[True]]
    assert disc(1.0).sum() == 5 and disc(1.5).sum() == 9
