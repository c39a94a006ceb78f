"""The tracker node: executes a planned belief trajectory with an EKF and LQG feedback.

Node ``tracker`` (executable ``tracker_node``). It serves the ``execute`` action
(``og_interfaces_msgs/action/Execute``): for a plan ``(x^p_t, P^+_t, u^p_t)`` it runs the
lockstep protocol of ``docs/ARCHITECTURE.md``::

    reset_robot (optional) -> for t = 0..K-1:
        u_t = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)        publish ControlCommand(step=t)
        wait for RangeMeasurement(step=t+1)                    (retransmitting the command)
        EKF predict with u_t, update with z_{t+1}              publish estimate, executed_belief,
                                                               action feedback

The math lives in :mod:`og_planner.core.ekf` (:class:`~og_planner.core.ekf.BeliefEKF`,
filterpy's EKF with the planner's models and linearization points, and
:class:`~og_planner.core.ekf.LQGTracker`, gains from :func:`og_planner.core.lqg.lqr_gains`);
messages are converted by :mod:`og_planner.conversions`. This module is I/O only.

Graph (names relative)
----------------------
- action ``execute`` (server), service ``reset_robot`` (client)
- subscribes ``robot_info`` (og_interfaces_msgs/RobotInfo, reliable, transient local, depth
  1): the robot's ready signal and its true system (motion and observation model, state
  and control dimensions, landmark ids), see *Readiness* below
- publishes ``cmd`` (ControlCommand, reliable volatile depth 10), ``estimate``
  (PoseWithCovarianceStamped, reliable depth 10: the x, y block of the 6 x 6 covariance, and
  the yaw row/column for the unicycle; z, roll, pitch rows are 0 and the single
  integrator's yaw variance is 0 — not estimated; see
  :func:`og_planner.conversions.pose_with_covariance_to_msg`), ``executed_belief``
  (BeliefState, full n x n covariance, reliable depth 10) — both for t = 0 (the prior) and
  after every update — and ``/diagnostics`` (DiagnosticArray, every ``diagnostics_period`` s
  and on events: ERROR after an abort by timeout/reset failure/divergence, WARN when the
  current or last execution had rejected or gated measurements, predict-only steps, a last
  NIS above ``chi2.ppf(gate_probability, dim)`` or an invalid goal, else OK)
- subscribes ``range`` (RangeMeasurement, sensor-data QoS)

Parameters (validated; a bad value is refused with a reason)
-------------------------------------------------------------
``lqr_state_weight`` (double[], default ``[1.0]``), ``lqr_control_weight`` (double[], default
``[0.1]``): LQR weights ``W_x``, ``W_u`` as one value ``s`` (``s I``), a diagonal, or a
row-major matrix; ``W_x`` is also the terminal weight. (Not ``control_weight``: that name is
the planning problem's ``W^u``, shared by every node through the ``/**`` section of the
parameter file.) ``measurement_timeout`` (s, 2.0, in [0.01, 3600]), ``ready_timeout`` (s,
30.0, in [0.01, 3600]), ``retransmit_period`` (s, 0.02, in [0.005, 60]),
``mahalanobis_gate`` (false), ``gate_probability`` (0.99), ``reset_robot_on_execute``
(true), ``frame_id`` ("map"), ``diagnostics_period`` (s, 1.0, in [0.01, 3600]); the ranges
are :data:`RANGES`. Numbers may be given as integers. Values are read at the start of each
execution. An invalid start-up value (parameter file, ``-p``) ends the process with exit
code 1 and the reason, as for every node (:mod:`og_planner.node_runner`).

Readiness: before the first step of an execution the tracker waits, at most
``ready_timeout`` s, until its ``cmd`` publisher has a matched subscription, its ``range``
subscription a matched publisher and the robot has published ``robot_info`` with
``ready`` true (the robot publishes it latched once it serves ``reset_robot`` and steps on
``cmd``, and again after every reconfiguration); otherwise the execution aborts with a
message naming what was missing. Volatile commands sent before the match would be lost.

Failure handling: one execution at a time (a second goal is rejected). Goals that cannot
run are rejected in the goal callback (``GoalResponse.REJECT``; the reason is logged and
reported in /diagnostics as ``last rejected goal``, counted in ``rejected goals``): no plan
(an empty goal before any plan was published), a malformed plan (the message names the
field), non-finite means, covariances or controls, a control with ``||u_t|| > r_u`` (the
plan's ``control_bound``), and a plan whose motion model, state or control dimension,
observation model or landmark ids differ from the robot's latest ``robot_info`` (when none
has arrived yet, the same check runs after the readiness wait and aborts the execution).
A measurement with NaN/inf values, mismatched
lengths, another observation model or unknown landmark ids is rejected, counted and warned
about (throttled); no valid measurement within ``measurement_timeout`` aborts the action
("no valid measurement for step t+1 within X s (N rejected)"); cancel is honoured between
and during waits. SIGINT/SIGTERM abort a running execution (result sent), then the node
exits with code 0.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from functools import partial
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import (BeliefState, BeliefTrajectory, ControlCommand,
                                    RangeMeasurement, RobotInfo)
from og_interfaces_msgs.srv import ResetRobot

from og_planner.conversions import (
    belief_to_msg,
    flat,
    measurement_from_msg,
    pose_with_covariance_to_msg,
    trajectory_from_msg,
)
from og_planner.core.ekf import (
    BeliefEKF,
    LQGTracker,
    MeasurementError,
    nis_quantile,
    resolve_weight,
)
from og_planner.core.errors import ProblemError, format_value
from og_planner.core.lqg import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.riccati import rollout
from og_planner.core.closed_loop import ClosedLoop
from og_planner.executors import multi_threaded_executor
from og_planner.node_runner import run_node
from og_planner.parameters import ParameterSpec, declare_parameters

#: Default parameter values (see the module docstring).
DEFAULTS: Dict[str, Any] = {
    'lqr_state_weight': list(DEFAULT_LQR_STATE_WEIGHT),
    'lqr_control_weight': list(DEFAULT_LQR_CONTROL_WEIGHT),
    'measurement_timeout': 2.0,
    'ready_timeout': 30.0,
    'retransmit_period': 0.02,
    'mahalanobis_gate': False,
    'gate_probability': 0.99,
    'reset_robot_on_execute': True,
    'frame_id': 'map',
    'diagnostics_period': 1.0,
}

_DESCRIPTIONS = {
    'lqr_state_weight': 'LQR state weight W_x (also terminal): [s] = s*I, n values = diagonal, '
                    'n*n values = row-major matrix; symmetric PSD',
    'lqr_control_weight': 'LQR control weight W_u: [s] = s*I, m values = diagonal, m*m values = '
                      'row-major matrix; symmetric positive definite',
    'measurement_timeout': 'seconds to wait for a valid measurement of a step (and for the '
                           'reset_robot service) before the execution aborts; in '
                           '[0.01, 3600]',
    'ready_timeout': 'seconds to wait, before the first step, for matched cmd/range '
                     'endpoints and the robot\'s ready robot_info; in [0.01, 3600]',
    'retransmit_period': 'seconds between retransmissions of an unanswered command; in '
                         '[0.005, 60]',
    'mahalanobis_gate': 'reject measurements whose NIS exceeds chi2.ppf(gate_probability, dim)',
    'gate_probability': 'chi-square probability of the Mahalanobis gate (and of the NIS '
                        'warning in /diagnostics); in (0, 1)',
    'reset_robot_on_execute': 'call reset_robot (state empty, seed -1) before each execution',
    'frame_id': 'frame of the published estimates (REP-105 map frame)',
    'diagnostics_period': 'seconds between /diagnostics messages; in [0.01, 3600]',
}

#: Accepted ranges ``(floor, cap)`` [s] of the time parameters (both ends included): the
#: floors keep a misconfigured node from flooding the graph (1e-6 s diagnostics or 1e-9 s
#: retransmissions would publish thousands of messages per second).
RANGES: Dict[str, Tuple[float, float]] = {
    'measurement_timeout': (0.01, 3600.0),
    'ready_timeout': (0.01, 3600.0),
    'retransmit_period': (0.005, 60.0),
    'diagnostics_period': (0.01, 3600.0),
}

#: QoS of ``robot_info``: latched (reliable, transient local, depth 1).
ROBOT_INFO_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

#: Characters of a rejection reason kept in the log and /diagnostics.
MAX_REASON_CHARS = 300

_DOUBLE_PARAMS = ('measurement_timeout', 'ready_timeout', 'retransmit_period',
                  'gate_probability', 'diagnostics_period')
_WEIGHT_PARAMS = ('lqr_state_weight', 'lqr_control_weight')


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _weight_reason(name: str, value: Any) -> Optional[str]:
    """Why a weight parameter value is refused (``None`` when valid)."""
    if not isinstance(value, (list, tuple)) and not hasattr(value, 'tolist'):
        return f'{name}: need a list of numbers, got {format_value(value)}'
    values = list(value.tolist() if hasattr(value, 'tolist') else value)
    if not values or not all(_is_number(v) for v in values):
        return f'{name}: need a non-empty list of numbers, got {format_value(values)}'
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        return f'{name}: values must be finite, got {format_value(values)}'
    strict = name == 'lqr_control_weight'
    ok_diag = bool(np.all(arr > 0.0) if strict else np.all(arr >= 0.0))
    k = int(round(math.sqrt(arr.size)))
    ok_full = False
    if k > 1 and k * k == arr.size:
        mat = arr.reshape(k, k)
        if np.allclose(mat, mat.T, rtol=0.0, atol=1e-9 * max(1.0, float(np.abs(mat).max()))):
            lam = float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[0])
            ok_full = lam > 0.0 if strict else lam >= -1e-12
    if ok_diag or ok_full:
        return None
    kind = 'positive definite' if strict else 'positive semi-definite'
    return (f'{name} = {format_value(values)}: must be {kind}: one value s (s*I) or a '
            f'diagonal with every value {">" if strict else ">="} 0, or a symmetric {kind} '
            'row-major matrix')


def parameter_reason(name: str, value: Any) -> Optional[str]:
    """Why ``value`` is refused for the tracker parameter ``name`` (``None`` when valid)."""
    if name in _WEIGHT_PARAMS:
        return _weight_reason(name, value)
    if name in _DOUBLE_PARAMS:
        if not _is_number(value) or not math.isfinite(float(value)):
            return f'{name}: need a finite number, got {format_value(value)}'
        if name == 'gate_probability':
            if not 0.0 < float(value) < 1.0:
                return f'gate_probability = {format_value(value)}: must be in (0, 1)'
            return None
        lo, hi = RANGES[name]
        if not lo <= float(value) <= hi:
            return f'{name} = {format_value(value)}: must be in [{lo:g}, {hi:g}] [s]'
        return None
    if name in ('mahalanobis_gate', 'reset_robot_on_execute'):
        return (None if isinstance(value, bool)
                else f'{name}: need a boolean, got {format_value(value)}')
    if name == 'frame_id':
        if not isinstance(value, str) or not value.strip():
            return f'frame_id: need a non-empty string, got {format_value(value)}'
        return None
    return None


def _kind(name: str) -> str:
    if name in _WEIGHT_PARAMS:
        return 'double_array'
    if name in _DOUBLE_PARAMS:
        return 'double'
    return 'bool' if isinstance(DEFAULTS[name], bool) else 'string'


#: The tracker's parameters (numbers and weights dynamically typed: the validators check
#: them, with the wording of :func:`parameter_reason`).
PARAMETER_SPECS: Tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(name, _kind(name), default, _DESCRIPTIONS[name],
                  validate=partial(parameter_reason, name),
                  dynamic_typing=name in _DOUBLE_PARAMS or name in _WEIGHT_PARAMS)
    for name, default in DEFAULTS.items())


def plan_reason(problem, states: np.ndarray, covs: np.ndarray, controls: np.ndarray
                ) -> Optional[str]:
    """Why a parsed plan cannot be executed on its own terms (``None`` when it can).

    Non-finite means, covariances or controls, and controls above the plan's control bound
    (``||u_t||_2 <= r_u``, with a relative tolerance of 1e-6 for the solver's feasibility
    tolerance).
    """
    for name, arr in (('trajectory.beliefs[].mean', states),
                      ('trajectory.beliefs[].covariance', covs),
                      ('trajectory.controls', controls)):
        bad = ~np.isfinite(arr)
        if np.any(bad):
            t = int(np.argwhere(bad)[0][0])
            return f'{name}: non-finite values at step {t}: {format_value(arr[t], 80)}'
    bound = float(problem.control_bound)
    with np.errstate(over='ignore'):
        norms = np.linalg.norm(controls, axis=1)
    over = norms > bound * (1.0 + 1e-6) + 1e-12
    if np.any(over):
        t = int(np.argmax(over))
        return (f'trajectory.controls: ||u_{t}|| = {format_value(float(norms[t]))} exceeds the '
                f'control bound r_u = {bound:g} ({int(np.count_nonzero(over))} of '
                f'{len(norms)} controls; u_{t} = {format_value(controls[t], 80)})')
    return None


def robot_mismatch(problem, info: RobotInfo) -> Optional[str]:
    """How the plan's problem differs from the robot's ``robot_info`` (``None``: it matches).

    Compared: motion model, state and control dimensions, observation model and the set of
    landmark ids (what the measurements of the robot carry).
    """
    motion = problem.motion()
    ids = sorted(int(i) for i in np.asarray(problem.landmark_ids).reshape(-1))
    robot_ids = sorted(int(lm.id) for lm in info.landmarks)
    diffs = []
    if problem.motion_model != info.motion_model:
        diffs.append(f'motion model {problem.motion_model!r} (robot: {info.motion_model!r})')
    if motion.n_x != info.state_dim:
        diffs.append(f'state dimension {motion.n_x} (robot: {info.state_dim})')
    if motion.n_u != info.control_dim:
        diffs.append(f'control dimension {motion.n_u} (robot: {info.control_dim})')
    if problem.observation_model != info.observation_model:
        diffs.append(f'observation model {problem.observation_model!r} '
                     f'(robot: {info.observation_model!r})')
    if ids != robot_ids:
        diffs.append(f'landmark ids {format_value(ids, 60)} (robot: '
                     f'{format_value(robot_ids, 60)})')
    if not diffs:
        return None
    return ('the plan does not match the robot (robot_info revision '
            f'{info.revision}): ' + '; '.join(diffs))


def _bounded(text: str) -> str:
    return text if len(text) <= MAX_REASON_CHARS else text[:MAX_REASON_CHARS - 3] + '...'


@dataclass
class _Prepared:
    """An accepted goal, parsed and checked in the goal callback."""

    plan_msg: BeliefTrajectory
    problem: Any
    ekf: BeliefEKF
    tracker: LQGTracker
    planned: np.ndarray
    from_latest: bool


@dataclass
class _Run:
    """State of the execution in progress, shared with the measurement callback."""

    ekf: BeliefEKF
    horizon: int
    expected_step: int = 0
    pending: Optional[Tuple[np.ndarray, np.ndarray]] = None
    rejected_this_step: int = 0
    other_steps_seen: int = 0
    last_other_step: Optional[int] = None


@dataclass
class _Stats:
    """Counters and last values reported in /diagnostics."""

    executing: bool = False
    step: int = 0
    horizon: int = 0
    last_nis: float = float('nan')
    nis_threshold: float = float('nan')
    rejected: int = 0
    gated: int = 0
    not_updated: int = 0
    run_rejected: int = 0
    run_gated: int = 0
    run_not_updated: int = 0
    timeouts: int = 0
    executions: int = 0
    succeeded: int = 0
    aborted: int = 0
    canceled: int = 0
    trace_p: float = float('nan')
    planned_trace_p: float = float('nan')
    last_outcome: str = 'idle'
    error: bool = False
    rejected_goals: int = 0
    last_rejected_goal: str = ''
    goal_rejected_last: bool = False


class _Abort(Exception):
    """Stops an execution with a message (``canceled`` for a cancel request)."""

    def __init__(self, message: str, canceled: bool = False, error: bool = True) -> None:
        super().__init__(message)
        self.canceled = canceled
        self.error = error


class TrackerNode(Node):
    """Serves ``execute``: EKF + LQG execution of planned belief trajectories.

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('tracker', **kwargs)
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._busy = False
        self._stopping = False
        self._accepted: Optional[_Prepared] = None
        self._robot_info: Optional[RobotInfo] = None
        self._run: Optional[_Run] = None
        self._stats = _Stats()

        # Declared and validated (start-up: ParameterError; changes: refused with the reason).
        self._params = declare_parameters(self, PARAMETER_SPECS)
        self.add_post_set_parameters_callback(self._on_set_parameters)

        self._action_group = ReentrantCallbackGroup()
        # Reentrant: _on_range is thread-safe, and a busy exclusive group can hold up
        # measurement delivery under the multi-threaded executor.
        self._range_group = ReentrantCallbackGroup()
        self._client_group = MutuallyExclusiveCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()

        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.VOLATILE)
        self._cmd_pub = self.create_publisher(ControlCommand, 'cmd', reliable)
        self._estimate_pub = self.create_publisher(PoseWithCovarianceStamped, 'estimate', reliable)
        self._belief_pub = self.create_publisher(BeliefState, 'executed_belief', reliable)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._range_sub = self.create_subscription(
            RangeMeasurement, 'range', self._on_range, qos_profile_sensor_data,
            callback_group=self._range_group)
        # The latest plan (transient local, like the planner offers it): an execute goal
        # with an empty plan executes it, so `ros2 action send_goal ... "{}"` works.
        self._latest_plan: Optional[BeliefTrajectory] = None
        self._plans_received = 0
        self._plan_sub = self.create_subscription(
            BeliefTrajectory, 'planned_trajectory', self._on_plan,
            QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                       durability=QoSDurabilityPolicy.TRANSIENT_LOCAL),
            callback_group=self._range_group)
        self._robot_info_sub = self.create_subscription(
            RobotInfo, 'robot_info', self._on_robot_info, ROBOT_INFO_QOS,
            callback_group=self._range_group)
        self._reset_client = self.create_client(ResetRobot, 'reset_robot',
                                                callback_group=self._client_group)
        self._action_server = ActionServer(
            self, Execute, 'execute', self._execute,
            goal_callback=self._on_goal, cancel_callback=self._on_cancel,
            callback_group=self._action_group)
        self._diag_timer = self.create_timer(
            float(self.get_parameter('diagnostics_period').value), self._publish_diagnostics,
            callback_group=self._timer_group)
        self.get_logger().info('tracker ready: action "execute", measurements on "range"')

    # -- parameters -----------------------------------------------------------------
    def _on_set_parameters(self, params: List[Parameter]) -> None:
        """After a (validated) change: a new ``diagnostics_period`` restarts the timer."""
        for param in params:
            if param.name == 'diagnostics_period' and hasattr(self, '_diag_timer'):
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(
                    self._params.get('diagnostics_period'), self._publish_diagnostics,
                    callback_group=self._timer_group)

    def _param(self, name: str) -> Any:
        return self._params.get(name)

    # -- action callbacks ----------------------------------------------------------------
    def _on_goal(self, goal_request: Execute.Goal) -> GoalResponse:
        with self._lock:
            busy = self._busy or self._stopping
        if busy:
            return self._reject_goal('an execution is in progress (one at a time; cancel it '
                                     'first)' if not self._stopping else 'shutting down')
        try:
            prepared = self._check_goal(goal_request.plan)
        except _Abort as exc:
            return self._reject_goal(str(exc))
        except Exception as exc:  # never let a bug take the node down
            return self._reject_goal(f'internal error: {type(exc).__name__}: {exc}')
        with self._lock:
            if self._busy or self._stopping:
                busy = True
            else:
                self._busy = True
                self._accepted = prepared
        if busy:
            return self._reject_goal('an execution is in progress (one at a time; cancel it '
                                     'first)')
        return GoalResponse.ACCEPT

    def _reject_goal(self, reason: str) -> GoalResponse:
        """Log, count and report a rejected goal; return ``GoalResponse.REJECT``."""
        reason = _bounded(reason)
        with self._lock:
            s = self._stats
            s.rejected_goals += 1
            s.last_rejected_goal = reason
            s.goal_rejected_last = True
        self.get_logger().warning(f'execute goal rejected: {reason}')
        self._publish_diagnostics()
        return GoalResponse.REJECT

    def _check_goal(self, plan_msg: BeliefTrajectory) -> _Prepared:
        """The goal's plan (or the latest one), parsed and checked; ``_Abort`` if it cannot run."""
        from_latest = not plan_msg.beliefs and not plan_msg.controls
        if from_latest:
            with self._lock:
                plan_msg = self._latest_plan
            if plan_msg is None:
                raise _Abort('invalid goal: the goal\'s plan is empty and no plan has been '
                             'published on "planned_trajectory" yet (call the plan service '
                             'first)', error=False)
        problem, ekf, tracker, planned = self._prepare(plan_msg)
        with self._lock:
            info = self._robot_info
        # Only the info of a robot still on the graph (a stopped robot's stays latched here).
        if info is not None and self._robot_info_sub.get_publisher_count() > 0:
            mismatch = robot_mismatch(problem, info)
            if mismatch is not None:
                raise _Abort(f'invalid goal: {mismatch}', error=False)
        return _Prepared(plan_msg, problem, ekf, tracker, planned, from_latest)

    def _on_robot_info(self, msg: RobotInfo) -> None:
        with self._cond:
            self._robot_info = msg
            self._cond.notify_all()
        self._publish_diagnostics()
        self.get_logger().info(
            f'robot_info revision {msg.revision}: ready {msg.ready}, {msg.motion_model} / '
            f'{msg.observation_model}, {len(msg.landmarks)} landmarks, mode {msg.mode}')

    def robot_info(self) -> Optional[RobotInfo]:
        """The robot's latest ``robot_info`` (``None`` before the first)."""
        with self._lock:
            return self._robot_info

    def stop_executions(self, timeout: float = 5.0) -> bool:
        """Refuse new goals and abort a running execution; wait (bounded) until it ended.

        Called on SIGINT/SIGTERM while the executor still spins (the result is sent).
        Returns whether no execution is running any more.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
            while self._busy:
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    return False
                self._cond.wait(timeout=min(0.05, remaining))
        return True

    def _on_plan(self, msg: BeliefTrajectory) -> None:
        with self._lock:
            self._latest_plan = msg
            self._plans_received += 1
        self.get_logger().debug(f'latest plan: {msg.objective or "no objective"}, '
                                f'{len(msg.beliefs)} beliefs')

    def _on_cancel(self, goal_handle) -> CancelResponse:
        self.get_logger().info('cancel requested')
        with self._cond:
            self._cond.notify_all()
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle) -> Execute.Result:
        result = Execute.Result()
        try:
            self._execute_plan(goal_handle, result)
            result.success = True
            result.message = (f'executed {len(result.executed_beliefs) - 1} steps; '
                              f'sum_t tr P_t = {sum(result.executed_traces[1:]):.6g} '
                              f'(planned {sum(result.planned_traces[1:]):.6g})')
            goal_handle.succeed()
            self._finish('succeeded', result.message, error=False)
        except _Abort as exc:
            result.success = False
            result.message = str(exc)
            if exc.canceled:
                goal_handle.canceled()
                self._finish('canceled', result.message, error=False)
            else:
                goal_handle.abort()
                self._finish('aborted', result.message, error=exc.error)
            self.get_logger().warning(f'execution stopped: {exc}')
        except Exception as exc:  # never let a bug take the node down
            result.success = False
            result.message = f'internal error: {type(exc).__name__}: {exc}'
            self.get_logger().error(result.message)
            try:
                goal_handle.abort()
            except Exception:  # pragma: no cover - goal already terminal
                pass
            self._finish('aborted', result.message, error=True)
        finally:
            with self._cond:
                self._run = None
                self._busy = False
        return result

    def _finish(self, outcome: str, message: str, error: bool) -> None:
        with self._lock:
            s = self._stats
            s.executing = False
            s.last_outcome = f'{outcome}: {message}'
            s.error = error
            if outcome == 'succeeded':
                s.succeeded += 1
            elif outcome == 'canceled':
                s.canceled += 1
            else:
                s.aborted += 1
        self._publish_diagnostics()

    # -- the execution -----------------------------------------------------------------
    def _prepare(self, plan_msg) -> Tuple[Any, BeliefEKF, LQGTracker, np.ndarray]:
        """Parse the goal and build the filter and the controller; ``_Abort`` on bad input."""
        try:
            problem, states, covs, controls = trajectory_from_msg(plan_msg)
        except ProblemError as exc:
            raise _Abort(f'invalid goal: {exc}', error=False) from None
        reason = plan_reason(problem, states, covs, controls)
        if reason is not None:
            raise _Abort(f'invalid goal: {reason}', error=False)
        motion, obs = problem.motion(), problem.observation()
        gate = self._param('gate_probability') if self._param('mahalanobis_gate') else None
        try:
            ekf = BeliefEKF(motion, obs, states[0], covs[0], problem.process_noise, gate)
        except ProblemError as exc:
            raise _Abort(f'invalid goal: trajectory.beliefs[0] (the prior): {exc}',
                         error=False) from None
        try:
            Wx = resolve_weight(self._param('lqr_state_weight'), motion.n_x,
                                'lqr_state_weight')
            Wu = resolve_weight(self._param('lqr_control_weight'), motion.n_u,
                                'lqr_control_weight')
        except ProblemError as exc:
            raise _Abort(f'parameter {exc} (for {motion.name}: n = {motion.n_x}, '
                         f'm = {motion.n_u})', error=False) from None
        try:
            tracker = LQGTracker(motion, states, controls, Wx, Wu, problem.control_bound)
        except ProblemError as exc:
            field_name = getattr(exc, 'field', '') or ''
            prefix = {'states': 'trajectory.beliefs',
                      'controls': 'trajectory.controls'}.get(field_name, '')
            where = f'invalid goal: {prefix} ' if prefix else 'cannot track the plan: '
            raise _Abort(f'{where}{exc}', error=False) from None
        drift = float(np.max(np.abs(rollout(motion, states[0], controls) - states)))
        if drift > 1e-6:
            self.get_logger().warning(
                f'the plan\'s means differ from the rollout of its controls by up to {drift:.3g}'
                ' (the feedback tracks the given means)')
        planned_traces = np.trace(covs, axis1=1, axis2=2)
        return problem, ekf, tracker, planned_traces

    def _execute_plan(self, goal_handle, result: Execute.Result) -> None:
        with self._lock:
            prepared, self._accepted = self._accepted, None
        if prepared is None:  # pragma: no cover - every accepted goal was prepared
            raise _Abort('internal error: the accepted goal was not prepared')
        if prepared.from_latest:
            self.get_logger().info('empty goal: executing the latest published plan')
        problem, ekf, tracker, planned = (prepared.problem, prepared.ekf, prepared.tracker,
                                          prepared.planned)
        result.planned_traces = flat(planned)
        K = tracker.horizon
        timeout = self._param('measurement_timeout')
        ready_timeout = self._param('ready_timeout')
        period = self._param('retransmit_period')
        frame = self._param('frame_id')
        gate_probability = self._param('gate_probability')
        yaw_index = 2 if problem.motion_model == 'unicycle' else None
        with self._cond:
            self._run = _Run(ekf=ekf, horizon=K)
            s = self._stats
            s.executing, s.step, s.horizon, s.executions = True, 0, K, s.executions + 1
            s.trace_p, s.planned_trace_p = float(planned[0]), float(planned[0])
            s.last_nis = float('nan')
            s.nis_threshold = float('nan')
            s.error = False
            s.run_rejected = s.run_gated = s.run_not_updated = 0
            s.goal_rejected_last = False
            s.last_outcome = 'executing'
        self.get_logger().info(f'executing a {problem.observation_model} plan of K = {K} steps '
                               f'({goal_handle.request.plan.objective or "no objective"})')
        self._publish_diagnostics()

        info = self._wait_ready(goal_handle, ready_timeout)
        mismatch = robot_mismatch(problem, info)
        if mismatch is not None:
            raise _Abort(f'invalid goal: {mismatch}', error=False)
        if self._param('reset_robot_on_execute'):
            self._reset_robot(goal_handle, timeout)

        self._publish_belief(result, ekf, 0, frame, yaw_index)
        loop = ClosedLoop(ekf, tracker)
        for t in range(K):
            u = loop.control(t)
            rows, z = self._exchange(goal_handle, t, u, timeout, period)
            outcome = loop.update(u, z, rows)
            with self._lock:
                s = self._stats
                s.step = t + 1
                s.last_nis = outcome.nis
                if outcome.gated:
                    s.gated += 1
                    s.run_gated += 1
                elif not outcome.applied:
                    s.not_updated += 1
                    s.run_not_updated += 1
                s.nis_threshold = nis_quantile(gate_probability, outcome.dim)
            if not outcome.applied:
                self.get_logger().warning(f'step {t + 1}: predict-only ({outcome.reason})')
            if not loop.finite:
                raise _Abort(f'the EKF diverged at step {t + 1}: non-finite estimate or '
                             'covariance')
            P = loop.P
            self._publish_belief(result, ekf, t + 1, frame, yaw_index)
            with self._lock:
                self._stats.trace_p = float(np.trace(P))
                self._stats.planned_trace_p = float(planned[t + 1])
            feedback = Execute.Feedback()
            feedback.step = t + 1
            feedback.estimate = result.executed_beliefs[-1]
            feedback.planned_trace = float(planned[t + 1])
            feedback.executed_trace = float(np.trace(P))
            goal_handle.publish_feedback(feedback)

    def _publish_belief(self, result: Execute.Result, ekf: BeliefEKF, step: int, frame: str,
                        yaw_index: Optional[int]) -> None:
        stamp = self.get_clock().now().to_msg()
        x, P = ekf.x, ekf.P
        belief = belief_to_msg(x, P, step, stamp, frame)
        result.executed_beliefs.append(belief)
        result.executed_traces.append(float(np.trace(P)))
        self._belief_pub.publish(belief)
        self._estimate_pub.publish(pose_with_covariance_to_msg(x, P, stamp, frame, yaw_index))

    def _missing_for_ready(self) -> List[str]:
        """What the readiness handshake still waits for (empty: ready)."""
        missing = []
        if self._cmd_pub.get_subscription_count() < 1:
            missing.append('a matched subscription of "cmd"')
        if self._range_sub.get_publisher_count() < 1:
            missing.append('a matched publisher of "range"')
        info = self._robot_info
        if info is None or self._robot_info_sub.get_publisher_count() < 1:
            missing.append('"robot_info" from the robot')
        elif not info.ready:
            missing.append(f'"robot_info" with ready = true (revision {info.revision} is '
                           'not ready)')
        return missing

    def _wait_ready(self, goal_handle, timeout: float) -> RobotInfo:
        """The readiness handshake (module docstring); the robot's info, or ``_Abort``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                missing = self._missing_for_ready()
                if not missing:
                    return self._robot_info
                if goal_handle.is_cancel_requested:
                    raise _Abort('canceled while waiting for the robot', canceled=True)
                if self._stopping:
                    raise _Abort('the tracker is shutting down')
                now = time.monotonic()
                if now >= deadline:
                    raise _Abort(f'the robot is not ready after ready_timeout = {timeout:g} s: '
                                 f'still waiting for {", ".join(missing)} (is sim_robot_node '
                                 'running on this ROS_DOMAIN_ID?)')
                self._cond.wait(timeout=min(0.05, deadline - now))

    def _reset_robot(self, goal_handle, timeout: float) -> None:
        if not self._reset_client.wait_for_service(timeout_sec=timeout):
            raise _Abort(f'reset_robot service not available within {timeout:g} s (start the '
                         'robot, or set reset_robot_on_execute: false)')
        request = ResetRobot.Request()
        request.state = []
        request.seed = -1
        done = threading.Event()
        future = self._reset_client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + timeout
        while not done.wait(timeout=min(0.05, max(0.0, deadline - time.monotonic()))):
            if goal_handle.is_cancel_requested:
                self._reset_client.remove_pending_request(future)
                raise _Abort('canceled while resetting the robot', canceled=True)
            if self._stopping:
                self._reset_client.remove_pending_request(future)
                raise _Abort('the tracker is shutting down')
            if time.monotonic() >= deadline:
                self._reset_client.remove_pending_request(future)
                raise _Abort(f'reset_robot did not answer within {timeout:g} s')
        response = future.result()
        if response is None or not response.success:
            why = response.message if response is not None else 'no response'
            raise _Abort(f'reset_robot refused the reset: {why}')

    def _exchange(self, goal_handle, t: int, u: np.ndarray, timeout: float, period: float
                  ) -> Tuple[np.ndarray, np.ndarray]:
        """Publish ``cmd`` of step ``t`` and wait for the measurement of step ``t + 1``."""
        cmd = ControlCommand()
        cmd.step = t
        cmd.values = flat(u)
        with self._cond:
            run = self._run
            run.expected_step = t + 1
            run.pending = None
            run.rejected_this_step = 0
            run.other_steps_seen = 0
            run.last_other_step = None
        cmd.header.stamp = self.get_clock().now().to_msg()
        self._cmd_pub.publish(cmd)
        start = time.monotonic()
        deadline = start + timeout
        next_send = start + period
        with self._cond:
            while True:
                if run.pending is not None:
                    rows, z = run.pending
                    run.pending = None
                    return rows, z
                if goal_handle.is_cancel_requested:
                    raise _Abort(f'canceled at step {t}', canceled=True)
                if self._stopping:
                    raise _Abort(f'the tracker is shutting down (at step {t})')
                now = time.monotonic()
                if now >= deadline:
                    self._stats.timeouts += 1
                    extra = ''
                    if run.other_steps_seen:
                        extra = (f'; {run.other_steps_seen} measurements of other steps, last '
                                 f'step {run.last_other_step} (is the robot reset and in '
                                 'lockstep?)')
                    raise _Abort(f'no valid measurement for step {t + 1} within {timeout:g} s '
                                 f'({run.rejected_this_step} rejected{extra})')
                if now >= next_send:
                    cmd.header.stamp = self.get_clock().now().to_msg()
                    self._cmd_pub.publish(cmd)
                    next_send = now + period
                self._cond.wait(timeout=max(0.0, min(deadline, next_send, now + 0.05) - now))

    # -- measurements ------------------------------------------------------------------
    def _on_range(self, msg: RangeMeasurement) -> None:
        step, model, ids, values, variances = measurement_from_msg(msg)
        with self._cond:
            run = self._run
            if run is None:
                return
            if step != run.expected_step:
                run.other_steps_seen += 1
                run.last_other_step = step
                return
            if run.pending is not None:
                return  # a retransmitted copy of the measurement already accepted
            ekf = run.ekf
        try:
            rows, z = ekf.check_measurement(model, ids, values, variances)
        except MeasurementError as exc:
            with self._cond:
                self._stats.rejected += 1
                self._stats.run_rejected += 1
                if self._run is run:
                    run.rejected_this_step += 1
                total = self._stats.rejected
            self.get_logger().warning(f'measurement of step {step} rejected ({total} so far): '
                                      f'{exc}', throttle_duration_sec=1.0)
            return
        with self._cond:
            if self._run is run and run.expected_step == step and run.pending is None:
                run.pending = (rows, z)
                self._cond.notify_all()

    # -- diagnostics ------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            s = self._stats
            status = DiagnosticStatus()
            status.name = f'{self.get_name()}: EKF tracker'
            status.hardware_id = 'og_planner'
            problems = []
            if s.last_outcome.startswith('aborted'):
                problems.append(s.last_outcome)
            if s.run_rejected:
                problems.append(f'{s.run_rejected} measurements rejected')
            if s.run_gated:
                problems.append(f'{s.run_gated} gated')
            if s.run_not_updated:
                problems.append(f'{s.run_not_updated} predict-only steps')
            if math.isfinite(s.last_nis) and math.isfinite(s.nis_threshold) \
                    and s.last_nis > s.nis_threshold:
                problems.append(f'last NIS {s.last_nis:.3g} above the chi-square quantile '
                                f'{s.nis_threshold:.3g}')
            if s.goal_rejected_last:
                problems.append(f'last goal rejected: {s.last_rejected_goal}')
            if s.error:
                status.level = DiagnosticStatus.ERROR
                status.message = s.last_outcome
            elif problems:
                status.level = DiagnosticStatus.WARN
                status.message = '; '.join(problems)
            else:
                status.level = DiagnosticStatus.OK
                status.message = (f'executing step {s.step}/{s.horizon}' if s.executing
                                  else s.last_outcome)
            values = {
                'executing': str(s.executing).lower(),
                'step': str(s.step),
                'horizon': str(s.horizon),
                'last NIS': f'{s.last_nis:.6g}',
                'NIS quantile': f'{s.nis_threshold:.6g}',
                'rejected measurements': str(s.run_rejected),
                'gated measurements': str(s.run_gated),
                'predict-only steps': str(s.run_not_updated),
                'rejected measurements (total)': str(s.rejected),
                'gated measurements (total)': str(s.gated),
                'predict-only steps (total)': str(s.not_updated),
                'timeouts': str(s.timeouts),
                'trace P': f'{s.trace_p:.6g}',
                'planned trace P+': f'{s.planned_trace_p:.6g}',
                'executions': str(s.executions),
                'succeeded': str(s.succeeded),
                'aborted': str(s.aborted),
                'canceled': str(s.canceled),
                'last outcome': s.last_outcome,
                'plans received': str(self._plans_received),
                'rejected goals': str(s.rejected_goals),
                'last rejected goal': s.last_rejected_goal,
                'robot ready': str(bool(self._robot_info is not None
                                        and self._robot_info.ready)).lower(),
                'robot info revision': (str(self._robot_info.revision)
                                        if self._robot_info is not None else ''),
            }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diag_pub.publish(array)

    def stats(self) -> Dict[str, Any]:
        """A copy of the counters (for tests and tools)."""
        with self._lock:
            return dict(self._stats.__dict__)


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``tracker_node``: spin the node on a multi-threaded executor.

    :func:`og_planner.node_runner.run_node`: SIGINT/SIGTERM (at any moment) abort a running
    execution, let the executor send its result, then destroy the node; the exit code is
    0 (1 when the start-up parameters are refused).
    """
    return run_node(TrackerNode, 'tracker', args=args,
                    executor=lambda: multi_threaded_executor(num_threads=4),
                    before_destroy=_abort_executions, shutdown_timeout=5.0)


def _abort_executions(node: TrackerNode, executor: Any) -> None:
    """Abort the execution (its result goes out while the executor still spins)."""
    done = {'ok': False}

    def _stop() -> None:
        done['ok'] = node.stop_executions(timeout=5.0)
    stopper = threading.Thread(target=_stop, daemon=True)
    stopper.start()
    end = time.monotonic() + 6.0
    while stopper.is_alive() and time.monotonic() < end and rclpy.ok():
        executor.spin_once(timeout_sec=0.05)
    # A little longer, so that the aborted goal's result reaches its client.
    end = time.monotonic() + 0.2
    while time.monotonic() < end and rclpy.ok():
        executor.spin_once(timeout_sec=0.05)


if __name__ == '__main__':
    sys.exit(main())
