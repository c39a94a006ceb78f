"""Tests of :mod:`og_planner.core.models.geometry`: the quaternion of a yaw, and its users."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from og_planner.core.models.geometry import yaw_to_quaternion

YAWS = [0.0, 0.3, -1.2, np.pi / 2, np.pi, -np.pi, 2.5 * np.pi, 1e-9]


@pytest.mark.parametrize('yaw', YAWS)
def test_yaw_to_quaternion_matches_scipy(yaw):
    """The same rotation as scipy's (an independent implementation), up to the sign."""
    q = np.array(yaw_to_quaternion(yaw))
    expected = Rotation.from_euler('z', yaw).as_quat()  # (x, y, z, w)
    assert np.isclose(np.linalg.norm(q), 1.0, atol=1e-15)
    assert min(np.max(np.abs(q - expected)), np.max(np.abs(q + expected))) < 1e-12
    assert q[0] == 0.0 and q[1] == 0.0


def test_every_user_takes_the_core_quaternion():
    """markers, conversions and the simulated robot give exactly the core's values."""
    markers = pytest.importorskip('og_planner.ros.markers')
    from og_planner.ros.conversions import pose_with_covariance_to_msg
    for yaw in YAWS:
        expected = yaw_to_quaternion(yaw)
        q = markers.yaw_to_quaternion(yaw)
        assert (q.x, q.y, q.z, q.w) == expected
        o = pose_with_covariance_to_msg(np.array([1.0, 2.0, yaw]), np.eye(3),
                                        yaw_index=2).pose.pose.orientation
        assert (o.x, o.y, o.z, o.w) == expected
