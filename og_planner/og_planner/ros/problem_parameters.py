"""ROS parameters <-> planning problem: the problem parameters every node shares.

The names are :data:`PARAMETER_FIELDS` (docs/ARCHITECTURE.md, "Parameters"); matrices are
flat, row-major. :func:`problem_from_parameters` names the *parameter* in its errors.

Obstacles (:data:`OBSTACLE_PARAMETERS`, the problem's ``obstacles``) are flat arrays as the
landmarks are: ``obstacle_discs`` (``x, y, radius`` triples), ``obstacle_walls`` (``x0, y0,
x1, y1, thickness`` quintuples: a wall from ``(x0, y0)`` to ``(x1, y1)`` is the rectangle of
:func:`~og_planner.core.models.obstacles.wall`, a polygon), ``obstacle_polygon_sizes`` (the
corner count of each polygon) with ``obstacle_polygon_vertices`` (their corners, flat
``x, y``, polygon after polygon), and the scalars ``robot_radius`` and
``collision_probability``. The problem's obstacles are the discs, then the walls, then the
polygons. :func:`problem_to_parameters` writes a problem's discs to ``obstacle_discs`` and
every polygon (a wall included) to the polygon parameters (``obstacle_walls`` = ``[]``), so
the round trip gives the same obstacles (in the order discs, polygons).
No rclpy import here.
"""
from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models import problem as core_problem
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.core.models.obstacles import (
    MAX_OBSTACLES,
    MAX_VERTICES,
    ConvexPolygon,
    Disc,
    Obstacle,
    wall,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.ros.field_values import (
    flat,
    matrix,
    motion_params_with_time_step,
    renamed_error,
    square_matrix,
    time_step_of,
    validate_renamed,
    vector,
)


#: Largest ``time_step`` [s] (the unicycle's dt; the magnitude bound of the other values).
MAX_TIME_STEP = core_problem.MAX_VARIANCE

#: The problem parameters of the nodes (docs/ARCHITECTURE.md, "Parameters") and the
#: :class:`PlanningProblem` field each one sets. Matrices are flat, row-major.
PARAMETER_FIELDS: Dict[str, str] = {
    'motion_model': 'motion_model',
    'time_step': 'motion_params',
    'observation_model': 'observation_model',
    'start_mean': 'start_mean',
    'initial_covariance': 'initial_covariance',
    'process_noise': 'process_noise',
    'measurement_noise': 'measurement_noise',
    'distance_noise_coeff': 'distance_coeff',
    'bearing_noise': 'bearing_noise',
    'landmark_ids': 'landmark_ids',
    'landmark_positions': 'landmarks',
    'landmark_covariances': 'landmark_covariances',
    'goal': 'goal',
    'goal_radius': 'goal_radius',
    'horizon': 'horizon',
    'control_bound': 'control_bound',
    'control_weight': 'control_weight',
    'initial_path': 'initial_controls',
    'obstacle_discs': 'obstacles',
    'obstacle_walls': 'obstacles',
    'obstacle_polygon_sizes': 'obstacles',
    'obstacle_polygon_vertices': 'obstacles',
    'robot_radius': 'robot_radius',
    'collision_probability': 'collision_probability',
}

#: The obstacle parameters (module docstring), shared by planner_node and sim_robot_node.
OBSTACLE_PARAMETERS = ('obstacle_discs', 'obstacle_walls', 'obstacle_polygon_sizes',
                       'obstacle_polygon_vertices', 'robot_radius', 'collision_probability')

#: Descriptor ranges ``(low, high)`` of the scalar obstacle parameters. ``collision_probability``
#: must also be below 0.5 and above 0 (the core's open interval; the descriptor's range is
#: closed, so its ends are checked by the problem's validation).
OBSTACLE_PARAMETER_RANGES: Dict[str, Tuple[float, float]] = {
    'robot_radius': (0.0, core_problem.MAX_COORDINATE),
    'collision_probability': (0.0, 0.5),
}

#: The parameters of the true system, shared by planner_node and sim_robot_node.
SYSTEM_PARAMETERS = ('motion_model', 'time_step', 'observation_model', 'start_mean',
                     'initial_covariance', 'process_noise', 'measurement_noise',
                     'distance_noise_coeff', 'bearing_noise', 'landmark_ids',
                     'landmark_positions', 'landmark_covariances')

#: Descriptor ranges ``(low, high)`` of the scalar true-system parameters (the core's
#: bounds), shared by planner_node and sim_robot_node.
SYSTEM_PARAMETER_RANGES: Dict[str, Tuple[float, float]] = {
    'measurement_noise': (core_problem.MIN_MEASUREMENT_NOISE, core_problem.MAX_VARIANCE),
    # 0: the default (the base problem's dt, else the model's); unused by the single integrator.
    'time_step': (0.0, MAX_TIME_STEP),
    'distance_noise_coeff': (0.0, core_problem.MAX_VARIANCE),
    # 0: unused (every model but range_bearing); range_bearing needs >= 1e-30 (the core's).
    'bearing_noise': (0.0, core_problem.MAX_VARIANCE),
}

#: ``name: (description, additional_constraints)`` of :data:`OBSTACLE_PARAMETERS` (the
#: descriptors of planner_node and sim_robot_node).
OBSTACLE_PARAMETER_DOCS: Dict[str, Tuple[str, str]] = {
    'obstacle_discs': ('Disc obstacles in the map frame, flat x, y, radius triples [m] '
                       '([] = none).', 'a multiple of 3 values, |x|, |y| <= 1e6, '
                       '0 < radius <= 1e6'),
    'obstacle_walls': ('Wall obstacles, flat x0, y0, x1, y1, thickness quintuples [m]: the '
                       'rectangle of the segment (x0, y0) - (x1, y1), thickness wide '
                       '([] = none).', 'a multiple of 5 values, |.| <= 1e6, start != end, '
                       '0 < thickness <= 1e6'),
    'obstacle_polygon_sizes': ('Corner count of each convex polygon obstacle '
                               '(obstacle_polygon_vertices holds their corners; [] = none).',
                               f'each 3 to {MAX_VERTICES}; they add up to the corners of '
                               'obstacle_polygon_vertices'),
    'obstacle_polygon_vertices': ('Corners of the polygon obstacles, flat x, y, polygon after '
                                  'polygon, in either order around each [m].',
                                  'an even count, |.| <= 1e6; each polygon strictly convex'),
    'robot_radius': ('Radius r of the robot, a disc [m]: it collides when its centre comes '
                     'closer than r to an obstacle (0 = a point).', '0 <= r <= 1e6'),
    'collision_probability': ('Bound delta on the per-step probability that the planned '
                              'belief is in collision (the chance constraint; unused without '
                              'obstacles).', '0 < delta < 0.5'),
}

_PARAMETER_NAMES = {fld: name for name, fld in PARAMETER_FIELDS.items()}
_PARAMETER_NAMES['dt'] = 'time_step'
# The obstacles come from four parameters: the core's errors (their count) name the list.
_PARAMETER_NAMES['obstacles'] = 'obstacle_discs/obstacle_walls/obstacle_polygon_*'


def _number(name: str, value: Any) -> float:
    """``value`` as a float; ``ProblemError`` naming the parameter if it is none."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ProblemError.for_field(name, value, 'must be a number')
    return float(value)


def problem_to_parameters(problem: PlanningProblem) -> Dict[str, Any]:
    """Return the ROS parameter values of a problem (names: :data:`PARAMETER_FIELDS`).

    Arrays are plain lists (``float`` or, for ``landmark_ids``, ``int``) and matrices
    flat row-major; ``initial_path`` is the flat ``K x m`` initial controls, or ``[]``
    when the problem has none (a straight line); ``landmark_covariances`` the flat
    ``L x 2 x 2`` covariances (4 per landmark), or ``[]`` when the landmarks are known
    exactly (``landmark_covariances`` None).
    """
    initial = problem.initial_controls
    return {
        'motion_model': str(problem.motion_model),
        'time_step': time_step_of(problem),
        'observation_model': str(problem.observation_model),
        'start_mean': flat(problem.start_mean),
        'initial_covariance': flat(problem.initial_covariance),
        'process_noise': flat(problem.process_noise),
        'measurement_noise': float(problem.measurement_noise),
        'distance_noise_coeff': float(problem.distance_coeff),
        'bearing_noise': float(problem.bearing_noise),
        'landmark_ids': [int(i) for i in np.asarray(problem.landmark_ids).reshape(-1)],
        'landmark_positions': flat(problem.landmarks),
        'landmark_covariances': (flat(problem.landmark_covariances)
                                 if problem.landmark_covariances is not None else []),
        'goal': flat(problem.goal),
        'goal_radius': float(problem.goal_radius),
        'horizon': int(problem.horizon),
        'control_bound': float(problem.control_bound),
        'control_weight': flat(problem.control_weight),
        'initial_path': flat(initial) if initial is not None else [],
        **obstacles_to_parameters(problem.obstacles),
        'robot_radius': float(problem.robot_radius),
        'collision_probability': float(problem.collision_probability),
    }


def obstacles_to_parameters(obstacles: Sequence[Obstacle]) -> Dict[str, list]:
    """Return the obstacle parameters of a problem's obstacles (module docstring).

    Discs go to ``obstacle_discs`` (``x, y, radius`` each), every polygon (walls included:
    the core keeps a wall as its polygon) to ``obstacle_polygon_sizes`` and
    ``obstacle_polygon_vertices``; ``obstacle_walls`` is ``[]``.
    """
    discs: list = []
    sizes: list = []
    vertices: list = []
    for obstacle in obstacles:
        if isinstance(obstacle, Disc):
            discs += flat(obstacle.center) + [float(obstacle.radius)]
        else:
            sizes.append(int(obstacle.vertices.shape[0]))
            vertices += flat(obstacle.vertices)
    return {'obstacle_discs': discs, 'obstacle_walls': [], 'obstacle_polygon_sizes': sizes,
            'obstacle_polygon_vertices': vertices}


def obstacles_from_parameters(values: Mapping[str, Any]) -> Tuple[Obstacle, ...]:
    """Return the obstacles of the obstacle parameters: the discs, walls, polygons.

    Parameters
    ----------
    values : mapping
        ``obstacle_discs``, ``obstacle_walls``, ``obstacle_polygon_sizes`` and
        ``obstacle_polygon_vertices`` (module docstring).

    Raises
    ------
    ProblemError
        Naming the parameter and the obstacle (``obstacle_discs[1].radius``,
        ``obstacle_polygon_vertices[0]: ...``): a count that does not divide, sizes that do
        not match the corners, more than ``MAX_OBSTACLES`` obstacles, a bad value.
    """
    discs = _groups(values['obstacle_discs'], 'obstacle_discs', 3, 'x, y, radius')
    walls = _groups(values['obstacle_walls'], 'obstacle_walls', 5, 'x0, y0, x1, y1, thickness')
    sizes = list(values['obstacle_polygon_sizes'])
    if any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) for k in sizes):
        raise ProblemError(f'obstacle_polygon_sizes: need integers, got {format_value(sizes)}',
                           field='obstacle_polygon_sizes', value=sizes)
    corners = _groups(values['obstacle_polygon_vertices'], 'obstacle_polygon_vertices', 2, 'x, y')
    bad = [k for k in sizes if not 3 <= k <= MAX_VERTICES]
    if bad:
        raise ProblemError(f'obstacle_polygon_sizes: {format_value(sizes)}; each polygon has 3 '
                           f'to {MAX_VERTICES} corners', field='obstacle_polygon_sizes',
                           value=sizes)
    if sum(sizes) != corners.shape[0]:
        raise ProblemError(
            f'obstacle_polygon_sizes: {format_value(sizes)} add up to {sum(sizes)} corners but '
            f'obstacle_polygon_vertices has {corners.shape[0]} (x, y pairs)',
            field='obstacle_polygon_sizes', value=sizes)
    count = discs.shape[0] + walls.shape[0] + len(sizes)
    if count > MAX_OBSTACLES:
        raise ProblemError(f'obstacle_discs/obstacle_walls/obstacle_polygon_sizes: {count} '
                           f'obstacles; at most MAX_OBSTACLES = {MAX_OBSTACLES}',
                           field='obstacle_discs', value=count)
    out: list = []
    for i, (x, y, radius) in enumerate(discs):
        out.append(_obstacle(f'obstacle_discs[{i}]', Disc, np.array([x, y]), radius))
    for i, row in enumerate(walls):
        out.append(_obstacle(f'obstacle_walls[{i}]', wall, row[:2], row[2:4], row[4]))
    start = 0
    for i, k in enumerate(sizes):
        out.append(_obstacle(f'obstacle_polygon_vertices[{i}]', ConvexPolygon,
                             corners[start:start + k]))
        start += k
    return tuple(out)


def _groups(values: Any, name: str, width: int, what: str) -> np.ndarray:
    """Return a flat parameter array as rows of ``width`` finite values (ProblemError)."""
    arr = vector(values, name)
    if arr.size % width:
        raise ProblemError(f'{name}: need {what} for each obstacle ({width} values each), got '
                           f'{arr.size} values {format_value(arr)}', field=name, value=arr)
    return arr.reshape(-1, width)


def _obstacle(name: str, build: Any, *args: Any) -> Obstacle:
    """``build(*args)`` with its ProblemError prefixed by ``name`` (``<name>.<field>``)."""
    try:
        return build(*args)
    except ProblemError as err:
        raise ProblemError(f'{name}.{err}', field=f'{name}.{err.field}',
                           value=getattr(err, 'value', None)) from None


def problem_from_parameters(values: Mapping[str, Any],
                            base: Optional[PlanningProblem] = None) -> PlanningProblem:
    """Build the problem set by ROS parameter values, validated.

    Parameters
    ----------
    values : mapping
        Parameter name -> value (names of :data:`PARAMETER_FIELDS`; other names are
        ignored). Matrices are flat row-major lists; an empty ``control_weight`` means
        zero weight, an empty ``initial_path`` a straight line, an empty (or all-zero)
        ``landmark_covariances`` landmarks known exactly.
    base : PlanningProblem, optional
        Values of the parameters missing from ``values`` (and the problem's
        ``motion_params`` and ``name``). Without it every problem parameter is required.

    Returns
    -------
    PlanningProblem

    Raises
    ------
    ProblemError
        Naming the *parameter* (e.g. ``initial_path``, not ``initial_controls``) and
        its value.
    """
    current = problem_to_parameters(base) if base is not None else {}
    current.update({k: v for k, v in values.items() if k in PARAMETER_FIELDS})
    for name in PARAMETER_FIELDS:
        if name not in current:
            raise ProblemError(f'{name}: missing parameter', field=name)
    positions = vector(current['landmark_positions'], 'landmark_positions')
    if positions.size % 2:
        raise ProblemError(f'landmark_positions: need x0, y0, x1, y1, ... (an even count), got '
                           f'{positions.size} values {format_value(positions)}',
                           field='landmark_positions', value=positions)
    landmarks = positions.reshape(-1, 2)
    ids = list(current['landmark_ids'])
    if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) for i in ids):
        raise ProblemError(f'landmark_ids: need integers, got {format_value(ids)}',
                           field='landmark_ids', value=ids)
    if len(ids) != landmarks.shape[0]:
        raise ProblemError(f'landmark_ids: {len(ids)} ids {format_value(ids)} for '
                           f'{landmarks.shape[0]} landmark positions', field='landmark_ids',
                           value=ids)
    covariances = _landmark_covariances(current['landmark_covariances'], landmarks.shape[0])
    horizon = current['horizon']
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise ProblemError(f'horizon: need an integer K >= 1, got {format_value(horizon)}',
                           field='horizon', value=horizon)
    try:
        problem = PlanningProblem(
            start_mean=vector(current['start_mean'], 'start_mean'),
            initial_covariance=square_matrix(current['initial_covariance'], 'initial_covariance'),
            goal=vector(current['goal'], 'goal'),
            goal_radius=current['goal_radius'],
            horizon=int(horizon),
            control_bound=current['control_bound'],
            control_weight=np.zeros((0, 0)),
            process_noise=square_matrix(current['process_noise'], 'process_noise'),
            measurement_noise=current['measurement_noise'],
            motion_model=str(current['motion_model']),
            observation_model=str(current['observation_model']),
            landmarks=landmarks,
            landmark_ids=np.asarray(ids, dtype=int),
            distance_coeff=current['distance_noise_coeff'],
            bearing_noise=current['bearing_noise'],
            landmark_covariances=covariances,
            motion_params=motion_params_with_time_step(
                str(current['motion_model']), base.motion_params if base is not None else None,
                _number('time_step', current['time_step'])),
            name=base.name if base is not None else '',
            obstacles=obstacles_from_parameters(current),
            robot_radius=_number('robot_radius', current['robot_radius']),
            collision_probability=_number('collision_probability',
                                          current['collision_probability']),
        )
        n_u = problem.motion().n_u
    except ProblemError as err:
        raise renamed_error(err, _PARAMETER_NAMES) from None
    weight = vector(current['control_weight'], 'control_weight')
    problem.control_weight = (matrix(weight, 'control_weight', n_u) if weight.size
                              else np.zeros((n_u, n_u)))
    path = vector(current['initial_path'], 'initial_path')
    if path.size:
        # The problem's ranges (horizon first) are checked before K sizes anything.
        validate_renamed(problem, _PARAMETER_NAMES)
        if path.size % n_u:
            raise ProblemError(
                f'initial_path: {path.size} values are not K x m controls (m = {n_u} for '
                f'{problem.motion_model}, K = horizon = {problem.horizon})',
                field='initial_path', value=path)
        if path.size != problem.horizon * n_u:
            raise ProblemError(
                f'initial_path: {path.size} values = {path.size // n_u} controls, but horizon = '
                f'{problem.horizon} needs {problem.horizon} x {n_u} = {problem.horizon * n_u} '
                '(set initial_path together with horizon; [] = a straight line)',
                field='initial_path', value=path)
        problem.initial_controls = path.reshape(-1, n_u)
    return validate_renamed(problem, _PARAMETER_NAMES)


def _landmark_covariances(values: Any, count: int) -> Optional[np.ndarray]:
    """Read the ``landmark_covariances`` parameter as ``(L, 2, 2)``, or None (known exactly).

    ``[]`` or all zeros: None. Otherwise 4 values (2 x 2 row-major) per landmark of
    ``landmark_positions``; the problem's validation checks them further (symmetric PSD,
    isotropic for ``range_bearing``, naming ``landmark_covariances[i]``).
    """
    flat_values = vector(values, 'landmark_covariances')
    if flat_values.size == 0:
        return None
    if flat_values.size != 4 * count:
        raise ProblemError(
            f'landmark_covariances: {flat_values.size} values {format_value(flat_values)}; need '
            f'4 per landmark (2 x 2 row-major) for {count} landmark positions = {4 * count} '
            '([] = every landmark known exactly)',
            field='landmark_covariances', value=flat_values)
    covariances = flat_values.reshape(count, 2, 2)
    return covariances if np.any(covariances) else None
