"""Independent checks of a simulated run's ticks (issue 17's end-to-end assertions with teeth).

* :func:`assert_bodies_valid`: no robot's disc ever leaves free space or overlaps another in the
  logged poses (the world's rule, re-checked with the map's own geometry).
* :func:`delivered_and_allowed`: what the routing and the channel allow each flow over a run,
  the max-flow of the graph whose capacities are ``alpha_ij^k * R_ij`` (the shares the routing
  gives times the true mean success of the link) averaged over the run. No network can deliver
  more: every delivered packet crossed every cut once.
* :func:`assert_statistics_match`: the outcome's numbers are those of the ticks.

:func:`checked_run` runs a simulation and applies the first and the last to it; the
simulation tests call it instead of ``simulate`` directly.

The band of delivered against allowed (``IDEAL_BAND``), fixed before it was applied to the
tests: on the ideal network a relay forwards ``min(inflow, alpha p)``, so a routing that
conserves its flows delivers its max-flow; what separates the two is the sliding window's
edge (one 2 s window of a run of about 80 s, 2.5 %) and relay queues filling after a change
of routing. The shared medium only has the upper bound (half-duplex relays and control
airtime take their share).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow

from commsnav.core.metrics import flow_statistics, path_length, rate_unit
from commsnav.core.mission.task import resolve_task
from commsnav.core.mission.team import routing_spec
from commsnav.core.sim.runner import run_to_end, simulate
from commsnav.core.sim.truth import TrueWorld

SCALE = 1_000_000  # maximum_flow needs integer capacities: micro-packets per slot
IDEAL_BAND = (0.9, 1.05)  # delivered / allowed on the ideal network (module docstring)
UPPER = 1.02  # delivered / allowed at most, on any network (noise of the window's mean)


def checked_run(mission, team, seed=0, duration=None, linger=0.0, band=None):
    """Run a simulation and check its ticks; ``band``: also delivered / allowed within it.

    The true world is drawn first from the run's generator, as :func:`simulate` would draw it,
    so a run is draw for draw the one without the checks.
    """
    rng = np.random.default_rng(seed)
    truth = TrueWorld.create(mission, rng)
    ticks = []
    outcome = run_to_end(simulate(mission, team, rng, duration, linger=linger, world=truth), ticks.append)
    assert_bodies_valid(mission, ticks)
    assert_statistics_match(mission, ticks, outcome, resolve_task(mission).robots[0])
    if band is not None and ticks[-1].t > 2 * mission.spec.simulation.window:
        flows = [(f.source, f.destination) for f in routing_spec(mission).flows]
        delivered, allowed = delivered_and_allowed(mission, ticks, truth, flows)
        ratio = delivered / allowed
        assert np.all(ratio >= band[0]) and np.all(ratio <= band[1]), (delivered, allowed)
    return ticks, outcome


def assert_bodies_valid(mission, ticks):
    """Every logged pose: each disc in free space, no two discs overlapping."""
    radius = np.array([r.radius for r in mission.spec.robots])
    need = radius[:, None] + radius[None, :]
    n = len(radius)
    x = np.array([tick.positions for tick in ticks])  # (T, N, 2)
    for i in range(n):
        inside = mission.map.discs_free(x[:, i], radius[i])
        assert inside.all(), (i, x[~inside, i][:3])
    gap = np.linalg.norm(x[:, :, None] - x[:, None], axis=3) + np.eye(n) * 1e9
    assert np.all(gap >= need - 1e-9), gap.min()


def max_flow(capacity, source, destination):
    """Max-flow value of a (N, N) capacity matrix, packets per slot."""
    cap = np.floor(np.asarray(capacity) * SCALE).astype(np.int32)
    np.fill_diagonal(cap, 0)
    return maximum_flow(csr_matrix(cap), source, destination).flow_value / SCALE


def capacities(tick, mean_rates):
    """(N, N, K) airtime shares times link rates at a tick; a failed robot's links carry nothing."""
    works = ~np.asarray(tick.failed, dtype=bool)
    rates = mean_rates * works[:, None] * works[None, :]
    return tick.alpha * rates[:, :, None]


def delivered_and_allowed(mission, ticks, truth, flows):
    """Mean delivered packets per slot and what the routing allowed per flow, after warm-up.

    What is allowed over a run is the max-flow of the time-averaged capacities: every cut of
    the team bounds the packets that cross it over the run by its mean capacity (relay queues
    let packets cross two cuts at different times, so the mean of each round's max-flow would
    not be a bound), and the minimum cut of the averaged graph is the least of these. The
    delivered rate logged at t is over the window before t, so it is compared with the
    capacities of the ticks one window earlier.
    """
    window = mission.spec.simulation.window
    rng = np.random.default_rng(0)  # only for the fading draw, which the mean does not use
    t = np.array([tk.t for tk in ticks])
    early = t <= t[-1] - window
    cap = np.mean([capacities(tk, truth.links(tk.positions, rng).mean)
                   for tk, e in zip(ticks, early, strict=True) if e], axis=0)
    allowed = np.array([max_flow(cap[:, :, k], s, d) for k, (s, d) in enumerate(flows)])
    # a stream cannot deliver more than its source offers: the routing's max-flow capped by the load
    sim = mission.spec.simulation
    loads = [f.load_fps for f in mission.spec.flows]
    offered = np.array([math.inf if x == "saturate" else float(x) / sim.packet_rate for x in loads])
    per_slot = np.array([tk.delivered_fps for tk in ticks]) / sim.packet_rate
    return per_slot[t >= window].mean(axis=0), np.minimum(allowed, offered)


def assert_statistics_match(mission, ticks, outcome, task_robot):
    """The outcome's statistics, collisions, duration and distance are those of the ticks."""
    t = np.array([tk.t for tk in ticks])
    rates = np.array([tk.rates for tk in ticks])
    window = mission.spec.simulation.window
    fps = np.array([tk.delivered_fps for tk in ticks])
    for k, stats in enumerate(outcome.flows):
        assert stats.rate_unit == rate_unit(mission.spec.flows[k].load_fps)
        again = flow_statistics(t, rates[:, k], stats.a_min, window, stats.flow, stats.rate_unit, fps[:, k])
        assert again == stats
    assert outcome.collisions >= ticks[-1].collisions
    assert all(a.collisions <= b.collisions for a, b in zip(ticks, ticks[1:], strict=False))
    assert outcome.duration >= t[-1] and outcome.duration - t[-1] < t[1] - t[0] + 1e-9
    track = np.array([tk.positions[task_robot] for tk in ticks])
    assert outcome.sensing_distance == path_length(track)
