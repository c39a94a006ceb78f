"""The tracker node: executes a planned belief trajectory with an EKF and LQG feedback.

Node ``tracker`` (executable ``tracker_node``). It serves the ``execute`` action
(``og_interfaces_msgs/action/Execute``): for a plan ``(x^p_t, P^+_t, u^p_t)`` it runs the
lockstep protocol of ``docs/ARCHITECTURE.md``::

    reset_robot (optional) -> for t = 0..K-1:
        u_t = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)        publish ControlCommand(step=t)
        wait for RangeMeasurement(step=t+1)                    (retransmitting the command)
        EKF predict with u_t, update with z_{t+1}              publish estimate, executed_belief,
                                                               action feedback

The math is the core's :class:`~og_planner.core.execution.replanning.ReplanningLoop` around
:class:`~og_planner.core.execution.closed_loop.ClosedLoop` (EKF and T-LQG feedback), built by
:mod:`og_planner.tracker.replanning` (replans through the planner's ``plan`` service); each
step goes into the core's :class:`~og_planner.core.execution.record.ExecutionRecord` (NEES
included), which :mod:`og_planner.tracker.goals` turns into the feedback and, once, the
result. The exchange with the robot is :class:`og_planner.tracker.lockstep.LockstepLink`, the
counters and ``/diagnostics`` :mod:`og_planner.tracker.diagnostics`. This module is I/O only.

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
  (BeliefState, full n x n covariance, reliable depth 10; a Gaussian sum's components
  and the ambiguity flag too) — both for t = 0 (the prior) and after every update — and
  ``/diagnostics`` (every ``diagnostics_period`` s and on events)
- timed mode (``execution_mode``; issue 17): publishes ``cmd_vel``, fuses ``range`` by stamp
  (:mod:`og_planner.tracker.timed`); in both modes subscribes ``odom`` and publishes
  ``odometry/filtered`` and TF ``map -> odom`` at ``publish_rate``, also when idle
  (:mod:`og_planner.tracker.publishing`)

Parameters (validated; a bad value is refused with a reason): their meaning, defaults and
ranges are :mod:`og_planner.tracker.parameters`. Values are read at the start of each execution. An
invalid start-up value (parameter file, ``-p``) ends the process with exit code 1 and the
reason, as for every node (:mod:`og_planner.ros.node_runner`).

Readiness: before the first step the tracker waits, at most ``ready_timeout`` s, for matched
``cmd`` / ``range`` endpoints and the robot's ``robot_info`` with ``ready`` true;
otherwise the execution aborts naming what was missing.

Lifecycle (a managed node, :class:`og_planner.ros.managed_node.ManagedNode`; parameter
``autostart``, default true: configured and activated at start-up): ``configure`` declares
(the first time) and validates the parameters and creates the interfaces above; while
``inactive`` every ``execute`` goal is rejected with the reason (the node is not active,
how to activate it) and the lifecycle publishers publish nothing; ``deactivate`` aborts a
running execution (its result is sent) and waits for it to end; ``cleanup`` destroys the
interfaces (the parameters keep their values); ``shutdown`` ends the process (exit 0).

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

import contextlib
import sys
import threading
import time
from collections import OrderedDict
from functools import partial
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.parameter import Parameter
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import (BeliefState, BeliefTrajectory, ControlCommand,
                                    ExecutionEvent, RangeMeasurement, RobotInfo)
from og_interfaces_msgs.srv import Plan, ResetRobot

from og_planner.ros.conversions import (measurement_from_msg, pose_with_covariance_to_msg,
                                        trajectory_identity)
from og_planner.ros.field_values import flat
from og_planner.core.estimation.consistency import ConsistencyMonitor, nis_quantile
from og_planner.core.execution.record import ExecutionRecord, StepRecord, belief_components
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.execution.replanning import ReplanEvent, ReplanningLoop
from og_planner.ros.executors import multi_threaded_executor
from og_planner.ros.node_runner import run_node
from og_planner.ros.managed_node import ManagedNode, inactive_reason
from og_planner.ros.markers import estimate_markers
from og_planner.ros.parameters import Parameters, declare_parameters
from og_planner.tracker.lockstep import Abort, LockstepLink, LockstepTimeout, missing_for_ready
from og_planner.tracker.diagnostics import TrackerStats, diagnostic_status
from og_planner.tracker.goals import (DRIFT_WARNING, PreparedPlan, bounded, execution_feedback,
                                      execution_result, execution_summary, prepare_plan,
                                      step_belief)
from og_planner.tracker.robot_check import robot_mismatch
from og_planner.tracker.parameters import (DEFAULTS, PARAMETER_SPECS, current_replan_mode,
                                           deprecated_replan_mode)
from og_planner.tracker.replanning import (execution_loop, execution_policy, replan_message,
                                           service_replanner)
from og_planner.tracker.publishing import ContinuousOutputs
from og_planner.tracker.timed import TimedLink

__all__ = ['EVENT_QOS', 'ROBOT_INFO_QOS', 'TrackerNode', 'main']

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

#: Longest wait of a deactivation for the running execution to end [s].
_DEACTIVATE_TIMEOUT = 5.0

#: Why a goal is rejected while another one executes.
_BUSY = 'an execution is in progress (one at a time; cancel it first)'


class TrackerNode(ManagedNode):
    """Serves ``execute``: EKF + LQG execution of planned belief trajectories.

    A managed node (:class:`og_planner.ros.managed_node.ManagedNode`, module docstring).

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
        self._params: Optional[Parameters] = None
        self.autostart()

    # -- the lifecycle (og_planner.ros.managed_node) ------------------------------------
    def configure_node(self) -> None:
        """Declare (the first time) and validate the parameters; create the interfaces.

        Raises
        ------
        ParameterError
            A refused parameter value (the message names it).
        """
        if self._params is not None:  # configured before: the values are validated again
            self._params.check_all()
        else:
            # Declared and validated (start-up: ParameterError; changes: refused with the
            # reason). A deprecated replan_mode ("off", false) becomes "none" in the pre-set
            # step, warned.
            self._params = declare_parameters(self, PARAMETER_SPECS, pre_set=partial(
                current_replan_mode, warn=self.get_logger().warning))
            if deprecated_replan_mode(self._params.get('replan_mode')) is not None:
                self.set_parameters([self.get_parameter('replan_mode')])
            self.add_post_set_parameters_callback(self._on_set_parameters)

        self._action_group = ReentrantCallbackGroup()
        # Reentrant: _on_range is thread-safe, and a busy exclusive group can hold up
        # measurement delivery under the multi-threaded executor.
        self._range_group = ReentrantCallbackGroup()
        self._client_group = MutuallyExclusiveCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()

        reliable = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                              durability=QoSDurabilityPolicy.VOLATILE)
        self._cmd_pub = self.create_lifecycle_publisher(ControlCommand, 'cmd', reliable)
        self._estimate_pub = self.create_lifecycle_publisher(PoseWithCovarianceStamped,
                                                             'estimate', reliable)
        self._belief_pub = self.create_lifecycle_publisher(BeliefState, 'executed_belief',
                                                           reliable)
        # RViz: the estimate's 1-sigma ellipse and, for the unicycle, its heading +- 1 sigma.
        self._estimate_markers_pub = self.create_lifecycle_publisher(
            MarkerArray, 'estimate_markers', reliable)
        self._diag_pub = self.create_lifecycle_publisher(DiagnosticArray, '/diagnostics', 10)
        self._event_pub = self.create_lifecycle_publisher(ExecutionEvent, 'execution_events',
                                                          EVENT_QOS)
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
        # Timed mode (cmd_vel, fusion by stamp) and the continuous outputs (issue 17).
        self._outputs = ContinuousOutputs(self, self._param('publish_rate'),
                                          self._param('frame_prefix'), self._param('frame_id'),
                                          callback_group=self._range_group)
        self._timed = TimedLink(self, self._cond, self._stats, self._outputs,
                                self._param('cmd_vel_stamped'), self._range_group)
        self._action_server = ActionServer(
            self, Execute, 'execute', self._execute,
            goal_callback=self._on_goal, cancel_callback=self._on_cancel,
            callback_group=self._action_group)
        self._diag_timer = self.create_timer(
            float(self.get_parameter('diagnostics_period').value), self._publish_diagnostics,
            callback_group=self._timer_group)

    def activate_node(self) -> None:
        """Serve ``execute`` goals (the lifecycle publishers are enabled by the base)."""
        self.get_logger().info('tracker ready: action "execute", measurements on "range"')

    def deactivate_node(self) -> None:
        """Stop serving: a running execution is aborted (its result sent), bounded wait."""
        if not self.stop_executions(timeout=_DEACTIVATE_TIMEOUT):
            self.get_logger().warning(f'deactivate: the execution did not end within '
                                      f'{_DEACTIVATE_TIMEOUT:g} s')
        with self._cond:
            self._stopping = False

    def cleanup_node(self) -> None:
        """Forget the timer (the base destroys every interface ``configure`` created)."""
        self._diag_timer = None

    # -- parameters -----------------------------------------------------------------
    def _on_set_parameters(self, params: List[Parameter]) -> None:
        """After a (validated) change: a new ``diagnostics_period`` restarts the timer."""
        for param in params:
            if param.name == 'diagnostics_period' and getattr(self, '_diag_timer', None):
                self._diag_timer.cancel()
                self.destroy_timer(self._diag_timer)
                self._diag_timer = self.create_timer(
                    self._params.get('diagnostics_period'), self._publish_diagnostics,
                    callback_group=self._timer_group)

    def _param(self, name: str) -> Any:
        return self._params.get(name)

    # -- action callbacks ----------------------------------------------------------------
    def _on_goal(self, goal_request: Execute.Goal) -> GoalResponse:
        if not self.active:
            return self._reject_goal(inactive_reason(self.get_fully_qualified_name(),
                                                     self.lifecycle_state))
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
                mismatch := _mismatch(prepared, info)) is not None:
            raise Abort(f'invalid goal: {mismatch}', error=False)
        if (why := self._timed.goal_reason(prepared.problem, self._param, info,
                                           prepared.ekf.filter_spec.name)) is not None:
            raise Abort(f'invalid goal: {why}', error=False)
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

    @property
    def busy(self) -> bool:
        """Whether a goal is accepted or executing."""
        with self._lock:
            return self._busy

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
        self._outputs.hold_plan_prior(msg)
        self.get_logger().debug(f'latest plan: {msg.objective or "no objective"}, '
                                f'{len(msg.beliefs)} beliefs')

    def _on_cancel(self, goal_handle) -> CancelResponse:
        self.get_logger().info('cancel requested')
        with self._cond:
            self._cond.notify_all()
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle) -> Execute.Result:
        """Run one accepted goal; its result is the execution's record, converted once."""
        record = ExecutionRecord(execution_id=bytes(goal_handle.goal_id.uuid).hex())
        cfg = {name: self._param(name) for name in DEFAULTS}  # read once, at the start
        success, message = False, ''
        try:
            self._execute_plan(goal_handle, record, cfg)
            success, message = self._conclude(goal_handle, record)
            message = self._timed.annotate(message)
        except Abort as exc:
            message = str(exc)
            self._stopped(goal_handle, record, exc)
        except Exception as exc:  # never let a bug take the node down
            message = f'internal error: {type(exc).__name__}: {exc}'
            self.get_logger().error(message)
            with contextlib.suppress(Exception):  # the goal may be terminal already
                goal_handle.abort()
            self._finish('aborted', message, error=True)
            self._publish_event(record, record.last_step, 'aborted', message)
        finally:
            self._link.stop()
            with self._cond:
                self._busy = False
        return execution_result(record, success, message, cfg['frame_id'])

    def _conclude(self, goal_handle, record: ExecutionRecord) -> Tuple[bool, str]:
        """End an execution that ran all its steps by its verdict: ``(success, message)``."""
        summary = execution_summary(record)
        step = record.last_step
        if record.verdict.success:
            goal_handle.succeed()
            self._finish('succeeded', summary, error=False)
            self._publish_event(record, step, 'succeeded', summary)
            return True, summary
        why = '; '.join(bounded(r) for r in record.verdict.reasons)
        message = bounded(f'verdict failed: {why}') + f' ({summary})'
        if self._param('on_inconsistent') == 'abort':
            goal_handle.abort()
        else:
            goal_handle.succeed()
        self._finish('failed', message, error=False)
        self._publish_event(record, step, 'failed', why)
        self.get_logger().warning(f'execution failed its verdict: {why}')
        return False, message

    def _stopped(self, goal_handle, record: ExecutionRecord, exc: Abort) -> None:
        """End an execution that stopped early (canceled or aborted, ``exc`` says why)."""
        message, step = str(exc), record.last_step
        if exc.canceled:
            goal_handle.canceled()
            self._finish('canceled', message, error=False)
            self._publish_event(record, step, 'canceled', message)
        else:
            goal_handle.abort()
            timed_out = isinstance(exc, LockstepTimeout) and exc.step is not None
            self._finish('aborted', message, error=exc.error, timeout=timed_out)
            self._publish_event(record, step, 'aborted', message)
        self.get_logger().warning(f'execution stopped: {exc}')

    def _finish(self, outcome: str, message: str, error: bool, timeout: bool = False) -> None:
        with self._lock:
            self._stats.finish(outcome, message, error, timeout)
        self._publish_diagnostics()

    def _publish_event(self, record: ExecutionRecord, step: int, event: str,
                       message: str) -> None:
        """Publish an ``ExecutionEvent`` of the execution of ``record`` (at its revision)."""
        msg = ExecutionEvent(execution_id=record.execution_id, plan_id=record.plan_id,
                             revision=int(record.revision), step=int(step), event=event,
                             message=bounded(message))
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._param('frame_id')
        self._event_pub.publish(msg)

    # -- the execution -----------------------------------------------------------------
    def _execute_plan(self, goal_handle, record: ExecutionRecord, cfg: Dict[str, Any]) -> None:
        """Execute the accepted plan step by step; the record ends with the verdict."""
        with self._lock:
            prepared, self._accepted = self._accepted, None
        if prepared is None:  # pragma: no cover - every accepted goal was prepared
            raise Abort('internal error: the accepted goal was not prepared')
        if prepared.from_latest:
            self.get_logger().info('empty goal: executing the latest published plan')
        if self._timed.resolve_mode(self, goal_handle, cfg) == 'timed':
            return self._timed.execute(self, goal_handle, prepared, record, cfg, _mismatch)
        self._timed.release()
        policy = self._begin(prepared, record, cfg)
        self._wait_for_robot(goal_handle, prepared, cfg)
        yaw_index = 2 if prepared.problem.motion_model == 'unicycle' else None
        ekf = prepared.ekf
        prior = record.add(StepRecord(0, ekf.x, ekf.P, prepared.covariances[0],
                                      components=belief_components(ekf)))
        self._publish_step(prior, cfg['frame_id'], yaw_index)
        replanner = service_replanner(self._plan_client, self._link, cfg, lambda: self._interrupted(
            goal_handle, 'canceled while replanning', 'the tracker is shutting down (replanning)'))
        loop, monitor = execution_loop(prepared, cfg, policy, replanner, record.plan_id,
                                       record.revision)
        # The computation of a step may take step_time_budget s, plus the wait for a
        # replan's answer when the policy may replan.
        budget = cfg['step_time_budget'] + (cfg['replan_timeout'] if policy.mode != 'none'
                                            else 0.0)
        for t in range(prepared.tracker.horizon):
            self._run_step(goal_handle, loop, monitor, record, cfg, t, yaw_index, budget)
        self._judge(prepared, monitor, record, cfg)

    def _begin(self, prepared: PreparedPlan, record: ExecutionRecord,
               cfg: Dict[str, Any]) -> ReplanPolicy:
        """Start the execution: its identity, the link, the counters, the ``started`` event."""
        plan_msg, horizon = prepared.plan_msg, prepared.tracker.horizon
        record.plan_id, record.revision, _start = trajectory_identity(plan_msg)
        record.planned_traces = flat(prepared.planned)
        record.filter = prepared.ekf.filter_spec.name
        policy = execution_policy(cfg)
        self._link.start(prepared.ekf, horizon, max_range=cfg['max_range'],
                         gate_wait=cfg['gate_wait'])
        with self._lock:
            self._stats.begin(horizon, prepared.planned[0], record.filter)
            self._stats.plan_id, self._stats.revision = record.plan_id, record.revision
            self._ground_truth.clear()
        self.get_logger().info(f'executing a {prepared.problem.observation_model} plan of K = '
                               f'{horizon} steps ({plan_msg.objective or "no objective"}, plan '
                               f'id {record.plan_id or "none"}) with the {record.filter} '
                               f'filter, replanning {policy.mode}')
        self._publish_event(record, 0, 'started', f'K = {horizon}, replan_mode {policy.mode}')
        self._publish_diagnostics()
        return policy

    def _wait_for_robot(self, goal_handle, prepared: PreparedPlan, cfg: Dict[str, Any]) -> None:
        """Wait until the robot is ready, check that it fits the plan, reset it (optional)."""
        self._link.wait_ready(lambda: missing_for_ready(
            self._cmd_pub.get_subscription_count(), self._range_sub.get_publisher_count(),
            self._robot_info, self._robot_info_sub.get_publisher_count()), cfg['ready_timeout'],
            lambda: self._interrupted(goal_handle, 'canceled while waiting for the robot',
                                      'the tracker is shutting down'))
        if (mismatch := _mismatch(prepared, self.robot_info())) is not None:
            raise Abort(f'invalid goal: {mismatch}', error=False)
        if cfg['reset_robot_on_execute']:
            self._reset_robot(goal_handle, cfg['measurement_timeout'])

    def _run_step(self, goal_handle, loop: ReplanningLoop, monitor: ConsistencyMonitor,
                  record: ExecutionRecord, cfg: Dict[str, Any], t: int,
                  yaw_index: Optional[int], budget: float) -> None:
        """Step ``t``: command, measurement, update (and replan); record, account, publish.

        The update (and the replan it may trigger) runs within ``budget`` s
        (:meth:`~og_planner.tracker.lockstep.LockstepLink.compute`); beyond it the execution
        aborts naming the step.
        """
        def interrupted() -> None:
            self._interrupted(goal_handle, f'canceled at step {t}',
                              f'the tracker is shutting down (at step {t})')
        u = loop.control(t)
        rows, z = self._link.exchange(t, u, cfg['measurement_timeout'],
                                      cfg['retransmit_period'], interrupted)
        replans = ' + replan_timeout' if budget > cfg['step_time_budget'] else ''
        outcome = self._link.compute(
            lambda: loop.update(u, z, rows), budget, interrupted,
            f'step {t}: the filter update took more than {budget:g} s (step_time_budget'
            f'{replans}); the execution is aborted')
        with self._lock:
            truth = self._ground_truth.get(t + 1)
        step = record.step_of(loop, outcome, truth)
        self._account_update(step, monitor, cfg['gate_probability'])
        with self._lock:
            self._stats.record_belief(loop.loop.ekf.batch, outcome)
        if not step.finite:
            raise Abort(f'the EKF diverged at step {t + 1}: non-finite estimate or covariance')
        record.add(step)
        event, event_message = '', ''
        for ev in step.replans:
            event, event_message = self._report_replan(record, ev, loop.aborted is not None)
        belief = self._publish_step(step, cfg['frame_id'], yaw_index)
        goal_handle.publish_feedback(execution_feedback(record, step, belief, event,
                                                        event_message))
        if loop.aborted is not None:
            raise Abort(bounded(loop.aborted))

    def _account_update(self, step: StepRecord, monitor: ConsistencyMonitor,
                        gate_probability: float) -> None:
        """Count a step's update (and its NEES) in the stats and the monitor; warn."""
        outcome = step.outcome
        if step.nees is not None:
            monitor.record_nees(step.nees)
        with self._lock:
            self._stats.record_step(step, nis_quantile(gate_probability, max(1, outcome.dim)))
            self._stats.record_consistency(monitor.window_nis[0],
                                           int(monitor.inconsistent_windows[0]))
        if not outcome.applied:
            self.get_logger().warning(f'step {step.step}: predict-only ({outcome.reason})')

    def _judge(self, prepared: PreparedPlan, monitor: ConsistencyMonitor,
               record: ExecutionRecord, cfg: Dict[str, Any]) -> None:
        """Judge the executed plan: the verdict into the record (and the counters)."""
        problem, last = prepared.problem, record.steps[-1]
        # The goal check with the last step's predicted covariance, as the Monte Carlo does
        # (the spread of the last motion, which no controller corrects).
        verdict = monitor.verdict(last.estimate, last.covariance,
                                  np.asarray(problem.goal, dtype=float),
                                  float(problem.goal_radius), prepared.tracker.horizon,
                                  confidence=cfg['goal_confidence'],
                                  goal_covariance=last.predicted_covariance)
        with self._lock:
            self._stats.last_verdict = ('success' if verdict.success
                                        else '; '.join(verdict.reasons))
            record.rejected_measurements = int(self._stats.run_rejected)
        record.verdict = verdict

    def _report_replan(self, record: ExecutionRecord, ev: ReplanEvent,
                       aborting: bool) -> Tuple[str, str]:
        """Report one replan attempt: log, stats, ``ExecutionEvent``; ``(event, message)``."""
        event, message = replan_message(ev, record.revision, aborting)
        if ev.ok:  # (one call site per severity: rclpy refuses a call site's change)
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        with self._lock:
            self._stats.record_replan(ev.ok, record.revision, record.plan_id, bounded(message))
            self._stats.replan_latencies.append(float(ev.latency))
        self._publish_event(record, ev.step, event, message)
        return event, message

    def _publish_step(self, step: StepRecord, frame: str,
                      yaw_index: Optional[int]) -> BeliefState:
        """Stamp a recorded step; publish executed_belief, estimate and estimate_markers."""
        step.time_ns = self.get_clock().now().nanoseconds
        self._outputs.hold_step(step.estimate, step.covariance, yaw_index)
        belief = step_belief(step, frame)
        self._belief_pub.publish(belief)
        self._estimate_pub.publish(pose_with_covariance_to_msg(
            step.estimate, step.covariance, belief.header.stamp, frame, yaw_index))
        self._estimate_markers_pub.publish(estimate_markers(
            step.estimate, step.covariance, frame, belief.header.stamp, heading_index=yaw_index))
        return belief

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
        timed = self._timed.active
        rejections = (self._timed.on_range(msg) if timed
                      else self._link.on_measurement(*measurement_from_msg(msg),
                                                     kinds=list(msg.kinds)))
        for rejection in rejections:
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
            return self._stats.snapshot()


def main(args: Optional[List[str]] = None) -> int:
    """Entry point of ``tracker_node``: spin the node on a multi-threaded executor.

    :func:`og_planner.ros.node_runner.run_node`: SIGINT/SIGTERM (at any moment) abort a running
    execution, let the executor send its result, then destroy the node; the exit code is
    0 (1 when the start-up parameters are refused).
    """
    return run_node(TrackerNode, 'tracker', args=args,
                    executor=lambda: multi_threaded_executor(num_threads=4),
                    should_stop=lambda node: node.finished(),
                    between_spins=lambda node: node.release_configured(),
                    before_destroy=_abort_executions, shutdown_timeout=0.5, unique_name=True)


def _mismatch(prepared: PreparedPlan, info: Optional[RobotInfo]) -> Optional[str]:
    """:func:`~og_planner.tracker.robot_check.robot_mismatch` of a prepared plan."""
    if info is None:
        return 'no robot_info from the robot'
    return robot_mismatch(prepared.problem, info, prepared.states, prepared.covariances,
                          trajectory_identity(prepared.plan_msg)[2])


#: Seconds the executor keeps spinning after an aborted execution ended, so that its
#: result reaches the client before the node is destroyed.
_RESULT_GRACE = 0.1


def _abort_executions(node: TrackerNode, executor: Any) -> None:
    """Abort the execution (its result goes out while the executor still spins).

    Bounded: the execution notices the shutdown within 50 ms in every wait
    (:class:`~og_planner.tracker.lockstep.LockstepLink`) and in a step's computation
    (:meth:`~og_planner.tracker.lockstep.LockstepLink.compute`).
    """
    running = node.busy
    stopper = threading.Thread(target=node.stop_executions, kwargs={'timeout': 0.8},
                               daemon=True)
    stopper.start()
    end = time.monotonic() + 0.9
    while stopper.is_alive() and time.monotonic() < end and rclpy.ok():
        executor.spin_once(timeout_sec=0.02)
    if not running:
        return
    end = time.monotonic() + _RESULT_GRACE
    while time.monotonic() < end and rclpy.ok():
        executor.spin_once(timeout_sec=0.02)


if __name__ == '__main__':
    sys.exit(main())
