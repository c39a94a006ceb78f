"""The scenario library (issue 18): named problems with walls and beacons, and a seeded generator.

The library's problems are YAML problem files shipped inside this package
(``og_planner/core/models/scenario_library/<name>.yaml``, read with :mod:`importlib.resources`;
setup.py also installs them to ``share/og_planner/scenarios/``), each commented with what it
tests. A name starts with its kind (:data:`KINDS`):

* ``room_*`` - one to three rooms with doors (walls as thin polygons);
* ``corridor_*`` - straight, L-, U- and S-shaped corridors;
* ``beacon_line_*`` - beacons on a line: range-only measurements cannot tell a position
  from its mirror image across the line;
* ``beacon_field_*`` - sparse and dense beacon fields, some with pillars (discs);
* ``long_horizon_*`` - single-integrator tours with ``K = 200 .. 500``;
* ``diff_drive_*`` - the unicycle (``dt`` 0.05 .. 0.2 s) in rooms, corridors and fields.

Every problem carries a feasible initial path (``initial_waypoints`` through the doors for
the single integrator, ``initial_controls`` of turn-drive segments for the unicycle,
:func:`turn_drive_controls`) that keeps the robot disc clear of every obstacle
(:func:`initial_path_clearance`), within the control bound, and ending in the goal disc.

:func:`generate` builds problems of the same kinds from a seed
(``numpy.random.default_rng(seed)``): the same seed and options give the same problem, and
every generated problem is valid by construction (start and goal clear, the initial path
collision-free with a margin, the goal reached), with a bounded number of retries.
:func:`~og_planner.core.models.scenarios.load_scenario` loads library problems by name.
numpy only (and PyYAML through the problem parser), no rclpy.
"""

from __future__ import annotations

import math
from importlib import resources
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.obstacles import Disc, Obstacle, wall
from og_planner.core.models.problem import PlanningProblem, controls_from_path
from og_planner.core.models.problem_text import problem_from_text

__all__ = [
    "KINDS",
    "LIBRARY",
    "GENERATED",
    "library_kind",
    "library_text",
    "library_description",
    "load_library_problem",
    "generate",
    "generator_options",
    "turn_drive_controls",
    "initial_path_clearance",
    "initial_path_positions",
    "MIN_PATH_CLEARANCE",
    "MIN_BEACON_DISTANCE",
]

#: The kinds of problems, the prefixes of the library's names and the generator's kinds.
KINDS = ("room", "corridor", "beacon_line", "beacon_field", "long_horizon", "diff_drive")

#: The library's problems (files ``scenario_library/<name>.yaml``), grouped by kind.
LIBRARY = (
    # rooms with doors
    "room_one_door",
    "room_one_door_range_squared",
    "room_narrow_door",
    "room_two_rooms",
    "room_three_rooms",
    "room_far_beacons",
    "room_range_bearing",
    "room_generated_seed7",
    # corridors
    "corridor_straight",
    "corridor_l_turn",
    "corridor_u_turn",
    "corridor_s_bend",
    "corridor_generated_seed3",
    # beacons on a line (mirror-image ambiguity)
    "beacon_line_two",
    "beacon_line_three_parallel",
    "beacon_line_crossing",
    "beacon_line_range_squared",
    "beacon_line_broken_symmetry",
    # beacon fields
    "beacon_field_single_beacon",
    "beacon_field_sparse",
    "beacon_field_dense_grid",
    "beacon_field_distance_noise",
    "beacon_field_pillars",
    "beacon_field_range_bearing",
    "beacon_field_generated_seed11",
    # long horizons
    "long_horizon_tour_200",
    "long_horizon_rooms_240",
    "long_horizon_line_300",
    "long_horizon_far_500",
    # diff-drive
    "diff_drive_door",
    "diff_drive_corridor",
    "diff_drive_u_turn",
    "diff_drive_pillars_range_bearing",
    "diff_drive_fine_dt",
    "diff_drive_generated_seed5",
)

#: Library problems saved from :func:`generate` (name -> (kind, seed)); the rest are
#: hand-designed.
GENERATED = {
    "room_generated_seed7": ("room", 7),
    "corridor_generated_seed3": ("corridor", 3),
    "beacon_field_generated_seed11": ("beacon_field", 11),
    "diff_drive_generated_seed5": ("diff_drive", 5),
}

#: The clearance [m] (beyond the robot radius) that the generator demands of the start, the
#: goal and every point of the initial path.
MIN_PATH_CLEARANCE = 0.2
#: The smallest distance [m] between the generator's initial path and a beacon (a range's
#: Jacobian is undefined at its beacon).
MIN_BEACON_DISTANCE = 0.3

_DATA_DIR = "scenario_library"
#: Attempts of one :func:`generate` call before it gives up.
_MAX_TRIES = 50
#: Initial controls use at most this fraction of the control bound (an interior start).
_BOUND_USE = 0.75
#: Points sampled per step of the initial path by the clearance check.
_SAMPLES_PER_STEP = 8


# -- the library's files ---------------------------------------------------------------------
def library_kind(name: str) -> str:
    """Return the kind of a library problem (the :data:`KINDS` entry its name starts with).

    Raises
    ------
    ProblemError
        ``name`` not in :data:`LIBRARY`.
    """
    _check_library_name(name)
    return max((k for k in KINDS if name.startswith(k + "_")), key=len)


def _check_library_name(name: str) -> None:
    if name not in LIBRARY:
        raise ProblemError.for_field(
            "scenario", name, f"not a library problem ({len(LIBRARY)} known: og-scenarios list)")


def library_text(name: str) -> str:
    """Return the YAML text of library problem ``name`` (comments included).

    Raises
    ------
    ProblemError
        Unknown name.
    """
    _check_library_name(name)
    return (resources.files(__package__) / _DATA_DIR / f"{name}.yaml").read_text(encoding="utf-8")


def library_description(name: str) -> str:
    """Return the one-line ``description`` of library problem ``name``."""
    import yaml  # a declared dependency (the problem parser needs it too)

    return str(yaml.safe_load(library_text(name)).get("description", ""))


def load_library_problem(name: str) -> PlanningProblem:
    """Load and validate library problem ``name`` (one of :data:`LIBRARY`).

    Raises
    ------
    ProblemError
        Unknown name or invalid content.
    """
    return problem_from_text(library_text(name), source=f"{name}.yaml").validate()


# -- initial paths -----------------------------------------------------------------------------
def turn_drive_controls(pose: Sequence[float], waypoints: Sequence[Sequence[float]], dt: float,
                        speed: float, turn_rate: float) -> np.ndarray:
    """Unicycle controls that turn on the spot toward each waypoint, then drive straight to it.

    For each waypoint in turn: ``n = ceil(|turn| / (turn_rate dt))`` steps of
    ``(v, omega) = (0, turn / (n dt))`` (``turn`` the heading change wrapped to ``(-pi, pi]``),
    then ``m = ceil(d / (speed dt))`` steps of ``(d / (m dt), 0)`` over the distance ``d``.
    The position moves along the straight segments between the waypoints only, so the
    path is collision-free when those segments are; ``|v| <= speed``, ``|omega| <= turn_rate``.

    Parameters
    ----------
    pose : sequence of 3 floats
        Start ``(x, y, theta)``.
    waypoints : sequence of (x, y)
        The points to visit, the last being the goal.
    dt : float
        The unicycle's time step [s].
    speed, turn_rate : float
        Largest ``|v|`` [m/s] and ``|omega|`` [rad/s], both ``> 0``.

    Returns
    -------
    ndarray, shape (K, 2)
    """
    x = np.array(pose[:2], dtype=float)
    theta = float(pose[2])
    rows: List[Tuple[float, float]] = []
    for wp in np.asarray(waypoints, dtype=float):
        delta = wp - x
        dist = float(np.hypot(*delta))
        if dist < 1e-12:
            continue
        turn = (math.atan2(delta[1], delta[0]) - theta + math.pi) % (2.0 * math.pi) - math.pi
        if abs(turn) > 1e-12:
            n = max(1, math.ceil(abs(turn) / (turn_rate * dt) - 1e-9))
            rows += [(0.0, turn / (n * dt))] * n
        m = max(1, math.ceil(dist / (speed * dt) - 1e-9))
        rows += [(dist / (m * dt), 0.0)] * m
        theta += turn
        x = wp
    return np.array(rows, dtype=float).reshape(-1, 2)


def initial_path_positions(problem: PlanningProblem, controls: Optional[Any] = None,
                           samples_per_step: int = _SAMPLES_PER_STEP) -> np.ndarray:
    """Positions along the rolled-out initial path: the states and points between them.

    The mean path ``x_{t+1} = f(x_t, u_t)`` from ``start_mean`` under ``controls`` (default
    :meth:`PlanningProblem.initial_guess`), with ``samples_per_step - 1`` points on each
    segment between consecutive positions (the motion within a step is the straight chord
    for both motion models: the unicycle drives on its heading of the step start).

    Returns
    -------
    ndarray, shape (K * samples_per_step + 1, 2)
    """
    U = problem.initial_guess() if controls is None else np.asarray(controls, dtype=float)
    X = problem.motion().rollout(problem.start_mean, U)[:, :2]
    s = np.arange(samples_per_step) / samples_per_step
    inner = X[:-1, None, :] + s[None, :, None] * (X[1:] - X[:-1])[:, None, :]
    return np.concatenate([inner.reshape(-1, 2), X[-1:]], axis=0)


def initial_path_clearance(problem: PlanningProblem, controls: Optional[Any] = None) -> float:
    """Return the smallest obstacle clearance along the initial path.

    :meth:`ObstacleMap.clearance` at :func:`initial_path_positions`.

    Negative: the robot disc touches an obstacle somewhere on the path; ``inf`` without
    obstacles.
    """
    omap = problem.obstacle_map()
    return float(np.min(omap.clearance(initial_path_positions(problem, controls))))


# -- the generator -----------------------------------------------------------------------------
#: The options of each kind (besides the common ones, :data:`_COMMON_OPTIONS`).
_KIND_OPTIONS: Dict[str, Tuple[str, ...]] = {
    "room": ("rooms", "door_width", "motion", "dt"),
    "corridor": ("legs", "width", "motion", "dt"),
    "beacon_line": ("cross",),
    "beacon_field": ("density", "pillars"),
    "long_horizon": ("tour_points",),
    "diff_drive": ("dt", "pillars"),
}
_COMMON_OPTIONS = ("name", "beacons", "observation", "horizon", "robot_radius",
                   "collision_probability")
_OBSERVATIONS = ("range", "range_squared", "range_bearing")


def generator_options(kind: str) -> Tuple[str, ...]:
    """Return the option names :func:`generate` accepts for ``kind``."""
    _check_kind(kind)
    return _COMMON_OPTIONS + _KIND_OPTIONS[kind]


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ProblemError.for_field("kind", kind, f"unknown kind; expected one of {KINDS}")


class _Draft:
    """What a kind's layout function returns: the geometry of one problem."""

    def __init__(self, waypoints: Any, beacons: Any, obstacles: Sequence[Obstacle] = (),
                 heading: float = 0.0):
        self.waypoints = np.asarray(waypoints, dtype=float)  # start, ..., goal
        self.beacons = np.asarray(beacons, dtype=float)
        self.obstacles = tuple(obstacles)
        self.heading = float(heading)


def generate(kind: str, seed: int, **options: Any) -> PlanningProblem:
    """Generate a valid problem of ``kind`` from ``seed`` (deterministic in both).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed and options give the same
        problem.
    **options
        Override what is otherwise drawn (:func:`generator_options`). Common:
        ``name`` (default ``<kind>_seed<seed>``), ``beacons`` (L), ``observation``
        (``range``, ``range_squared``, ``range_bearing``), ``horizon`` (K; single
        integrator), ``robot_radius``, ``collision_probability``. ``room``: ``rooms``
        (1-3), ``door_width`` [m], ``motion`` (``single_integrator`` or ``unicycle``),
        ``dt``; ``corridor``: ``legs`` (1-3), ``width`` (free width [m]), ``motion``,
        ``dt``; ``beacon_line``: ``cross`` (bool: the path crosses the line);
        ``beacon_field``: ``density`` (``sparse`` or ``dense``), ``pillars`` (discs);
        ``long_horizon``: ``tour_points``; ``diff_drive``: ``dt``, ``pillars``.

    Returns
    -------
    PlanningProblem
        Validated; the start and goal clear of every obstacle by at least
        :data:`MIN_PATH_CLEARANCE` beyond the robot radius, the initial path too
        (:func:`initial_path_clearance`), the path at least :data:`MIN_BEACON_DISTANCE`
        from every beacon, its controls within ``0.75 r_u``, its end in the goal disc.

    Raises
    ------
    ProblemError
        Unknown kind or option, a bad option value, or no valid problem within the
        bounded number of attempts (options that cannot be met).
    """
    _check_kind(kind)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ProblemError.for_field("seed", seed, "must be an integer >= 0")
    allowed = generator_options(kind)
    for key in options:
        if key not in allowed:
            raise ProblemError.for_field(key, options[key],
                                         f"unknown option for kind {kind}; expected {allowed}")
    rng = np.random.default_rng(int(seed))
    layout = _LAYOUTS[kind]
    last: Optional[ProblemError] = None
    for _ in range(_MAX_TRIES):
        try:
            draft, motion, dt = layout(rng, options)
            problem = _assemble(kind, int(seed), rng, draft, motion, dt, options)
            _check_generated(problem)
            return problem
        except _RetryError as exc:
            last = ProblemError(str(exc))
    raise ProblemError.for_field(
        "options", options, f"no valid {kind} problem in {_MAX_TRIES} attempts ({last})")


class _RetryError(Exception):
    """A drawn layout is not valid: draw again."""


def _option(options: Dict[str, Any], key: str, draw: Callable[[], Any]) -> Any:
    return options[key] if key in options else draw()


def _choice(rng: np.random.Generator, values: Sequence[Any]) -> Any:
    return values[int(rng.integers(len(values)))]


def _int_option(options: Dict[str, Any], key: str, low: int, high: int,
                draw: Callable[[], Any]) -> int:
    value = _option(options, key, draw)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not low <= value <= high:
        raise ProblemError.for_field(key, value, f"must be an integer in [{low}, {high}]")
    return int(value)


def _float_option(options: Dict[str, Any], key: str, low: float, high: float,
                  draw: Callable[[], Any]) -> float:
    value = _option(options, key, draw)
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.floating))
    if not ok or not low <= float(value) <= high:
        raise ProblemError.for_field(key, value, f"must be a number in [{low:g}, {high:g}]")
    return float(value)


def _motion_option(rng: np.random.Generator, options: Dict[str, Any],
                   default: str = "single_integrator") -> Tuple[str, float]:
    motion = _option(options, "motion", lambda: default)
    if motion not in ("single_integrator", "unicycle"):
        raise ProblemError.for_field("motion", motion,
                                     "must be single_integrator or unicycle")
    dt = _float_option(options, "dt", 0.05, 0.2, lambda: _choice(rng, (0.1, 0.2)))
    return motion, dt


def _wall_box(x0: float, y0: float, x1: float, y1: float, t: float) -> List[Obstacle]:
    """Return the bottom, top and left walls of the box ``[x0, x1] x [y0, y1]`` (corners closed)."""
    h = 0.5 * t
    return [wall([x0 - h, y0], [x1 + h, y0], t), wall([x0 - h, y1], [x1 + h, y1], t),
            wall([x0, y0 - h], [x0, y1 + h], t)]


def _door_wall(x: float, y0: float, y1: float, y: float, door_w: float,
               t: float) -> List[Obstacle]:
    """Return a vertical wall at ``x`` from ``y0`` to ``y1``, a door ``door_w`` wide at ``y``."""
    h = 0.5 * t
    return [wall([x, y0 - h], [x, y - 0.5 * door_w], t),
            wall([x, y + 0.5 * door_w], [x, y1 + h], t)]


def _room_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw rooms in a row, each left through a door in its right wall; the goal is outside."""
    n = _int_option(options, "rooms", 1, 3, lambda: int(rng.integers(1, 4)))
    door_w = _float_option(options, "door_width", 0.6, 2.0, lambda: rng.uniform(0.9, 1.2))
    motion, dt = _motion_option(rng, options)
    t, a = 0.1, 0.5  # wall thickness, approach distance before/after a door
    height = rng.uniform(2.5, 3.5)
    widths = rng.uniform(2.5, 3.5, size=n)
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    if door_w + 1.0 > height:
        raise _RetryError("door wider than the wall")
    obstacles = _wall_box(0.0, 0.0, xs[-1], height, t)
    doors = rng.uniform(0.5 * door_w + 0.5, height - 0.5 * door_w - 0.5, size=n)
    waypoints = [[rng.uniform(0.7, widths[0] - 0.9), rng.uniform(0.7, height - 0.7)]]
    for i in range(n):
        obstacles += _door_wall(xs[i + 1], 0.0, height, doors[i], door_w, t)
        waypoints += [[xs[i + 1] - a, doors[i]], [xs[i + 1] + a, doors[i]]]
    waypoints.append([xs[-1] + rng.uniform(1.0, 1.8), rng.uniform(0.5, height - 0.5)])
    L = _beacon_count(rng, options)
    beacons = rng.uniform([0.0, 0.0], [xs[-1] + 1.5, height], size=(L, 2))
    return _Draft(waypoints, beacons, obstacles, rng.uniform(-math.pi, math.pi)), motion, dt


def _beacon_count(rng: np.random.Generator, options: Dict[str, Any], low: int = 3,
                  high: int = 5) -> int:
    """Return the number of beacons L (option ``beacons``, else drawn in ``[low, high]``)."""
    return _int_option(options, "beacons", 1, 40, lambda: int(rng.integers(low, high + 1)))


def _corridor_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw a corridor of axis-aligned legs (straight, L, U or S), walls on both sides."""
    n = _int_option(options, "legs", 1, 3, lambda: int(rng.integers(1, 4)))
    width = _float_option(options, "width", 0.8, 3.0, lambda: rng.uniform(1.0, 1.4))
    motion, dt = _motion_option(rng, options)
    t = 0.1
    lengths = rng.uniform(2.5, 4.0, size=n)
    if n == 1:
        lengths[0] += 2.0
    dirs = [np.array([1.0, 0.0])]
    for _ in range(n - 1):
        d = dirs[-1]
        left = np.array([-d[1], d[0]])
        dirs.append(left if rng.random() < 0.5 else -left)
    P = [np.zeros(2)]
    for d, length in zip(dirs, lengths):
        P.append(P[-1] + length * d)
    normals = [np.array([-d[1], d[0]]) for d in dirs]
    obstacles: List[Obstacle] = []
    off = 0.5 * (width + t)
    for side in (1.0, -1.0):
        corners = [P[0] + side * off * normals[0]]
        corners += [P[i] + side * off * (normals[i - 1] + normals[i]) for i in range(1, n)]
        corners.append(P[n] + side * off * normals[n - 1])
        for i in range(n):
            start = corners[i] - (0.5 * t * dirs[i] if i > 0 else 0.0)
            end = corners[i + 1] + (0.5 * t * dirs[i] if i < n - 1 else 0.0)
            obstacles.append(wall(start, end, t))
    waypoints = [P[0] + 0.3 * dirs[0]] + P[1:n] + [P[n] - 0.3 * dirs[-1]]
    pts = np.array(P)
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    L = _beacon_count(rng, options, 2, 4)
    beacons = rng.uniform(lo, hi, size=(L, 2))
    return _Draft(waypoints, beacons, obstacles, 0.0), motion, dt


def _beacon_line_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw beacons on a line; a straight path beside it (or across it, option ``cross``)."""
    L = _beacon_count(rng, options, 2, 4)
    cross = bool(_option(options, "cross", lambda: bool(rng.random() < 0.5)))
    phi = rng.uniform(0.0, math.pi)
    along, normal = np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi),
                                                                          math.cos(phi)])
    s = np.sort(rng.uniform(-2.5, 2.5, size=L))
    if L > 1 and np.min(np.diff(s)) < 0.6:
        raise _RetryError("beacons too close")
    beacons = s[:, None] * along
    a0, a1 = rng.uniform(-3.0, -1.5), rng.uniform(1.5, 3.0)
    if cross:
        d0, d1 = rng.uniform(0.8, 2.0), -rng.uniform(0.8, 2.0)
    else:
        d0, d1 = rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0)
    waypoints = [a0 * along + d0 * normal, a1 * along + d1 * normal]
    return _Draft(waypoints, beacons, (), 0.0), "single_integrator", 0.1


def _pillars(rng: np.random.Generator, count: int, lo: np.ndarray, hi: np.ndarray,
             path: np.ndarray, radius: float, keep_off: float) -> List[Obstacle]:
    """Draw ``count`` discs in the box ``[lo, hi]``, ``keep_off`` beyond the robot from ``path``."""
    discs: List[Obstacle] = []
    for _ in range(20 * count):
        if len(discs) == count:
            break
        rho = rng.uniform(0.2, 0.45)
        c = rng.uniform(lo, hi)
        if _segment_distance(c, path) < rho + radius + keep_off:
            continue
        if any(np.hypot(*(c - d.center)) < rho + d.radius + 0.2 for d in discs):
            continue
        discs.append(Disc(c, rho))
    return discs


def _segment_distance(point: np.ndarray, path: np.ndarray) -> float:
    """Distance of ``point`` to the polyline ``path`` (S + 1, 2)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("si,si->s", point - a, ab) / np.maximum(
        np.einsum("si,si->s", ab, ab), 1e-300), 0.0, 1.0)
    gap = point - (a + t[:, None] * ab)
    return float(np.min(np.hypot(gap[:, 0], gap[:, 1])))


def _beacon_field_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw beacons in a box (sparse: 2-3 in 8 m, dense: 8-16 in 5 m), pillars off the path."""
    density = _option(options, "density", lambda: _choice(rng, ("sparse", "dense")))
    if density not in ("sparse", "dense"):
        raise ProblemError.for_field("density", density, "must be sparse or dense")
    size = 8.0 if density == "sparse" else 5.0
    L = _beacon_count(rng, options, *((2, 3) if density == "sparse" else (8, 16)))
    beacons = rng.uniform(0.0, size, size=(L, 2))
    start = rng.uniform(0.0, 0.2 * size, size=2)
    goal = rng.uniform(0.8 * size, size, size=2)
    path = np.array([start, goal])
    radius = _option(options, "robot_radius", lambda: 0.15)
    count = _int_option(options, "pillars", 0, 20, lambda: int(rng.integers(0, 4)))
    discs = _pillars(rng, count, np.zeros(2), np.full(2, size), path, radius,
                     MIN_PATH_CLEARANCE + 0.3)
    if len(discs) < count:
        raise _RetryError("no room for the pillars")
    return _Draft(path, beacons, discs, 0.0), "single_integrator", 0.1


def _long_horizon_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw a tour through random points of a 6 m box, few beacons (``K`` 200-300 by default)."""
    n = _int_option(options, "tour_points", 1, 8, lambda: int(rng.integers(2, 5)))
    waypoints = rng.uniform(0.0, 6.0, size=(n + 2, 2))
    L = _beacon_count(rng, options, 2, 3)
    beacons = rng.uniform(0.0, 6.0, size=(L, 2))
    return _Draft(waypoints, beacons, (), 0.0), "single_integrator", 0.1


def _diff_drive_layout(rng: np.random.Generator, options: Dict[str, Any]):
    """Draw a unicycle among beacons, pillars on the straight line: it must go around them."""
    dt = _float_option(options, "dt", 0.05, 0.2, lambda: _choice(rng, (0.1, 0.2)))
    count = _int_option(options, "pillars", 0, 3, lambda: int(rng.integers(1, 3)))
    radius = _option(options, "robot_radius", lambda: 0.2)
    start, goal = np.array([0.0, 0.0]), np.array([rng.uniform(3.0, 4.5), rng.uniform(-1.0, 1.0)])
    direction = (goal - start) / np.hypot(*(goal - start))
    side = np.array([-direction[1], direction[0]])
    waypoints = [start]
    discs: List[Obstacle] = []
    for k in range(count):
        rho = rng.uniform(0.25, 0.4)
        c = start + (k + 1) / (count + 1) * (goal - start) + rng.uniform(-0.1, 0.1) * side
        discs.append(Disc(c, rho))
        detour = rho + radius + MIN_PATH_CLEARANCE + rng.uniform(0.25, 0.5)
        waypoints.append(c + (1.0 if rng.random() < 0.5 else -1.0) * detour * side)
    waypoints.append(goal)
    L = _beacon_count(rng, options, 3, 4)
    beacons = rng.uniform([-0.5, -2.0], [5.0, 2.0], size=(L, 2))
    heading = rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
    return _Draft(waypoints, beacons, discs, heading), "unicycle", dt


_LAYOUTS = {
    "room": _room_layout,
    "corridor": _corridor_layout,
    "beacon_line": _beacon_line_layout,
    "beacon_field": _beacon_field_layout,
    "long_horizon": _long_horizon_layout,
    "diff_drive": _diff_drive_layout,
}


def _allocate_steps(lengths: np.ndarray, K: int) -> List[int]:
    """Split ``K`` steps over segments in proportion to their lengths (each at least one)."""
    S = lengths.size
    K = max(K, S)
    share = lengths / lengths.sum() * (K - S)
    steps = 1 + np.floor(share).astype(int)
    rest = K - int(steps.sum())
    steps[np.argsort(-(share - np.floor(share)), kind="stable")[:rest]] += 1
    return [int(s) for s in steps]


def _assemble(kind: str, seed: int, rng: np.random.Generator, draft: _Draft, motion: str,
              dt: float, options: Dict[str, Any]) -> PlanningProblem:
    """Build the problem of a drafted layout: noise levels, horizon, bound, initial path."""
    observation = _option(options, "observation", lambda: _choice(rng, ("range", "range")
                                                                   + _OBSERVATIONS))
    if observation not in _OBSERVATIONS:
        raise ProblemError.for_field("observation", observation,
                                     f"must be one of {_OBSERVATIONS}")
    unicycle = motion == "unicycle"
    radius = _float_option(options, "robot_radius", 0.0, 1.0,
                           lambda: 0.2 if unicycle else 0.15)
    delta = _float_option(options, "collision_probability", 1e-6, 0.49, lambda: 0.05)
    wps = draft.waypoints
    lengths = np.hypot(*np.diff(wps, axis=0).T)
    if np.any(lengths < 1e-6):
        raise _RetryError("repeated waypoints")
    sigma0 = rng.uniform(0.05, 0.1)
    q = rng.uniform(1e-4, 4e-4)
    noise = rng.uniform(0.005, 0.02) if observation != "range_squared" else rng.uniform(0.05, 0.2)
    L = draft.beacons.shape[0]
    d: Dict[str, Any] = {
        "name": str(_option(options, "name", lambda: f"{kind}_seed{seed}")),
        "observation_model": observation,
        "goal": wps[-1].tolist(),
        "goal_radius": 0.15 if unicycle else 0.1,
        "landmarks": draft.beacons.tolist(),
        "landmark_ids": list(range(L)),
        "measurement_noise": float(noise),
        "distance_coeff": 0.0,
    }
    if observation == "range_bearing":
        d["bearing_noise"] = 0.003
    if unicycle:
        speed = float(lengths.sum()) / (dt * 30.0)
        speed = min(max(speed, 0.4), 2.0)
        turn = 1.5
        U = turn_drive_controls([*wps[0], draft.heading], wps[1:], dt, speed, turn)
        bound = round(max(speed, turn) / _BOUND_USE + 0.005, 2)
        d.update(motion_model="unicycle", motion_params={"dt": dt},
                 start_mean=[*wps[0].tolist(), draft.heading],
                 initial_covariance=np.diag([sigma0 ** 2, sigma0 ** 2, 0.01]).tolist(),
                 process_noise=np.diag([q, q, 0.5 * q]).tolist(),
                 control_weight=[[0.01, 0.0], [0.0, 0.001]],
                 horizon=int(U.shape[0]), control_bound=bound, initial_controls=U.tolist())
    else:
        default_K = (int(rng.integers(200, 301)) if kind == "long_horizon"
                     else int(np.clip(round(lengths.sum() / 0.25), 20, 60)))
        K = _int_option(options, "horizon", 1, 500, lambda: default_K)
        steps = _allocate_steps(lengths, K)
        U = controls_from_path(wps, steps)
        bound = round(float(np.max(np.hypot(*U.T))) / _BOUND_USE + 0.005, 2)
        d.update(motion_model="single_integrator", motion_params={},
                 start_mean=wps[0].tolist(), initial_covariance=(sigma0 ** 2 * np.eye(2)).tolist(),
                 process_noise=(q * np.eye(2)).tolist(), control_weight=(0.01 * np.eye(2)).tolist(),
                 horizon=int(U.shape[0]), control_bound=bound, initial_controls=U.tolist())
    if draft.obstacles:
        d.update(obstacles=list(draft.obstacles), robot_radius=radius,
                 collision_probability=delta)
    try:
        return PlanningProblem.from_dict(d).validate()
    except ProblemError as exc:
        if exc.field in ("start_mean", "goal"):
            raise _RetryError(str(exc)) from None
        raise


def _check_generated(problem: PlanningProblem) -> None:
    """Raise _RetryError unless start, goal, initial path clear by MIN_PATH_CLEARANCE, goal reached.

    The initial path must also keep :data:`MIN_BEACON_DISTANCE` from every beacon.
    """
    path = initial_path_positions(problem)
    gaps = path[:, None, :] - problem.landmarks[None, :, :]
    if float(np.min(np.hypot(gaps[..., 0], gaps[..., 1]))) < MIN_BEACON_DISTANCE:
        raise _RetryError("initial path too close to a beacon")
    omap = problem.obstacle_map()
    if not omap.empty:
        ends = np.array([problem.start_mean[:2], problem.goal])
        if np.min(omap.clearance(ends)) < MIN_PATH_CLEARANCE:
            raise _RetryError("start or goal too close to an obstacle")
        if initial_path_clearance(problem) < MIN_PATH_CLEARANCE:
            raise _RetryError("initial path too close to an obstacle")
    U = problem.initial_guess()
    if float(np.max(np.hypot(U[:, 0], U[:, 1]))) > problem.control_bound:
        raise _RetryError("initial controls beyond the bound")
    end = problem.motion().rollout(problem.start_mean, U)[-1, :2]
    if float(np.hypot(*(end - problem.goal))) > 0.5 * problem.goal_radius:
        raise _RetryError("initial path misses the goal")
