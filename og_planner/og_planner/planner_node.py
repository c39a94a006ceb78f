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

The node converts messages and calls :mod:`og_planner.core`; it does no math.
"""
from __future__ import annotations

import math
import sys
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from visualization_msgs.msg import MarkerArray

from og_interfaces_msgs.msg import BeliefTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner import conversions, markers
from og_planner.parameters import refuse_unless_valid
from og_planner.core import optimizer
from og_planner.core.errors import ProblemError
from og_planner.core.gramian import MEASURES
from og_planner.core.problem import PlanningProblem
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

#: ``name: (description, additional_constraints)`` of the problem parameters.
PROBLEM_PARAMETER_DOCS: Dict[str, Tuple[str, str]] = {
    'motion_model': ('Motion model of the robot.', '"single_integrator" or "unicycle"'),
    'observation_model': ('Observation model, one measurement per landmark.',
                          '"range", "range_squared" or "bearing"'),
    'start_mean': ('Mean of the initial belief x̂0 = x^p_0 (length n).', 'finite'),
    'initial_covariance': ('Initial covariance Σx0 = P⁺_0, n x n row-major.',
                           'symmetric positive semi-definite'),
    'process_noise': ('Process-noise covariance Σω, n x n row-major.',
                      'symmetric positive semi-definite'),
    'measurement_noise': ('Measurement-noise variance σν of each landmark measurement.', '> 0'),
    'distance_noise_coeff': ('Distance-dependent noise c: variance σν + c r_i² (0 = off).',
                             '>= 0'),
    'landmark_ids': ('Landmark ids, one per landmark (RangeMeasurement.landmark_ids).',
                     'unique; as many as landmark_positions has points'),
    'landmark_positions': ('Landmark positions in the map frame, flat x0, y0, x1, y1, ... [m].',
                           'an even count >= 2, finite'),
    'goal': ('Goal position x_g (x, y) [m].', 'length 2, finite'),
    'goal_radius': ('Goal radius r_g: the plan must end within r_g of the goal [m].', '> 0'),
    'horizon': ('Planning horizon K (number of controls; K + 1 beliefs).',
                '>= 1; the goal must be reachable in K steps'),
    'control_bound': ('Control-norm bound r_u: ||u_t|| <= r_u.', '> 0'),
    'control_weight': ('Control weight W^u, m x m row-major (empty = zero weight).',
                       'symmetric positive semi-definite'),
    'initial_path': ('Initial path as flat K x m controls, row-major (empty = a straight line '
                     'to the goal). Reset to empty when horizon changes and it no longer fits.',
                     'K x m values'),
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
                       '>= 1'),
    'time_limit': (0.0, 'Solver wall-time limit [s] of a request whose time_limit is 0 '
                        '(0 = none).', '>= 0'),
    'frame_id': (conversions.MAP_FRAME, 'Frame of the published plan, path and markers '
                                        '(REP-105).', 'non-empty'),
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
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ProblemError.for_field('max_iterations', iterations, 'must be an integer >= 1')
    time_limit = values.get('time_limit', PLANNER_PARAMETERS['time_limit'][0])
    if isinstance(time_limit, bool) or not isinstance(time_limit, (int, float)) \
            or not math.isfinite(time_limit) or time_limit < 0:
        raise ProblemError.for_field('time_limit', time_limit,
                                     'must be a finite number of seconds >= 0 (0 = no limit)')
    frame_id = values.get('frame_id', PLANNER_PARAMETERS['frame_id'][0])
    if not isinstance(frame_id, str) or not frame_id.strip():
        raise ProblemError.for_field('frame_id', frame_id, 'must be a non-empty frame name')
    return PlannerSettings(problem, objective, measure, int(iterations), float(time_limit),
                           frame_id)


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
    if not math.isfinite(request.time_limit) or request.time_limit < 0:
        raise ProblemError.for_field('time_limit', request.time_limit,
                                     'must be a finite number of seconds >= 0 (0 = default)')
    problem = conversions.problem_from_msg(request.problem, settings.problem)
    if len(request.initial_guess):
        n_u = problem.motion().n_u
        initial = conversions.matrix(request.initial_guess, 'initial_guess',
                                     int(problem.horizon), n_u)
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
            if path and isinstance(new_k, int) and new_k >= 1 and old_k >= 1 \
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
            self.get_logger().error(f'parameters set but invalid: {err}')
            return
        with self._settings_lock:
            self._settings = settings
        self.get_logger().info('parameters updated: ' + ', '.join(p.name for p in parameters))

    # -- the plan service -------------------------------------------------------------------
    def _on_plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        """Answer a Plan request; whatever goes wrong, answer and keep serving."""
        try:
            return self._plan(request, response)
        except Exception as err:  # noqa: BLE001 - a bug must not take the node down
            self.get_logger().error(f'plan request failed: {type(err).__name__}: {err}\n'
                                    + traceback.format_exc())
            failed = Plan.Response()
            failed.success = False
            failed.solver_status = 'failed'
            failed.message = f'planner error: {type(err).__name__}: {err}'
            return failed

    def _plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        settings = self.settings
        try:
            job = job_from_request(request, settings)
            result = run_job(job)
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
                self._publish(response.trajectory, job.problem, result, settings.frame_id,
                              stamp)
        # (rclpy loggers refuse a different severity from the same call site.)
        if result.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response

    def _invalid(self, response: Plan.Response, err: ProblemError) -> Plan.Response:
        response.success = False
        response.solver_status = INVALID_REQUEST
        response.message = f'invalid request: {err}'
        self.get_logger().warning(response.message)
        return response

    def _publish(self, trajectory: BeliefTrajectory, problem: PlanningProblem,
                 result: optimizer.PlanResult, frame_id: str, stamp: Any) -> None:
        self.trajectory_pub.publish(trajectory)
        self.path_pub.publish(markers.plan_path(result.states, frame_id, stamp))
        self.markers_pub.publish(markers.plan_markers(
            result.states, result.evolution.P_post, problem.landmarks, problem.landmark_ids,
            problem.goal, problem.goal_radius, frame_id, stamp))


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``planner_node``: spin a :class:`PlannerNode` until SIGINT/SIGTERM.

    Returns 0 on a clean stop, 1 when the start-up parameters are invalid.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ProblemError, InvalidParameterTypeException, InvalidParameterValueException) as err:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid parameters: {err}')
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
