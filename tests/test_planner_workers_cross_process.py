"""Cross-process: the installed planner_node stays responsive during a long solve.

A client in this process sends a long ``plan_trajectory`` goal (``og`` at K = 1500:
SLSQP over 3000 variables, minutes, independent of T-LQG speed-ups), waits until the
node's ``/diagnostics`` report it running in a worker, then asks ``plan`` for the paper's
K = 7 problem: it is answered (success) while the long goal still runs. The long goal is
then canceled: it ends canceled, the worker is replaced (``/diagnostics``), and the node
serves again. The latencies and the memory of the node and its workers are printed
(``-s``); nothing here is a timed assertion beyond hang-catching bounds.
"""
from __future__ import annotations

import re
import threading
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.action')

import rclpy
from rclpy.executors import SingleThreadedExecutor

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray

from og_interfaces_msgs.action import PlanTrajectory
from og_interfaces_msgs.msg import BeliefTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner.planner import node as planner_node
from og_planner.planner.worker import plan_accepts_progress
from og_planner.ros.processes import wait_until

from action_client import LockedActionClient

TIMEOUT = 60.0


def _rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


@pytest.fixture
def client(ros_context, planner):
    node = rclpy.create_node('workers_cross_client', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.02)
    thread = threading.Thread(target=spin, daemon=True)
    try:
        node.plan = node.create_client(Plan, planner_node.PLAN_SERVICE)
        node.action = LockedActionClient(node, PlanTrajectory, planner_node.PLAN_ACTION)
        node.diagnostics = []
        node.trajectories = []
        node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: node.diagnostics.extend(
                {kv.key: kv.value for kv in s.values} for s in m.status
                if s.name.endswith(': planner')), 10)
        node.create_subscription(BeliefTrajectory, planner_node.TRAJECTORY_TOPIC,
                                 node.trajectories.append, planner_node.LATCHED_QOS)
        thread.start()
        assert node.plan.wait_for_service(timeout_sec=TIMEOUT)
        assert node.action.wait_for_server(timeout_sec=TIMEOUT)
        yield node
    finally:
        stop.set()
        thread.join(timeout=5.0)
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()


def _done(future):
    wait_until(future.done, TIMEOUT, what='a response')
    return future.result()


def test_short_request_answered_during_a_long_goal_then_cancel(planner, client):
    pids = [int(p) for p in re.search(r'pids \[([0-9, ]+)\]', planner.output())
            .group(1).split(',')]
    t0 = time.monotonic()
    idle = _done(client.plan.call_async(Plan.Request(objective='tlqg')))
    idle_latency = time.monotonic() - t0
    assert idle.success, idle.message
    feedback = []
    goal = PlanTrajectory.Goal(objective='og')
    goal.problem.horizon = 1500
    handle = _done(client.action.send_goal_async(goal, feedback_callback=feedback.append))
    assert handle.accepted
    result = handle.get_result_async()
    wait_until(lambda: any(d.get('running solves') == '1' for d in client.diagnostics),
               TIMEOUT, what='the long goal running in a worker')
    latencies = []
    for _ in range(5):
        t0 = time.monotonic()
        response = _done(client.plan.call_async(Plan.Request(objective='tlqg')))
        latencies.append(time.monotonic() - t0)
        assert response.success, response.message
    assert not result.done(), 'the long goal ended before the short requests'
    assert plan_accepts_progress()  # the core reports progress (issue 13)
    wait_until(lambda: feedback, TIMEOUT, what='feedback of the long goal')
    rss = {'node': _rss_mb(planner.pid), 'workers': [_rss_mb(p) for p in pids]}
    print(f'\nK = 7 latency: idle {1e3 * idle_latency:.1f} ms; during a K = 1500 og goal '
          f'{", ".join(f"{1e3 * v:.1f}" for v in latencies)} ms; RSS [MB]: node '
          f'{rss["node"]:.0f}, workers {", ".join(f"{v:.0f}" for v in rss["workers"])}; '
          f'{len(feedback)} feedback messages')
    t0 = time.monotonic()
    _done(handle.cancel_goal_async())
    answer = _done(result)
    print(f'cancel -> result in {1e3 * (time.monotonic() - t0):.1f} ms')
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert answer.result.solver_status == 'canceled'
    wait_until(lambda: any(d.get('canceled requests') == '1'
                           and d.get('worker restarts') == '1' for d in client.diagnostics),
               TIMEOUT, what='the cancel and the restart in /diagnostics')
    assert _done(client.plan.call_async(Plan.Request(objective='tlqg'))).success
    assert all(len(t.beliefs) == 8 for t in client.trajectories)
