"""RViz messages of a plan: ``nav_msgs/Path`` and ``visualization_msgs/MarkerArray``.

The planner node publishes every accepted plan as a path (one ``PoseStamped`` per
planned mean x^p_t) and as markers for RViz, all in the map frame (REP-103/105):

========================  ==========================================================
namespace                 content
========================  ==========================================================
(none)                    a ``DELETEALL`` first, so markers of an older plan vanish
``landmarks``             one sphere per landmark (marker id = landmark id)
``landmark_discs``        a light, flat disc under each landmark
``landmark_labels``       the landmark id as text above it
``goal``                  a flat cylinder of radius r_g at the goal x_g
``path``                  the planned means x^p_{0:K} as a line strip
``covariance``            the 1-σ ellipse of the position block of P⁺_t at x^p_t,
                          t = 0..K (marker id = t); the plan's promised covariances
                          (those of its trajectory: ``lin_aware``'s own for a
                          ``lin_aware`` plan)
========================  ==========================================================

The ellipse geometry (:func:`og_planner.core.models.geometry.covariance_ellipse`) is plain numpy;
the module imports message classes only (no rclpy), so everything here is testable without a
ROS graph.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from og_planner.core.models import geometry
from og_planner.core.models.geometry import covariance_ellipse

#: Marker namespaces, one per kind of marker.
NS_LANDMARKS = 'landmarks'
NS_LANDMARK_DISCS = 'landmark_discs'
NS_LANDMARK_LABELS = 'landmark_labels'
NS_GOAL = 'goal'
NS_PATH = 'path'
NS_COVARIANCE = 'covariance'
NAMESPACES = (NS_LANDMARKS, NS_LANDMARK_DISCS, NS_LANDMARK_LABELS, NS_GOAL, NS_PATH,
              NS_COVARIANCE)

#: Height [m] of the flat markers (discs, goal region, ellipses).
FLAT_HEIGHT = 0.005
#: Smallest ellipse diameter [m] (RViz warns about, and hides, a zero scale).
MIN_SCALE = 1e-4

_LANDMARK_COLOR = (0.85, 0.33, 0.10, 1.0)
_DISC_COLOR = (0.85, 0.33, 0.10, 0.15)
_LABEL_COLOR = (0.1, 0.1, 0.1, 1.0)
_GOAL_COLOR = (0.13, 0.70, 0.30, 0.4)
_PATH_COLOR = (0.0, 0.45, 0.74, 1.0)
_COVARIANCE_COLOR = (0.0, 0.45, 0.74, 0.3)


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Build the quaternion message of a rotation by ``yaw`` [rad] about the z axis.

    The values are :func:`og_planner.core.models.geometry.yaw_to_quaternion`'s.
    """
    x, y, z, w = geometry.yaw_to_quaternion(yaw)
    return Quaternion(x=x, y=y, z=z, w=w)


def _color(rgba: Sequence[float]) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _marker(ns: str, marker_id: int, marker_type: int, frame_id: str, stamp: Optional[Time],
            rgba: Sequence[float]) -> Marker:
    marker = Marker()
    marker.header.frame_id = frame_id
    if stamp is not None:
        marker.header.stamp = stamp
    marker.ns = ns
    marker.id = int(marker_id)
    marker.type = marker_type
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.color = _color(rgba)
    marker.lifetime = Duration()  # 0 = forever
    return marker


def _heading(states: np.ndarray, t: int) -> float:
    """Yaw of pose t: the state's theta for the unicycle (n = 3), else 0."""
    return float(states[t, 2]) if states.shape[1] == 3 else 0.0


def plan_path(states: np.ndarray, frame_id: str = 'map', stamp: Optional[Time] = None) -> Path:
    """Build a ``nav_msgs/Path`` with one pose per planned mean x^p_t, t = 0..K.

    Parameters
    ----------
    states : ndarray, shape (K + 1, n)
        Planned means; the first two components are the planar position, and for
        n = 3 (unicycle) the third is the heading, used for the orientation.
    frame_id : str, optional
        Frame of the path and its poses.
    stamp : builtin_interfaces.msg.Time, optional
        Stamp of the path and its poses (default zero).

    Returns
    -------
    nav_msgs.msg.Path
    """
    states = np.asarray(states, dtype=float)
    path = Path()
    path.header.frame_id = frame_id
    if stamp is not None:
        path.header.stamp = stamp
    for t in range(states.shape[0]):
        pose = PoseStamped()
        pose.header = path.header
        pose.pose.position.x = float(states[t, 0])
        pose.pose.position.y = float(states[t, 1])
        pose.pose.orientation = yaw_to_quaternion(_heading(states, t))
        path.poses.append(pose)
    return path


def plan_markers(states: np.ndarray, covariances: np.ndarray, landmarks: np.ndarray,
                 landmark_ids: Sequence[int], goal: Sequence[float], goal_radius: float,
                 frame_id: str = 'map', stamp: Optional[Time] = None,
                 landmark_size: float = 0.08, disc_radius: float = 0.25,
                 line_width: float = 0.02, n_sigma: float = 1.0) -> MarkerArray:
    """Markers of a plan: landmarks, goal region, path and covariance ellipses.

    Parameters
    ----------
    states : ndarray, shape (K + 1, n)
        Planned means x^p_t.
    covariances : ndarray, shape (K + 1, n, n)
        Planned posterior covariances P⁺_t; the ellipses use the 2 x 2 position block.
    landmarks : ndarray, shape (L, 2)
        Landmark positions.
    landmark_ids : sequence of int, length L
        Landmark ids (the marker ids of the ``landmarks`` namespaces).
    goal : sequence of float, length 2
        Goal position x_g.
    goal_radius : float
        Goal radius r_g.
    frame_id : str, optional
        Frame of every marker.
    stamp : builtin_interfaces.msg.Time, optional
        Stamp of every marker (default zero).
    landmark_size, disc_radius, line_width : float, optional
        Sphere diameter, disc radius and path line width [m].
    n_sigma : float, optional
        Number of standard deviations of the ellipses (default 1).

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        A ``DELETEALL`` marker followed by the markers of :data:`NAMESPACES`.
    """
    states = np.asarray(states, dtype=float)
    covariances = np.asarray(covariances, dtype=float)
    landmarks = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    out = MarkerArray()

    clear = Marker()
    clear.header.frame_id = frame_id
    if stamp is not None:
        clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    out.markers.append(clear)

    for lid, (x, y) in zip(landmark_ids, landmarks):
        sphere = _marker(NS_LANDMARKS, int(lid), Marker.SPHERE, frame_id, stamp, _LANDMARK_COLOR)
        sphere.pose.position.x, sphere.pose.position.y = float(x), float(y)
        sphere.pose.position.z = 0.5 * landmark_size
        sphere.scale.x = sphere.scale.y = sphere.scale.z = float(landmark_size)
        out.markers.append(sphere)

        disc = _marker(NS_LANDMARK_DISCS, int(lid), Marker.CYLINDER, frame_id, stamp, _DISC_COLOR)
        disc.pose.position.x, disc.pose.position.y = float(x), float(y)
        disc.scale.x = disc.scale.y = 2.0 * float(disc_radius)
        disc.scale.z = FLAT_HEIGHT
        out.markers.append(disc)

        label = _marker(NS_LANDMARK_LABELS, int(lid), Marker.TEXT_VIEW_FACING, frame_id, stamp,
                        _LABEL_COLOR)
        label.pose.position.x, label.pose.position.y = float(x), float(y)
        label.pose.position.z = 2.0 * landmark_size
        label.scale.z = 1.2 * landmark_size
        label.text = f'L{int(lid)}'
        out.markers.append(label)

    goal_marker = _marker(NS_GOAL, 0, Marker.CYLINDER, frame_id, stamp, _GOAL_COLOR)
    goal_marker.pose.position.x, goal_marker.pose.position.y = float(goal[0]), float(goal[1])
    goal_marker.scale.x = goal_marker.scale.y = 2.0 * float(goal_radius)
    goal_marker.scale.z = FLAT_HEIGHT
    out.markers.append(goal_marker)

    line = _marker(NS_PATH, 0, Marker.LINE_STRIP, frame_id, stamp, _PATH_COLOR)
    line.scale.x = float(line_width)
    line.points = [Point(x=float(s[0]), y=float(s[1]), z=0.0) for s in states]
    out.markers.append(line)

    for t in range(states.shape[0]):
        semi_major, semi_minor, yaw = covariance_ellipse(covariances[t, :2, :2], n_sigma)
        ellipse = _marker(NS_COVARIANCE, t, Marker.CYLINDER, frame_id, stamp, _COVARIANCE_COLOR)
        ellipse.pose.position.x = float(states[t, 0])
        ellipse.pose.position.y = float(states[t, 1])
        ellipse.pose.orientation = yaw_to_quaternion(yaw)
        # A cylinder's scale is its diameter along its local x and y axes.
        # RViz refuses a zero scale: a singular covariance gets a hairline axis.
        ellipse.scale.x = max(2.0 * semi_major, MIN_SCALE)
        ellipse.scale.y = max(2.0 * semi_minor, MIN_SCALE)
        ellipse.scale.z = FLAT_HEIGHT
        out.markers.append(ellipse)
    return out
