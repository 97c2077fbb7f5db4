"""The world's rules, tested directly (issue 17): robots propose, the world disposes.

Each test names the rule of core/sim/world.py it protects. The map is a 10 m x 4 m room with a
1 m x 1 m pillar in its middle, built with the real map code.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from commsnav.core.maps import map_from_polygons
from commsnav.core.sim.world import NO_CONTACT, Contact, World, integrate

ROOM = map_from_polygons("room", [box(0.0, 0.0, 10.0, 4.0)], [box(4.5, 1.5, 5.5, 2.5)], np.zeros((0, 4)), {})
R = 0.25


def world(n, radius=R, speed=1.0):
    return World(ROOM, np.full(n, radius) if np.isscalar(radius) else np.asarray(radius, float),
                 np.full(n, speed))


def pts(*xy):
    return np.array(xy, dtype=float)


def still(n):
    return np.zeros(n, dtype=bool)


def test_integrate_caps_the_speed_of_each_robot_and_leaves_slow_ones_alone():
    x = pts((0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (3.0, 3.0))
    u = pts((3.0, 4.0), (0.3, 0.4), (0.6, 0.8), (0.3, 0.4))  # speeds 5, 0.5, 1.0 (at its limit), 0.5
    out = integrate(x, u, 0.1, np.array([1.0, 1.0, 1.0, 0.25]))
    np.testing.assert_allclose(out, pts((0.06, 0.08), (1.03, 1.04), (2.06, 2.08), (3.015, 3.02)))
    assert integrate(x, np.zeros((4, 2)), 0.1, np.ones(4)).tolist() == x.tolist()  # no 0/0


def test_a_move_into_a_wall_is_refused_and_counted_once():
    w = world(2)
    x = pts((1.0, 1.0), (4.0, 2.0))  # robot 1 stands 0.5 m left of the pillar
    proposed = pts((1.2, 1.0), (4.3, 2.0))  # its disc would enter the pillar
    new_x, contact, new = w.settle(x, proposed, still(2), NO_CONTACT)
    assert new_x.tolist() == pts((1.2, 1.0), (4.0, 2.0)).tolist()  # the other robot still moves
    assert contact == Contact(frozenset(), frozenset({1})) and new == 1
    # pressing on for several steps is the same contact: no new collision
    for _ in range(5):
        new_x, contact, new = w.settle(new_x, proposed, still(2), contact)
        assert new == 0 and contact.walls == {1} and new_x[1].tolist() == [4.0, 2.0]
    # backing off ends the contact; pressing again is a new collision
    new_x, contact, new = w.settle(new_x, pts((1.2, 1.0), (3.9, 2.0)), still(2), contact)
    assert contact == NO_CONTACT and new == 0 and new_x[1].tolist() == [3.9, 2.0]
    _, contact, new = w.settle(new_x, pts((1.2, 1.0), (4.3, 2.0)), still(2), contact)
    assert contact.walls == {1} and new == 1


def test_the_outer_wall_refuses_a_move_out_of_the_map():
    x = pts((9.7, 1.0))
    new_x, contact, new = world(1).settle(x, pts((9.9, 1.0)), still(1), NO_CONTACT)
    assert new_x.tolist() == x.tolist() and contact.walls == {0} and new == 1


def test_the_wall_test_uses_each_robots_own_radius():
    # two robots making the same move 0.35 m from the pillar: only the bigger disc hits it
    w = world(2, radius=[0.2, 0.4])
    x = pts((3.5, 1.8), (6.5, 2.2))
    proposed = pts((4.15, 1.8), (5.85, 2.2))  # both end 0.35 m from a face of the pillar
    new_x, contact, new = w.settle(x, proposed, still(2), NO_CONTACT)
    assert new_x.tolist() == pts((4.15, 1.8), (6.5, 2.2)).tolist()
    assert contact.walls == {1} and new == 1


def test_robots_that_would_overlap_both_stay_and_a_held_contact_is_one_collision():
    w = world(3)
    x = pts((1.0, 1.0), (1.6, 1.0), (8.0, 3.0))  # 0.6 m apart, need 0.5
    proposed = pts((1.1, 1.0), (1.5, 1.0), (8.1, 3.0))  # would be 0.4 m apart
    new_x, contact, new = w.settle(x, proposed, still(3), NO_CONTACT)
    assert new_x.tolist() == pts((1.0, 1.0), (1.6, 1.0), (8.1, 3.0)).tolist()
    assert contact == Contact(frozenset({(0, 1)}), frozenset()) and new == 1
    for _ in range(4):  # the two keep pushing: still the same contact
        new_x, contact, new = w.settle(new_x, proposed, still(3), contact)
        assert new == 0 and contact.pairs == {(0, 1)}
    assert new_x[:2].tolist() == x[:2].tolist()


def test_every_new_contact_of_a_step_counts():
    w = world(4)
    x = pts((1.0, 1.0), (1.6, 1.0), (4.0, 2.0), (8.0, 3.0))
    proposed = pts((1.1, 1.0), (1.5, 1.0), (4.3, 2.0), (8.0, 3.0))  # one pair and one wall
    _, contact, new = w.settle(x, proposed, still(4), Contact(frozenset(), frozenset({3})))
    assert contact == Contact(frozenset({(0, 1)}), frozenset({2})) and new == 2


def test_a_pair_of_neighbouring_indices_far_apart_in_the_list_is_checked():
    w = world(3)
    x = pts((1.0, 1.0), (8.0, 3.0), (1.6, 1.0))  # robots 0 and 2 meet
    _, contact, new = w.settle(x, pts((1.1, 1.0), (8.0, 3.0), (1.5, 1.0)), still(3), NO_CONTACT)
    assert contact.pairs == {(0, 2)} and new == 1


def test_reverting_one_pair_can_block_the_robot_behind_it():
    # 1 runs into 2 (both stay); 0 follows 1 into the place 1 would have left: 0 stays too
    w = world(3)
    x = pts((1.0, 1.0), (1.6, 1.0), (2.2, 1.0))
    proposed = pts((1.3, 1.0), (1.9, 1.0), (2.2, 1.0))
    new_x, contact, new = w.settle(x, proposed, still(3), NO_CONTACT)
    assert new_x.tolist() == x.tolist()
    assert contact.pairs == {(0, 1), (1, 2)} and new == 2


def test_overlapping_robots_may_move_apart_or_together_but_not_closer():
    w = world(2)
    x = pts((1.0, 1.0), (1.4, 1.0))  # already overlapping (0.4 m < 0.5 m)
    for proposed in (pts((0.98, 1.0), (1.42, 1.0)),  # parting, still overlapping (0.44 m)
                     pts((1.1, 1.2), (1.5, 1.2))):  # moving together, the gap unchanged
        new_x, contact, new = w.settle(x, proposed, still(2), NO_CONTACT)
        assert new_x.tolist() == proposed.tolist() and contact == NO_CONTACT and new == 0
    new_x, contact, new = w.settle(x, pts((1.02, 1.0), (1.4, 1.0)), still(2), NO_CONTACT)
    assert new_x.tolist() == x.tolist() and contact.pairs == {(0, 1)} and new == 1


def test_robots_may_come_to_touch_exactly():
    w = world(2)
    new_x, contact, _ = w.settle(pts((1.0, 1.0), (2.0, 1.0)), pts((1.25, 1.0), (1.75, 1.0)), still(2),
                                 NO_CONTACT)
    assert new_x.tolist() == pts((1.25, 1.0), (1.75, 1.0)).tolist() and contact == NO_CONTACT


def test_the_worlds_records_are_frozen():
    w = world(1)
    with pytest.raises(AttributeError):
        w.radius = np.ones(1)  # type: ignore[misc]
    with pytest.raises(AttributeError):
        NO_CONTACT.walls = frozenset({0})  # type: ignore[misc]
    assert w != world(1) and hash(w) != hash(world(1))  # compared by identity: it holds arrays


def test_frozen_robots_stay_whatever_they_propose():
    w = world(2)
    x = pts((1.0, 1.0), (3.0, 1.0))
    frozen = np.array([True, False])
    new_x, contact, new = w.settle(x, pts((1.2, 1.0), (3.2, 1.0)), frozen, NO_CONTACT)
    assert new_x.tolist() == pts((1.0, 1.0), (3.2, 1.0)).tolist() and new == 0
    new_x, _, _ = w.step(x, pts((2.0, 0.0), (2.0, 0.0)), 0.1, frozen, NO_CONTACT)
    assert new_x.tolist() == pts((1.0, 1.0), (3.1, 1.0)).tolist()  # capped at 1 m/s


def test_a_robot_that_does_not_move_is_not_a_wall_contact():
    # the world judges moves: a robot standing still is not pressed against anything
    x = pts((9.9, 1.0))  # its disc already pokes out of the room
    new_x, contact, new = world(1).settle(x, x.copy(), still(1), NO_CONTACT)
    assert new_x.tolist() == x.tolist() and contact == NO_CONTACT and new == 0


@st.composite
def walks(draw):
    """A few robots at non-overlapping free positions and a sequence of proposed moves."""
    n = draw(st.integers(2, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    radius = rng.uniform(0.15, 0.4, n)
    x = np.zeros((n, 2))
    placed = 0
    while placed < n:
        p = rng.uniform([0.0, 0.0], [10.0, 4.0])
        ok = ROOM.discs_free(p[None], radius[placed])[0]
        if ok and all(np.linalg.norm(p - x[j]) >= radius[j] + radius[placed] for j in range(placed)):
            x[placed] = p
            placed += 1
    steps = draw(st.integers(1, 25))
    moves = rng.normal(0.0, draw(st.sampled_from([0.05, 0.3, 1.0])), (steps, n, 2))
    frozen = rng.uniform(size=(steps, n)) < 0.1
    return radius, x, moves, frozen


@settings(max_examples=60, deadline=None)
@given(walks())
def test_discs_never_overlap_nor_enter_a_wall_after_any_committed_step(walk):
    radius, x, moves, frozen = walk
    n = len(x)
    w = World(ROOM, radius, np.full(n, 10.0))
    contact = NO_CONTACT
    need = radius[:, None] + radius[None, :]
    for move, fz in zip(moves, frozen, strict=True):
        before = x
        x, contact, new = w.settle(x, x + move, fz, contact)
        gap = np.linalg.norm(x[:, None] - x[None, :], axis=2) + np.eye(n) * 1e9
        assert np.all(gap >= need - 1e-9)
        for i in range(n):
            assert ROOM.discs_free(x[i : i + 1], radius[i])[0]
            assert np.array_equal(x[i], before[i]) or np.array_equal(x[i], (before + move)[i])
        assert np.all(x[fz] == before[fz])
        assert 0 <= new <= len(contact.pairs) + len(contact.walls)


@pytest.mark.parametrize("dt", [0.05, 0.2])
def test_step_is_integrate_then_settle(dt):
    w = world(2)
    x = pts((1.0, 1.0), (6.0, 3.0))
    u = pts((0.5, 0.0), (3.0, 0.0))
    a = w.step(x, u, dt, still(2), NO_CONTACT)
    b = w.settle(x, integrate(x, u, dt, w.max_speed), still(2), NO_CONTACT)
    assert a[0].tolist() == b[0].tolist() and a[1] == b[1] and a[2] == b[2]
