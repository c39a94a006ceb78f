"""In-process tests of the tracker node (``og_planner.tracker.node``).

One rclpy context on a leased ``ROS_DOMAIN_ID`` (discovery on localhost only) holds the
tracker and an action client, spun by a multi-threaded executor in a background thread,
and the real simulated robot (sim_robot's node class with its noise off and a few fault
hooks, :class:`SimRobot`) in its own executor. Every wait is bounded; "nothing was sent"
is checked with a sentinel command behind the tracker's commands, never after a sleep.
"""
from __future__ import annotations

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

import threading
import time
from dataclasses import replace
from typing import Callable, List, Optional

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402
from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from og_interfaces_msgs.action import Execute  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from og_interfaces_msgs.msg import (ControlCommand, Landmark, RangeMeasurement,  # noqa: E402
                                    RobotInfo)

from og_planner.core.execution.run import ExecutionSettings  # noqa: E402
from og_planner.core.estimation.filters import check_filter  # noqa: E402
from og_planner.ros.conversions import trajectory_to_msg  # noqa: E402
from og_planner.core.planning.plan_result import evaluate  # noqa: E402
from og_planner.core.models.scenarios import load_scenario  # noqa: E402
from og_planner.ros.executors import multi_threaded_executor  # noqa: E402
from og_planner.ros.processes import allocate_domain_id, wait_until  # noqa: E402
from og_planner.tracker.node import TrackerNode  # noqa: E402
from sim_robot.sim_robot_node import ROBOT_INFO_QOS as SIM_ROBOT_INFO_QOS  # noqa: E402
from sim_robot.sim_robot_node import SimRobotNode  # noqa: E402

from action_client import LockedActionClient  # noqa: E402

WAIT = 30.0  # bound on every wait [s] (generous: the machine may be loaded)
# The tracker's measurement timeout in these tests: generous, since a node sharing this
# process's executors can see measurement delivery held up for seconds under load.
TIMEOUT = 10.0


#: Step of the sentinel command (see :func:`assert_nothing_sent`): no step of an execution,
#: so the robot ignores it.
SENTINEL_STEP = 2**32 - 1


class SimRobot(SimRobotNode):
    """The real simulated robot (``sim_robot_node``'s node, noise off, lockstep) with faults.

    The true system is sim_robot's :class:`~og_planner.core.execution.simulation.RobotSimulator`
    without noise, so the executed beliefs must equal the planned ones. Test hooks:
    ``reverse`` publishes the values in reversed landmark order (the tracker must reorder
    them); ``nan_first`` sends a NaN copy before every measurement (and then calls
    ``after_nan(step)``, which may wait for the tracker to count it); ``mute`` answers no
    command; ``with_info=False`` holds ``robot_info`` back (not even its publisher exists)
    until :meth:`announce`; ``info`` overrides fields of ``robot_info``. Each robot numbers
    its ``robot_info`` revisions from its own base, so that the tracker's copy of the
    previous robot's (latched) info is told apart. ``commands`` lists the steps of every
    command received.
    """

    _robots = 0

    def __init__(self, context, with_info: bool = True, info: Optional[dict] = None):
        SimRobot._robots += 1
        self._revision_base = 1000 * SimRobot._robots
        self._hold_info = not with_info
        self._info_fields = dict(info or {})
        self.with_info = with_info
        self.reverse = True
        self.nan_first = False
        self.after_nan: Optional[Callable[[int], None]] = None
        self.inject: Optional[Callable[[object], list]] = None
        self.mute = False
        self.commands: List[int] = []
        super().__init__(context=context, parameter_overrides=[
            Parameter('scenario', value='paper_range_squared'),
            Parameter('simulate_noise', value=False)])

    def create_publisher(self, msg_type, topic, *args, **kwargs):
        if msg_type is RobotInfo and self._hold_info:
            return _HeldPublisher()
        return super().create_publisher(msg_type, topic, *args, **kwargs)

    def announce(self) -> None:
        """Publish the ready signal of a robot created with ``with_info=False``."""
        if self._hold_info:
            self._hold_info = False
            self._info_pub = self.create_publisher(RobotInfo, 'robot_info', SIM_ROBOT_INFO_QOS)
        self.publish_robot_info()

    def robot_info(self) -> RobotInfo:
        msg = super().robot_info()
        msg.revision += self._revision_base
        for name, value in self._info_fields.items():
            setattr(msg, name, value)
        return msg

    def matched(self) -> bool:
        """Both lockstep endpoints matched (volatile messages before the match are lost)."""
        return (self._range_pub.get_subscription_count() >= 1
                and self._cmd_sub.get_publisher_count() >= 1)

    @property
    def resets(self) -> int:
        return self.counters['resets']

    @property
    def step(self) -> int:
        return self.simulator.step_index

    def _on_command(self, msg: ControlCommand) -> None:
        self.commands.append(int(msg.step))
        if not self.mute:
            super()._on_command(msg)

    def _publish_step(self, result, *args) -> None:
        if self.inject is not None and result.measurement is not None:
            for fake in self.inject(result.measurement):
                self._range_pub.publish(self._range_msg(fake, None))
            if self.after_nan is not None:
                self.after_nan(result.measurement.step)
        if self.nan_first and result.measurement is not None:
            m = result.measurement
            self._range_pub.publish(self._range_msg(
                replace(m, values=np.full(len(m.values), np.nan)), None))
            if self.after_nan is not None:
                self.after_nan(m.step)
        super()._publish_step(result, *args)

    def _range_msg(self, measurement, stamp) -> RangeMeasurement:
        if self.reverse:
            m = measurement
            measurement = replace(m, landmark_ids=m.landmark_ids[::-1], values=m.values[::-1],
                                  variances=m.variances[::-1])
        return super()._range_msg(measurement, stamp if stamp is not None else Time())


class _HeldPublisher:
    """Stands for the ``robot_info`` publisher of a robot that has not announced itself."""

    def publish(self, msg) -> None:
        pass

    def destroy(self) -> None:
        pass


class Graph:
    """The context, the nodes and the spinning executor of the tests."""

    def __init__(self) -> None:
        self.lease = allocate_domain_id()
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.lease.domain_id)
        self.problem = load_scenario('paper_range_squared').validate()
        self.plan = evaluate(self.problem, self.problem.initial_guess())
        self.tracker = TrackerNode(context=self.context, parameter_overrides=[
            Parameter('measurement_timeout', value=TIMEOUT),
            Parameter('retransmit_period', value=0.05),
            Parameter('diagnostics_period', value=0.2)])
        self.client_node = Node('tracker_test_client', context=self.context)
        self.client = LockedActionClient(self.client_node, Execute, 'execute')
        self.estimates: List[PoseWithCovarianceStamped] = []
        self.diagnostics: List[DiagnosticArray] = []
        self.client_node.create_subscription(PoseWithCovarianceStamped, 'estimate',
                                             self.estimates.append, 10)
        self.estimate_markers: List[MarkerArray] = []
        self.client_node.create_subscription(MarkerArray, 'estimate_markers',
                                             self.estimate_markers.append, 10)
        self.client_node.create_subscription(DiagnosticArray, '/diagnostics',
                                             self.diagnostics.append, 10)
        self.executor = multi_threaded_executor(num_threads=4, context=self.context)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.client_node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.client.wait_for_server(timeout_sec=WAIT), 'execute action server not found'

    def add_robot(self, **kwargs) -> SimRobot:
        robot = SimRobot(self.context, **kwargs)
        # The robot spins in its own single-threaded executor, as it would in its own
        # process (rclpy's multi-threaded executor can hold up a node sharing it).
        robot.executor_ = SingleThreadedExecutor(context=self.context)
        robot.executor_.add_node(robot)
        robot.thread_ = threading.Thread(target=robot.executor_.spin, daemon=True)
        robot.thread_.start()
        expected = robot.robot_info().revision

        def ready():
            info = self.tracker.robot_info()
            return (robot.matched()
                    and self.tracker.count_subscribers('cmd') >= 1
                    and self.tracker.count_publishers('range') >= 1
                    and (not robot.with_info
                         or (info is not None and info.revision == expected)))
        wait_until(ready, WAIT, what='the robot discovered')
        return robot

    def remove_robot(self, robot: SimRobot) -> None:
        robot.executor_.shutdown(timeout_sec=2.0)
        robot.thread_.join(timeout=2.0)
        robot.destroy_node()
        # The tracker sees the robot gone: the next robot starts from a clean graph.
        wait_until(lambda: (self.tracker.count_publishers('robot_info') == 0
                            and self.tracker.count_publishers('range') == 0
                            and self.tracker.count_subscribers('cmd') == 0),
                   WAIT, what='the robot gone from the graph')

    def plan_msg(self):
        return trajectory_to_msg(self.problem, self.plan.states, self.plan.evolution.P_post,
                                 self.plan.controls, 'initial')

    def send(self, plan_msg, feedback=None):
        """Send a goal; return its handle (accepted or not)."""
        return wait(self.client.send_goal_async(Execute.Goal(plan=plan_msg),
                                                feedback_callback=feedback), 'goal response')

    def execute(self, plan_msg, feedback=None):
        handle = self.send(plan_msg, feedback)
        assert handle.accepted, 'goal rejected'
        return wait(handle.get_result_async(), 'result').result

    def set_params(self, **values) -> None:
        results = self.tracker.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert all(r.successful for r in results), [r.reason for r in results]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=5.0)
        self.client.destroy()
        self.tracker.destroy_node()
        self.client_node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.lease.release()


def wait(future, what: str, timeout: float = WAIT):
    wait_until(future.done, timeout, interval=0.01, what=what)
    return future.result()


def assert_nothing_sent(graph, robot: SimRobot) -> None:
    """Assert that the tracker sent the robot no command so far.

    A sentinel command (:data:`SENTINEL_STEP`, which the robot ignores) goes out through
    the tracker's own command sender: its writer is reliable and in order, so any command
    sent before it arrives before it. Once it arrived, the robot must have received it
    alone.
    """
    graph.tracker._send_command(SENTINEL_STEP, [0.0] * graph.problem.motion().n_u)
    wait_until(lambda: SENTINEL_STEP in robot.commands, WAIT, what='the sentinel command')
    assert robot.commands == [SENTINEL_STEP], robot.commands
    robot.commands.clear()


@pytest.fixture(scope='module')
def graph():
    g = Graph()
    try:
        yield g
    finally:
        g.close()


@pytest.fixture
def robot(graph):
    r = graph.add_robot()
    try:
        yield r
    finally:
        graph.remove_robot(r)


def test_execute_zero_noise_matches_the_plan(graph, robot):
    """Noise-free robot: executed beliefs and traces equal the planned ones (<= 1e-9)."""
    feedback = []
    result = graph.execute(graph.plan_msg(), feedback=lambda fb: feedback.append(fb.feedback))
    assert result.success, result.message
    K = graph.problem.horizon
    P_plan = graph.plan.evolution.P_post
    planned = np.trace(P_plan, axis1=1, axis2=2)
    assert len(result.executed_beliefs) == K + 1 and len(result.executed_traces) == K + 1
    np.testing.assert_allclose(result.planned_traces, planned, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.executed_traces, planned, rtol=0, atol=1e-9)
    for t, belief in enumerate(result.executed_beliefs):
        assert belief.step == t and belief.header.frame_id == 'map'
        np.testing.assert_allclose(np.reshape(belief.covariance, (2, 2)), P_plan[t], atol=1e-9)
        np.testing.assert_allclose(belief.mean, graph.plan.states[t], atol=1e-9)
    assert robot.resets == 1 and robot.step == K
    deadline = time.monotonic() + WAIT
    while len(feedback) < K:
        assert time.monotonic() < deadline, 'feedback missing'
        time.sleep(0.01)
    assert [fb.step for fb in feedback] == list(range(1, K + 1))
    np.testing.assert_allclose([fb.executed_trace for fb in feedback], planned[1:], atol=1e-9)
    np.testing.assert_allclose([fb.planned_trace for fb in feedback], planned[1:], atol=1e-12)
    while len(graph.estimates) < K + 1:
        assert time.monotonic() < deadline, 'estimates missing'
        time.sleep(0.01)
    last = graph.estimates[-1]
    cov = np.reshape(last.pose.covariance, (6, 6))
    np.testing.assert_allclose(cov[:2, :2], P_plan[K], atol=1e-9)
    assert last.pose.pose.position.x == pytest.approx(graph.plan.states[K][0], abs=1e-9)
    while len(graph.estimate_markers) < K + 1:
        assert time.monotonic() < deadline, 'estimate markers missing'
        time.sleep(0.01)
    (ellipse,) = graph.estimate_markers[-1].markers  # no heading arrows: single integrator
    assert ellipse.ns == 'estimate_covariance' and ellipse.header.frame_id == 'map'
    assert ellipse.pose.position.x == pytest.approx(graph.plan.states[K][0], abs=1e-9)
    # the 1-sigma ellipse's axes are twice the square roots of P's eigenvalues
    np.testing.assert_allclose(sorted([ellipse.scale.x, ellipse.scale.y]),
                               2.0 * np.sqrt(np.linalg.eigvalsh(P_plan[K])), rtol=1e-9)
    stats = graph.tracker.stats()
    assert stats['succeeded'] >= 1 and not stats['executing']


def test_nan_measurement_rejected_and_counted(graph, robot):
    robot.nan_first = True
    before = graph.tracker.stats()['rejected']
    # The valid measurement goes out once the tracker counted the NaN copy: were both in
    # flight, the valid one could end the step first and the copy then belong to no step.
    robot.after_nan = lambda step: wait_until(
        lambda: graph.tracker.stats()['rejected'] - before >= step, WAIT,
        what=f'the NaN copy of step {step} counted')
    result = graph.execute(graph.plan_msg())
    assert result.success, (result.message, robot.commands, robot.step)
    K = graph.problem.horizon
    assert graph.tracker.stats()['rejected'] - before == K
    planned = np.trace(graph.plan.evolution.P_post, axis1=1, axis2=2)
    np.testing.assert_allclose(result.executed_traces, planned, rtol=0, atol=1e-9)
    deadline = time.monotonic() + WAIT
    while True:  # /diagnostics reports the rejections with level WARN
        statuses = [s for a in list(graph.diagnostics) for s in a.status
                    if s.name == 'tracker: EKF tracker']
        if statuses and statuses[-1].level == DiagnosticStatus.WARN:
            values = {kv.key: kv.value for kv in statuses[-1].values}
            assert int(values['rejected measurements']) >= K
            break
        assert time.monotonic() < deadline, 'no WARN diagnostics'
        time.sleep(0.05)


def _landmark(i: int, x: float, y: float) -> Landmark:
    lm = Landmark(id=i)
    lm.position.x, lm.position.y = x, y
    return lm


def assert_rejected(graph, plan_msg, fragment: str) -> str:
    """Assert the goal is rejected in the goal callback, the reason having ``fragment``."""
    before = graph.tracker.stats()['rejected_goals']
    handle = graph.send(plan_msg)
    assert not handle.accepted, 'the goal must be rejected'
    stats = graph.tracker.stats()
    assert stats['rejected_goals'] == before + 1
    reason = stats['last_rejected_goal']
    assert fragment in reason, reason
    assert len(reason) <= 300, reason
    return reason


def test_malformed_goal_is_rejected_with_the_field(graph):
    msg = graph.plan_msg()
    msg.controls = list(msg.controls)[:-1]
    assert_rejected(graph, msg, 'trajectory.controls')
    msg = graph.plan_msg()
    msg.beliefs[0].covariance = [1.0, 0.0, 0.0, float('nan')]
    assert_rejected(graph, msg, 'beliefs[0].covariance')
    msg = graph.plan_msg()
    msg.problem.observation_model = 'sonar'
    assert_rejected(graph, msg, 'observation_model')


def test_goal_without_any_plan_is_rejected(graph):
    """An empty goal before any plan was published cannot run: rejected, not aborted."""
    assert_rejected(graph, Execute.Goal().plan, 'no plan has been published')


@pytest.mark.parametrize('mutate, fragment', [
    (lambda m: setattr(m, 'controls', [1e308] * len(m.controls)), 'exceeds the control bound'),
    (lambda m: setattr(m, 'controls', [float('inf')] + list(m.controls)[1:]), 'finite'),
    (lambda m: m.beliefs[3].mean.__setitem__(0, float('nan')), 'finite'),
    (lambda m: setattr(m.beliefs[4], 'covariance',
                       [float('inf')] + list(m.beliefs[4].covariance)[1:]), 'finite'),
    # Issue 19: a tampered plan with negative planned covariances succeeded; so did a goal
    # radius of 1e6 (beyond the robot's workspace of 1e3 m); 5e-324 is degenerate.
    (lambda m: [setattr(b, 'covariance', [-v for v in b.covariance]) for b in m.beliefs[1:]],
     'beliefs[1].covariance: not positive semi-definite'),
    (lambda m: setattr(m.beliefs[2], 'covariance', [0.1, 0.05, 0.0, 0.1]),
     'beliefs[2].covariance: not symmetric'),
    (lambda m: setattr(m.problem, 'goal_radius', 5e-324),
     'trajectory.problem.goal_radius = 4.94066e-324: must be >= 1e-09'),
    (lambda m: setattr(m.problem, 'goal_radius', 1e6),
     'goal_radius = 1e+06 beyond the workspace (workspace_bound = 1000 m)'),
])
def test_goal_with_bad_values_is_rejected(graph, robot, mutate, fragment):
    msg = graph.plan_msg()
    mutate(msg)
    reason = assert_rejected(graph, msg, fragment)
    assert_nothing_sent(graph, robot)
    if '1e308' in fragment or 'control bound' in fragment:
        assert 'r_u' in reason


def test_rejected_goal_is_reported_in_diagnostics(graph):
    msg = graph.plan_msg()
    msg.controls = [1e308] * len(msg.controls)
    assert_rejected(graph, msg, 'control bound')
    deadline = time.monotonic() + WAIT
    while True:
        statuses = [s for a in list(graph.diagnostics) for s in a.status
                    if s.name == 'tracker: EKF tracker']
        values = {kv.key: kv.value for kv in statuses[-1].values} if statuses else {}
        if 'control bound' in values.get('last rejected goal', ''):
            assert int(values['rejected goals']) >= 1
            assert statuses[-1].level == DiagnosticStatus.WARN
            assert 'last goal rejected' in statuses[-1].message
            break
        assert time.monotonic() < deadline, 'no diagnostics of the rejected goal'
        time.sleep(0.05)


@pytest.mark.parametrize('info, fragment', [
    ({'observation_model': 'range'}, "observation model 'range_squared' (robot: 'range')"),
    ({'landmarks': [Landmark(id=7)]}, 'landmark ids'),
    ({'state_dim': 3}, 'state dimension 2 (robot: 3)'),
    ({'motion_model': 'unicycle'}, 'motion model'),
    # Issue 19: only the ids were compared; a plan whose landmarks are moved by 3 m (same
    # ids) executed "successfully" 2.99 m off. Positions, noises, prior and bounds now.
    ({'landmarks': [_landmark(0, 3.2, 0.0), _landmark(1, 0.5, 0.3), _landmark(2, 2.0, 1.0)]},
     'landmark positions: 1 of 3 differ, e.g. landmark 0 at (0.2, 0) (robot: (3.2, 0), '
     '3 m apart)'),
    ({'measurement_noise': 0.2}, 'measurement_noise 0.1 (robot: 0.2)'),
    ({'distance_noise_coeff': 0.01}, 'distance_noise_coeff 0.0 (robot: 0.01)'),
    ({'process_noise': [0.3, 0.0, 0.0, 0.2]}, 'process_noise'),
    ({'start_mean': [-1.5, -0.4]}, 'prior mean'),
    ({'initial_covariance': [0.025, 0.0, 0.0, 0.025]}, 'prior covariance'),
    ({'control_bound': 0.5}, "control bound r_u = 0.8 above the robot's control_bound = 0.5"),
    ({'workspace_bound': 1.0}, 'outside the workspace'),
])
def test_goal_not_matching_the_robot_is_rejected(graph, info, fragment):
    robot = graph.add_robot(info=info)
    try:
        reason = assert_rejected(graph, graph.plan_msg(), fragment)
        assert 'does not match the robot' in reason
        assert_nothing_sent(graph, robot)
        assert robot.resets == 0
    finally:
        graph.remove_robot(robot)


def test_goal_matching_the_robot_within_the_tolerance_runs(graph):
    """A difference within the stated relative tolerance (1e-6) is a match."""
    from og_planner.tracker.robot_check import MATCH_RTOL
    robot = graph.add_robot(info={'measurement_noise': 0.1 * (1 + 0.5 * MATCH_RTOL)})
    try:
        result = graph.execute(graph.plan_msg())
        assert result.success, result.message
    finally:
        graph.remove_robot(robot)


def test_readiness_waits_for_the_robot_info(graph):
    """No command before the robot's ready signal; then the execution runs normally."""
    robot = graph.add_robot(with_info=False)
    try:
        handle = graph.send(graph.plan_msg())
        assert handle.accepted
        # The tracker is in its readiness wait: it sent nothing (the reset neither).
        deadline = time.monotonic() + WAIT
        while graph.tracker.stats()['last_outcome'] != 'executing':
            assert time.monotonic() < deadline, 'execution did not start'
            time.sleep(0.01)
        assert_nothing_sent(graph, robot)
        assert robot.resets == 0
        robot.announce()
        result = wait(handle.get_result_async(), 'result').result
        assert result.success, result.message
        assert robot.resets == 1 and robot.step == graph.problem.horizon
    finally:
        graph.remove_robot(robot)


def test_no_ready_signal_aborts_after_ready_timeout(graph):
    robot = graph.add_robot(with_info=False)
    graph.set_params(ready_timeout=0.5)
    try:
        result = graph.execute(graph.plan_msg())
        assert not result.success
        assert 'not ready after ready_timeout = 0.5 s' in result.message, result.message
        assert '"robot_info" from the robot' in result.message, result.message
        assert_nothing_sent(graph, robot)
    finally:
        graph.set_params(ready_timeout=30.0)
        graph.remove_robot(robot)


def test_no_robot_aborts_after_the_timeout_and_busy_rejects(graph):
    graph.set_params(ready_timeout=0.5)
    try:
        start = time.monotonic()
        first = graph.send(graph.plan_msg())
        assert first.accepted
        second = graph.send(graph.plan_msg())
        assert not second.accepted, 'a second goal must be rejected while busy'
        assert 'in progress' in graph.tracker.stats()['last_rejected_goal']
        result = wait(first.get_result_async(), 'result').result
        assert not result.success
        assert 'not ready after ready_timeout = 0.5 s' in result.message, result.message
        assert 'a matched subscription of "cmd"' in result.message, result.message
        assert time.monotonic() - start < 4.0  # aborts, never hangs
        assert len(result.executed_beliefs) == 0
        assert len(result.planned_traces) == graph.problem.horizon + 1
    finally:
        graph.set_params(ready_timeout=30.0)


def test_mute_robot_aborts_after_the_measurement_timeout(graph, robot):
    robot.mute = True
    graph.set_params(measurement_timeout=0.5)
    try:
        result = graph.execute(graph.plan_msg())
        assert not result.success
        assert result.message == 'no valid measurement for step 1 within 0.5 s (0 rejected)'
        assert len(result.executed_beliefs) == 1  # the prior only
        assert graph.tracker.stats()['timeouts'] >= 1
    finally:
        graph.set_params(measurement_timeout=TIMEOUT)


def test_a_step_beyond_its_time_budget_aborts_and_the_next_goal_runs(graph, robot,
                                                                    monkeypatch):
    """Issue 19: a step that takes too long fails the execution instead of blocking it.

    The update of step 2 blocks (until the test releases it, after the result); with
    ``step_time_budget`` 0.3 s the execution aborts naming the step within the budget (plus
    the 50 ms wake-ups), the goal's result comes back, and the next goal runs normally.
    """
    from og_planner.tracker.replanning import execution_loop

    release = threading.Event()

    def slow_loop(*args, **kwargs):
        loop, monitor = execution_loop(*args, **kwargs)
        update = loop.update

        def slow_update(u, z=None, rows=None):
            if loop.loop.step == 2:
                release.wait(WAIT)
            return update(u, z, rows)
        loop.update = slow_update
        return loop, monitor

    # (The node calls the name it imported: patched where it is used.)
    monkeypatch.setattr('og_planner.tracker.node.execution_loop', slow_loop)
    graph.set_params(step_time_budget=0.3)
    try:
        feedback = []
        handle = graph.send(graph.plan_msg(), feedback=feedback.append)
        assert handle.accepted
        result_future = handle.get_result_async()
        wait_until(lambda: len(feedback) >= 2, WAIT, what='two steps executed')
        start = time.monotonic()
        wrapped = wait(result_future, 'the result of the execution over its budget')
        elapsed = time.monotonic() - start
        result = wrapped.result
        assert not result.success
        assert result.message.startswith('step 2: the filter update took more than 0.3 s '
                                         '(step_time_budget)'), result.message
        assert len(result.executed_beliefs) == 3  # the prior, steps 1 and 2
        assert elapsed < 0.3 + 2.0, elapsed  # the budget, not the 30 s the update blocks
    finally:
        release.set()
        monkeypatch.undo()
        graph.set_params(step_time_budget=5.0)
    result = graph.execute(graph.plan_msg())
    assert result.success, result.message


def test_cancel_while_waiting(graph, robot):
    robot.mute = True
    graph.set_params(measurement_timeout=8.0)
    try:
        handle = graph.send(graph.plan_msg())
        assert handle.accepted
        deadline = time.monotonic() + WAIT
        while robot.commands.count(0) < 2:  # sent and retransmitted: waiting for step 1
            assert time.monotonic() < deadline, 'no command retransmitted'
            time.sleep(0.01)
        wait(handle.cancel_goal_async(), 'cancel response')
        start = time.monotonic()
        wrapped = wait(handle.get_result_async(), 'result')
        assert time.monotonic() - start < 5.0  # well before the 8 s timeout
        assert not wrapped.result.success and 'canceled' in wrapped.result.message
        assert robot.commands.count(0) > 1  # the command was retransmitted
    finally:
        graph.set_params(measurement_timeout=TIMEOUT)


@pytest.mark.parametrize('name, value, fragment', [
    ('lqr_control_weight', [0.0], 'positive definite'),
    ('lqr_state_weight', [1.0, float('nan')], 'finite'),
    ('lqr_state_weight', 'I', 'list of numbers'),
    ('frame_id', '', 'non-empty'),
    ('filter', 'ukf', "filter = 'ukf': unknown filter"),
    ('filter', 'AUTO', "filter = 'AUTO'"),
    ('replan_mode', 'sometimes', "replan_mode = 'sometimes': must be one of none, every"),
    ('replan_mode', True, 'replan_mode = True: must be one of none, every, deviation'),
    ('replan_mode', 0, 'replan_mode = 0: must be one of none'),  # only False is deprecated
    ('replan_nis_probability', 1.0, 'replan_nis_probability = 1.0: must be in (0, 1)'),
    ('replan_on_failure', 'retry', "replan_on_failure = 'retry': must be one of continue"),
    ('on_inconsistent', 'warn', "on_inconsistent = 'warn': must be one of abort, fail"),
    ('goal_confidence', 0.0, 'goal_confidence'),
    ('nis_band', 'lower', "nis_band = 'lower'"),
])
def test_bad_parameters_are_refused(graph, name, value, fragment):
    before = graph.tracker.get_parameter(name).value
    refused = graph.tracker._params.refusals.count('parameters')
    result = graph.tracker.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and fragment in result.reason, result.reason
    assert graph.tracker.get_parameter(name).value == before
    # ... and reported in /diagnostics: the count and the bounded reason.
    from og_planner.tracker.diagnostics import diagnostic_status
    status = diagnostic_status('t', graph.tracker._stats, 0, None,
                               graph.tracker._params.refusals.values())
    values = {kv.key: kv.value for kv in status.values}
    assert int(values['refused parameters']) == refused + 1
    assert values['last refusal'].startswith('parameters: ') and name in values['last refusal']


@pytest.mark.parametrize('name, value', [
    ('replan_period', 0), ('replan_nis_window', -1), ('replan_timeout', 0.001),
    ('replan_max_iterations', 100001), ('replan_time_limit', -1.0), ('gate_wait', 61.0),
    ('consistency_window', 0), ('max_gated_fraction', 1.5), ('replan_timeout', 1e5),
    # Issue 19: the values that wedged the tracker, and other degenerate ones.
    ('iekf_max_iterations', 4611686018427387904), ('iekf_max_iterations', 1000000),
    ('iekf_max_iterations', 1001), ('iekf_max_iterations', 0), ('iekf_max_iterations', -3),
    ('iekf_tolerance', 5e-324), ('iekf_tolerance', 1e-20), ('iekf_tolerance', 0.0),
    ('iekf_tolerance', float('nan')), ('iekf_tolerance', float('inf')),
    ('max_range', 5e-324), ('max_range', -2.0), ('replan_sigma_bound', 5e-324),
    ('replan_sigma_bound', 0.0), ('replan_sigma_bound', float('nan')),
    # Issue 17: every number has its descriptor range (the time parameters, the open ones).
    ('measurement_timeout', -1.0), ('measurement_timeout', 1e9), ('ready_timeout', 0.0),
    ('retransmit_period', 0), ('retransmit_period', 1e-9), ('diagnostics_period', 1e-6),
    ('diagnostics_period', float('inf')), ('gate_probability', 1.5),
    ('step_time_budget', 0.001), ('step_time_budget', 1e5), ('step_time_budget', float('nan')),
    ('consistency_probability', -0.5), ('goal_confidence', 2.0),
])
def test_parameters_outside_their_descriptor_range_are_refused(graph, name, value):
    """Rclpy refuses a value outside the descriptor's range, naming the parameter."""
    before = graph.tracker.get_parameter(name).value
    result = graph.tracker.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and name in result.reason, result.reason
    assert 'out of range' in result.reason
    assert graph.tracker.get_parameter(name).value == before
    descriptor = graph.tracker.describe_parameter(name)
    ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
    assert len(ranges) == 1


def test_replan_policy_of_the_parameters_is_the_core_policy(graph):
    from og_planner.core.execution.replan_policy import ReplanPolicy
    from og_planner.tracker.parameters import DEFAULTS, replan_policy
    values = dict(DEFAULTS, replan_mode='deviation', replan_nis_window=4,
                  replan_sigma_bound=2.5)
    assert replan_policy(values) == ReplanPolicy(mode='deviation', period=10, nis_window=4,
                                                 nis_probability=0.99, sigma_bound=2.5,
                                                 on_failure='continue')
    with pytest.raises(Exception, match='replan_nis_window'):
        replan_policy(dict(values, replan_nis_window=0))


def test_filter_parameter_of_the_wrong_type_is_refused(graph):
    for name, value in (('filter', 3), ('iekf_max_iterations', 2.5)):
        before = graph.tracker.get_parameter(name).value
        result = graph.tracker.set_parameters([Parameter(name, value=value)])[0]
        # (Refused by rclpy's type check, in its own words, before the node's validators.)
        assert not result.successful and 'type' in result.reason, result.reason
        assert graph.tracker.get_parameter(name).value == before


@pytest.mark.parametrize('setting, plan_filter, ran', [
    ('iekf', '', 'iekf'), ('slr', 'ekf', 'slr'), ('auto', 'slr', 'slr'), ('auto', '', 'ekf'),
    ('ekf', 'slr', 'ekf')])
def test_filter_parameter_picks_the_core_filter(graph, robot, setting, plan_filter, ran):
    """Issue 11: the tracker runs the core's filter that its ``filter`` parameter picks.

    ``filter``: the parameter, or for ``auto`` the one the plan names (the EKF when it names
    none); with the robot's noise off its estimates equal the core's zero-noise closed loop
    with that filter (1e-9), and the result and /diagnostics name it.
    """
    from og_planner.core.evaluation.monte_carlo import simulate_run

    plan_msg = graph.plan_msg()
    plan_msg.filter = plan_filter
    graph.set_params(filter=setting, iekf_max_iterations=7, iekf_tolerance=1e-12)
    try:
        result = graph.execute(plan_msg)
    finally:
        graph.set_params(filter='auto', iekf_max_iterations=20, iekf_tolerance=1e-10)
    assert result.success, result.message
    assert result.filter == ran and f'with the {ran} filter' in result.message, result.message
    options = (7, 1e-12) if ran == 'iekf' else ()
    core = simulate_run(graph.problem, graph.plan.states, graph.plan.controls,
                        graph.plan.evolution.P_post,
                        ExecutionSettings(filter=check_filter(ran, *options)),
                        simulate_noise=False)
    means = np.array([b.mean for b in result.executed_beliefs])
    covs = np.array([np.reshape(b.covariance, (2, 2)) for b in result.executed_beliefs])
    np.testing.assert_allclose(means, core.estimates, rtol=0, atol=1e-9)
    np.testing.assert_allclose(covs, core.covariances, rtol=0, atol=1e-9)
    if ran == 'slr':  # the filters differ on this plan (else the check proves nothing;
        # with the noise off the IEKF equals the EKF here: tests/test_graph_cross_process.py
        # checks it from a true state off the plan)
        ekf = simulate_run(graph.problem, graph.plan.states, graph.plan.controls,
                           graph.plan.evolution.P_post, simulate_noise=False)
        assert np.max(np.abs(ekf.covariances - core.covariances)) > 1e-6
    assert graph.tracker.stats()['filter'] == ran

    def reported():
        values = [{kv.key: kv.value for kv in st.values} for a in graph.diagnostics
                  for st in a.status]
        return values and values[-1].get('filter') == ran
    wait_until(reported, WAIT, what=f'/diagnostics "filter" = {ran}')


def test_goal_naming_an_unknown_filter_is_rejected(graph):
    plan_msg = graph.plan_msg()
    plan_msg.filter = 'ukf'
    assert_rejected(graph, plan_msg, "trajectory.filter = 'ukf'")


def test_integer_parameters_are_accepted(graph):
    graph.set_params(lqr_state_weight=[1, 0, 0, 2], measurement_timeout=4)
    assert graph.tracker.get_parameter('measurement_timeout').value == 4.0
    graph.set_params(lqr_state_weight=[1.0], measurement_timeout=TIMEOUT)


def test_estimate_covariance_layout():
    """Check the x, y block and, for a heading state, the yaw row/column of the 6 x 6.

    The axes not estimated get the large UNESTIMATED_VARIANCE (unknown), not 0.
    """
    from og_planner.ros.conversions import UNESTIMATED_VARIANCE, pose_with_covariance_to_msg
    assert UNESTIMATED_VARIANCE >= 1e6
    P = np.array([[0.4, 0.1, 0.02], [0.1, 0.3, -0.01], [0.02, -0.01, 0.05]])
    msg = pose_with_covariance_to_msg(np.array([1.0, 2.0, np.pi / 2]), P, yaw_index=2)
    cov = np.reshape(msg.pose.covariance, (6, 6))
    idx = [0, 1, 5]
    np.testing.assert_array_equal(cov[np.ix_(idx, idx)], P)
    unestimated = np.diag([0.0, 0.0, 1.0, 1.0, 1.0, 0.0]) * UNESTIMATED_VARIANCE
    expected = unestimated.copy()
    expected[np.ix_(idx, idx)] = P
    np.testing.assert_array_equal(cov, expected)  # z, roll, pitch: unknown, no cross terms
    assert msg.pose.pose.orientation.z == pytest.approx(np.sqrt(0.5))
    assert msg.pose.pose.orientation.w == pytest.approx(np.sqrt(0.5))
    assert msg.header.frame_id == 'map'
    msg = pose_with_covariance_to_msg(np.array([1.0, 2.0]), P[:2, :2])
    cov = np.reshape(msg.pose.covariance, (6, 6))
    expected = np.diag([0.0, 0.0, 1.0, 1.0, 1.0, 1.0]) * UNESTIMATED_VARIANCE
    expected[:2, :2] = P[:2, :2]
    np.testing.assert_array_equal(cov, expected)  # yaw not estimated either
    assert msg.pose.pose.orientation.w == 1.0


# -- issue 12: plausibility, step mismatches, replanning, verdict, execution events ----------

def _fake(measurement, **changes):
    return replace(measurement, **changes)


def test_impossible_values_and_wrong_steps_are_rejected_and_counted_by_kind(graph, robot):
    """Range² of -5 and of a future step come first at every step: all rejected, counted.

    On main a value of -5 was accepted (and wrong step numbers were not counted).
    """
    K = graph.problem.horizon
    before = dict(graph.tracker.stats()['rejected_by_kind'])
    robot.inject = lambda m: [_fake(m, values=np.full(len(m.values), -5.0)),
                              _fake(m, step=m.step + 3)]
    robot.after_nan = lambda step: wait_until(
        lambda: sum(graph.tracker.stats()['rejected_by_kind'].values())
        - sum(before.values()) >= 2 * step, WAIT, what=f'the fakes of step {step} counted')
    result = graph.execute(graph.plan_msg())
    assert result.success, result.message
    planned = np.trace(graph.plan.evolution.P_post, axis1=1, axis2=2)
    np.testing.assert_allclose(result.executed_traces, planned, rtol=0, atol=1e-9)
    kinds = graph.tracker.stats()['rejected_by_kind']
    assert kinds.get('negative range_squared', 0) - before.get('negative range_squared', 0) == K
    assert kinds.get('future step', 0) - before.get('future step', 0) == K
    assert result.rejected_measurements == 2 * K and result.gated_steps == 0
    from og_planner.tracker.diagnostics import diagnostic_status
    values = {kv.key: kv.value for kv in diagnostic_status('t', graph.tracker._stats, 0,
                                                           None).values}
    assert int(values['rejected: negative range_squared']) == K
    assert int(values['rejected: future step']) == K


def test_gated_measurement_first_is_superseded_by_the_robots(graph, robot):
    """A plausible but gated value (range² 1e3) first: the robot's value is taken."""
    robot.inject = lambda m: [_fake(m, values=np.full(len(m.values), 1e3))]
    robot.after_nan = lambda step: wait_until(
        lambda: graph.tracker._link._run is not None
        and graph.tracker._link._run.held is not None, WAIT, what='the gated value held')
    result = graph.execute(graph.plan_msg())
    assert result.success, result.message
    np.testing.assert_allclose([b.mean for b in result.executed_beliefs], graph.plan.states,
                               atol=1e-9)
    assert graph.tracker.stats()['run_rejected_by_kind'].get('gated') == graph.problem.horizon


class _Events:
    def __init__(self, graph):
        from og_interfaces_msgs.msg import ExecutionEvent
        from og_planner.tracker.node import EVENT_QOS
        self.items = []
        self.sub = graph.client_node.create_subscription(ExecutionEvent, 'execution_events',
                                                         self.items.append, EVENT_QOS)
        wait_until(lambda: graph.tracker._event_pub.get_subscription_count() >= 1, WAIT,
                   what='execution_events matched')

    def of(self, execution_id, final):
        wait_until(lambda: any(e.execution_id == execution_id and e.event == final
                               for e in self.items), WAIT, what=f'event {final}')
        return [e for e in self.items if e.execution_id == execution_id]


def _run(graph, plan_msg):
    feedback = []
    handle = graph.send(plan_msg, lambda fb: feedback.append(fb.feedback))
    assert handle.accepted
    wrapped = wait(handle.get_result_async(), 'result')
    return bytes(handle.goal_id.uuid).hex(), wrapped, feedback


def test_execution_events_and_identity(graph, robot):
    events = _Events(graph)
    msg = graph.plan_msg()
    msg.plan_id = 'plan-abc'
    execution_id, wrapped, _fb = _run(graph, msg)
    result = wrapped.result
    assert result.success and result.execution_id == execution_id
    assert len(execution_id) == 32 and int(execution_id, 16) >= 0
    assert (result.plan_id, result.revision, result.replans) == ('plan-abc', 0, 0)
    mine = events.of(execution_id, 'succeeded')
    assert [(e.event, e.step, e.plan_id, e.revision) for e in mine] == [
        ('started', 0, 'plan-abc', 0), ('succeeded', graph.problem.horizon, 'plan-abc', 0)]
    # The NEES against the robot's ground_truth_state (published before each measurement):
    # zero for the noise-free robot started at the plan's prior mean.
    stats = graph.tracker.stats()
    assert stats['run_nees_count'] >= 1 and stats['run_nees_sum'] <= 1e-12, stats


@pytest.mark.parametrize('mode, status', [('fail', 'SUCCEEDED'), ('abort', 'ABORTED')])
def test_final_estimate_outside_the_goal_ball_is_not_a_success(graph, robot, mode, status):
    """The plan's goal moved away: the verdict fails; abort or success = false per parameter."""
    from action_msgs.msg import GoalStatus
    events = _Events(graph)
    msg = graph.plan_msg()
    msg.problem.goal = [-1.0, 4.5]  # 2.25 m beyond the plan's end
    graph.set_params(on_inconsistent=mode)
    try:
        execution_id, wrapped, _fb = _run(graph, msg)
    finally:
        graph.set_params(on_inconsistent='abort')
    result = wrapped.result
    assert wrapped.status == getattr(GoalStatus, f'STATUS_{status}')
    assert not result.success and len(result.executed_beliefs) == graph.problem.horizon + 1
    assert any('goal ball' in r for r in result.verdict_reasons), result.verdict_reasons
    assert 'goal ball' in result.message
    assert events.of(execution_id, 'failed')[-1].event == 'failed'


def test_replan_without_a_planner_continues_or_aborts_within_the_timeout(graph, robot):
    """No planner on the graph: each replan fails after replan_timeout and is reported."""
    events = _Events(graph)
    graph.set_params(replan_mode='every', replan_period=2, replan_timeout=0.3)
    try:
        start = time.monotonic()
        execution_id, wrapped, feedback = _run(graph, graph.plan_msg())
        elapsed = time.monotonic() - start
        result = wrapped.result
        assert result.success, result.message  # continued on the old plan (zero noise)
        assert (result.revision, result.replans, result.replan_failures) == (0, 0, 2)
        np.testing.assert_allclose([b.mean for b in result.executed_beliefs],
                                   graph.plan.states, atol=1e-9)
        # rclpy drops feedback that arrives after the result (ActionClient removes the
        # goal's feedback callback then): the events are the complete record, the
        # feedback that arrived must agree with them.
        mine = events.of(execution_id, 'succeeded')
        failed = [e for e in mine if e.event == 'replan_failed']
        assert [e.step for e in failed] == [2, 4]
        assert all('not available' in e.message and 'continuing on revision 0'
                   in e.message for e in failed), failed[0].message
        assert all((f.step, f.event) in ((2, 'replan_failed'), (4, 'replan_failed'))
                   for f in feedback if f.event), [(f.step, f.event) for f in feedback]
        assert [e.event for e in mine] == ['started', 'replan_failed', 'replan_failed',
                                           'succeeded']
        assert elapsed < 2 * 0.3 + WAIT
        graph.set_params(replan_on_failure='abort')
        execution_id, wrapped, _fb = _run(graph, graph.plan_msg())
        result = wrapped.result
        assert not result.success and 'replan at step 2 failed' in result.message
        assert 'replan_timeout = 0.3 s' in result.message
        assert len(result.executed_beliefs) == 3 and result.replan_failures == 1
        assert [e.event for e in events.of(execution_id, 'aborted')] == [
            'started', 'replan_failed', 'aborted']
    finally:
        graph.set_params(replan_mode='none', replan_on_failure='continue', replan_timeout=5.0)


def test_replan_with_a_planner_that_does_not_answer(graph, robot):
    """A plan service that never answers: the replan fails after replan_timeout."""
    from og_interfaces_msgs.srv import Plan
    release = threading.Event()

    def hang(request, response):
        release.wait(timeout=WAIT)
        response.success = False
        return response
    node = Node('hung_planner', context=graph.context)
    node.create_service(Plan, 'plan', hang)
    executor = SingleThreadedExecutor(context=graph.context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    events = _Events(graph)
    graph.set_params(replan_mode='every', replan_period=3, replan_timeout=0.5)
    try:
        wait_until(lambda: graph.tracker._plan_client.service_is_ready(), WAIT,
                   what='the hung plan service')
        execution_id, wrapped, feedback = _run(graph, graph.plan_msg())
        result = wrapped.result
        # Step 3 only: at step 6 one step is left (the policy's min_remaining is 2).
        assert result.success and result.replan_failures == 1 and result.revision == 0
        failed = [e for e in events.of(execution_id, 'succeeded')
                  if e.event == 'replan_failed']  # (late feedback may be dropped: events)
        assert [e.step for e in failed] == [3], failed
        assert 'did not answer the replan within replan_timeout = 0.5 s' in failed[0].message
        assert all((f.step, f.event) == (3, 'replan_failed') for f in feedback if f.event)
    finally:
        release.set()
        graph.set_params(replan_mode='none', replan_timeout=5.0)
        executor.shutdown(timeout_sec=2.0)
        thread.join(timeout=2.0)
        node.destroy_node()


def test_replan_mode_none(graph):
    """``none`` is the mode without replanning: the policy's, set without a warning."""
    from og_planner.tracker.parameters import DEFAULTS, current_replan_mode, replan_policy
    assert DEFAULTS['replan_mode'] == 'none'
    graph.set_params(replan_mode='every')
    graph.set_params(replan_mode='none')
    assert graph.tracker.get_parameter('replan_mode').value == 'none'
    assert replan_policy(dict(DEFAULTS, replan_mode='none')).mode == 'none'
    warnings = []
    param = Parameter('replan_mode', value='none')
    assert current_replan_mode([param], warnings.append) == [param] and not warnings


@pytest.mark.parametrize('old', ['off', False])
def test_replan_mode_off_is_the_deprecated_none(graph, old):
    """``off`` is still taken, as ``none``, with a deprecation warning.

    So is the False that YAML 1.1 makes of it (``ros2 param set /tracker replan_mode off``).
    """
    from og_planner.tracker.parameters import DEFAULTS, current_replan_mode, replan_policy
    graph.set_params(replan_mode='every')
    graph.set_params(replan_mode=old)
    param = graph.tracker.get_parameter('replan_mode')
    assert (param.value, param.type_) == ('none', Parameter.Type.STRING)
    assert replan_policy(dict(DEFAULTS, replan_mode=old)).mode == 'none'
    warnings = []
    (new,) = current_replan_mode([Parameter('replan_mode', value=old)], warnings.append)
    assert (new.value, new.type_) == ('none', Parameter.Type.STRING)
    assert len(warnings) == 1 and 'replan_mode' in warnings[0]
    assert 'deprecated' in warnings[0] and "'none'" in warnings[0]


def test_replan_mode_off_at_start_up_is_none(graph):
    """``-p replan_mode:=off`` (a start-up False) starts a tracker replanning ``none``."""
    tracker = TrackerNode(context=graph.context, namespace='startup_test',
                          parameter_overrides=[Parameter('replan_mode', Parameter.Type.BOOL,
                                                         False)])
    try:
        param = tracker.get_parameter('replan_mode')
        assert (param.value, param.type_) == ('none', Parameter.Type.STRING)
    finally:
        tracker.destroy_node()


def test_replans_that_succeed_and_fail_are_both_reported(graph):
    """A successful and a failed replan in one node's life: logged at their severities.

    (rclpy refuses a log call site whose severity changes between calls: an execution with
    both kinds of replan ended in an internal error so.)
    """
    from og_planner.core.execution.record import ExecutionRecord
    from og_planner.core.execution.replanning import ReplanEvent
    record = ExecutionRecord(execution_id='ab' * 16, plan_id='p', revision=1)
    events = [ReplanEvent(2, 1, 'every 2 steps', True, '', 0.01),
              ReplanEvent(4, 2, 'every 2 steps', False, 'no answer', 0.02),
              ReplanEvent(6, 2, 'every 2 steps', True, '', 0.01)]
    said = [graph.tracker._report_replan(record, ev, aborting=False) for ev in events]
    assert [event for event, _message in said] == ['replanned', 'replan_failed', 'replanned']
    assert 'failed: no answer; continuing on revision 1' in said[1][1]


def test_lockstep_outputs_odometry_filtered_and_map_to_odom_while_idle(graph, robot):
    """Issue 17: odometry/filtered and TF map -> odom at publish_rate, also in lockstep.

    After a lockstep execution the tracker publishes the last executed belief at ~30 Hz
    while idle: frame ``map``, child ``base_link``, the x, y covariance of the last belief
    (the single integrator: a zero yaw row); ``map -> odom`` = estimate * odometry^-1 is
    the robot's start (its noise-free odometry dead-reckons from the identity at the reset).
    """
    from nav_msgs.msg import Odometry
    from tf2_msgs.msg import TFMessage

    odometry, tf = [], []
    subs = [graph.client_node.create_subscription(
                Odometry, 'odometry/filtered', lambda m: odometry.append(m), 10),
            graph.client_node.create_subscription(TFMessage, '/tf', lambda m: tf.extend(
                t for t in m.transforms if t.child_frame_id == 'odom'), 100)]
    try:
        result = graph.execute(graph.plan_msg())
        assert result.success, result.message
        odometry.clear()
        tf.clear()
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 >= 1.0, 5.0, what='1 s idle')
        n_odom, n_tf = len(odometry), len(tf)
        assert n_odom >= 10 and n_tf >= 10, (n_odom, n_tf)
        last, K = odometry[-1], graph.problem.horizon
        assert last.header.frame_id == 'map' and last.child_frame_id == 'base_link'
        final = result.executed_beliefs[-1]
        assert last.pose.pose.position.x == pytest.approx(final.mean[0], abs=1e-12)
        cov = np.reshape(last.pose.covariance, (6, 6))
        np.testing.assert_allclose(cov[:2, :2], np.reshape(final.covariance, (2, 2)),
                                   atol=1e-12)
        assert np.all(cov[5] == 0.0) and np.all(cov[:, 5] == 0.0)
        assert tf[-1].header.frame_id == 'map'
        start = graph.problem.start_mean
        assert tf[-1].transform.translation.x == pytest.approx(start[0], abs=1e-9)
        assert tf[-1].transform.translation.y == pytest.approx(start[1], abs=1e-9)
        assert final.step == K
    finally:
        for sub in subs:
            graph.client_node.destroy_subscription(sub)


def test_timed_parameters_are_validated(graph):
    """The timed-mode parameters: choices and ranges are refused with a reason."""
    for name, value in (('execution_mode', 'sometimes'), ('motion_input', 'imu'),
                        ('control_rate', 0.0), ('history_length', -1.0),
                        ('frame_prefix', 'a b')):
        results = graph.tracker.set_parameters([Parameter(name, value=value)])
        assert not results[0].successful and name in results[0].reason, results[0].reason
    graph.set_params(execution_mode='lockstep', control_rate=10.0, history_length=2.0)
    graph.set_params(execution_mode='auto', control_rate=20.0, history_length=1.0)
