"""ROS parameters <-> planning problem: the problem parameters every node shares.

The names are :data:`PARAMETER_FIELDS` (docs/ARCHITECTURE.md, "Parameters"); matrices are
flat, row-major. :func:`problem_from_parameters` names the *parameter* in its errors.
No rclpy import here.
"""
from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from og_planner.core.models import problem as core_problem
from og_planner.core.models.errors import ProblemError, format_value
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

_PARAMETER_NAMES = {fld: name for name, fld in PARAMETER_FIELDS.items()}
_PARAMETER_NAMES['dt'] = 'time_step'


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
    }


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
