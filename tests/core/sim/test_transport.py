"""Control messages through the medium (encoded, chunked, reassembled) and the ideal side channel."""

from __future__ import annotations

import numpy as np
import pytest
from medium_links import CH, SLOT, config, links

from commsnav.core.control.codec import CHUNK_HEADER, chunk_count, encode_body
from commsnav.core.control.messages import (
    CoordinatorCommand,
    NeighbourMessage,
    Outgoing,
    PositionReport,
)
from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.transport import IdealTransport, MediumTransport

PAYLOAD = 100


def carrier(x, k=1, seed=0):
    n = len(x)
    t = MediumTransport(n, k, team=0xBEEF, max_payload=PAYLOAD, max_age=1.0, rng=np.random.default_rng(seed))
    m = SharedMedium(n, [(0, 1)], 200, config(), np.random.default_rng(seed + 1), CH.mean_at_sinr, t.on_frame)
    m.set_links(links(x))
    t.medium = m
    return t, m


def idle(m, slots, t0=0.0):
    for s in range(slots):
        m.advance(np.zeros((m.n, m.n, m.k)), np.ones(m.n, bool), 1, t0 + s * SLOT)


def bodies():
    """Control bodies of 1 to 9 frames: a report, commands and neighbour messages of many robots."""
    yield PositionReport(1, 0.5, np.array([1.0, 2.0]))
    for n, k in ((5, 1), (40, 2), (60, 3)):
        yield CoordinatorCommand(1, 3, np.zeros(2), np.ones(2), np.full((n, k), 0.25))
        yield NeighbourMessage(0, 0.5, np.zeros(2), np.zeros(k), np.full((n, k), 0.5))


def test_control_messages_use_slots_in_proportion_to_their_encoded_size():
    room = PAYLOAD - CHUNK_HEADER.size
    rows = []
    for body in bodies():
        t, m = carrier([[0, 0], [3, 0]])
        for r in range(10):  # one message per round, with room for nine frames between rounds
            t.send([Outgoing(0, None, body)], r * 0.2)
            idle(m, 10, r * 0.2)
        size = len(encode_body(body))
        slots = int(m.counters().control_slots[0])
        assert slots == 10 * chunk_count(size, PAYLOAD)  # one slot per radio frame
        assert abs(slots / 10 - size / room) < 1  # bytes / frame room, rounded up to a frame
        rows.append((size, slots))
    sizes, slots = np.array(rows).T
    assert slots.max() >= 8 * slots.min()  # from a one-frame report to nine-frame messages
    assert np.corrcoef(sizes, slots)[0, 1] > 0.99


def test_broadcasts_arrive_decoded_once_with_consecutive_sequence_numbers():
    t, m = carrier([[0, 0], [3, 0], [0, 3]])
    sent = []
    for r in range(5):
        msg = NeighbourMessage(0, 0.1 * r, np.array([0.5, 0.25]), np.array([0.125]), np.full((3, 1), 0.5))
        sent.append(msg)
        t.send([Outgoing(0, None, msg)], 0.1 * r)
        idle(m, 5, 0.1 * r)
    inboxes = t.collect(links([[0, 0], [3, 0], [0, 3]]), np.ones(3, bool), np.random.default_rng(0))
    assert inboxes[0] == []
    for rx in (1, 2):
        got = inboxes[rx]
        assert [g.message.t for g in got] == [s.t for s in sent]
        seqs = [g.seq for g in got]
        assert [(b - a) & 0xFFFF for a, b in zip(seqs, seqs[1:], strict=False)] == [1, 1, 1, 1]
        assert all(g.message.sender == 0 for g in got)
        power = CH.l0_dbm - 10 * CH.path_loss_exponent * np.log10(3.0)  # 3 m, no walls
        assert all(g.rssi_dbm == pytest.approx(power) for g in got)
        np.testing.assert_array_equal(got[-1].message.alpha, sent[-1].alpha)
    again = t.collect(links([[0, 0], [3, 0], [0, 3]]), np.ones(3, bool), np.random.default_rng(0))
    assert again == [[], [], []]


def test_a_multi_hop_command_arrives_intact_at_its_robot_only():
    x = [[0, 0], [9, 0], [18, 0]]
    t, m = carrier(x)
    cmd = CoordinatorCommand(2, 7, np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.full((3, 1), 0.25))
    t.send([Outgoing(0, 2, cmd)], 0.0)
    idle(m, 10)
    inboxes = t.collect(links(x), np.ones(3, bool), np.random.default_rng(0))
    assert inboxes[0] == [] and inboxes[1] == []
    (got,) = inboxes[2]
    cfg = m.config  # two hops: two frames on the air, the first one's acknowledgement between them
    assert got.message.robot == 2 and got.t >= 2 * cfg.frame_time(0) + cfg.ack_time
    assert got.message.waypoint == 7 and np.array_equal(got.message.target, [1.0, 2.0])
    assert m.counters().control_slots[1] >= 1  # the relay forwarded it


def test_the_ideal_side_channel_is_free_and_keeps_the_old_rule():
    p = np.full((3, 3), 0.6)
    np.fill_diagonal(p, 0.0)
    state = links([[0, 0], [3, 0], [0, 3]])
    state = type(state)(p, np.zeros((3, 3)), p, state.snr)
    t = IdealTransport(3, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    heard = unicast = 0
    for r in range(2000):
        msg = NeighbourMessage(0, r, np.zeros(2), np.zeros(1), np.zeros((3, 1)))
        t.send([Outgoing(0, None, msg), Outgoing(1, 2, PositionReport(1, r, np.zeros(2)))], r)
        inbox = t.collect(state, np.ones(3, bool), rng)
        heard += len(inbox[1])
        unicast += sum(isinstance(m.message, PositionReport) for m in inbox[2])
    assert heard / 2000 == pytest.approx(0.6, abs=0.03) and unicast == 2000
