"""The planner node (``planner_node``, node name ``planner``): serves ``plan``.

Graph (names relative, docs/ARCHITECTURE.md):

* service ``plan`` (og_interfaces_msgs/srv/Plan), in its own mutually exclusive callback
  group, so a long solve never blocks the parameter services (the node runs in a
  :class:`~rclpy.executors.MultiThreadedExecutor`);
* ``planned_trajectory`` (og_interfaces_msgs/msg/BeliefTrajectory), ``planned_path``
  (nav_msgs/msg/Path) and ``plan_markers`` (visualization_msgs/msg/MarkerArray), all
  reliable, transient-local, depth 1: a late subscriber (RViz, the tracker) gets the
  latest accepted plan. Only successful plans and ``initial`` evaluations are published.

The default problem comes from the node's ROS parameters (the paper's first scenario,
``load_scenario("paper_range_squared")``, when no parameter file is given); each non-empty
field of a request's ``problem`` overrides its default. Parameters are validated before
they are set: the would-be problem is built and validated by the core, and a bad value
is refused with the core's reason (``SetParametersResult(successful=False, reason=...)``).
A bad request is answered with ``success = false``, ``solver_status = "invalid_request"``
and a message naming the field and its value; the node then serves the next request.

Ranges (checked before any value is used; the problem's are the core's,
:mod:`og_planner.core.problem`, so ``og-plan`` refuses the same problems):

* problem parameters / request fields: ``horizon`` in ``[1, MAX_HORIZON = 10000]``;
  at most ``MAX_LANDMARKS = 200`` landmarks, ids in ``[0, 2**31 - 1]`` and unique;
  positions (``start_mean``, ``goal``, landmarks) and the initial path / guess within
  ``+-1e6``; covariance and weight entries, ``measurement_noise`` (``>= 1e-30``) and
  ``distance_noise_coeff`` at most ``1e6``; ``control_bound`` and ``goal_radius`` in
  ``(0, 1e6]``; model names one of the known ones; ``initial_guess`` exactly K x m values;
* ``max_iterations`` (parameter ``>= 1``; request ``0`` = the default) at most
  :data:`MAX_ITERATIONS`; ``time_limit`` in ``[0, MAX_TIME_LIMIT]`` s;
  ``frame_id`` non-empty, at most ``MAX_NAME_LENGTH = 256`` characters;
  ``default_objective`` / ``default_og_measure`` / ``objective`` / ``og_measure`` one of
  the known names.

The scalar parameters also carry the ranges in their descriptors (``IntegerRange`` /
``FloatingPointRange``), so ``ros2 param describe`` shows them and rclpy refuses a value
outside before the callbacks run. Logs and response messages quote at most a bounded
prefix of a bad value (:func:`og_planner.core.errors.format_value`,
:func:`og_planner.core.errors.shorten`).

Shutdown: SIGINT / SIGTERM (handled by :func:`main`, not by rclpy's handlers, so the
context stays valid until the node is done) stops spinning, abandons a solve in progress
(it runs in a daemon thread; the request is answered ``solver_status = "failed"``,
nothing is published), lets a publication in progress finish all three topics (they are
published together under a lock, or not at all), waits for the callbacks, destroys the
node and exits 0.

The node converts messages and calls :mod:`og_planner.core`; it does no math.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from nav_msgs.msg import Path
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from visualization_msgs.msg import MarkerArray

from og_interfaces_msgs.msg import BeliefTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner import conversions, markers
from og_planner.parameters import refuse_unless_valid
from og_planner.core import optimizer
from og_planner.core import problem as core_problem
from og_planner.core.errors import ProblemError, shorten
from og_planner.core.gramian import MEASURES
from og_planner.core.problem import PlanningProblem, check_name
from og_planner.core.scenarios import load_scenario

NODE_NAME = 'planner'
PLAN_SERVICE = 'plan'
TRAJECTORY_TOPIC = 'planned_trajectory'
PATH_TOPIC = 'planned_path'
MARKERS_TOPIC = 'plan_markers'

#: The built-in default problem (used when no parameter file is given).
DEFAULT_SCENARIO = 'paper_range_squared'

#: Objectives of a Plan request: the core's, plus "initial" (evaluate the initial guess).
OBJECTIVES: Tuple[str, ...] = tuple(optimizer.OBJECTIVES) + ('initial',)

#: QoS of the plan topics: reliable, transient-local, depth 1 (a late subscriber gets
#: the latest plan).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Status of a request refused before solving.
INVALID_REQUEST = 'invalid_request'

#: Constraint violations (squared form) above this are reported in the response message.
FEASIBILITY_TOL = 1e-9

#: Largest solver iteration limit (parameter ``max_iterations``, request ``max_iterations``).
MAX_ITERATIONS = 100_000
#: Largest solver wall-time limit [s] (parameter and request ``time_limit``): one hour.
MAX_TIME_LIMIT = 3600.0

#: How often an abandoned-on-shutdown check runs while a solve is in progress [s].
STOP_POLL_PERIOD = 0.05
#: Spin period of :func:`main` (how soon a signal is acted on) [s].
SPIN_PERIOD = 0.1
#: How long a stopping node waits for subscribers to acknowledge the last plan [s].
ACK_TIMEOUT = 2.0

#: Ranges of the scalar parameters' descriptors: name -> (low, high) (the core's bounds).
PARAMETER_RANGES: Dict[str, Tuple[float, float]] = {
    'horizon': (1, core_problem.MAX_HORIZON),
    'max_iterations': (1, MAX_ITERATIONS),
    'goal_radius': (0.0, core_problem.MAX_COORDINATE),
    'control_bound': (0.0, core_problem.MAX_CONTROL_BOUND),
    'measurement_noise': (core_problem.MIN_MEASUREMENT_NOISE, core_problem.MAX_VARIANCE),
    'distance_noise_coeff': (0.0, core_problem.MAX_VARIANCE),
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
    'max_iterations': _T.INTEGER, 'time_limit': _T.DOUBLE, 'frame_id': _T.STRING,
}

_DOUBLE_TYPES = {Parameter.Type.DOUBLE: (Parameter.Type.INTEGER,),
                 Parameter.Type.DOUBLE_ARRAY: (Parameter.Type.INTEGER_ARRAY,)}
_ARRAY_TYPES = (Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY,
                Parameter.Type.INTEGER_ARRAY, Parameter.Type.DOUBLE_ARRAY,
                Parameter.Type.STRING_ARRAY)


@dataclass(frozen=True)
class PlannerSettings:
    """Everything the parameters set: the default problem and the solver defaults."""

    problem: PlanningProblem
    default_objective: str
    default_og_measure: str
    max_iterations: int
    time_limit: float
    frame_id: str


@dataclass(frozen=True)
class PlanJob:
    """One validated request: what the core is asked to do."""

    problem: PlanningProblem
    objective: str
    measure: Optional[str]
    initial_controls: np.ndarray
    max_iterations: int
    time_limit: Optional[float]


def settings_from_parameters(values: Mapping[str, Any],
                             base: Optional[PlanningProblem] = None) -> PlannerSettings:
    """Validated settings from parameter values.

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
    objective = values.get('default_objective', PLANNER_PARAMETERS['default_objective'][0])
    if objective not in OBJECTIVES:
        raise ProblemError.for_field('default_objective', objective,
                                     f'unknown objective; expected one of {OBJECTIVES}')
    measure = values.get('default_og_measure', PLANNER_PARAMETERS['default_og_measure'][0])
    if measure not in MEASURES:
        raise ProblemError.for_field('default_og_measure', measure,
                                     f'unknown Gramian measure; expected one of {MEASURES}')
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
    return PlannerSettings(problem, objective, measure, int(iterations), float(time_limit),
                           frame_id)


def check_time_limit(field: str, value: float, zero: str) -> None:
    """Refuse a time limit outside ``[0, MAX_TIME_LIMIT]`` (``zero`` says what 0 means)."""
    if not math.isfinite(value) or not 0 <= value <= MAX_TIME_LIMIT:
        raise ProblemError.for_field(
            field, value, f'must be a finite number of seconds >= 0 and <= {MAX_TIME_LIMIT:g} '
                          f'({zero})')


def job_from_request(request: Plan.Request, settings: PlannerSettings) -> PlanJob:
    """The validated job of a Plan request; empty fields take ``settings``' defaults.

    Raises
    ------
    ProblemError
        Naming the request field (``problem.initial_covariance``, ``objective``, ...)
        and its value.
    """
    objective = request.objective or settings.default_objective
    if objective not in OBJECTIVES:
        raise ProblemError.for_field('objective', objective,
                                     f'unknown objective; expected one of {OBJECTIVES}')
    if request.og_measure and request.og_measure not in MEASURES:
        raise ProblemError.for_field('og_measure', request.og_measure,
                                     f'unknown Gramian measure; expected one of {MEASURES}')
    measure = (request.og_measure or settings.default_og_measure
               if objective in ('og', 'sfim') else None)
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
    return PlanJob(problem=problem, objective=objective, measure=measure,
                   initial_controls=np.asarray(initial, dtype=float),
                   max_iterations=int(request.max_iterations or settings.max_iterations),
                   time_limit=float(time_limit) if time_limit > 0 else None)


def run_job(job: PlanJob) -> optimizer.PlanResult:
    """Ask the core: evaluate the initial guess (``initial``) or optimize."""
    if job.objective == 'initial':
        return optimizer.evaluate(job.problem, job.initial_controls)
    return optimizer.plan(job.problem, objective=job.objective, measure=job.measure,
                          initial_controls=job.initial_controls,
                          max_iterations=job.max_iterations, time_limit=job.time_limit)


class PlannerNode(Node):
    """Serves ``plan`` and publishes accepted plans (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ProblemError
        When the parameters given at start-up (a parameter file, ``-p`` overrides)
        do not form a valid problem; the message names the parameter.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._settings_lock = threading.Lock()
        # Set once the node stops: no solve result is used and nothing is published after.
        self._stopping = threading.Event()
        # Held while the three plan topics are published: all three or none.
        self._publish_lock = threading.Lock()
        # The daemon threads of the solves (see _solve), to tell whether one was abandoned.
        self._solve_threads: List[threading.Thread] = []
        self._scenario = load_scenario(DEFAULT_SCENARIO)
        defaults = conversions.problem_to_parameters(self._scenario)
        self._types: Dict[str, Parameter.Type] = {}
        for name, (description, constraints) in PROBLEM_PARAMETER_DOCS.items():
            self._declare(name, defaults[name], description, constraints)
        for name, (default, description, constraints) in PLANNER_PARAMETERS.items():
            self._declare(name, default, description, constraints)
        # Start-up values are validated once here; later changes by the callbacks.
        self._settings = settings_from_parameters(self._parameter_values(), self._scenario)
        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_post_set_parameters)

        self.trajectory_pub = self.create_publisher(BeliefTrajectory, TRAJECTORY_TOPIC,
                                                    LATCHED_QOS)
        self.path_pub = self.create_publisher(Path, PATH_TOPIC, LATCHED_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED_QOS)
        # Solves run one at a time, in their own group: parameter services stay responsive.
        self._plan_group = MutuallyExclusiveCallbackGroup()
        self.plan_service = self.create_service(Plan, PLAN_SERVICE, self._on_plan,
                                                callback_group=self._plan_group)
        p = self._settings.problem
        self.get_logger().info(
            f'ready: serving {self.plan_service.srv_name!r}; default problem: '
            f'{p.motion_model}/{p.observation_model}, '
            f'K = {int(p.horizon)}, r_g = {p.goal_radius:g}, {len(p.landmark_ids)} landmarks, '
            f'initial path {"given" if p.initial_controls is not None else "straight"}, '
            f'default objective '
            f'{self._settings.default_objective!r}, frame {self._settings.frame_id!r}')

    # -- parameters -------------------------------------------------------------------------
    def _declare(self, name: str, default: Any, description: str, constraints: str) -> None:
        descriptor = ParameterDescriptor(description=description,
                                         additional_constraints=constraints)
        declared = PARAMETER_TYPES[name]
        if name in PARAMETER_RANGES:
            low, high = PARAMETER_RANGES[name]
            if declared == Parameter.Type.INTEGER:
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                         step=1)]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        self._types[name] = declared
        if isinstance(default, list) and not default:
            # rclpy infers BYTE_ARRAY from []: declare the type, then set the empty value
            # unless an override gave one (no set-callbacks are registered yet).
            self.declare_parameter(name, declared, descriptor)
            if self.get_parameter(name).type_ == Parameter.Type.NOT_SET:
                self.set_parameters([Parameter(name, declared, [])])
        else:
            self.declare_parameter(name, Parameter(name, declared, default).value, descriptor)

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> Dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in self._types}
        values.update({p.name: p.value for p in changes if p.name in self._types})
        return values

    @property
    def settings(self) -> PlannerSettings:
        """The current (validated) settings."""
        with self._settings_lock:
            return self._settings

    def _on_pre_set_parameters(self, parameters: List[Parameter]) -> List[Parameter]:
        """Coerce harmless type differences; drop an initial path that no longer fits.

        An integer for a double (``goal_radius: 1``) becomes a double and an empty array
        of any type (``[]``) the declared array type. When ``horizon`` changes, and the
        current ``initial_path`` is not part of the same change and no longer has K x m
        values, ``initial_path`` is reset to ``[]`` (a straight line), as a request that
        changes the horizon does not use the default initial path either.
        """
        out = []
        for param in parameters:
            declared = self._types.get(param.name)
            if declared is not None and param.type_ != declared:
                if param.type_ in _DOUBLE_TYPES.get(declared, ()):
                    if declared == Parameter.Type.DOUBLE:
                        param = Parameter(param.name, declared, float(param.value))
                    else:
                        param = Parameter(param.name, declared, [float(v) for v in param.value])
                elif declared in _ARRAY_TYPES and param.type_ in _ARRAY_TYPES \
                        and len(param.value) == 0:
                    param = Parameter(param.name, declared, [])
            out.append(param)
        names = {p.name for p in out}
        if 'horizon' in names and 'initial_path' not in names:
            new_k = next(p.value for p in out if p.name == 'horizon')
            old_k = int(self.get_parameter('horizon').value)
            path = list(self.get_parameter('initial_path').value)
            if path and isinstance(new_k, int) and 1 <= new_k <= core_problem.MAX_HORIZON \
                    and old_k >= 1 \
                    and len(path) != new_k * (len(path) // old_k):
                self.get_logger().warning(
                    f'horizon {old_k} -> {new_k}: initial_path ({old_k} controls) no longer '
                    'fits; reset to [] (a straight line to the goal)')
                out.append(Parameter('initial_path', Parameter.Type.DOUBLE_ARRAY, []))
        return out

    def _on_set_parameters(self, parameters: List[Parameter]) -> SetParametersResult:
        """Refuse a change that does not give a valid problem / setting, with the reason."""
        return refuse_unless_valid(
            self.get_logger(), parameters,
            lambda: settings_from_parameters(self._parameter_values(parameters), self._scenario))

    def _on_post_set_parameters(self, parameters: List[Parameter]) -> None:
        """Rebuild the settings from the (already validated) parameters."""
        try:
            settings = settings_from_parameters(self._parameter_values(), self._scenario)
        except ProblemError as err:  # pragma: no cover - validated in _on_set_parameters
            self.get_logger().error(shorten(f'parameters set but invalid: {err}'))
            return
        with self._settings_lock:
            self._settings = settings
        self.get_logger().info('parameters updated: ' + ', '.join(p.name for p in parameters))

    # -- the plan service -------------------------------------------------------------------
    def _on_plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        """Answer a Plan request; whatever goes wrong, answer and keep serving."""
        try:
            return self._plan(request, response)
        except _Stopped:
            return self._failed('planner shutting down: the request was dropped (nothing '
                                'published)')
        except Exception as err:  # noqa: BLE001 - a bug must not take the node down
            # Bounded: an exception's text may quote (parts of) the request.
            self.get_logger().error(shorten(f'plan request failed: {type(err).__name__}: {err}')
                                    + '\n' + shorten(traceback.format_exc(), 4000))
            return self._failed(shorten(f'planner error: {type(err).__name__}: {err}'))

    @staticmethod
    def _failed(message: str) -> Plan.Response:
        failed = Plan.Response()
        failed.success = False
        failed.solver_status = 'failed'
        failed.message = message
        return failed

    def _plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        settings = self.settings
        if self._stopping.is_set():
            raise _Stopped()
        try:
            job = job_from_request(request, settings)
            result = self._solve(job)
        except ProblemError as err:
            return self._invalid(response, err)

        response.solver_status = result.status
        response.success = bool(result.success)
        response.objective_value = float(result.objective_value)
        response.sum_trace_covariance = float(result.sum_trace)
        response.iterations = int(result.iterations)
        response.solve_time = float(result.solve_time)
        response.message = (
            f'{job.objective}{"/" + job.measure if job.measure else ""}: {result.status} '
            f'({result.message}); {result.iterations} iterations, '
            f'{1e3 * result.solve_time:.1f} ms, sum tr P+ = {result.sum_trace:.6g}')
        if result.constraint_violation > FEASIBILITY_TOL:
            response.message += f', constraint violation {result.constraint_violation:.3g}'
        if result.evolution is not None:
            stamp = self.get_clock().now().to_msg()
            response.trajectory = conversions.trajectory_to_msg(
                job.problem, result.states, result.evolution.P_post, result.controls,
                job.objective, job.measure, stamp=stamp, frame_id=settings.frame_id)
            if result.success or job.objective == 'initial':
                if not self._publish(response.trajectory, job.problem, result,
                                     settings.frame_id, stamp):
                    raise _Stopped()
        # (rclpy loggers refuse a different severity from the same call site.)
        if result.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response

    def _solve(self, job: PlanJob) -> optimizer.PlanResult:
        """:func:`run_job` in a daemon thread, abandoned (:class:`_Stopped`) when stopping.

        The core has no cancellation; a daemon thread lets the process exit promptly on
        SIGINT / SIGTERM mid-solve (its result is dropped) instead of waiting for it.
        """
        box: Dict[str, Any] = {}
        done = threading.Event()

        def work() -> None:
            try:
                box['result'] = run_job(job)
            except BaseException as err:  # noqa: BLE001 - re-raised in the callback
                box['error'] = err
            finally:
                done.set()

        thread = threading.Thread(target=work, name='planner_solve', daemon=True)
        with self._settings_lock:
            self._solve_threads = [t for t in self._solve_threads if t.is_alive()] + [thread]
        thread.start()
        while not done.wait(STOP_POLL_PERIOD):
            if self._stopping.is_set():
                raise _Stopped()
        if 'error' in box:
            raise box['error']
        return box['result']

    def _invalid(self, response: Plan.Response, err: ProblemError) -> Plan.Response:
        response.success = False
        response.solver_status = INVALID_REQUEST
        response.message = shorten(f'invalid request: {err}')
        self.get_logger().warning(response.message)
        return response

    def _publish(self, trajectory: BeliefTrajectory, problem: PlanningProblem,
                 result: optimizer.PlanResult, frame_id: str, stamp: Any) -> bool:
        """Publish the plan on the three topics together; False (nothing sent) if stopping."""
        path = markers.plan_path(result.states, frame_id, stamp)
        marker_array = markers.plan_markers(
            result.states, result.evolution.P_post, problem.landmarks, problem.landmark_ids,
            problem.goal, problem.goal_radius, frame_id, stamp)
        with self._publish_lock:
            if self._stopping.is_set():
                return False
            self.trajectory_pub.publish(trajectory)
            self.path_pub.publish(path)
            self.markers_pub.publish(marker_array)
        return True

    # -- shutdown ---------------------------------------------------------------------------
    def solve_running(self) -> bool:
        """True while a solve thread (e.g. one abandoned by :meth:`request_stop`) runs."""
        with self._settings_lock:
            return any(t.is_alive() for t in self._solve_threads)

    def request_stop(self) -> None:
        """Stop: a solve in progress is abandoned and nothing more is published.

        A publication in progress finishes (all three topics) before this returns.
        Idempotent; :meth:`destroy_node` calls it.
        """
        self._stopping.set()
        with self._publish_lock:
            pass

    def destroy_node(self) -> None:
        """:meth:`request_stop`, let subscribers acknowledge the last plan, then destroy."""
        self.request_stop()
        with self._publish_lock:
            for pub in (self.trajectory_pub, self.path_pub, self.markers_pub):
                try:
                    pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
                except Exception:  # noqa: BLE001 - best effort; the context may be gone
                    pass
            super().destroy_node()


class _Stopped(Exception):
    """The node is stopping: the request in progress is dropped."""


def drain_executor(executor: MultiThreadedExecutor, timeout: float = 10.0) -> None:
    """Shut ``executor`` down and wait until the callbacks it started have returned.

    ``Executor.shutdown`` is documented to wait for the callbacks, but rclpy 7.1
    (Jazzy) tests ``_is_shutdown`` right after setting it and never waits; the
    multi-threaded executor's thread pool is not shut down either. So also wait for
    its work tracker and its pool (private attributes, used only when present): only
    then can the node be destroyed without a callback still using its publishers or
    service (``InvalidHandle: ... destruction was requested``).
    """
    executor.shutdown(timeout_sec=timeout)
    tracker = getattr(executor, '_work_tracker', None)
    if tracker is not None:
        tracker.wait(timeout)
    pool = getattr(executor, '_executor', None)
    if pool is not None:
        pool.shutdown(wait=True)


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``planner_node``: spin a :class:`PlannerNode` until SIGINT/SIGTERM.

    The signals are handled here (rclpy's own handlers are off, they would invalidate the
    context under a running callback): spinning stops, the node stops (a solve in progress
    is abandoned, a publication in progress completes), the callbacks are waited for
    (:func:`drain_executor`), then the node is destroyed.

    When a solve was abandoned and its daemon thread still runs, the process ends with
    ``os._exit`` once everything is cleaned up (streams flushed): a normal interpreter exit
    would stop that thread mid-computation, after which OpenBLAS's exit handler
    (``gotoblas_quit`` -> ``blas_thread_shutdown_``) can wait forever for its worker
    thread (seen with gdb: the process hung after ``main`` returned).

    Returns 0 on a clean stop, 1 when the start-up parameters are invalid.
    """
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    code = 0
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
        node.get_logger().info('stopping: a solve in progress is dropped, nothing more is '
                               'published')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ProblemError, InvalidParameterTypeException, InvalidParameterValueException) as err:
        rclpy.logging.get_logger(NODE_NAME).fatal(shorten(f'invalid parameters: {err}'))
        code = 1
    finally:
        if node is not None:
            node.request_stop()
        if executor is not None:
            drain_executor(executor)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if node is not None and node.solve_running():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == '__main__':
    sys.exit(main())
