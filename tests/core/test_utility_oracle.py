"""The central oracle of problem (10) (core/routing/utility_oracle.py), checked on its own.

Its solution is re-verified with loops: the constraints of (10) (eq. 1 margins at or above the
requirements, airtime shares at most 1, no self-links), its margins equal eq. 1 of its routing,
and its objective is at least that of other feasible routings (the distributed routing's, the
expected-value SOCP's, perturbations), each objective written out independently here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from commsnav.core.channel import FinkChannel
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.utility_oracle import solve_utility_problem

STRONG = FinkChannel(l0_dbm=-43.0)
CHAIN = np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0], [18.0, 0.5]])
FLOWS = (Flow(3, 0, 0.3), Flow(2, 0, 0.2))


def margins_loops(alpha: np.ndarray, rates: np.ndarray, flows) -> np.ndarray:
    n, k = rates.shape[0], len(flows)
    m = np.zeros((n, k))
    for f, fl in enumerate(flows):
        for i in range(n):
            m[i, f] = sum(alpha[i, j, f] * rates[i, j] for j in range(n))
            if i != fl.destination:
                m[i, f] -= sum(alpha[j, i, f] * rates[j, i] for j in range(n))
    return m


def objective(alpha, rates, flows, *, c, w, relay_w, e_u, margin_utility=True) -> float:
    """Problem (10)'s objective, written out: U at sources, U_r at relays, V = -c alpha^2."""
    m = margins_loops(alpha, rates, flows)
    total = -c * float(np.sum(alpha**2))
    for f, fl in enumerate(flows):
        for i in range(rates.shape[0]):
            if i == fl.destination:
                continue
            amin = fl.a_min if i == fl.source else 0.0
            weight = w if i == fl.source else relay_w
            if weight > 0:
                shift = (amin if margin_utility else 0.0) - e_u
                total += weight * math.log(min(m[i, f], max(1.0, amin)) - shift)
    return total


def feasible(alpha, rates, flows, tol=1e-6) -> bool:
    m = margins_loops(alpha, rates, flows)
    for f, fl in enumerate(flows):
        for i in range(rates.shape[0]):
            if i != fl.destination and m[i, f] < (fl.a_min if i == fl.source else 0.0) - tol:
                return False
    return bool((alpha >= -tol).all() and (alpha.sum(axis=(1, 2)) <= 1 + tol).all()
                and all(np.abs(np.diagonal(alpha[:, :, f])).max() <= tol
                        for f in range(len(flows))))


@pytest.mark.parametrize("kw", [
    dict(c=0.01, w=1.0, relay_w=0.0, e_u=0.1),
    dict(c=0.05, w=1.0, relay_w=0.5, e_u=0.1),
    dict(c=0.01, w=2.0, relay_w=0.0, e_u=0.2, margin_utility=False),
], ids=["default", "relay-utility", "plain-log"])
def test_the_optimum_is_feasible_and_beats_other_feasible_routings(kw) -> None:
    """Protects: a dropped constraint, a wrong margin (sign, in-term at the destination), a
    term of the objective dropped or misweighted (the optimum would lose to another routing)."""
    rates = STRONG.matrices(CHAIN)[0]
    opt = solve_utility_problem(rates, FLOWS, **kw)
    assert opt.status == "optimal"
    assert feasible(opt.alpha, rates, FLOWS)
    np.testing.assert_allclose(opt.margin, margins_loops(opt.alpha, rates, FLOWS), atol=1e-6)
    best = objective(opt.alpha, rates, FLOWS, **kw)
    lp = RoutingSolver(RoutingSpec(4, FLOWS, confidence=0.8)).solve(rates, np.zeros_like(rates))
    assert lp.alpha is not None and feasible(lp.alpha, rates, FLOWS)
    # the feasible set is convex: mixtures with the expected-value SOCP's routing are feasible,
    # and so is the optimum scaled down while the sources still meet their requirements
    others = [lp.alpha, *((1 - t) * opt.alpha + t * lp.alpha for t in (0.1, 0.5, 0.9)),
              0.95 * opt.alpha]
    for alpha in others:
        assert feasible(alpha, rates, FLOWS)
        assert objective(alpha, rates, FLOWS, **kw) < best


def test_the_sources_margin_grows_with_its_weight_and_relays_get_theirs_with_relay_w() -> None:
    """Protects: w and relay_w swapped or ignored."""
    rates = STRONG.matrices(CHAIN)[0]
    flows = (Flow(3, 0, 0.3),)
    base = solve_utility_problem(rates, flows, c=0.05, w=1.0, relay_w=0.0, e_u=0.1)
    relay = solve_utility_problem(rates, flows, c=0.05, w=1.0, relay_w=1.0, e_u=0.1)
    assert base.margin[1:3, 0].max() < 1e-4  # no relay utility: relays forward all they get
    assert relay.margin[1:3, 0].min() > 0.01  # a relay utility keeps some margin at the relays
    assert relay.margin[3, 0] < base.margin[3, 0] - 0.01  # ... taken from the source


# with a robot removed Clarabel calls the optimum inaccurate (the removed robot's variables
# only meet V); the margins below are still checked to 1e-6
@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_inactive_robots_and_weak_links_are_left_out() -> None:
    """Protects: the active mask and link_min (the optimum routes through a removed relay)."""
    rates = STRONG.matrices(CHAIN)[0]
    flows = (Flow(3, 0, 0.3),)
    on = np.array([True, False, True, True])
    opt = solve_utility_problem(rates, flows, c=0.01, w=1.0, relay_w=0.0, e_u=0.1, active=on)
    assert opt.status in ("optimal", "optimal_inaccurate")
    # the removed relay's links carry nothing: eq. 1 without them gives the oracle's margins
    masked = margins_loops(opt.alpha, rates * np.outer(on, on), flows)
    np.testing.assert_allclose(opt.margin[on], masked[on], atol=1e-6)
    assert masked[3, 0] >= 0.3 - 1e-6 and (masked[[2], 0] >= -1e-6).all()
    full = solve_utility_problem(rates, flows, c=0.01, w=1.0, relay_w=0.0, e_u=0.1)
    assert opt.margin[3, 0] < full.margin[3, 0] - 0.01
    cut = float(rates[2, 0]) + 1e-9  # only links stronger than 2 -> 0 are kept
    weak = solve_utility_problem(rates, flows, c=0.01, w=1.0, relay_w=0.0, e_u=0.1,
                                 link_min=cut)
    # the dropped links carry nothing: eq. 1 over the kept links gives the oracle's margins
    np.testing.assert_allclose(weak.margin, margins_loops(weak.alpha, rates * (rates > cut),
                                                          flows), atol=1e-6)
    # ... which has teeth: the full optimum does send over the dropped links
    assert float(np.sum(full.alpha[:, :, 0] * rates * (rates <= cut))) > 0.01


def test_an_infeasible_requirement_gives_nan_and_the_solvers_status() -> None:
    """Protects: an infeasible problem reported as a routing."""
    rates = STRONG.matrices(CHAIN * 4.0)[0]
    opt = solve_utility_problem(rates, (Flow(3, 0, 0.9),), c=0.01, w=1.0, relay_w=0.0, e_u=0.1)
    assert opt.status not in ("optimal", "optimal_inaccurate")
    assert np.isnan(opt.alpha).all() and np.isnan(opt.margin).all()
    assert opt.alpha.shape == (4, 4, 1) and opt.margin.shape == (4, 1)


@pytest.mark.parametrize("margin_utility", [True, False])
def test_a_single_link_has_the_closed_form_optimum(margin_utility: bool) -> None:
    """Robot 1 streams to robot 0 over one link of rate R: maximise w log(alpha R - shift) -
    c alpha^2, whose stationary point is the root of 2cR alpha^2 - 2c shift alpha - wR = 0
    (interior here: R = 0.8, c = 2, w = 1). Protects: the shift (a_min - e_u, or -e_u without
    margin_utility), the weights and V's coefficient."""
    rates = np.array([[0.0, 0.8], [0.8, 0.0]])
    r, c, w, a_min, e_u = 0.8, 2.0, 1.0, 0.2, 0.1
    shift = (a_min if margin_utility else 0.0) - e_u
    alpha = (2 * c * shift + math.sqrt(4 * c**2 * shift**2 + 8 * c * w * r**2)) / (4 * c * r)
    assert a_min / r < alpha < 1.0  # neither the requirement nor the airtime binds
    opt = solve_utility_problem(rates, (Flow(1, 0, a_min),), c=c, w=w, relay_w=0.0, e_u=e_u,
                                margin_utility=margin_utility)
    assert opt.status == "optimal"
    assert opt.alpha[1, 0, 0] == pytest.approx(alpha, abs=1e-4)  # Clarabel: ~1e-5
    assert opt.margin[1, 0] == pytest.approx(alpha * r, abs=1e-4)


def test_a_flow_towards_a_robot_other_than_0_keeps_its_relays_in_balance() -> None:
    """The in-term of eq. 1 is dropped at the flow's destination only (robot 3 here), not at
    every robot below it. Protects: ``!=`` on the destination turned into an order."""
    rates = STRONG.matrices(CHAIN)[0]
    flows = (Flow(0, 3, 0.3),)
    opt = solve_utility_problem(rates, flows, c=0.01, w=1.0, relay_w=0.0, e_u=0.1)
    assert opt.status == "optimal"
    assert feasible(opt.alpha, rates, flows)
    np.testing.assert_allclose(opt.margin, margins_loops(opt.alpha, rates, flows), atol=1e-6)
