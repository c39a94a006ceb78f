"""The planner node (``planner_node``, node name ``planner``): serves ``plan``.

Graph (names relative, docs/ARCHITECTURE.md):

* every request is answered (a plan, ``busy``, or a refusal with its reason), never
  dropped: the service and the action's goal, result and cancel services hold
  :data:`REQUEST_QUEUE_DEPTH` requests (:data:`REQUEST_QOS`), far more than the node's own
  queue, so the node decides, not the middleware (docs/PLANNER_REQUESTS.md);
* service ``plan`` (og_interfaces_msgs/srv/Plan) and action ``plan_trajectory``
  (og_interfaces_msgs/action/PlanTrajectory: the same request as goal, the same answer as
  result, feedback per solver iteration, cancel), one code path (:meth:`PlannerNode.serve`);
* solves never run in the node process: a pool of ``solver_workers`` warm worker processes
  (:mod:`og_planner.planner.workers`) with a bounded FIFO queue (``max_queued_requests``;
  one more request is answered at once with ``solver_status = "busy"``), so a long solve
  never blocks other clients nor the parameter services; a worker that dies (OOM killer,
  ``MemoryError`` under its ``worker_memory_limit``) is replaced and its request answered
  ``failed`` with the reason; a canceled goal's worker is killed and replaced (the goal
  ends canceled, ``solver_status = "canceled"``); a solve that overruns its
  ``time_limit`` by more than 4 % + 15 ms is abandoned the same way (``solver_status =
  "time_limit"``, no plan; ``iterations`` and ``solve_time`` say how far it got: the last
  iteration the worker reported and the time since its dispatch), so the answer comes
  within 10 % + 50 ms of the limit;
* ``planned_trajectory`` (og_interfaces_msgs/msg/BeliefTrajectory), ``planned_path``
  (nav_msgs/msg/Path) and ``plan_markers`` (visualization_msgs/msg/MarkerArray), all
  reliable, transient-local, depth 1: a late subscriber (RViz, the tracker) gets the
  latest accepted plan. The markers draw the plan's problem: landmarks, goal, path,
  covariances, and its obstacles (namespaces ``obstacles``, ``obstacle_outlines``,
  ``obstacle_inflated``: :mod:`og_planner.ros.markers`), as the landmarks are. Only
  successful plans and feasible ``initial`` evaluations are published (an evaluated path
  that breaks the control bound or misses the goal ball is answered ``success = false``,
  ``solver_status = "infeasible"``, the message naming the constraint);
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every second and after each request:
  plans served and failed, ``refused requests`` and ``refused parameters`` (changes refused
  by the node's validators; values outside a descriptor's range are refused by rclpy
  itself, with its reason, before the node sees them) and the ``last refusal`` (bounded);
  level WARN while the last request was refused or failed, else OK; and the pool:
  ``running solves``, ``queued requests``, ``busy refusals``, ``canceled requests``,
  ``worker restarts``, ``time-limit kills``, ``worker deaths``.

The default problem comes from the node's ROS parameters (the paper's first scenario,
``load_scenario("paper_range_squared")``, when no parameter file is given); each non-empty
field of a request's ``problem`` overrides its default. Parameters are validated before
they are set: the would-be problem is built and validated by the core, and a bad value
is refused with the core's reason (``SetParametersResult(successful=False, reason=...)``).
A bad request is answered with ``success = false``, ``solver_status = "invalid_request"``
and a message naming the field and its value; the node then serves the next request.

Caps (planner parameters, checked before anything is converted or allocated; a request
beyond one is refused naming the field and the cap): ``max_horizon`` (10000),
``max_landmarks`` (200), ``max_initial_guess`` values (20000), every string field at most
``MAX_NAME_LENGTH`` characters, the problem's vectors and matrices at most the largest
motion model's sizes, and ``max_request_bytes`` (2 GiB): the memory a solve is estimated
to need (:func:`og_planner.planner.budget.estimate_solve_bytes`, from K, the landmark count,
the objective and the method). The defaults fit an 8 GB machine with the default two
workers, each limited to ``worker_memory_limit`` (3 GiB of address space).

Ranges (checked before any value is used; the problem's are the core's,
:mod:`og_planner.core.models.problem`, so ``og-plan`` refuses the same problems):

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
  the known names; ``lin_aware_quadrature`` (parameter, default ``gh``; request field,
  empty = the parameter) ``gh`` or ``ut``.

Objective ``lin_aware`` (docs/LINEARIZATION_AWARE.md): the published trajectory carries the
covariances the plan promises (``PlanResult.planned_P``, not the nominal Riccati),
``sum_trace_covariance`` is their sum and ``BeliefTrajectory.filter`` the filter they
assume (``slr``; ``ekf`` for every other objective); the markers draw the same covariances.

The scalar parameters also carry the ranges in their descriptors (``IntegerRange`` /
``FloatingPointRange``), so ``ros2 param describe`` shows them and rclpy refuses a value
outside before the callbacks run. Logs and response messages quote at most a bounded
prefix of a bad value (:func:`og_planner.core.models.errors.format_value`,
:func:`og_planner.core.models.errors.shorten`).

Shutdown: SIGINT / SIGTERM (handled by :func:`main`, not by rclpy's handlers, so the
context stays valid until the node is done) stops spinning, ends the solver workers
(SIGTERM, then SIGKILL; a request in progress is answered ``solver_status = "failed"``,
"shutting down", nothing is published), lets a publication in progress finish all three
topics (they are published together under a lock, or not at all), waits for the
callbacks, destroys the node and exits 0.

Lifecycle (a managed node, :class:`og_planner.ros.managed_node.ManagedNode`; parameter
``autostart``, default true: configured and activated at start-up):

* ``unconfigured``: only the lifecycle and parameter services (``autostart`` declared);
* ``configure``: the parameters are declared (the first time) and validated, the worker
  pool is started, the topics, the service and the action are created; a refused value or
  a worker that does not start fails the transition (logged; with ``autostart`` true the
  process exits 1 with the reason);
* ``inactive``: every ``plan`` request and ``plan_trajectory`` goal is answered at once
  with ``success = false``, ``solver_status = "inactive"`` and a message saying how to
  activate the node; nothing is published (lifecycle publishers);
* ``activate``: served as described above; ``/diagnostics`` every second;
* ``deactivate``: the solves in progress are abandoned (their workers replaced) and
  answered ``solver_status = "inactive"``; the transition returns once they are answered
  (at most :data:`DEACTIVATE_TIMEOUT` s);
* ``cleanup``: the interfaces are destroyed and the workers ended (the parameters keep
  their values); ``shutdown`` (from any state) ends the process with exit code 0.

The node converts messages and calls :mod:`og_planner.core`; it does no math.
"""
from __future__ import annotations

import math
import sys
import threading
import time
import traceback
import uuid
from collections import defaultdict
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.duration import Duration
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Path
from visualization_msgs.msg import MarkerArray

from og_interfaces_msgs.msg import BeliefTrajectory
from og_interfaces_msgs.action import PlanTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner.ros import conversions, markers
from og_planner.ros.executors import multi_threaded_executor
from og_planner.ros.node_runner import run_node
from og_planner.ros.managed_node import ManagedNode, inactive_reason
from og_planner.ros.parameters import Parameters, declare, declare_parameters
from og_planner.planner.workers import Busy, WorkerPool, WorkerStartError
from og_planner.ros.refusals import RefusalLog
from og_planner.planner.settings import (
    PlannerSettings,
    job_from_request,
    PARAMETER_RANGES,
    parameter_specs,
    settings_from_parameters,
)
from og_planner.planner.worker import PlanJob
from og_planner.core.models import problem as core_problem
from og_planner.core.models.errors import ProblemError, shorten
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning import plan_result

NODE_NAME = 'planner'
PLAN_SERVICE = 'plan'
PLAN_ACTION = 'plan_trajectory'
TRAJECTORY_TOPIC = 'planned_trajectory'
PATH_TOPIC = 'planned_path'
MARKERS_TOPIC = 'plan_markers'

#: The built-in default problem (used when no parameter file is given).
DEFAULT_SCENARIO = 'paper_range_squared'

#: QoS of the plan topics: reliable, transient-local, depth 1 (a late subscriber gets
#: the latest plan).
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Requests (``plan`` requests, goals, result and cancel requests of ``plan_trajectory``)
#: the middleware holds for the node before it takes them (KEEP_LAST: one more drops the
#: oldest, unanswered). rclpy's default (``qos_profile_services_default``) is 10, which
#: silently dropped every request of a burst beyond about 10 pending (issue 19); the node
#: takes a request within milliseconds and answers it ``busy`` when its own queue
#: (``max_queued_requests``) is full, so this depth only needs to hold the requests that
#: arrive between two takes: bursts of :data:`REQUEST_QUEUE_DEPTH` from any number of
#: clients are answered (measured: docs/PLANNER_REQUESTS.md).
REQUEST_QUEUE_DEPTH = 1000

#: QoS of the ``plan`` service and of the action's goal, result and cancel services:
#: reliable, volatile, KEEP_LAST :data:`REQUEST_QUEUE_DEPTH`.
REQUEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REQUEST_QUEUE_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: Status of a request refused before solving.
INVALID_REQUEST = 'invalid_request'
#: Status of a request refused because every worker is busy and the queue is full.
BUSY = 'busy'
#: Status of an evaluation (``initial``) whose path violates a constraint.
INFEASIBLE = 'infeasible'
#: Status (and ending) of a canceled goal.
CANCELED = 'canceled'
#: Status of a request to a planner that is not active (lifecycle state ``inactive``, or
#: deactivated during the solve).
INACTIVE = 'inactive'
#: Status of a solve stopped by its time limit.
TIME_LIMIT = 'time_limit'
#: Status of a solve that failed (a worker's error or death, shutting down).
FAILED = 'failed'
#: Every ``solver_status`` the node itself sets (besides the core's
#: :data:`og_planner.core.planning.plan_result.STATUSES` and ``"evaluated"``).
NODE_STATUSES = (INVALID_REQUEST, BUSY, INFEASIBLE, CANCELED, INACTIVE, TIME_LIMIT, FAILED)
#: Longest wait of a deactivation for the answers of the requests in progress [s].
DEACTIVATE_TIMEOUT = 10.0
#: Executor threads beyond one per running or queued request.
SPARE_THREADS = 3

#: Period of the planner's /diagnostics status [s] (also published after every request).
DIAGNOSTICS_PERIOD = 1.0

#: How long a stopping node waits for subscribers to acknowledge the last plan [s].
ACK_TIMEOUT = 2.0


class PlannerNode(ManagedNode):
    """Serves ``plan`` and ``plan_trajectory`` and publishes accepted plans (module docstring).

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
    WorkerStartError
        When a solver worker does not start (e.g. ``worker_memory_limit`` too small for
        the smallest solve on this machine); :func:`main` exits 1 with the reason.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, refused=(WorkerStartError,), **kwargs)
        self._settings_lock = threading.Lock()
        # Set once the node stops: no solve result is used and nothing is published after.
        self._stopping = threading.Event()
        # Set while the node deactivates: the solves in progress are abandoned.
        self._deactivating = threading.Event()
        # Requests being served (the deactivation waits for their answers).
        self._in_flight = 0
        self._in_flight_done = threading.Condition(self._settings_lock)
        # Held while the three plan topics are published: all three or none.
        self._publish_lock = threading.Lock()
        self._scenario = load_scenario(DEFAULT_SCENARIO)
        #: Refused parameter changes and plan requests, for /diagnostics.
        self.refusals = RefusalLog(('parameters', 'requests'))
        self._served = {'plans': 0, 'failed': 0}
        #: (ok, text) of the last request: served, failed or refused.
        self._last_outcome = (True, 'idle')
        self._params: Optional[Parameters] = None
        self._settings: Optional[PlannerSettings] = None
        #: The solver processes (started and warm in ``configure``; None while unconfigured).
        self.pool: Optional[WorkerPool] = None
        self.trajectory_pub = self.path_pub = self.markers_pub = self._diag_pub = None
        self.plan_service = None
        self.plan_action: Optional[ActionServer] = None
        self._diag_timer = None
        # Requests wait for their worker in executor threads of their own (reentrant group,
        # enough threads: executor_threads()); parameter services stay responsive.
        self._plan_group = ReentrantCallbackGroup()
        self.autostart()

    # -- the lifecycle (og_planner.ros.managed_node) ------------------------------------------
    def configure_node(self) -> None:
        """Declare and validate the parameters, start the worker pool, create the interfaces.

        The parameters are declared once (later configures validate the current values);
        ``initial_path`` defaults to the scenario's path only when ``horizon`` is the
        scenario's, else to ``[]`` (a straight line to the goal), so a parameter file may set
        any horizon without an initial path.

        Raises
        ------
        ProblemError
            A refused parameter value (the message names it).
        WorkerStartError
            A solver worker did not start.
        """
        if self._params is None:
            horizon_spec = next(s for s in parameter_specs(self._scenario)
                                if s.name == 'horizon')
            if not self.has_parameter('horizon'):
                declare(self, horizon_spec)
            # Declared, coerced and validated (start-up and changes) by the parameter layer.
            self._params = declare_parameters(
                self, parameter_specs(self._scenario, self.get_parameter('horizon').value),
                check=lambda values: settings_from_parameters(values, self._scenario),
                pre_set=self._on_pre_set_parameters, refusals=self.refusals)
            self.add_post_set_parameters_callback(self._on_post_set_parameters)
        else:  # configured before: the values are validated again
            self._params.check_all()
        with self._settings_lock:
            self._settings = settings_from_parameters(self._params.values(), self._scenario)
        pool = self._settings.pool
        self.pool = WorkerPool(pool['solver_workers'], pool['max_queued_requests'],
                               pool['worker_memory_limit'])
        self.pool.start()

        self.trajectory_pub = self.create_lifecycle_publisher(BeliefTrajectory,
                                                              TRAJECTORY_TOPIC, LATCHED_QOS)
        self.path_pub = self.create_lifecycle_publisher(Path, PATH_TOPIC, LATCHED_QOS)
        self.markers_pub = self.create_lifecycle_publisher(MarkerArray, MARKERS_TOPIC,
                                                           LATCHED_QOS)
        self._diag_pub = self.create_lifecycle_publisher(DiagnosticArray, '/diagnostics', 10)
        self.plan_service = self.create_service(Plan, PLAN_SERVICE, self._on_plan,
                                                qos_profile=REQUEST_QOS,
                                                callback_group=self._plan_group)
        self.plan_action = ActionServer(
            self, PlanTrajectory, PLAN_ACTION, execute_callback=self._on_plan_goal,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            goal_service_qos_profile=REQUEST_QOS, result_service_qos_profile=REQUEST_QOS,
            cancel_service_qos_profile=REQUEST_QOS,
            callback_group=self._plan_group)

    def activate_node(self) -> None:
        """Serve: the /diagnostics timer; requests are solved from now on."""
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self.publish_diagnostics)
        p, pool = self._settings.problem, self._settings.pool
        self.get_logger().info(
            f'ready: serving {self.plan_service.srv_name!r} and the action '
            f'{PLAN_ACTION!r} with {pool["solver_workers"]} solver workers (pids '
            f'{self.pool.pids()}), up to {pool["max_queued_requests"]} queued; default problem: '
            f'{p.motion_model}/{p.observation_model}, '
            f'K = {int(p.horizon)}, r_g = {p.goal_radius:g}, {len(p.landmark_ids)} landmarks, '
            + (f'{len(p.obstacles)} obstacles (robot radius {p.robot_radius:g} m, delta '
               f'{p.collision_probability:g}), ' if p.obstacles else '')
            + f'initial path {"given" if p.initial_controls is not None else "straight"}, '
            f'default objective '
            f'{self._settings.default_objective!r}, frame {self._settings.frame_id!r}')

    def deactivate_node(self) -> None:
        """Stop serving: the solves in progress are abandoned and answered ``inactive``.

        Waits (at most :data:`DEACTIVATE_TIMEOUT` s) until every request in progress has
        been answered; new ones are refused (``solver_status = "inactive"``).
        """
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = None
        self._deactivating.set()
        try:
            with self._in_flight_done:
                self._in_flight_done.wait_for(lambda: self._in_flight == 0,
                                              timeout=DEACTIVATE_TIMEOUT)
        finally:
            self._deactivating.clear()

    def cleanup_node(self) -> None:
        """End the worker pool and forget the interfaces (the base destroys them)."""
        self._diag_timer = None
        self.plan_action = self.plan_service = None
        with self._publish_lock:
            self.trajectory_pub = self.path_pub = self.markers_pub = self._diag_pub = None
        if self.pool is not None:
            self.pool.stop()
            self.pool = None

    def executor_threads(self) -> int:
        """Threads the node's executor needs: one per running or queued request, and spares.

        The spares serve parameter services, refusals and the action's housekeeping while
        every worker is busy and the queue full.
        """
        if self.pool is None:  # unconfigured (autostart false): the largest pool's
            low_high = (PARAMETER_RANGES['solver_workers'], PARAMETER_RANGES['max_queued_requests'])
            return int(low_high[0][1] + low_high[1][1]) + SPARE_THREADS
        return self.pool.workers + self.pool.max_queued + SPARE_THREADS

    # -- parameters -------------------------------------------------------------------------
    @property
    def settings(self) -> PlannerSettings:
        """The current (validated) settings."""
        with self._settings_lock:
            return self._settings

    def _on_pre_set_parameters(self, parameters: List[Parameter]) -> List[Parameter]:
        """Drop an initial path that no longer fits the new horizon.

        (Runs after the layer's coercion.) When ``horizon`` changes, and the current
        ``initial_path`` is not part of the same change and no longer has K x m values,
        ``initial_path`` is reset to ``[]`` (a straight line), as a request that changes
        the horizon does not use the default initial path either.
        """
        out = list(parameters)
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

    def _on_post_set_parameters(self, parameters: List[Parameter]) -> None:
        """Rebuild the settings from the (already validated) parameters."""
        try:
            settings = settings_from_parameters(self._params.values(), self._scenario)
        except ProblemError as err:  # pragma: no cover - validated by the layer
            self.get_logger().error(shorten(f'parameters set but invalid: {err}'))
            return
        with self._settings_lock:
            self._settings = settings
        self.get_logger().info('parameters updated: ' + ', '.join(p.name for p in parameters))

    # -- the plan service and the plan action: one code path ---------------------------------
    def _on_plan(self, request: Plan.Request, response: Plan.Response) -> Plan.Response:
        """Answer a Plan request (:meth:`serve`)."""
        self.serve(request, response)
        return response

    def _on_goal_request(self, goal: PlanTrajectory.Goal) -> GoalResponse:
        """Accept every goal while running (refusals end the goal with the reason)."""
        return GoalResponse.REJECT if self._stopping.is_set() else GoalResponse.ACCEPT

    def _on_plan_goal(self, goal_handle: Any) -> PlanTrajectory.Result:
        """Execute a PlanTrajectory goal (:meth:`serve`): feedback per iteration, cancel."""
        result = PlanTrajectory.Result()

        def feedback(info: Dict[str, float]) -> None:
            try:
                iteration = float(info.get('iteration', 0.0))
                goal_handle.publish_feedback(PlanTrajectory.Feedback(
                    iteration=int(max(0.0, min(iteration, 2.0**32 - 1)))
                    if math.isfinite(iteration) else 0,
                    objective=float(info.get('objective', math.nan)),
                    kkt_error=float(info.get('kkt_error', math.nan)),
                    elapsed=float(info.get('elapsed', math.nan))))
            except Exception as err:  # feedback is best effort: never end the solve
                self.get_logger().debug(f'feedback not published: {type(err).__name__}')

        ending = self.serve(goal_handle.request, result, progress=feedback,
                            cancelled=lambda: goal_handle.is_cancel_requested)
        if ending == CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def serve(self, request: Any, out: Any, *,
              progress: Optional[Callable[[Dict[str, float]], None]] = None,
              cancelled: Callable[[], bool] = lambda: False) -> str:
        """Serve one request (a ``Plan.Request`` or ``PlanTrajectory.Goal``) into ``out``.

        ``out`` (a ``Plan.Response`` or ``PlanTrajectory.Result``) is filled; whatever goes
        wrong, it says what. Returns how the request ended: ``"served"``, ``"refused"``
        (invalid, busy or the node not active), ``"failed"`` or :data:`CANCELED`.
        """
        with self._settings_lock:
            admitted = self.active and not self._deactivating.is_set()
            if admitted:
                self._in_flight += 1
        if not admitted:
            out.success, out.solver_status = False, INACTIVE
            out.message = inactive_reason(self.get_fully_qualified_name(), self.lifecycle_state)
            return self._refused(out)
        try:
            return self._serve(request, out, progress, cancelled)
        except _Stopped:
            self._fill_failed(out, 'planner shutting down: the request was dropped (nothing '
                                   'published)')
            return 'failed'
        except Exception as err:
            # Bounded: an exception's text may quote (parts of) the request.
            self.get_logger().error(shorten(f'plan request failed: {type(err).__name__}: {err}')
                                    + '\n' + shorten(traceback.format_exc(), 4000))
            self._fill_failed(out, shorten(f'planner error: {type(err).__name__}: {err}'))
            return 'failed'
        finally:
            with self._in_flight_done:
                self._in_flight -= 1
                self._in_flight_done.notify_all()

    def _serve(self, request: Any, out: Any,
               progress: Optional[Callable[[Dict[str, float]], None]],
               cancelled: Callable[[], bool]) -> str:
        received = time.monotonic()
        settings, pool = self.settings, self.pool
        if self._stopping.is_set():
            raise _Stopped()
        try:
            job = job_from_request(request, settings)
        except ProblemError as err:
            return self._invalid(out, err)
        try:
            ticket = pool.admit()
        except Busy as err:
            out.success, out.solver_status = False, BUSY
            out.message = f'planner busy: {err}; nothing was solved, try again later'
            return self._refused(out)
        self.publish_diagnostics()
        try:
            outcome = pool.run(ticket, job, progress=progress,
                               cancelled=lambda: cancelled() or self._deactivating.is_set(),
                               stopping=self._stopping.is_set,
                               on_dispatch=self.publish_diagnostics,
                               spent=time.monotonic() - received)
        finally:
            pool.release(ticket)
        if outcome.kind == 'stopped':
            raise _Stopped()
        if outcome.kind == 'canceled' and not cancelled():
            # Abandoned by the deactivation, not by the client.
            self._fill_failed(out, f'{self.get_fully_qualified_name()} was deactivated '
                                   f'(lifecycle) during the request: {outcome.message}; no '
                                   'plan was produced', INACTIVE)
            self._count(False, out.message)
            return 'failed'
        if outcome.kind != 'result':
            status = {'canceled': CANCELED, 'time_limit': TIME_LIMIT}.get(outcome.kind, FAILED)
            if outcome.kind == 'time_limit':
                # The solve was stopped: what it did until then (issue 17).
                out.iterations = int(outcome.iterations)
                out.solve_time = float(outcome.solve_time)
            if outcome.kind == 'error' and outcome.error_type == 'MemoryError':
                message = (f'the solve ran out of memory (worker_memory_limit = '
                           f'{pool.memory_limit} bytes): MemoryError: {outcome.message}; '
                           'the worker was replaced, no plan was produced')
            elif outcome.kind == 'error' and outcome.problem_error:
                # The request passed validation here: the core's refusal is numerical.
                message = (f'numerical failure: the core could not evaluate the problem '
                           f'({outcome.message}); no plan was produced')
            elif outcome.kind == 'error':
                message = f'planner error: {outcome.error_type}: {outcome.message}'
            else:
                message = f'{outcome.kind}: {outcome.message}'
            self._fill_failed(out, shorten(message), status)
            self._count(False, out.message)
            return CANCELED if outcome.kind == 'canceled' else 'failed'
        self._fill_result(out, job, outcome.result, settings)
        return 'served' if out.success else 'failed'

    def _fill_result(self, out: Any, job: PlanJob, result: plan_result.PlanResult,
                     settings: PlannerSettings) -> None:
        out.solver_status = result.status
        if job.objective == 'initial' and not result.success:
            # An evaluated path that violates a constraint (the core's message names it).
            out.solver_status = INFEASIBLE
        out.success = bool(result.success)
        out.objective_value = float(result.objective_value)
        # The plan's promise: lin_aware's own covariances, the nominal Riccati otherwise.
        out.sum_trace_covariance = float(result.planned_sum_trace)
        out.iterations = int(result.iterations)
        out.solve_time = float(result.solve_time)
        promise = (f'planned sum tr P+ = {result.planned_sum_trace:.6g} ({result.filter} '
                   f'filter, quadrature {job.quadrature}; nominal {result.sum_trace:.6g})'
                   if result.planned_covariances is not None
                   else f'sum tr P+ = {result.sum_trace:.6g}')
        out.message = (
            f'{job.objective}{"/" + job.measure if job.measure else ""}: {result.status} '
            f'({result.message}); {result.iterations} iterations, '
            f'{1e3 * result.solve_time:.1f} ms, {promise}')
        if result.constraint_violation > plan_result.FEASIBILITY_TOL:
            out.message += f', constraint violation {result.constraint_violation:.3g}'
        if job.problem.obstacles and result.states is not None:
            out.message += obstacle_summary(job.problem, result)
        if result.evolution is not None:
            stamp = self.get_clock().now().to_msg()
            # A new plan gets a fresh id (revision 0); a replan keeps the id it names.
            plan_id = job.plan_id or f'{self.get_name()}-{uuid.uuid4().hex[:12]}'
            out.trajectory = conversions.trajectory_to_msg(
                job.problem, result.states, result.planned_P, result.controls,
                job.objective, job.measure, stamp=stamp, frame_id=settings.frame_id,
                filter_name=result.filter, plan_id=plan_id, revision=job.revision,
                start_step=job.start_step)
            if result.success:
                if not self._publish(out.trajectory, job.problem, result,
                                     settings.frame_id, stamp):
                    raise _Stopped()
        self._count(bool(result.success), out.message)

    def _count(self, success: bool, message: str) -> None:
        # (rclpy loggers refuse a different severity from the same call site.)
        if success:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        with self._settings_lock:
            self._served['plans' if success else 'failed'] += 1
            self._last_outcome = (success, shorten(message, 300))
        self.publish_diagnostics()

    @staticmethod
    def _fill_failed(out: Any, message: str, status: str = FAILED) -> None:
        out.success = False
        out.solver_status = status
        out.message = message

    def _invalid(self, out: Any, err: ProblemError) -> str:
        out.success = False
        out.solver_status = INVALID_REQUEST
        out.message = shorten(f'invalid request: {err}')
        return self._refused(out)

    def _refused(self, out: Any) -> str:
        self.get_logger().warning(out.message)
        self.refusals.record('requests', out.message)
        with self._settings_lock:
            self._last_outcome = (False, shorten(out.message, 300))
        self.publish_diagnostics()
        return 'refused'

    # -- diagnostics ------------------------------------------------------------------------
    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the planner's status: plans served and failed, refusals, the worker pool.

        Level OK, WARN when the last request was refused or its solve failed (the reason
        is the message; ``last refusal`` keeps the latest refusal, of a request or of a
        parameter change). The pool: ``running solves``, ``queued requests``,
        ``solver workers``, ``busy refusals``, ``canceled requests``, ``worker restarts``,
        ``time-limit kills``, ``worker deaths`` (all 0 while unconfigured; a new
        ``configure`` starts a new pool, counted from 0), and the ``lifecycle state``.
        """
        with self._settings_lock:
            served, (ok, last_outcome) = dict(self._served), self._last_outcome
        pool = self.pool.status() if self.pool is not None else defaultdict(int)
        values = {'plans': str(served['plans']), 'failed plans': str(served['failed']),
                  'last outcome': last_outcome, **self.refusals.values(),
                  'running solves': str(pool['running']),
                  'queued requests': str(pool['queued']),
                  'solver workers': str(pool['workers']),
                  'busy refusals': str(pool['busy refusals']),
                  'canceled requests': str(pool['canceled']),
                  'worker restarts': str(pool['worker restarts']),
                  'time-limit kills': str(pool['time-limit kills']),
                  'worker deaths': str(pool['worker deaths']),
                  'lifecycle state': self.lifecycle_state}
        status = DiagnosticStatus(name=f'{self.get_name()}: planner',
                                  hardware_id='og_planner')
        status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        status.message = last_outcome
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        return status

    def publish_diagnostics(self) -> None:
        """Publish :meth:`diagnostic_status` on ``/diagnostics`` (only while active)."""
        if self._stopping.is_set() or not self.active:
            return
        array = DiagnosticArray(status=[self.diagnostic_status()])
        array.header.stamp = self.get_clock().now().to_msg()
        with self._publish_lock:
            if not self._stopping.is_set() and self._diag_pub is not None:
                self._diag_pub.publish(array)

    def _publish(self, trajectory: BeliefTrajectory, problem: PlanningProblem,
                 result: plan_result.PlanResult, frame_id: str, stamp: Any) -> bool:
        """Publish the plan on the three topics together; False (nothing sent) if stopping."""
        path = markers.plan_path(result.states, frame_id, stamp)
        marker_array = markers.plan_markers(
            result.states, result.planned_P, problem.landmarks, problem.landmark_ids,
            problem.goal, problem.goal_radius, frame_id, stamp,
            landmark_covariances=problem.landmark_covariances,
            obstacles=problem.obstacles, robot_radius=problem.robot_radius)
        with self._publish_lock:
            if self._stopping.is_set() or self.trajectory_pub is None:
                return False
            self.trajectory_pub.publish(trajectory)
            self.path_pub.publish(path)
            self.markers_pub.publish(marker_array)
        return True

    # -- shutdown ---------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Stop: solves in progress are abandoned (workers ended), nothing more is published.

        A publication in progress finishes (all three topics) before this returns; the
        waiting requests are answered "shutting down". Idempotent; :meth:`destroy_node`
        calls it.
        """
        self._stopping.set()
        pool = self.pool
        if pool is not None:
            pool.stop()
        with self._publish_lock:
            pass

    def destroy_node(self) -> None:
        """:meth:`request_stop`, let subscribers acknowledge the last plan, then destroy."""
        self.request_stop()
        if self.plan_action is not None:
            self.plan_action.destroy()
        with self._publish_lock:
            for pub in (self.trajectory_pub, self.path_pub, self.markers_pub):
                if pub is None:
                    continue
                try:
                    pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT))
                except Exception:
                    pass
            super().destroy_node()


def obstacle_summary(problem: PlanningProblem, result: plan_result.PlanResult) -> str:
    """Return the end of an answer's message for a problem with obstacles.

    ``", N obstacles: min clearance of the planned means C m"`` (``min_{t=1..K}``, < 0: the
    mean path is in collision; computed here for an evaluated path, whose result has none)
    and, for a solved plan, ``", chance constraints: margin
    G m, collision probability <= B per step (delta D)"`` (its ``obstacle_margin`` and the
    largest ``collision_bound``: :class:`~og_planner.core.planning.plan_result.PlanResult`).
    """
    clearance = result.min_clearance
    if clearance is None:
        clearance = float(np.min(problem.obstacle_map().clearance(
            np.asarray(result.states)[1:, :2])))
    text = (f', {len(problem.obstacles)} obstacles: min clearance of the planned means '
            f'{clearance:.4g} m')
    if result.collision_bound is not None and result.obstacle_margin is not None:
        text += (f', chance constraints: margin {result.obstacle_margin:.4g} m, collision '
                 f'probability <= {float(np.max(result.collision_bound)):.3g} per step '
                 f'(delta {problem.collision_probability:g})')
    return text


class _Stopped(Exception):  # noqa: N818 - a shutdown signal, not an error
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

    :func:`og_planner.ros.node_runner.run_node` handles the signals (rclpy's own handlers are
    off, they would invalidate the context under a running callback): spinning stops, the
    node stops (the solver workers are ended, a publication in progress completes), the
    callbacks are waited for (:func:`drain_executor`), then the node is destroyed.

    Returns 0 on a clean stop (also after the lifecycle ``shutdown`` transition), 1 when
    the start-up parameters are invalid (with ``autostart`` true).
    """
    def before_destroy(node: PlannerNode, executor: MultiThreadedExecutor) -> None:
        node.get_logger().info('stopping: solves in progress are dropped, nothing more is '
                               'published')
        node.request_stop()
        drain_executor(executor)

    nodes: List[PlannerNode] = []

    def make_node() -> PlannerNode:
        nodes.append(PlannerNode())
        return nodes[-1]

    return run_node(make_node, NODE_NAME, args=args,
                    executor=lambda: multi_threaded_executor(nodes[-1].executor_threads()),
                    before_destroy=before_destroy, shutdown_timeout=10.0,
                    should_stop=lambda node: node.finished(),
                    between_spins=lambda node: node.release_configured(),
                    refused=(WorkerStartError,), unique_name=True)


if __name__ == '__main__':
    sys.exit(main())
