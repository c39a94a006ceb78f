"""Cross-process tests of the recorder node (the installed ``recorder_node`` executable).

The recorder runs as its own process on the test's leased ``ROS_DOMAIN_ID``; the
publishers live in this process, in the ``ros_context`` of the same domain, with the QoS of
the project graph (transient-local plan, best-effort sensor data, reliable commands, ...).
After a run the bag is read back with :mod:`og_planner.bag`: every published message is
recorded (none lost) and equal to what was sent. SIGTERM mid-stream still leaves a readable
bag; an existing ``output`` directory is refused and left untouched. Every wait is bounded.
"""
from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.msg')
rclpy = pytest.importorskip('rclpy')

from action_msgs.msg import GoalStatus, GoalStatusArray  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped  # noqa: E402
from og_interfaces_msgs.action import Execute  # noqa: E402
from og_interfaces_msgs.msg import (BeliefState, BeliefTrajectory, ControlCommand,  # noqa: E402
                                    RangeMeasurement)
import rclpy.executors  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data  # noqa: E402

from og_planner.bag import messages_by_topic, read_messages, to_builtin  # noqa: E402
from og_planner.processes import ExecutableNotFound, find_executable  # noqa: E402
from og_planner.processes import start_node, wait_until  # noqa: E402

try:
    find_executable('og_planner', 'recorder_node')
except ExecutableNotFound as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

N = 25
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _belief(step: int) -> BeliefState:
    msg = BeliefState(step=step, mean=[0.1 * step, -0.2 * step],
                      covariance=[1.0 + step, 0.0, 0.0, 1.0])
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
        '/diagnostics': DiagnosticArray(status=[DiagnosticStatus(name='tracker',
                                                                 message=f'step {step}')]),
    }


QOS = {'range': qos_profile_sensor_data}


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
    assert code == 2, log
    assert 'refusing' in log and 'exists already' in log and str(output) in log, log
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in output.iterdir()}
    assert after == before
