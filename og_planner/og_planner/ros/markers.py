"""RViz messages of a plan: ``nav_msgs/Path`` and ``visualization_msgs/MarkerArray``.

The planner node publishes every accepted plan as a path (one ``PoseStamped`` per
planned mean x^p_t) and as markers for RViz, all in the map frame (REP-103/105):

========================  ==========================================================
namespace                 content
========================  ==========================================================
(none)                    a ``DELETEALL`` first, so markers of an older plan vanish
``landmarks``             one sphere per landmark (marker id = landmark id)
``landmark_discs``        a light, flat disc under each landmark; for a landmark whose
                          position is uncertain (``landmark_covariances``) the 1-σ
                          ellipse of its covariance instead
``landmark_labels``       the landmark id as text above it
``goal``                  a flat cylinder of radius r_g at the goal x_g
``path``                  the planned means x^p_{0:K} as a line strip
``covariance``            the 1-σ ellipse of the position block of P⁺_t at x^p_t,
                          t = 0..K (marker id = t); the plan's promised covariances
                          (those of its trajectory: ``lin_aware``'s own for a
                          ``lin_aware`` plan)
``heading``               the unicycle only (n = 3): an arrow at each planned pose
                          x^p_t along its heading θ^p_t (marker id = t)
``obstacles``             the problem's obstacles (marker id = obstacle index i of
                          ``PlanningProblem.obstacles``): a disc as a flat
                          ``CYLINDER``, a convex polygon (a wall) as a filled
                          ``TRIANGLE_LIST`` (a fan from its first corner)
``obstacle_outlines``     the boundary of each obstacle as a closed ``LINE_STRIP``
                          (marker id = i)
``obstacle_inflated``     with ``robot_radius`` r > 0: the outline of each obstacle
                          grown by r (marker id = i), the set the robot's centre must
                          stay out of (a polygon's: its offset faces joined by arcs)
========================  ==========================================================

The obstacle namespaces are there only for a problem with obstacles: the markers of an
obstacle-free problem are unchanged.

The path's poses carry the planned heading too (the identity orientation for the single
integrator). :func:`estimate_markers` draws a belief (the tracker's estimate): the 1-σ
ellipse of its position and, with a heading, an arrow along the mean heading between two
thin arrows at ±1σ of θ.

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
from og_planner.core.models.obstacles import Disc, Obstacle

#: Marker namespaces, one per kind of marker.
NS_LANDMARKS = 'landmarks'
NS_LANDMARK_DISCS = 'landmark_discs'
NS_LANDMARK_LABELS = 'landmark_labels'
NS_GOAL = 'goal'
NS_PATH = 'path'
NS_COVARIANCE = 'covariance'
NS_HEADING = 'heading'
NS_OBSTACLES = 'obstacles'
NS_OBSTACLE_OUTLINES = 'obstacle_outlines'
NS_OBSTACLE_INFLATED = 'obstacle_inflated'
#: The obstacle namespaces of :func:`plan_markers` (:func:`obstacle_markers`).
OBSTACLE_NAMESPACES = (NS_OBSTACLES, NS_OBSTACLE_OUTLINES, NS_OBSTACLE_INFLATED)
#: Every namespace of :func:`plan_markers` without obstacles (``heading`` for the unicycle
#: only); a problem with obstacles adds :data:`OBSTACLE_NAMESPACES`.
NAMESPACES = (NS_LANDMARKS, NS_LANDMARK_DISCS, NS_LANDMARK_LABELS, NS_GOAL, NS_PATH,
              NS_COVARIANCE, NS_HEADING)
#: Namespaces of :func:`estimate_markers`: the position ellipse and the heading arrows
#: (id 0 the mean heading, 1 and 2 at -1σ and +1σ of θ).
NS_ESTIMATE_COVARIANCE = 'estimate_covariance'
NS_ESTIMATE_HEADING = 'estimate_heading'

#: Height [m] of the flat markers (discs, goal region, ellipses).
FLAT_HEIGHT = 0.005
#: Smallest ellipse diameter [m] (RViz warns about, and hides, a zero scale).
MIN_SCALE = 1e-4
#: Height [m] of the obstacle fills (above the other flat markers: they stay visible).
OBSTACLE_HEIGHT = 0.01
#: Segments of a full circle in the outlines (discs and the arcs of inflated corners).
CIRCLE_SEGMENTS = 48

_LANDMARK_COLOR = (0.85, 0.33, 0.10, 1.0)
_DISC_COLOR = (0.85, 0.33, 0.10, 0.15)
_LABEL_COLOR = (0.1, 0.1, 0.1, 1.0)
_GOAL_COLOR = (0.13, 0.70, 0.30, 0.4)
_PATH_COLOR = (0.0, 0.45, 0.74, 1.0)
_COVARIANCE_COLOR = (0.0, 0.45, 0.74, 0.3)
_HEADING_COLOR = (0.0, 0.30, 0.55, 0.9)
_ESTIMATE_COLOR = (0.80, 0.10, 0.55, 0.35)
_ESTIMATE_HEADING_COLOR = (0.80, 0.10, 0.55, 1.0)
_ESTIMATE_SIGMA_COLOR = (0.80, 0.10, 0.55, 0.5)
_OBSTACLE_COLOR = (0.35, 0.35, 0.38, 0.85)
_OBSTACLE_OUTLINE_COLOR = (0.15, 0.15, 0.17, 1.0)
_OBSTACLE_INFLATED_COLOR = (0.80, 0.20, 0.20, 0.6)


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


def _ellipse(ns: str, marker_id: int, x: float, y: float, covariance: np.ndarray,
             n_sigma: float, frame_id: str, stamp: Optional[Time],
             rgba: Sequence[float]) -> Marker:
    """Build a flat cylinder: the ``n_sigma`` ellipse of a 2 x 2 covariance at ``(x, y)``."""
    semi_major, semi_minor, yaw = covariance_ellipse(covariance, n_sigma)
    ellipse = _marker(ns, marker_id, Marker.CYLINDER, frame_id, stamp, rgba)
    ellipse.pose.position.x, ellipse.pose.position.y = float(x), float(y)
    ellipse.pose.orientation = yaw_to_quaternion(yaw)
    # A cylinder's scale is its diameter along its local x and y axes.
    # RViz refuses a zero scale: a singular covariance gets a hairline axis.
    ellipse.scale.x = max(2.0 * semi_major, MIN_SCALE)
    ellipse.scale.y = max(2.0 * semi_minor, MIN_SCALE)
    ellipse.scale.z = FLAT_HEIGHT
    return ellipse


def _arrow(ns: str, marker_id: int, x: float, y: float, yaw: float, length: float,
           width: float, frame_id: str, stamp: Optional[Time], rgba: Sequence[float]) -> Marker:
    """Build an ARROW marker from ``(x, y)`` along ``yaw``, ``length`` long (pose and scale).

    The arrow's shaft is ``width`` thick and its head twice that (``scale.y``, ``scale.z``).
    """
    arrow = _marker(ns, marker_id, Marker.ARROW, frame_id, stamp, rgba)
    arrow.pose.position.x, arrow.pose.position.y = float(x), float(y)
    arrow.pose.position.z = FLAT_HEIGHT
    arrow.pose.orientation = yaw_to_quaternion(yaw)
    arrow.scale.x = max(float(length), MIN_SCALE)
    arrow.scale.y = max(float(width), MIN_SCALE)
    arrow.scale.z = max(2.0 * float(width), MIN_SCALE)
    return arrow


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
                 line_width: float = 0.02, n_sigma: float = 1.0,
                 landmark_covariances: Optional[np.ndarray] = None,
                 heading_length: Optional[float] = None,
                 obstacles: Sequence[Obstacle] = (),
                 robot_radius: float = 0.0) -> MarkerArray:
    """Markers of a plan: landmarks, goal region, path, covariance ellipses, headings, obstacles.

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
    landmark_covariances : ndarray, shape (L, 2, 2), optional
        Covariance of each landmark's true position (the problem's
        ``landmark_covariances``): a landmark with a non-zero one gets its ``n_sigma``
        ellipse in ``landmark_discs`` instead of the disc. None: every landmark known.
    heading_length : float, optional
        Length of the heading arrows [m] (unicycle states, n = 3); default: twice the
        mean planned step, within ``[2, 20] * line_width``.
    obstacles : sequence of Disc or ConvexPolygon, optional
        The problem's obstacles (:func:`obstacle_markers`; none by default).
    robot_radius : float, optional
        The robot's radius r: ``obstacle_inflated`` outlines when ``r > 0``.

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        A ``DELETEALL`` marker followed by the markers of :data:`NAMESPACES` (``heading``
        only for states with a heading, n = 3), then, with obstacles, those of
        :data:`OBSTACLE_NAMESPACES` (``obstacle_inflated`` only with ``robot_radius > 0``).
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

    beacon_covariances = (np.zeros((landmarks.shape[0], 2, 2)) if landmark_covariances is None
                          else np.asarray(landmark_covariances, dtype=float).reshape(-1, 2, 2))
    for lid, (x, y), beacon in zip(landmark_ids, landmarks, beacon_covariances):
        sphere = _marker(NS_LANDMARKS, int(lid), Marker.SPHERE, frame_id, stamp, _LANDMARK_COLOR)
        sphere.pose.position.x, sphere.pose.position.y = float(x), float(y)
        sphere.pose.position.z = 0.5 * landmark_size
        sphere.scale.x = sphere.scale.y = sphere.scale.z = float(landmark_size)
        out.markers.append(sphere)

        if np.any(beacon):
            disc = _ellipse(NS_LANDMARK_DISCS, int(lid), x, y, beacon, n_sigma, frame_id, stamp,
                            _DISC_COLOR)
        else:
            disc = _marker(NS_LANDMARK_DISCS, int(lid), Marker.CYLINDER, frame_id, stamp,
                           _DISC_COLOR)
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
        out.markers.append(_ellipse(NS_COVARIANCE, t, states[t, 0], states[t, 1],
                                    covariances[t, :2, :2], n_sigma, frame_id, stamp,
                                    _COVARIANCE_COLOR))

    if states.shape[1] == 3:
        length = (float(heading_length) if heading_length is not None
                  else _heading_length(states, line_width))
        for t in range(states.shape[0]):
            out.markers.append(_arrow(NS_HEADING, t, states[t, 0], states[t, 1],
                                      _heading(states, t), length, 0.5 * line_width, frame_id,
                                      stamp, _HEADING_COLOR))
    out.markers.extend(obstacle_markers(obstacles, robot_radius, frame_id, stamp,
                                        line_width).markers)
    return out


def obstacle_markers(obstacles: Sequence[Obstacle], robot_radius: float = 0.0,
                     frame_id: str = 'map', stamp: Optional[Time] = None,
                     line_width: float = 0.02) -> MarkerArray:
    """Markers of obstacles: fills, outlines and (``robot_radius > 0``) inflated outlines.

    Parameters
    ----------
    obstacles : sequence of Disc or ConvexPolygon
        The obstacles; obstacle ``i`` has marker id ``i`` in every namespace (stable: the
        same problem gives the same ids).
    robot_radius : float, optional
        ``r >= 0``: with ``r > 0`` each obstacle's outline grown by ``r``
        (``obstacle_inflated``).
    frame_id : str, optional
        Frame of every marker (the map frame).
    stamp : builtin_interfaces.msg.Time, optional
        Stamp of every marker (default zero).
    line_width : float, optional
        Width of the outlines [m].

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        ``obstacles``: a disc a flat ``CYLINDER`` (diameter ``2 rho``, height
        :data:`OBSTACLE_HEIGHT`), a polygon a ``TRIANGLE_LIST`` fan of ``V - 2`` triangles
        at height :data:`OBSTACLE_HEIGHT`; ``obstacle_outlines``: a closed ``LINE_STRIP``
        of the boundary (:data:`CIRCLE_SEGMENTS` segments for a disc, the corners for a
        polygon); ``obstacle_inflated``: a closed ``LINE_STRIP`` of the boundary of the
        set at distance ``r`` (a circle of radius ``rho + r``; a polygon's faces moved
        out by ``r`` joined by arcs around the corners). Empty without obstacles.
    """
    out = MarkerArray()
    r = float(robot_radius)
    for i, obstacle in enumerate(obstacles):
        if isinstance(obstacle, Disc):
            cx, cy = (float(v) for v in obstacle.center)
            fill = _marker(NS_OBSTACLES, i, Marker.CYLINDER, frame_id, stamp, _OBSTACLE_COLOR)
            fill.pose.position.x, fill.pose.position.y = cx, cy
            fill.pose.position.z = 0.5 * OBSTACLE_HEIGHT
            fill.scale.x = fill.scale.y = max(2.0 * float(obstacle.radius), MIN_SCALE)
            fill.scale.z = OBSTACLE_HEIGHT
            outline = _circle(np.array([cx, cy]), float(obstacle.radius))
            inflated = _circle(np.array([cx, cy]), float(obstacle.radius) + r)
        else:
            corners = np.asarray(obstacle.vertices, dtype=float)
            fill = _marker(NS_OBSTACLES, i, Marker.TRIANGLE_LIST, frame_id, stamp,
                           _OBSTACLE_COLOR)
            fill.scale.x = fill.scale.y = fill.scale.z = 1.0  # points are in metres
            for j in range(1, corners.shape[0] - 1):
                fill.points.extend(_point(p, OBSTACLE_HEIGHT)
                                   for p in (corners[0], corners[j], corners[j + 1]))
            outline = np.vstack([corners, corners[:1]])
            inflated = _inflated_polygon(corners, np.asarray(obstacle.normals), r)
        out.markers.append(fill)
        out.markers.append(_line_strip(NS_OBSTACLE_OUTLINES, i, outline, frame_id, stamp,
                                       line_width, _OBSTACLE_OUTLINE_COLOR))
        if r > 0.0:
            out.markers.append(_line_strip(NS_OBSTACLE_INFLATED, i, inflated, frame_id, stamp,
                                           0.5 * line_width, _OBSTACLE_INFLATED_COLOR))
    return out


def _point(p: Sequence[float], z: float = 0.0) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(z))


def _line_strip(ns: str, marker_id: int, points: np.ndarray, frame_id: str,
                stamp: Optional[Time], width: float, rgba: Sequence[float]) -> Marker:
    """Build a ``LINE_STRIP`` through ``points`` (N, 2) at height :data:`OBSTACLE_HEIGHT`."""
    line = _marker(ns, marker_id, Marker.LINE_STRIP, frame_id, stamp, rgba)
    line.scale.x = max(float(width), MIN_SCALE)
    line.points = [_point(p, OBSTACLE_HEIGHT) for p in points]
    return line


def _circle(center: np.ndarray, radius: float) -> np.ndarray:
    """Return the closed polyline of a circle: :data:`CIRCLE_SEGMENTS` + 1 points (N, 2)."""
    angles = np.linspace(0.0, 2.0 * np.pi, CIRCLE_SEGMENTS + 1)
    return center + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def _inflated_polygon(corners: np.ndarray, normals: np.ndarray, r: float) -> np.ndarray:
    """Return the closed outline of a convex polygon grown by ``r`` (Minkowski sum).

    Counter-clockwise ``corners`` (V, 2) with the outward ``normals`` (V, 2) of their faces
    (face j from corner j to j + 1): each face moved out by ``r``, and around corner j the
    arc of radius ``r`` from the normal of face j - 1 to that of face j (at least one
    segment, about :data:`CIRCLE_SEGMENTS` per full turn).
    """
    points = []
    count = corners.shape[0]
    for j in range(count):
        a0 = float(np.arctan2(normals[j - 1, 1], normals[j - 1, 0]))
        a1 = float(np.arctan2(normals[j, 1], normals[j, 0]))
        turn = (a1 - a0) % (2.0 * np.pi)
        steps = max(1, int(np.ceil(turn / (2.0 * np.pi) * CIRCLE_SEGMENTS)))
        angles = a0 + turn * np.linspace(0.0, 1.0, steps + 1)
        points.append(corners[j] + r * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    outline = np.vstack(points)
    return np.vstack([outline, outline[:1]])


def _heading_length(states: np.ndarray, line_width: float) -> float:
    """Twice the mean planned step [m], within ``[2, 20] * line_width``."""
    steps = np.hypot(*np.diff(states[:, :2], axis=0).T) if states.shape[0] > 1 else np.zeros(1)
    return float(np.clip(2.0 * float(np.mean(steps)), 2.0 * line_width, 20.0 * line_width))


def estimate_markers(mean: np.ndarray, covariance: np.ndarray, frame_id: str = 'map',
                     stamp: Optional[Time] = None, n_sigma: float = 1.0,
                     heading_index: Optional[int] = None, heading_length: float = 0.3,
                     line_width: float = 0.02) -> MarkerArray:
    """Markers of a belief ``N(mean, covariance)``: position ellipse and heading arrows.

    Parameters
    ----------
    mean : ndarray, shape (n,)
        The estimate; ``mean[:2]`` the position.
    covariance : ndarray, shape (n, n)
        Its covariance; the ellipse is the ``n_sigma`` one of the position block.
    frame_id : str, optional
        Frame of every marker.
    stamp : builtin_interfaces.msg.Time, optional
        Stamp of every marker (default zero).
    n_sigma : float, optional
        Standard deviations of the ellipse and of the heading spread (default 1).
    heading_index : int, optional
        State index of the heading θ (2 for the unicycle); None: no heading arrows.
    heading_length, line_width : float, optional
        Arrow length and shaft width [m].

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        ``estimate_covariance`` (id 0) and, with a heading, ``estimate_heading``: id 0
        along θ, ids 1 and 2 along ``θ - n_sigma σ_θ`` and ``θ + n_sigma σ_θ``
        (``σ_θ = sqrt(P_θθ)``, a spread above π drawn as π).
    """
    mean = np.asarray(mean, dtype=float).reshape(-1)
    covariance = np.asarray(covariance, dtype=float).reshape(mean.size, mean.size)
    out = MarkerArray()
    out.markers.append(_ellipse(NS_ESTIMATE_COVARIANCE, 0, mean[0], mean[1],
                                covariance[:2, :2], n_sigma, frame_id, stamp, _ESTIMATE_COLOR))
    if heading_index is not None:
        theta = float(mean[heading_index])
        spread = min(float(n_sigma) * float(np.sqrt(max(covariance[heading_index,
                                                                   heading_index], 0.0))),
                     float(np.pi))
        for marker_id, yaw, width, rgba in ((0, theta, line_width, _ESTIMATE_HEADING_COLOR),
                                            (1, theta - spread, 0.5 * line_width,
                                             _ESTIMATE_SIGMA_COLOR),
                                            (2, theta + spread, 0.5 * line_width,
                                             _ESTIMATE_SIGMA_COLOR)):
            out.markers.append(_arrow(NS_ESTIMATE_HEADING, marker_id, mean[0], mean[1], yaw,
                                      heading_length, width, frame_id, stamp, rgba))
    return out
