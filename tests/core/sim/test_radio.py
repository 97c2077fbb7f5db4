"""The medium's constants and the reception rule of one slot (docs/channel.md, "The medium").

``receptions`` is checked against a loop written from the rule's statement (half-duplex, the
receiver locks onto the strongest overlapping frame, the SINR counts every overlapping frame
as noise), on both its two-radio and its general path.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from medium_links import CH, links

from commsnav.core.mission.world_spec import MediumSpec
from commsnav.core.sim.radio import MediumConfig, MediumCounters, receptions


def decoded(rows, start, end, snr, u, fading, success):
    """The rule, one frame and one receiver at a time: what a receiver decodes."""
    out = np.zeros((len(rows), snr.shape[1]), dtype=bool)
    for a, ta in enumerate(rows):
        over = [b for b, tb in enumerate(rows) if b != a and start[ta] < end[tb] and start[tb] < end[ta]]
        for r in range(snr.shape[1]):
            if not u[a, r] < success[ta, r]:  # not even alone
                continue
            if not over:
                out[a, r] = True
                continue
            if any(rows[b] == r for b in over):  # the receiver was sending meanwhile
                continue
            sig = snr[ta, r]
            if not all(sig > snr[rows[b], r] for b in over):  # another frame is as strong
                continue
            sinr = sig / (1.0 + sum(snr[rows[b], r] for b in over))
            out[a, r] = u[a, r] < CH.mean_at_sinr(np.array(sinr)) + fading[ta, r]
    return out


def effective(rows, start, end, state, u):
    """What the medium decodes: the draw alone and what the others leave possible."""
    rows = np.asarray(rows)
    alone = u < state.success[rows]
    return alone & receptions(rows, start, end, state.snr[rows], u, state.fading, CH.mean_at_sinr)


@st.composite
def slots(draw):
    n = draw(st.integers(2, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 30, size=(n, 2))
    fading = rng.normal(0, 0.05, size=(n, n))
    m = draw(st.integers(2, n))
    rows = np.sort(rng.choice(n, size=m, replace=False))
    start = rng.uniform(0, 0.6, size=n) * draw(st.sampled_from([0.0, 1.0]))
    end = start + rng.uniform(0.05, 1.0, size=n)
    u = rng.uniform(size=(m, n))
    return rows, start, end, links(x, fading), u


@settings(max_examples=150, deadline=None)
@given(slots())
def test_receptions_follow_the_half_duplex_capture_and_sinr_rule(case):
    """Guards the vectorised rule (both paths) against any drift from its statement."""
    rows, start, end, state, u = case
    got = effective(rows, start, end, state, u)
    want = decoded(rows, start, end, state.snr, u, state.fading, state.success)
    np.testing.assert_array_equal(got, want)


def test_frames_that_do_not_overlap_in_time_do_not_interfere():
    """Back-to-back frames (one ends as the other starts) are not a collision, two or three of them."""
    state = links([[0, 0], [1, 0], [2, 0], [30, 30]])
    for m in (2, 3):
        rows = np.arange(m)
        start = np.array([0.0, 0.3, 0.6, 0.0])
        end = start + 0.3
        u = np.zeros((m, 4))
        ok = receptions(rows, start, end, state.snr[rows], u + 0.999, state.fading, CH.mean_at_sinr)
        assert ok.all()  # nothing stands in the way of any draw
        assert effective(rows, start, end, state, u)[0, 1]  # the sender at 0 reaches its neighbour


@pytest.mark.parametrize("third", [False, True])
def test_a_near_receiver_captures_the_stronger_frame_and_senders_hear_neither(third):
    """Radio 2 sits 1 m from sender 0 and 20 m from sender 1: it decodes 0's frame only.
    The two senders, on the air together, decode nothing from each other (half-duplex)."""
    x = [[0, 0], [21, 0], [1, 0], [10.5, 40]]
    state = links(x)
    rows = np.array([0, 1, 3]) if third else np.array([0, 1])
    start, end = np.zeros(4), np.ones(4)
    u = np.full((rows.size, 4), 1e-6)
    ok = effective(rows, start, end, state, u)
    assert ok[0, 2] and not ok[1, 2]
    assert not ok[0, 1] and not ok[1, 0]


def test_two_equally_strong_frames_are_both_lost():
    """A receiver midway between two senders locks onto neither (equal power: no capture)."""
    state = links([[0, 0], [10, 0], [5, 0]])
    rows = np.array([0, 1])
    ok = effective(rows, np.zeros(3), np.ones(3), state, np.full((2, 3), 1e-6))
    assert not ok[:, 2].any()


def test_a_weaker_overlapping_frame_still_costs_the_stronger_its_sinr():
    """The interferer is counted as noise: a draw between the SINR rate and the alone rate is lost."""
    x = [[0, 0], [14, 0], [6, 0]]
    state = links(x)
    rows = np.array([0, 1])
    sig = state.snr[0, 2]
    p_sinr = float(CH.mean_at_sinr(np.array(sig / (1 + state.snr[1, 2]))))
    p_alone = float(state.success[0, 2])
    assert p_sinr < p_alone - 0.05
    for u0, heard in ((0.5 * (p_sinr + p_alone), False), (0.9 * p_sinr, True)):
        u = np.full((2, 3), u0)
        assert effective(rows, np.zeros(3), np.ones(3), state, u)[0, 2] == heard
        three = np.array([0, 1, 2])  # the general path, with the receiver silent after the slot
        start, end = np.array([0.0, 0.0, 0.99]), np.array([0.5, 0.5, 1.0])
        assert effective(three, start, end, state, np.full((3, 3), u0))[0, 2] == heard


def test_fast_fading_moves_the_success_of_a_frame_under_interference():
    """The round's fading is added to the SINR rate (a fade of +0.3 lets a marginal draw through)."""
    x = [[0, 0], [14, 0], [6, 0]]
    base = links(x)
    p_sinr = float(CH.mean_at_sinr(np.array(base.snr[0, 2] / (1 + base.snr[1, 2]))))
    u = np.full((2, 3), p_sinr + 0.01)
    rows = np.array([0, 1])
    assert not effective(rows, np.zeros(3), np.ones(3), base, u)[0, 2]
    fade = np.zeros((3, 3))
    fade[0, 2] = 0.3
    assert effective(rows, np.zeros(3), np.ones(3), links(x, fade), u)[0, 2]


def test_a_frame_longer_than_a_slot_holds_the_whole_slot_and_shorter_ones_their_bytes():
    """Airtime: bytes (payload + overhead) at the bitrate, as a share of a slot, capped at 1."""
    spec = MediumSpec(bitrate=250_000.0, frame_overhead=23)
    cfg = MediumConfig.from_spec(spec, noise_dbm=-70.0, packet_rate=50.0)  # a 20 ms slot
    assert cfg.slot_time == pytest.approx(0.02)
    assert cfg.airtime(100) == pytest.approx(123 * 8 / 250_000 / 0.02)  # 3.9 ms of 20 ms
    assert cfg.airtime(0) == pytest.approx(23 * 8 / 250_000 / 0.02)
    assert cfg.airtime(200) > cfg.airtime(100)
    slow = MediumConfig.from_spec(MediumSpec(bitrate=10_000.0), -70.0, 50.0)
    assert slow.airtime(100) == 1.0  # 98 ms on the air: the whole slot, no more


def test_the_medium_section_becomes_the_medium_constants():
    """The CCA threshold in dBm becomes an SNR over the noise floor; vulnerable time a slot share."""
    spec = MediumSpec(carrier_sense_dbm=-60.0, vulnerable_time=0.002, mac_retries=5, control_queue=7,
                      max_age=2.5, bitrate=100_000.0, frame_overhead=11)
    cfg = MediumConfig.from_spec(spec, noise_dbm=-80.0, packet_rate=25.0)
    assert cfg.carrier_sense == pytest.approx(100.0)  # 20 dB over the floor
    assert cfg.vulnerable == pytest.approx(0.05)  # 2 ms of a 40 ms slot
    assert (cfg.mac_retries, cfg.control_queue, cfg.max_age, cfg.frame_overhead) == (5, 7, 2.5, 11)
    assert cfg.slot_time == pytest.approx(0.04) and cfg.byte_time == pytest.approx(8e-5)
    assert cfg.noise_dbm == -80.0
    assert MediumConfig.from_spec(MediumSpec(carrier_sense_dbm=None), -80.0, 25.0).carrier_sense is None


def test_counters_start_at_zero_and_are_reported_per_robot_id():
    zero = MediumCounters.zeros(3)
    for name in MediumCounters.NAMES:
        value = getattr(zero, name)
        assert value.shape == (3,) and value.dtype == np.int64 and not value.any()
    counts = MediumCounters(*(np.arange(3) + 10 * k for k in range(5)))
    table = counts.per_robot(["a", "b", "c"])
    assert table["b"] == {"data_slots": 1, "control_slots": 11, "deferred": 21, "collisions": 31,
                          "control_dropped": 41}
    assert list(table) == ["a", "b", "c"]
