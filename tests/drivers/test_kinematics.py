"""Kinematics of the base (core/kinematics.py, which the simulator shares): feedback linearisation,
saturation, odometry; and the driver's encoder units and wiring."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from commsnav.core.kinematics import (
    centre_pose,
    integrate_odometry,
    point_of,
    point_to_unicycle,
    saturate_wheels,
    unicycle_to_point,
    unicycle_to_wheels,
    wheels_to_unicycle,
)
from commsnav.drivers.base import Geometry, Wiring, wheel_to_qpps

G = Geometry()
SPEED = st.floats(-2.0, 2.0, allow_nan=False)
ANGLE = st.floats(-math.pi, math.pi, allow_nan=False)


@given(SPEED, SPEED, ANGLE, st.floats(0.02, 0.3))
def test_feedback_linearisation_is_exact(vx, vy, theta, offset):
    v, omega = point_to_unicycle(np.array([vx, vy]), theta, offset)
    np.testing.assert_allclose(unicycle_to_point(v, omega, theta, offset), [vx, vy], atol=1e-9)
    left, right = unicycle_to_wheels(v, omega, G.axle)
    assert wheels_to_unicycle(left, right, G.axle) == pytest.approx((v, omega), abs=1e-9)


def test_sideways_command_turns_in_place_ahead_point_moves_sideways():
    v, omega = point_to_unicycle(np.array([0.0, 0.2]), 0.0, 0.1)
    assert v == pytest.approx(0.0) and omega == pytest.approx(2.0)
    left, right = unicycle_to_wheels(v, omega, G.axle)
    assert left == pytest.approx(-right) and right > 0


@given(SPEED, SPEED, SPEED, SPEED, st.floats(0.01, 0.5))
def test_saturation_limits_speed_and_acceleration_keeping_directions(left, right, pl, pr, dt):
    prev = saturate_wheels((pl, pr), (0.0, 0.0), 10.0, G.max_wheel_speed, 1e9)  # a feasible start
    out = saturate_wheels((left, right), prev, dt, G.max_wheel_speed, G.max_accel)
    step = (out[0] - prev[0], out[1] - prev[1])
    assert max(abs(step[0]), abs(step[1])) <= G.max_accel * dt + 1e-12
    assert max(abs(out[0]), abs(out[1])) <= G.max_wheel_speed + 1e-12
    # the step points at the speed-limited target
    peak = max(abs(left), abs(right), 1e-300)
    scale = min(1.0, G.max_wheel_speed / peak)
    target = (left * scale - prev[0], right * scale - prev[1])
    assert step[0] * target[1] - step[1] * target[0] == pytest.approx(0.0, abs=1e-9)


def test_saturation_keeps_the_curvature_of_a_fast_turn():
    left, right = saturate_wheels((1.2, 1.6), (1.2, 1.6), 0.1, 0.8, 1e9)
    assert (left, right) == pytest.approx((0.6, 0.8))
    assert saturate_wheels((0.5, 0.5), (0.0, 0.0), 0.1, 0.8, 1.0) == pytest.approx((0.1, 0.1))


def test_qpps_of_the_scarab():
    # QPPS = v / (pi * 0.10) * 38.35 * 2000
    assert wheel_to_qpps(0.5, G) == round(0.5 / (math.pi * 0.10) * 38.35 * 2000)
    assert wheel_to_qpps(-0.8, G) == -195315


@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), ANGLE)
def test_odometry_arc_is_exact_for_constant_wheel_speeds(left, right, theta):
    one = integrate_odometry(np.array([0.0, 0.0, theta]), left, right, G.axle)
    pose = np.array([0.0, 0.0, theta])
    for _ in range(1000):
        pose = integrate_odometry(pose, left / 1000, right / 1000, G.axle)
    np.testing.assert_allclose(one[:2], pose[:2], atol=1e-9)
    assert math.cos(one[2] - pose[2]) == pytest.approx(1.0)


def test_full_circle_comes_back():
    quarter = math.pi / 2 * G.axle / 2  # each wheel's travel for a quarter turn in place
    pose = np.array([1.0, 1.0, 0.0])
    for _ in range(4):
        pose = integrate_odometry(pose, -quarter, quarter, G.axle)
    np.testing.assert_allclose(pose, [1.0, 1.0, 0.0], atol=1e-12)


def test_wiring_parse_and_map():
    assert Wiring.parse("m1,m2") == Wiring()
    w = Wiring.parse(" -M2 , m1 ")
    assert w.to_channels(1.0, 2.0) == (2.0, -1.0)
    assert w.from_channels(*w.to_channels(1.0, 2.0)) == (1.0, 2.0)
    for bad in ("m1", "m1,m1", "m1,m3", "left,right"):
        with pytest.raises(ValueError):
            Wiring.parse(bad)


@given(
    st.lists(
        st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi)),
        min_size=1,
        max_size=6,
    ),
    st.floats(0.01, 0.5),
)
def test_controlled_point_is_offset_ahead_and_centre_pose_inverts_it(poses, offset):
    """P is ``offset`` ahead of the axle centre along the heading (a sign, sin/cos or index slip
    would put every robot's controlled point, and so its discs and links, somewhere else), and
    centre_pose maps a batch of points back to their poses."""
    pose = np.array(poses)
    point = point_of(pose, offset)
    assert point.shape == (len(poses), 2)
    heading = np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=-1)
    np.testing.assert_allclose(point - pose[:, :2], offset * heading, atol=1e-9)
    back = centre_pose(point, pose[:, 2], offset)
    assert back.shape == (len(poses), 3)
    np.testing.assert_allclose(back, pose, atol=1e-9)


def test_controlled_point_of_a_robot_facing_north():
    np.testing.assert_allclose(point_of(np.array([1.0, 2.0, math.pi / 2]), 0.1), [1.0, 2.1], atol=1e-12)
    back = centre_pose(np.array([[1.0, 2.1]]), math.pi / 2, 0.1)
    np.testing.assert_allclose(back, [[1.0, 2.0, math.pi / 2]], atol=1e-12)
