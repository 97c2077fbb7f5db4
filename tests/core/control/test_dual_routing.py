"""Distributed dual routing: per-robot step, convergence to the centralised optimum, integrity."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from commsnav.core.channel import FinkChannel
from commsnav.core.control.dual_routing import (
    DualParams,
    LocalFlows,
    dual_step,
    initial_state,
    integrity_slack,
    link_rates,
    local_flows,
    margin_target,
    network_margins,
    project_capped_simplex,
    receive,
    run_static,
)
from commsnav.core.control.messages import NeighbourMessage, RoutingFields
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.utility_oracle import solve_utility_problem

STRONG = FinkChannel(l0_dbm=-43.0)
THESIS = FinkChannel(l0_dbm=-53.0)
CHAIN = np.array([[0.0, 0.0], [5.0, 0.0], [11.0, 0.0], [17.0, 0.0], [23.0, 0.0]])
FLOW = (Flow(4, 0, 0.5),)


def flows_of(n: int, flows: tuple[Flow, ...]) -> list[LocalFlows]:
    return [local_flows(flows, i) for i in range(n)]


def optimum(rates: np.ndarray, flows: tuple[Flow, ...], p: DualParams,
            active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Problem (10) solved centrally with cvxpy for the same U and V (inactive robots left out)."""
    opt = solve_utility_problem(rates, flows, c=p.c, w=p.w, relay_w=p.relay_w, e_u=p.e_u,
                                margin_utility=p.margin_utility, link_min=p.link_min,
                                active=active)
    return opt.alpha, opt.margin


def lp_slack(rates: np.ndarray, flows: tuple[Flow, ...]) -> float:
    """Centralised feasibility with mean rates: the SOCP at confidence ~0.5 (z ~ 0)."""
    spec = RoutingSpec(rates.shape[0], flows, confidence=0.5001)
    res = RoutingSolver(spec).solve(rates, np.zeros_like(rates))
    return res.slack if res.feasible else -1.0


# --- closed-form pieces -------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=12), st.integers(0, 2**31))
def test_capped_simplex_projection_is_the_euclidean_projection(vals: list[float],
                                                               seed: int) -> None:
    y = np.array(vals)
    x = project_capped_simplex(y)
    assert (x >= 0).all() and x.sum() <= 1 + 1e-12
    # variational inequality: (y - x) . (z - x) <= 0 for every z in the set
    rng = np.random.default_rng(seed)
    z = rng.dirichlet(np.ones(y.size), size=50) * rng.uniform(0, 1, (50, 1))
    assert ((z - x) @ (y - x) <= 1e-10).all()


def test_margin_target_solves_u_prime_equals_lambda() -> None:
    fl = LocalFlows(np.array([0.5]), np.array([0]), np.array([True]))
    p = DualParams()
    for lam in [2.0, 4.0, 9.0]:
        a = margin_target(np.array([lam]), fl, p)[0]
        assert p.w / (a - 0.5 + p.e_u) == pytest.approx(lam)
    assert margin_target(np.array([0.0]), fl, p)[0] == 1.0  # lambda 0: the cap
    assert margin_target(np.array([100.0]), fl, p)[0] == 0.5  # clipped at a_min


# --- the per-robot step -------------------------------------------------------------------


def test_dual_step_is_pure_and_uses_only_the_inbox() -> None:
    fl = local_flows(FLOW, 2)
    s0 = initial_state(5, 1)
    s0 = replace(s0, lam=np.array([1.0]))
    msg = NeighbourMessage(1, 0.0, np.array([5.0, 0.0]), np.array([0.5]), np.zeros((5, 1)))
    before = {k: np.copy(v) for k, v in vars(s0).items() if isinstance(v, np.ndarray)}
    rates = np.array([0.9, 1.0, 0.0, 1.0, 0.8])
    s1, out = dual_step(s0, 2, [msg], rates, fl, DualParams())
    s1b, out_b = dual_step(s0, 2, [msg], rates, fl, DualParams())
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(s0, k), v)
    np.testing.assert_array_equal(out.alpha, out_b.alpha)
    # only robot 1 was heard: no airtime towards the silent robots 0, 3, 4
    assert out.alpha[1, 0] > 0 and out.alpha[[0, 2, 3, 4]].sum() == 0
    assert s1.nb_age[1] == 1 and s1.iteration == 1


def test_destination_keeps_zero_dual_and_never_forwards() -> None:
    run = run_static(STRONG.matrices(CHAIN)[0], flows_of(5, FLOW), DualParams(), 100)
    assert (run.lam[:, 0] == 0).all()
    assert (run.alpha[:, 0] == 0).all()


def test_stale_neighbour_is_used_then_dropped() -> None:
    p = DualParams(max_stale=2)
    fl = local_flows(FLOW, 4)
    msg = NeighbourMessage(3, 0.0, np.array([17.0, 0.0]), np.array([0.1]), np.zeros((5, 1)))
    rates = np.array([0.5, 0.6, 0.8, 1.0, 0.0])
    s = replace(initial_state(5, 1), lam=np.array([2.0]))
    s, out = dual_step(s, 4, [msg], rates, fl, p)
    assert out.alpha[3, 0] > 0
    for _ in range(2):  # message lost twice: the cached lambda is still used
        s, out = dual_step(s, 4, [], rates, fl, p)
        assert out.alpha[3, 0] > 0
    s, out = dual_step(s, 4, [], rates, fl, p)  # third silent round: dropped
    assert out.alpha.sum() == 0


def test_link_rates_from_the_channel_and_cached_positions() -> None:
    s = initial_state(5, 1)
    msgs = [NeighbourMessage(j, 0.0, CHAIN[j], np.zeros(1), np.zeros((5, 1))) for j in (1, 3)]
    s = receive(s, 2, msgs)
    out, inn = link_rates(s, 2, CHAIN[2], STRONG.matrices)
    mean, _ = STRONG.matrices(CHAIN)
    np.testing.assert_allclose(out[[1, 3]], mean[2, [1, 3]])
    np.testing.assert_allclose(inn[[1, 3]], mean[[1, 3], 2])
    assert out[[0, 2, 4]].sum() == 0


def test_messages_round_trip_through_dict_and_float32() -> None:
    fields = RoutingFields(np.array([1.25]), np.array([[0.0], [0.5], [0.25], [0.0], [0.0]]))
    m = NeighbourMessage.from_fields(3, 1.5, np.array([2.0, -1.0]), fields)
    back = NeighbourMessage.from_dict(m.to_dict())
    assert back.sender == 3 and back.t == 1.5
    np.testing.assert_array_equal(back.alpha, m.alpha)
    np.testing.assert_array_equal(back.position.astype(np.float32), m.position)


# --- convergence on static formations -----------------------------------------------------


def test_converges_to_the_centralised_optimum_of_problem_10() -> None:
    """Margins within 0.01 of the optimum after 600 rounds (measured: 343; the old every-node
    utility with c = 0.5 took 8). The routing itself is only claimed within 0.02 (measured
    0.013): with V = -0.01 alpha^2 a 0.01 change of alpha moves the objective by ~1e-6, so the
    rows settle long after the margins."""
    rates, _ = STRONG.matrices(CHAIN)
    p = DualParams()
    a_ref, m_ref = optimum(rates, FLOW, p)
    run = run_static(rates, flows_of(5, FLOW), p, 600)
    np.testing.assert_allclose(run.margin[-1], m_ref, atol=0.01)
    np.testing.assert_allclose(run.alpha[-1], a_ref, atol=0.02)
    # what each robot believes equals eq. 1 computed from everybody's rows
    believed = np.stack([s.margin for s in run.states])
    np.testing.assert_allclose(believed[1:], run.margin[-1][1:], atol=1e-3)


def test_two_flows_converge_to_the_centralised_optimum() -> None:
    """Margins within 0.01 after 600 rounds (measured: 101); alpha is not claimed (above)."""
    pos = np.array([[0.0, 0.0], [5.0, 1.0], [10.0, 0.0], [14.0, 3.0], [12.0, -4.0]])
    flows = (Flow(3, 0, 0.3), Flow(4, 0, 0.3))
    rates, _ = STRONG.matrices(pos)
    p = DualParams()
    _, m_ref = optimum(rates, flows, p)
    run = run_static(rates, flows_of(5, flows), p, 600)
    np.testing.assert_allclose(run.margin[-1], m_ref, atol=0.01)


def settle(run_margin: np.ndarray, m_ref: np.ndarray, on: np.ndarray, tol: float = 0.01) -> int:
    """Rounds until every active robot's margins stay within ``tol`` of the optimum."""
    dm = np.abs(run_margin[:, on] - m_ref[None, on]).reshape(len(run_margin), -1).max(1)
    bad = np.flatnonzero(dm > tol)
    return int(bad[-1] + 1) if bad.size else 0


def test_corridor_chain_reconverges_within_100_rounds_after_links_change() -> None:
    """A relay moves 3 m, another is removed, then returns: the margins re-settle in 37, 85 and
    37 rounds (measured with U at the source only and c = 0.01; 2-13 with the old every-node
    utility and c = 0.5, whose dual is better conditioned); the claim is 100."""
    p = DualParams()
    fl = flows_of(5, FLOW)
    moved = CHAIN.copy()
    moved[2, 0] = 14.0
    on = np.ones(5, dtype=bool)
    off = on.copy()
    off[3] = False
    run = run_static(STRONG.matrices(CHAIN)[0], fl, p, 600)
    states = run.states
    for pos, act in [(moved, on), (moved, off), (moved, on)]:
        rates = STRONG.matrices(pos)[0] * np.outer(act, act)
        _, m_ref = optimum(rates, FLOW, p, act)
        run = run_static(rates, fl, p, 150, states=states, active=act)
        assert settle(run.margin, m_ref, act) <= 100
        states = run.states


def test_scaled_step_beats_the_constant_step() -> None:
    """Cold start on the chain: Jacobi 343 rounds; the paper's constant step 0.1 does not settle
    in 1000 (its stable value shrinks like c / R^2, field notes)."""
    rates, _ = STRONG.matrices(CHAIN)
    fl = flows_of(5, FLOW)
    res = {}
    for name, p in [("const", DualParams(step="constant", eps=0.1)), ("jacobi", DualParams())]:
        _, m_ref = optimum(rates, FLOW, p)
        run = run_static(rates, fl, p, 1000)
        res[name] = settle(run.margin, m_ref, np.ones(5, dtype=bool))
    assert res["jacobi"] * 2 < res["const"]


@st.composite
def chains(draw: st.DrawFn) -> tuple[np.ndarray, FinkChannel]:
    n = draw(st.integers(3, 6))
    gaps = draw(st.lists(st.floats(2.5, 10.0), min_size=n - 1, max_size=n - 1))
    lateral = draw(st.lists(st.floats(-0.8, 0.8), min_size=n, max_size=n))
    x = np.concatenate([[0.0], np.cumsum(gaps)])
    return np.c_[x, lateral], draw(st.sampled_from([THESIS, STRONG]))


# Found by CI: a 6-robot thesis-channel chain with slack 0.152 whose source margin is 0.4983
# after 150 rounds, 0.4994 after 200 and 0.5 after 400: the claim was 150 rounds, it is 200.
SLOW_CHAIN = (np.array([[0.0, 0.0], [3.0, 0.0], [9.0, 0.0], [15.0, 0.0], [22.0, 0.0], [28.0, 0.0]]), THESIS)
# Found with U at the source only and c = 0.01: 3 robots whose relay margin settles in 880 rounds.
SLOW_TRIO = (np.array([[0.0, 0.0], [8.0, 0.0], [11.0, 0.0]]), THESIS)
# ... and 4 robots whose relay margins sit 0.023 short of 0 from round ~100 to ~2400: 2499 rounds.
SLOWEST = (np.array([[0.0, 0.0], [8.0, 0.0], [12.0, 0.0], [18.0, 0.0]]), THESIS)
EXAMPLES = 40 if os.environ.get("COMMSNAV_EXHAUSTIVE") else 3


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much])
@given(chains())
@example(SLOW_CHAIN)
@example(SLOW_TRIO)
@example(SLOWEST)
def test_random_feasible_chains_reach_integrity(case: tuple[np.ndarray, FinkChannel]) -> None:
    """Chains feasible with mean rates by a slack >= 0.15 (centralised check) meet (2) within
    3000 rounds (SLOW_CHAIN above: 543 with the source-only utility and c = 0.01, SLOW_TRIO 880,
    SLOWEST 2499; 200 with the old every-node utility and c = 0.5: with no utility at the relays
    the dual is close to a linear programme's and has very slow modes). COMMSNAV_EXHAUSTIVE=1
    draws 40 chains.
    Tighter chains converge too, but the dual of a formation whose airtime caps all bind is
    badly conditioned (kappa ~ 500 measured), so no round count is claimed for them. The
    examples are derandomized so that CI runs the same chains every time."""
    pos, ch = case
    n = pos.shape[0]
    flows = (Flow(n - 1, 0, 0.5),)
    rates, _ = ch.matrices(pos)
    slack = lp_slack(rates, flows)
    fl = flows_of(n, flows)
    run = run_static(rates, fl, DualParams(), 3000)
    alpha = run.alpha[-1]
    assert alpha.sum(axis=(1, 2)).max() <= 1 + 1e-9  # transmit shares (2)
    assert (alpha >= 0).all()
    margins = network_margins(alpha, rates, np.array([0]))[1:, 0]
    a_min = np.array([f.a_min[0] for f in fl])[1:]
    event("slack >= 0.15" if slack >= 0.15 else "infeasible" if slack < 0 else "tight")
    if slack >= 0.15:
        # relays' constraints are active at the optimum (margin 0, no relay utility): the dual
        # approaches them from either side, so integrity is claimed within 0.01
        assert (margins >= a_min - 0.01).all(), (slack, margins)
        slacks = [integrity_slack(s, i, f)[0] for i, (s, f) in enumerate(zip(run.states, fl,
                                                                              strict=True))]
        assert min(slacks[1:]) >= -0.01
    elif slack < 0:  # infeasible: the robots cannot all believe they are fine
        assert (margins < a_min - 1e-6).any()
        assert run.lam.max() <= DualParams().lam_max


def test_infeasible_formation_keeps_bounded_duals_and_reports_shortfall() -> None:
    pos = CHAIN * 2.0  # 46 m of corridor at L0 = -53 dBm: cannot carry 0.5
    rates, _ = THESIS.matrices(pos)
    assert lp_slack(rates, FLOW) < 0
    p = DualParams(lam_max=50.0)
    fl = flows_of(5, FLOW)
    run = run_static(rates, fl, p, 300)
    assert run.lam.max() <= 50.0
    believed = [integrity_slack(s, i, f)[0] for i, (s, f) in enumerate(zip(run.states, fl,
                                                                              strict=True))]
    assert min(believed) < 0
    assert np.isinf(integrity_slack(run.states[0], 0, fl[0])[0])  # the destination
