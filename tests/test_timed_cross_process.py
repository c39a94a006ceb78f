"""The tracker's timed mode across processes: ``tracker_node`` against a small timed robot.

The robot (``timed_peer.py``, no noise) integrates the ``cmd_vel`` it receives with the
core model at 100 Hz, publishes stamped ranges at 10 Hz (heading-relative bearings at 5 Hz
in separate messages for the range + bearing unicycle), odometry at 50 Hz and its stamped
ground truth, and says ``mode: timed`` in ``robot_info``; the tracker (``execution_mode``
auto) runs the plan at 20 Hz (the unicycle's dt is 0.05 s). Checks: the execution
succeeds with one entry per control step, the result's message reports the
executed/planned traces and the timed counts, ``/diagnostics`` the NEES; with
``use_sim_time`` every stamp is the robot's ``/clock``; while idle, ``odometry/filtered``
(frame ``map``, child ``base_link``) and TF ``map -> odom`` arrive at >= 10 Hz, ``map ->
odom`` being the identity for this robot (its odometry is exact); a cancel ends with a zero
twist. The same against the real ``sim_robot_node`` in ``mode: timed``. A unicycle plan
whose ``dt`` is not ``1 / control_rate`` is rejected naming both.
"""
import importlib.util
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('og_interfaces_msgs.action')

from og_planner.core.planning.plan_result import evaluate
from og_planner.ros.conversions import trajectory_to_msg
from og_planner.ros.processes import (ExecutableNotFoundError, NodeProcess, find_executable,
                                      ros_environment, start_node, wait_until)

from action_client import LockedActionClient

PEER = Path(__file__).with_name('timed_peer.py')
_spec = importlib.util.spec_from_file_location('timed_peer', PEER)
timed_peer = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(timed_peer)

WAIT = 60.0


def _start_peer(motion_model, domain_id, log_path, seconds=120, late=False, sim_time=False):
    log = open(log_path, 'wb')
    popen = subprocess.Popen([sys.executable, str(PEER), motion_model, str(seconds)]
                             + (['late'] if late else []) + (['sim_time'] if sim_time else []),
                             stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=ros_environment(domain_id), start_new_session=True)
    return NodeProcess('timed_peer', popen, Path(log_path), log)


class Observer:
    """The test's node: the execute action client, odometry/filtered, /tf, /diagnostics."""

    def __init__(self, context):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from tf2_msgs.msg import TFMessage

        from og_interfaces_msgs.action import Execute

        self.rclpy, self.Execute = rclpy, Execute
        self.node = rclpy.create_node('timed_observer', context=context)
        self.lock = threading.Lock()
        self.odometry, self.tf, self.diagnostics = [], [], []
        self.node.create_subscription(Odometry, 'odometry/filtered', self._keep(self.odometry),
                                      10)
        self.node.create_subscription(TFMessage, '/tf', self._keep(self.tf), 100)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self._keep(self.diagnostics), 10)
        self.client = LockedActionClient(self.node, Execute, 'execute')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.running = True
        self.thread.start()

    def _spin(self):
        while self.running and self.rclpy.ok(context=self.executor.context):
            self.executor.spin_once(timeout_sec=0.02)

    def _keep(self, target):
        def keep(msg):
            with self.lock:
                target.append((time.monotonic(), msg))
        return keep

    def _wait(self, future, what, timeout=WAIT):
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        assert done.wait(timeout), f'no {what} within {timeout} s'
        return future.result()

    def wait_ready(self):
        """Wait for the execute server and the tracker's /diagnostics ``robot ready``."""
        assert self.client.wait_for_server(timeout_sec=WAIT)
        wait_until(lambda: _diagnostic_value(self.since('diagnostics', 0.0),
                                             'robot ready') == 'true', WAIT,
                   what='the tracker has the robot_info')

    def execute(self, trajectory):
        handle = self._wait(self.client.send_goal_async(self.Execute.Goal(plan=trajectory)),
                            'goal response')
        if not handle.accepted:
            return None
        return self._wait(handle.get_result_async(), 'result').result

    def since(self, which, t0):
        with self.lock:
            return [m for t, m in getattr(self, which) if t >= t0]

    def close(self):
        self.running = False
        self.thread.join(timeout=2.0)
        self.client.destroy()
        self.node.destroy_node()


def _plan_msg(problem):
    ev = evaluate(problem, problem.initial_guess())
    return trajectory_to_msg(problem, ev.states, ev.evolution.P_post, ev.controls, 'initial')


def _diagnostic_value(msgs, key):
    for msg in reversed(msgs):
        for status in msg.status:
            for kv in status.values:
                if kv.key == key:
                    return kv.value
    return None


@pytest.fixture
def tracker(ros_domain_id, node_processes, tmp_path):
    try:
        find_executable('og_planner', 'tracker_node')
    except ExecutableNotFoundError:
        pytest.skip('tracker_node not installed (run scripts/setup.sh)')

    def start(**params):
        args = ['--ros-args']
        for k, v in dict({'reset_robot_on_execute': False, 'measurement_timeout': 20.0,
                          'ready_timeout': WAIT, 'diagnostics_period': 0.2}, **params).items():
            args += ['-p', f'{k}:={str(v).lower() if isinstance(v, bool) else v}']
        proc = start_node('og_planner', 'tracker_node', ros_domain_id, args,
                          log_path=tmp_path / 'tracker.log')
        node_processes.append(proc)
        wait_until(lambda: 'tracker ready' in proc.output() or not proc.running(), WAIT,
                   what='tracker_node ready')
        assert proc.running(), proc.output()
        return proc
    return start


@pytest.mark.parametrize('motion_model, options', [
    ('single_integrator', {}),
    ('unicycle', {}),
    ('unicycle', {'motion_input': 'odometry', 'late': True, 'frame_prefix': 'r1/'}),
    ('single_integrator', {'use_sim_time': True}),
    ('unicycle_range_bearing', {}),
], ids=['single_integrator', 'unicycle', 'odometry-late-prefix', 'sim-time',
        'unicycle-range-bearing'])
def test_timed_execution_against_a_timed_robot(motion_model, options, tracker, ros_domain_id,
                                               ros_context, node_processes, tmp_path):
    rate = timed_peer.control_rate(motion_model)
    options = dict(options)
    late = options.pop('late', False)
    prefix = options.get('frame_prefix', '')
    sim_time = bool(options.get('use_sim_time'))
    proc = tracker(control_rate=rate, **options)
    peer = _start_peer(motion_model, ros_domain_id, tmp_path / 'peer.log', late=late,
                       sim_time=sim_time)
    node_processes.append(peer)
    wait_until(lambda: 'ready' in peer.output() or not peer.running(), WAIT, what='peer ready')
    assert peer.running(), peer.output()
    problem = timed_peer.problem(motion_model)
    observer = Observer(ros_context)
    try:
        observer.wait_ready()
        plan = _plan_msg(problem)
        result = observer.execute(plan)
        assert result is not None, proc.output()
        assert result.success, result.message + '\n' + proc.output()[-3000:]
        K = problem.horizon
        assert [b.step for b in result.executed_beliefs] == list(range(K + 1))
        assert re.search(r'sum_t tr P_t = [0-9.e+-]+ \(planned [0-9.e+-]+\)', result.message)
        assert re.search(rf'timed at {rate:g} Hz: \d+ measurements fused in order, \d+ late',
                         result.message), result.message
        fused = int(re.search(r'(\d+) measurements fused', result.message).group(1))
        n_late = int(re.search(r'(\d+) late', result.message).group(1))
        refused = int(re.search(r'(\d+) refused', result.message).group(1))
        # ranges at 10 Hz over K / rate s (a third of them late with "late")
        assert fused + n_late >= int(K / rate * 10) - 2, result.message
        if late:
            assert n_late >= 1 and refused >= 1, result.message
            assert f'motion input {options["motion_input"]}' in result.message
        ratio = sum(result.executed_traces[1:]) / sum(result.planned_traces[1:])
        assert np.isfinite(ratio) and ratio > 0
        final = np.array(result.executed_beliefs[-1].mean)
        assert np.linalg.norm(final[:2] - problem.goal) <= problem.goal_radius
        wait_until(lambda: _diagnostic_value(observer.since('diagnostics', 0.0),
                                             'NEES samples') not in (None, '0'),
                   WAIT, what='NEES in /diagnostics')
        diag = observer.since('diagnostics', 0.0)
        assert _diagnostic_value(diag, 'execution mode') == 'timed'
        assert np.isfinite(float(_diagnostic_value(diag, 'mean NEES')))
        # idle: the continuous outputs at >= 10 Hz
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 >= 2.0, 5.0, what='2 s of idle outputs')
        odometry = observer.since('odometry', t0)
        tf = [t for m in observer.since('tf', t0) for t in m.transforms
              if t.header.frame_id == prefix + 'map' and t.child_frame_id == prefix + 'odom']
        assert len(odometry) >= 20, len(odometry)
        assert len(tf) >= 20, len(tf)
        last = odometry[-1]
        assert last.header.frame_id == prefix + 'map'
        assert last.child_frame_id == prefix + 'base_link'
        cov = np.reshape(last.pose.covariance, (6, 6))
        assert cov[0, 0] > 0 and cov[1, 1] > 0
        if motion_model.startswith('unicycle'):
            assert cov[5, 5] > 0
        else:
            assert np.all(cov[5] == 0.0) and np.all(cov[:, 5] == 0.0)
        stamp = last.header.stamp.sec + 1e-9 * last.header.stamp.nanosec
        if sim_time:  # the peer's /clock, not the wall clock
            assert timed_peer.SIM_START <= stamp < timed_peer.SIM_START + 300.0, stamp
            assert result.executed_beliefs[-1].header.stamp.sec >= timed_peer.SIM_START
        else:
            assert abs(stamp - time.time()) < 60.0
        m2o = tf[-1].transform
        assert abs(m2o.translation.x) < 0.05 and abs(m2o.translation.y) < 0.05
    finally:
        observer.close()


def test_unicycle_dt_other_than_the_control_period_is_rejected(tracker, ros_domain_id,
                                                               ros_context, node_processes,
                                                               tmp_path):
    tracker(execution_mode='timed', control_rate=10.0)
    peer = _start_peer('unicycle', ros_domain_id, tmp_path / 'peer.log')
    node_processes.append(peer)
    wait_until(lambda: 'ready' in peer.output() or not peer.running(), WAIT, what='peer ready')
    observer = Observer(ros_context)
    try:
        assert observer.client.wait_for_server(timeout_sec=WAIT)
        assert observer.execute(_plan_msg(timed_peer.problem('unicycle'))) is None
        wait_until(lambda: 'control_rate' in (_diagnostic_value(
            observer.since('diagnostics', 0.0), 'last rejected goal') or ''), WAIT,
            what='the rejection in /diagnostics')
        reason = _diagnostic_value(observer.since('diagnostics', 0.0), 'last rejected goal')
        assert 'dt = 0.05 s is not 1 / control_rate = 0.1 s' in reason, reason
    finally:
        observer.close()


@pytest.mark.parametrize('motion_model', ['single_integrator', 'unicycle'])
def test_timed_execution_against_the_real_sim_robot(motion_model, ros_domain_id, ros_context,
                                                    node_processes, tmp_path):
    """The installed tracker and ``sim_robot_node`` in ``mode: timed`` (noise off).

    sim_robot integrates ``cmd_vel`` at 100 Hz, publishes ranges at 10 Hz (stamped with the
    sample time), odometry and TF ``odom -> base_link`` at 50 Hz (dead reckoning from the
    identity at its start) and its stamped ground truth; the tracker (``execution_mode``
    auto) executes the plan and then publishes ``odometry/filtered`` and ``map -> odom``
    while idle: ``map -> odom`` is the robot's start pose (its exact odometry began there).
    The unicycle's dt is the control period (0.05 s; ``time_step`` in the parameters).
    """
    from og_planner.demo.graph import write_params_file

    for package, exe in (('og_planner', 'tracker_node'), ('sim_robot', 'sim_robot_node')):
        try:
            find_executable(package, exe)
        except ExecutableNotFoundError:
            pytest.skip(f'{exe} not installed (run scripts/setup.sh)')
    problem = timed_peer.problem(motion_model)
    rate = timed_peer.control_rate(motion_model)
    params = write_params_file(problem, tmp_path / 'params.yaml', {
        'sim_robot': {'mode': 'timed', 'rate_hz': 100.0, 'control_rate': rate,
                      'simulate_noise': False, 'range_rate': 10.0, 'odom_rate': 50.0},
        'tracker': {'reset_robot_on_execute': False, 'measurement_timeout': 20.0,
                    'ready_timeout': WAIT, 'diagnostics_period': 0.2, 'control_rate': rate},
    })
    procs = {}
    for package, exe in (('sim_robot', 'sim_robot_node'), ('og_planner', 'tracker_node')):
        procs[exe] = start_node(package, exe, ros_domain_id, ['--ros-args', '--params-file',
                                                            str(params)],
                                log_path=tmp_path / f'{exe}.log')
        node_processes.append(procs[exe])
    observer = Observer(ros_context)
    try:
        observer.wait_ready()
        result = observer.execute(_plan_msg(problem))
        logs = '\n'.join(p.output()[-2000:] for p in procs.values())
        assert result is not None, logs
        assert result.success, result.message + '\n' + logs
        K = problem.horizon
        assert [b.step for b in result.executed_beliefs] == list(range(K + 1))
        assert re.search(rf'timed at {rate:g} Hz: (\d+) measurements fused', result.message)
        final = np.array(result.executed_beliefs[-1].mean)
        assert np.linalg.norm(final[:2] - problem.goal) <= problem.goal_radius
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 >= 2.0, 5.0, what='2 s of idle outputs')
        odometry = observer.since('odometry', t0)
        tf = [t for m in observer.since('tf', t0) for t in m.transforms
              if t.header.frame_id == 'map' and t.child_frame_id == 'odom']
        assert len(odometry) >= 20 and len(tf) >= 20, (len(odometry), len(tf))
        m2o = tf[-1].transform.translation
        start = problem.start_mean
        assert abs(m2o.x - start[0]) < 0.05 and abs(m2o.y - start[1]) < 0.05, (m2o, start)
        diag = observer.since('diagnostics', 0.0)
        assert _diagnostic_value(diag, 'execution mode') == 'timed'
    finally:
        observer.close()


def test_a_goal_sent_before_the_robot_is_up_runs_timed(tracker, ros_domain_id, ros_context,
                                                        node_processes, tmp_path):
    """``execution_mode`` auto decides on the robot_info that arrives after the goal."""
    tracker()
    observer = Observer(ros_context)
    try:
        assert observer.client.wait_for_server(timeout_sec=WAIT)
        problem = timed_peer.problem('single_integrator')
        future = observer.client.send_goal_async(observer.Execute.Goal(plan=_plan_msg(problem)))
        handle = observer._wait(future, 'goal response')
        assert handle.accepted
        peer = _start_peer('single_integrator', ros_domain_id, tmp_path / 'peer.log')
        node_processes.append(peer)
        result = observer._wait(handle.get_result_async(), 'result').result
        assert result.success, result.message
        assert 'timed at 20 Hz' in result.message, result.message
    finally:
        observer.close()


def test_cancel_stops_the_robot_with_a_zero_twist(tracker, ros_domain_id, ros_context,
                                                  node_processes, tmp_path):
    """A canceled timed execution ends with a zero ``cmd_vel`` (the robot stops)."""
    from action_msgs.msg import GoalStatus
    from geometry_msgs.msg import TwistStamped

    tracker(control_rate=timed_peer.control_rate('unicycle'))
    peer = _start_peer('unicycle', ros_domain_id, tmp_path / 'peer.log')
    node_processes.append(peer)
    observer = Observer(ros_context)
    twists = []
    observer.node.create_subscription(TwistStamped, 'cmd_vel', observer._keep(twists), 10)
    try:
        observer.wait_ready()
        goal = observer.Execute.Goal(plan=_plan_msg(timed_peer.problem('unicycle')))
        handle = observer._wait(observer.client.send_goal_async(goal), 'goal response')
        assert handle.accepted
        wait_until(lambda: any(m.twist.linear.x > 0.0 for _, m in list(twists)), WAIT,
                   what='the robot driven')
        observer._wait(handle.cancel_goal_async(), 'cancel response')
        wrapped = observer._wait(handle.get_result_async(), 'result')
        assert wrapped.status == GoalStatus.STATUS_CANCELED, wrapped.result.message
        wait_until(lambda: list(twists)[-1][1].twist.linear.x == 0.0, WAIT,
                   what='a zero twist last')
        last = list(twists)[-1][1].twist
        assert (last.linear.x, last.linear.y, last.angular.z) == (0.0, 0.0, 0.0)
        assert list(twists)[-1][1].header.frame_id == 'base_link'
    finally:
        observer.close()
