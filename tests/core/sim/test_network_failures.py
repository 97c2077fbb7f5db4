"""Failed robots and routing loops in both packet networks (issue 17).

The same cases run on the ideal network (core/sim/network.py) and the shared medium
(core/sim/medium.py): a failed relay or destination stops delivery, what the failed robot held
is counted as lost, a failed robot neither sends nor receives, a packet routed back to its own
source is dropped there (not queued at the source), and every packet is accounted for.
The layout is a 5 m chain 0 - 1 - 2 on the medium tests' physical channel (links ~1).
In the shared medium alpha routes but does not ration a relay's airtime (a relay forwards
what it holds), so a relay's queue builds up when its out-link is worse than its in-link.
"""

from __future__ import annotations

import numpy as np
import pytest
from medium_links import CH, SLOT, config, dbm_at, links

from commsnav.core.sim.medium import SharedMedium
from commsnav.core.sim.network import PacketNetwork
from commsnav.core.sim.radio import MediumCounters

X = [[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]
SOURCE, RELAY, DEST = 0, 1, 2


class Net:
    """One interface over both networks: ``advance(alpha, alive, slots)``."""

    def __init__(self, kind, seed=0, relay_fade=0.0):
        self.kind = kind
        rng = np.random.default_rng(seed)
        fade = np.zeros((3, 3))
        fade[RELAY, DEST] = relay_fade
        state = links(X, fade)
        if kind == "ideal":
            self.net: PacketNetwork | SharedMedium = PacketNetwork(3, [(SOURCE, DEST)], 200, rng)
            self._p = state.success
        else:
            self.net = SharedMedium(3, [(SOURCE, DEST)], 200, config(dbm_at(30.0)), rng, CH.mean_at_sinr,
                                    lambda *a: None)
            self.net.set_links(state)
        self.now = 0.0

    def advance(self, alpha, alive, slots, per_call=3):
        alive = np.asarray(alive, dtype=bool)
        got = 0
        for s in range(0, slots, per_call):
            n = min(per_call, slots - s)
            if self.kind == "ideal":
                got += int(self.net.advance(alpha, self._p, alive, n)[0])
            else:
                got += int(self.net.advance(alpha, alive, n, self.now)[0])
            self.now += n * SLOT
        return got

    def accounted(self):
        nw = self.net
        return int(nw.delivered[0] + nw.queues[:, 0].sum() + nw.dropped[:, 0].sum() + nw.lost[:, 0].sum())


def chain(up, down):
    alpha = np.zeros((3, 3, 1))
    alpha[SOURCE, RELAY, 0], alpha[RELAY, DEST, 0] = up, down
    return alpha


ALL = [True, True, True]
KINDS = ["ideal", "shared"]


@pytest.mark.parametrize("kind", KINDS)
def test_a_failed_relay_stops_delivery_and_its_queue_is_lost(kind):
    net = Net(kind, relay_fade=-0.7)  # the shared medium: the relay's out-link succeeds 0.3
    alpha = chain(0.8, 0.2)  # more comes in than goes out: the relay's queue builds up
    assert net.advance(alpha, ALL, 1500) > 50
    queued = int(net.net.queues[RELAY, 0])
    generated = int(net.net.generated[0])
    assert queued > 20
    assert net.advance(alpha, [True, False, True], 1500) == 0
    nw = net.net
    assert nw.lost[RELAY, 0] == queued and nw.queues[RELAY, 0] == 0  # lost once, and it takes nothing in
    assert nw.generated[0] == generated  # the source's packets do not reach a dead relay
    assert nw.generated[0] == net.accounted()
    assert net.advance(alpha, ALL, 1500) > 50  # back up: delivery resumes
    assert nw.lost[RELAY, 0] == queued


@pytest.mark.parametrize("kind", KINDS)
def test_a_failed_destination_receives_nothing(kind):
    net = Net(kind, seed=1)
    alpha = chain(0.5, 0.5)
    assert net.advance(alpha, ALL, 1000) > 50
    delivered = int(net.net.delivered[0])
    assert net.advance(alpha, [True, True, False], 1500) == 0
    assert net.net.delivered[0] == delivered and net.net.lost[DEST, 0] == 0  # it held nothing
    assert net.net.generated[0] == net.accounted()
    assert net.advance(alpha, ALL, 1000) > 50


@pytest.mark.parametrize("kind", KINDS)
def test_a_failed_source_sends_nothing(kind):
    net = Net(kind, seed=2)
    assert net.advance(chain(0.5, 0.5), [False, True, True], 1000) == 0
    assert net.net.generated[0] == 0 and net.accounted() == 0


@pytest.mark.parametrize("kind", KINDS)
def test_a_packet_routed_back_to_its_source_is_dropped_there(kind):
    net = Net(kind, seed=3)
    alpha = np.zeros((3, 3, 1))
    alpha[SOURCE, RELAY, 0] = 0.5
    alpha[RELAY, SOURCE, 0] = 0.5  # the relay hands the flow back to its source
    assert net.advance(alpha, ALL, 3000) == 0
    nw = net.net
    assert nw.queues[SOURCE, 0] == 0  # a source keeps no queue of its own flow
    assert nw.dropped[SOURCE, 0] > 300  # every packet the relay returned, dropped at the source
    assert nw.generated[0] == net.accounted()


def test_the_medium_is_determined_by_its_seed():
    """Six radios without carrier sense, random routing and failures: the same seed gives the
    same run draw for draw, another seed another run."""
    x = [[0.0, 0.0], [4.0, 0.0], [8.0, 0.0], [0.0, 4.0], [4.0, 4.0], [8.0, 4.0]]
    flows = [(0, 5), (3, 2)]
    plan = np.random.default_rng(7)
    calls = []
    for _ in range(300):
        alpha = plan.uniform(0, 1, (6, 6, 2)) * (plan.uniform(size=(6, 6, 2)) < 0.4)
        alpha /= np.maximum(alpha.reshape(6, -1).sum(1), 1.0)[:, None, None]
        calls.append((alpha, plan.uniform(size=6) < 0.9))

    def run(seed):
        m = SharedMedium(6, flows, 4, config(None, retries=2), np.random.default_rng(seed), CH.mean_at_sinr,
                         lambda *a: None)
        m.set_links(links(x))
        for i, (alpha, alive) in enumerate(calls):
            m.advance(alpha, alive, 3, 3 * i * SLOT)
        return m

    a, b, c = run(11), run(11), run(12)
    for name in ("generated", "delivered", "queues", "dropped", "lost"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in MediumCounters.NAMES:
        assert np.array_equal(getattr(a.counters(), name), getattr(b.counters(), name)), name
    assert a.dropped[0, 0] + a.dropped[3, 1] > 0  # packets did come back to their sources
    assert a.delivered.sum() > 0 and a.lost.sum() > 0
    assert not np.array_equal(a.counters().collisions, c.counters().collisions)
