"""How the simulated robots move and where they believe they are (core/sim/bodies.py).

The drive is checked against what its command means physically: the controlled point P moves
with the commanded velocity (to first order in the step), the wheels respect their speed and
acceleration limits, a refused or frozen robot stays and stops its wheels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from commsnav.core.kinematics import point_of
from commsnav.core.mission.world_spec import KinematicsSpec, LocalisationSpec
from commsnav.core.sim.bodies import DriveBodies, Localisation, PointBodies, make_bodies

STARTS = np.array([[0.0, 0.0], [2.0, 1.0], [-1.0, 3.0]])
NONE = np.zeros(3, dtype=bool)


def drive(**spec):
    fields = dict(model="differential_drive", max_wheel_speed=5.0, max_accel=20.0) | spec
    return DriveBodies(STARTS, np.full(3, 1.0), KinematicsSpec(**fields))


def test_single_integrators_move_with_their_command_up_to_their_own_speed_limit():
    bodies = PointBodies(np.array([1.0, 0.5, 2.0]))
    u = np.array([[0.6, 0.8], [3.0, 4.0], [0.0, -1.0]])  # speeds 1, 5, 1
    frozen = np.array([False, False, True])
    new = bodies.propose(STARTS, u, 0.1, frozen)
    np.testing.assert_allclose(new[0], STARTS[0] + [0.06, 0.08])
    np.testing.assert_allclose(new[1], STARTS[1] + 0.05 * np.array([0.6, 0.8]))  # capped at 0.5 m/s
    np.testing.assert_array_equal(new[2], STARTS[2])  # a stalled robot stays
    bodies.commit(np.ones(3, dtype=bool))
    np.testing.assert_allclose(bodies.propose(STARTS, u, 0.1, NONE)[0], new[0])  # no state


def test_a_drive_starts_with_its_controlled_point_at_the_start_and_its_heading():
    bodies = drive(heading=0.7, offset=0.3)
    np.testing.assert_allclose(point_of(bodies.pose, 0.3), STARTS, atol=1e-12)
    assert (bodies.pose[:, 2] == 0.7).all() and not bodies.wheels.any()
    assert not (bodies.pose[:, :2] == STARTS).all()  # the axle is behind P


@settings(max_examples=60, deadline=None)
@given(heading=st.floats(-math.pi, math.pi), angle=st.floats(-math.pi, math.pi), speed=st.floats(0.05, 0.6))
def test_the_controlled_point_moves_with_the_commanded_velocity(heading, angle, speed):
    """Feedback linearisation: once the wheels have caught up (a few steps of the acceleration
    limit), P moves by u dt per step whatever the heading (guards the linearisation, the wheel
    mapping and the arc)."""
    bodies = drive(heading=heading)
    u = np.tile([speed * math.cos(angle), speed * math.sin(angle)], (3, 1))
    dt = 0.01
    x = STARTS
    for _ in range(10):
        x = bodies.propose(x, u, dt, NONE)
        bodies.commit(np.ones(3, dtype=bool))
    for _ in range(5):
        new = bodies.propose(x, u, dt, NONE)
        bodies.commit(np.ones(3, dtype=bool))
        np.testing.assert_allclose(new - x, u * dt, atol=0.02 * speed * dt + 1e-12)
        x = new


def test_a_command_faster_than_the_robot_is_driven_at_the_robot_s_speed():
    dt = 0.01
    ends = []
    for command in (1.0, 7.0):
        bodies, x = drive(), STARTS
        for _ in range(8):  # 0.2 m/s more per step: at 1 m/s after five
            last, x = x, bodies.propose(x, np.tile([command, 0.0], (3, 1)), dt, NONE)
            bodies.commit(np.ones(3, dtype=bool))
        ends.append(x)
        np.testing.assert_allclose(x - last, [[dt, 0.0]] * 3, atol=1e-9)  # 1 m/s, not 7
    np.testing.assert_allclose(ends[0], ends[1], atol=1e-12)


def test_wheels_respect_their_speed_and_acceleration_limits():
    """Accelerating from rest, a wheel gains at most max_accel dt per step and never exceeds
    max_wheel_speed; a turn on the spot spins the wheels opposite ways."""
    bodies = drive(max_wheel_speed=0.4, max_accel=1.0)
    dt = 0.05
    u = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.3]])
    previous = np.zeros((3, 2))
    x = STARTS
    for _ in range(30):
        x = bodies.propose(x, u, dt, NONE)
        bodies.commit(np.ones(3, dtype=bool))
        assert np.abs(bodies.wheels).max() <= 0.4 + 1e-12
        assert np.abs(bodies.wheels - previous).max() <= 1.0 * dt + 1e-12
        previous = bodies.wheels.copy()
    assert np.abs(bodies.wheels).max() == pytest.approx(0.4)  # the limit is reached, not undershot
    assert bodies.wheels[0, 0] == pytest.approx(bodies.wheels[0, 1])  # straight ahead: equal wheels
    step = drive(max_accel=1.0)
    step.propose(STARTS, u, dt, NONE)
    step.commit(np.ones(3, dtype=bool))
    assert np.abs(step.wheels).max() == pytest.approx(1.0 * dt)  # one step of the acceleration limit


def test_a_refused_move_keeps_the_pose_and_stops_the_wheels():
    bodies = drive(max_accel=1.0)
    dt = 0.1
    u = np.tile([0.5, 0.2], (3, 1))
    x = STARTS
    for _ in range(5):
        x = bodies.propose(x, u, dt, NONE)
        bodies.commit(np.ones(3, dtype=bool))
    pose, wheels = bodies.pose.copy(), bodies.wheels.copy()
    assert (np.abs(wheels) > 0.2).all()
    bodies.propose(x, u, dt, NONE)
    accepted = np.array([True, False, True])
    bodies.commit(accepted)
    np.testing.assert_array_equal(bodies.pose[1], pose[1])
    np.testing.assert_array_equal(bodies.wheels[1], [0.0, 0.0])
    assert not np.array_equal(bodies.pose[0], pose[0]) and (np.abs(bodies.wheels[0]) > 0.2).all()
    # the refused robot starts again from rest: one acceleration step
    again = bodies.propose(point_of(bodies.pose, 0.2), u, dt, NONE)
    moved = np.linalg.norm(again - point_of(bodies.pose, 0.2), axis=1)
    assert moved[1] < 0.5 * moved[0]


def test_a_stalled_drive_stays_and_brakes():
    bodies = drive(max_accel=1.0)
    u = np.tile([0.5, 0.0], (3, 1))
    x = STARTS
    for _ in range(5):
        x = bodies.propose(x, u, 0.1, NONE)
        bodies.commit(np.ones(3, dtype=bool))
    frozen = np.array([False, True, False])
    new = bodies.propose(x, u, 0.1, frozen)
    np.testing.assert_allclose(new[1], x[1], atol=1e-12)
    assert np.linalg.norm(new[0] - x[0]) > 0.01
    bodies.commit(np.ones(3, dtype=bool))
    np.testing.assert_array_equal(bodies.wheels[1], [0.0, 0.0])


def test_the_kinematics_section_chooses_the_bodies():
    assert isinstance(make_bodies(KinematicsSpec(), STARTS, np.ones(3)), PointBodies)
    made = make_bodies(KinematicsSpec(model="differential_drive"), STARTS, np.ones(3))
    assert isinstance(made, DriveBodies)
    np.testing.assert_allclose(point_of(made.pose, made.spec.offset), STARTS, atol=1e-12)


def test_no_localisation_noise_is_the_true_position_and_draws_nothing():
    loc = Localisation(LocalisationSpec(), 3, 0.1)
    rng, twin = np.random.default_rng(0), np.random.default_rng(0)
    seen = loc.believed(STARTS, rng)
    np.testing.assert_array_equal(seen, STARTS)
    seen[0, 0] = 99.0
    assert STARTS[0, 0] == 0.0  # a copy, not the world's array
    assert rng.random() == twin.random()


@pytest.mark.parametrize(("round_time", "tau"), [(0.1, 1.0), (0.5, 1.0), (0.2, 0.1)])
def test_localisation_error_keeps_its_spread_and_decays_with_its_correlation_time(round_time, tau):
    """Gauss-Markov: std per axis stays ``std`` round after round; the correlation one round
    apart is exp(-round / tau); axes and robots are independent."""
    n = 3000
    loc = Localisation(LocalisationSpec(std=0.2, correlation_time=tau), n, round_time)
    rng = np.random.default_rng(1)
    x = np.ones((n, 2))
    errors = [loc.believed(x, rng) - x for _ in range(12)]
    for e in (errors[0], errors[-1]):
        assert e.std() == pytest.approx(0.2, rel=0.05) and abs(e.mean()) < 0.01
    a, b = errors[-2].ravel(), errors[-1].ravel()
    assert np.corrcoef(a, b)[0, 1] == pytest.approx(math.exp(-round_time / tau), abs=0.04)
    assert abs(np.corrcoef(errors[-1][:, 0], errors[-1][:, 1])[0, 1]) < 0.05
