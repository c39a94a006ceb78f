"""In-process tests of the sim_robot node: messages in, messages out.

Each test runs the node and a probe node in an rclpy context on its own leased
``ROS_DOMAIN_ID`` (the ``ros_context`` fixture of the top-level ``conftest.py``), spun by one
executor; every wait is a deadline loop. The probe publishes commands on ``cmd``, receives
``range``, ``ground_truth`` and ``/diagnostics`` and calls ``reset_robot``.
"""
from __future__ import annotations

import time
from typing import Callable, List

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.msg')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from og_interfaces_msgs.msg import ControlCommand, RangeMeasurement
from tf2_msgs.msg import TFMessage
from og_interfaces_msgs.srv import ResetRobot
from og_planner.core.models.scenarios import load_scenario

from sim_robot.sim_robot_node import (CMD_QOS, GROUND_TRUTH_QOS, SimRobotConfigError,
                                      SimRobotNode)

TIMEOUT = 5.0


class Harness:
    """The node under test, a probe node and an executor spinning both."""

    def __init__(self, context, overrides: List[Parameter]) -> None:
        self.robot = SimRobotNode(context=context, parameter_overrides=overrides)
        self.probe = Node('probe', context=context)
        self.ranges: List[RangeMeasurement] = []
        self.poses: List[PoseStamped] = []
        self.diagnostics: List[DiagnosticArray] = []
        self.odoms: List[Odometry] = []
        self.tfs: List[TFMessage] = []
        self.cmd = self.probe.create_publisher(ControlCommand, 'cmd', CMD_QOS)
        self.cmd_vel = None  # created by the first send_twist (a test may use Twist)
        self.probe.create_subscription(Odometry, 'odom', self.odoms.append, GROUND_TRUTH_QOS)
        self.probe.create_subscription(TFMessage, '/tf', self.tfs.append, 100)
        self.probe.create_subscription(RangeMeasurement, 'range', self.ranges.append,
                                       qos_profile_sensor_data)
        self.probe.create_subscription(PoseStamped, 'ground_truth', self.poses.append,
                                       GROUND_TRUTH_QOS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append,
                                       10)
        self.reset_client = self.probe.create_client(ResetRobot, 'reset_robot')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.robot)
        self.executor.add_node(self.probe)
        self.spin_until(lambda: (self.cmd.get_subscription_count() > 0
                                 and self.robot._range_pub.get_subscription_count() > 0
                                 and self.robot._pose_pub.get_subscription_count() > 0),
                        'discovery')

    def spin_until(self, predicate: Callable[[], bool], what: str, timeout: float = TIMEOUT):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.05)

    def send(self, step: int, values) -> None:
        msg = ControlCommand()
        msg.header.stamp = self.probe.get_clock().now().to_msg()
        msg.step = step
        msg.values = [float(v) for v in values]
        self.cmd.publish(msg)

    def send_twist(self, linear_x: float, linear_y: float, angular_z: float = 0.0) -> None:
        if self.cmd_vel is None:
            self.cmd_vel = self.probe.create_publisher(TwistStamped, 'cmd_vel', CMD_QOS)
            self.spin_until(lambda: self.cmd_vel.get_subscription_count() > 0, 'cmd_vel')
        msg = TwistStamped()
        msg.header.stamp = self.probe.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x, msg.twist.linear.y = float(linear_x), float(linear_y)
        msg.twist.angular.z = float(angular_z)
        self.cmd_vel.publish(msg)

    def reset(self, state, seed: int) -> ResetRobot.Response:
        assert self.reset_client.wait_for_service(timeout_sec=TIMEOUT)
        request = ResetRobot.Request(state=[float(v) for v in state], seed=seed)
        future = self.reset_client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done(), 'reset_robot did not answer'
        return future.result()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.probe.destroy_node()
        self.robot.destroy_node()


@pytest.fixture
def harness_factory(ros_context):
    made = []

    def make(**params) -> Harness:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        made.append(Harness(ros_context, overrides))
        return made[-1]

    yield make
    for h in made:
        h.close()


def test_lockstep_protocol(harness_factory):
    h = harness_factory(simulate_noise=False)
    scenario = load_scenario('paper_range_squared')
    obs = scenario.observation()
    x0 = np.asarray(scenario.start_mean)
    np.testing.assert_array_equal(h.robot.simulator.state, x0)

    h.send(0, [0.1, 0.2])
    h.spin_until(lambda: h.ranges and h.poses, 'the measurement of step 1')
    x1 = x0 + [0.1, 0.2]
    m = h.ranges[-1]
    assert m.step == 1 and m.model == 'range_squared' and m.header.frame_id == 'base_link'
    assert list(m.landmark_ids) == [0, 1, 2]
    np.testing.assert_allclose(m.values, obs.h(x1), rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.variances, [scenario.measurement_noise] * 3)
    pose = h.poses[-1]
    assert pose.header.frame_id == 'map' and pose.header.stamp == m.header.stamp
    assert (pose.pose.position.x, pose.pose.position.y) == tuple(x1)
    assert pose.pose.orientation.w == 1.0
    # Lockstep odometry: the command dead-reckoned from the identity, noise-free, same stamp.
    h.spin_until(lambda: any(o.header.stamp == m.header.stamp for o in h.odoms),
                 'the odometry of step 1')
    odom = next(o for o in h.odoms if o.header.stamp == m.header.stamp)
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (0.1, 0.2)
    assert (odom.twist.twist.linear.x, odom.twist.twist.linear.y) == pytest.approx((2.0, 4.0))
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')

    # Retransmission of step 0: the same measurement again, no new step.
    count = len(h.ranges)
    h.send(0, [0.1, 0.2])
    h.spin_until(lambda: len(h.ranges) > count, 'the re-published measurement')
    assert h.ranges[-1] == m and h.robot.simulator.step_index == 1

    # A stale/future step is ignored; malformed commands are rejected and counted.
    h.send(5, [0.1, 0.2])
    h.send(1, [0.1])
    h.send(1, [float('nan'), 0.0])
    c = h.robot.counters
    h.spin_until(lambda: c['commands_received'] == 5, 'the three commands')
    assert c['commands_ignored'] == 1 and c['commands_rejected'] == 2
    assert c['commands_applied'] == 1 and c['commands_retransmitted'] == 1
    assert h.robot.simulator.step_index == 1

    h.send(1, [0.0, -0.1])
    h.spin_until(lambda: h.ranges[-1].step == 2, 'the measurement of step 2')
    np.testing.assert_allclose(h.ranges[-1].values, obs.h(x1 + [0.0, -0.1]), atol=1e-15)

    # /diagnostics reports the counts (1 Hz timer).
    h.spin_until(lambda: any(_diag(d).get('step') == '2' for d in h.diagnostics),
                 'diagnostics of step 2', timeout=2.5)
    diag = next(_diag(d) for d in reversed(h.diagnostics) if _diag(d).get('step') == '2')
    assert diag['mode'] == 'lockstep' and diag['commands_rejected'] == '2'
    assert diag['commands_ignored'] == '1' and diag['singular_steps'] == '0'


def _diag(msg: DiagnosticArray) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}


def test_reset_service(harness_factory):
    h = harness_factory(seed=3)
    first = h.robot.simulator.state
    h.send(0, [0.1, 0.1])
    h.spin_until(lambda: h.ranges, 'a measurement')

    response = h.reset([1.0, 2.0], seed=4)
    assert response.success, response.message
    assert list(response.state) == [1.0, 2.0] and h.robot.simulator.step_index == 0
    h.spin_until(lambda: h.poses and h.poses[-1].pose.position.x == 1.0, 'ground truth of step 0')
    assert h.poses[-1].pose.position.y == 2.0

    # Empty state: a fresh draw; the same seed as at start-up reproduces x_0.
    response = h.reset([], seed=3)
    assert response.success and np.allclose(response.state, first)
    response = h.reset([], seed=-1)
    assert response.success and not np.allclose(response.state, first)

    for state, seed, word in (([1.0], 0, 'state'), ([float('nan'), 0.0], 0, 'state'),
                              ([], -5, 'seed')):
        before = h.robot.simulator.state
        response = h.reset(state, seed)
        assert not response.success and word in response.message, response.message
        np.testing.assert_array_equal(h.robot.simulator.state, before)
    assert h.robot.counters['resets'] == 3


def test_parameters_refused_with_a_reason_and_applied(harness_factory):
    h = harness_factory(simulate_noise=False)
    for name, value in (('rate_hz', -1.0), ('mode', 'fast'), ('process_noise', [1.0, 2.0]),
                        ('landmark_positions', [0.0, 0.0, 1.0]), ('seed', -3)):
        [result] = h.robot.set_parameters([Parameter(name, value=value)])
        assert not result.successful and name in result.reason, (name, result.reason)
        assert h.robot.get_parameter(name).value != value
    [result] = h.robot.set_parameters([Parameter('rate_hz', Parameter.Type.STRING, 'x')])
    assert not result.successful  # rclpy's own type check (the reason names the types)
    [result] = h.robot.set_parameters([Parameter('scenario', value='paper_range')])
    assert not result.successful  # read-only: chosen at start-up
    # An integer for a double is converted; [] means the scenario's value.
    [result] = h.robot.set_parameters([Parameter('rate_hz', value=20)])
    assert result.successful and h.robot.get_parameter('rate_hz').value == 20.0
    [result] = h.robot.set_parameters([Parameter('process_noise', value=[1, 0, 0, 1])])
    assert result.successful and list(h.robot.get_parameter('process_noise').value) == [
        1.0, 0.0, 0.0, 1.0]
    np.testing.assert_array_equal(h.robot.settings.problem.process_noise, np.eye(2))
    [result] = h.robot.set_parameters([Parameter('process_noise', value=[])])
    assert result.successful
    np.testing.assert_array_equal(h.robot.settings.problem.process_noise,
                                  load_scenario('paper_range_squared').process_noise)
    # A valid problem change rebuilds the true system and resets it.
    [result] = h.robot.set_parameters(
        [Parameter('start_mean', Parameter.Type.DOUBLE_ARRAY, [0.5, 0.5])])
    assert result.successful, result.reason
    np.testing.assert_array_equal(h.robot.simulator.state, [0.5, 0.5])


def test_bad_startup_parameter_is_a_clear_error(ros_context):
    with pytest.raises(SimRobotConfigError, match='measurement_noise'):
        SimRobotNode(context=ros_context,
                     parameter_overrides=[Parameter('measurement_noise', value=-2.0)])


def test_timed_mode_and_singular_steps(harness_factory):
    # Noise off, bearing model, robot 0.1 m left of landmark 0 at (0.2, 0), a bearing sample
    # every integration step: at 1 m/s (40 Hz, plan steps of 1/20 s: 0.025 m per step) it
    # lands on the landmark in exactly 4 steps, whatever the timer phase (the bearing of
    # landmark 0 is pi before, undefined on it, 0 beyond).
    h = harness_factory(mode='timed', rate_hz=40.0, control_rate=20.0, bearing_rate=40.0,
                        simulate_noise=False, observation_model='bearing')
    h.send_twist(0.1, 0.0)
    h.spin_until(lambda: h.robot.counters['commands_applied'] == 1, 'the held command')
    assert h.reset([0.1, 0.0], seed=0).success  # back to step 0, the held command cleared
    h.spin_until(lambda: h.robot.driver.step_index >= 2, 'two timed steps (the timer steps)')
    np.testing.assert_array_equal(h.robot.driver.state, [0.1, 0.0])  # zero command
    h.ranges.clear()
    h.spin_until(lambda: h.ranges, 'a timed measurement before the landmark')
    assert list(h.ranges[-1].kinds) == ['bearing'] * 3
    h.send(0, [0.1, 0.0])  # a lockstep command: ignored in timed mode
    h.spin_until(lambda: h.robot.counters['commands_ignored'] == 1, 'the ignored command')
    h.send_twist(1.0, 0.0)
    c = h.robot.counters
    h.spin_until(lambda: c['singular_steps'] == 1 and h.ranges
                 and abs(h.ranges[-1].values[0]) < 1.0,
                 'a step onto the landmark and one beyond')
    steps = [m.step for m in h.ranges]
    missing = set(range(min(steps), max(steps) + 1)) - set(steps)
    assert steps == sorted(steps) and len(missing) == 1, steps
    assert h.robot.diagnostic_status().level == DiagnosticStatus.WARN
    # Back to lockstep: no more steps without commands.
    [result] = h.robot.set_parameters([Parameter('mode', value='lockstep')])
    assert result.successful
    step = h.robot.simulator.step_index
    assert h.robot._step_timer is None  # the step timer is gone
    # The robot's own 1 Hz diagnostics timer as the clock: of three more messages, the last
    # two are periodic ones, >= 1 s apart; a 40 Hz step timer left running (ready all that
    # time, served by the same executor before the next message can arrive) would have
    # stepped. No sleep: a slow machine only makes the wait longer.
    n = len(h.diagnostics)
    h.spin_until(lambda: len(h.diagnostics) >= n + 3, 'three more diagnostics', timeout=30.0)
    assert h.robot.simulator.step_index == step
    assert {kv.key: kv.value for kv in h.diagnostics[-1].status[0].values}['step'] == str(step)


def test_timed_cmd_vel_refusals_timeout_and_odometry(harness_factory):
    """Over the bound / non-finite: refused, counted; the held twist times out; odom + TF."""
    h = harness_factory(mode='timed', simulate_noise=False, cmd_timeout=0.2,
                        frame_prefix='r1/')
    c = h.robot.counters
    h.send_twist(100.0, 0.0)  # u = 5 per plan step > control_bound 0.8
    h.send_twist(float('nan'), 0.0)
    h.spin_until(lambda: c['commands_received'] == 2, 'the two commands')
    assert c['commands_rejected'] == 2 and c['commands_over_bound'] == 1
    assert c['commands_applied'] == 0 and not h.robot.driver.held_control.any()
    values = {kv.key: kv.value for kv in h.robot.diagnostic_status().values}
    assert values['refused commands'] == '2', values
    x0 = h.robot.driver.state
    h.send_twist(0.5, -0.25)
    h.spin_until(lambda: c['command_timeouts'] == 1, 'the timeout of the held twist')
    moved = h.robot.driver.state - x0
    # 0.2 s at (0.5, -0.25) m/s, to within one integration step (0.02 s) each side.
    np.testing.assert_allclose(moved, [0.1, -0.05], atol=0.5 * 0.021 + 1e-12)
    h.odoms.clear()
    h.spin_until(lambda: len(h.odoms) >= 3, 'odometry while idle')
    odom = h.odoms[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('r1/odom', 'r1/base_link')
    assert (odom.twist.twist.linear.x, odom.twist.twist.linear.y) == (0.0, 0.0)
    np.testing.assert_allclose([odom.pose.pose.position.x, odom.pose.pose.position.y], moved,
                               atol=1e-12)  # noise off: the odometry is the true displacement
    h.spin_until(lambda: any(t.transforms[0].header.stamp == odom.header.stamp
                             for t in h.tfs), 'the transform of that odometry')
    tf = next(t for t in h.tfs if t.transforms[0].header.stamp == odom.header.stamp)
    t = tf.transforms[0]
    assert (t.header.frame_id, t.child_frame_id) == ('r1/odom', 'r1/base_link')
    assert t.transform.translation.x == odom.pose.pose.position.x
    assert h.poses[-1].header.frame_id == 'r1/map'


def test_unstamped_cmd_vel_and_lockstep_ignores_cmd_vel(harness_factory, ros_context):
    """cmd_vel_stamped false: geometry_msgs/Twist; in lockstep a cmd_vel is ignored."""
    from geometry_msgs.msg import Twist
    h = harness_factory(mode='timed', simulate_noise=False, cmd_vel_stamped=False,
                        cmd_timeout=10.0)
    pub = h.probe.create_publisher(Twist, 'cmd_vel', CMD_QOS)
    h.spin_until(lambda: pub.get_subscription_count() > 0, 'the Twist subscription')
    msg = Twist()
    msg.linear.x, msg.linear.y = 0.4, -0.2
    pub.publish(msg)
    c = h.robot.counters
    h.spin_until(lambda: c['commands_applied'] == 1, 'the held Twist')
    # u = v * step_duration (1/20 s) per plan step
    np.testing.assert_allclose(h.robot.driver.held_control, [0.02, -0.01], rtol=1e-12)
    [result] = h.robot.set_parameters([Parameter('mode', value='lockstep')])
    assert result.successful
    pub.publish(msg)
    h.spin_until(lambda: c['commands_ignored'] == 1, 'the ignored cmd_vel')
    assert c['commands_applied'] == 1


def test_timed_robot_with_use_sim_time_follows_an_external_clock(harness_factory):
    """use_sim_time: the robot integrates and stamps on /clock (here the probe's)."""
    from rosgraph_msgs.msg import Clock
    from builtin_interfaces.msg import Time as TimeMsg
    h = harness_factory(mode='timed', simulate_noise=False, use_sim_time=True)
    clock = h.probe.create_publisher(Clock, '/clock', 10)
    h.spin_until(lambda: clock.get_subscription_count() > 0, 'the robot on /clock')
    h.odoms.clear()
    h.spin_until(lambda: h.robot.driver.step_index == 0 and not h.odoms, 'no clock: no steps')
    clock.publish(Clock(clock=TimeMsg(sec=100)))
    h.spin_until(lambda: h.robot._epoch_ns == 100 * 10**9, 'the grid anchored on /clock')
    clock.publish(Clock(clock=TimeMsg(sec=101)))
    h.spin_until(lambda: h.robot.driver.step_index == 50, '1 s of simulated time: 50 steps')
    # (50 messages at once: a depth-10 subscriber keeps the last ones.)
    h.spin_until(lambda: h.odoms and h.odoms[-1].header.stamp.sec == 101,
                 'the odometry of the last step')
    stamps = [o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 for o in h.odoms]
    assert all(100.0 <= t <= 101.0 for t in stamps) and stamps == sorted(stamps)
    assert h.odoms[-1].header.stamp.nanosec == 0
    assert h.robot.driver.step_index == 50  # the clock stands still: so does the robot


def test_mode_switches_restart_the_timed_grid(harness_factory):
    """Timed -> lockstep for > 2 s -> timed (with a reseed): no clock jump, steps go on."""
    h = harness_factory(mode='timed', simulate_noise=False)
    h.spin_until(lambda: h.robot.driver.step_index >= 3, 'timed steps')
    [result] = h.robot.set_parameters([Parameter('mode', value='lockstep')])
    assert result.successful
    n = len(h.diagnostics)  # the 1 Hz diagnostics as the clock: > 2 s in lockstep
    h.spin_until(lambda: len(h.diagnostics) >= n + 4, 'four more diagnostics', timeout=30.0)
    result = h.robot.set_parameters_atomically([Parameter('mode', value='timed'),
                                                Parameter('seed', value=5)])
    assert result.successful, result.reason
    h.spin_until(lambda: h.robot.driver.step_index >= 3, 'timed steps again')
    assert h.robot.counters['clock_jumps'] == 0


def test_reset_refuses_states_outside_the_workspace(harness_factory):
    """1e308 used to be accepted (and the robot then published NaN); now refused, unchanged."""
    h = harness_factory(workspace_bound=50.0)
    for state, fragment in (([1e308, 0.0], 'position x = 1e+308'),
                            ([0.0, -51.0], 'position y = -51'),
                            ([float('inf'), 0.0], 'finite')):
        before = h.robot.simulator.state
        resets = h.robot.counters['resets']
        response = h.reset(state, seed=0)
        assert not response.success, response.message
        assert 'state' in response.message and fragment in response.message, response.message
        np.testing.assert_array_equal(h.robot.simulator.state, before)
        assert h.robot.counters['resets'] == resets
    response = h.reset([49.0, -49.0], seed=0)
    assert response.success and list(response.state) == [49.0, -49.0]
    [result] = h.robot.set_parameters([Parameter('workspace_bound', value=float('nan'))])
    assert not result.successful and 'workspace_bound' in result.reason, result.reason
    [result] = h.robot.set_parameters([Parameter('workspace_bound', value=-1.0)])
    assert not result.successful and 'workspace_bound' in result.reason, result.reason
    # The refused resets are in the node's /diagnostics status too (counts, last reason;
    # the two parameter values above are refused by rclpy's descriptor range first).
    values = {kv.key: kv.value for kv in h.robot.diagnostic_status().values}
    assert values['refused resets'] == '3', values
    assert values['last refusal'].startswith('resets: reset refused: state'), values


def test_robot_info_is_latched_and_follows_reconfiguration(harness_factory, ros_context):
    """The ready signal: latched, with the true system; a new revision after a change."""
    from og_interfaces_msgs.msg import RobotInfo
    from sim_robot.sim_robot_node import ROBOT_INFO_QOS

    h = harness_factory(simulate_noise=False)
    # A late joiner (created after the robot published) still gets the latched message.
    infos: List[RobotInfo] = []
    late = Node('late_probe', context=ros_context)
    try:
        late.create_subscription(RobotInfo, 'robot_info', infos.append, ROBOT_INFO_QOS)
        h.executor.add_node(late)
        h.spin_until(lambda: infos, 'the latched robot_info')
        info = infos[-1]
        assert info.ready and info.revision == 0 and info.mode == 'lockstep'
        assert info.motion_model == 'single_integrator' and info.observation_model == \
            'range_squared'
        assert (info.state_dim, info.control_dim) == (2, 2)
        assert [lm.id for lm in info.landmarks] == [0, 1, 2]
        scenario = load_scenario('paper_range_squared')
        np.testing.assert_allclose([[lm.position.x, lm.position.y] for lm in info.landmarks],
                                   scenario.landmarks)
        assert info.workspace_bound == 1e3
        [result] = h.robot.set_parameters([Parameter('observation_model', value='range')])
        assert result.successful, result.reason
        h.spin_until(lambda: infos[-1].revision == 1, 'robot_info after the reconfiguration')
        assert infos[-1].observation_model == 'range' and infos[-1].ready
    finally:
        h.executor.remove_node(late)
        late.destroy_node()


# -- issue 19: commands beyond the control bound, steps beyond the workspace -------------

def _refused_command(h, step, values, counter):
    """Send a command the robot must refuse; return the refusal (nothing applied)."""
    c = h.robot.counters
    before = dict(c)
    state = h.robot.simulator.state
    h.send(step, values)
    h.spin_until(lambda: c['commands_received'] == before['commands_received'] + 1,
                 'the command')
    assert c[counter] == before[counter] + 1
    assert c['commands_rejected'] == before['commands_rejected'] + 1
    assert c['commands_applied'] == before['commands_applied']
    np.testing.assert_array_equal(h.robot.simulator.state, state)
    assert h.robot.simulator.step_index == step
    diag = {kv.key: kv.value for kv in h.robot.diagnostic_status().values}
    assert int(diag['refused commands']) == c['commands_rejected'] and int(diag[counter]) >= 1
    return diag['last refusal']


@pytest.mark.parametrize('values', [[1e300, 0.0], [100.0, 0.0], [0.8, 0.01]])
def test_commands_beyond_the_control_bound_are_refused(harness_factory, values):
    """Issue 19: a 1e300 command left the workspace (ranges NaN); a 100 m step was applied.

    The robot's bound is the scenario's r_u = 0.8 (parameter ``control_bound``); the
    refusal is counted and reported, the state and the step stay, and a command within
    the bound (the tracker's clipped ``r_u`` itself passes the tolerance) is applied next.
    """
    h = harness_factory(simulate_noise=False)
    assert h.robot.get_parameter('control_bound').value == pytest.approx(0.8)
    reason = _refused_command(h, 0, values, 'commands_over_bound')
    assert 'control_bound = 0.8' in reason and 'step 0' in reason
    on_bound = 0.8 * np.array([0.6, 0.8])
    h.send(0, on_bound)
    h.spin_until(lambda: h.ranges and h.ranges[-1].step == 1, 'the measurement of step 1')
    np.testing.assert_allclose(h.robot.simulator.state,
                               np.asarray(load_scenario('paper_range_squared').start_mean)
                               + on_bound, atol=1e-15)
    assert np.all(np.isfinite(h.ranges[-1].values))


def test_control_bound_parameter_and_robot_info(harness_factory):
    """The robot publishes its noises, prior and control bound; control_bound is settable."""
    h = harness_factory(simulate_noise=False, control_bound=2.0)
    scenario = load_scenario('paper_range_squared')
    info = h.robot.robot_info()
    assert info.control_bound == 2.0
    assert info.measurement_noise == scenario.measurement_noise
    assert info.distance_noise_coeff == scenario.distance_coeff
    np.testing.assert_array_equal(info.process_noise, scenario.process_noise.reshape(-1))
    np.testing.assert_array_equal(info.start_mean, scenario.start_mean)
    np.testing.assert_array_equal(info.initial_covariance,
                                  scenario.initial_covariance.reshape(-1))
    h.send(0, [1.5, 0.0])  # within 2.0
    h.spin_until(lambda: h.ranges and h.ranges[-1].step == 1, 'the measurement of step 1')
    [result] = h.robot.set_parameters([Parameter('control_bound', value=1.0)])
    assert result.successful, result.reason
    assert h.robot.robot_info().control_bound == 1.0
    assert h.robot.simulator.step_index == 1  # not a reset parameter
    _refused_command(h, 1, [1.5, 0.0], 'commands_over_bound')
    for bad in (0.0, -1.0, float('nan')):
        [result] = h.robot.set_parameters([Parameter('control_bound', value=bad)])
        assert not result.successful and 'control_bound' in result.reason


def test_steps_leaving_the_workspace_are_refused(harness_factory):
    """A step whose state would leave |x|, |y| <= workspace_bound is refused, nothing moves.

    Noise on (small process noise, so that the step certainly leaves): the refused step
    leaves the state, the step and the generator as they were; the next command applies.
    """
    h = harness_factory(workspace_bound=2.0, seed=4, process_noise=[1e-6, 0.0, 0.0, 1e-6])
    assert h.reset([0.0, 1.9], seed=4).success
    rng = h.robot.simulator.rng.bit_generator.state
    reason = _refused_command(h, 0, [0.0, 0.8], 'steps_outside_workspace')
    assert 'leave the workspace' in reason and 'workspace_bound = 2' in reason, reason
    assert h.robot.simulator.rng.bit_generator.state == rng
    h.send(0, [0.0, -0.8])
    h.spin_until(lambda: h.ranges and h.ranges[-1].step == 1, 'the measurement of step 1')
    np.testing.assert_allclose(h.robot.simulator.state, [0.0, 1.1], atol=1e-2)


def test_collisions_are_reported_not_prevented(harness_factory):
    # A pillar (radius 0.4 at (-0.95, -0.5): no step of r_u = 0.8 jumps it) 0.1 m from the
    # start (-1.5, -0.5) with a 0.05 m robot.
    h = harness_factory(simulate_noise=False, obstacle_discs=[-0.95, -0.5, 0.4],
                        robot_radius=0.05)
    assert not h.robot.collisions.in_collision
    assert h.robot.collisions.clearance == pytest.approx(0.1, abs=1e-12)
    h.send(0, [0.2, 0.0])  # onto the pillar: applied, reported
    h.spin_until(lambda: h.ranges and h.ranges[-1].step == 1, 'the measurement of step 1')
    np.testing.assert_allclose(h.robot.simulator.state, [-1.3, -0.5], atol=1e-15)
    h.spin_until(lambda: any(_diag(d).get('in_collision') == 'True' for d in h.diagnostics),
                 'the collision in /diagnostics', timeout=2.5)
    diag = next(d for d in reversed(h.diagnostics) if _diag(d).get('in_collision') == 'True')
    assert diag.status[0].level == DiagnosticStatus.WARN
    assert 'in collision' in diag.status[0].message
    values = _diag(diag)
    assert values['collisions'] == '1' and values['collision_steps'] == '1'
    assert float(values['clearance']) == pytest.approx(-0.1, abs=1e-9)
    h.send(1, [0.0, 0.5])  # off it again
    h.spin_until(lambda: h.ranges[-1].step == 2, 'the measurement of step 2')
    assert not h.robot.collisions.in_collision and h.robot.collisions.collisions == 1
    # The obstacle parameters change without a reset: no obstacles, nothing reported.
    result = h.robot.set_parameters([Parameter('obstacle_discs', Parameter.Type.DOUBLE_ARRAY, [])])
    assert result[0].successful, result[0].reason
    assert h.robot.simulator.step_index == 2 and 'in_collision' not in _diag(
        DiagnosticArray(status=[h.robot.diagnostic_status()]))
