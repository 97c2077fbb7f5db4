"""The medium's constants and the reception rule of one frame (docs/channel.md, "The medium").

:func:`frame_decoded` is checked against the rule's statement (the receiver locks onto the
strongest overlapping frame, the SINR counts every overlapping frame as noise) and on
physical layouts of the test channel; the constants against IEEE 802.15.4-2006.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from medium_links import CH, links

from commsnav.core.mission.world_spec import MediumSpec
from commsnav.core.sim import radio
from commsnav.core.sim.radio import MediumConfig, MediumCounters, frame_decoded

snrs = st.floats(1e-3, 1e4, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(snrs, st.lists(snrs, min_size=1, max_size=4), st.floats(0, 1, exclude_max=True), st.floats(-0.3, 0.3))
def test_a_frame_is_decoded_only_if_strongest_with_its_sinr_rate(signal, others, u, fade):
    strongest = all(signal > o for o in others)
    p = float(CH.mean_at_sinr(np.array(signal / (1 + sum(others))))) + fade
    assert frame_decoded(signal, others, u, fade, CH.mean_at_sinr) == (strongest and u < p)


def test_a_near_receiver_captures_the_stronger_frame_only():
    """Radio 2 sits 1 m from sender 0 and 20 m from sender 1: it decodes 0's frame, not 1's."""
    state = links([[0, 0], [21, 0], [1, 0]])
    s0, s1 = state.snr[0, 2], state.snr[1, 2]
    assert frame_decoded(s0, [s1], 1e-6, 0.0, CH.mean_at_sinr)
    assert not frame_decoded(s1, [s0], 1e-6, 0.0, CH.mean_at_sinr)


def test_two_equally_strong_frames_are_both_lost():
    state = links([[0, 0], [10, 0], [5, 0]])
    s = state.snr[0, 2]
    assert s == pytest.approx(state.snr[1, 2])
    assert not frame_decoded(s, [state.snr[1, 2]], 1e-6, 0.0, CH.mean_at_sinr)


def test_a_weaker_overlapping_frame_still_costs_the_stronger_its_sinr():
    """The interferer is noise: a draw between the SINR rate and the alone rate is lost; a
    fade of +0.3 lets a marginal draw through."""
    state = links([[0, 0], [14, 0], [6, 0]])
    sig, other = state.snr[0, 2], state.snr[1, 2]
    p_sinr = float(CH.mean_at_sinr(np.array(sig / (1 + other))))
    p_alone = float(state.success[0, 2])
    assert p_sinr < p_alone - 0.05
    assert not frame_decoded(sig, [other], 0.5 * (p_sinr + p_alone), 0.0, CH.mean_at_sinr)
    assert frame_decoded(sig, [other], 0.9 * p_sinr, 0.0, CH.mean_at_sinr)
    assert not frame_decoded(sig, [other], p_sinr + 0.01, 0.0, CH.mean_at_sinr)
    assert frame_decoded(sig, [other], p_sinr + 0.01, 0.3, CH.mean_at_sinr)


def test_the_mac_constants_are_ieee_802_15_4s_at_2_4_ghz():
    assert radio.SYMBOL == pytest.approx(16e-6)  # 62.5 ksymbol/s
    assert radio.UNIT_BACKOFF == pytest.approx(320e-6)  # aUnitBackoffPeriod, 20 symbols
    assert radio.TURNAROUND == pytest.approx(192e-6)  # aTurnaroundTime, 12 symbols
    assert radio.ACK_WAIT == pytest.approx(864e-6)  # macAckWaitDuration, 54 symbols
    assert (radio.MIN_BE, radio.MAX_BE, radio.MAX_CSMA_BACKOFFS, radio.ACK_BYTES) == (3, 5, 4, 11)


def test_a_frame_holds_the_air_for_its_bytes_at_the_bitrate():
    cfg = MediumConfig.from_spec(MediumSpec(bitrate=250_000.0, frame_overhead=23), -70.0, 50.0)
    assert cfg.slot_time == pytest.approx(0.02)
    assert cfg.frame_time(100) == pytest.approx(123 * 32e-6)  # 3.9 ms
    assert cfg.frame_time(0) == pytest.approx(23 * 32e-6)
    assert cfg.ack_time == pytest.approx(11 * 32e-6)
    slow = MediumConfig.from_spec(MediumSpec(bitrate=10_000.0), -70.0, 50.0)
    assert slow.frame_time(100) == pytest.approx(123 * 8e-4)  # longer than a slot: no cap


def test_the_pipeline_default_follows_its_rule():
    """docs/reproduction.md: one clear hop's mean time per frame is Digi's 73 * 8 / 27.0 kb/s."""
    cfg = MediumConfig.from_spec(MediumSpec(), -70.0, 50.0)
    mean_backoff = (2**radio.MIN_BE - 1) / 2 * radio.UNIT_BACKOFF
    exchange = cfg.vulnerable + cfg.frame_time(73) + radio.TURNAROUND + cfg.ack_time
    per_frame = mean_backoff + exchange + cfg.pipeline
    assert per_frame == pytest.approx(73 * 8 / 27_000, abs=1e-5)


def test_the_medium_section_becomes_the_medium_constants():
    """The CCA threshold in dBm becomes an SNR over the noise floor; times stay seconds."""
    spec = MediumSpec(carrier_sense_dbm=-60.0, vulnerable_time=0.002, mac_retries=5, control_queue=7,
                      max_age=2.5, bitrate=100_000.0, frame_overhead=11, pipeline=0.004, max_payload=80)
    cfg = MediumConfig.from_spec(spec, noise_dbm=-80.0, packet_rate=25.0)
    assert cfg.carrier_sense == pytest.approx(100.0)  # 20 dB over the floor
    assert cfg.vulnerable == pytest.approx(0.002)
    assert (cfg.mac_retries, cfg.control_queue, cfg.max_age, cfg.frame_overhead) == (5, 7, 2.5, 11)
    assert cfg.slot_time == pytest.approx(0.04) and cfg.byte_time == pytest.approx(8e-5)
    assert (cfg.noise_dbm, cfg.pipeline, cfg.data_bytes) == (-80.0, 0.004, 80)
    assert MediumConfig.from_spec(MediumSpec(carrier_sense_dbm=None), -80.0, 25.0).carrier_sense is None


def test_counters_start_at_zero_and_are_reported_per_robot_id():
    zero = MediumCounters.zeros(3)
    for name in MediumCounters.NAMES:
        value = getattr(zero, name)
        assert value.shape == (3,) and value.dtype == np.int64 and not value.any()
    counts = MediumCounters(*(np.arange(3) + 10 * k for k in range(6)))
    table = counts.per_robot(["a", "b", "c"])
    assert table["b"] == {"data_slots": 1, "control_slots": 11, "deferred": 21, "collisions": 31,
                          "control_dropped": 41, "access_failures": 51}
    assert list(table) == ["a", "b", "c"]
