"""A radio link through a solid obstacle crosses one wall (its line enters and leaves the region),
through a thin wall one, through both two; a link that misses them crosses none."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from commsnav.core.channel import wall_crossings
from commsnav.core.maps import map_from_polygons


def _crossings(the_map, a, b) -> float:
    forms = np.array([[a, b]], dtype=np.float64)
    return float(wall_crossings(forms, the_map.walls, the_map.wall_weights)[0, 0, 1])


@pytest.fixture(scope="module")
def rooms():
    # a 20 x 10 m hall; a solid pillar 4..6 x 4..6; a thin wall at x = 15 from y = 2 to 8
    return map_from_polygons("rooms", [box(0, 0, 20, 10)], [box(4, 4, 6, 6)],
                             np.array([[15.0, 2.0, 15.0, 8.0]]), {})


def test_through_a_solid_obstacle_counts_one_wall(rooms):
    assert _crossings(rooms, (2.0, 5.0), (8.0, 5.0)) == pytest.approx(1.0)
    assert _crossings(rooms, (2.0, 3.0), (8.0, 7.0)) == pytest.approx(1.0)  # on a slant


def test_through_a_thin_wall_counts_one(rooms):
    assert _crossings(rooms, (13.0, 5.0), (17.0, 5.0)) == pytest.approx(1.0)


def test_through_both_counts_two_and_past_them_none(rooms):
    assert _crossings(rooms, (2.0, 5.0), (17.0, 5.0)) == pytest.approx(2.0)
    assert _crossings(rooms, (2.0, 1.0), (17.0, 1.0)) == pytest.approx(0.0)


def test_the_hall_walls_themselves_are_not_crossed_inside(rooms):
    assert _crossings(rooms, (1.0, 9.0), (19.0, 9.0)) == pytest.approx(0.0)


def test_the_count_is_symmetric(rooms):
    forms = np.array([[(2.0, 5.0), (17.0, 5.0), (10.0, 1.0)]])
    counts = wall_crossings(forms, rooms.walls, rooms.wall_weights)[0]
    assert np.allclose(counts, counts.T) and np.all(np.diag(counts) == 0.0)
