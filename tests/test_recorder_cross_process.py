"""Cross-process tests of the recorder node (the installed ``recorder_node`` executable).

The recorder runs as its own process on the test's leased ``ROS_DOMAIN_ID``; the
publishers live in this process, in the ``ros_context`` of the same domain, with the QoS of
the project graph (transient-local plan, best-effort sensor data, reliable commands, ...).
After a run the bag is read back with :mod:`og_planner.bag`: every published message is
recorded (none lost) and equal to what was sent. SIGTERM mid-stream still leaves a readable
bag; an existing ``output`` directory is refused and left untouched. SIGKILL in the middle
of an execution of the real graph leaves a bag that ``og-report`` reports from a repaired
copy (and says so) and ``og-bag-repair`` repairs, holding what was published more than 1 s
before the kill; a SIGKILL as soon as the recorder is up leaves a bag ``og-bag-repair``
recovers (empty, or with the latched plan). Every wait is bounded.
"""
from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.msg')
pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus, GoalStatusArray
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import (BeliefComponent, BeliefState, BeliefTrajectory,
                                    ControlCommand, ExecutionEvent, RangeMeasurement)
import rclpy.executors
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data

from og_planner.bag.reader import messages_by_topic, read_messages, to_builtin
from og_planner.ros.processes import ExecutableNotFoundError, find_executable
from og_planner.ros.processes import start_node, wait_until

try:
    find_executable('og_planner', 'recorder_node')
except ExecutableNotFoundError as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

N = 25
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _belief(step: int) -> BeliefState:
    """Return a belief: a mixture of ``step % 3`` components (issue 22; 0: one Gaussian).

    Empty and non-empty ``components`` alternate, alone, in the plan's beliefs and in the
    feedback: Fast-CDR's bytes must decode with rosbags' reader either way.
    """
    c = step % 3
    msg = BeliefState(step=step, mean=[0.1 * step, -0.2 * step],
                      covariance=[1.0 + step, 0.0, 0.0, 1.0], ambiguous=c == 2,
                      components=[BeliefComponent(weight=1.0 / c, mean=[0.1 * step, float(k)],
                                                  covariance=[1.0, 0.5 * k, 0.5 * k, 2.0])
                                  for k in range(c)])
    msg.header.frame_id = 'map'
    msg.header.stamp.sec = step
    return msg


def _stream(step: int) -> dict:
    """One message per streamed project topic for step ``step``."""
    truth = PoseStamped()
    truth.header.frame_id = 'map'
    truth.pose.position.x = 0.5 * step
    estimate = PoseWithCovarianceStamped()
    estimate.pose.covariance = [float(step)] * 36
    feedback = Execute.Impl.FeedbackMessage()
    feedback.goal_id.uuid = [7] * 16
    feedback.feedback = Execute.Feedback(step=step, estimate=_belief(step),
                                         planned_trace=1.0 / (1 + step), executed_trace=2.0)
    status = GoalStatusArray(status_list=[GoalStatus(status=GoalStatus.STATUS_EXECUTING)])
    return {
        'cmd': ControlCommand(step=step, values=[0.25, -0.125 * step]),
        'range': RangeMeasurement(step=step + 1, model='range', landmark_ids=[0, 1],
                                  values=[1.0 + step, 2.0], variances=[0.01, 0.02]),
        'ground_truth': truth,
        'ground_truth_state': BeliefState(step=step + 1, mean=[0.5 * step, 0.0],
                                          covariance=[0.0] * 4),
        'estimate': estimate,
        'executed_belief': _belief(step),
        'execute/_action/feedback': feedback,
        'execute/_action/status': status,
        'execution_events': ExecutionEvent(execution_id='7' * 32, plan_id='plan', step=step,
                                           event='replanned' if step else 'started',
                                           revision=step, message=f'step {step}'),
        '/diagnostics': DiagnosticArray(status=[DiagnosticStatus(name='tracker',
                                                                 message=f'step {step}')]),
    }


QOS = {'range': qos_profile_sensor_data,
       # As the tracker offers them (ExecutionEvent.msg): reliable, volatile, keep last 100.
       'execution_events': QoSProfile(depth=100)}


def _plan() -> BeliefTrajectory:
    plan = BeliefTrajectory(objective='tlqg', state_dim=2, control_dim=2,
                            beliefs=[_belief(t) for t in range(4)], controls=[0.5, 0.0] * 3)
    plan.header.frame_id = 'map'
    plan.problem.horizon = 3
    plan.problem.motion_model = 'single_integrator'
    return plan


def _start_recorder(domain_id: int, tmp_path: Path, output: Path, *extra: str):
    return start_node('og_planner', 'recorder_node', domain_id,
                      ['--ros-args', '-p', f'output:={output}', '-p', 'discovery_period:=0.05',
                       *extra],
                      log_path=tmp_path / 'recorder.log')


def _publishers(node) -> dict:
    pubs = {}
    for topic, msg in _stream(0).items():
        pubs[topic] = node.create_publisher(type(msg), topic, QOS.get(topic, 10))
    return pubs


def _wait_matched(pubs, recorder, timeout: float = 15.0) -> None:
    def matched():
        if not recorder.running():
            raise AssertionError(f'recorder exited early:\n{recorder.output()}')
        return all(p.get_subscription_count() >= 1 for p in pubs)
    wait_until(matched, timeout, what='the recorder to subscribe to every topic')


def _stop(recorder, sig: int, timeout: float = 10.0) -> int:
    recorder.popen.send_signal(sig)
    try:
        return recorder.popen.wait(timeout=timeout)
    finally:
        recorder.stop()


def test_records_every_message_published(ros_context, ros_domain_id, node_processes,
                                         tmp_path):
    node = rclpy.create_node('recorder_test_publisher', context=ros_context)
    try:
        # A latched plan published before the recorder even exists must be recorded.
        plan_pub = node.create_publisher(BeliefTrajectory, 'planned_trajectory', LATCHED)
        plan = _plan()
        plan_pub.publish(plan)
        pubs = _publishers(node)
        output = tmp_path / 'run_bag'
        recorder = _start_recorder(ros_domain_id, tmp_path, output)
        node_processes.append(recorder)
        _wait_matched([plan_pub, *pubs.values()], recorder)

        sent = {topic: [] for topic in pubs}
        for step in range(N):
            for topic, msg in _stream(step).items():
                pubs[topic].publish(msg)
                sent[topic].append(msg)
            time.sleep(0.002)
        # Every reliable message acknowledged by the recorder's readers (the best-effort
        # range messages went out before them, the same way); on SIGINT the recorder takes
        # and writes everything its readers hold before closing the bag (its drain).
        for topic, pub in pubs.items():
            if topic != 'range':  # best effort: nothing to acknowledge
                assert pub.wait_for_all_acked(Duration(seconds=30)), \
                    f'waited 30 s for the recorder to acknowledge every {topic} message'
        assert _stop(recorder, signal.SIGINT) == 0, recorder.output()
    finally:
        node.destroy_node()

    log = recorder.output()
    assert 'closed bag' in log and f'/cmd: {N}' in log, log
    received = messages_by_topic(output)
    expected = {('/' + t).replace('//', '/'): msgs for t, msgs in sent.items()}
    expected['/planned_trajectory'] = [plan]
    assert {t: len(v) for t, v in received.items() if v} == \
        {t: len(v) for t, v in expected.items()}, log
    for topic, msgs in expected.items():
        got = [to_builtin(m.message) for m in received[topic]]
        assert got == [to_builtin(m) for m in msgs], topic
    stamps = [m.timestamp for m in read_messages(output)]
    assert stamps == sorted(stamps) and abs(stamps[-1] / 1e9 - time.time()) < 60


def test_sigterm_mid_stream_leaves_a_readable_bag(ros_context, ros_domain_id, node_processes,
                                                  tmp_path):
    node = rclpy.create_node('recorder_test_stream', context=ros_context)
    try:
        pub = node.create_publisher(ControlCommand, 'cmd', 10)
        output = tmp_path / 'killed_bag'
        recorder = _start_recorder(ros_domain_id, tmp_path, output, '-p', 'topics:=[cmd]')
        node_processes.append(recorder)
        _wait_matched([pub], recorder)
        step = 0
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            pub.publish(ControlCommand(step=step))
            step += 1
            time.sleep(0.002)
        recorder.popen.send_signal(signal.SIGTERM)  # while messages keep coming
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            pub.publish(ControlCommand(step=step))
            step += 1
            time.sleep(0.002)
        code = recorder.popen.wait(timeout=10)
        recorder.stop()
    finally:
        node.destroy_node()
    assert code == 0, recorder.output()
    assert (output / 'metadata.yaml').is_file()
    steps = [m.message.step for m in read_messages(output)]
    assert steps, recorder.output()
    assert steps == list(range(steps[0], steps[0] + len(steps)))  # in order, no gap
    assert steps[0] == 0 and len(steps) <= step


def test_namespace_sqlite3_and_stop_service(ros_context, ros_domain_id, node_processes,
                                            tmp_path):
    """Relative topics follow the namespace; ``~/stop`` closes the bag like a signal."""
    trigger = pytest.importorskip('std_srvs.srv').Trigger
    node = rclpy.create_node('recorder_test_ns', namespace='/robot1', context=ros_context)
    try:
        pub = node.create_publisher(ControlCommand, 'cmd', 10)  # /robot1/cmd
        other = node.create_publisher(ControlCommand, '/cmd', 10)  # not ours
        output = tmp_path / 'ns_bag'
        recorder = _start_recorder(ros_domain_id, tmp_path, output, '-p', 'storage:=sqlite3',
                                   '-r', '__ns:=/robot1')
        node_processes.append(recorder)
        _wait_matched([pub], recorder)
        for step in range(5):
            pub.publish(ControlCommand(step=step))
            other.publish(ControlCommand(step=100 + step))
        assert pub.wait_for_all_acked(Duration(seconds=5))
        client = node.create_client(trigger, '/robot1/recorder/stop')
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(trigger.Request())
        executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=10)
        assert future.done() and future.result().success
        code = recorder.popen.wait(timeout=10)
        recorder.stop()
    finally:
        node.destroy_node()
    assert code == 0, recorder.output()
    assert (output / 'ns_bag.db3').is_file()
    got = messages_by_topic(output)
    assert {t: [m.message.step for m in v] for t, v in got.items()} == \
        {'/robot1/cmd': list(range(5))}


def test_existing_output_is_refused_and_untouched(ros_domain_id, node_processes, tmp_path):
    output = tmp_path / 'existing'
    output.mkdir()
    (output / 'precious.txt').write_text('keep me')
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in output.iterdir()}
    recorder = _start_recorder(ros_domain_id, tmp_path, output)
    node_processes.append(recorder)
    code = recorder.popen.wait(timeout=15)
    log = recorder.output()
    assert code == 1, log
    assert 'refusing' in log and 'exists already' in log and str(output) in log, log
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in output.iterdir()}
    assert after == before


# -- SIGKILL: what was flushed survives ---------------------------------------------------------

#: Streamed topics of the real graph counted by the test's own subscriber: type, QoS.
COUNTED = {'cmd': (ControlCommand, 1000), 'estimate': (PoseWithCovarianceStamped, 1000),
           'executed_belief': (BeliefState, 1000), 'ground_truth_state': (BeliefState, 1000),
           'range': (RangeMeasurement,
                     QoSProfile(depth=1000, reliability=qos_profile_sensor_data.reliability))}
#: Executions (and seconds of executions) before the kill, and the share of the messages
#: received by the test more than 1 s before the kill that the repaired bag must hold.
EXECUTIONS_BEFORE_KILL = 12
RUN_BEFORE_KILL = 3.0
REQUIRED_SHARE = 0.95


def _graph_and_counters(tmp_path: Path):
    """Start the real graph recording to ``tmp_path/bag``, and the test's counting subscribers."""
    from og_planner.demo.cli import default_params_file
    from og_planner.demo.graph import DemoGraph

    params = default_params_file()
    if params is None:  # pragma: no cover - workspace not installed
        pytest.skip('og_planner config not installed')
    graph = DemoGraph(params, tmp_path / 'logs', record=tmp_path / 'bag')
    try:
        node = graph.client.node
        stamps = {}
        subs = []
        for topic, (cls, qos) in COUNTED.items():
            received = stamps.setdefault(f'/{topic}', [])
            subs.append(node.create_subscription(
                cls, topic, lambda _msg, r=received: r.append(time.time()), qos))
        graph.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in subs), 15.0)
        assert all(s.get_publisher_count() >= 1 for s in subs), 'test subscribers not matched'
    except BaseException:
        graph.close()
        raise
    return graph, stamps


def _execute_once(graph, trajectory, seed: int) -> None:
    """Execute ``trajectory`` to its end (every step published; a failed verdict is fine)."""
    graph.client.reset(seed)
    result = graph.client.execute(trajectory)
    # Every step executed (issue 12: a noisy run may fail its verdict, e.g. end outside the
    # goal ball, and is then aborted with its executed beliefs).
    assert len(result.executed_beliefs) == len(trajectory.beliefs), result.message


def test_sigkill_mid_run_leaves_a_repairable_bag(tmp_path, capsys):
    """Kill the recorder during an execution: og-report repairs the bag and says so.

    The repaired bag holds >= 95 % of what was published more than 1 s before the kill, in
    rosbags and in mcap's reader.
    """
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    from og_planner.bag.recovery import main as og_bag_repair
    from og_planner.report.cli import main as og_report

    graph, stamps = _graph_and_counters(tmp_path)
    bag = tmp_path / 'bag'
    try:
        plan = graph.client.plan('initial')
        assert plan.success, plan.message
        recorder = graph.recorder
        # Back-to-back executions for a while (at least EXECUTIONS_BEFORE_KILL, spanning at
        # least RUN_BEFORE_KILL s so that much was published more than 1 s before the kill).
        start, k = time.monotonic(), 0
        while k < EXECUTIONS_BEFORE_KILL or time.monotonic() - start < RUN_BEFORE_KILL:
            _execute_once(graph, plan.trajectory, k)
            k += 1
            graph.spin_until(lambda: False, 0.05)  # a short pause, the counters spun
        # More executions, with the kill in the middle of the first: as soon as the test
        # has seen its first commands arrive.
        seen = len(stamps['/cmd'])
        kill = {}

        def kill_mid_execution():
            try:
                wait_until(lambda: len(stamps['/cmd']) > seen + 1, 30.0,
                           what='the commands of the last execution')
            except TimeoutError as err:
                kill['error'] = err
            finally:  # never leave the recorder running into the next check
                kill['at'] = time.time()
                os.killpg(recorder.pid, signal.SIGKILL)

        killer = threading.Thread(target=kill_mid_execution)
        killer.start()
        try:  # keep executing (and spinning the counters) until the killer has struck
            extra = 0
            while killer.is_alive() and extra < 20:
                _execute_once(graph, plan.trajectory, 100 + extra)
                extra += 1
            graph.spin_until(lambda: not killer.is_alive(), 40.0)
        finally:
            killer.join(timeout=40.0)
        killed_at = kill['at']
        assert 'error' not in kill, kill
        assert recorder.popen.wait(timeout=10) == -signal.SIGKILL
        graph.recorder = None  # nothing left to stop cleanly
        recorder.stop()
        assert not graph.dead(), graph.logs()
    finally:
        graph.close()

    assert not (bag / 'metadata.yaml').exists()  # killed: never closed
    before = {t: sum(1 for s in v if s < killed_at - 1.0) for t, v in stamps.items()}
    assert sum(before.values()) > 100, before  # a meaningful amount was published
    capsys.readouterr()
    assert og_report([str(bag), '-o', str(tmp_path / 'report'), '--runs', '3',
                      '--no-progress']) == 0
    err = capsys.readouterr().err
    assert err.startswith('og-report: unfinished bag') and 'recovered' in err, err
    assert 'unfinished bag' in (tmp_path / 'report' / 'report.md').read_text()
    # og-report read a repaired copy: the bag is as the kill left it; og-bag-repair repairs it.
    assert sorted(p.name for p in bag.iterdir()) == ['bag.mcap']
    assert og_bag_repair([str(bag)]) == 0
    assert capsys.readouterr().out.startswith('og-bag-repair: unfinished bag')
    assert (tmp_path / 'bag.unfinished' / 'bag.mcap').is_file()  # the original, kept

    with AnyReader([bag]) as reader:
        got = {t: 0 for t in before}
        for conn, stamp, _ in reader.messages():
            if conn.topic in got and stamp < (killed_at - 1.0) * 1e9:
                got[conn.topic] += 1
    with (bag / 'bag.mcap').open('rb') as handle:
        mcap_got = {t: 0 for t in before}
        for _, channel, message in make_reader(handle).iter_messages():
            if channel.topic in mcap_got and message.log_time < (killed_at - 1.0) * 1e9:
                mcap_got[channel.topic] += 1
    assert mcap_got == got
    print(f'SIGKILL mid-run: received by the test > 1 s before the kill {before}, in the '
          f'repaired bag {got}')
    for topic, count in before.items():
        assert got[topic] >= REQUIRED_SHARE * count, (topic, got, before)


@pytest.mark.parametrize('ready', ['logged', 'subscribed'])
def test_sigkill_right_after_start_up_leaves_a_repairable_bag(
        ros_context, ros_domain_id, node_processes, tmp_path, capsys, ready):
    """Killed as soon as it is up: og-bag-repair recovers a valid bag (empty, or the plan).

    Up: it logged ``recording to`` (the bag is created first) or it subscribed to the
    latched plan published before it started (what the other tests wait for).
    """
    from og_planner.bag.recovery import main as og_bag_repair

    node = rclpy.create_node('recorder_test_early_kill', context=ros_context)
    try:
        plan_pub = node.create_publisher(BeliefTrajectory, 'planned_trajectory', LATCHED)
        plan = _plan()
        plan_pub.publish(plan)
        output = tmp_path / 'early'
        recorder = _start_recorder(ros_domain_id, tmp_path, output)
        node_processes.append(recorder)
        if ready == 'logged':
            def logged():
                if not recorder.running():
                    raise AssertionError(f'recorder exited early:\n{recorder.output()}')
                return 'recording to' in recorder.output()
            wait_until(logged, 15.0, what='the recorder to log "recording to"')
        else:
            _wait_matched([plan_pub], recorder)
        os.killpg(recorder.pid, signal.SIGKILL)
        assert recorder.popen.wait(timeout=10) == -signal.SIGKILL
        recorder.stop()
    finally:
        node.destroy_node()

    assert sorted(p.name for p in output.iterdir()) == ['early.mcap']  # never closed
    capsys.readouterr()
    assert og_bag_repair([str(output)]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert out.startswith('og-bag-repair: unfinished bag'), out
    assert (output / 'metadata.yaml').is_file()
    received = messages_by_topic(output)  # a finished bag: rosbags reads it
    plans = [to_builtin(m.message) for m in received.get('/planned_trajectory', [])]
    assert plans in ([], [to_builtin(plan)]), plans
    assert set(received) <= {'/planned_trajectory'}, received
    assert (tmp_path / 'early.unfinished' / 'early.mcap').is_file()


@pytest.mark.parametrize('value', ['2.0', '0.0', "'often'"])
def test_bad_flush_interval_is_refused(ros_domain_id, node_processes, tmp_path, value):
    output = tmp_path / 'never'
    recorder = _start_recorder(ros_domain_id, tmp_path, output, '-p', f'flush_interval:={value}')
    node_processes.append(recorder)
    code = recorder.popen.wait(timeout=15)
    log = recorder.output()
    assert code == 1, log
    assert 'refusing' in log and 'flush_interval' in log, log
    assert not output.exists()
