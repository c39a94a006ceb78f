"""In-process tests of the tracker node (``og_planner.tracker_node``).

One rclpy context on a leased ``ROS_DOMAIN_ID`` (discovery on localhost only) holds the
tracker, a small fake robot (a deterministic, noise-free echo of the core models that
follows the lockstep protocol of docs/ARCHITECTURE.md) and an action client, all spun by a
multi-threaded executor in a background thread. Every wait is bounded.
"""
from __future__ import annotations

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)

import threading  # noqa: E402
import time  # noqa: E402
from typing import List, Optional  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseWithCovarianceStamped  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402

from og_interfaces_msgs.action import Execute  # noqa: E402
from og_interfaces_msgs.msg import (ControlCommand, Landmark, RangeMeasurement,  # noqa: E402
                                    RobotInfo)
from og_interfaces_msgs.srv import ResetRobot  # noqa: E402

from og_planner.conversions import measurement_to_msg, trajectory_to_msg  # noqa: E402
from og_planner.core.optimizer import evaluate  # noqa: E402
from og_planner.core.scenarios import load_scenario  # noqa: E402
from og_planner.executors import multi_threaded_executor  # noqa: E402
from og_planner.processes import allocate_domain_id  # noqa: E402
from og_planner.tracker_node import ROBOT_INFO_QOS, TrackerNode  # noqa: E402

WAIT = 30.0  # bound on every wait [s] (generous: the machine may be loaded)
# The tracker's measurement timeout in these tests: generous, since a node sharing this
# process's executors can see measurement delivery held up for seconds under load.
TIMEOUT = 10.0


class FakeRobot(Node):
    _revisions = 0

    """Noise-free robot: ``x_{t+1} = f(x_t, u_t)``, measurements ``h(x_{t+1})``.

    Publishes the values in reversed landmark order (the tracker must reorder them);
    ``nan_first`` sends a NaN copy before every valid measurement; ``mute`` answers nothing.
    Announces itself on ``robot_info`` (latched) like sim_robot, unless ``with_info`` is
    false; ``info`` overrides fields of that message.
    """

    def __init__(self, problem, context, name: str = 'fake_robot', with_service: bool = True,
                 with_info: bool = True, info: Optional[dict] = None):
        super().__init__(name, context=context)
        self.problem = problem
        self.motion, self.obs = problem.motion(), problem.observation()
        self.state = problem.start_mean.copy()
        self.step = 0
        self.last: Optional[RangeMeasurement] = None
        self.nan_first = False
        self.mute = False
        self.commands: List[int] = []
        self.resets = 0
        self.pub = self.create_publisher(RangeMeasurement, 'range', qos_profile_sensor_data)
        self.sub = self.create_subscription(ControlCommand, 'cmd', self._on_cmd, 10)
        if with_service:
            self.srv = self.create_service(ResetRobot, 'reset_robot', self._on_reset)
        self.info_pub = None
        FakeRobot._revisions += 1
        self.revision = FakeRobot._revisions
        self.with_info = with_info
        if with_info:
            self.announce(**(info or {}))

    def announce(self, **fields) -> None:
        """Publish the ready signal (the publisher is created on the first call)."""
        if self.info_pub is None:
            self.info_pub = self.create_publisher(RobotInfo, 'robot_info', ROBOT_INFO_QOS)
        self.info_pub.publish(self.make_info(**fields))

    def make_info(self, **fields) -> RobotInfo:
        msg = RobotInfo(ready=True, mode='lockstep', motion_model=self.problem.motion_model,
                        state_dim=self.motion.n_x, control_dim=self.motion.n_u,
                        observation_model=self.obs.kind, workspace_bound=1e3,
                        revision=self.revision)
        msg.landmarks = [Landmark(id=int(i)) for i in self.obs.landmark_ids]
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    def _on_reset(self, request, response):
        self.state = (np.asarray(request.state, dtype=float) if len(request.state)
                      else self.problem.start_mean.copy())
        self.step, self.last = 0, None
        self.resets += 1
        response.success, response.message = True, 'reset'
        response.state = [float(v) for v in self.state]
        return response

    def _on_cmd(self, msg: ControlCommand) -> None:
        self.commands.append(int(msg.step))
        if self.mute:
            return
        if msg.step == self.step:
            self.state = self.motion.f(self.state, np.asarray(msg.values, dtype=float))
            self.step += 1
            order = list(range(self.obs.n_z))[::-1]
            values = self.obs.h(self.state)[order]
            variances = np.diag(self.obs.R(self.state))[order]
            ids = self.obs.landmark_ids[order]
            self.last = measurement_to_msg(self.step, self.obs.kind, ids, values, variances)
            if self.nan_first:
                bad = measurement_to_msg(self.step, self.obs.kind, ids,
                                         np.full(len(ids), np.nan), variances)
                self.pub.publish(bad)
            self.pub.publish(self.last)
        elif msg.step + 1 == self.step and self.last is not None:
            self.pub.publish(self.last)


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
        self.client = ActionClient(self.client_node, Execute, 'execute')
        self.estimates: List[PoseWithCovarianceStamped] = []
        self.diagnostics: List[DiagnosticArray] = []
        self.client_node.create_subscription(PoseWithCovarianceStamped, 'estimate',
                                             self.estimates.append, 10)
        self.client_node.create_subscription(DiagnosticArray, '/diagnostics',
                                             self.diagnostics.append, 10)
        self.executor = multi_threaded_executor(num_threads=4, context=self.context)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.client_node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.client.wait_for_server(timeout_sec=WAIT), 'execute action server not found'

    def add_robot(self, **kwargs) -> FakeRobot:
        robot = FakeRobot(self.problem, self.context, **kwargs)
        # The robot spins in its own single-threaded executor, as it would in its own
        # process (rclpy's multi-threaded executor can hold up a node sharing it).
        robot.executor_ = SingleThreadedExecutor(context=self.context)
        robot.executor_.add_node(robot)
        robot.thread_ = threading.Thread(target=robot.executor_.spin, daemon=True)
        robot.thread_.start()
        deadline = time.monotonic() + WAIT
        # Matched endpoints (not just graph entries): volatile messages sent before the
        # match are lost.
        def ready():
            info = self.tracker.robot_info()
            return (robot.pub.get_subscription_count() >= 1
                    and robot.sub.get_publisher_count() >= 1
                    and self.tracker.count_subscribers('cmd') >= 1
                    and self.tracker.count_publishers('range') >= 1
                    and (not robot.with_info
                         or (info is not None and info.revision == robot.revision)))
        while not ready():
            assert time.monotonic() < deadline, 'fake robot not discovered'
            time.sleep(0.02)
        return robot

    def remove_robot(self, robot: FakeRobot) -> None:
        robot.executor_.shutdown(timeout_sec=2.0)
        robot.thread_.join(timeout=2.0)
        robot.destroy_node()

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
    deadline = time.monotonic() + timeout
    while not future.done():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        time.sleep(0.01)
    return future.result()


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
    stats = graph.tracker.stats()
    assert stats['succeeded'] >= 1 and not stats['executing']


def test_nan_measurement_rejected_and_counted(graph, robot):
    robot.nan_first = True
    before = graph.tracker.stats()['rejected']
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


def assert_rejected(graph, plan_msg, fragment: str) -> str:
    """The goal is rejected in the goal callback; the reason (in the stats) has ``fragment``."""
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
])
def test_goal_with_bad_values_is_rejected(graph, robot, mutate, fragment):
    msg = graph.plan_msg()
    mutate(msg)
    reason = assert_rejected(graph, msg, fragment)
    assert robot.commands == []  # nothing was sent to the robot
    if '1e308' in fragment or 'bound' in fragment:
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
])
def test_goal_not_matching_the_robot_is_rejected(graph, info, fragment):
    robot = graph.add_robot(info=info)
    try:
        reason = assert_rejected(graph, graph.plan_msg(), fragment)
        assert 'does not match the robot' in reason
        assert robot.commands == [] and robot.resets == 0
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
        assert robot.commands == [] and robot.resets == 0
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
        assert robot.commands == []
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
    ('measurement_timeout', -1.0, 'must be in [0.01, 3600]'),
    ('measurement_timeout', 1e9, 'must be in [0.01, 3600]'),
    ('ready_timeout', 0.0, 'ready_timeout = 0.0: must be in [0.01, 3600]'),
    ('retransmit_period', 0, 'must be in [0.005, 60]'),
    ('retransmit_period', 1e-9, 'retransmit_period = 1e-09: must be in [0.005, 60]'),
    ('diagnostics_period', 1e-6, 'diagnostics_period = 1e-06: must be in [0.01, 3600]'),
    ('diagnostics_period', float('inf'), 'finite'),
    ('gate_probability', 1.5, 'in (0, 1)'),
    ('lqr_control_weight', [0.0], 'positive definite'),
    ('lqr_state_weight', [1.0, float('nan')], 'finite'),
    ('lqr_state_weight', 'I', 'list of numbers'),
    ('frame_id', '', 'non-empty'),
])
def test_bad_parameters_are_refused(graph, name, value, fragment):
    before = graph.tracker.get_parameter(name).value
    result = graph.tracker.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and fragment in result.reason, result.reason
    assert graph.tracker.get_parameter(name).value == before


def test_integer_parameters_are_accepted(graph):
    graph.set_params(lqr_state_weight=[1, 0, 0, 2], measurement_timeout=4)
    assert graph.tracker.get_parameter('measurement_timeout').value == 4.0
    graph.set_params(lqr_state_weight=[1.0], measurement_timeout=TIMEOUT)


def test_estimate_covariance_layout():
    """x, y block, and for a heading state the yaw row/column of the 6 x 6 covariance;
    the axes not estimated get the large UNESTIMATED_VARIANCE (unknown), not 0."""
    from og_planner.conversions import UNESTIMATED_VARIANCE, pose_with_covariance_to_msg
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
