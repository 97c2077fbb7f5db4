"""Link rates learnt from the broadcasts heard (issue 11, item 4): convergence, bounds, gradient."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel
from commsnav.core.control.configs import power_ratio
from commsnav.core.control.learnt_rates import (
    LearningParams,
    estimate,
    learnt_links,
    observe,
    start_counts,
)
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.received import ReceivedMessage

RATE_HZ = 10.0
RULE = LearningParams.from_mission(2.0, RATE_HZ, 1.0)  # docs/reproduction.md: 2 s, prior = memory
SENDER = np.array([1])


def broadcast(seq: int, sender: int = 1, rssi: float | None = None) -> ReceivedMessage:
    msg = NeighbourMessage(sender, 0.0, np.zeros(2), np.zeros(1), np.zeros((3, 1)))
    return ReceivedMessage(msg, seq & 0xFFFF, rssi, 0.0)


def a_link_10_db_weaker_than_its_model() -> tuple[float, float]:
    """The model's reception ratio at 12 m and the world's, whose L0 is 10 dB lower."""
    d, walls = np.array([12.0]), np.zeros(1)
    model, _ = FinkChannel(l0_dbm=-46.0).rate_of(d, walls)
    world, _ = FinkChannel(l0_dbm=-56.0).rate_of(d, walls)
    return float(model[0]), float(world[0])


def run(params: LearningParams, model: float, world: float, rounds: int, seed: int = 0) -> np.ndarray:
    """The estimate after each round of a sender broadcasting once a round over the world's link."""
    rng = np.random.default_rng(seed)
    counts, out = start_counts(3), []
    for seq in range(rounds):
        inbox = [broadcast(seq + 65000)] if rng.random() < world else []  # wraps the u16 counter
        counts = observe(counts, inbox, params)
        out.append(estimate(counts, np.array([model]), SENDER, params)[0])
    return np.array(out)


def test_the_rule_defaults():
    assert RULE.memory == 20.0 and RULE.prior_weight == 20.0 and RULE.forgetting == 0.95


def test_converges_on_a_link_10_db_weaker_than_the_model():
    """Within 3 memories (60 rounds at 10 Hz) the estimate is the world's reception ratio.

    The rule's prior (weight = one memory when the link is first heard) is forgotten like the
    observations, so after 3 memories it weighs 5 %: with it and without it (``rate_prior: 0``)
    the estimate settles on the world's ratio, not on the model's.
    """
    model, world = a_link_10_db_weaker_than_its_model()
    assert model - world > 0.3  # the mismatch matters: 0.81 believed, 0.42 true
    rounds, settle = 400, int(3 * RULE.memory)
    for params, target in (
        (RULE, world),
        (LearningParams(RULE.memory, 0.0), world),
    ):
        est = np.array([run(params, model, world, rounds, seed) for seed in range(20)])
        assert abs(est[:, settle:].mean() - target) < 0.02
        assert abs(est[:, settle].mean() - target) < 0.05  # already there after 3 memories
    first = run(RULE, model, world, 1, seed=3)
    assert abs(first[0] - model) < 0.05  # before it has heard anything worth weighing: the model


def test_with_rssi_the_prior_is_the_model_at_the_measured_power():
    """The world's weaker link shows in the received power: the prior moves to the world."""
    model, world = a_link_10_db_weaker_than_its_model()
    weak = FinkChannel(l0_dbm=-56.0)
    rssi = float(weak.received_dbm(np.array([12.0]), np.zeros(1))[0])
    params = LearningParams.from_mission(2.0, RATE_HZ, 1.0, power_ratio(FinkChannel(l0_dbm=-46.0)))
    counts = observe(start_counts(3), [broadcast(0, rssi=rssi)], params)
    est = estimate(counts, np.array([model]), SENDER, params)[0]
    assert abs(est - world) < 0.05 and model - est > 0.3  # at once, where the counts need memories
    silent = observe(counts, [broadcast(1)], params)  # a message without RSSI keeps the last one
    assert silent.power_prior[1] == counts.power_prior[1]
    without = observe(start_counts(3), [broadcast(0, rssi=rssi)], RULE)  # rssi_prior off
    assert np.isnan(without.power_prior[1])


def test_missed_broadcasts_are_counted_from_the_gaps():
    counts = observe(start_counts(3), [broadcast(10)], RULE)
    counts = observe(counts, [broadcast(14)], RULE)  # 11, 12, 13 missed
    lam = RULE.forgetting
    np.testing.assert_allclose(counts.heard[1], lam**4 + 1.0)
    np.testing.assert_allclose(counts.missed[1], lam * (1.0 + lam + lam**2))
    again = observe(counts, [broadcast(14), broadcast(12)], RULE)  # a duplicate and a late one
    np.testing.assert_array_equal(again.heard, counts.heard)
    restarted = observe(counts, [broadcast(14 + 1000)], RULE)  # far beyond the memory
    assert restarted.heard[1] == 1.0 and restarted.missed[1] == 0.0


def test_the_gradient_keeps_the_model_direction_scaled_by_the_estimate():
    counts = observe(start_counts(3), [broadcast(0)], RULE)
    counts = observe(counts, [broadcast(5)], RULE)
    r = np.array([0.8])
    g = np.array([[0.1, -0.2]])
    est, est_in, g_out, g_in = learnt_links(counts, SENDER, (r, r, g, g), RULE)
    assert est[0] < 0.8 and est_in[0] == est[0]
    np.testing.assert_allclose(g_out, g * est[0] / 0.8)
    np.testing.assert_allclose(g_in, g_out)


power = st.one_of(st.none(), st.floats(-150.0, 30.0))
seqs = st.lists(st.lists(st.tuples(st.integers(0, 0xFFFF), power), max_size=4), max_size=40)


@settings(max_examples=200, deadline=None)
@given(seqs, st.floats(0.0, 1.0), st.floats(0.1, 600.0), st.floats(0.0, 100.0), st.floats(0.1, 100.0),
       st.booleans())
def test_the_estimate_never_leaves_0_1(rounds, model, memory_s, prior, rate_hz, rssi):
    ratio = power_ratio(FinkChannel()) if rssi else None
    params = LearningParams.from_mission(memory_s, rate_hz, prior, ratio)
    counts = start_counts(3)
    for batch in rounds:
        counts = observe(counts, [broadcast(s, rssi=p) for s, p in batch], params)
        est = estimate(counts, np.array([model]), SENDER, params)
        assert 0.0 <= est[0] <= 1.0
        assert counts.heard[1] >= 0.0 and counts.missed[1] >= 0.0
        assert counts.heard[1] + counts.missed[1] <= params.memory + 1e-9 * params.memory


def test_silence_after_a_first_message_numbered_zero_counts_as_missed():
    """A sender heard once (sequence number 0) and then silent loses its rate round by round."""
    counts = observe(start_counts(3), [broadcast(0)], RULE)
    estimates = []
    for _ in range(10):
        counts = observe(counts, [], RULE)
        estimates.append(estimate(counts, np.array([0.9]), SENDER, RULE)[0])
    assert all(b < a for a, b in zip(estimates, estimates[1:], strict=False))
    assert estimates[-1] < 0.8
