"""Direct, fast tests of the dual routing's step and runner (eq. 11-12): seconds, no long chains.

The projection's Jacobian by finite differences, the projected dual step written out from the
module docstring (constant, bound and Jacobi steps, momentum, clips), what a robot takes from
its neighbours' messages, and the central optimum of problem (10) (cvxpy) on a 3-robot chain.
With tests/core/control/test_routing_objective_direct.py the mutation subset of
``core/control/dual_routing.py`` and ``routing_objective.py`` (bench/mutation.py)."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from commsnav.core.channel import FinkChannel
from commsnav.core.control.dual_routing import (
    NEVER_HEARD,
    DualParams,
    dual_step,
    initial_state,
    integrity_slack,
    local_flows,
    project_capped_simplex,
    projection_slope,
    receive,
    recent_neighbours,
    run_static,
)
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.routing_objective import (
    hessian_diagonal,
    margin_target,
    preconditioner,
)
from commsnav.core.routing import Flow, RoutingSolver, RoutingSpec
from commsnav.core.routing.utility_oracle import solve_utility_problem

STRONG = FinkChannel(l0_dbm=-43.0)
TRIO = np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0]])


# --- the projection (dual_routing.py) ------------------------------------------------------


@pytest.mark.parametrize("y", [
    [0.2, 0.3, -0.1, -0.05],  # inside the simplex: the positive part
    [0.9, 0.6, 0.3, -0.2],  # cap binds on three
    [2.0, -0.5, 0.1, 0.05],  # cap binds on one
    [0.5, 0.5, 0.5, 0.5],  # cap binds on all
])
def test_projection_slope_is_the_jacobian_diagonal_of_the_projection(y: list[float]) -> None:
    """Protects: the share 1/|S| where the cap binds (and 0 where it does not)."""
    yv = np.array(y)
    h = 1e-7
    fd = [(project_capped_simplex(yv + h * e) - project_capped_simplex(yv - h * e))[m] / (2 * h)
          for m, e in enumerate(np.eye(yv.size))]
    np.testing.assert_allclose(projection_slope(project_capped_simplex(yv)), fd, atol=1e-6)


def test_projection_keeps_a_row_inside_the_simplex_and_shifts_one_outside() -> None:
    """Protects: the sum <= 1 shortcut and the sorted threshold (exact values)."""
    np.testing.assert_allclose(project_capped_simplex(np.array([0.3, -1.0, 0.7])), [0.3, 0, 0.7])
    np.testing.assert_allclose(project_capped_simplex(np.array([0.9, 0.5, 0.0])), [0.7, 0.3, 0])
    np.testing.assert_allclose(project_capped_simplex(np.array([[3.0], [0.2]])), [[1.0], [0.0]])


# --- the per-robot step (dual_routing.py) --------------------------------------------------

RATES_OUT = np.array([0.7, 0.9, 0.0, 0.8])  # robot 2 of 4; robot 3 is never heard below
RATES_IN = np.array([0.6, 0.5, 0.0, 0.7])
FLOW1 = (Flow(2, 0, 0.3),)


def heard_state(lam_own: float, alpha_own: np.ndarray, lam_prev: float | None = None):
    """Robot 2 of 4 has broadcast ``alpha_own`` and hears robots 0 and 1 (not 3) this round."""
    s = initial_state(4, 1)
    s = replace(s, lam=np.array([lam_own]), alpha=alpha_own,
                lam_prev=np.array([lam_own if lam_prev is None else lam_prev]))
    inbox = [
        NeighbourMessage(0, 0.0, np.zeros(2), np.array([0.0]), np.zeros((4, 1))),
        NeighbourMessage(1, 0.0, np.ones(2), np.array([0.8]),
                         np.array([[0.4], [0.0], [0.25], [0.0]])),
    ]
    return s, inbox


def test_constant_step_is_the_projected_dual_gradient_step_of_eq_11() -> None:
    """lam <- clip(lam - eps (a(alpha_broadcast) - a*(lam)), 0, lam_max), then the row (12) is
    the projection of R_ij (lam_i - lam_j) / (2c); the gradient uses the row broadcast last
    round and the in-rows just heard, the rates of the unheard robot 3 are ignored.
    Protects: the gradient's sign or terms, the step, the row's formula, neighbours' data."""
    p = DualParams(step="constant", eps=0.2, c=0.05)
    fl = local_flows(FLOW1, 2)
    a_prev = np.array([[0.3], [0.2], [0.0], [0.0]])
    s, inbox = heard_state(2.0, a_prev)
    new, out = dual_step(s, 2, inbox, RATES_OUT, fl, p, RATES_IN)
    margin_prev = 0.3 * 0.7 + 0.2 * 0.9 - 0.25 * 0.5  # eq. 1: out-rows minus robot 1's in-row
    target = float(margin_target(np.array([2.0]), fl, p)[0])
    lam = 2.0 - 0.2 * (margin_prev - target)
    np.testing.assert_allclose(out.lam, [lam])
    y = np.array([0.7 * (lam - 0.0), 0.9 * (lam - 0.8), 0.0, 0.0]) / (2 * 0.05)
    np.testing.assert_allclose(out.alpha[:, 0], project_capped_simplex(y))
    np.testing.assert_allclose(new.lam, out.lam)
    np.testing.assert_allclose(new.lam_prev, [2.0])
    np.testing.assert_allclose(new.alpha, out.alpha)
    # what the robot believes: eq. 1 with its new row and the in-row it heard
    np.testing.assert_allclose(new.margin, [0.7 * out.alpha[0, 0] + 0.9 * out.alpha[1, 0]
                                            - 0.25 * 0.5])
    assert new.iteration == 1
    np.testing.assert_array_equal(new.nb_age, [1, 1, NEVER_HEARD, NEVER_HEARD])


def test_reciprocal_rates_are_the_default_and_separate_in_rates_are_used() -> None:
    """Protects: rates_in ignored, or used where rates_out belongs."""
    p = DualParams(step="constant", eps=0.2)
    fl = local_flows(FLOW1, 2)
    s, inbox = heard_state(2.0, np.array([[0.3], [0.2], [0.0], [0.0]]))
    _, both = dual_step(s, 2, inbox, RATES_OUT, fl, p, RATES_OUT)
    _, default = dual_step(s, 2, inbox, RATES_OUT, fl, p)
    _, other = dual_step(s, 2, inbox, RATES_OUT, fl, p, RATES_IN)
    np.testing.assert_array_equal(default.lam, both.lam)
    # robot 1's in-row 0.25 at the in-rate 0.5 instead of 0.9: a larger margin, a lower dual
    assert default.lam[0] - other.lam[0] == pytest.approx(0.2 * 0.25 * (0.9 - 0.5))


def test_duals_are_clipped_to_zero_and_lam_max_and_zero_at_the_destination() -> None:
    """Protects: the projection of the dual step onto [0, lam_max]; a destination's dual."""
    fl = local_flows(FLOW1, 2)
    s, inbox = heard_state(1.0, np.zeros((4, 1)))
    _, up = dual_step(s, 2, inbox, RATES_OUT, fl, DualParams(step="constant", eps=1e4,
                                                             lam_max=7.5), RATES_IN)
    assert up.lam[0] == 7.5  # a zero margin under a requirement of 0.3: the dual rises, capped
    # margin 0.575 above the target 0.3 of a large dual: the dual falls, to 0 and not below
    s, inbox = heard_state(20.0, np.array([[1.0], [0.0], [0.0], [0.0]]))
    _, down = dual_step(s, 2, inbox, RATES_OUT, fl, DualParams(step="constant", eps=1e3),
                        RATES_IN)
    assert down.lam[0] == 0.0 and down.alpha.sum() == 0.0


def test_a_robot_that_became_a_flows_destination_drops_its_dual_at_once() -> None:
    """A dual left from a formation where the robot was a relay (zero gradient now: it
    routes nothing) is zeroed, not carried. Protects: the destination's dual reset."""
    s, inbox = heard_state(1.0, np.zeros((4, 1)))
    dest = local_flows((Flow(1, 2, 0.3),), 2)
    relay = local_flows((Flow(1, 0, 0.3),), 2)
    p = DualParams(step="constant", eps=0.1)
    # as a relay its margin is -0.125 (robot 1's in-row): the dual moves from 1 by eps 0.125
    relay_lam = dual_step(s, 2, inbox, RATES_OUT, relay, p, RATES_IN)[1].lam[0]
    assert relay_lam == pytest.approx(1.0 + 0.1 * 0.125)
    _, at_dest = dual_step(s, 2, inbox, RATES_OUT, dest, p, RATES_IN)
    assert at_dest.lam[0] == 0.0 and at_dest.alpha.sum() == 0.0


def test_bound_step_is_gamma_over_the_preconditioner() -> None:
    """Protects: the "bound" rule's step size and its use of only the valid links."""
    p = DualParams(step="bound", gamma=0.4)
    fl = local_flows(FLOW1, 2)
    s, inbox = heard_state(2.0, np.array([[0.3], [0.2], [0.0], [0.0]]))
    new, out = dual_step(s, 2, inbox, RATES_OUT, fl, p, RATES_IN)
    valid = np.array([True, True, False, False])
    d = preconditioner(np.where(valid, RATES_OUT, 0), np.where(valid, RATES_IN, 0), fl, p)[0]
    grad = 0.3 * 0.7 + 0.2 * 0.9 - 0.25 * 0.5 - margin_target(np.array([2.0]), fl, p)[0]
    np.testing.assert_allclose(out.lam, [2.0 - 0.4 / d * grad])
    assert np.isinf(new.curv).all()  # the Jacobi memory is left alone


def test_jacobi_step_starts_at_the_bound_then_falls_by_shrink_and_rises_on_overshoot():
    """The first round uses D; then the estimate is max(H_ii, shrink * last) clipped to
    [floor D, D]; when the gradient turned against the last move (overshoot) with ``damp``,
    it is last / shrink. Protects: the diagonal, the clip, shrink and damping."""
    p = DualParams(gamma=0.5, shrink=0.5, floor=1e-6)
    fl = local_flows(FLOW1, 2)
    a_prev = np.array([[0.3], [0.2], [0.0], [0.0]])
    s, inbox = heard_state(2.0, a_prev)
    valid = np.array([True, True, False, False])
    r_out, r_in = np.where(valid, RATES_OUT, 0), np.where(valid, RATES_IN, 0)
    new, out = dual_step(s, 2, inbox, RATES_OUT, fl, p, RATES_IN)
    slopes = receive(s, 2, inbox).nb_in_curv
    diag = hessian_diagonal(a_prev, slopes, r_out, r_in, np.array([2.0]), fl, p, 2)[0]
    bound = preconditioner(r_out, r_in, fl, p)[0]
    assert 0.7 * bound < diag < 0.9 * bound  # 77.7 and 96.1: the cases below rely on it
    np.testing.assert_allclose(new.curv, [bound])
    grad = 0.3 * 0.7 + 0.2 * 0.9 - 0.25 * 0.5 - margin_target(np.array([2.0]), fl, p)[0]
    np.testing.assert_allclose(out.lam, [2.0 - 0.5 / bound * grad])

    def curv(last: float, params: DualParams = p, lam_prev: float = 2.0) -> float:
        held = replace(s, curv=np.array([last]), lam_prev=np.array([lam_prev]))
        new, out = dual_step(held, 2, inbox, RATES_OUT, fl, params, RATES_IN)
        np.testing.assert_allclose(out.lam, [2.0 - params.gamma / new.curv[0] * grad])
        return float(new.curv[0])

    assert curv(1.9 * bound) == pytest.approx(0.95 * bound)  # halves, above the diagonal
    assert curv(1.2 * diag) == pytest.approx(diag)  # halves, held up by the diagonal
    assert curv(1.2 * diag, replace(p, floor=0.95)) == pytest.approx(0.95 * bound)  # the floor
    assert grad < 0  # so a last move downwards (lam_prev > lam) has overshot
    assert curv(0.45 * bound, lam_prev=2.5) == pytest.approx(0.9 * bound)  # doubled
    assert curv(0.6 * bound, lam_prev=2.5) == pytest.approx(bound)  # doubled, capped at D
    assert curv(0.45 * bound, replace(p, damp=False), lam_prev=2.5) == pytest.approx(diag)


def test_momentum_adds_the_last_move_unless_restart_drops_it_after_an_overshoot() -> None:
    """Protects: the heavy-ball term and its restart."""
    fl = local_flows(FLOW1, 2)
    a_prev = np.array([[0.3], [0.2], [0.0], [0.0]])
    base = DualParams(step="constant", eps=0.2)
    for lam_prev, overshoot in [(1.5, False), (2.5, True)]:
        s, inbox = heard_state(2.0, a_prev, lam_prev=lam_prev)
        plain = dual_step(s, 2, inbox, RATES_OUT, fl, base, RATES_IN)[1].lam[0]
        heavy = dual_step(s, 2, inbox, RATES_OUT, fl, replace(base, momentum=0.5),
                          RATES_IN)[1].lam[0]
        assert heavy == pytest.approx(plain + 0.5 * (2.0 - lam_prev))
        restart = dual_step(s, 2, inbox, RATES_OUT, fl, replace(base, momentum=0.5,
                                                                restart=True), RATES_IN)[1]
        assert restart.lam[0] == pytest.approx(plain if overshoot else heavy)


def test_a_cold_start_step_emits_no_numpy_warnings() -> None:
    """All duals 0 at a cold start: the Jacobi diagonal's utility term must not divide by 0
    (np.where evaluates both branches; a warning per robot per round floods the logs).
    Protects: the guard of lambda^2 in hessian_diagonal."""
    fl = local_flows(FLOW1, 2)
    s, inbox = heard_state(0.0, np.zeros((4, 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for flows in (fl, local_flows(FLOW1, 1)):  # the source (weight w) and a relay (0)
            dual_step(s, 2, inbox, RATES_OUT, flows, DualParams(relay_w=0.0), RATES_IN)


def test_links_at_or_below_link_min_are_not_used() -> None:
    """Protects: the link_min filter (a robot routing over a link it cannot use)."""
    fl = local_flows(FLOW1, 2)
    s, inbox = heard_state(2.0, np.zeros((4, 1)))
    weak = RATES_OUT.copy()
    weak[0] = 0.05
    out = dual_step(s, 2, inbox, weak, fl, DualParams(c=5.0, link_min=0.05), RATES_IN)[1]
    assert out.alpha[0, 0] == 0.0 and out.alpha[1, 0] > 0.0
    out = dual_step(s, 2, inbox, weak, fl, DualParams(c=5.0, link_min=0.04), RATES_IN)[1]
    assert out.alpha[0, 0] > 0.0


def test_receive_caches_what_each_neighbour_said_about_this_robot() -> None:
    """Protects: the in-row read at the wrong index, own broadcasts taken as a neighbour's, the
    projection slope not cached, ages not reset."""
    s = replace(initial_state(3, 1), nb_age=np.array([5, 5, 5]))
    row = np.array([[0.0], [0.6], [0.4]])  # robot 0 sends 0.6 to robot 1, 0.4 to robot 2
    msgs = [NeighbourMessage(0, 0.0, np.array([1.0, 2.0]), np.array([0.7]), row),
            NeighbourMessage(1, 0.0, np.array([9.0, 9.0]), np.array([9.0]), row)]
    got = receive(s, 1, msgs)
    np.testing.assert_array_equal(got.nb_lam[:, 0], [0.7, 0.0, 0.0])
    np.testing.assert_array_equal(got.nb_alpha_in[:, 0], [0.6, 0.0, 0.0])
    np.testing.assert_array_equal(got.nb_position[0], [1.0, 2.0])
    assert np.isnan(got.nb_position[1]).all()
    np.testing.assert_array_equal(got.nb_in_curv[:, 0], [0.5, 0.0, 0.0])  # cap binds on 2
    np.testing.assert_array_equal(got.nb_age, [0, 5, 5])
    assert receive(s, 1, []) is s


def test_recent_neighbours_and_integrity_slack() -> None:
    """Protects: the age window, unknown positions, own index; the destination's +inf."""
    s = replace(initial_state(4, 1), nb_age=np.array([2, 0, 3, 4]),
                nb_position=np.array([[0.0, 0], [1, 0], [2, 0], [np.nan, np.nan]]),
                margin=np.array([0.42]))
    np.testing.assert_array_equal(recent_neighbours(s, 1, 3), [0, 2])
    np.testing.assert_array_equal(recent_neighbours(s, 0, 2), [1])
    src = local_flows((Flow(3, 0, 0.3),), 3)
    assert integrity_slack(s, 3, src)[0] == pytest.approx(0.12)
    assert np.isinf(integrity_slack(s, 0, local_flows((Flow(3, 0, 0.3),), 0))[0])


# --- convergence on a small fixed network -------------------------------------------------


@pytest.mark.parametrize("p", [
    DualParams(),
    DualParams(relay_w=0.5, c=0.05),
    DualParams(margin_utility=False, step="bound", gamma=0.9),
], ids=["default", "relay-utility", "plain-log-bound-step"])
def test_three_robot_chain_converges_to_the_central_optimum(p: DualParams) -> None:
    """Source 2 -> relay 1 -> access point 0 on the strong channel: after 400 rounds the network
    margins are within 0.01 of problem (10) solved centrally (cvxpy) with the same U and V.
    Protects: any change of the objective's pieces or the step that moves the fixed point."""
    rates = STRONG.matrices(TRIO)[0]
    flows = (Flow(2, 0, 0.4),)
    opt = solve_utility_problem(rates, flows, c=p.c, w=p.w, relay_w=p.relay_w, e_u=p.e_u,
                                margin_utility=p.margin_utility, link_min=p.link_min)
    assert opt.status == "optimal"
    run = run_static(rates, [local_flows(flows, i) for i in range(3)], p, 400)
    np.testing.assert_allclose(run.margin[-1], opt.margin, atol=0.01)
    assert opt.margin[2, 0] > 0.4 + 0.05  # the source gets more than it requires


def test_the_default_regulariser_costs_the_source_at_most_its_stated_bound() -> None:
    """docs/reproduction.md: V = -c alpha^2 with c = 0.01 is the smallest regulariser that
    makes the dual strictly concave; routing_objective's docstring bounds what it costs the
    source: at most c N (1 - a_min + e_u) / w = 0.021 here below the expected-value SOCP's
    margin. Protects: a default objective that gives the source less (a larger c or w)."""
    rates = STRONG.matrices(TRIO)[0]
    flows = (Flow(2, 0, 0.4),)
    lp = RoutingSolver(RoutingSpec(3, flows, confidence=0.8)).solve(rates, np.zeros_like(rates))
    assert lp.feasible
    run = run_static(rates, [local_flows(flows, i) for i in range(3)], DualParams(), 400)
    assert run.margin[-1, 2, 0] >= 0.4 + lp.slack - 0.021 - 0.01


def test_run_static_silences_inactive_robots_and_unheard_links() -> None:
    """A removed relay neither steps nor broadcasts; a link below hear_min carries no message.
    Protects: the active mask and hear_min of the static runner."""
    rates = STRONG.matrices(TRIO)[0]
    fl = [local_flows((Flow(2, 0, 0.4),), i) for i in range(3)]
    off = np.array([True, False, True])
    run = run_static(rates, fl, DualParams(), 30, active=off)
    assert (run.alpha[:, 1] == 0).all() and (run.lam[:, 1] == 0).all()
    assert (run.alpha[:, 2, 1] == 0).all()  # nothing is routed to the silent relay
    deaf = run_static(rates, fl, DualParams(), 30, hear_min=float(rates.max()))
    assert (deaf.alpha == 0).all()  # nobody heard anybody
