"""The tracker's continuous outputs: ``odometry/filtered`` and TF ``map -> odom``.

At ``publish_rate`` (default 30 Hz), whether an execution runs or not, in lockstep and in
timed mode (REP-105, robot_localization's outputs):

- ``odometry/filtered`` (``nav_msgs/msg/Odometry``, reliable, depth 10): frame ``map``
  (the tracker's ``frame_id``), child ``base_link``; the pose is the belief's mean (yaw
  ``theta`` for the unicycle, 0 for the single integrator) with the x, y, yaw block of the
  6 x 6 covariance from the belief's ``(x, y[, theta])`` covariance (the single
  integrator's yaw row and column are zero; z, roll and pitch, never estimated, get the
  variance :data:`~og_planner.ros.conversions.UNESTIMATED_VARIANCE`); the twist is the
  last control (unicycle ``linear.x = v``, ``angular.z = omega``; single integrator
  ``linear.x, linear.y = u / step_duration``);
- TF ``map -> odom`` on ``/tf`` (``tf2_msgs/msg/TFMessage``, reliable, depth 100):
  ``(map -> base_link) * (odom -> base_link)^-1``, the estimated pose composed with the
  inverse of the robot's odometry pose (from ``odom``, ``nav_msgs/msg/Odometry``: the
  nearest one at or before the stamp; the identity until one arrives), so that
  ``map -> odom -> base_link`` is the estimate.

The belief published is, in order of preference: the timed fusion's belief predicted to
the stamp (:meth:`BeliefSource.follow`), else the last belief held (:meth:`BeliefSource.hold`:
the last executed step, or the latest plan's prior); nothing before any. Stamps come from
the node's clock (``use_sim_time`` honoured); ``frame_prefix`` is prepended to every
frame id. No execution logic here.
"""
from __future__ import annotations

import bisect
import math
import threading
from collections import deque
from typing import Any, Callable, Deque, List, Optional, Tuple

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from og_planner.core.models.geometry import yaw_to_quaternion
from og_planner.ros.conversions import pose_with_covariance_to_msg, trajectory_from_msg
from og_planner.ros.field_values import flat

try:  # tf2_msgs: a ROS install has it (scripts/setup.sh builds it otherwise)
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - without it no TF is published
    TFMessage = None

__all__ = ['BeliefSource', 'ContinuousOutputs', 'OdometryHistory', 'compose', 'invert',
           'quaternion_yaw', 'twist_of_control']

#: Odometry poses kept for the ``map -> odom`` lookup (2 s at 50 Hz).
_ODOM_KEPT = 100

#: QoS of ``odometry/filtered``.
ODOMETRY_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                          durability=QoSDurabilityPolicy.VOLATILE)


def quaternion_yaw(q: Any) -> float:
    """Yaw [rad] of a quaternion (``x, y, z, w`` attributes), REP-103."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def compose(a: Tuple[float, float, float], b: Tuple[float, float, float]
            ) -> Tuple[float, float, float]:
    """Planar transform ``a * b`` of ``(x, y, yaw)`` poses."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def invert(a: Tuple[float, float, float]) -> Tuple[float, float, float]:
    """Planar inverse ``a^-1`` of an ``(x, y, yaw)`` pose."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2])


def twist_of_control(u: np.ndarray, motion_model: str, step_duration: float
                     ) -> Tuple[float, float, float]:
    """``(linear.x, linear.y, angular.z)`` of a control (the ``cmd_vel`` convention).

    Unicycle ``(v, omega)``; single integrator ``u / step_duration`` (its control is a
    displacement per step).
    """
    u = np.asarray(u, dtype=float).reshape(-1)
    if motion_model == 'unicycle':
        return float(u[0]), 0.0, float(u[1])
    return float(u[0]) / step_duration, float(u[1]) / step_duration, 0.0


class OdometryHistory:
    """The robot's odometry poses ``odom -> base_link`` by stamp (thread-safe)."""

    def __init__(self, kept: int = _ODOM_KEPT) -> None:
        self._lock = threading.Lock()
        self._stamps: Deque[float] = deque(maxlen=kept)
        self._poses: Deque[Tuple[float, float, float]] = deque(maxlen=kept)

    def add(self, stamp: float, pose: Tuple[float, float, float]) -> None:
        """Keep a pose (out-of-order stamps are dropped)."""
        with self._lock:
            if self._stamps and stamp < self._stamps[-1]:
                return
            self._stamps.append(float(stamp))
            self._poses.append(pose)

    def at(self, stamp: float) -> Tuple[float, float, float]:
        """Return the pose at or before ``stamp`` (else the oldest; identity when empty)."""
        with self._lock:
            if not self._stamps:
                return (0.0, 0.0, 0.0)
            i = bisect.bisect_right(list(self._stamps), float(stamp)) - 1
            return self._poses[max(i, 0)]


class BeliefSource:
    """What the continuous outputs publish: a followed fusion, else the last held belief.

    Thread-safe. ``follow(fn)``: ``fn(stamp) -> (x, cov, u)`` or None (the timed fusion
    predicted to the stamp); ``hold(x, cov, u)``: a fixed belief (the last executed step).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._follow: Optional[Callable[[float], Any]] = None
        self._held: Optional[Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]] = None

    def follow(self, fn: Optional[Callable[[float], Any]]) -> None:
        """Publish ``fn(stamp)`` from now on (None: the held belief again)."""
        with self._lock:
            self._follow = fn

    @property
    def holds(self) -> bool:
        """Whether a belief is held."""
        with self._lock:
            return self._held is not None

    def hold(self, x: np.ndarray, cov: np.ndarray, u: Optional[np.ndarray] = None) -> None:
        """Hold a belief (published while no fusion is followed)."""
        with self._lock:
            self._held = (np.array(x, dtype=float), np.array(cov, dtype=float),
                          None if u is None else np.array(u, dtype=float))

    def at(self, stamp: float) -> Optional[Tuple[np.ndarray, np.ndarray, Optional[np.ndarray]]]:
        """Return the belief to publish at ``stamp`` (None: none yet)."""
        with self._lock:
            fn, held = self._follow, self._held
        if fn is not None:
            out = fn(stamp)
            if out is not None:
                return out
        return held


class ContinuousOutputs:
    """Publishes ``odometry/filtered`` and TF ``map -> odom`` at ``publish_rate``.

    Parameters
    ----------
    node : rclpy.node.Node
        Creates the publishers, the ``odom`` subscription and the timer.
    publish_rate : float
        [Hz].
    frame_prefix : str
        Prepended to the frame ids.
    map_frame : str
        The tracker's ``frame_id`` (``map``).
    callback_group : optional
        Of the timer and the subscription.

    Attributes
    ----------
    source : BeliefSource
    odometry : OdometryHistory
    motion_model : str
        Of the beliefs published (set by the owner with each execution).
    step_duration : float
        Of the single integrator's twist (``1 / control_rate``).
    """

    def __init__(self, node: Any, publish_rate: float, frame_prefix: str = '',
                 map_frame: str = 'map', callback_group: Any = None) -> None:
        self._node = node
        self.frames = (frame_prefix + map_frame, frame_prefix + 'odom',
                       frame_prefix + 'base_link')
        self.source = BeliefSource()
        self.odometry = OdometryHistory()
        self.motion_model = ''
        self.step_duration = 1.0
        self._listeners: List[Callable[[Odometry], None]] = []
        self._odom_pub = node.create_publisher(Odometry, 'odometry/filtered', ODOMETRY_QOS)
        self._tf_pub = (node.create_publisher(TFMessage, '/tf', 100)
                        if TFMessage is not None else None)
        self._odom_sub = node.create_subscription(
            Odometry, 'odom', self._on_odom, qos_profile_sensor_data,
            callback_group=callback_group)
        self._timer = node.create_timer(1.0 / float(publish_rate), self.publish,
                                        callback_group=callback_group)

    def hold_step(self, estimate: np.ndarray, covariance: np.ndarray,
                  yaw_index: Optional[int]) -> None:
        """Hold an executed step's belief (``yaw_index`` 2: the unicycle's heading)."""
        self.motion_model = 'unicycle' if yaw_index is not None else 'single_integrator'
        self.source.hold(estimate, covariance)

    def hold_plan_prior(self, plan_msg: Any) -> None:
        """Hold a plan's prior belief until the first execution (nothing held yet)."""
        if self.source.holds:
            return
        try:
            problem, states, covs, _controls = trajectory_from_msg(plan_msg)
        except Exception:  # a malformed plan: the goal check reports it
            return
        if len(states):
            self.motion_model = problem.motion_model
            self.source.hold(states[0], covs[0])

    def add_listener(self, fn: Callable[[Odometry], None]) -> None:
        """Call ``fn(msg)`` with every ``odom`` message (the timed link's motion input)."""
        self._listeners.append(fn)

    def _on_odom(self, msg: Odometry) -> None:
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        p = msg.pose.pose
        self.odometry.add(stamp, (p.position.x, p.position.y, quaternion_yaw(p.orientation)))
        for fn in list(self._listeners):
            fn(msg)

    def publish(self) -> None:
        """Publish the belief at the node clock's now (nothing before any belief)."""
        now = self._node.get_clock().now()
        stamp = now.nanoseconds * 1e-9
        belief = self.source.at(stamp)
        if belief is None:
            return
        x, cov, u = belief
        heading = self.motion_model == 'unicycle' and x.size >= 3
        header_stamp = now.to_msg()
        pose = pose_with_covariance_to_msg(x, cov, header_stamp, self.frames[0],
                                           2 if heading else None)
        msg = Odometry()
        msg.header = pose.header
        msg.child_frame_id = self.frames[2]
        msg.pose = pose.pose
        if not heading:  # the single integrator: theta = 0 and a zero yaw row and column
            cov = np.asarray(pose.pose.covariance, dtype=float).reshape(6, 6)
            cov[5, :] = cov[:, 5] = 0.0
            msg.pose.covariance = flat(cov)
        if u is not None and u.size:
            vx, vy, wz = twist_of_control(u, self.motion_model or 'single_integrator',
                                          self.step_duration)
            msg.twist.twist.linear.x, msg.twist.twist.linear.y = vx, vy
            msg.twist.twist.angular.z = wz
        self._odom_pub.publish(msg)
        if self._tf_pub is None:
            return
        est = (float(x[0]), float(x[1]), float(x[2]) if heading else 0.0)
        m2o = compose(est, invert(self.odometry.at(stamp)))
        tf = TransformStamped()
        tf.header.stamp = header_stamp
        tf.header.frame_id, tf.child_frame_id = self.frames[0], self.frames[1]
        tf.transform.translation.x, tf.transform.translation.y = m2o[0], m2o[1]
        q = tf.transform.rotation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(m2o[2])
        self._tf_pub.publish(TFMessage(transforms=[tf]))
