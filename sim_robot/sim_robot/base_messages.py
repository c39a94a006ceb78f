"""Messages of the simulated base: wheel odometry, its transform, and ``cmd_vel`` in.

Conversions only (the model is :mod:`og_planner.core.execution.base_driver`):
:func:`odometry_msg` (``nav_msgs/Odometry`` of an
:class:`~og_planner.core.execution.base_driver.OdometrySample`), :func:`odometry_transform`
(the same pose as ``geometry_msgs/TransformStamped`` ``odom -> base_link``) and
:func:`twist_values` (the six numbers of a ``Twist`` / ``TwistStamped``).

Covariances (6 x 6, row-major, order x, y, z, roll, pitch, yaw): the pose's x, y (and yaw
for the unicycle) block is the dead-reckoned covariance; the twist's modelled components
(``linear.x`` and ``angular.z`` for the unicycle, ``linear.x`` and ``linear.y`` for the
single integrator) get their noise variances. Every other axis gets
:data:`og_planner.ros.conversions.UNESTIMATED_VARIANCE` (1e6) with zero cross terms, the
convention of the tracker's ``estimate`` (a large variance marks an axis not measured).
"""
from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry

from og_planner.core.execution.base_driver import OdometrySample
from og_planner.ros import conversions
from og_planner.ros.field_values import flat

__all__ = ['odometry_msg', 'odometry_transform', 'twist_values']


def odometry_msg(sample: OdometrySample, motion_model: str, stamp: Time, frame_id: str,
                 child_frame_id: str) -> Odometry:
    """Return the ``nav_msgs/Odometry`` of a sample (pose in ``frame_id``, twist in the child).

    Parameters
    ----------
    sample : OdometrySample
    motion_model : str
        ``unicycle`` (the pose has a yaw) or ``single_integrator``.
    stamp : builtin_interfaces/Time
    frame_id, child_frame_id : str
        ``odom`` and ``base_link`` (with the robot's ``frame_prefix``).
    """
    unicycle = motion_model == 'unicycle'
    pose = conversions.pose_with_covariance_to_msg(
        sample.pose, sample.covariance, stamp=stamp, frame_id=frame_id,
        yaw_index=2 if unicycle else None)
    msg = Odometry()
    msg.header = pose.header
    msg.child_frame_id = child_frame_id
    msg.pose = pose.pose
    vx, vy, wz = sample.twist
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(vx), float(vy)
    msg.twist.twist.angular.z = float(wz)
    axes = (0, 5) if unicycle else (0, 1)
    cov = np.diag([conversions.UNESTIMATED_VARIANCE] * 6)
    cov[axes[0], axes[0]], cov[axes[1], axes[1]] = sample.twist_variance
    msg.twist.covariance = flat(cov)
    return msg


def odometry_transform(odometry: Odometry) -> TransformStamped:
    """Return the transform ``odometry.header.frame_id -> child_frame_id`` of its pose."""
    tf = TransformStamped()
    tf.header = odometry.header
    tf.child_frame_id = odometry.child_frame_id
    p = odometry.pose.pose.position
    tf.transform.translation.x, tf.transform.translation.y = p.x, p.y
    tf.transform.translation.z = p.z
    tf.transform.rotation = odometry.pose.pose.orientation
    return tf


def twist_values(msg: Any) -> Tuple[float, float, float, float, float, float]:
    """Return ``(linear.x, y, z, angular.x, y, z)`` of a ``Twist`` or ``TwistStamped``."""
    twist = getattr(msg, 'twist', msg)
    return (twist.linear.x, twist.linear.y, twist.linear.z,
            twist.angular.x, twist.angular.y, twist.angular.z)
