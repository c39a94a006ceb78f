"""The simulated robot as a base driver (issue 17, ``mode: timed``), across processes.

``sim_robot_node`` (the installed executable) in timed mode: ``cmd_vel`` held and
integrated at ``rate_hz`` (the core's motion model over fractions of a step), wheel
odometry on ``odom`` and TF ``odom -> base_link`` at ``odom_rate`` (idle too), range and
bearing streams at their own rates with their sample stamps, ``cmd_timeout``, refused
commands, ``frame_prefix`` for two namespaced robots on the one ``/tf``, and ``/clock``
with ``use_sim_time``. Rates are checked with tolerant bounds (the machine is loaded);
the sample stamps themselves lie on the robot's grid, which is checked tightly. The rates
achieved are printed (``-s``).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('tf2_msgs.msg')

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, QoSReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from tf2_msgs.msg import TFMessage

from og_interfaces_msgs.msg import BeliefState, RangeMeasurement, RobotInfo
from og_planner.core.models.motion_model import Unicycle
from og_planner.ros.processes import start_node, wait_until

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'og_planner' / 'config' / 'paper_range_squared.yaml'
RELIABLE = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=rclpy.qos.QoSDurabilityPolicy.TRANSIENT_LOCAL)
WAIT = 60.0


def _name(ns: str, topic: str) -> str:
    """``topic`` in namespace ``ns`` (a global ``/topic`` stays)."""
    return topic if topic.startswith('/') or not ns else f'{ns}/{topic}'


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Probe:
    """A test node on the robots' domain: subscriptions per namespace, bounded waits."""

    def __init__(self, context, robots, use_sim_time: bool = False) -> None:
        overrides = [Parameter('use_sim_time', value=True)] if use_sim_time else []
        self.node = rclpy.create_node('timed_probe', context=context,
                                      parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.robots = robots
        self.got = {}
        self.tfs = []
        self.node.create_subscription(TFMessage, '/tf', self._on_tf, RELIABLE)

    def _on_tf(self, msg) -> None:
        self.tfs.append((time.monotonic(), msg))

    def listen(self, ns: str, topic: str, kind, qos) -> list:
        out = []
        self.got[(ns, topic)] = out
        self.node.create_subscription(kind, _name(ns, topic),
                                      lambda m: out.append((time.monotonic(), m)), qos)
        return out

    def spin_until(self, predicate, what: str, timeout: float = WAIT) -> None:
        def check():
            for robot in self.robots:
                if not robot.running():
                    raise AssertionError(f'{robot.name} exited: {robot.output()[-1500:]}')
            # Every callback ready within 20 ms (one per spin_once), then the predicate:
            # the probe must keep up with several 50 Hz streams.
            end = time.monotonic() + 0.02
            while time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.005)
            return predicate()
        wait_until(check, timeout, interval=0.0, what=what)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        self.spin_until(lambda: time.monotonic() >= end, f'{seconds} s of messages',
                        timeout=seconds + 30.0)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _start_robot(ros_domain_id, node_processes, tmp_path, ns='', **params):
    """Start a timed robot: the paper's problem file, then a section of ``params``.

    (A node's own section wins over a plain ``-p``, so the values go into a file.)
    """
    name = f'sim_robot{ns.replace("/", "_")}'
    own = tmp_path / f'{name}.yaml'
    own.write_text(yaml.safe_dump(
        {'/**/sim_robot': {'ros__parameters': {'mode': 'timed', **params}}}))
    args = ['--ros-args', '--params-file', str(CONFIG), '--params-file', str(own)]
    if ns:
        args += ['-r', f'__ns:={ns}']
    robot = start_node('sim_robot', 'sim_robot_node', ros_domain_id, args,
                       log_path=tmp_path / f'{name}.log', name=name)
    node_processes.append(robot)
    return robot


def _rate(messages, since: float) -> float:
    """Received messages per wall second after ``since``."""
    arrivals = [t for t, _ in messages if t >= since]
    if len(arrivals) < 2:
        return 0.0
    return (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])


def _stamp_periods(messages) -> np.ndarray:
    stamps = np.array([_ns(m.header.stamp) for _, m in messages], dtype=np.int64)
    return np.diff(stamps) * 1e-9


def _twist(probe, ns, linear_x, angular_z=0.0, linear_y=0.0):
    pub = probe.node.create_publisher(TwistStamped, _name(ns, 'cmd_vel'), 10)
    probe.spin_until(lambda: pub.get_subscription_count() > 0, 'the cmd_vel subscription')
    msg = TwistStamped()
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x, msg.twist.linear.y = float(linear_x), float(linear_y)
    msg.twist.angular.z = float(angular_z)
    return pub, msg


def _diagnostics(probe, key, value, what):
    """Wait for a robot /diagnostics status whose ``key`` satisfies ``value``; return it."""
    found = {}

    def check():
        for _, msg in reversed(probe.got[('', '/diagnostics')]):
            for status in msg.status:
                kv = {k.key: k.value for k in status.values}
                if key in kv and value(kv[key]):
                    found.update(kv)
                    return True
        return False
    probe.spin_until(check, what)
    return found


def test_two_namespaced_robots_odometry_tf_and_streams(ros_context, ros_domain_id,
                                                       node_processes, tmp_path):
    """Odom and TF >= 10 Hz idle and driven; range at 10 Hz, bearing at 5 Hz; prefixes."""
    r1 = _start_robot(ros_domain_id, node_processes, tmp_path, ns='/r1', frame_prefix='r1/')
    r2 = _start_robot(ros_domain_id, node_processes, tmp_path, ns='/r2', frame_prefix='r2/',
                      observation_model='bearing')
    probe = Probe(ros_context, [r1, r2])
    try:
        odom = {ns: probe.listen(ns, 'odom', Odometry, RELIABLE) for ns in ('/r1', '/r2')}
        meas = {ns: probe.listen(ns, 'range', RangeMeasurement, qos_profile_sensor_data)
                for ns in ('/r1', '/r2')}
        infos = {ns: probe.listen(ns, 'robot_info', RobotInfo, LATCHED) for ns in ('/r1', '/r2')}
        probe.spin_until(lambda: all(infos.values()) and all(len(o) > 5 for o in odom.values())
                         and all(len(m) > 2 for m in meas.values()), 'both robots publishing')
        info = infos['/r1'][-1][1]
        assert info.mode == 'timed' and info.rate_hz == 50.0 and info.odom_rate == 50.0
        assert (info.range_rate, info.bearing_rate) == (10.0, 5.0)
        assert (info.header.frame_id, info.odom_frame_id, info.base_frame_id) == (
            'r1/map', 'r1/odom', 'r1/base_link')
        rates = {}
        for phase in ('idle', 'driven'):
            if phase == 'driven':
                pub, msg = _twist(probe, '/r1', 0.2)
                pub2, msg2 = _twist(probe, '/r2', 0.0, linear_y=0.2)
            start = time.monotonic()
            end = start + 3.0
            while time.monotonic() < end:
                if phase == 'driven':  # 20 Hz commands, as a tracker sends them
                    pub.publish(msg), pub2.publish(msg2)
                probe.spin_for(0.05)
            for ns, prefix in (('/r1', 'r1/'), ('/r2', 'r2/')):
                window = [(t, m) for t, m in odom[ns] if t >= start]
                tf = [(t, m) for t, m in probe.tfs if t >= start
                      and m.transforms[0].header.frame_id == f'{prefix}odom']
                assert all(m.transforms[0].child_frame_id == f'{prefix}base_link'
                           for _, m in tf)
                rates[(phase, ns, 'odom')] = _rate(window, start)
                rates[(phase, ns, 'tf')] = _rate(tf, start)
                samples = [(t, m) for t, m in meas[ns] if t >= start]
                rates[(phase, ns, 'meas')] = _rate(samples, start)
                assert rates[(phase, ns, 'odom')] >= 10.0, rates
                assert rates[(phase, ns, 'tf')] >= 10.0, rates
                periods = _stamp_periods(window)
                assert np.all(np.abs(periods - 0.02) < 1e-6), periods  # every grid step
                # The samples' stamps lie exactly on their own grids: 0.1 s and 0.2 s.
                period = 0.1 if ns == '/r1' else 0.2
                np.testing.assert_allclose(_stamp_periods(samples), period, atol=1e-6)
                kinds = 'range_squared' if ns == '/r1' else 'bearing'
                assert all(list(m.kinds) == [kinds] * 3 for _, m in samples)
                assert all(m.header.frame_id == f'{prefix}base_link' for _, m in samples)
                assert 0.5 / period <= rates[(phase, ns, 'meas')] <= 1.5 / period, rates
            if phase == 'driven':
                last = odom['/r1'][-1][1]
                assert last.pose.pose.position.x > 0.3 and last.twist.twist.linear.x != 0.0
                last = odom['/r2'][-1][1]
                assert last.pose.pose.position.y > 0.3
        # The truth is never on TF.
        assert not any(tr.header.frame_id.endswith('map') or tr.child_frame_id.endswith('map')
                       for _, m in probe.tfs for tr in m.transforms)
        print('\nrates achieved [Hz]:', {' '.join(k): round(v, 1) for k, v in rates.items()})
    finally:
        probe.close()


def test_held_unicycle_command_equals_the_core_then_times_out(ros_context, ros_domain_id,
                                                              node_processes, tmp_path):
    """Zero noise: the true poses of a held (v, omega) = the core's unicycle partial steps.

    ``cmd_timeout`` 1 s: the robot moves for 1 s (to within a step) and stops; a command
    above the actuator limit is refused and counted in ``/diagnostics``.
    """
    robot = _start_robot(ros_domain_id, node_processes, tmp_path, motion_model='unicycle',
                         start_mean=[0.0, 0.0, 0.0], simulate_noise=False,
                         initial_covariance=(np.eye(3) * 0.01).ravel().tolist(),
                         process_noise=(np.eye(3) * 0.001).ravel().tolist(), cmd_timeout=1.0)
    probe = Probe(ros_context, [robot])
    try:
        states = probe.listen('', 'ground_truth_state', BeliefState, RELIABLE)
        odom = probe.listen('', 'odom', Odometry, RELIABLE)
        probe.listen('', '/diagnostics', DiagnosticArray, 10)
        probe.spin_until(lambda: len(states) > 5, 'the true states')
        v, omega = 0.3, 0.5
        pub, msg = _twist(probe, '', v, angular_z=omega)
        pub.publish(msg)
        probe.spin_until(lambda: sum(np.any(np.asarray(s.mean) != 0.0) for _, s in states) > 60,
                         'the robot moving and stopping')
        diag = _diagnostics(probe, 'command_timeouts', lambda x: x == '1', 'the timeout')
        assert diag['commands_applied'] == '1', diag
        assert diag['clock_jumps'] == '0', diag  # not even the start-up's name check
        probe.spin_for(0.3)
        by_step = {s.step: np.asarray(s.mean) for _, s in states}
        final = by_step[max(by_step)]
        first = min(k for k, x in by_step.items() if np.any(x != 0.0))
        last = min(k for k, x in by_step.items() if np.array_equal(x, final))
        assert first - 1 in by_step and last - 1 in by_step, 'a step of interest was lost'
        part = Unicycle(1.0).partial((1 / 50) / 1.0)  # the scenario's dt = 1, rate_hz 50
        x = np.zeros(3)
        for k in range(first, last + 1):
            x = part.f(x, [v, omega])
            if k in by_step:
                np.testing.assert_allclose(by_step[k], x, rtol=1e-9, atol=1e-12)
        assert 49 <= last - first + 1 <= 51, (first, last)  # 1 s at 50 Hz, within a step
        final = by_step[max(by_step)]
        np.testing.assert_allclose(final, x, rtol=1e-9, atol=1e-12)
        o = odom[-1][1]
        np.testing.assert_allclose([o.pose.pose.position.x, o.pose.pose.position.y],
                                   final[:2], rtol=1e-9, atol=1e-12)  # x_0 = 0, noise off
        # Above the actuator limit (||(v, omega)|| > 0.8): refused, counted, not applied.
        msg.twist.linear.x = 5.0
        pub.publish(msg)
        diag = _diagnostics(probe, 'commands_over_bound', lambda x: x == '1', 'the refusal')
        assert diag['refused commands'] == '1' and 'control_bound' in diag['last refusal']
        probe.spin_for(0.3)
        np.testing.assert_array_equal(np.asarray(states[-1][1].mean), final)
    finally:
        probe.close()


def test_publish_clock_and_use_sim_time(ros_context, ros_domain_id, node_processes, tmp_path):
    """/clock at 2x real time; the robot stamps with it; a use_sim_time node follows it."""
    robot = _start_robot(ros_domain_id, node_processes, tmp_path, publish_clock=True,
                         real_time_factor=2.0, use_sim_time=True)
    probe = Probe(ros_context, [robot], use_sim_time=True)
    try:
        clocks = probe.listen('', '/clock', Clock, RELIABLE)
        odom = probe.listen('', 'odom', Odometry, RELIABLE)
        meas = probe.listen('', 'range', RangeMeasurement, qos_profile_sensor_data)
        probe.spin_until(lambda: len(clocks) > 10 and len(odom) > 10 and len(meas) > 2,
                         '/clock and the robot')
        start = time.monotonic()
        probe.spin_for(3.0)
        window = [(t, c) for t, c in clocks if t >= start]
        wall = window[-1][0] - window[0][0]
        sim = (_ns(window[-1][1].clock) - _ns(window[0][1].clock)) * 1e-9
        clock_rate = (len(window) - 1) / wall
        print(f'\n/clock: {clock_rate:.1f} Hz, {sim / wall:.2f} simulated s per wall s')
        assert 1.6 <= sim / wall <= 2.4, (sim, wall)
        assert clock_rate >= 20.0
        latest = _ns(clocks[-1][1].clock)
        assert latest < 3600 * 1e9  # simulated time from 0, not the system time
        # The robot's stamps are simulated time, near the latest /clock (within 4 simulated
        # s = 2 wall s at real_time_factor 2: the processes lag under load; the system time
        # is 1e9 s away).
        for _, m in (odom[-1], meas[-1]):
            assert abs(_ns(m.header.stamp) - latest) < 4e9, (m.header.stamp, latest)
        # Odometry every 1/50 simulated s: the stamps' grid is the simulated one.
        np.testing.assert_allclose(_stamp_periods(odom[-20:]), 0.02, atol=1e-6)
        # The probe (use_sim_time) takes its time from /clock.
        now = probe.node.get_clock().now().nanoseconds
        assert abs(now - latest) < 4e9, (now, latest)
        assert abs(now - time.time_ns()) > 1e15
    finally:
        probe.close()
