"""The hybrid's routing objective (eq. 10): U at each flow's source only, relays kept >= 0.

Static formations: the levine-corner plan's waypoints (seed 0, rounded to cm) with the
mission's own channel (Levine walls, L0 pinned at -46 dBm). Oracles: the expected-value SOCP (the
robust routing with no variance term, core/routing/solver.py) for one flow, and problem (10)
solved centrally with cvxpy (core/routing/utility_oracle.py) for several.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from commsnav.core.control.dual_routing import DualParams, local_flows, network_margins, run_static
from commsnav.core.mission.loader import load_mission
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.utility_oracle import solve_utility_problem

# the mission's channel at the L0 these formations were planned with (-46 dBm; the mission's
# rule later moved it to -45 dBm, where cvxpy calls waypoint 12's two-flow optimum inaccurate)
CHANNEL = load_mission("levine-corner", {"channel.l0_dbm": -46.0}).channel()
# waypoints 12, 24, 30 and 33 of `commsnav plan levine-corner --seed 0` before the waypoint-times
# change of issue 11 (34 waypoints then): real formations of the mission, fixed here
PLAN = {
    12: [[0.8, 1.0], [6.28, 0.77], [8.08, 1.42], [11.37, 0.78], [15.2, 1.3]],
    24: [[0.8, 1.0], [10.64, 0.94], [13.68, 1.43], [19.48, 0.97], [23.51, 4.17]],
    30: [[0.8, 1.0], [13.03, 1.06], [15.72, 1.57], [23.04, 1.22], [23.73, 9.24]],
    33: [[0.8, 1.0], [14.2, 1.51], [15.86, 1.71], [23.28, 1.92], [23.75, 12.0]],
}
FLOW = (Flow(4, 0, 0.5),)
# From a cold start the margins settle within CONVERGED of problem (10)'s optimum in up to
# ~1030 rounds on these formations (bench/routing_objective.py; two flows at waypoint 24).
ROUNDS = 1200
CONVERGED = 0.01


def rates_at(waypoint: int) -> np.ndarray:
    return CHANNEL.matrices(np.array(PLAN[waypoint]))[0]


def converged_margins(rates: np.ndarray, flows: tuple[Flow, ...], p: DualParams) -> np.ndarray:
    """Network margins (eq. 1 from every robot's broadcast row) after ROUNDS, (N, K)."""
    n = rates.shape[0]
    run = run_static(rates, [local_flows(flows, i) for i in range(n)], p, ROUNDS)
    return network_margins(run.alpha[-1], rates, np.array([f.destination for f in flows]))


def expected_value_socp(rates: np.ndarray) -> tuple[float, np.ndarray]:
    """Best source margin a_min + s with mean rates and no variance term, and its routing."""
    res = RoutingSolver(RoutingSpec(5, FLOW, confidence=0.8)).solve(rates, np.zeros_like(rates))
    assert res.feasible
    assert res.alpha is not None
    return FLOW[0].a_min + res.slack, res.alpha


@pytest.mark.parametrize("waypoint", sorted(PLAN))
def test_one_flow_source_gets_the_expected_value_socp_margin_less_what_v_costs(waypoint):
    """a_LP - a_dist <= c ||alpha_LP||^2 (1 - a_min + e_u) / w (routing_objective's docstring:
    the optimum's objective is at least the LP routing's and U's slope on [a_min, 1] is at least
    w / (1 - a_min + e_u)), at most c N (1 - a_min + e_u) / w = 0.03 here, plus CONVERGED."""
    rates = rates_at(waypoint)
    p = DualParams()
    a_lp, alpha_lp = expected_value_socp(rates)
    v_cost = p.c * float(np.sum(alpha_lp**2)) * (1.0 - FLOW[0].a_min + p.e_u) / p.w
    margins = converged_margins(rates, FLOW, p)
    assert margins[4, 0] >= a_lp - v_cost - CONVERGED, (a_lp, v_cost, margins[:, 0])
    assert (margins[1:4, 0] >= -CONVERGED).all()  # relays keep a non-negative margin


@pytest.mark.parametrize("waypoint", [24, 30])
def test_the_old_every_node_utility_gives_the_source_less(waypoint):
    """What issue 11 measured: with U on every node (relays' spare margin in the objective) the
    source falls short of the expected-value optimum by more than V explains; the new one does not."""
    rates = rates_at(waypoint)
    a_lp, _ = expected_value_socp(rates)
    old = converged_margins(rates, FLOW, DualParams(c=0.5, relay_w=1.0))[4, 0]
    new = converged_margins(rates, FLOW, DualParams())[4, 0]
    assert old < a_lp - 0.1 < new


@pytest.mark.parametrize("waypoint", [12, 24])
def test_two_flows_match_problem_10_solved_centrally(waypoint):
    """Both support robots at the far end stream 0.3 to the access point: the distributed margins
    equal the cvxpy optimum of the same objective within CONVERGED."""
    rates = rates_at(waypoint)
    flows = (Flow(4, 0, 0.3), Flow(3, 0, 0.3))
    p = DualParams()
    opt = solve_utility_problem(rates, flows, c=p.c, w=p.w, relay_w=p.relay_w, e_u=p.e_u,
                                link_min=p.link_min)
    assert opt.status == "optimal"
    margins = converged_margins(rates, flows, p)
    np.testing.assert_allclose(margins, opt.margin, atol=CONVERGED)


@st.composite
def corridor_formations(draw: st.DrawFn) -> np.ndarray:
    """Access point at its start, three relays and the sensing robot along the lower hallway."""
    xs = sorted(draw(st.lists(st.floats(2.0, 22.0), min_size=4, max_size=4)))
    ys = draw(st.lists(st.floats(0.4, 1.6), min_size=4, max_size=4))
    return np.vstack([[0.8, 1.0], np.c_[xs, ys]])


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(corridor_formations())
def test_never_violates_a_constraint(pos: np.ndarray) -> None:
    """Every round: alpha >= 0, each robot's airtime <= 1, the destination forwards nothing,
    duals in [0, lam_max]. After ROUNDS on a formation the expected-value SOCP serves with a
    slack >= 0.1: every margin meets its requirement within CONVERGED."""
    rates = CHANNEL.matrices(pos)[0]
    p = DualParams()
    fl = [local_flows(FLOW, i) for i in range(5)]
    run = run_static(rates, fl, p, ROUNDS)
    assert (run.alpha >= 0.0).all()
    assert run.alpha.sum(axis=(2, 3)).max() <= 1.0 + 1e-9
    assert (run.alpha[:, 0] == 0.0).all()
    assert (run.lam >= 0.0).all() and (run.lam <= p.lam_max).all()
    res = RoutingSolver(RoutingSpec(5, FLOW, confidence=0.8)).solve(rates, np.zeros_like(rates))
    if res.feasible and res.slack >= 0.1:
        margins = network_margins(run.alpha[-1], rates, np.array([0]))[1:, 0]
        need = np.array([0.0, 0.0, 0.0, FLOW[0].a_min])
        assert (margins >= need - CONVERGED).all(), (res.slack, margins)
