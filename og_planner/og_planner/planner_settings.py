"""The planner node's parameters and requests, as data: specs, settings, jobs.

:func:`parameter_specs` lists the parameters ``planner_node`` declares (through
:mod:`og_planner.parameters`); :func:`settings_from_parameters` turns their values into
validated :class:`PlannerSettings`; :func:`job_from_request` turns a Plan request into a
validated :class:`PlanJob` (empty fields take the settings' defaults) and :func:`run_job`
asks the core. Every check raises :class:`~og_planner.core.errors.ProblemError` naming the
parameter or request field and its value (the ranges: :mod:`og_planner.planner_node`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np

from rclpy.parameter import Parameter

from og_planner import conversions
from og_planner.parameters import KINDS, ParameterSpec
from og_planner.core import optimizer
from og_planner.core import problem as core_problem
from og_planner.core.errors import ProblemError
from og_planner.core.gramian import MEASURES, check_measure
from og_planner.core.lin_aware import DEFAULT_QUADRATURE, QUADRATURES, quadrature_rule
from og_planner.core.objectives import check_objective
from og_planner.core.problem import PlanningProblem, check_name

#: Request objectives beyond the core's: "initial" (evaluate the initial guess).
EXTRA_OBJECTIVES: Tuple[str, ...] = ('initial',)
#: Objectives of a Plan request: the core's, plus :data:`EXTRA_OBJECTIVES`.
OBJECTIVES: Tuple[str, ...] = tuple(optimizer.OBJECTIVES) + EXTRA_OBJECTIVES

#: Largest solver iteration limit (parameter ``max_iterations``, request ``max_iterations``).
MAX_ITERATIONS = 100_000
#: Largest solver wall-time limit [s] (parameter and request ``time_limit``): one hour.
MAX_TIME_LIMIT = 3600.0

#: Ranges of the scalar parameters' descriptors: name -> (low, high) (the core's bounds).
PARAMETER_RANGES: Dict[str, Tuple[float, float]] = {
    **conversions.SYSTEM_PARAMETER_RANGES,
    'horizon': (1, core_problem.MAX_HORIZON),
    'max_iterations': (1, MAX_ITERATIONS),
    'goal_radius': (0.0, core_problem.MAX_COORDINATE),
    'control_bound': (0.0, core_problem.MAX_CONTROL_BOUND),
    'time_limit': (0.0, MAX_TIME_LIMIT),
}

#: ``name: (description, additional_constraints)`` of the problem parameters.
PROBLEM_PARAMETER_DOCS: Dict[str, Tuple[str, str]] = {
    'motion_model': ('Motion model of the robot.', '"single_integrator" or "unicycle"'),
    'observation_model': ('Observation model, one measurement per landmark.',
                          '"range", "range_squared" or "bearing"'),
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
    'landmark_ids': ('Landmark ids, one per landmark (RangeMeasurement.landmark_ids).',
                     'unique, 0 <= id <= 2^31 - 1; as many as landmark_positions has points'),
    'landmark_positions': ('Landmark positions in the map frame, flat x0, y0, x1, y1, ... [m].',
                           'an even count, 1 to 200 points, finite, |.| <= 1e6'),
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
}

_T = Parameter.Type
#: Declared (static) type of every parameter.
PARAMETER_TYPES: Dict[str, Parameter.Type] = {
    'motion_model': _T.STRING, 'observation_model': _T.STRING,
    'start_mean': _T.DOUBLE_ARRAY, 'initial_covariance': _T.DOUBLE_ARRAY,
    'process_noise': _T.DOUBLE_ARRAY, 'measurement_noise': _T.DOUBLE,
    'distance_noise_coeff': _T.DOUBLE, 'landmark_ids': _T.INTEGER_ARRAY,
    'landmark_positions': _T.DOUBLE_ARRAY, 'goal': _T.DOUBLE_ARRAY, 'goal_radius': _T.DOUBLE,
    'horizon': _T.INTEGER, 'control_bound': _T.DOUBLE, 'control_weight': _T.DOUBLE_ARRAY,
    'initial_path': _T.DOUBLE_ARRAY,
    'default_objective': _T.STRING, 'default_og_measure': _T.STRING,
    'lin_aware_quadrature': _T.STRING,
    'max_iterations': _T.INTEGER, 'time_limit': _T.DOUBLE, 'frame_id': _T.STRING,
}


_KIND_OF = {declared: kind for kind, declared in KINDS.items()}


def parameter_specs(scenario: PlanningProblem) -> List[ParameterSpec]:
    """Every parameter of the planner; the problem parameters default to ``scenario``'s.

    Parameters
    ----------
    scenario : PlanningProblem
        The built-in default problem.

    Returns
    -------
    list of ParameterSpec
        The problem parameters (:data:`PROBLEM_PARAMETER_DOCS`), then
        :data:`PLANNER_PARAMETERS`; ranges from :data:`PARAMETER_RANGES`.
    """
    defaults = conversions.problem_to_parameters(scenario)
    docs = [(name, defaults[name], description, constraints)
            for name, (description, constraints) in PROBLEM_PARAMETER_DOCS.items()]
    docs += [(name, default, description, constraints)
             for name, (default, description, constraints) in PLANNER_PARAMETERS.items()]
    return [ParameterSpec(name, _KIND_OF[PARAMETER_TYPES[name]], default, description,
                          constraints, range=PARAMETER_RANGES.get(name))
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


@dataclass(frozen=True)
class PlanJob:
    """One validated request: what the core is asked to do."""

    problem: PlanningProblem
    objective: str
    measure: Optional[str]
    initial_controls: np.ndarray
    max_iterations: int
    time_limit: Optional[float]
    quadrature: str = DEFAULT_QUADRATURE
    #: Plan identity (``Plan.Request.plan_id``): empty for a new plan (the node assigns one).
    plan_id: str = ''
    revision: int = 0
    start_step: int = 0


def settings_from_parameters(values: Mapping[str, Any],
                             base: Optional[PlanningProblem] = None) -> PlannerSettings:
    """Build validated settings from parameter values.

    Parameters
    ----------
    values : mapping
        Parameter name -> value: the problem parameters
        (:data:`og_planner.conversions.PARAMETER_FIELDS`) and :data:`PLANNER_PARAMETERS`.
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
    problem = conversions.problem_from_parameters(values, base)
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
    return PlannerSettings(problem, objective, measure, int(iterations), float(time_limit),
                           frame_id, quadrature)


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
        raise conversions.renamed_error(err, {'quadrature': field}) from None
    return str(name)


def check_time_limit(field: str, value: float, zero: str) -> None:
    """Refuse a time limit outside ``[0, MAX_TIME_LIMIT]`` (``zero`` says what 0 means)."""
    if not math.isfinite(value) or not 0 <= value <= MAX_TIME_LIMIT:
        raise ProblemError.for_field(
            field, value, f'must be a finite number of seconds >= 0 and <= {MAX_TIME_LIMIT:g} '
                          f'({zero})')


def job_from_request(request: Any, settings: PlannerSettings) -> PlanJob:
    """Build the validated job of a Plan request; empty fields take ``settings``' defaults.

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
    objective, measure = check_objective(
        request.objective or settings.default_objective, request.og_measure or None,
        extra_objectives=EXTRA_OBJECTIVES, measure_field='og_measure',
        default_measure=settings.default_og_measure)
    check_time_limit('time_limit', request.time_limit, '0 = default')
    if request.max_iterations > MAX_ITERATIONS:
        raise ProblemError.for_field('max_iterations', request.max_iterations,
                                     f'must be <= {MAX_ITERATIONS} (0 = default)')
    problem = conversions.problem_from_msg(request.problem, settings.problem)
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


def run_job(job: PlanJob) -> optimizer.PlanResult:
    """Ask the core: evaluate the initial guess (``initial``) or optimize."""
    if job.objective == 'initial':
        return optimizer.evaluate(job.problem, job.initial_controls)
    return optimizer.plan(job.problem, objective=job.objective, measure=job.measure,
                          initial_controls=job.initial_controls,
                          max_iterations=job.max_iterations, time_limit=job.time_limit,
                          quadrature=job.quadrature)
