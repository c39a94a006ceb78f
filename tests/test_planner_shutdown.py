"""Cross-process: planner_node stops cleanly on SIGINT / SIGTERM at any moment.

The installed ``planner_node`` is started with :func:`og_planner.ros.processes.start_node`
and signalled while a plan is being published and in the middle of a long solve (SIGINT
while idle: ``og_planner/test/test_planner_node.py``). Each time it must exit with code 0
within a bounded time, print no traceback, and publish either a plan on all three topics
(trajectory, path, markers) or nothing.

Reproducible without timing luck: a large horizon makes a plan's messages big (building
the markers of K = 4000 beliefs takes a few 100 ms), and the signal is sent from the
client's callback the moment the first of the three topics (the trajectory) arrives;
the mid-solve case (a genuinely long solve: ``og`` at K = 1500, SLSQP, minutes) waits
until the planner's ``/diagnostics`` report the solve running in a worker and the worker
has burnt CPU time on it (``/proc/<pid>/stat``) before signalling; the solver workers
(their pids are in the node's ready line) must be gone too.
"""
from __future__ import annotations

import os
import re
import signal
import threading
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.srv')

import rclpy
from rclpy.executors import SingleThreadedExecutor

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path as PathMsg
from visualization_msgs.msg import MarkerArray

from og_interfaces_msgs.msg import BeliefTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner.planner import node as planner_node
from og_planner.ros.processes import pid_alive, wait_until

TIMEOUT = 30.0
#: A clean stop must take at most this long (the stop escalates to SIGTERM after 5 s).
STOP_TIMEOUT = 10.0


class Client:
    """A plan client and subscribers of the three plan topics, spun in a thread."""

    def __init__(self, context) -> None:
        self.node = rclpy.create_node('shutdown_test_client', context=context)
        self.plan_client = self.node.create_client(Plan, planner_node.PLAN_SERVICE)
        self.received = {'trajectory': [], 'path': [], 'markers': []}
        self.diagnostics = []
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diagnostics.extend(
                {kv.key: kv.value for kv in s.values} for s in m.status
                if s.name.endswith(': planner')), 10)
        self.on_trajectory = None
        for key, msg_type, topic in (
                ('trajectory', BeliefTrajectory, planner_node.TRAJECTORY_TOPIC),
                ('path', PathMsg, planner_node.PATH_TOPIC),
                ('markers', MarkerArray, planner_node.MARKERS_TOPIC)):
            self.node.create_subscription(msg_type, topic, self._callback(key),
                                          planner_node.LATCHED_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _callback(self, key):
        def callback(msg):
            self.received[key].append(msg)
            if key == 'trajectory' and self.on_trajectory is not None:
                self.on_trajectory()
        return callback

    def matched(self) -> bool:
        return all(self.node.count_publishers(t) >= 1 for t in (
            planner_node.TRAJECTORY_TOPIC, planner_node.PATH_TOPIC, planner_node.MARKERS_TOPIC))

    def close(self) -> None:
        # Stop spinning first: the node is destroyed only when no callback runs.
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()


@pytest.fixture
def client(ros_context, planner):
    c = Client(ros_context)
    try:
        assert c.plan_client.wait_for_service(timeout_sec=TIMEOUT)
        wait_until(c.matched, TIMEOUT, what='the plan topics matched')
        yield c
    finally:
        c.close()


def _request(horizon: int, objective: str) -> Plan.Request:
    request = Plan.Request(objective=objective)
    request.problem.horizon = horizon
    return request


def _assert_clean_exit(proc) -> None:
    try:
        proc.popen.wait(timeout=STOP_TIMEOUT)
    except Exception:  # reported below with the output
        pass
    out = proc.output()
    assert proc.popen.returncode == 0, f'exit code {proc.popen.returncode}:\n{out[-4000:]}'
    assert 'Traceback' not in out, out[-4000:]
    assert 'InvalidHandle' not in out and 'never retrieved' not in out, out[-4000:]


def _cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_publish_completes_the_plan_on_all_topics(planner, client, sig):
    """Signal the node when the first topic of a large plan arrives.

    The plan still reaches all three topics (not half of them), and the node exits 0
    without a traceback.
    """
    signalled = threading.Event()

    def on_trajectory():
        if not signalled.is_set():
            planner.popen.send_signal(sig)
            signalled.set()

    client.on_trajectory = on_trajectory
    client.plan_client.call_async(_request(4000, 'initial'))
    assert signalled.wait(TIMEOUT), 'no plan published'
    _assert_clean_exit(planner)
    # Nothing half-published: the path and markers of the same plan arrived too.
    # (K = 4000: megabytes of markers; on a loaded machine their delivery, acknowledged
    # before the node exits, can reach this client seconds after the trajectory.)
    wait_until(lambda: client.received['path'] and client.received['markers'], TIMEOUT,
               what='the path and markers of the plan whose trajectory arrived')
    stamp = client.received['trajectory'][0].header.stamp
    assert client.received['path'][0].header.stamp == stamp
    assert len(client.received['path'][0].poses) == 4001
    assert [len(v) for v in client.received.values()] == [1, 1, 1]


def _worker_pids(proc) -> list:
    match = re.search(r'solver workers \(pids \[([0-9, ]+)\]\)', proc.output())
    assert match, proc.output()[-2000:]
    return [int(p) for p in match.group(1).split(',')]



@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_solve_abandons_the_solve(planner, client, sig):
    """Signal the node during a long solve (og, K = 1500: minutes) in a worker.

    The node exits 0 promptly (the target is 1 s; asserted only against a hang bound),
    its workers are gone, it publishes nothing, and the request is answered as failed if
    at all.
    """
    workers = _worker_pids(planner)
    future = client.plan_client.call_async(_request(1500, 'og'))
    wait_until(lambda: any(d.get('running solves') == '1' for d in client.diagnostics)
               or future.done(), TIMEOUT, what='the solve running in a worker')
    start_cpu = {pid: _cpu_seconds(pid) for pid in workers}
    wait_until(lambda: any(_cpu_seconds(p) > start_cpu[p] + 0.3 for p in workers)
               or future.done(), TIMEOUT, what='a worker solving')
    assert not future.done(), future.result().message
    t0 = time.monotonic()
    planner.popen.send_signal(sig)
    _assert_clean_exit(planner)
    stop_time = time.monotonic() - t0
    print(f'{signal.Signals(sig).name} mid-solve: exit 0 after {stop_time:.3f} s')
    assert stop_time < STOP_TIMEOUT
    wait_until(lambda: not any(pid_alive(p) for p in workers), 5.0, what='the workers ended')
    if future.done():
        response = future.result()
        assert not response.success and 'shutting down' in response.message, response.message
    assert client.received['trajectory'] == [] and client.received['markers'] == []
