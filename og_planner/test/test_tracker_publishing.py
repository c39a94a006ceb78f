"""Tests of :mod:`og_planner.tracker.publishing` and the pure parts of :mod:`.timed`.

The planar transforms against homogeneous matrices, ``map -> odom`` composed back to the
estimate, the odometry history's lookup, the twist of a control and the control of a twist.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from nav_msgs.msg import Odometry

from og_planner.tracker.publishing import (OdometryHistory, compose, invert,
                                           quaternion_yaw, twist_of_control)
from og_planner.tracker.timed import TimedLink, twist_control
from og_planner.core.models.geometry import yaw_to_quaternion


def _matrix(p):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0.0, 0.0, 1.0]])


def test_compose_and_invert_are_the_homogeneous_products():
    a, b = (1.0, -2.0, 0.7), (0.3, 0.4, -1.9)
    np.testing.assert_allclose(_matrix(compose(a, b)), _matrix(a) @ _matrix(b), atol=1e-12)
    np.testing.assert_allclose(_matrix(invert(a)), np.linalg.inv(_matrix(a)), atol=1e-12)
    # map -> odom = estimate * odom^-1, so map -> odom -> base_link is the estimate
    estimate, odom = (2.0, 1.0, 0.4), (0.5, -0.2, 0.1)
    m2o = compose(estimate, invert(odom))
    np.testing.assert_allclose(compose(m2o, odom), estimate, atol=1e-12)


def test_quaternion_yaw_inverts_yaw_to_quaternion():
    class Q:
        pass
    for yaw in (-3.0, -0.5, 0.0, 1.2, 3.1):
        q = Q()
        q.x, q.y, q.z, q.w = yaw_to_quaternion(yaw)
        assert quaternion_yaw(q) == pytest.approx(yaw, abs=1e-12)


def test_odometry_history_takes_the_nearest_earlier_pose():
    h = OdometryHistory(kept=3)
    assert h.at(5.0) == (0.0, 0.0, 0.0)  # identity until one arrives
    for t in (1.0, 2.0, 3.0, 4.0):
        h.add(t, (t, 0.0, 0.0))
    h.add(2.5, (99.0, 0.0, 0.0))  # out of order: dropped
    assert h.at(3.5) == (3.0, 0.0, 0.0)
    assert h.at(4.0) == (4.0, 0.0, 0.0)
    assert h.at(0.5) == (2.0, 0.0, 0.0)  # older than kept: the oldest


def test_twists_and_controls():
    assert twist_of_control(np.array([0.5, 0.2]), 'unicycle', 1.0) == (0.5, 0.0, 0.2)
    assert twist_of_control(np.array([0.1, -0.2]), 'single_integrator', 0.05) == \
        pytest.approx((2.0, -4.0, 0.0))
    msg = Odometry()
    msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = 2.0, -4.0, 0.3
    cov = np.zeros((6, 6))
    cov[0, 0], cov[1, 1], cov[5, 5], cov[0, 5], cov[5, 0] = 0.04, 0.09, 0.01, 0.001, 0.001
    msg.twist.covariance = cov.reshape(-1).tolist()
    u, c = twist_control(msg, 'single_integrator', 0.05)
    np.testing.assert_allclose(u, [0.1, -0.2])
    np.testing.assert_allclose(c, np.diag([0.04, 0.09]) * 0.05 ** 2)
    u, c = twist_control(msg, 'unicycle', 1.0)
    np.testing.assert_allclose(u, [2.0, 0.3])
    np.testing.assert_allclose(c, [[0.04, 0.001], [0.001, 0.01]])


def test_execution_mode():
    class Info:
        mode = 'timed'
    assert TimedLink.mode('auto', Info()) == 'timed'
    assert TimedLink.mode('auto', None) == 'lockstep'
    assert TimedLink.mode('lockstep', Info()) == 'lockstep'
    assert TimedLink.mode('timed', None) == 'timed'
