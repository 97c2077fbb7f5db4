"""The radios' control queues and the source routes of unicast control frames (core/sim/mesh.py).

Routes are checked against an independent shortest-path search over the same ETX costs
(``1 / (p_ij p_ji)`` per hop, links usable both ways at ``MIN_ROUTE_SUCCESS`` or more).
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.sim.mesh import BROADCAST, MIN_ROUTE_SUCCESS, ControlFrame, ControlQueues, next_hops, route


def frame(tag, born=0.0, destination=BROADCAST, path=()):
    return ControlFrame(0, destination, bytes([tag]), born, path)


def tags(q, node):
    out = []
    while q.pending[node]:
        out.append(q.pop(node).payload[0])
    return out


def test_a_radio_sends_its_frames_in_order_and_a_full_queue_drops_its_oldest():
    """FIFO with drop-oldest: the newest control information is the one kept."""
    q = ControlQueues(2, capacity=3, max_age=1.0)
    for tag in range(5):
        q.push(0, frame(tag))
    assert q.dropped.tolist() == [2, 0] and len(q) == 3
    assert q.head(0).payload[0] == 2
    assert tags(q, 0) == [2, 3, 4]
    assert not q.pending.any() and len(q) == 0


def test_pending_says_which_radios_hold_a_frame():
    q = ControlQueues(3, capacity=4, max_age=1.0)
    q.push(1, frame(0))
    q.push(1, frame(1))
    assert q.pending.tolist() == [False, True, False]
    q.pop(1)
    assert q.pending[1]  # one left
    q.drop_head(1)
    assert not q.pending[1] and q.dropped.tolist() == [0, 1, 0]


def test_held_frames_reach_their_radio_at_their_release_time_in_release_order():
    """A message waits with its robot until the robot's loop hands it over (not synchronised)."""
    q = ControlQueues(2, capacity=8, max_age=5.0)
    q.hold(0, frame(1), 0.30)
    q.hold(0, frame(2), 0.10)
    q.hold(1, frame(3), 0.20)
    q.hold(0, frame(4), 0.10)  # same time as 2, held after it
    assert len(q) == 4 and not q.pending.any()
    q.release(0.05)
    assert not q.pending.any()
    q.release(0.10)  # due exactly now: released
    assert q.pending.tolist() == [True, False]
    q.release(0.25)
    assert q.pending.tolist() == [True, True] and len(q) == 4
    q.release(1.0)
    assert tags(q, 0) == [2, 4, 1] and tags(q, 1) == [3]


def test_frames_older_than_max_age_are_discarded_and_counted():
    q = ControlQueues(2, capacity=8, max_age=1.0)
    for tag, born in ((0, 0.0), (1, 0.5), (2, 1.0)):
        q.push(0, frame(tag, born))
    q.push(1, frame(9, 0.0))
    q.expire(1.5)  # 0.5 s old exactly is still in time
    assert tags(q, 0) == [1, 2] and q.dropped.tolist() == [1, 1]
    assert not q.pending[1]


def test_a_failed_radio_loses_its_queue_and_its_held_frames_only():
    q = ControlQueues(3, capacity=8, max_age=1.0)
    q.push(0, frame(0))
    q.push(0, frame(1))
    q.push(1, frame(2))
    q.hold(1, frame(4), 0.5)
    q.hold(0, frame(3), 0.5)
    q.hold(0, frame(5), 0.6)
    q.clear(0)
    assert q.dropped.tolist() == [4, 0, 0] and not q.pending[0] and len(q) == 2
    q.clear(2)  # nothing to lose
    assert q.dropped.tolist() == [4, 0, 0]
    q.release(1.0)
    assert tags(q, 1) == [2, 4] and not q.pending[0]


def test_a_frame_goes_to_the_next_robot_of_its_route_or_to_everyone():
    assert frame(0).receiver == BROADCAST
    f = frame(0, destination=3, path=(1, 2, 3))
    assert f.receiver == 1
    f.hop = 2
    assert f.receiver == 3


def best_costs(p):
    """ETX of the cheapest path between every pair (Bellman-Ford over the usable links)."""
    n = len(p)
    cost = np.full((n, n), np.inf)
    np.fill_diagonal(cost, 0.0)
    hop = {(i, j): 1.0 / (p[i, j] * p[j, i]) for i, j in itertools.permutations(range(n), 2)
           if p[i, j] >= MIN_ROUTE_SUCCESS and p[j, i] >= MIN_ROUTE_SUCCESS}
    for _ in range(n):
        for (i, j), c in hop.items():
            cost[:, j] = np.minimum(cost[:, j], cost[:, i] + c)
    return cost, hop


@st.composite
def link_tables(draw):
    n = draw(st.integers(2, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    p = rng.uniform(0.0, 1.0, size=(n, n)) ** draw(st.sampled_from([0.5, 1.0, 3.0]))
    p[rng.uniform(size=(n, n)) < 0.3] = 0.0  # some links dead
    np.fill_diagonal(p, 0.0)
    return p


@settings(max_examples=120, deadline=None)
@given(link_tables())
def test_routes_are_least_etx_paths_over_usable_links(p):
    """Guards the route search: every route uses usable links only, costs the least ETX there is,
    and a pair without any usable path gets no route."""
    n = len(p)
    want, usable = best_costs(p)
    hops = next_hops(p)
    for o, d in itertools.permutations(range(n), 2):
        path = route(hops, o, d)
        if not np.isfinite(want[o, d]):
            assert path is None
            continue
        assert path is not None and path[-1] == d and len(set(path)) == len(path) and o not in path
        steps = list(zip((o, *path[:-1]), path, strict=True))
        assert all(s in usable for s in steps)
        assert np.isclose(sum(usable[s] for s in steps), want[o, d], rtol=1e-9)
    assert (np.diag(hops) == -1).all()


def test_a_link_must_be_good_enough_both_ways():
    """An acknowledged hop needs the link back as well: a one-way link is no route."""
    p = np.array([[0.0, 0.9, 0.9], [MIN_ROUTE_SUCCESS * 0.99, 0.0, 0.9], [0.9, 0.9, 0.0]])
    hops = next_hops(p)
    assert route(hops, 0, 1) == (2, 1)  # around the weak way back
    pair = np.array([[0.0, 0.9], [MIN_ROUTE_SUCCESS * 0.99, 0.0]])
    assert route(next_hops(pair), 0, 1) is None and route(next_hops(pair), 1, 0) is None
    pair[1, 0] = MIN_ROUTE_SUCCESS  # at the threshold: usable
    assert route(next_hops(pair), 0, 1) == (1,) and route(next_hops(pair), 1, 0) == (0,)


def test_a_relay_is_taken_when_it_costs_fewer_expected_transmissions():
    """ETX 1/0.25 = 4 direct against 2 * 1/0.81 = 2.5 over a relay: the relay wins; a direct
    link of 0.7 both ways (ETX 2.04) beats the relay."""
    p = np.full((3, 3), 0.9)
    np.fill_diagonal(p, 0.0)
    p[0, 2] = p[2, 0] = 0.5
    assert route(next_hops(p), 0, 2) == (1, 2)
    p[0, 2] = p[2, 0] = 0.7
    assert route(next_hops(p), 0, 2) == (2,)


def test_an_isolated_robot_is_unreachable_and_a_robot_reaches_itself_with_no_hop():
    p = np.full((3, 3), 0.9)
    np.fill_diagonal(p, 0.0)
    p[2, :] = p[:, 2] = 0.0
    hops = next_hops(p)
    assert route(hops, 0, 2) is None and route(hops, 2, 0) is None
    assert route(hops, 1, 1) == ()


def test_a_broken_next_hop_table_gives_no_route_instead_of_looping():
    """A table whose hops go round in circles (0 -> 1 -> 0 ...) ends in None, not a hang."""
    hops = np.array([[-1, 1, 1], [0, -1, 0], [1, 0, -1]])
    assert route(hops, 0, 2) is None
