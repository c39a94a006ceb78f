"""The planner node's parameters and requests, as data: specs, settings, jobs.

:func:`parameter_specs` lists the parameters ``planner_node`` declares (through
:mod:`og_planner.ros.parameters`); :func:`settings_from_parameters` turns their values into
validated :class:`PlannerSettings`; :func:`job_from_request` turns a Plan request into a
validated :class:`~og_planner.planner.worker.PlanJob` (empty fields take the settings'
defaults; sizes beyond the node's caps and solves beyond its memory budget refused first),
which a solver worker runs (:func:`og_planner.planner.worker.run_job`). Every check raises
:class:`~og_planner.core.models.errors.ProblemError` naming the parameter or request field and its
value (the ranges: :mod:`og_planner.planner.node`).
"""
from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from rclpy.parameter import Parameter

from og_planner.ros import conversions
from og_planner.planner.worker import PlanJob
from og_planner.ros.parameters import KINDS, ParameterSpec
from og_planner.core.models import problem as core_problem
from og_planner.planner.budget import estimate_solve_bytes, format_bytes
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.gramian import MEASURES, check_measure
from og_planner.core.estimation.regression import DEFAULT_QUADRATURE, QUADRATURES, quadrature_rule
from og_planner.core.planning.objectives import check_objective
from og_planner.core.models.motion_model import MOTION_MODELS, make_motion_model
from og_planner.core.models.obstacles import MAX_OBSTACLES, MAX_VERTICES
from og_planner.core.models.problem import PlanningProblem, check_name
from og_planner.ros import problem_parameters
from og_planner.core.planning import objectives
from og_planner.ros import field_values

#: Request objectives beyond the core's: "initial" (evaluate the initial guess).
EXTRA_OBJECTIVES: Tuple[str, ...] = ('initial',)
#: Objectives of a Plan request: the core's, plus :data:`EXTRA_OBJECTIVES`.
OBJECTIVES: Tuple[str, ...] = tuple(objectives.OBJECTIVES) + EXTRA_OBJECTIVES

#: Largest solver iteration limit (parameter ``max_iterations``, request ``max_iterations``).
MAX_ITERATIONS = 100_000
#: Largest solver wall-time limit [s] (parameter and request ``time_limit``): one hour.
MAX_TIME_LIMIT = 3600.0

#: Largest state dimension of the motion models (sizes the request's vector and matrix
#: fields before anything is converted).
MAX_STATE_DIM = max(make_motion_model(name).n_x for name in MOTION_MODELS)
#: Defaults of the caps, for an 8 GB machine with the default 2 workers: each worker may
#: use ``worker_memory_limit`` (3 GiB address space) and a solve is refused when its
#: estimate exceeds ``max_request_bytes`` (2 GiB).
DEFAULT_MAX_REQUEST_BYTES = 2 * 2**30
DEFAULT_WORKER_MEMORY_LIMIT = 3 * 2**30
#: Largest settable ``max_request_bytes`` / ``worker_memory_limit`` [bytes] (1 TiB).
MAX_BYTES = 2**40
#: Smallest non-zero ``worker_memory_limit`` [bytes] (512 MiB). A worker that has solved
#: the smallest problem once (every objective, one BLAS thread) peaks at 288 MiB of
#: address space (VmPeak, measured: docs/PLANNER_REQUESTS.md); under 300 MB OpenBLAS
#: retried its buffer allocation forever (the request was never answered), under 250 MB it
#: exited the worker (every request failed "worker died (EOFError)"). The floor leaves
#: room for other BLAS builds and platforms; a limit that is still too small shows at
#: start-up (:func:`og_planner.planner.worker.warm_up`).
MIN_WORKER_MEMORY_LIMIT = 2**29

#: Ranges of the scalar parameters' descriptors: name -> (low, high) (the core's bounds).
PARAMETER_RANGES: Dict[str, Tuple[float, float]] = {
    **problem_parameters.SYSTEM_PARAMETER_RANGES,
    **problem_parameters.OBSTACLE_PARAMETER_RANGES,
    'horizon': (1, core_problem.MAX_HORIZON),
    'max_iterations': (1, MAX_ITERATIONS),
    'goal_radius': (0.0, core_problem.MAX_COORDINATE),
    'control_bound': (0.0, core_problem.MAX_CONTROL_BOUND),
    'time_limit': (0.0, MAX_TIME_LIMIT),
    'solver_workers': (1, 16),
    'max_queued_requests': (0, 64),
    'worker_memory_limit': (0, MAX_BYTES),
    'max_horizon': (1, core_problem.MAX_HORIZON),
    'max_landmarks': (1, core_problem.MAX_LANDMARKS),
    'max_initial_guess': (0, 2 * core_problem.MAX_HORIZON),
    'max_request_bytes': (2**20, MAX_BYTES),
}

#: ``name: (description, additional_constraints)`` of the problem parameters.
PROBLEM_PARAMETER_DOCS: Dict[str, Tuple[str, str]] = {
    'motion_model': ('Motion model of the robot.', '"single_integrator" or "unicycle"'),
    'time_step': ('Duration dt of one unicycle step [s] (0 = the default, 1 s; unused by the '
                  'single integrator).', '0 or 0 < dt <= 1e6'),
    'observation_model': ('Observation model: one measurement per landmark, or a range and a '
                          'bearing of every landmark (range_bearing).',
                          '"range", "range_squared", "bearing" or "range_bearing"'),
    'start_mean': ('Mean of the initial belief x̂0 = x^p_0 (length n).',
                   'finite, |x_i| <= 1e6'),
    'initial_covariance': ('Initial covariance Σx0 = P⁺_0, n x n row-major.',
                           'symmetric positive semi-definite, |P_ij| <= 1e6'),
    'process_noise': ('Process-noise covariance Σω, n x n row-major.',
                      'symmetric positive semi-definite, |P_ij| <= 1e6'),
    'measurement_noise': ('Measurement-noise variance σν of each landmark measurement.',
                          '1e-30 <= σν <= 1e6'),
    'distance_noise_coeff': ('Distance-dependent noise c: variance σν + c r_i² (0 = off).',
                             '0 <= c <= 1e6'),
    'bearing_noise': ('Measurement-noise variance of the bearing rows of range_bearing '
                      '[rad²] (0 = unused: the other models).',
                      'range_bearing: 1e-30 <= value <= 1e6; else 0 or in that range'),
    'landmark_ids': ('Landmark ids, one per landmark (RangeMeasurement.landmark_ids).',
                     'unique, 0 <= id <= 2^31 - 1; as many as landmark_positions has points'),
    'landmark_positions': ('Landmark positions in the map frame, flat x0, y0, x1, y1, ... [m].',
                           'an even count, 1 to 200 points, finite, |.| <= 1e6'),
    'landmark_covariances': ('Covariance of each landmark\'s true position around its '
                             'landmark_positions entry, 2 x 2 row-major per landmark [m²] '
                             '([] or zeros = known exactly).',
                             '4 per landmark, symmetric positive semi-definite, |.| <= 1e6; '
                             'isotropic (s I) for range_bearing'),
    'goal': ('Goal position x_g (x, y) [m].', 'length 2, finite, |.| <= 1e6'),
    'goal_radius': ('Goal radius r_g: the plan must end within r_g of the goal [m].',
                    '0 < r_g <= 1e6'),
    'horizon': ('Planning horizon K (number of controls; K + 1 beliefs).',
                '1 <= K <= 10000; the goal must be reachable in K steps'),
    'control_bound': ('Control-norm bound r_u: ||u_t|| <= r_u.', '0 < r_u <= 1e6'),
    'control_weight': ('Control weight W^u, m x m row-major (empty = zero weight).',
                       'symmetric positive semi-definite, |W_ij| <= 1e6'),
    'initial_path': ('Initial path as flat K x m controls, row-major (empty = a straight line '
                     'to the goal). Reset to empty when horizon changes and it no longer fits.',
                     'K x m values, |.| <= 1e6'),
    **problem_parameters.OBSTACLE_PARAMETER_DOCS,
}

#: ``name: (default, description, additional_constraints)`` of the planner's own
#: parameters.
PLANNER_PARAMETERS: Dict[str, Tuple[Any, str, str]] = {
    'default_objective': ('tlqg', 'Objective of a request whose objective is empty.',
                          ', '.join(OBJECTIVES)),
    'default_og_measure': ('condition_number',
                           'Gramian measure of an "og"/"sfim" request whose og_measure is empty.',
                           ', '.join(MEASURES)),
    'lin_aware_quadrature': (DEFAULT_QUADRATURE,
                             'Quadrature of a "lin_aware" request whose lin_aware_quadrature '
                             'is empty: 3 x 3 Gauss-Hermite or the unscented transform.',
                             ', '.join(QUADRATURES)),
    'max_iterations': (200, 'Solver iteration limit of a request whose max_iterations is 0.',
                       f'1 <= max_iterations <= {MAX_ITERATIONS}'),
    'time_limit': (0.0, 'Solver wall-time limit [s] of a request whose time_limit is 0 '
                        '(0 = none).', f'0 <= time_limit <= {MAX_TIME_LIMIT:g}'),
    'frame_id': (conversions.MAP_FRAME, 'Frame of the published plan, path and markers '
                                        '(REP-105).',
                 f'non-empty, at most {core_problem.MAX_NAME_LENGTH} characters'),
    'solver_workers': (2, 'Solver worker processes (read-only: set at start-up): this many '
                          'requests are solved in parallel, outside the node process.',
                       '1 <= solver_workers <= 16'),
    'max_queued_requests': (4, 'Requests that may wait for a free worker (read-only); one '
                               'more is refused at once (solver_status "busy").',
                            '0 <= max_queued_requests <= 64'),
    'worker_memory_limit': (DEFAULT_WORKER_MEMORY_LIMIT,
                            'Address-space limit of each solver worker [bytes] (RLIMIT_AS; '
                            'read-only; 0 = none): a backstop behind max_request_bytes.',
                            f'0 (none) or {MIN_WORKER_MEMORY_LIMIT} <= worker_memory_limit '
                            f'<= {MAX_BYTES} (a solve needs about 300 MB)'),
    'max_horizon': (core_problem.MAX_HORIZON, 'Largest horizon K of a request.',
                    f'1 <= max_horizon <= {core_problem.MAX_HORIZON}'),
    'max_landmarks': (core_problem.MAX_LANDMARKS, 'Most landmarks of a request.',
                      f'1 <= max_landmarks <= {core_problem.MAX_LANDMARKS}'),
    'max_initial_guess': (2 * core_problem.MAX_HORIZON,
                          'Most values of a request\'s initial_guess (K x m).',
                          f'0 <= max_initial_guess <= {2 * core_problem.MAX_HORIZON}'),
    'max_request_bytes': (DEFAULT_MAX_REQUEST_BYTES,
                          'Largest estimated memory of one solve [bytes] '
                          '(og_planner.planner.budget); a larger request is refused before '
                          'it is solved.', f'{2**20} <= max_request_bytes <= {MAX_BYTES}'),
}

#: The parameters set at start-up only (the pool is built once).
READ_ONLY_PARAMETERS = ('solver_workers', 'max_queued_requests', 'worker_memory_limit')
#: The caps of a request (parameters, all integers).
CAP_PARAMETERS = ('max_horizon', 'max_landmarks', 'max_initial_guess', 'max_request_bytes')

_T = Parameter.Type
#: Declared (static) type of every parameter.
PARAMETER_TYPES: Dict[str, Parameter.Type] = {
    'motion_model': _T.STRING, 'observation_model': _T.STRING, 'time_step': _T.DOUBLE,
    'bearing_noise': _T.DOUBLE, 'landmark_covariances': _T.DOUBLE_ARRAY,
    'start_mean': _T.DOUBLE_ARRAY, 'initial_covariance': _T.DOUBLE_ARRAY,
    'process_noise': _T.DOUBLE_ARRAY, 'measurement_noise': _T.DOUBLE,
    'distance_noise_coeff': _T.DOUBLE, 'landmark_ids': _T.INTEGER_ARRAY,
    'landmark_positions': _T.DOUBLE_ARRAY, 'goal': _T.DOUBLE_ARRAY, 'goal_radius': _T.DOUBLE,
    'horizon': _T.INTEGER, 'control_bound': _T.DOUBLE, 'control_weight': _T.DOUBLE_ARRAY,
    'initial_path': _T.DOUBLE_ARRAY,
    'obstacle_discs': _T.DOUBLE_ARRAY, 'obstacle_walls': _T.DOUBLE_ARRAY,
    'obstacle_polygon_sizes': _T.INTEGER_ARRAY, 'obstacle_polygon_vertices': _T.DOUBLE_ARRAY,
    'robot_radius': _T.DOUBLE, 'collision_probability': _T.DOUBLE,
    'default_objective': _T.STRING, 'default_og_measure': _T.STRING,
    'lin_aware_quadrature': _T.STRING,
    'max_iterations': _T.INTEGER, 'time_limit': _T.DOUBLE, 'frame_id': _T.STRING,
    **{name: _T.INTEGER for name in READ_ONLY_PARAMETERS + CAP_PARAMETERS},
}


_KIND_OF = {declared: kind for kind, declared in KINDS.items()}


def parameter_specs(scenario: PlanningProblem,
                    horizon: Optional[int] = None) -> List[ParameterSpec]:
    """Every parameter of the planner; the problem parameters default to ``scenario``'s.

    Parameters
    ----------
    scenario : PlanningProblem
        The built-in default problem.
    horizon : int, optional
        The start-up ``horizon``: when it is not the scenario's, ``initial_path`` defaults
        to ``[]`` (a straight line to the goal; the scenario's path has the scenario's K
        controls), so a parameter file may set any horizon without an initial path.

    Returns
    -------
    list of ParameterSpec
        The problem parameters (:data:`PROBLEM_PARAMETER_DOCS`), then
        :data:`PLANNER_PARAMETERS`; ranges from :data:`PARAMETER_RANGES`.
    """
    defaults = problem_parameters.problem_to_parameters(scenario)
    if horizon is not None and horizon != defaults['horizon']:
        defaults['initial_path'] = []
    docs = [(name, defaults[name], description, constraints)
            for name, (description, constraints) in PROBLEM_PARAMETER_DOCS.items()]
    docs += [(name, default, description, constraints)
             for name, (default, description, constraints) in PLANNER_PARAMETERS.items()]
    return [ParameterSpec(name, _KIND_OF[PARAMETER_TYPES[name]], default, description,
                          constraints, range=PARAMETER_RANGES.get(name),
                          read_only=name in READ_ONLY_PARAMETERS)
            for name, default, description, constraints in docs]

@dataclass(frozen=True)
class PlannerSettings:
    """Everything the parameters set: the default problem and the solver defaults."""

    problem: PlanningProblem
    default_objective: str
    default_og_measure: str
    max_iterations: int
    time_limit: float
    frame_id: str
    lin_aware_quadrature: str = DEFAULT_QUADRATURE
    #: The caps of a request: ``name -> value`` of :data:`CAP_PARAMETERS`.
    caps: Mapping[str, int] = dataclasses.field(default_factory=lambda: {
        name: PLANNER_PARAMETERS[name][0] for name in CAP_PARAMETERS})
    #: The worker pool: ``solver_workers``, ``max_queued_requests``, ``worker_memory_limit``.
    pool: Mapping[str, int] = dataclasses.field(default_factory=lambda: {
        name: PLANNER_PARAMETERS[name][0] for name in READ_ONLY_PARAMETERS})


def settings_from_parameters(values: Mapping[str, Any],
                             base: Optional[PlanningProblem] = None) -> PlannerSettings:
    """Build validated settings from parameter values.

    Parameters
    ----------
    values : mapping
        Parameter name -> value: the problem parameters
        (:data:`og_planner.ros.problem_parameters.PARAMETER_FIELDS`) and :data:`PLANNER_PARAMETERS`.
    base : PlanningProblem, optional
        Supplies problem parameters missing from ``values`` and the problem's label.

    Returns
    -------
    PlannerSettings

    Raises
    ------
    ProblemError
        The message names the parameter and its value.
    """
    problem = problem_parameters.problem_from_parameters(values, base)
    objective, _ = check_objective(
        values.get('default_objective', PLANNER_PARAMETERS['default_objective'][0]),
        extra_objectives=EXTRA_OBJECTIVES, objective_field='default_objective')
    measure = check_measure(
        values.get('default_og_measure', PLANNER_PARAMETERS['default_og_measure'][0]),
        'default_og_measure')
    iterations = values.get('max_iterations', PLANNER_PARAMETERS['max_iterations'][0])
    if isinstance(iterations, bool) or not isinstance(iterations, int) \
            or not 1 <= iterations <= MAX_ITERATIONS:
        raise ProblemError.for_field('max_iterations', iterations,
                                     f'must be an integer >= 1 and <= {MAX_ITERATIONS}')
    time_limit = values.get('time_limit', PLANNER_PARAMETERS['time_limit'][0])
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)):
        raise ProblemError.for_field('time_limit', time_limit, 'must be a number of seconds')
    check_time_limit('time_limit', time_limit, '0 = no limit')
    frame_id = check_name('frame_id', values.get('frame_id', PLANNER_PARAMETERS['frame_id'][0]),
                          allow_empty=False)
    quadrature = check_quadrature('lin_aware_quadrature', values.get(
        'lin_aware_quadrature', PLANNER_PARAMETERS['lin_aware_quadrature'][0]))
    limits = {}
    for name in CAP_PARAMETERS + READ_ONLY_PARAMETERS:
        value = values.get(name, PLANNER_PARAMETERS[name][0])
        low, high = PARAMETER_RANGES[name]
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise ProblemError.for_field(name, value, f'must be an integer in [{low}, {high}]')
        if name == 'worker_memory_limit' and 0 < value < MIN_WORKER_MEMORY_LIMIT:
            raise ProblemError.for_field(
                name, value, f'must be 0 (no limit) or at least {MIN_WORKER_MEMORY_LIMIT} '
                             f'bytes: a solver worker needs about 300 MB of address space to '
                             'solve the smallest problem')
        limits[name] = int(value)
    return PlannerSettings(problem, objective, measure, int(iterations), float(time_limit),
                           frame_id, quadrature,
                           caps={n: limits[n] for n in CAP_PARAMETERS},
                           pool={n: limits[n] for n in READ_ONLY_PARAMETERS})


def check_quadrature(field: str, name: Any) -> str:
    """``name`` if it is a quadrature of ``lin_aware`` (:data:`QUADRATURES`).

    Raises
    ------
    ProblemError
        Naming ``field`` (the parameter or the request field).
    """
    try:
        quadrature_rule(name)
    except ProblemError as err:
        raise field_values.renamed_error(err, {'quadrature': field}) from None
    return str(name)


def check_time_limit(field: str, value: float, zero: str) -> None:
    """Refuse a time limit outside ``[0, MAX_TIME_LIMIT]`` (``zero`` says what 0 means)."""
    if not math.isfinite(value) or not 0 <= value <= MAX_TIME_LIMIT:
        raise ProblemError.for_field(
            field, value, f'must be a finite number of seconds >= 0 and <= {MAX_TIME_LIMIT:g} '
                          f'({zero})')


#: The string fields of a Plan request (``Plan.Request``, ``PlanTrajectory.Goal``).
REQUEST_STRING_FIELDS = ('objective', 'og_measure', 'lin_aware_quadrature', 'plan_id',
                         'problem.motion_model', 'problem.observation_model')
#: The array fields of a request's problem and their largest lengths (the vectors and
#: the flat matrices of the largest motion model).
PROBLEM_ARRAY_LENGTHS = {
    'problem.start_mean': MAX_STATE_DIM, 'problem.goal': 2,
    'problem.initial_covariance': MAX_STATE_DIM ** 2,
    'problem.process_noise': MAX_STATE_DIM ** 2,
    'problem.control_weight': MAX_STATE_DIM ** 2,
}


def _field(request: Any, name: str) -> Any:
    value = request
    for part in name.split('.'):
        value = getattr(value, part)
    return value


def _too_long(field: str, count: int, what: str, cap: int, cap_name: str) -> ProblemError:
    return ProblemError(f'{field}: {count} {what}; at most {cap_name} = {cap}', field=field)


def check_request_sizes(request: Any, settings: PlannerSettings) -> None:
    """Refuse a request whose strings or arrays exceed their caps, before anything is read.

    Every string field (:data:`REQUEST_STRING_FIELDS`: at most
    :data:`~og_planner.core.models.problem.MAX_NAME_LENGTH` characters), the problem's vectors and
    matrices (:data:`PROBLEM_ARRAY_LENGTHS`), ``problem.landmarks`` (``max_landmarks``),
    ``initial_guess`` (``max_initial_guess`` values), ``problem.obstacles`` (at most
    :data:`~og_planner.core.models.obstacles.MAX_OBSTACLES`, each at most
    ``2 MAX_VERTICES`` corner values) and ``problem.horizon`` (``max_horizon``; 0 takes the
    default, which is checked too).

    Raises
    ------
    ProblemError
        Naming the field, its size and the cap (a parameter name where it is one).
    """
    limit = core_problem.MAX_NAME_LENGTH
    for name in REQUEST_STRING_FIELDS:
        value = _field(request, name)
        if len(value) > limit:
            raise _too_long(name, len(value), 'characters', limit, 'MAX_NAME_LENGTH')
    for name, cap in PROBLEM_ARRAY_LENGTHS.items():
        count = len(_field(request, name))
        if count > cap:
            raise _too_long(name, count, 'values', cap, 'the largest motion model\'s size')
    caps = settings.caps
    count = len(request.problem.landmarks)
    if count > caps['max_landmarks']:
        raise _too_long('problem.landmarks', count, 'landmarks', caps['max_landmarks'],
                        'max_landmarks')
    count = len(request.initial_guess)
    if count > caps['max_initial_guess']:
        raise _too_long('initial_guess', count, 'values', caps['max_initial_guess'],
                        'max_initial_guess')
    obstacles = request.problem.obstacles
    if len(obstacles) > MAX_OBSTACLES:
        raise _too_long('problem.obstacles', len(obstacles), 'obstacles', MAX_OBSTACLES,
                        'MAX_OBSTACLES')
    for i, obstacle in enumerate(obstacles):
        if len(obstacle.vertices) > 2 * MAX_VERTICES:
            raise _too_long(f'problem.obstacles[{i}].vertices', len(obstacle.vertices),
                            'values', 2 * MAX_VERTICES, '2 x MAX_VERTICES')
    horizon = int(request.problem.horizon) or int(settings.problem.horizon)
    if horizon > caps['max_horizon']:
        raise ProblemError(f'problem.horizon = {horizon}: at most max_horizon = '
                           f'{caps["max_horizon"]}', field='problem.horizon')


def check_budget(problem: PlanningProblem, objective: str, settings: PlannerSettings) -> int:
    """Refuse a solve whose estimated memory exceeds ``max_request_bytes``; the estimate.

    The estimate is :func:`og_planner.planner.budget.estimate_solve_bytes` (before any of
    the solve's arrays exist).

    Raises
    ------
    ProblemError
        Naming ``problem.horizon``, ``problem.landmarks`` (and ``problem.obstacles``), the
        estimate and the cap.
    """
    motion = problem.motion()
    needed = estimate_solve_bytes(int(problem.horizon), int(problem.landmarks.shape[0]),
                                  objective, state_dim=motion.n_x, control_dim=motion.n_u,
                                  motion_model=problem.motion_model,
                                  obstacles=len(problem.obstacles))
    cap = settings.caps['max_request_bytes']
    if needed > cap:
        obstacles = (f', problem.obstacles = {len(problem.obstacles)} obstacles'
                     if problem.obstacles else '')
        raise ProblemError(
            f'problem.horizon = {int(problem.horizon)}, problem.landmarks = '
            f'{int(problem.landmarks.shape[0])} landmarks{obstacles}: a {objective} solve '
            'needs an '
            f'estimated {format_bytes(needed)}; at most max_request_bytes = {cap} '
            f'({format_bytes(cap)})', field='problem.horizon')
    return needed


def job_from_request(request: Any, settings: PlannerSettings) -> PlanJob:
    """Build the validated job of a Plan request; empty fields take ``settings``' defaults.

    Sizes are checked first (:func:`check_request_sizes`), then the values, then the
    memory budget (:func:`check_budget`), all before the solve allocates anything.
    A ``PlanTrajectory`` goal has the same fields and is read the same way.

    Parameters
    ----------
    request : og_interfaces_msgs.srv.Plan.Request
    settings : PlannerSettings

    Raises
    ------
    ProblemError
        Naming the request field (``problem.initial_covariance``, ``objective``, ...)
        and its value.
    """
    check_request_sizes(request, settings)
    objective, measure = check_objective(
        request.objective or settings.default_objective, request.og_measure or None,
        extra_objectives=EXTRA_OBJECTIVES, measure_field='og_measure',
        default_measure=settings.default_og_measure)
    check_time_limit('time_limit', request.time_limit, '0 = default')
    if request.max_iterations > MAX_ITERATIONS:
        raise ProblemError.for_field('max_iterations', request.max_iterations,
                                     f'must be <= {MAX_ITERATIONS} (0 = default)')
    problem = conversions.problem_from_msg(request.problem, settings.problem)
    check_budget(problem, objective, settings)
    if len(request.initial_guess):
        initial = conversions.initial_guess_from_msg(request.initial_guess, problem)
    else:
        initial = problem.initial_guess()
    time_limit = request.time_limit or settings.time_limit
    quadrature = check_quadrature('lin_aware_quadrature',
                                  request.lin_aware_quadrature or settings.lin_aware_quadrature)
    plan_id, revision, start_step = conversions.check_plan_identity(
        getattr(request, 'plan_id', ''), getattr(request, 'revision', 0),
        getattr(request, 'start_step', 0))
    return PlanJob(problem=problem, objective=objective, measure=measure,
                   initial_controls=np.asarray(initial, dtype=float),
                   max_iterations=int(request.max_iterations or settings.max_iterations),
                   time_limit=float(time_limit) if time_limit > 0 else None,
                   quadrature=quadrature, plan_id=plan_id, revision=revision,
                   start_step=start_step)
