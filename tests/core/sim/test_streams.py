"""Flows as streams: sources of a stated load, their queues and drops, the delivered share."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from medium_links import CH, config, flow_pairs, links

from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.network import PacketNetwork, SlidingRate, StreamWindow


def _nowhere(*_):
    raise AssertionError("no control frames here")


def _shared(x, flows, cap, seed, loads=None):
    med = SharedMedium(len(x), flows, cap, config(), np.random.default_rng(seed), CH.mean_at_sinr, _nowhere)
    med.set_links(links(x))
    if loads is not None:
        med.set_sources(loads, np.random.default_rng(seed + 1000))
    return med


def _conserved(net):
    return net.generated == net.delivered + net.queues.sum(0) + net.dropped.sum(0) + net.lost.sum(0)


# -- backlogged sources behave exactly as before streams existed ------------------------------
# numbers of the same seeded runs on the code before sources had a load (commit 4c17011)
IDEAL_BEFORE = (
    [[9, 9], [16, 8], [16, 8], [14, 7], [17, 8], [14, 8], [16, 9], [7, 9], [11, 5], [14, 8], [18, 5],
     [11, 8], [21, 8], [18, 6], [20, 5], [19, 5], [14, 9], [12, 12], [15, 10], [14, 9]],
    [335, 156], [[0, 0], [38, 0], [1, 0], [0, 0]],
)
# the shared medium's numbers: the same seeded run on the event-driven medium before it had
# stream sources (commit 29ade89)
SHARED_BEFORE = (
    [[22], [22], [22], [22], [23], [22], [22], [22], [23], [22], [23], [22], [22], [22], [23], [22],
     [22], [22], [22], [22]],
    [445], [[0], [0], [1], [0]],
)


@pytest.mark.parametrize("declare", [False, True])
def test_a_backlogged_ideal_network_gives_the_numbers_it_gave_before_streams(declare):
    net = PacketNetwork(4, [(0, 3), (1, 3)], 50, np.random.default_rng(7))
    if declare:
        net.set_sources([None, None], np.random.default_rng(99))
    a = np.zeros((4, 4, 2))
    a[0, 1, 0], a[1, 2, 0], a[2, 3, 0], a[1, 3, 1], a[2, 3, 1] = 0.6, 0.5, 0.7, 0.3, 0.2
    p = np.full((4, 4), 0.8)
    np.fill_diagonal(p, 0)
    out = [net.advance(a, p, np.ones(4, bool), 37).tolist() for _ in range(20)]
    assert (out, net.generated.tolist(), net.queues.tolist()) == IDEAL_BEFORE
    assert net.source_dropped.tolist() == [0, 0]


@pytest.mark.parametrize("declare", [False, True])
def test_a_backlogged_shared_medium_gives_the_numbers_it_gave_before_streams(declare):
    x = [[0, 0], [6, 0], [12, 0], [18, 0]]
    med = _shared(x, [(0, 3)], 20, 3, [None] if declare else None)
    a = np.zeros((4, 4, 1))
    a[0, 1, 0] = a[1, 2, 0] = a[2, 3, 0] = 1
    out = [med.advance(a, np.ones(4, bool), 25, 0.5 * i).tolist() for i in range(20)]
    assert (out, med.generated.tolist(), med.queues.tolist()) == SHARED_BEFORE


# -- a stream below capacity on a clear hop arrives whole --------------------------------------
def _binomial_bound(n, p):
    return 4.0 * math.sqrt(n * p * (1 - p)) + 2


def test_a_light_stream_on_a_clear_hop_of_the_ideal_network_is_delivered():
    load, slots, p_link = 0.3, 6000, 0.9
    net = PacketNetwork(2, [(0, 1)], 200, np.random.default_rng(1))
    net.set_sources([load], np.random.default_rng(2))
    a = np.zeros((2, 2, 1))
    a[0, 1, 0] = 1.0
    p = np.array([[0.0, p_link], [p_link, 0.0]])
    for _ in range(slots // 3):
        net.advance(a, p, np.ones(2, bool), 3)
    offered = int(net.generated[0])
    assert abs(offered - load * slots) <= 1  # one frame per frame interval
    # each frame needs a geometric number of attempts; the hop's capacity 0.9 is far above 0.3
    assert int(net.delivered[0]) >= offered - _binomial_bound(offered, 1 - p_link)
    assert net.source_dropped[0] == 0 and _conserved(net).all()


def test_a_light_stream_on_a_clear_hop_of_the_shared_medium_is_delivered():
    load, slots = 10.0 / 50.0, 5000  # 10 frames/s at 50 slots/s
    med = _shared([[0, 0], [6, 0]], [(0, 1)], 200, 5, [load])
    success = float(links([[0, 0], [6, 0]]).success[0, 1])
    a = np.zeros((2, 2, 1))
    a[0, 1, 0] = 1.0
    for i in range(slots // 5):
        med.advance(a, np.ones(2, bool), 5, 0.1 * i)
    offered = int(med.generated[0])
    assert abs(offered - load * slots) <= 1
    assert int(med.delivered[0]) >= offered - _binomial_bound(offered, 1 - success)
    assert _conserved(med).all()


def test_a_stream_above_what_its_source_can_send_is_dropped_at_the_source():
    net = PacketNetwork(2, [(0, 1)], 5, np.random.default_rng(3))
    net.set_sources([1.5], np.random.default_rng(4))  # 1.5 frames a slot, the radio sends 1
    a = np.zeros((2, 2, 1))
    a[0, 1, 0] = 1.0
    p = np.array([[0.0, 1.0], [1.0, 0.0]])
    for _ in range(100):
        net.advance(a, p, np.ones(2, bool), 4)
    assert net.queues[0, 0] >= 4  # the source queue is (nearly) full
    assert net.source_dropped[0] == net.dropped[0, 0] > 0
    assert net.delivered[0] <= 400
    assert abs(int(net.source_dropped[0]) - (600 - 400)) <= 10
    assert _conserved(net).all()


def test_a_full_source_queue_of_the_shared_medium_drops_what_does_not_fit():
    med = _shared([[0, 0], [6, 0]], [(0, 1)], 3, 6, [0.5])
    a = np.zeros((2, 2, 1))  # the source is never given the air: its frames wait
    for i in range(40):
        med.advance(a, np.ones(2, bool), 5, 0.1 * i)
    assert med.delivered[0] == 0 and med.queues[0, 0] == 3
    assert med.source_dropped[0] == med.generated[0] - 3 >= 95
    assert _conserved(med).all()


def test_a_failed_source_offers_nothing_and_loses_its_queue():
    net = PacketNetwork(2, [(0, 1)], 50, np.random.default_rng(8))
    net.set_sources([0.5], np.random.default_rng(9))
    a = np.zeros((2, 2, 1))
    p = np.zeros((2, 2))  # nothing is sent: the frames wait at the source
    net.advance(a, p, np.ones(2, bool), 20)
    queued = int(net.queues[0, 0])
    assert queued == net.generated[0] >= 9
    net.advance(a, p, np.array([False, True]), 20)
    assert net.lost[0, 0] == queued and net.generated[0] == queued and net.queues[0, 0] == 0


@settings(max_examples=40, deadline=None)
@given(load=st.floats(0.01, 3.0), calls=st.lists(st.integers(0, 7), min_size=1, max_size=30),
       seed=st.integers(0, 2**16))
def test_a_stream_offers_one_frame_per_frame_interval_however_the_slots_are_cut(load, calls, seed):
    net = PacketNetwork(2, [(0, 1)], 10_000, np.random.default_rng(seed))
    net.set_sources([load], np.random.default_rng(seed))
    a = np.zeros((2, 2, 1))
    p = np.zeros((2, 2))
    for slots in calls:
        net.advance(a, p, np.ones(2, bool), slots)
    total = sum(calls)
    # frames m with (m + u_m) / load <= total - 1 ... every frame before the last slot's start
    assert load * (total - 1) - 1 <= net.generated[0] <= load * total + 1
    whole = PacketNetwork(2, [(0, 1)], 10_000, np.random.default_rng(seed))
    whole.set_sources([load], np.random.default_rng(seed))
    whole.advance(a, p, np.ones(2, bool), total)
    assert whole.generated[0] == net.generated[0]  # the cut into calls changes nothing


@st.composite
def _networks(draw):
    n = draw(st.integers(2, 5))
    flows = draw(flow_pairs(n))
    k = len(flows)
    loads = [draw(st.one_of(st.none(), st.floats(0.01, 2.0))) for _ in range(k)]
    raw = np.array(draw(st.lists(st.floats(0, 1), min_size=n * n * k, max_size=n * n * k))).reshape(n, n, k)
    for i in range(n):
        raw[i, i] = 0.0
    total = raw.reshape(n, -1).sum(axis=1)
    alpha = raw / np.maximum(total, 1.0)[:, None, None]
    steps = draw(st.lists(st.tuples(st.integers(0, 6), st.lists(st.booleans(), min_size=n, max_size=n)),
                          min_size=1, max_size=12))
    return n, flows, loads, alpha, steps, draw(st.integers(1, 8)), draw(st.integers(0, 2**16))


@settings(max_examples=60, deadline=None)
@given(case=_networks())
def test_conservation_with_streams_in_the_ideal_network(case):
    n, flows, loads, alpha, steps, cap, seed = case
    rng = np.random.default_rng(seed)
    net = PacketNetwork(n, flows, cap, rng)
    net.set_sources(loads, rng)
    p = np.random.default_rng(seed + 1).random((n, n))
    for slots, alive in steps:
        net.advance(alpha, p, np.array(alive), slots)
        assert _conserved(net).all()
        assert (net.queues <= cap).all() and (net.source_dropped <= net.dropped.sum(0)).all()


@settings(max_examples=30, deadline=None)
@given(case=_networks())
def test_conservation_with_streams_in_the_shared_medium(case):
    n, flows, loads, alpha, steps, cap, seed = case
    x = np.random.default_rng(seed).uniform(0, 20, size=(n, 2))
    med = _shared(x, flows, cap, seed, loads)
    for i, (slots, alive) in enumerate(steps):
        med.advance(alpha, np.array(alive), slots, 0.1 * i)
        assert _conserved(med).all()
        assert (med.queues <= cap).all()


# -- the window: a stream's share, a backlog's packets per slot --------------------------------
def test_the_window_gives_a_streams_share_and_a_backlogs_packets_per_slot():
    win = StreamWindow(10, [0.5, None], 50.0)
    old = SlidingRate(10, 2)
    for delivered, offered, slots in [([1, 3], [2, 3], 4), ([2, 2], [2, 2], 3), ([0, 5], [3, 5], 5)]:
        win.push(np.array(delivered), np.array(offered), slots)
        old.push(np.array(delivered), slots)
    d = old.rate()
    o = SlidingRate(10, 2)
    for offered, slots in [([2, 3], 4), ([2, 2], 3), ([3, 5], 5)]:
        o.push(np.array(offered), slots)
    assert win.rate()[1] == pytest.approx(d[1])  # the backlog: exactly the old per-slot rate
    assert win.rate()[0] == pytest.approx(d[0] / o.rate()[0])  # delivered over offered
    assert win.delivered_fps() == pytest.approx(d * 50.0)
    assert win.offered_fps() == pytest.approx(o.rate() * 50.0)
    assert win.streams.tolist() == [True, False]


def test_the_window_of_a_stream_that_offered_nothing_is_zero():
    win = StreamWindow(5, [0.1], 50.0)
    assert win.rate().tolist() == [0.0]
    win.push(np.array([0]), np.array([0]), 3)
    assert win.rate().tolist() == [0.0]


def test_sources_are_set_before_the_first_slot_with_positive_loads():
    net = PacketNetwork(2, [(0, 1)], 5, np.random.default_rng(0))
    with pytest.raises(ValueError):
        net.set_sources([0.0], np.random.default_rng(0))
    with pytest.raises(ValueError):
        net.set_sources([0.1, 0.2], np.random.default_rng(0))
    net.advance(np.zeros((2, 2, 1)), np.zeros((2, 2)), np.ones(2, bool), 1)
    with pytest.raises(ValueError):
        net.set_sources([0.1], np.random.default_rng(0))
