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
from og_interfaces_msgs.msg import ControlCommand, RangeMeasurement  # noqa: E402
from og_interfaces_msgs.srv import ResetRobot  # noqa: E402

from og_planner.conversions import measurement_to_msg, trajectory_to_msg  # noqa: E402
from og_planner.core.optimizer import evaluate  # noqa: E402
from og_planner.core.scenarios import load_scenario  # noqa: E402
from og_planner.executors import PacedMultiThreadedExecutor  # noqa: E402
from og_planner.processes import allocate_domain_id  # noqa: E402
from og_planner.tracker_node import TrackerNode  # noqa: E402

WAIT = 10.0  # bound on every wait [s]
# The tracker's measurement timeout in these tests: generous, since a node sharing this
# process's executors can see measurement delivery held up for seconds under load.
TIMEOUT = 4.0


class FakeRobot(Node):
    """Noise-free robot: ``x_{t+1} = f(x_t, u_t)``, measurements ``h(x_{t+1})``.

    Publishes the values in reversed landmark order (the tracker must reorder them);
    ``nan_first`` sends a NaN copy before every valid measurement; ``mute`` answers nothing.
    """

    def __init__(self, problem, context, name: str = 'fake_robot', with_service: bool = True):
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
        self.executor = PacedMultiThreadedExecutor(num_threads=4, context=self.context)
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
        while (robot.pub.get_subscription_count() < 1 or robot.sub.get_publisher_count() < 1
               or self.tracker.count_subscribers('cmd') < 1
               or self.tracker.count_publishers('range') < 1):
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


def test_malformed_goal_is_aborted_with_the_field(graph):
    msg = graph.plan_msg()
    msg.controls = list(msg.controls)[:-1]
    result = graph.execute(msg)
    assert not result.success
    assert 'trajectory.controls' in result.message, result.message
    msg = graph.plan_msg()
    msg.beliefs[0].covariance = [1.0, 0.0, 0.0, float('nan')]
    result = graph.execute(msg)
    assert not result.success and 'beliefs[0].covariance' in result.message, result.message
    msg = graph.plan_msg()
    msg.problem.observation_model = 'sonar'
    result = graph.execute(msg)
    assert not result.success and 'observation_model' in result.message, result.message


def test_no_robot_aborts_after_the_timeout_and_busy_rejects(graph):
    graph.set_params(reset_robot_on_execute=True, measurement_timeout=0.5)
    try:
        start = time.monotonic()
        result = graph.execute(graph.plan_msg())
        assert not result.success
        assert 'reset_robot service not available within 0.5 s' in result.message
        assert time.monotonic() - start < 4.0  # aborts, never hangs

        graph.set_params(reset_robot_on_execute=False)
        first = graph.send(graph.plan_msg())
        assert first.accepted
        second = graph.send(graph.plan_msg())
        assert not second.accepted, 'a second goal must be rejected while busy'
        result = wait(first.get_result_async(), 'result').result
        assert not result.success
        assert result.message == 'no valid measurement for step 1 within 0.5 s (0 rejected)'
        assert len(result.executed_beliefs) == 1  # the prior only
        assert len(result.planned_traces) == graph.problem.horizon + 1
        assert graph.tracker.stats()['timeouts'] >= 1
    finally:
        graph.set_params(reset_robot_on_execute=True, measurement_timeout=TIMEOUT)


def test_cancel_while_waiting(graph, robot):
    robot.mute = True
    graph.set_params(measurement_timeout=8.0)
    try:
        handle = graph.send(graph.plan_msg())
        assert handle.accepted
        time.sleep(0.3)
        wait(handle.cancel_goal_async(), 'cancel response')
        start = time.monotonic()
        wrapped = wait(handle.get_result_async(), 'result')
        assert time.monotonic() - start < 5.0  # well before the 8 s timeout
        assert not wrapped.result.success and 'canceled' in wrapped.result.message
        assert robot.commands.count(0) > 1  # the command was retransmitted
    finally:
        graph.set_params(measurement_timeout=TIMEOUT)


@pytest.mark.parametrize('name, value, fragment', [
    ('measurement_timeout', -1.0, 'must be > 0'),
    ('retransmit_period', 0, 'must be > 0'),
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
