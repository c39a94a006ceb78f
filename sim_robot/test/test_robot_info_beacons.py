"""The simulator's ``robot_info`` carries the diff-drive robot's system (issue 17).

The unicycle's ``time_step``, the ``bearing_noise`` and each beacon's covariance, read back
with :func:`og_planner.ros.conversions.landmarks_from_msg` (what the tracker's robot check
compares with a plan's problem); the new parameters set the true system. In-process, no
spinning (the node's own ``robot_info()``).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.msg')

from rclpy.parameter import Parameter

from og_planner.core.models.scenarios import load_scenario
from og_planner.ros import conversions

from sim_robot.sim_robot_node import SimRobotNode


def test_robot_info_of_the_range_bearing_robot(ros_context):
    scenario = load_scenario('diff_drive_range_bearing')
    robot = SimRobotNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='diff_drive_range_bearing'),
        Parameter('simulate_noise', value=False)])
    try:
        info = robot.robot_info()
        assert info.motion_model == 'unicycle' and info.time_step == 0.05
        assert info.observation_model == 'range_bearing' and info.state_dim == 3
        assert info.bearing_noise == scenario.bearing_noise
        positions, ids, covariances = conversions.landmarks_from_msg(info.landmarks)
        np.testing.assert_array_equal(positions, scenario.landmarks)
        np.testing.assert_array_equal(covariances, scenario.landmark_covariances)
        # The new parameters reconfigure the true system (and robot_info with it).
        [result] = robot.set_parameters([
            Parameter('landmark_covariances', value=[0.01, 0.0, 0.0, 0.01] * 3)])
        assert result.successful, result.reason
        assert conversions.landmarks_from_msg(robot.robot_info().landmarks)[2][0, 0, 0] == 0.01
        results = robot.set_parameters([Parameter('time_step', value=0.1),
                                        Parameter('bearing_noise', value=0.01)])
        assert all(r.successful for r in results), [r.reason for r in results]
        info = robot.robot_info()
        assert info.time_step == 0.1 and info.bearing_noise == 0.01
        assert robot.settings.problem.motion().dt == 0.1
        # Refused, naming the parameter: an anisotropic covariance of a beacon measured both
        # ways, a wrong count.
        for bad in ([0.01, 0.0, 0.0, 0.04] * 3, [0.01] * 5):
            [result] = robot.set_parameters([Parameter('landmark_covariances', value=bad)])
            assert not result.successful and 'landmark_covariances' in result.reason
    finally:
        robot.destroy_node()
