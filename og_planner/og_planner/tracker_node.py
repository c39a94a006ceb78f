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
parameter file.) ``measurement_timeout`` (s, 2.0),
``retransmit_period`` (s, 0.02), ``mahalanobis_gate`` (false), ``gate_probability`` (0.99),
``reset_robot_on_execute`` (true), ``frame_id`` ("map"), ``diagnostics_period`` (s, 1.0).
Numbers may be given as integers. Values are read at the start of each execution.

Failure handling: one execution at a time (a second goal is rejected); a malformed goal is
aborted with a message naming the field; a measurement with NaN/inf values, mismatched
lengths, another observation model or unknown landmark ids is rejected, counted and warned
about (throttled); no valid measurement within ``measurement_timeout`` aborts the action
("no valid measurement for step t+1 within X s (N rejected)"); cancel is honoured between
and during waits.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data

from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import BeliefState, BeliefTrajectory, ControlCommand, RangeMeasurement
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
from og_planner.core.errors import ProblemError
from og_planner.core.lqg import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.riccati import rollout
from og_planner.executors import PacedMultiThreadedExecutor

#: Default parameter values (see the module docstring).
DEFAULTS: Dict[str, Any] = {
    'lqr_state_weight': list(DEFAULT_LQR_STATE_WEIGHT),
    'lqr_control_weight': list(DEFAULT_LQR_CONTROL_WEIGHT),
    'measurement_timeout': 2.0,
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
                           'reset_robot service) before the execution aborts; > 0',
    'retransmit_period': 'seconds between retransmissions of an unanswered command; > 0',
    'mahalanobis_gate': 'reject measurements whose NIS exceeds chi2.ppf(gate_probability, dim)',
    'gate_probability': 'chi-square probability of the Mahalanobis gate (and of the NIS '
                        'warning in /diagnostics); in (0, 1)',
    'reset_robot_on_execute': 'call reset_robot (state empty, seed -1) before each execution',
    'frame_id': 'frame of the published estimates (REP-105 map frame)',
    'diagnostics_period': 'seconds between /diagnostics messages; > 0',
}

_DOUBLE_PARAMS = ('measurement_timeout', 'retransmit_period', 'gate_probability',
                  'diagnostics_period')
_WEIGHT_PARAMS = ('lqr_state_weight', 'lqr_control_weight')


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _weight_reason(name: str, value: Any) -> Optional[str]:
    """Why a weight parameter value is refused (``None`` when valid)."""
    if not isinstance(value, (list, tuple)) and not hasattr(value, 'tolist'):
        return f'{name}: need a list of numbers, got {value!r}'
    values = list(value.tolist() if hasattr(value, 'tolist') else value)
    if not values or not all(_is_number(v) for v in values):
        return f'{name}: need a non-empty list of numbers, got {values!r}'
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        return f'{name}: values must be finite, got {values}'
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
    return (f'{name} = {values}: must be {kind}: one value s (s*I) or a diagonal with every '
            f'value {">" if strict else ">="} 0, or a symmetric {kind} row-major matrix')


def parameter_reason(name: str, value: Any) -> Optional[str]:
    """Why ``value`` is refused for the tracker parameter ``name`` (``None`` when valid)."""
    if name in _WEIGHT_PARAMS:
        return _weight_reason(name, value)
    if name in _DOUBLE_PARAMS:
        if not _is_number(value) or not math.isfinite(float(value)):
            return f'{name}: need a finite number, got {value!r}'
        if name == 'gate_probability':
            if not 0.0 < float(value) < 1.0:
                return f'gate_probability = {value}: must be in (0, 1)'
        elif float(value) <= 0.0:
            return f'{name} = {value}: must be > 0 [s]'
        return None
    if name in ('mahalanobis_gate', 'reset_robot_on_execute'):
        return None if isinstance(value, bool) else f'{name}: need a boolean, got {value!r}'
    if name == 'frame_id':
        if not isinstance(value, str) or not value.strip():
            return f'frame_id: need a non-empty string, got {value!r}'
        return None
    return None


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
        self._run: Optional[_Run] = None
        self._stats = _Stats()

        self.add_on_set_parameters_callback(self._on_set_parameters)
        for name, default in DEFAULTS.items():
            self._declare(name, default)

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
    def _declare(self, name: str, default: Any) -> None:
        dynamic = name in _DOUBLE_PARAMS or name in _WEIGHT_PARAMS
        descriptor = ParameterDescriptor(description=_DESCRIPTIONS[name], dynamic_typing=dynamic)
        try:
            self.declare_parameter(name, default, descriptor)
        except InvalidParameterValueException as exc:
            # A bad value in the parameter file: keep serving with the default.
            self.get_logger().error(f'parameter {name}: {exc}; using the default {default!r}')
            self.declare_parameter(name, default, descriptor, ignore_override=True)

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name not in DEFAULTS:
                continue
            reason = parameter_reason(param.name, param.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        for param in params:
            if param.name == 'diagnostics_period' and hasattr(self, '_diag_timer'):
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(
                    float(param.value), self._publish_diagnostics,
                    callback_group=self._timer_group)
        return SetParametersResult(successful=True)

    def _param(self, name: str) -> Any:
        value = self.get_parameter(name).value
        if name in _DOUBLE_PARAMS:
            return float(value)
        if name in _WEIGHT_PARAMS:
            return [float(v) for v in value]
        return value

    # -- action callbacks ----------------------------------------------------------------
    def _on_goal(self, goal_request: Execute.Goal) -> GoalResponse:
        with self._lock:
            if self._busy:
                self.get_logger().warning('execute goal rejected: an execution is in progress '
                                          '(one at a time; cancel it first)')
                return GoalResponse.REJECT
            self._busy = True
        return GoalResponse.ACCEPT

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
        plan_msg = goal_handle.request.plan
        if not plan_msg.beliefs and not plan_msg.controls:
            with self._lock:
                plan_msg = self._latest_plan
            if plan_msg is None:
                raise _Abort('invalid goal: the goal\'s plan is empty and no plan has been '
                             'published on "planned_trajectory" yet (call the plan service '
                             'first)', error=False)
            self.get_logger().info('empty goal: executing the latest published plan')
        problem, ekf, tracker, planned = self._prepare(plan_msg)
        result.planned_traces = flat(planned)
        K = tracker.horizon
        timeout = self._param('measurement_timeout')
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
            s.last_outcome = 'executing'
        self.get_logger().info(f'executing a {problem.observation_model} plan of K = {K} steps '
                               f'({goal_handle.request.plan.objective or "no objective"})')
        self._publish_diagnostics()

        if self._param('reset_robot_on_execute'):
            self._reset_robot(goal_handle, timeout)

        self._publish_belief(result, ekf, 0, frame, yaw_index)
        for t in range(K):
            u = tracker.control(t, ekf.x)
            rows, z = self._exchange(goal_handle, t, u, timeout, period)
            outcome = ekf.step_with(u, z, rows)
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
            P = ekf.P
            if not (np.all(np.isfinite(P)) and np.all(np.isfinite(ekf.x))):
                raise _Abort(f'the EKF diverged at step {t + 1}: non-finite estimate or '
                             'covariance')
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


def main(args: Optional[List[str]] = None) -> None:
    """Entry point of ``tracker_node``: spin the node on a multi-threaded executor."""
    rclpy.init(args=args)
    node: Optional[TrackerNode] = None
    try:
        node = TrackerNode()
        executor = PacedMultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
