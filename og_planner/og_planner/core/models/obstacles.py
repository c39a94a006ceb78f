"""Obstacles of the plane: discs, convex polygons, walls, and the map the planner keeps clear of.

A planning problem (:class:`~og_planner.core.models.problem.PlanningProblem`) may name
obstacles (field ``obstacles``) that the robot, a disc of radius ``r`` (``robot_radius``),
must not touch.  The planner keeps every planned belief clear of them by a chance
constraint (:mod:`og_planner.core.planning.obstacle_constraints`): at each step the
probability that the robot is in collision, under the planned Gaussian belief, is at most
``delta`` (``collision_probability``).  This module holds the geometry only, shared by the
planner, the Monte Carlo (which counts executed collisions) and the markers:

* :class:`Disc` - centre ``c``, radius ``rho``;
* :class:`ConvexPolygon` - vertices counter-clockwise; face ``j`` from vertex ``j`` to
  ``j + 1`` lies on the line ``a_j . p = b_j`` with outward unit normal ``a_j``, so that the
  interior is ``{p : a_j . p < b_j for all j}``;
* :func:`wall` - the rectangle of a wall segment of some thickness (a thin polygon);
* :class:`ObstacleMap` - the obstacles with ``r`` and ``delta``: signed distances,
  clearance, collision tests vectorized over any leading shape, the risk allocation
  ``delta / M`` per obstacle (Boole's inequality) and its Gaussian quantile ``kappa``, and
  the stacked discs and faces for vectorized constraint code.

Walls do not occlude the beacons: the observation model ignores obstacles.  numpy and
scipy only, no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Sequence, Tuple, Union

import numpy as np
from scipy.stats import norm

from og_planner.core.models.checks import as_float_array
from og_planner.core.models.errors import ProblemError

__all__ = [
    "Disc",
    "ConvexPolygon",
    "Obstacle",
    "ObstacleMap",
    "wall",
    "obstacle_from_dict",
    "MAX_OBSTACLES",
    "MAX_VERTICES",
    "DEFAULT_COLLISION_PROBABILITY",
]

#: Largest number of obstacles in one problem.
MAX_OBSTACLES = 500
#: Largest number of vertices of one polygon.
MAX_VERTICES = 64
#: Default bound ``delta`` on the per-step collision probability.
DEFAULT_COLLISION_PROBABILITY = 0.05
#: Largest magnitude of an obstacle coordinate or size [m] (the problem's ``MAX_COORDINATE``).
_MAX_COORDINATE = 1e6
#: Relative tolerance of the convexity test (cross products against the polygon's scale^2).
_CONVEX_TOL = 1e-12


def _point(name: str, value: Any) -> np.ndarray:
    """Return a finite 2-D point within +-1e6 m, or raise a ProblemError naming ``name``."""
    p = as_float_array(name, value)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ProblemError.for_field(name, value, "need a finite point [x, y]")
    if float(np.max(np.abs(p))) > _MAX_COORDINATE:
        raise ProblemError.for_field(name, value, f"must be within +-{_MAX_COORDINATE:g} m")
    return p


def _length(name: str, value: Any, allow_zero: bool = False) -> float:
    """Return a finite length ``> 0`` (or ``>= 0``) of at most 1e6 m, or raise ProblemError."""
    if isinstance(value, bool):
        raise ProblemError.for_field(name, value, "must be a number, not a boolean")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ProblemError.for_field(name, value, "must be a number") from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0) and v <= _MAX_COORDINATE
    if not ok:
        sign = ">= 0" if allow_zero else "> 0"
        raise ProblemError.for_field(name, value, f"must be finite, {sign} and <= "
                                                  f"{_MAX_COORDINATE:g} m")
    return v


@dataclass(frozen=True, eq=False)
class Disc:
    """A disc obstacle ``{p : ||p - c|| <= rho}``.

    Parameters
    ----------
    center : array_like, shape (2,)
        ``c`` [m].
    radius : float
        ``rho > 0`` [m].
    """

    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        """Check and convert the fields (ProblemError naming ``center`` / ``radius``)."""
        object.__setattr__(self, "center", _point("center", self.center))
        object.__setattr__(self, "radius", _length("radius", self.radius))

    def signed_distance(self, points: Any) -> np.ndarray:
        """Euclidean signed distance of ``points`` (..., 2) to the boundary (< 0 inside)."""
        d = np.asarray(points, dtype=float) - self.center
        return np.hypot(d[..., 0], d[..., 1]) - self.radius

    def to_dict(self) -> Dict[str, Any]:
        """``{type: disc, center: [x, y], radius: rho}``."""
        return {"type": "disc", "center": self.center.tolist(), "radius": float(self.radius)}


@dataclass(frozen=True, eq=False)
class ConvexPolygon:
    """A strictly convex polygon obstacle.

    Parameters
    ----------
    vertices : array_like, shape (V, 2)
        ``3 <= V <= MAX_VERTICES`` corners in order around the polygon (either sense; stored
        counter-clockwise).  Three consecutive collinear corners, repeated corners and
        non-convex outlines are refused.

    Attributes
    ----------
    normals : ndarray, shape (V, 2)
        Outward unit normal ``a_j`` of face ``j`` (from ``vertices[j]`` to
        ``vertices[(j + 1) % V]``).
    offsets : ndarray, shape (V,)
        ``b_j = a_j . vertices[j]``: face ``j`` lies on ``a_j . p = b_j``; the interior is
        ``a_j . p < b_j`` for every ``j``.
    """

    vertices: np.ndarray
    normals: np.ndarray = None  # type: ignore[assignment]
    offsets: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        """Check the outline, orient it counter-clockwise, compute the faces."""
        V = as_float_array("vertices", self.vertices)
        if V.ndim != 2 or V.shape[1] != 2 or not 3 <= V.shape[0] <= MAX_VERTICES:
            raise ProblemError.for_field(
                "vertices", self.vertices,
                f"need 3 to {MAX_VERTICES} corners [[x, y], ...]")
        if not np.all(np.isfinite(V)) or float(np.max(np.abs(V))) > _MAX_COORDINATE:
            raise ProblemError.for_field("vertices", self.vertices,
                                         f"corners must be finite and within "
                                         f"+-{_MAX_COORDINATE:g} m")
        E = np.roll(V, -1, axis=0) - V
        lengths = np.hypot(E[:, 0], E[:, 1])
        scale = float(np.max(lengths))
        if not scale > 0 or float(np.min(lengths)) <= _CONVEX_TOL * scale:
            raise ProblemError.for_field("vertices", self.vertices, "repeated corners")
        cross = E[:, 0] * np.roll(E, -1, axis=0)[:, 1] - E[:, 1] * np.roll(E, -1, axis=0)[:, 0]
        tol = _CONVEX_TOL * scale * scale
        if np.all(cross < -tol):  # clockwise: reverse
            V = V[::-1].copy()
            E = np.roll(V, -1, axis=0) - V
            lengths = np.hypot(E[:, 0], E[:, 1])
        elif not np.all(cross > tol):
            raise ProblemError.for_field(
                "vertices", self.vertices,
                "not a strictly convex polygon (a reflex or collinear corner); split a "
                "non-convex obstacle into convex parts")
        # the corners must also turn around only once (a star polygon has all turns positive)
        angles = np.arctan2(E[:, 1], E[:, 0])
        turns = np.mod(np.diff(np.r_[angles, angles[0]]), 2.0 * np.pi)
        if abs(float(turns.sum()) - 2.0 * np.pi) > 1e-6:
            raise ProblemError.for_field("vertices", self.vertices,
                                         "self-intersecting outline (turns more than once)")
        normals = np.stack([E[:, 1], -E[:, 0]], axis=1) / lengths[:, None]
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "normals", normals)
        object.__setattr__(self, "offsets", np.einsum("ji,ji->j", normals, V))

    def signed_distance(self, points: Any) -> np.ndarray:
        """Euclidean signed distance of ``points`` (..., 2) to the boundary (< 0 inside).

        Outside: the distance to the nearest edge segment; inside: minus the distance to
        the nearest face line (the same thing for a convex polygon).
        """
        P = np.asarray(points, dtype=float)
        V = self.vertices
        E = np.roll(V, -1, axis=0) - V  # (V, 2)
        rel = P[..., None, :] - V  # (..., V, 2)
        t = np.clip(np.einsum("...vi,vi->...v", rel, E) / np.einsum("vi,vi->v", E, E), 0.0, 1.0)
        gap = rel - t[..., None] * E
        outside = np.min(np.hypot(gap[..., 0], gap[..., 1]), axis=-1)
        margins = P @ self.normals.T - self.offsets  # (..., V), all < 0 inside
        depth = np.max(margins, axis=-1)
        return np.where(depth < 0.0, depth, outside)

    def to_dict(self) -> Dict[str, Any]:
        """``{type: polygon, vertices: [[x, y], ...]}`` (counter-clockwise)."""
        return {"type": "polygon", "vertices": self.vertices.tolist()}


#: One obstacle.
Obstacle = Union[Disc, ConvexPolygon]


def wall(start: Any, end: Any, thickness: float) -> ConvexPolygon:
    """Return the rectangle of a wall from ``start`` to ``end`` (centre line), ``thickness`` wide.

    Raises
    ------
    ProblemError
        Bad points, ``start == end`` or ``thickness <= 0``.
    """
    a, b = _point("start", start), _point("end", end)
    w = _length("thickness", thickness)
    d = b - a
    n = float(np.hypot(*d))
    if not n > 0:
        raise ProblemError.for_field("end", end, "a wall needs start != end")
    side = np.array([-d[1], d[0]]) / n * (0.5 * w)
    return ConvexPolygon(np.array([a - side, b - side, b + side, a + side]))


def obstacle_from_dict(d: Any, name: str = "obstacle") -> Obstacle:
    """Build an obstacle from its problem-file form.

    ``{type: disc, center: [x, y], radius: rho}``, ``{type: polygon, vertices: [[x, y],
    ...]}`` or ``{type: wall, start: [x, y], end: [x, y], thickness: t}`` (a polygon).

    Parameters
    ----------
    d : mapping
    name : str, optional
        The field name used in error messages (``obstacles[3]``).

    Raises
    ------
    ProblemError
        Not a mapping, an unknown type or key, a bad value (the message names
        ``<name>.<key>``).
    """
    if not isinstance(d, Mapping):
        raise ProblemError.for_field(name, d, "must be a mapping with a 'type' "
                                              "(disc, polygon or wall)")
    kind = d.get("type")
    keys = {"disc": ("center", "radius"), "polygon": ("vertices",),
            "wall": ("start", "end", "thickness")}
    if kind not in keys:
        raise ProblemError.for_field(f"{name}.type", kind, "must be disc, polygon or wall")
    extra = sorted(set(d) - set(keys[kind]) - {"type"})
    if extra:
        raise ProblemError.for_field(f"{name}.{extra[0]}", d[extra[0]],
                                     f"unknown key for a {kind}; expected {list(keys[kind])}")
    missing = [k for k in keys[kind] if k not in d]
    if missing:
        raise ProblemError(f"{name}.{missing[0]} = <missing>: required for a {kind}",
                           field=f"{name}.{missing[0]}")
    try:
        if kind == "disc":
            return Disc(d["center"], d["radius"])
        if kind == "polygon":
            return ConvexPolygon(d["vertices"])
        return wall(d["start"], d["end"], d["thickness"])
    except ProblemError as exc:
        raise ProblemError(f"{name}.{exc}", field=f"{name}.{exc.field}", value=exc.value) from None


@dataclass(frozen=True, eq=False)
class ObstacleMap:
    """The obstacles of a problem, the robot's radius and the collision-probability bound.

    Parameters
    ----------
    obstacles : sequence of Disc or ConvexPolygon
        At most :data:`MAX_OBSTACLES`.
    robot_radius : float, optional
        ``r >= 0`` [m] (default 0: a point robot).
    collision_probability : float, optional
        ``delta`` in ``(0, 0.5)`` (default :data:`DEFAULT_COLLISION_PROBABILITY`): at each step
        the probability that the robot is in collision must be at most ``delta``.

    Attributes
    ----------
    risk_per_obstacle : float
        ``delta / M``: by Boole's inequality the per-step collision probability is at most
        ``delta`` when each of the ``M`` obstacles is hit with probability at most ``delta / M``.
    quantile : float
        ``kappa = Phi^-1(1 - delta / M)`` (0 when there is no obstacle).
    """

    obstacles: Tuple[Obstacle, ...] = ()
    robot_radius: float = 0.0
    collision_probability: float = DEFAULT_COLLISION_PROBABILITY

    def __post_init__(self) -> None:
        """Check the fields (a ProblemError names the field)."""
        obs = tuple(self.obstacles)
        if len(obs) > MAX_OBSTACLES:
            raise ProblemError.for_field("obstacles", f"<{len(obs)} obstacles>",
                                         f"at most {MAX_OBSTACLES} allowed")
        for i, o in enumerate(obs):
            if not isinstance(o, (Disc, ConvexPolygon)):
                raise ProblemError.for_field(f"obstacles[{i}]", o,
                                             "must be a Disc or a ConvexPolygon")
        object.__setattr__(self, "obstacles", obs)
        object.__setattr__(self, "robot_radius", _length("robot_radius", self.robot_radius,
                                                         allow_zero=True))
        delta = self.collision_probability
        if isinstance(delta, bool) or not isinstance(delta, (int, float, np.floating)):
            raise ProblemError.for_field("collision_probability", delta, "must be a number")
        delta = float(delta)
        if not (math.isfinite(delta) and 0.0 < delta < 0.5):
            raise ProblemError.for_field("collision_probability", delta,
                                         "must be in (0, 0.5)")
        object.__setattr__(self, "collision_probability", delta)

    # -- risk allocation --------------------------------------------------------------------
    @property
    def empty(self) -> bool:
        """True when there is no obstacle (nothing anywhere changes then)."""
        return not self.obstacles

    @property
    def risk_per_obstacle(self) -> float:
        """``delta / M`` (``delta`` when there is no obstacle)."""
        return self.collision_probability / max(1, len(self.obstacles))

    @property
    def quantile(self) -> float:
        """``kappa = Phi^-1(1 - delta / M)``; 0 without obstacles."""
        if self.empty:
            return 0.0
        return float(norm.ppf(1.0 - self.risk_per_obstacle))

    # -- geometry ---------------------------------------------------------------------------
    def signed_distances(self, points: Any) -> np.ndarray:
        """Signed distance of ``points`` (..., 2) to every obstacle: shape (..., M)."""
        P = np.asarray(points, dtype=float)
        if self.empty:
            return np.zeros(P.shape[:-1] + (0,))
        return np.stack([o.signed_distance(P) for o in self.obstacles], axis=-1)

    def clearance(self, points: Any) -> np.ndarray:
        """``min_o signed_distance_o(p) - r`` for ``points`` (..., 2): shape (...,).

        Negative: the robot disc centred at ``p`` overlaps an obstacle.  ``+inf`` without
        obstacles.
        """
        P = np.asarray(points, dtype=float)
        if self.empty:
            return np.full(P.shape[:-1], np.inf)
        return np.min(self.signed_distances(P), axis=-1) - self.robot_radius

    def in_collision(self, points: Any) -> np.ndarray:
        """``clearance(points) < 0``: shape (...,) bool (the Monte Carlo's collision test)."""
        return self.clearance(points) < 0.0

    @property
    def discs(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked discs ``(centers (D, 2), radii (D,), owner (D,))`` (owner: obstacle index)."""
        idx = [i for i, o in enumerate(self.obstacles) if isinstance(o, Disc)]
        centers = np.array([self.obstacles[i].center for i in idx], dtype=float).reshape(-1, 2)
        radii = np.array([self.obstacles[i].radius for i in idx], dtype=float)
        return centers, radii, np.array(idx, dtype=int)

    @property
    def faces(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked polygon faces ``(normals (F, 2), offsets (F,), owner (F,))``."""
        normals, offsets, owner = [], [], []
        for i, o in enumerate(self.obstacles):
            if isinstance(o, ConvexPolygon):
                normals.append(o.normals)
                offsets.append(o.offsets)
                owner.append(np.full(o.offsets.size, i))
        if not normals:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int)
        return np.concatenate(normals), np.concatenate(offsets), np.concatenate(owner)

    # -- (de)serialisation ------------------------------------------------------------------
    def to_list(self) -> list:
        """Return the obstacles in their problem-file form (a list of dicts)."""
        return [o.to_dict() for o in self.obstacles]

    @classmethod
    def from_fields(cls, obstacles: Sequence[Any], robot_radius: float = 0.0,
                    collision_probability: float = DEFAULT_COLLISION_PROBABILITY
                    ) -> "ObstacleMap":
        """Build the map from problem fields: obstacles as objects or problem-file dicts."""
        built = []
        for i, o in enumerate(obstacles):
            built.append(o if isinstance(o, (Disc, ConvexPolygon))
                         else obstacle_from_dict(o, f"obstacles[{i}]"))
        return cls(tuple(built), robot_radius, collision_probability)
