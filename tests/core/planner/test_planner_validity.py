"""Formation and motion validity: geometry first, routing along the motion."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.mission.loader import load_mission
from commsnav.core.planner.validity import Validity, _probe_order, motion_fractions


@pytest.fixture(scope="module")
def corner():
    mission = load_mission("levine-corner")
    return mission, Validity(mission)


def test_start_formation_is_valid(corner):
    mission, v = corner
    assert v.formation_ok(mission.starts)
    assert v.stats.formations >= 1


def test_disc_too_close_to_a_wall_is_rejected(corner):
    mission, v = corner
    f = mission.starts.copy()
    f[1] = (5.0, 0.26)  # radius 0.23 fits, radius + clearance 0.28 does not
    assert not v.geometry_ok(f)
    assert v.geometry_ok(f, relaxed=True)


def test_robots_closer_than_safe_distance_are_rejected(corner):
    mission, v = corner
    f = mission.starts.copy()
    f[2] = f[1] + (0.55, 0.0)
    assert not v.geometry_ok(f)


def test_motion_cutting_the_inner_corner_is_rejected(corner):
    mission, v = corner
    a, b = mission.starts.copy(), mission.starts.copy()
    a[4], b[4] = (22.0, 1.2), (23.75, 4.0)  # both ends fit, the segment grazes (23, 2)
    assert v.geometry_ok(a) and v.geometry_ok(b)
    assert not v.sweep_ok(a, b)


def test_robots_swapping_places_collide_midway(corner):
    mission, v = corner
    a = mission.starts.copy()
    a[3], a[4] = (6.0, 1.0), (7.0, 1.0)
    b = a.copy()
    b[3], b[4] = a[4], a[3]
    assert v.geometry_ok(a) and v.geometry_ok(b)
    assert not v.sweep_ok(a, b)
    parallel = a.copy()
    parallel[3:5] += (1.0, 0.0)
    assert v.sweep_ok(a, parallel)


def test_motion_out_of_range_fails_on_routing(corner):
    mission, v = corner
    a = mission.starts
    b = a.copy()
    b[4] = (20.0, 1.0)  # the sensing robot drives away alone
    rejected = v.stats.routing_rejections
    assert v.sweep_ok(a, b) and not v.motion_ok(a, b)
    assert v.stats.routing_rejections == rejected + 1


def test_a_short_valid_motion_checks_every_step(corner):
    mission, v = corner
    a = mission.starts
    b = a.copy()
    b[1:] += (0.95, 0.0)
    before = v.stats.motion_formations
    assert v.motion_ok(a, b)
    assert v.stats.motion_formations - before == len(motion_fractions(a, b, v.resolution)) == 10


@settings(max_examples=200, deadline=None)
@given(move=st.floats(0.0, 30.0), res=st.floats(0.05, 2.0), cut=st.integers(0, 400))
def test_motion_fractions_pieces_reuse_the_checks(move, res, cut):
    a = np.zeros((2, 2))
    b = np.array([[move, 0.0], [0.3 * move, 0.1]])
    frac = motion_fractions(a, b, res)
    assert frac[-1] == 1.0 and np.all(np.diff(frac) > 0)
    assert np.all(np.diff(np.concatenate([[0.0], frac])) * move <= res + 1e-9)
    # a piece from any checked formation to the end is checked at a subset of the same points
    k = cut % len(frac)
    start = a + frac[k] * (b - a) if k < len(frac) - 1 else a
    base = frac[k] if k < len(frac) - 1 else 0.0
    piece = base + motion_fractions(start, b, res) * (1.0 - base)
    assert np.all(np.min(np.abs(piece[:, None] - frac[None, :]), axis=1) < 1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 33])
def test_probe_order_is_a_permutation_ending_first(n):
    order = _probe_order(n)
    assert order[0] == n - 1 and sorted(order.tolist()) == list(range(n))
