"""The tracker's timed exchange with the robot: ``cmd_vel`` out, stamped measurements in.

ISSUE17_DESIGN "Timed mode". An execution runs timed when the tracker's
``execution_mode`` is ``timed``, or ``auto`` and the robot's ``robot_info.mode`` is
``timed`` (:meth:`TimedLink.mode`); otherwise the lockstep protocol of
:mod:`og_planner.tracker.lockstep` runs, unchanged. A timed execution of a plan of ``K``
steps (the core's :class:`~og_planner.core.execution.timed.TimedLoop`):

- at ``control_rate`` (default 20 Hz; the step duration is ``1 / control_rate``, which a
  unicycle plan's ``dt`` must equal within 1e-9, else the goal is rejected naming both),
  at the ticks ``s_t = s_0 + t / control_rate`` of the node's clock (``use_sim_time``
  honoured): ``u_t = clip(u^p_t - L_t (x_hat(s_t) - x^p_t))`` with the estimate predicted
  to the tick, published on ``cmd_vel`` (``geometry_msgs/msg/TwistStamped``, or ``Twist``
  with ``cmd_vel_stamped: false``; frame ``base_link``; unicycle ``linear.x = v``,
  ``angular.z = omega``, single integrator ``linear.x, linear.y = u / step_duration``;
  reliable, depth 10), re-published every :data:`CMD_REFRESH` s until the next tick (a
  base driver's command timeout); after the last step a zero twist (also when the
  execution stops early);
- every ``range`` message (``RangeMeasurement``) is fused at its ``header.stamp``, its
  rows found by (landmark id, kind) (``kinds`` empty: the model's kind;
  :func:`~og_planner.core.estimation.stamped.stamped_rows`), after the checks of the
  lockstep link (malformed, non-finite, physically impossible: rejected and counted by
  kind). One stamped older than ``history_length`` s before the newest fused stamp is
  refused (kind ``too old``); a late one inside the history is fused by rewinding and
  replaying (counted as ``late``);
- with ``motion_input: odometry`` the twist of every ``odom`` message
  (``nav_msgs/msg/Odometry``) is the motion input from its stamp on, its
  ``twist.covariance`` added to the process noise through ``B``; with ``commands`` the
  commanded controls are;
- one record entry per tick (the belief at the tick), so the feedback, the result, the
  NEES (against ``ground_truth_state`` by stamp, within half a step) and the verdict are
  those of lockstep; the execution ends after ``K`` control steps (entry ``K`` at
  ``s_K``). No valid measurement within ``measurement_timeout`` s aborts it.

Replanning is lockstep-only for now: a timed goal with ``replan_mode`` other than ``none``
is rejected. After an execution the fusion keeps running (idle) so that the continuous
outputs (:mod:`og_planner.tracker.publishing`) follow the robot until the next execution.
The counts (fused, late, refused) go to ``/diagnostics`` and to the result's message
(:meth:`TimedLink.annotate`).
"""
from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from og_interfaces_msgs.msg import BeliefState

from og_planner.core.estimation.consistency import ConsistencyMonitor, nees, nis_quantile
from og_planner.core.estimation.ekf import MeasurementError
from og_planner.core.estimation.filters import MULTIMODAL_FILTERS
from og_planner.core.estimation.plausibility import implausible, implausible_reason, reason_kind
from og_planner.core.estimation.stamped import stamped_rows
from og_planner.core.execution.timed import NO_MEASUREMENT_REASON, TimedLoop, timed_step_duration
from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError
from og_planner.tracker.goals import execution_feedback
from og_planner.tracker.lockstep import Abort, LockstepTimeout, Rejection, missing_for_ready
from og_planner.tracker.publishing import ContinuousOutputs, twist_of_control

__all__ = ['CMD_REFRESH', 'CMD_VEL_QOS', 'EXECUTION_MODES', 'TimedLink', 'twist_control']

#: Values of the tracker's ``execution_mode``.
EXECUTION_MODES = ('auto', 'lockstep', 'timed')

#: QoS of ``cmd_vel``: reliable, volatile, depth 10.
CMD_VEL_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                         durability=QoSDurabilityPolicy.VOLATILE)
_TRUTH_QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                        durability=QoSDurabilityPolicy.VOLATILE)
#: Seconds between re-publications of the held command between ticks, so that a base
#: driver's command timeout (sim_robot's ``cmd_timeout``, 0.5 s) does not zero it at a slow
#: control rate (the command and the motion input stay those of the tick).
CMD_REFRESH = 0.1
#: Ground-truth states kept by stamp (2 s at 100 Hz).
_TRUTH_KEPT = 200


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def twist_control(msg: Any, motion_model: str, step_duration: float
                  ) -> Tuple[np.ndarray, np.ndarray]:
    """Return the control per step and its covariance of an ``Odometry``'s twist.

    Unicycle ``(v, omega) = (linear.x, angular.z)`` with the covariance of rows/columns
    0 and 5 of ``twist.covariance``; single integrator ``(linear.x, linear.y) *
    step_duration`` (a displacement per step) with rows/columns 0, 1 times
    ``step_duration^2``.
    """
    t = msg.twist.twist
    cov = np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6)
    if motion_model == 'unicycle':
        idx = [0, 5]
        return np.array([t.linear.x, t.angular.z]), cov[np.ix_(idx, idx)]
    d = float(step_duration)
    return np.array([t.linear.x, t.linear.y]) * d, cov[:2, :2] * d * d


def _row_kinds(observation: Any, rows: np.ndarray) -> List[str]:
    kinds = getattr(observation, 'row_kinds', None)
    if kinds is None:
        return [observation.kind] * len(rows)
    return [str(kinds[r]) for r in rows]


class TimedLink:
    """The timed execution of the tracker node (module docstring).

    Parameters
    ----------
    node : rclpy.node.Node
        The tracker; creates the ``cmd_vel`` publisher and the ``ground_truth_state``
        subscription (stamped truth, for the NEES).
    cond : threading.Condition
        The node's condition (its lock guards the node's stats too).
    stats : TrackerStats
        The node's counters (``timed_counts``, ``execution_mode``).
    outputs : ContinuousOutputs
        Its ``odom`` messages feed the motion input; it follows the fusion.
    cmd_vel_stamped : bool
        ``TwistStamped`` (True) or ``Twist``.
    callback_group : optional
    """

    def __init__(self, node: Any, cond: threading.Condition, stats: Any,
                 outputs: ContinuousOutputs, cmd_vel_stamped: bool = True,
                 callback_group: Any = None) -> None:
        self._node, self._cond, self._stats, self._outputs = node, cond, stats, outputs
        self._stamped = bool(cmd_vel_stamped)
        self._cmd_pub = node.create_publisher(TwistStamped if self._stamped else Twist,
                                              'cmd_vel', CMD_VEL_QOS)
        self._truth: Deque[Tuple[float, np.ndarray]] = deque(maxlen=_TRUTH_KEPT)
        self._truth_sub = node.create_subscription(BeliefState, 'ground_truth_state',
                                                   self._on_truth, _TRUTH_QOS,
                                                   callback_group=callback_group)
        outputs.add_listener(self._on_odom)
        self._loop: Optional[TimedLoop] = None
        self._idle: Optional[Any] = None  # the fusion after an execution
        self._motion_model = ''
        self._motion_input = 'commands'
        self._step_duration = 1.0
        self._max_range = math.inf
        self._base_frame = outputs.frames[2]
        self._last_valid = 0.0
        self._rejected = 0
        self._last_summary: Optional[str] = None
        self._sent_at = -math.inf

    # -- the mode -------------------------------------------------------------------
    @staticmethod
    def mode(execution_mode: str, robot_info: Any) -> str:
        """Return ``timed`` or ``lockstep``: the parameter, or with ``auto`` the robot's mode."""
        if execution_mode in ('lockstep', 'timed'):
            return execution_mode
        return 'timed' if robot_info is not None and robot_info.mode == 'timed' else 'lockstep'

    def resolve_mode(self, node: Any, goal_handle: Any, cfg: Dict[str, Any]) -> str:
        """Return the mode of an execution about to run (``timed`` or ``lockstep``).

        With ``execution_mode`` auto and no ``robot_info`` yet, waits for one first, within
        the lockstep readiness handshake's wait (``ready_timeout``, the same message when
        it times out).
        """
        if cfg['execution_mode'] == 'auto' and node.robot_info() is None:
            def missing() -> List[str]:
                if node._robot_info is not None:
                    return []
                return missing_for_ready(node._cmd_pub.get_subscription_count(),
                                         node._range_sub.get_publisher_count(),
                                         node._robot_info,
                                         node._robot_info_sub.get_publisher_count())
            node._link.wait_ready(missing, cfg['ready_timeout'], lambda: node._interrupted(
                goal_handle, 'canceled while waiting for the robot',
                'the tracker is shutting down'))
        return self.mode(cfg['execution_mode'], node.robot_info())

    def goal_reason(self, problem: Any, param: Callable[[str], Any], robot_info: Any,
                    filter_name: str = 'ekf') -> Optional[str]:
        """Why a goal cannot run timed (``None``: it can, or it runs in lockstep)."""
        if self.mode(param('execution_mode'), robot_info) != 'timed':
            return None
        if filter_name in MULTIMODAL_FILTERS:
            return (f'filter {filter_name!r}: the multi-modal filters are lockstep-only (the '
                    'fusion by stamp predicts one Gaussian); set execution_mode lockstep or '
                    'another filter')
        if param('replan_mode') not in ('none', 'off', False):
            return (f'replan_mode {param("replan_mode")!r}: replanning is lockstep-only; set '
                    'replan_mode none for a timed execution')
        try:
            timed_step_duration(problem.motion(), param('control_rate'))
        except ProblemError as exc:
            return f'timed execution: {exc}'
        return None

    @property
    def active(self) -> bool:
        """A timed execution runs, or its fusion goes on idle: ``range`` is for the link."""
        with self._cond:
            return self._loop is not None or self._idle is not None

    def release(self) -> None:
        """Stop the idle fusion (a lockstep execution starts)."""
        with self._cond:
            self._idle = None
        self._outputs.source.follow(None)

    # -- the execution ---------------------------------------------------------------
    def _now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    def _send(self, u: np.ndarray) -> None:
        self._sent_at = self._now()
        vx, vy, wz = twist_of_control(u, self._motion_model, self._step_duration)
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.angular.z = vx, vy, wz
        if self._stamped:
            msg = TwistStamped(twist=twist)
            msg.header.stamp = self._node.get_clock().now().to_msg()
            msg.header.frame_id = self._base_frame
            self._cmd_pub.publish(msg)
        else:
            self._cmd_pub.publish(twist)

    def _belief(self, stamp: float) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
        with self._cond:
            loop, idle = self._loop, self._idle
            fusion = loop.fusion if loop is not None else idle
            if fusion is None:
                return None
            x, cov = fusion.belief_at(stamp)
            u = loop.last_control if loop is not None else np.zeros(fusion.motion.n_u)
        return x, cov, u

    def execute(self, node: Any, goal_handle: Any, prepared: Any, record: Any,
                cfg: Dict[str, Any], mismatch: Callable[[Any, Any], Optional[str]]) -> None:
        """Run the accepted plan timed (module docstring); the record ends with the verdict.

        ``node`` is the tracker (its ``_begin``, ``_publish_step``, ``_judge``,
        ``_interrupted``, ``_reset_robot``, its lockstep link's waits); ``mismatch(prepared,
        info)`` the robot check. Raises :class:`~og_planner.tracker.lockstep.Abort` when it
        stops.
        """
        problem = prepared.problem
        motion = problem.motion()
        try:
            dt = timed_step_duration(motion, cfg['control_rate'])
        except ProblemError as exc:
            raise Abort(f'invalid goal: timed execution: {exc}', error=False) from None
        if node._begin(prepared, record, cfg).mode != 'none':  # set after the goal came
            raise Abort(f'invalid goal: replan_mode {cfg["replan_mode"]!r}: replanning is '
                        'lockstep-only; set replan_mode none for a timed execution', error=False)
        self._wait_ready(node, goal_handle, prepared, cfg, mismatch)
        monitor = ConsistencyMonitor(window=cfg['consistency_window'],
                                     probability=cfg['consistency_probability'],
                                     max_gated_fraction=cfg['max_gated_fraction'],
                                     max_inconsistent_fraction=cfg['max_inconsistent_fraction'],
                                     tails=cfg['nis_band'])
        yaw_index = 2 if problem.motion_model == 'unicycle' else None
        start = self._now()
        with self._cond:
            self._motion_model, self._step_duration = problem.motion_model, dt
            self._motion_input, self._max_range = cfg['motion_input'], float(cfg['max_range'])
            self._loop = TimedLoop(prepared.ekf, prepared.tracker, prepared.covariances, start,
                                   dt, cfg['history_length'], cfg['motion_input'], monitor)
            self._idle = None
            self._last_valid, self._rejected = start, 0
            self._stats.execution_mode = 'timed'
            self._stats.timed_counts = self._loop.fusion.counts
        self._outputs.motion_model, self._outputs.step_duration = problem.motion_model, dt
        self._outputs.source.follow(self._belief)
        node.get_logger().info(f'timed execution: {1.0 / dt:g} Hz control, motion input '
                               f'{cfg["motion_input"]}, history {cfg["history_length"]:g} s')
        horizon = prepared.tracker.horizon
        try:
            for t in range(horizon + 1):
                self._wait_tick(node, goal_handle, t, cfg)
                self._tick(node, goal_handle, record, monitor, cfg, t, yaw_index)
        finally:
            self._stop()
        node._judge(prepared, monitor, record, cfg)
        with self._cond:
            self._stats.timed_counts = self._idle.counts if self._idle is not None else {}
            self._last_summary = self._summary(self._stats.timed_counts, cfg, dt)

    def _wait_ready(self, node: Any, goal_handle: Any, prepared: Any, cfg: Dict[str, Any],
                    mismatch: Callable[[Any, Any], Optional[str]]) -> None:
        def missing() -> List[str]:
            out = missing_for_ready(self._cmd_pub.get_subscription_count(),
                                    node._range_sub.get_publisher_count(), node._robot_info,
                                    node._robot_info_sub.get_publisher_count())
            return [m.replace('"cmd"', '"cmd_vel"') for m in out]
        node._link.wait_ready(missing, cfg['ready_timeout'], lambda: node._interrupted(
            goal_handle, 'canceled while waiting for the robot', 'the tracker is shutting down'))
        if (why := mismatch(prepared, node.robot_info())) is not None:
            raise Abort(f'invalid goal: {why}', error=False)
        if cfg['reset_robot_on_execute']:
            node._reset_robot(goal_handle, cfg['measurement_timeout'])

    def _wait_tick(self, node: Any, goal_handle: Any, t: int, cfg: Dict[str, Any]) -> None:
        """Wait (on the node's clock) for tick ``t``; abort without measurements."""
        timeout = float(cfg['measurement_timeout'])
        with self._cond:
            due = self._loop.tick_stamp(t)
            while True:
                node._interrupted(goal_handle, f'canceled at step {t}',
                                  f'the tracker is shutting down (at step {t})')
                now = self._now()
                if now - self._last_valid > timeout:
                    raise LockstepTimeout(
                        f'timed execution: no valid measurement on "range" within '
                        f'measurement_timeout = {timeout:g} s before step {t} '
                        f'({self._rejected} rejected)', step=t)
                if now >= due:
                    return
                if t and now - self._sent_at >= CMD_REFRESH:  # the held command, again
                    self._send(self._loop.last_control)
                self._cond.wait(timeout=min(0.005, max(0.0, due - now)))

    def _tick(self, node: Any, goal_handle: Any, record: Any, monitor: ConsistencyMonitor,
              cfg: Dict[str, Any], t: int, yaw_index: Optional[int]) -> None:
        with self._cond:
            loop = self._loop
            now = self._now()
            if t < loop.horizon:
                u, entry = loop.control(now)
            else:
                entry = loop.finish(now)
                u = loop.last_control
            self._send(u)
            self._stats.timed_counts = loop.fusion.counts
        entry.nees = self._nees(entry.estimate, entry.covariance, now)
        frame = cfg['frame_id']
        if t == 0:
            record.add(entry)
            node._publish_step(entry, frame, yaw_index)
            return
        self._account(node, entry, monitor, cfg['gate_probability'])
        if not entry.finite:
            raise Abort(f'the EKF diverged at step {t}: non-finite estimate or covariance')
        record.add(entry)
        belief = node._publish_step(entry, frame, yaw_index)
        goal_handle.publish_feedback(execution_feedback(record, entry, belief))

    def _account(self, node: Any, entry: Any, monitor: ConsistencyMonitor,
                 gate_probability: float) -> None:
        """Count a tick's updates (and its NEES) in the stats.

        A tick without a measurement is not a predict-only step (measurements come at
        their own rates).
        """
        outcome = entry.outcome
        if entry.nees is not None:
            monitor.record_nees(entry.nees)
        measured = outcome.applied or outcome.gated or outcome.reason != NO_MEASUREMENT_REASON
        with self._cond:
            self._stats.record_step(entry, nis_quantile(gate_probability, max(1, outcome.dim)),
                                    measured=measured)
            self._stats.record_consistency(monitor.window_nis[0],
                                           int(monitor.inconsistent_windows[0]))
        if measured and not outcome.applied:
            node.get_logger().warning(f'step {entry.step}: predict-only ({outcome.reason})')

    def _stop(self) -> None:
        """End the execution: a zero twist; the fusion goes on idle (zero commands)."""
        with self._cond:
            loop, self._loop = self._loop, None
            if loop is None:
                return
            zero = np.zeros(loop.fusion.motion.n_u)
            self._send(zero)
            if loop.motion_input == 'commands':
                loop.fusion.set_input(max(self._now(), loop.fusion.stamp), zero)
            self._idle = loop.fusion

    def _nees(self, x: np.ndarray, cov: np.ndarray, stamp: float) -> Optional[float]:
        """NEES against the ground truth nearest ``stamp`` (within half a step), or None."""
        with self._cond:
            truths = list(self._truth)
        if not truths:
            return None
        i = int(np.argmin([abs(s - stamp) for s, _ in truths]))
        s, truth = truths[i]
        if abs(s - stamp) > 0.5 * self._step_duration or truth.size != x.size:
            return None
        try:
            return nees(truth, x, cov)
        except (np.linalg.LinAlgError, ValueError):
            return float('nan')

    @staticmethod
    def _summary(counts: Dict[str, int], cfg: Dict[str, Any], dt: float) -> str:
        return (f'timed at {1.0 / dt:g} Hz: {counts.get("fused", 0)} measurements fused in '
                f'order, {counts.get("late", 0)} late (rewound and replayed), '
                f'{counts.get("refused", 0)} refused (older than history_length = '
                f'{cfg["history_length"]:g} s); motion input {cfg["motion_input"]}')

    def annotate(self, message: str) -> str:
        """Return the result's message of the execution that just ended, with the timed counts."""
        with self._cond:
            summary, self._last_summary = self._last_summary, None
        return message if summary is None else f'{message}; {summary}'

    # -- subscriptions ------------------------------------------------------------------
    def on_range(self, msg: Any) -> List[Rejection]:
        """Fuse a ``RangeMeasurement`` at its stamp; return the rejections (to count)."""
        with self._cond:
            loop, idle = self._loop, self._idle
            fusion = loop.fusion if loop is not None else idle
            max_range = self._max_range
        if fusion is None:
            return []
        stamp = _seconds(msg.header.stamp)
        ids = np.asarray(msg.landmark_ids, dtype=int).reshape(-1)
        values = np.asarray(msg.values, dtype=float).reshape(-1)
        rejection = None
        if stamp <= 0.0:
            rejection = Rejection('malformed', 'header.stamp is zero: timed measurements are '
                                  'fused by their stamps (stamp the sample time)')
        else:
            rejection, rows, z = _checked(fusion, msg, ids, values, max_range)
        if rejection is None:
            with self._cond:
                if loop is not None and self._loop is loop:
                    result = loop.fuse(stamp, rows, z)
                else:
                    result = fusion.fuse(stamp, rows, z)
                if result.accepted:
                    self._last_valid = self._now()
                    self._cond.notify_all()
                else:
                    rejection = Rejection('too old', f'measurement stamped {stamp:.3f} s: '
                                          f'{result.reason}')
        if rejection is not None:
            with self._cond:
                self._rejected += 1
        return [] if rejection is None else [rejection]

    def _on_odom(self, msg: Any) -> None:
        with self._cond:
            if self._motion_input != 'odometry':
                return
            loop, fusion = self._loop, (self._loop.fusion if self._loop is not None
                                        else self._idle)
            if fusion is None:
                return
            try:
                u, cov = twist_control(msg, self._motion_model, self._step_duration)
                stamp = _seconds(msg.header.stamp)
                if loop is not None:
                    loop.odometry(stamp, u, cov)
                else:
                    fusion.set_input(stamp, u, cov)
            except ProblemError as exc:
                self._node.get_logger().warning(f'odom twist not used: {exc}',
                                                throttle_duration_sec=1.0)

    def _on_truth(self, msg: BeliefState) -> None:
        with self._cond:
            self._truth.append((_seconds(msg.header.stamp), np.asarray(msg.mean, dtype=float)))


def _checked(fusion: Any, msg: Any, ids: np.ndarray, values: np.ndarray, max_range: float
             ) -> Tuple[Optional[Rejection], Optional[np.ndarray], Optional[np.ndarray]]:
    """Check a measurement as the lockstep link does: ``(rejection or None, rows, z)``."""
    obs = fusion.observation
    try:
        rows = stamped_rows(obs, ids, list(msg.kinds), str(msg.model))
        z = finite_vector('values', values, ids.size, '(one per landmark id)', MeasurementError)
        var = np.asarray(msg.variances, dtype=float).reshape(-1)
        if var.size not in (0, ids.size):
            raise MeasurementError.for_field('variances', var,
                                             f'{var.size} variances for {ids.size} values')
    except MeasurementError as exc:
        kind = 'malformed' if np.all(np.isfinite(values)) else 'non-finite'
        return Rejection(kind, str(exc)), None, None
    try:
        sigmas = np.sqrt(np.clip(np.diag(obs.R(fusion.x)), 0.0, None))[rows]
    except Exception:  # no tolerance then: the exact physical bounds
        sigmas = None
    kinds = _row_kinds(obs, rows)
    for kind in sorted(set(kinds)):
        mask = np.array([k == kind for k in kinds])
        sig = None if sigmas is None else sigmas[mask]
        bad = implausible(kind, z[mask], max_range, sig)
        if bad:
            return Rejection(reason_kind(bad[0][1]), implausible_reason(
                kind, ids[mask], z[mask], max_range, sig)), None, None
    return None, rows, z
