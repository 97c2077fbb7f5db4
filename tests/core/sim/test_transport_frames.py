"""What a robot's transport accepts from the air, the free side channel's rules, and the wiring.

Frames are made by the real codec and fed to :meth:`MediumTransport.on_frame` (the medium's
delivery callback); the side channel is driven with chosen link states.
"""

from __future__ import annotations

import numpy as np
import pytest
from medium_links import CH, config, links

from commsnav.core.control.codec import CHUNK_HEADER, VERSION, chunk_body, encode_body, team_tag
from commsnav.core.control.messages import CoordinatorCommand, NeighbourMessage, Outgoing, PositionReport
from commsnav.core.mission.loader import load_mission
from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.network import PacketNetwork
from commsnav.core.sim.transport import IdealMedium, IdealTransport, MediumTransport, build_network
from commsnav.core.sim.truth import TrueWorld
from helpers import with_world

TEAM = 0xBEEF
N = 3


def receiver(max_payload=40):
    """A transport of a three-robot team (no medium needed: frames are fed to its callback)."""
    return MediumTransport(N, 1, TEAM, max_payload, 1.0, np.random.default_rng(0))


def frames(body, sender=0, seq=5, team=TEAM, max_payload=40):
    return chunk_body(encode_body(body), sender, seq, team, max_payload)


def reheader(frame, **fields):
    """The frame with some of its header fields replaced."""
    names = ("version", "sender", "team", "seq", "index", "count")
    values = dict(zip(names, CHUNK_HEADER.unpack_from(frame), strict=True))
    values.update(fields)
    return CHUNK_HEADER.pack(*(values[k] for k in names)) + frame[CHUNK_HEADER.size:]


def inbox(t, robot=1):
    return t.collect(links([[0, 0], [3, 0], [0, 3]]), np.ones(N, bool), np.random.default_rng(0))[robot]


REPORT = PositionReport(0, 0.5, np.array([1.0, 2.0]))
COMMAND = CoordinatorCommand(1, 4, np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.full((N, 1), 0.25))


def test_a_message_of_several_frames_arrives_once_all_its_frames_did():
    """Guards the reassembly of multi-frame messages (a chunk must not be decoded as a message)."""
    t = receiver()
    parts = frames(COMMAND)
    assert len(parts) > 1
    for k, frame in enumerate(parts):
        assert inbox(t) == []  # nothing before the last frame
        t.on_frame(1, frame, -50.0 - k, 0.1 * k)
    (got,) = inbox(t)
    assert got.message.waypoint == 4 and np.array_equal(got.message.alpha, COMMAND.alpha)
    assert got.seq == 5 and got.rssi_dbm == -50.0 - (len(parts) - 1) and got.t == pytest.approx(0.1 * k)
    assert t.undecodable == 0


@pytest.mark.parametrize("field", [dict(team=0x0001), dict(team=0xFFFF), dict(version=VERSION - 1),
                                   dict(version=VERSION + 1), dict(count=0)])
def test_a_foreign_or_malformed_one_frame_message_is_not_delivered(field):
    """Robots of another mission (a smaller or larger team tag), another codec version, or a
    header that claims no frames: the frame is dropped, as the radio's reassembler drops it."""
    t = receiver()
    (frame,) = frames(REPORT)
    t.on_frame(1, frame, -50.0, 0.0)
    assert len(inbox(t)) == 1  # the genuine frame is delivered
    t.on_frame(1, reheader(frame, seq=6, **field), -50.0, 0.1)
    assert inbox(t) == []


def test_one_frame_messages_arrive_in_any_order():
    """A one-frame message is complete on arrival: one far behind the sender's newest (a report
    relayed over a longer path) still arrives, where a reassembler's window would drop it."""
    t = receiver()
    for seq in (30, 31, 32, 3):
        (frame,) = frames(REPORT, seq=seq)
        t.on_frame(2, frame, -50.0, 0.0)
    assert [g.seq for g in inbox(t, robot=2)] == [30, 31, 32, 3]


def test_an_undecodable_message_is_counted_and_not_delivered():
    t = receiver()
    (good,) = frames(REPORT)
    t.on_frame(1, good, -50.0, 0.0)
    assert t.undecodable == 0
    garbage = CHUNK_HEADER.pack(VERSION, 0, TEAM, 9, 0, 1) + b"\xff\x00\x01"
    t.on_frame(1, garbage, -50.0, 0.0)
    t.on_frame(2, garbage, -50.0, 0.0)
    assert t.undecodable == 2
    assert len(inbox(t)) == 1


def side_channel_state():
    p = np.full((N, N), 1.0)
    np.fill_diagonal(p, 0.0)
    state = links([[0, 0], [3, 0], [0, 4]])
    return type(state)(p, np.zeros((N, N)), p, state.snr)


def test_the_side_channel_reports_the_received_power_and_the_round():
    """RSSI is the channel's received power (noise floor + SNR in dB); the time is 0 (the round)."""
    t = IdealTransport(N, np.random.default_rng(0))  # the default noise floor: the test channel's
    msg = NeighbourMessage(0, 0.0, np.zeros(2), np.zeros(1), np.zeros((N, 1)))
    t.send([Outgoing(0, None, msg)], 0.0)
    got = t.collect(side_channel_state(), np.ones(N, bool), np.random.default_rng(1))
    for j, d in ((1, 3.0), (2, 4.0)):
        (m,) = got[j]
        assert m.rssi_dbm == pytest.approx(CH.l0_dbm - 10 * CH.path_loss_exponent * np.log10(d))
        assert m.t == 0.0
    assert got[0] == []  # a robot does not hear itself


def test_the_side_channel_carries_nothing_from_or_to_a_failed_robot():
    t = IdealTransport(N, np.random.default_rng(0), noise_dbm=CH.noise_dbm)
    alive = np.array([True, False, True])
    msg = NeighbourMessage(1, 0.0, np.zeros(2), np.zeros(1), np.zeros((N, 1)))
    t.send([Outgoing(1, None, msg), Outgoing(0, 1, REPORT), Outgoing(0, 2, REPORT)], 0.0)
    got = t.collect(side_channel_state(), alive, np.random.default_rng(1))
    assert got[0] == [] and got[1] == []
    assert len(got[2]) == 1 and isinstance(got[2][0].message, PositionReport)
    assert t.collect(side_channel_state(), alive, np.random.default_rng(1)) == [[], [], []]


def test_medium_messages_reach_the_radio_at_random_times_within_their_round():
    """The robots' loops are not synchronised: with a 0.2 s round a message waits up to a round
    before its radio sends it; with no round time it goes at once."""
    delays = {}
    for round_time in (0.2, 0.0):
        t = MediumTransport(2, 1, TEAM, 100, 1.0, np.random.default_rng(3), round_time)
        m = SharedMedium(2, [(0, 1)], 200, config(), np.random.default_rng(4), CH.mean_at_sinr, t.on_frame)
        m.set_links(links([[0, 0], [2, 0]]))
        t.medium = m
        waits = []
        for r in range(30):
            t.send([Outgoing(0, None, REPORT)], 0.25 * r)
            for s in range(12):  # 12 slots of 20 ms = 0.24 s
                m.advance(np.zeros((2, 2, 1)), np.ones(2, bool), 1, 0.25 * r + 0.02 * s)
            (got,) = t.collect(links([[0, 0], [2, 0]]), np.ones(2, bool), np.random.default_rng(0))[1]
            waits.append(got.t - 0.25 * r)
        delays[round_time] = np.array(waits)
    assert delays[0.0].max() <= 0.02 + 1e-9
    assert delays[0.2].max() > 0.12 and delays[0.2].min() < 0.08 and delays[0.2].max() <= 0.22
    # spread over the whole round, none sent before it: a negative delay would send at once
    assert np.mean(delays[0.2] <= 0.02 + 1e-9) < 1 / 3 and 0.07 < delays[0.2].mean() < 0.15


def test_the_simulation_section_chooses_the_network_and_the_transport():
    mission = load_mission("lab-tee")
    rng = np.random.default_rng(0)
    world = TrueWorld.create(mission, rng)
    medium, transport = build_network(with_world(mission, medium="ideal"), world, rng)
    assert isinstance(medium, IdealMedium) and isinstance(medium.network, PacketNetwork)
    assert isinstance(transport, IdealTransport) and transport.noise_dbm == world.channel.noise_dbm
    medium, transport = build_network(with_world(mission, ideal_control=True), world, rng)
    assert isinstance(medium, SharedMedium) and isinstance(transport, IdealTransport)
    medium, transport = build_network(mission, world, rng)
    assert isinstance(medium, SharedMedium) and isinstance(transport, MediumTransport)
    assert transport.medium is medium
    assert transport.round_time == pytest.approx(1.0 / mission.spec.controller.rate_hz)
    assert transport.team == team_tag(mission.digest)  # the mission's radios' tag


def test_the_ideal_network_needs_links_and_counts_nothing_per_robot():
    medium = IdealMedium(PacketNetwork(2, [(0, 1)], 10, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="set_links"):
        medium.advance(np.zeros((2, 2, 1)), np.ones(2, bool), 1, 0.0)
    medium.set_links(links([[0, 0], [1, 0]]))
    alpha = np.zeros((2, 2, 1))
    alpha[0, 1, 0] = 1.0
    assert medium.advance(alpha, np.ones(2, bool), 50, 0.0)[0] > 40  # a 1 m link delivers
    assert not any(getattr(medium.counters(), name).any() for name in medium.counters().NAMES)
    assert medium.record() == {"model": "ideal"}


def test_the_side_channel_delivers_every_robots_broadcast_to_every_other_robot_once():
    """Also to robots with a lower index than the sender (a sender-index comparison in place of
    ``j != i`` once passed every test, all of which sent from robot 0), and each with the
    sender's own sequence number, one apart between its consecutive messages."""
    t = IdealTransport(N, np.random.default_rng(5))
    for rnd in range(2):
        t.send([Outgoing(i, None, NeighbourMessage(i, 0.0, np.zeros(2), np.zeros(1), np.zeros((N, 1))))
                for i in range(N)], float(rnd))
        got = t.collect(side_channel_state(), np.ones(N, bool), np.random.default_rng(rnd))
        for j in range(N):
            senders = sorted(m.message.sender for m in got[j])
            assert senders == [i for i in range(N) if i != j]
        seqs = {m.message.sender: m.seq for inbox in got for m in inbox}
        if rnd == 0:
            first = seqs
        else:
            assert all(seqs[i] == (first[i] + 1) & 0xFFFF for i in seqs)


def test_sequence_numbers_are_u16_and_wrap_from_65535_to_0():
    """As the radio's counter: consecutive modulo 2^16, every value once per 65536 messages."""
    t = IdealTransport(1, np.random.default_rng(9))
    seqs = [t._seq.take(0) for _ in range(0x10000 + 1)]
    assert all(0 <= s <= 0xFFFF for s in seqs)
    assert all(b == (a + 1) % 0x10000 for a, b in zip(seqs, seqs[1:], strict=False))
    assert len(set(seqs[:-1])) == 0x10000 and seqs[-1] == seqs[0]
