"""The shared medium on known layouts, and its invariants (core/sim/medium.py).

Links come from the M1 channel (L0 = -43 dBm, n = 2.52, N0 = -70 dBm, no walls, no fading), so
every layout is a physical one: a 5 m link succeeds with probability ~1, and carrier sensing
reaches as far as the CCA threshold says.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from medium_links import CH, SLOT, config, dbm_at, links, network_scenarios

from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.mesh import BROADCAST, next_hops, route


def medium(x, flows, cfg, seed=0, deliver=None, cap=200):
    m = SharedMedium(len(x), flows, cap, cfg, np.random.default_rng(seed), CH.mean_at_sinr,
                     deliver or (lambda *a: None))
    m.set_links(links(x))
    return m


def shares(n, k, given):
    alpha = np.zeros((n, n, k))
    for (i, j, f), a in given.items():
        alpha[i, j, f] = a
    return alpha


def run(m, alpha, slots=20_000, per_call=3):
    alive = np.ones(m.n, dtype=bool)
    total = np.zeros(m.k, dtype=np.int64)
    for s in range(0, slots, per_call):
        total += m.advance(alpha, alive, min(per_call, slots - s), s * SLOT)
    return total / slots


def test_two_senders_in_carrier_sense_range_each_get_half_the_slots():
    x = [[0, 0], [2, 0], [0, 1], [2, 1]]  # 0 -> 1 and 2 -> 3, the senders 1 m apart
    m = medium(x, [(0, 1), (2, 3)], config(cs_dbm=dbm_at(3.0)))
    rate = run(m, shares(4, 2, {(0, 1, 0): 1.0, (2, 3, 1): 1.0}))
    np.testing.assert_allclose(rate, [0.5, 0.5], atol=0.02)
    deferred = m.counters().deferred
    assert deferred[[1, 3]].sum() == 0 and deferred[[0, 2]] == pytest.approx([10_000, 10_000], rel=0.05)
    assert m.counters().collisions.sum() == 0  # with no vulnerable window they never overlap


def test_the_vulnerable_window_lets_close_starts_collide():
    x = [[0, 0], [2, 0.4], [0, 1]]  # 0 and 2 both send to 1, 0 a little closer
    flows = [(0, 1), (2, 1)]
    alpha = shares(3, 2, {(0, 1, 0): 1.0, (2, 1, 1): 1.0})
    strict = medium(x, flows, config(cs_dbm=dbm_at(3.0)))
    loose = medium(x, flows, config(cs_dbm=dbm_at(3.0), vulnerable=0.05))
    got_strict, got_loose = run(strict, alpha).sum(), run(loose, alpha).sum()
    assert strict.counters().collisions.sum() == 0 and got_strict == pytest.approx(1.0, abs=0.01)
    # ~10 % of the slots (2v - v^2) see both on the air: the receiver decodes at most one, the
    # stronger (capture), at an SINR near 0 dB (~0.85): each such slot loses ~1.15 frames that
    # would have been decoded alone and delivers ~0.85 instead of 1
    lost = loose.counters().collisions[1] / 20_000
    assert 0.08 < lost < 0.16 and 0.96 < got_loose < 0.995


@pytest.mark.parametrize("cs", [None, dbm_at(20.0)], ids=["no carrier sense", "sensing all"])
def test_a_relay_delivers_at_most_half_of_a_single_hop(cs):
    x = [[0, 0], [5, 0], [10, 0]]
    single = run(medium(x, [(0, 1)], config(cs)), shares(3, 1, {(0, 1, 0): 1.0}))[0]
    chain_medium = medium(x, [(0, 2)], config(cs))
    chain = run(chain_medium, shares(3, 1, {(0, 1, 0): 1.0, (1, 2, 0): 1.0}))[0]
    assert single > 0.99
    assert chain <= 0.5 * single + 0.015  # half-duplex: the relay cannot receive while it sends
    assert chain > 0.45  # and the medium does not lose more than that here
    if cs is None:  # the source talks while the relay sends: the relay misses those packets
        assert chain_medium.counters().collisions[1] > 0.4 * 20_000


def test_old_ideal_network_lets_the_same_chain_carry_everything():
    from commsnav.core.sim.network import PacketNetwork

    net = PacketNetwork(3, [(0, 2)], 200, np.random.default_rng(0))
    p = links([[0, 0], [5, 0], [10, 0]]).success
    alpha = shares(3, 1, {(0, 1, 0): 1.0, (1, 2, 0): 1.0})
    got = sum(int(net.advance(alpha, p, np.ones(3, bool), 3)[0]) for _ in range(2000))
    assert got / 6000 > 0.95  # the generosity the shared medium removes


def test_hidden_terminals_lose_packets_exposed_terminals_only_wait():
    cs = dbm_at(8.0)  # carrier sense reaches 8 m
    # hidden: A (0) and C (13) both send to B (6); they cannot hear each other
    hidden = medium([[0, 0], [6, 0], [13, 0]], [(0, 1), (2, 1)], config(cs))
    got_hidden = run(hidden, shares(3, 2, {(0, 1, 0): 0.5, (2, 1, 1): 0.5}))
    # exposed: B (6) sends to A (0) and C (10) to D (16); B and C hear each other
    exposed = medium([[0, 0], [6, 0], [10, 0], [16, 0]], [(1, 0), (2, 3)], config(cs))
    got_exposed = run(exposed, shares(4, 2, {(1, 0, 0): 0.5, (2, 3, 1): 0.5}))
    h, e = hidden.counters(), exposed.counters()
    assert h.collisions[1] > 0.2 * 20_000 and h.deferred.sum() == 0
    assert got_hidden.sum() < 0.8  # offered 1.0 over links that deliver ~0.99 alone
    assert e.collisions.sum() == 0 and e.deferred[[1, 2]].min() > 0.1 * 20_000
    np.testing.assert_allclose(got_exposed, [0.375, 0.375], atol=0.02)  # 0.5 - 0.5 * 0.5 / 2 each


@settings(max_examples=60, deadline=None)
@given(network_scenarios(), st.sampled_from([None, -44.0, -70.0, -90.0]), st.integers(0, 3))
def test_conservation_under_any_alpha(scenario, cs, retries):
    n, flows, seed, cap, calls = scenario
    k = len(flows)
    r0 = np.random.default_rng(seed)
    x = r0.uniform(0, 25, size=(n, 2))
    m = medium(x, flows, config(cs, vulnerable=0.02, retries=retries), seed=seed, cap=cap)
    total = np.zeros(k, dtype=np.int64)
    for slots, sub in calls:
        r = np.random.default_rng(sub)
        m.set_links(links(x + r.normal(0, 1, size=(n, 2)), fading=r.normal(0, 0.1, size=(n, n))))
        alpha = r.uniform(0, 1, (n, n, k)) * (r.uniform(size=(n, n, k)) < 0.5)
        busy = r.uniform(0.2, 1.0, n)
        alpha *= (busy / np.maximum(alpha.reshape(n, -1).sum(1), 1e-12))[:, None, None]
        alive = r.uniform(size=n) < 0.85
        if r.uniform() < 0.5:  # control traffic shares the slots
            src = int(r.integers(n))
            dst = None if r.uniform() < 0.5 else int((src + 1 + r.integers(n - 1)) % n)
            m.send_control(src, dst, [b"x" * 20] * int(r.integers(1, 3)), 0.0)
        total += m.advance(alpha, alive, slots, 0.0)
        q = m.queues
        assert np.all(q <= cap) and np.all(q >= 0)
        assert np.array_equal(m.generated, m.delivered + q.sum(0) + m.dropped.sum(0) + m.lost.sum(0))
    assert np.array_equal(total, m.delivered)
    assert m.slots == sum(s for s, _ in calls)


def test_control_frames_go_before_data_and_broadcasts_reach_every_decoder():
    heard = []
    m = medium([[0, 0], [3, 0], [0, 3]], [(0, 1)], config(),
               deliver=lambda rx, payload, dbm, t: heard.append((rx, payload, round(dbm))))
    m.send_control(0, None, [b"a", b"b"], 0.0)
    alpha = shares(3, 1, {(0, 1, 0): 1.0})
    m.advance(alpha, np.ones(3, bool), 2, 0.0)
    assert m.counters().control_slots[0] == 2 and m.counters().data_slots[0] == 0
    at_3m = round(dbm_at(3.0))
    assert sorted(heard) == [(1, b"a", at_3m), (1, b"b", at_3m), (2, b"a", at_3m), (2, b"b", at_3m)]


def test_unicast_control_is_forwarded_hop_by_hop_along_the_least_etx_route():
    heard = []
    x = [[0, 0], [9, 0], [18, 0], [27, 0]]  # 9 m hops: 27 m direct is hopeless
    m = medium(x, [(3, 0)], config(), deliver=lambda rx, payload, dbm, t: heard.append((rx, t, dbm)))
    assert route(next_hops(links(x).mean), 3, 0) == (2, 1, 0)
    m.send_control(3, 0, [b"report"], 0.0)
    for s in range(20):
        m.advance(np.zeros((4, 4, 1)), np.ones(4, bool), 1, s * SLOT)
    assert [h[0] for h in heard] == [0] and heard[0][2] == pytest.approx(dbm_at(9.0))  # last hop 9 m
    assert heard[0][1] >= 2 * SLOT  # at least three slots: three hops
    sent = m.counters().control_slots
    assert sent[0] == 0 and (sent[1:] >= 1).all()


def test_control_frames_age_out_and_a_full_queue_drops_its_oldest():
    m = medium([[0, 0], [3, 0]], [(0, 1)], config(queue=2))
    m.send_control(0, None, [b"1", b"2", b"3"], 0.0)
    assert m.counters().control_dropped[0] == 1 and len(m.control) == 2
    m.advance(np.zeros((2, 2, 1)), np.ones(2, bool), 0, 5.0)  # 5 s later: both too old
    assert m.counters().control_dropped[0] == 3 and len(m.control) == 0


def test_a_frame_without_a_route_is_dropped_at_once():
    m = medium([[0, 0], [3, 0], [200, 0]], [(0, 1)], config())
    m.send_control(0, 2, [b"lost"], 0.0)
    assert m.counters().control_dropped[0] == 1 and len(m.control) == 0


def test_a_unicast_to_a_silent_radio_gives_up_after_its_retries():
    m = medium([[0, 0], [3, 0]], [(0, 1)], config(retries=2))
    m.send_control(0, 1, [b"hello"], 0.0)
    alive = np.array([True, False])  # the receiver fails: nobody acknowledges
    for s in range(5):
        m.advance(np.zeros((2, 2, 1)), alive, 1, s * SLOT)
    c = m.counters()
    assert c.control_slots[0] == 3 and c.control_dropped[0] == 1  # one try and two retries
    assert m.control.head if len(m.control) == 0 else False
    assert m.control.pending.tolist() == [False, False] and BROADCAST == -1


@pytest.mark.parametrize("payload", [20, 60, 100])
def test_a_control_frame_holds_the_air_in_proportion_to_its_bytes(payload):
    """Data backlogged at 0; 2 broadcasts one control frame every other slot; both hear each
    other. A data exchange holds the channel to the end of the slot, a control frame only for
    its airtime f. In a slot where 2 contends, the data is lost exactly when 0's start falls
    inside 2's frame (0 defers; if 0 starts first, 2 defers and retries): probability f, so
    the data loses f of a slot per slot in which the frame contends, in proportion to its bytes."""
    cfg = config(cs_dbm=dbm_at(5.0))
    m = medium([[0, 0], [2, 0], [1, 1]], [(0, 1)], cfg)
    alpha = shares(3, 1, {(0, 1, 0): 1.0})
    got = 0
    for s in range(0, 20_000, 2):
        m.send_control(2, None, [b"x" * payload], s * SLOT)
        got += int(m.advance(alpha, np.ones(3, bool), 2, s * SLOT)[0])
    c = m.counters()
    air = cfg.airtime(payload)
    contended = c.control_slots[2] + c.deferred[2]
    assert c.control_slots[2] + c.control_dropped[2] + len(m.control) == 10_000
    assert 20_000 - got == pytest.approx(air * contended, rel=0.1)
    assert c.deferred[0] == pytest.approx(air * contended, rel=0.1)
    assert air == pytest.approx((23 + payload) * 8 / 250_000 / SLOT)


def test_three_senders_in_carrier_sense_range_each_get_a_third_of_the_slots():
    x = [[0, 0], [2, 0], [0, 1], [2, 1], [0, 2], [2, 2]]  # 0 -> 1, 2 -> 3, 4 -> 5: senders 1-2 m apart
    m = medium(x, [(0, 1), (2, 3), (4, 5)], config(cs_dbm=dbm_at(3.0)))
    rate = run(m, shares(6, 3, {(0, 1, 0): 1.0, (2, 3, 1): 1.0, (4, 5, 2): 1.0}), slots=9000)
    np.testing.assert_allclose(rate, [1 / 3] * 3, atol=0.025)
    c = m.counters()
    assert c.collisions.sum() == 0 and c.deferred[[0, 2, 4]].sum() == pytest.approx(2 * 9000, rel=0.02)


def test_a_lost_unicast_is_a_collision_at_its_receiver_only_and_a_data_slot_at_its_sender():
    cs = dbm_at(8.0)
    hidden = medium([[0, 0], [6, 0], [13, 0]], [(0, 1), (2, 1)], config(cs))  # 0 and 2 hidden from each other
    run(hidden, shares(3, 2, {(0, 1, 0): 0.5, (2, 1, 1): 0.5}), slots=6000)
    c = hidden.counters()
    assert c.collisions[1] > 0.2 * 6000 and c.collisions[0] == c.collisions[2] == 0
    lone = medium([[0, 0], [5, 0]], [(0, 1)], config(cs))
    run(lone, shares(2, 1, {(0, 1, 0): 1.0}), slots=600)
    assert lone.counters().data_slots.tolist() == [600, 0]  # one data slot per packet sent
