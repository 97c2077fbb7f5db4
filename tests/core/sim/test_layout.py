"""The layout runner (core/sim/layout.py): routes, broadcasters, seeds, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from commsnav.core.channel import FinkChannel
from commsnav.core.sim.layout import Broadcaster, routing, run_layout

CH = FinkChannel(l0_dbm=-45.0)
X = [[0.0, 0.0], [3.0, 0.0], [6.0, 0.0], [3.0, 3.0]]


def test_routes_become_shares_that_follow_them():
    alpha = routing(4, [[0, 1, 2], [3, 1, 2]])
    assert alpha[0, 1, 0] == alpha[3, 1, 1] == 1.0
    assert alpha[1, 2, 0] == alpha[1, 2, 1] == 0.5  # the relay's two flows share it
    assert alpha.sum() == 3.0


def test_broadcasters_send_their_messages_at_their_rate_and_the_others_hear_them():
    casts = [Broadcaster(3, (40,), 10.0), Broadcaster(2, (100, 20), 5.0)]
    r = run_layout(X, CH, [[0, 1, 2]], broadcasters=casts, duration=4.0, seed=3)
    assert r.broadcasts_sent == 4 * 10 + 4 * 5 * 2
    c = r.counters
    # all sent or dropped, but the last message, which may still wait for its release or the air
    assert 40 - 1 <= c.control_slots[3] + c.control_dropped[3] <= 40
    assert 40 - 2 <= c.control_slots[2] + c.control_dropped[2] <= 40
    heard = r.broadcasts_heard[[0, 1]]  # the saturated flow 0 -> 1 -> 2 collides with many of them
    assert (heard <= 80).all() and heard.min() > 0.2 * 80
    assert np.array_equal(r.generated, r.delivered + r.dropped)  # nothing queued for long
    assert r.delivered_fps[0] == pytest.approx(r.delivered[0] / 4.0)


def test_a_seed_fixes_a_run():
    casts = [Broadcaster(3, (40,), 10.0)]
    a, b, c = (run_layout(X, CH, [[0, 1, 2]], broadcasters=casts, duration=2.0, seed=s) for s in (1, 1, 2))
    assert np.array_equal(a.delivered, b.delivered)
    assert np.array_equal(a.counters.deferred, b.counters.deferred)
    assert a.broadcasts_heard.tolist() == b.broadcasts_heard.tolist()
    same = np.array_equal(a.counters.collisions, c.counters.collisions) and a.delivered[0] == c.delivered[0]
    assert not (same and a.broadcasts_heard.tolist() == c.broadcasts_heard.tolist())


@pytest.mark.parametrize("bad", [{"routes": [[0]]}, {"routes": [[0, 1, 0]]}, {"duration": 0.0},
                                 {"loads": [10.0, 5.0]}, {"loads": [-1.0]}])
def test_bad_layouts_are_refused(bad):
    args = {"routes": [[0, 1]], "duration": 1.0} | bad
    with pytest.raises(ValueError):
        run_layout(X, CH, args.pop("routes"), **args)


def test_a_stream_below_capacity_is_delivered_whole_and_conserved():
    # 10 frames/s over one clear hop: far below the hop's ~46 frames/s, so all of it arrives
    r = run_layout(X, CH, [[0, 1]], duration=20.0, loads=[10.0])
    assert 195 <= int(r.generated[0]) <= 201
    assert int(r.delivered[0]) >= int(r.generated[0]) - 2  # at most the frames still in flight
    assert int(r.dropped[0]) == 0
