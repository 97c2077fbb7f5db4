"""Circulation cancelling: margins never drop, variances never grow, routes come out acyclic.

Checked three ways: on routings with planted cycles (any alpha, not only SOCP optima), on
SOCP solutions of random formations against the raw solver output and the cvxpy statement
(:func:`oracle.violation`), and on the dense start formation of levine-corner, whose raw
solution sends data round between the support robots.
"""

from __future__ import annotations

import numpy as np
import pytest
from cycles import cyclic_flows
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from routing_cases import formations

from commsnav.core.channel import FinkChannel
from commsnav.core.mission.loader import load_mission
from commsnav.core.mission.team import routing_spec
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.checks import margins
from commsnav.core.routing.circulation import cancel_circulations
from commsnav.core.routing.oracle import violation

FINK = FinkChannel(variance="saturating")


def assert_no_worse(spec: RoutingSpec, before: np.ndarray, after: np.ndarray, mean: np.ndarray,
                    var: np.ndarray) -> None:
    """The module's claims, recomputed from the formulas of eq. 1, 2 and 5."""
    a0, sd0 = margins(spec, before, mean, var)
    a1, sd1 = margins(spec, after, mean, var)
    assert np.allclose(a1, a0, rtol=0.0, atol=1e-12)  # every margin, every node and flow
    assert (sd1 <= sd0 + 1e-15).all()  # every variance
    assert (after >= 0.0).all() and (after <= before).all()  # each alpha only decreases
    assert (after.sum(axis=(1, 2)) <= before.sum(axis=(1, 2)) + 1e-15).all()  # eq. 2 share
    assert (after.sum(axis=(0, 2)) <= before.sum(axis=(0, 2)) + 1e-15).all()  # receive share
    assert cyclic_flows(after, mean) == []


def test_two_node_cycle_keeps_only_the_net_flow() -> None:
    # flow 0 -> 2 with r1 -> r2 and r2 -> r1 carrying 0.54 and 0.27 of rate
    mean = np.array([[0.0, 0.8, 0.2], [0.8, 0.0, 0.9], [0.2, 0.9, 0.0]])
    var = np.full((3, 3), 0.01)
    np.fill_diagonal(var, 0.0)
    alpha = np.zeros((3, 3, 1))
    alpha[0, 1, 0], alpha[1, 2, 0], alpha[2, 1, 0] = 0.5, 0.6, 0.3
    out = cancel_circulations(alpha, mean)
    expected = np.zeros((3, 3))
    expected[0, 1], expected[1, 2] = 0.5, 0.3  # (0.54 - 0.27) / 0.9 = 0.3 on r1 -> r2
    assert out[:, :, 0] == pytest.approx(expected, abs=1e-15)
    assert out[2, 1, 0] == 0.0  # the cancelled link is exactly 0
    spec = RoutingSpec(3, (Flow(0, 2, 0.1),), 0.9)
    assert_no_worse(spec, alpha, out, mean, var)
    _, sd0 = margins(spec, alpha, mean, var)
    _, sd1 = margins(spec, out, mean, var)
    assert sd1[1, 0] < sd0[1, 0]  # r1's variance strictly drops
    assert alpha[2, 1, 0] == 0.3  # the input is not modified


def test_zero_rate_links_drop_and_negative_rates_are_left_alone() -> None:
    mean = np.array([[0.0, 0.5, 0.0], [0.5, 0.0, -0.1], [0.0, 0.3, 0.0]])
    alpha = np.zeros((3, 3, 1))
    alpha[0, 2, 0], alpha[1, 2, 0], alpha[2, 1, 0] = 0.4, 0.2, 0.2
    out = cancel_circulations(alpha, mean)
    assert out[0, 2, 0] == 0.0  # no expected rate: no data, airtime dropped
    assert out[1, 2, 0] == 0.2 and out[2, 1, 0] == 0.2  # R < 0: not a cycle, untouched


@st.composite
def planted(draw: st.DrawFn) -> tuple[RoutingSpec, np.ndarray, np.ndarray, np.ndarray]:
    """A random routing (not an optimum) with cycles planted on top of a random base."""
    n = draw(st.integers(2, 7))
    kk = draw(st.integers(1, 3))
    unit = st.floats(0.0, 1.0)
    mean = np.array(draw(st.lists(st.sampled_from([0.0, 0.05, 1.0]) | unit,
                                  min_size=n * n, max_size=n * n))).reshape(n, n)
    var = np.array(draw(st.lists(st.floats(0.0, 0.05), min_size=n * n,
                                 max_size=n * n))).reshape(n, n)
    np.fill_diagonal(mean, 0.0)
    np.fill_diagonal(var, 0.0)
    dense = draw(st.floats(0.0, 1.0))
    base = np.array(draw(st.lists(unit, min_size=n * n * kk, max_size=n * n * kk))
                    ).reshape(n, n, kk)
    mask = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n * n * kk,
                                  max_size=n * n * kk))).reshape(n, n, kk) < dense
    alpha = np.where(mask, base * 0.3, 0.0)
    for _ in range(draw(st.integers(0, 4))):  # plant a cycle: a random closed walk
        k = draw(st.integers(0, kk - 1))
        nodes = draw(st.lists(st.integers(0, n - 1), min_size=2, max_size=n, unique=True))
        amount = draw(st.floats(1e-9, 0.2))
        for a, b in zip(nodes, nodes[1:] + nodes[:1], strict=True):
            alpha[a, b, k] += amount
    for k in range(kk):
        np.fill_diagonal(alpha[:, :, k], 0.0)
    flows = tuple(Flow(0, 1, 0.1) for _ in range(kk))  # margins() only needs the destinations
    return RoutingSpec(n, flows, 0.9), alpha, mean, var


@settings(max_examples=150, deadline=None)
@given(planted())
def test_planted_cycles_are_cancelled_and_nothing_gets_worse(
        case: tuple[RoutingSpec, np.ndarray, np.ndarray, np.ndarray]) -> None:
    spec, alpha, mean, var = case
    out = cancel_circulations(alpha, mean)
    assert_no_worse(spec, alpha, out, mean, var)
    assert np.array_equal(cancel_circulations(out, mean), out)  # idempotent once acyclic
    for k in cyclic_flows(alpha, mean):
        assert (out[:, :, k] < alpha[:, :, k]).any()  # a cyclic flow really changed


@settings(max_examples=40, deadline=None)
@given(formations(width=20.0, depth=8.0))
def test_solved_formations_keep_their_margins_and_the_oracle_accepts_them(
        case: tuple[RoutingSpec, np.ndarray]) -> None:
    spec, pos = case
    mean, var = FINK.matrices(pos)
    raw = RoutingSolver(spec, cancel_cycles=False).solve(mean, var)
    clean = RoutingSolver(spec).solve(mean, var)
    assume(raw.status.solved and clean.status.solved)
    assert clean.slack == raw.slack and clean.binding == raw.binding
    assert np.array_equal(clean.alpha, cancel_circulations(raw.alpha, mean))  # the hook
    assert_no_worse(spec, raw.alpha, clean.alpha, mean, var)
    assert np.allclose(clean.margin_mean, raw.margin_mean, rtol=0.0, atol=1e-12)
    assert (clean.margin_std <= raw.margin_std + 1e-15).all()
    # the literal cvxpy statement accepts the cleaned routing with the same s
    before = violation(spec, mean, var, raw.alpha, raw.slack)
    after = violation(spec, mean, var, clean.alpha, clean.slack)
    assert after <= max(before, 0.0) + 1e-9, (before, after)
    assert after <= 1e-6


def test_dense_start_formation_loses_its_circulation() -> None:
    mission = load_mission("levine-corner")
    spec = routing_spec(mission)
    mean, var = mission.channel().matrices(mission.starts)
    raw = RoutingSolver(spec, cancel_cycles=False).solve(mean, var)
    clean = RoutingSolver(spec).solve(mean, var)
    assert cyclic_flows(raw.alpha, mean) == [0]  # the raw optimum sends data round
    ids = list(mission.ids)
    s1, s2 = ids.index("support1"), ids.index("support2")
    assert raw.alpha[s1, s2, 0] > 0.1 and raw.alpha[s2, s1, 0] > 0.1  # both ways, visibly
    assert cyclic_flows(clean.alpha, mean) == []
    assert min(clean.alpha[s1, s2, 0], clean.alpha[s2, s1, 0]) == 0.0
    assert_no_worse(spec, raw.alpha, clean.alpha, mean, var)
    assert violation(spec, mean, var, clean.alpha, clean.slack) <= 1e-6
