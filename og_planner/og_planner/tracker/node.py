"""The tracker node: executes a planned belief trajectory with an EKF and LQG feedback.

Node ``tracker`` (executable ``tracker_node``). It serves the ``execute`` action
(``og_interfaces_msgs/action/Execute``): for a plan ``(x^p_t, P^+_t, u^p_t)`` it runs the
lockstep protocol of ``docs/ARCHITECTURE.md``::

    reset_robot (optional) -> for t = 0..K-1:
        u_t = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)        publish ControlCommand(step=t)
        wait for RangeMeasurement(step=t+1)                    (retransmitting the command)
        EKF predict with u_t, update with z_{t+1}              publish estimate, executed_belief,
                                                               action feedback

The math is :class:`og_planner.core.execution.closed_loop.ClosedLoop` (EKF and T-LQG feedback of
:mod:`og_planner.core.estimation.ekf`); the exchange with the robot is
:class:`og_planner.tracker.lockstep.LockstepLink`; the goal checks are
:mod:`og_planner.tracker.goals`;
the counters and ``/diagnostics`` are :mod:`og_planner.tracker.diagnostics`; the replanning
loop and the replans through the planner's ``plan`` service are
:mod:`og_planner.tracker.replanning`;
messages are converted by :mod:`og_planner.ros.conversions`. This module is I/O only.

Graph (names relative)
----------------------
- action ``execute`` (server), service ``reset_robot`` (client)
- subscribes ``robot_info`` (RobotInfo, reliable, transient local, depth 1: the robot's
  ready signal and its true system, see *Readiness*), ``range`` (RangeMeasurement,
  sensor-data QoS: ranges, squared ranges or bearings, as its ``model`` says) and
  ``planned_trajectory`` (BeliefTrajectory, latched: the plan of an empty goal)
- calls ``plan`` (the planner's service) for replans; subscribes ``ground_truth_state``
  (the simulator's true state, for the NEES in /diagnostics only)
- publishes ``execution_events`` (ExecutionEvent, reliable volatile depth 100: started,
  replanned, replan_failed, succeeded, failed, aborted, canceled), ``cmd`` (ControlCommand,
  reliable volatile depth 10), ``estimate``
  (PoseWithCovarianceStamped, reliable depth 10, see
  :func:`og_planner.ros.conversions.pose_with_covariance_to_msg`) and ``executed_belief``
  (BeliefState, full n x n covariance, reliable depth 10) — both for t = 0 (the prior) and
  after every update — and ``/diagnostics`` (every ``diagnostics_period`` s and on events)

Parameters (validated; a bad value is refused with a reason): their meaning, defaults and
ranges are :mod:`og_planner.tracker.parameters`. Values are read at the start of each execution. An
invalid start-up value (parameter file, ``-p``) ends the process with exit code 1 and the
reason, as for every node (:mod:`og_planner.ros.node_runner`).

Readiness: before the first step the tracker waits, at most ``ready_timeout`` s, for matched
``cmd`` / ``range`` endpoints and the robot's ``robot_info`` with ``ready`` true;
otherwise the execution aborts naming what was missing.

Failure handling: one execution at a time (a second goal is rejected). Goals that cannot
run (:mod:`og_planner.tracker.goals`) are rejected in the goal callback, logged and
reported in /diagnostics; without any ``robot_info`` yet, the robot check runs after the
readiness wait and aborts. A measurement with NaN/inf values, mismatched lengths, another
observation model or unknown landmark ids is rejected, counted and warned about
(throttled); no valid measurement within ``measurement_timeout`` aborts the action
("no valid measurement for step t+1 within X s (N rejected)"); cancel is honoured between
and during waits. SIGINT/SIGTERM abort a running execution (result sent), then the node
exits with code 0.
"""
from __future__ import annotations

import statistics
import sys
import threading
import time
from collections import OrderedDict
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from std_msgs.msg import Header

from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import (BeliefState, BeliefTrajectory, ControlCommand,
                                    ExecutionEvent, RangeMeasurement, RobotInfo)
from og_interfaces_msgs.srv import Plan, ResetRobot

from og_planner.ros.conversions import (
    belief_to_msg,
    measurement_from_msg,
    pose_with_covariance_to_msg,
    trajectory_identity,
)
from og_planner.ros.field_values import flat
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.estimation.consistency import nis_quantile
from og_planner.ros.executors import multi_threaded_executor
from og_planner.ros.node_runner import run_node
from og_planner.ros.parameters import declare_parameters
from og_planner.tracker.lockstep import Abort, LockstepLink, LockstepTimeout, missing_for_ready
from og_planner.tracker.diagnostics import TrackerStats, diagnostic_status
from og_planner.tracker.goals import (
    DRIFT_WARNING,
    PreparedPlan,
    bounded,
    prepare_plan,
    robot_mismatch,
)
from og_planner.tracker.parameters import DEFAULTS, PARAMETER_SPECS
from og_planner.tracker.replanning import (
    account_replan,
    execution_loop,
    execution_policy,
    service_replanner,
)

__all__ = [
    'EVENT_QOS',
    'ROBOT_INFO_QOS',
    'TrackerNode',
    'main',
]

#: QoS of ``robot_info``: latched (reliable, transient local, depth 1).
ROBOT_INFO_QOS = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                            durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)

#: QoS of ``execution_events``: reliable, volatile, keep last 100.
EVENT_QOS = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                       durability=QoSDurabilityPolicy.VOLATILE)
#: QoS of the simulator's ``ground_truth_state`` (its publisher's: reliable, depth 10).
GROUND_TRUTH_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.VOLATILE)
#: Ground-truth states kept (by step) for the NEES.
_GROUND_TRUTH_KEPT = 64

#: Why a goal is rejected while another one executes.
_BUSY = 'an execution is in progress (one at a time; cancel it first)'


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
        self._accepted: Optional[PreparedPlan] = None
        self._robot_info: Optional[RobotInfo] = None
        self._stats = TrackerStats()
        self._link = LockstepLink(self._cond, self._send_command)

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
        self._event_pub = self.create_publisher(ExecutionEvent, 'execution_events', EVENT_QOS)
        # The simulator's true state by step (evaluation only: the NEES in /diagnostics).
        self._ground_truth: 'OrderedDict[int, np.ndarray]' = OrderedDict()
        self._truth_sub = self.create_subscription(
            BeliefState, 'ground_truth_state', self._on_ground_truth, GROUND_TRUTH_QOS,
            callback_group=self._range_group)
        self._range_sub = self.create_subscription(
            RangeMeasurement, 'range', self._on_range, qos_profile_sensor_data,
            callback_group=self._range_group)
        # The latest plan (latched like robot_info, as the planner offers it): an execute
        # goal with an empty plan executes it, so `ros2 action send_goal ... "{}"` works.
        self._latest_plan: Optional[BeliefTrajectory] = None
        self._plans_received = 0
        self._plan_sub = self.create_subscription(
            BeliefTrajectory, 'planned_trajectory', self._on_plan, ROBOT_INFO_QOS,
            callback_group=self._range_group)
        self._robot_info_sub = self.create_subscription(
            RobotInfo, 'robot_info', self._on_robot_info, ROBOT_INFO_QOS,
            callback_group=self._range_group)
        self._reset_client = self.create_client(ResetRobot, 'reset_robot',
                                                callback_group=self._client_group)
        # The planner's plan service, for replans (a callback group of its own).
        self._plan_group = MutuallyExclusiveCallbackGroup()
        self._plan_client = self.create_client(Plan, 'plan', callback_group=self._plan_group)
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
            why = 'shutting down' if self._stopping else (_BUSY if self._busy else None)
        if why is not None:
            return self._reject_goal(why)
        try:
            prepared = self._check_goal(goal_request.plan)
        except Abort as exc:
            return self._reject_goal(str(exc))
        except Exception as exc:  # never let a bug take the node down
            return self._reject_goal(f'internal error: {type(exc).__name__}: {exc}')
        with self._lock:
            accepted = not (self._busy or self._stopping)
            if accepted:
                self._busy, self._accepted = True, prepared
        return GoalResponse.ACCEPT if accepted else self._reject_goal(_BUSY)

    def _reject_goal(self, reason: str) -> GoalResponse:
        """Log, count and report a rejected goal; return ``GoalResponse.REJECT``."""
        reason = bounded(reason)
        with self._lock:
            self._stats.record_rejected_goal(reason)
        self.get_logger().warning(f'execute goal rejected: {reason}')
        self._publish_diagnostics()
        return GoalResponse.REJECT

    def _check_goal(self, plan_msg: BeliefTrajectory) -> PreparedPlan:
        """Parse and check the goal's plan (or the latest one); ``Abort`` if it cannot run."""
        gate = self._param('gate_probability') if self._param('mahalanobis_gate') else None
        with self._lock:
            latest = self._latest_plan
        prepared = prepare_plan(plan_msg, latest, gate, self._param('lqr_state_weight'),
                                self._param('lqr_control_weight'), self._param('filter'),
                                self._param('iekf_max_iterations'),
                                self._param('iekf_tolerance'))
        if prepared.drift > DRIFT_WARNING:
            self.get_logger().warning(
                f'the plan\'s means differ from the rollout of its controls by up to '
                f'{prepared.drift:.3g} (the feedback tracks the given means)')
        info = self.robot_info()
        # Only the info of a robot still on the graph (a stopped robot's stays latched here).
        if info is not None and self._robot_info_sub.get_publisher_count() > 0 and (
                mismatch := robot_mismatch(prepared.problem, info)) is not None:
            raise Abort(f'invalid goal: {mismatch}', error=False)
        return prepared

    def _on_robot_info(self, msg: RobotInfo) -> None:
        with self._cond:
            self._robot_info = msg
            self._cond.notify_all()
        self._publish_diagnostics()
        self.get_logger().info(
            f'robot_info revision {msg.revision}: ready {msg.ready}, {msg.motion_model} / '
            f'{msg.observation_model}, {len(msg.landmarks)} landmarks, mode {msg.mode}')

    def robot_info(self) -> Optional[RobotInfo]:
        """Return the robot's latest ``robot_info`` (``None`` before the first)."""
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
            self._plans_received += 1
            # A replan (revision >= 1) starts at a step of an execution, from its live
            # belief: an empty goal executes the latest plan made from the start belief.
            if int(getattr(msg, 'revision', 0)) == 0:
                self._latest_plan = msg
        self.get_logger().debug(f'latest plan: {msg.objective or "no objective"}, '
                                f'{len(msg.beliefs)} beliefs')

    def _on_cancel(self, goal_handle) -> CancelResponse:
        self.get_logger().info('cancel requested')
        with self._cond:
            self._cond.notify_all()
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle) -> Execute.Result:
        result = Execute.Result()
        result.execution_id = bytes(goal_handle.goal_id.uuid).hex()
        step = 0
        try:
            verdict = self._execute_plan(goal_handle, result)
            step = len(result.executed_beliefs) - 1
            summary = (f'executed {step} steps with the {result.filter} filter; '
                       f'sum_t tr P_t = {sum(result.executed_traces[1:]):.6g} '
                       f'(planned {sum(result.planned_traces[1:]):.6g}); revision '
                       f'{result.revision} ({result.replans} replans, '
                       f'{result.replan_failures} failed)')
            result.verdict_reasons = [bounded(r) for r in verdict.reasons]
            if verdict.success:
                result.success, result.message = True, summary
                goal_handle.succeed()
                self._finish('succeeded', result.message, error=False)
                self._publish_event(result, step, 'succeeded', summary)
            else:
                why = '; '.join(result.verdict_reasons)
                result.success = False
                result.message = bounded(f'verdict failed: {why}') + f' ({summary})'
                if self._param('on_inconsistent') == 'abort':
                    goal_handle.abort()
                else:
                    goal_handle.succeed()
                self._finish('failed', result.message, error=False)
                self._publish_event(result, step, 'failed', why)
                self.get_logger().warning(f'execution failed its verdict: {why}')
        except Abort as exc:
            result.success, result.message = False, str(exc)
            step = max(0, len(result.executed_beliefs) - 1)
            if exc.canceled:
                goal_handle.canceled()
                self._finish('canceled', result.message, error=False)
                self._publish_event(result, step, 'canceled', result.message)
            else:
                goal_handle.abort()
                timed_out = isinstance(exc, LockstepTimeout) and exc.step is not None
                self._finish('aborted', result.message, error=exc.error, timeout=timed_out)
                self._publish_event(result, step, 'aborted', result.message)
            self.get_logger().warning(f'execution stopped: {exc}')
        except Exception as exc:  # never let a bug take the node down
            result.success, result.message = False, f'internal error: {type(exc).__name__}: {exc}'
            self.get_logger().error(result.message)
            try:
                goal_handle.abort()
            except Exception:  # pragma: no cover - goal already terminal
                pass
            self._finish('aborted', result.message, error=True)
            self._publish_event(result, max(0, len(result.executed_beliefs) - 1), 'aborted',
                                result.message)
        finally:
            self._link.stop()
            with self._cond:
                self._busy = False
        return result

    def _finish(self, outcome: str, message: str, error: bool, timeout: bool = False) -> None:
        with self._lock:
            self._stats.finish(outcome, message, error, timeout)
        self._publish_diagnostics()

    def _publish_event(self, result: Execute.Result, step: int, event: str,
                       message: str) -> None:
        """Publish an ``ExecutionEvent`` of the execution ``result`` describes."""
        msg = ExecutionEvent(execution_id=result.execution_id, plan_id=result.plan_id,
                             revision=int(result.revision), step=int(step), event=event,
                             message=bounded(message))
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._param('frame_id')
        self._event_pub.publish(msg)

    def _settings(self) -> Dict[str, Any]:
        """Return the parameters of one execution (read once, at its start)."""
        return {name: self._param(name) for name in DEFAULTS}

    # -- the execution -----------------------------------------------------------------
    def _execute_plan(self, goal_handle, result: Execute.Result) -> Any:
        with self._lock:
            prepared, self._accepted = self._accepted, None
        if prepared is None:  # pragma: no cover - every accepted goal was prepared
            raise Abort('internal error: the accepted goal was not prepared')
        if prepared.from_latest:
            self.get_logger().info('empty goal: executing the latest published plan')
        cfg = self._settings()
        problem, ekf, planned = prepared.problem, prepared.ekf, prepared.planned
        plan_msg = prepared.plan_msg
        result.plan_id, result.revision, _start = trajectory_identity(plan_msg)
        result.planned_traces = flat(planned)
        result.filter = ekf.filter_spec.name
        horizon = prepared.tracker.horizon
        timeout, period, frame = (cfg['measurement_timeout'], cfg['retransmit_period'],
                                  cfg['frame_id'])
        yaw_index = 2 if problem.motion_model == 'unicycle' else None
        policy = execution_policy(cfg)
        self._link.start(ekf, horizon, max_range=cfg['max_range'], gate_wait=cfg['gate_wait'])
        with self._lock:
            self._stats.begin(horizon, planned[0], result.filter)
            self._stats.plan_id, self._stats.revision = result.plan_id, int(result.revision)
            self._ground_truth.clear()
        self.get_logger().info(f'executing a {problem.observation_model} plan of K = {horizon} '
                               f'steps ({plan_msg.objective or "no objective"}, plan id '
                               f'{result.plan_id or "none"}) with the {result.filter} filter, '
                               f'replanning {policy.mode}')
        self._publish_event(result, 0, 'started', f'K = {horizon}, replan_mode {policy.mode}')
        self._publish_diagnostics()

        self._link.wait_ready(lambda: missing_for_ready(
            self._cmd_pub.get_subscription_count(), self._range_sub.get_publisher_count(),
            self._robot_info, self._robot_info_sub.get_publisher_count()), cfg['ready_timeout'],
            lambda: self._interrupted(goal_handle, 'canceled while waiting for the robot',
                                      'the tracker is shutting down'))
        info = self.robot_info()
        if (mismatch := robot_mismatch(problem, info)) is not None:
            raise Abort(f'invalid goal: {mismatch}', error=False)
        if cfg['reset_robot_on_execute']:
            self._reset_robot(goal_handle, timeout)

        self._publish_belief(result, ekf, 0, frame, yaw_index)
        replanner = service_replanner(self._plan_client, self._link, cfg, lambda: self._interrupted(
            goal_handle, 'canceled while replanning', 'the tracker is shutting down (replanning)'))
        loop, monitor = execution_loop(prepared, cfg, policy, replanner, result.plan_id,
                                       int(result.revision))
        for t in range(horizon):
            u = loop.control(t)
            rows, z = self._link.exchange(t, u, timeout, period, lambda: self._interrupted(
                goal_handle, f'canceled at step {t}',
                f'the tracker is shutting down (at step {t})'))
            events_before = len(loop.events)
            outcome = loop.update(u, z, rows)
            _x, _controls, plan_cov, plan_start = loop.plan
            planned_trace = (float(np.trace(plan_cov[t + 1 - plan_start]))
                             if t + 1 - plan_start < len(plan_cov) else float('nan'))
            with self._lock:
                self._stats.record_update(t + 1, outcome.nis, outcome.gated, outcome.applied,
                                          nis_quantile(cfg['gate_probability'],
                                                       max(1, outcome.dim)),
                                          (float(np.trace(loop.loop.P)), planned_trace)
                                          if loop.loop.finite else None)
                self._stats.record_consistency(monitor.window_nis[0],
                                               monitor.inconsistent_windows)
                truth = self._ground_truth.get(t + 1)
            if not outcome.applied:
                self.get_logger().warning(f'step {t + 1}: predict-only ({outcome.reason})')
            if not loop.loop.finite:
                raise Abort(f'the EKF diverged at step {t + 1}: non-finite estimate or '
                             'covariance')
            if truth is not None and len(truth) == ekf.motion.n_x:
                try:
                    value = ekf.nees(truth)
                except (np.linalg.LinAlgError, ValueError):
                    value = float('nan')
                monitor.record_nees(value)
                with self._lock:
                    self._stats.record_nees(value)
            event, event_message = '', ''
            for ev in loop.events[events_before:]:
                event, event_message = self._replan_event(result, loop, ev)
            self._publish_belief(result, ekf, t + 1, frame, yaw_index)
            goal_handle.publish_feedback(Execute.Feedback(
                step=t + 1, estimate=result.executed_beliefs[-1],
                planned_trace=planned_trace, executed_trace=float(np.trace(loop.loop.P)),
                plan_id=result.plan_id, revision=int(result.revision),
                replans=int(result.replans), replan_failures=int(result.replan_failures),
                event=event, event_message=bounded(event_message)))
            if loop.aborted is not None:
                raise Abort(bounded(loop.aborted))
        goal = np.asarray(problem.goal, dtype=float)
        # The goal check with the last step's predicted covariance, as the Monte Carlo does
        # (the spread of the last motion, which no controller corrects).
        verdict = monitor.verdict(loop.loop.x, loop.loop.P, goal, float(problem.goal_radius),
                                  horizon, confidence=cfg['goal_confidence'],
                                  goal_covariance=loop.loop.P_prior)
        with self._lock:
            self._stats.last_verdict = ('success' if verdict.success
                                        else '; '.join(verdict.reasons))
            result.gated_steps = int(self._stats.run_gated)
            result.rejected_measurements = int(self._stats.run_rejected)
        return verdict

    def _replan_event(self, result: Execute.Result, loop: Any, ev: Any) -> Tuple[str, str]:
        """Account for one replan attempt: result fields, stats, log, ``ExecutionEvent``."""
        event, message = account_replan(result, loop, ev)
        if ev.ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        with self._lock:
            self._stats.record_replan(ev.ok, result.revision, result.plan_id, bounded(message))
            self._stats.replan_latencies.append(float(ev.latency))
        self._publish_event(result, ev.step, event, message)
        return event, message

    def _publish_belief(self, result: Execute.Result, ekf: BeliefEKF, step: int, frame: str,
                        yaw_index: Optional[int]) -> None:
        stamp = self.get_clock().now().to_msg()
        x, cov = ekf.x, ekf.P
        belief = belief_to_msg(x, cov, step, stamp, frame)
        result.executed_beliefs.append(belief)
        result.executed_traces.append(float(np.trace(cov)))
        self._belief_pub.publish(belief)
        self._estimate_pub.publish(pose_with_covariance_to_msg(x, cov, stamp, frame, yaw_index))

    def _reset_robot(self, goal_handle, timeout: float) -> None:
        if not self._reset_client.wait_for_service(timeout_sec=timeout):
            raise Abort(f'reset_robot service not available within {timeout:g} s (start the '
                        'robot, or set reset_robot_on_execute: false)')
        response = self._link.reset(
            lambda: self._reset_client.call_async(ResetRobot.Request(state=[], seed=-1)),
            self._reset_client.remove_pending_request, timeout,
            lambda: self._interrupted(goal_handle, 'canceled while resetting the robot',
                                      'the tracker is shutting down'))
        if response is None or not response.success:
            why = response.message if response is not None else 'no response'
            raise Abort(f'reset_robot refused the reset: {why}')

    def _send_command(self, step: int, values: List[float]) -> None:
        """Publish ``ControlCommand(step, values)`` (the link's injected publisher)."""
        cmd = ControlCommand(step=step, values=values)
        cmd.header.stamp = self.get_clock().now().to_msg()
        self._cmd_pub.publish(cmd)

    def _interrupted(self, goal_handle, canceled: str, stopping: str) -> None:
        """Raise ``Abort`` (message ``canceled`` or ``stopping``) when a wait must end."""
        if goal_handle.is_cancel_requested:
            raise Abort(canceled, canceled=True)
        if self._stopping:
            raise Abort(stopping)

    # -- measurements ------------------------------------------------------------------
    def _on_range(self, msg: RangeMeasurement) -> None:
        for rejection in self._link.on_measurement(*measurement_from_msg(msg)):
            with self._lock:
                total = self._stats.record_rejected_measurement(rejection.kind)
            self.get_logger().warning(f'measurement of step {msg.step} rejected ({total} so '
                                      f'far, {rejection.kind}): {rejection}',
                                      throttle_duration_sec=1.0)

    def _on_ground_truth(self, msg: BeliefState) -> None:
        with self._lock:
            self._ground_truth[int(msg.step)] = np.asarray(msg.mean, dtype=float)
            while len(self._ground_truth) > _GROUND_TRUTH_KEPT:
                self._ground_truth.popitem(last=False)

    # -- diagnostics ------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        with self._lock:
            status = diagnostic_status(f'{self.get_name()}: EKF tracker', self._stats,
                                       self._plans_received, self._robot_info,
                                       self._params.refusals.values())
        self._diag_pub.publish(DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()),
                                               status=[status]))

    def stats(self) -> Dict[str, Any]:
        """Return a copy of the counters (for tests and tools)."""
        with self._lock:
            out = dict(self._stats.__dict__)
            out['rejected_by_kind'] = dict(self._stats.rejected_by_kind)
            out['run_rejected_by_kind'] = dict(self._stats.run_rejected_by_kind)
            out['replan_latencies'] = list(self._stats.replan_latencies)
            lat = self._stats.replan_latencies
            out['replan_latency_median'] = statistics.median(lat) if lat else float('nan')
            return out


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``tracker_node``: spin the node on a multi-threaded executor.

    :func:`og_planner.ros.node_runner.run_node`: SIGINT/SIGTERM (at any moment) abort a running
    execution, let the executor send its result, then destroy the node; the exit code is
    0 (1 when the start-up parameters are refused).
    """
    return run_node(TrackerNode, 'tracker', args=args,
                    executor=lambda: multi_threaded_executor(num_threads=4),
                    before_destroy=_abort_executions, shutdown_timeout=5.0, unique_name=True)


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
