"""Navigation function (eq. 7-9): exact gradient, convergence, obstacles, communication."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.special import erf

from commsnav.core.channel import FinkChannel
from commsnav.core.control.dual_routing import LocalFlows, initial_state, receive
from commsnav.core.control.messages import NeighbourMessage
from commsnav.core.control.navigation import (
    CommTerm,
    NavParams,
    circle_obstacle,
    comm_term_from_state,
    communication_obstacle,
    navigation_function,
    obstacle_product,
    segment_obstacle,
    velocity,
)
from commsnav.core.control.rates import ChannelRates, DistanceRates, LinkRates

L0, N_EXP, N0 = -53.0, 2.52, -70.0


def fink_rate(d: np.ndarray) -> np.ndarray:
    s = 10.0 ** ((L0 - N0 - 10.0 * N_EXP * np.log10(d)) / 20.0)
    return np.asarray(erf(s))


def fink_slope(d: np.ndarray) -> np.ndarray:
    s = 10.0 ** ((L0 - N0 - 10.0 * N_EXP * np.log10(d)) / 20.0)
    return np.asarray(2.0 / math.sqrt(math.pi) * np.exp(-s * s) * (-N_EXP / 2.0) * s / d)


FINK = DistanceRates(fink_rate, fink_slope)
P = NavParams(kappa=4.0, tolerance_e=0.05, clearance=0.3, separation=0.6, v_max=0.5)


def source_term(alpha_out: np.ndarray, alpha_in: np.ndarray, a_min: float = 0.5) -> CommTerm:
    flows = LocalFlows(np.array([a_min]), np.array([0]), np.array([True]))
    return CommTerm(alpha_out.reshape(-1, 1), alpha_in.reshape(-1, 1), flows, 3, FINK)


def simulate(x0: np.ndarray, goal: np.ndarray, steps: int, dt: float = 0.1,
             others: np.ndarray | None = None, p: NavParams = P, **kw) -> np.ndarray:
    xs = [np.asarray(x0, dtype=float)]
    oth = np.zeros((0, 2)) if others is None else others
    for _ in range(steps):
        xs.append(xs[-1] + dt * velocity(xs[-1], goal, oth, p, **kw))
    return np.array(xs)


def test_fink_fixture_matches_the_channel_model() -> None:
    d = np.array([2.0, 5.0, 10.0, 20.0])
    pos = np.c_[np.r_[0.0, d], np.zeros(5)]
    mean, _ = FinkChannel(l0_dbm=L0).matrices(pos)
    np.testing.assert_allclose(fink_rate(d), mean[0, 1:], atol=1e-12)


def test_finite_difference_channel_gradient_matches_exact_derivative() -> None:
    x = np.array([1.0, 0.5])
    others = np.array([[6.0, 0.0], [3.0, 4.0], [-7.0, 2.0]])
    g_fd, h_fd = ChannelRates(FinkChannel(l0_dbm=L0).matrices).gradients(x, others)
    g_ex, h_ex = FINK.gradients(x, others)
    np.testing.assert_allclose(g_fd, g_ex, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(h_fd, h_ex, rtol=1e-6, atol=1e-9)


point = st.tuples(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0))


@settings(max_examples=150, deadline=None)
@given(point, point, st.floats(0.5, 1.0), st.floats(0.0, 0.3), st.sampled_from([2.0, 4.0]))
def test_analytic_gradient_matches_central_differences(
    x: tuple[float, float], goal: tuple[float, float], a_out: float, a_in: float, kappa: float
) -> None:
    xv, gv = np.array(x), np.array(goal)
    others = np.array([[7.0, 1.0], [-3.0, -4.0]])  # a relay and another robot
    obstacles = [circle_obstacle(np.array([2.0, 3.0]), 0.8),
                 segment_obstacle(np.array([-5.0, 5.0]), np.array([1.0, 6.5]))]
    comm = source_term(np.array([a_out, 0.0]), np.array([0.0, a_in]), a_min=0.1)
    p = dataclasses.replace(P, kappa=kappa)
    # stay where every obstacle function is positive (phi is smooth there)
    c = communication_obstacle(xv, others, comm, p.tolerance_e)
    assert c is not None
    assume(c[0] > 0.02)
    assume(all(o(xv)[0] - p.clearance > 0.02 for o in obstacles))
    assume(np.linalg.norm(others - xv, axis=1).min() - p.separation > 0.02)
    phi, grad = navigation_function(xv, gv, others, p, obstacles, comm)
    h = 1e-6
    fd = np.array([
        (navigation_function(xv + h * e, gv, others, p, obstacles, comm)[0]
         - navigation_function(xv - h * e, gv, others, p, obstacles, comm)[0]) / (2 * h)
        for e in np.eye(2)
    ])
    assert 0.0 <= phi < 1.0
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-7)


def test_free_space_converges_to_goal_descending_phi() -> None:
    goal = np.array([3.0, -2.0])
    xs = simulate(np.array([-4.0, 3.0]), goal, 300)
    assert np.linalg.norm(xs[-1] - goal) < 0.01
    phis = [navigation_function(x, goal, np.zeros((0, 2)), P)[0] for x in xs]
    assert all(b <= a + 1e-12 for a, b in zip(phis, phis[1:], strict=False))
    speeds = np.linalg.norm(np.diff(xs, axis=0), axis=1) / 0.1
    assert speeds.max() <= P.v_max + 1e-12


def test_goes_around_a_disc_without_entering_its_clearance() -> None:
    disc = circle_obstacle(np.array([0.0, 0.0]), 1.0)
    goal = np.array([4.0, 0.05])
    xs = simulate(np.array([-4.0, 0.0]), goal, 600, obstacles=[disc])
    dists = np.array([disc(x)[0] for x in xs])
    assert dists.min() > P.clearance
    assert np.linalg.norm(xs[-1] - goal) < 0.05


def crosses(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> float:
        return float((v[0] - u[0]) * (w[1] - u[1]) - (v[1] - u[1]) * (w[0] - u[0]))
    return (orient(p, q, a) * orient(p, q, b) < 0) and (orient(a, b, p) * orient(a, b, q) < 0)


@settings(max_examples=20, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_never_crosses_a_wall(y0: float, y1: float) -> None:
    a, b = np.array([0.0, -2.0]), np.array([0.0, 2.0])
    wall = segment_obstacle(a, b)
    xs = simulate(np.array([-3.0, y0]), np.array([3.0, y1]), 400, obstacles=[wall])
    assert min(wall(x)[0] for x in xs) > P.clearance
    assert not any(crosses(p, q, a, b) for p, q in zip(xs, xs[1:], strict=False))


def test_robots_keep_their_separation() -> None:
    other = np.array([[0.0, 0.1]])
    xs = simulate(np.array([-3.0, 0.0]), np.array([3.0, 0.0]), 400, others=other)
    assert np.linalg.norm(xs - other, axis=1).min() > P.separation


def test_communication_obstacle_stops_the_robot_before_losing_the_link() -> None:
    relay = np.array([[0.0, 0.0]])
    comm = source_term(np.array([1.0]), np.array([0.0]))  # all airtime to the relay
    xs = simulate(np.array([3.0, 0.0]), np.array([20.0, 0.0]), 600, others=relay, comm=comm)
    margins = fink_rate(np.linalg.norm(xs - relay, axis=1)) - 0.5
    assert margins.min() > -P.tolerance_e  # never leaves the region where eq. 7 is non-negative
    assert xs[-1, 0] > 6.0  # but it did use the room it had (R(8 m) ~ 0.53)
    c = communication_obstacle(xs[-1], relay, comm, P.tolerance_e)
    assert c is not None and 0 < c[0] < 0.15  # stopped with a margin of ~0.06 to spare


def test_violated_margin_heads_back_towards_the_relay() -> None:
    relay = np.array([[0.0, 0.0]])
    comm = source_term(np.array([1.0]), np.array([0.0]), a_min=0.6)  # R(10 m) ~ 0.42
    xs = simulate(np.array([10.0, 0.0]), np.array([20.0, 5.0]), 300, others=relay, comm=comm)
    v0 = velocity(xs[0], np.array([20.0, 5.0]), relay, P, comm=comm)
    np.testing.assert_allclose(v0, [-P.escape * P.v_max, 0.0], atol=1e-9)
    c = communication_obstacle(xs[-1], relay, comm, P.tolerance_e)
    assert c is not None and c[0] > 0  # back in free space, and it stays there
    assert np.linalg.norm(xs[-1]) < 8.0


def test_halts_when_the_routing_gives_no_direction() -> None:
    relay = np.array([[0.0, 0.0]])
    comm = source_term(np.array([0.0]), np.array([0.0]))  # cold start: no routing yet
    assert np.all(velocity(np.array([3.0, 0.0]), np.array([0.0, 5.0]), relay, P,
                           comm=comm) == 0)


def test_leaves_a_breached_clearance() -> None:
    wall = segment_obstacle(np.array([-5.0, 1.0]), np.array([5.0, 1.0]))
    xs = simulate(np.array([0.0, 0.9]), np.array([3.0, 0.95]), 200, obstacles=[wall])
    assert wall(xs[1])[0] > wall(xs[0])[0]  # first move: straight away from the wall
    assert min(wall(x)[0] for x in xs[20:]) > P.clearance


def test_destination_has_no_communication_obstacle() -> None:
    flows = LocalFlows(np.array([0.0]), np.array([3]), np.array([False]))
    comm = CommTerm(np.zeros((1, 1)), np.ones((1, 1)), flows, 3, FINK)
    assert communication_obstacle(np.zeros(2), np.array([[30.0, 0.0]]), comm, P.tolerance_e) is None


def test_comm_term_from_state_reads_recent_neighbours() -> None:
    s = initial_state(4, 1)
    alpha_row = np.array([[0.0], [0.0], [0.0], [0.7]])
    msgs = [NeighbourMessage(1, 0.0, np.array([5.0, 0.0]), np.ones(1), alpha_row)]
    s = receive(s, 3, msgs)
    others, term = comm_term_from_state(s, 3, LocalFlows(np.array([0.5]), np.array([0]), np.array([True])),
                                        FINK, 3)
    np.testing.assert_array_equal(others, [[5.0, 0.0]])
    assert term.alpha_in[0, 0] == 0.7


def test_link_rates_match_channel_rates_with_walls():
    walls = np.array([[5.0, -1.0, 5.0, 1.0], [2.0, 3.0, 8.0, 3.0]])
    channel = FinkChannel(l0_dbm=-43.0, wall_loss_db=6.0, walls=walls, wall_weights=np.ones(2))
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.uniform(0, 10, 2)
        others = rng.uniform(0, 10, (4, 2))
        slow, fast = ChannelRates(channel.matrices), LinkRates(channel.links)
        np.testing.assert_allclose(slow.rates(x, others), fast.rates(x, others))
        np.testing.assert_allclose(slow.gradients(x, others), fast.gradients(x, others), atol=1e-9)


def held(goal_x: float) -> tuple[np.ndarray, CommTerm, np.ndarray]:
    """A source whose only relay is at the origin, driven towards a goal beyond its reach."""
    relay = np.array([[0.0, 0.0]])
    comm = source_term(np.array([1.0]), np.array([0.0]))  # R = a_min - e = 0.45 near 9.3 m
    xs = simulate(np.array([6.5, 0.3]), np.array([goal_x, 0.0]), 500, others=relay, comm=comm)
    return xs, comm, relay


@pytest.mark.parametrize("goal_x", [11.0, 20.0])
def test_a_robot_held_by_its_communication_obstacle_stands_still(goal_x: float) -> None:
    """Eq. 9 as a gradient flow: at the obstacle's edge the robot stops, it does not chatter."""
    xs, comm, relay = held(goal_x)
    last = xs[-101:]  # the last 10 s at dt = 0.1
    c = communication_obstacle(last[-1], relay, comm, P.tolerance_e)
    assert c is not None and 0.0 < c[0] < 0.15  # the obstacle binds: it is at its edge
    assert goal_x - last[-1, 0] > 0.3  # and keeps it from its goal
    assert np.linalg.norm(last[-1] - last[0]) < 0.1  # net displacement over 10 s
    assert np.linalg.norm(np.diff(last, axis=0), axis=1).sum() < 0.1  # and no back and forth


def test_the_free_space_command_is_top_speed_at_one_waypoint_step() -> None:
    """The gain normalisation of docs/reproduction.md: gain 1, one step away, no obstacle."""
    none = np.zeros((0, 2))
    for step in (0.5, 1.0, 2.0):
        p = dataclasses.replace(P, step=step)
        v = velocity(np.array([step, 0.0]), np.zeros(2), none, p)
        np.testing.assert_allclose(v, [-P.v_max, 0.0], rtol=1e-9)
        far = velocity(np.array([30.0 * step, 0.0]), np.zeros(2), none, p)
        np.testing.assert_allclose(far, [-P.v_max, 0.0], rtol=1e-9)  # saturated, not vanished
        near = velocity(np.array([0.1 * step, 0.0]), np.zeros(2), none, p)
        assert 0.0 < np.linalg.norm(near) < 0.5 * P.v_max  # a gradient flow: slower near the goal
        half = velocity(np.array([step, 0.0]), np.zeros(2), none, dataclasses.replace(p, gain=0.5))
        np.testing.assert_allclose(np.linalg.norm(half), 0.5 * P.v_max, rtol=1e-9)


def test_a_free_robot_reaches_its_waypoint() -> None:
    goal = np.array([1.0, 0.5])
    xs = simulate(np.zeros(2), goal, 100)
    assert np.linalg.norm(xs[-1] - goal) < 0.05


def test_a_corridor_does_not_slow_a_robot_that_drives_along_it() -> None:
    """Walls 0.8 m either side (beta about 0.5 at the centre): along the corridor, top speed."""
    walls = [segment_obstacle(np.array([-10.0, y]), np.array([10.0, y])) for y in (-0.8, 0.8)]
    v = velocity(np.zeros(2), np.array([1.0, 0.0]), np.zeros((0, 2)), P, obstacles=walls)
    np.testing.assert_allclose(v, [P.v_max, 0.0], atol=1e-9)
    assert obstacle_product(np.zeros(2), np.zeros((0, 2)), P, walls)[0] < 0.6


def test_a_source_that_hears_nobody_halts() -> None:
    """Eq. 7 with no links: every margin is 0, so a source's obstacle is violated (no direction)."""
    comm = source_term(np.zeros(0), np.zeros(0))
    nobody = np.zeros((0, 2))
    c = communication_obstacle(np.zeros(2), nobody, comm, P.tolerance_e)
    assert c is not None and c[0] == pytest.approx(P.tolerance_e - 0.5) and not c[1].any()
    assert not velocity(np.zeros(2), np.array([5.0, 0.0]), nobody, P, comm=comm).any()
    relay_flows = LocalFlows(np.array([0.0]), np.array([0]), np.array([False]))
    relay = CommTerm(np.zeros((0, 1)), np.zeros((0, 1)), relay_flows, 3, FINK)
    c = communication_obstacle(np.zeros(2), nobody, relay, P.tolerance_e)
    assert c is not None and c[0] == pytest.approx(P.tolerance_e)  # a relay may still move


def test_a_wall_of_zero_length_is_a_point_obstacle():
    """A degenerate segment (a == b) is the distance to its point, never 0/0."""
    from commsnav.core.control.navigation import segment_obstacle

    d, grad = segment_obstacle(np.array([1.0, 1.0]), np.array([1.0, 1.0]))(np.array([4.0, 5.0]))
    assert d == pytest.approx(5.0)
    np.testing.assert_allclose(grad, [0.6, 0.8])
