"""The measured delivered rate never exceeds 1, and a packet that arrives twice counts once.

The regression behind it: rates of 1.02 were logged in tests/cli/test_deploy_team.py. Cause:
the destination counted packets by the round they *arrived* in, while a round's slots leave the
source in one burst and a packet's delay varies (the race of two robots' rounds, XBee retries),
so a window of W arrival slots held packets made in more than W source slots. Here a source and
a destination :class:`~commsnav.deploy.traffic.FlowTraffic` exchange packets over an in-memory
link that delays each frame by a varying number of rounds, loses some and loses some
acknowledgements (the frame arrived, the sender is told it failed and sends it again). The
link is the test's harness; the traffic and its rate are the real code.
"""

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.control.auth import Frame
from commsnav.deploy.delivered import DeliveredWindow
from commsnav.deploy.traffic import FlowTraffic
from commsnav.deploy.wire import FLOW, FlowPacket
from commsnav.drivers.radio_link import ControlFrame

RATE, HZ, WINDOW = 50.0, 10.0, 2.0  # slots/s, rounds/s, s (lab-tee's)
LAG = 5  # one round's slots


@dataclass
class DelayedLink:
    """The source's radio: frames reach the destination after 0-3 rounds, some lost, some acks lost."""

    rng: np.random.Generator
    loss: float = 0.1
    ack_loss: float = 0.1
    max_payload: int = 100
    index: int = 0
    round: int = 0
    air: deque = field(default_factory=deque)  # (round it arrives, frame body)
    log: list = field(default_factory=list)  # (round it arrived, seq, slot): the oracle's record

    def send(self, kind, body, dest=None, on_status=None):
        lost = self.rng.random() < self.loss
        ack_lost = self.rng.random() < self.ack_loss
        if not lost:
            self.air.append((self.round + int(self.rng.choice(4, p=[0.6, 0.25, 0.1, 0.05])), body))
        on_status(not lost and not ack_lost)
        return True

    def due(self):
        keep, out = deque(), []
        for arrives, body in self.air:
            if arrives <= self.round:
                out.append(body)
            else:
                keep.append((arrives, body))
        self.air = keep
        return out


def run_link(rounds=400, seed=0, loss=0.1, ack_loss=0.1):
    link = DelayedLink(np.random.default_rng(seed), loss, ack_loss)
    flows = [(0, 1)]
    source = FlowTraffic(0, flows, RATE, WINDOW, link, np.random.default_rng(seed + 1), lag=LAG)
    dest = FlowTraffic(1, flows, RATE, WINDOW, link, np.random.default_rng(seed + 2), lag=LAG)
    to_dest = np.zeros((2, 1))
    to_dest[1, 0] = 1.0  # the source uses every slot for the destination: the rate's ceiling
    logged, arrivals = [], []
    for r in range(1, rounds + 1):
        link.round = r
        t0, t1 = (r - 1) / HZ, r / HZ
        got = 0
        for body in link.due():  # the destination's round: this round's frames, then its slots
            p = FlowPacket.decode(body)
            link.log.append((r, p.seq, round(p.sent_t * RATE)))
            dest.receive(ControlFrame(Frame(FLOW, 0, 0, body), None, t1))
            got += 1
        dest.advance(t0, t1, np.zeros((2, 1)))
        source.advance(t0, t1, to_dest)
        logged.append(float(dest.rate()[0]))
        arrivals.append(got)
    return link, source, dest, np.array(logged), np.array(arrivals)


def test_rate_stays_at_most_one_counts_duplicates_once_and_matches_an_oracle():
    link, source, dest, logged, arrivals = run_link()
    c = dest.counters[0]
    seqs = [seq for _, seq, _ in link.log]
    assert c.duplicates == len(seqs) - len(set(seqs)) > 0  # the lost acks made some
    assert c.received == len(set(seqs))
    assert logged.max() <= 1.0 and logged.max() > 0.6
    # oracle: at round r, the source slots in [start, end) of the packets (each seq's first copy)
    # that arrived by then
    first = {}
    for arrived, seq, slot in link.log:
        first.setdefault(seq, (arrived, slot))
    w = round(WINDOW * RATE)
    for r in range(1, len(logged) + 1):
        end = max(0, round(r / HZ * RATE) - LAG)
        start = max(0, end - w)
        slots = [s for arrived, s in first.values() if arrived <= r and start <= s < end]
        assert len(slots) == len(set(slots))  # one packet per source slot
        expected = len(slots) / (end - start) if end > start else 0.0
        assert logged[r - 1] == expected, r


def test_a_lossless_link_with_varying_delay_reads_at_most_one_where_arrival_counts_read_more():
    _, _, dest, logged, arrivals = run_link(loss=0.0, ack_loss=0.0)
    assert logged.max() <= 1.0 and logged[-200:].min() > 0.9
    # the measure it replaced, arrivals per round over the last W slots, exceeds 1 on this trace
    w, per_round = round(WINDOW * RATE), int(RATE / HZ)
    per_slot = np.repeat(arrivals / per_round, per_round)
    old = [per_slot[max(0, i - w) : i].mean() for i in range(per_round, len(per_slot) + 1, per_round)]
    assert max(old) > 1.0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 1), st.integers(0, 400), st.integers(0, 30)), min_size=1, max_size=200
    ),
    st.integers(1, 120),
    st.integers(0, 10),
)
def test_window_rate_is_a_share_of_distinct_slots(events, window, lag):
    win = DeliveredWindow(window, 2, lag)
    now, added = 0, [set(), set()]
    for flow, slot, step in events:
        now += step
        win.advance(now)
        start, end = win.span()
        new = win.add(flow, slot)
        assert new == (slot >= start and slot not in added[flow])
        if new:
            added[flow].add(slot)
        rate = win.rate()
        assert np.all((0.0 <= rate) & (rate <= 1.0))
        for f in (0, 1):
            inside = {s for s in added[f] if start <= s < end}
            assert win.counts()[f] == len(inside)
