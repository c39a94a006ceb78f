"""Cross-process: the installed planner_node answers every request of a burst (issue 19).

Every ``plan`` request and every ``plan_trajectory`` goal gets an answer — a plan,
``busy`` (its queue, ``max_queued_requests``, is full) or a refusal with a reason — never
silence. Before, the service's and the action's request queues had rclpy's default depth
(10): a burst of 100 async requests from one client got 10 answers and 90 never. The
node's services now hold :data:`og_planner.planner.node.REQUEST_QUEUE_DEPTH` requests, so
the node, not the middleware, decides.

The clients here use the same depth for their own side (a client's response queue is the
client's: rclpy's default 10 can drop the answers of a burst that arrive before the client
takes them, which no server can prevent). Every wait is bounded; the latencies are printed
(``-s``).
"""
from __future__ import annotations

import collections
import threading
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.action')

import rclpy
from rclpy.executors import MultiThreadedExecutor

from og_interfaces_msgs.action import PlanTrajectory
from og_interfaces_msgs.srv import Plan

from og_planner.planner import node as planner_node
from og_planner.ros.processes import wait_until

from action_client import LockedActionClient

#: Bound on the whole burst's answers [s] (hang-catching; the measured figures are ~1 s).
TIMEOUT = 60.0
#: The statuses an answer of the default problem may have under load.
ANSWERS = {'converged', 'busy'}


class Clients:
    """``count`` client nodes (plan service and action clients) spun in a thread."""

    def __init__(self, context, count: int) -> None:
        qos = planner_node.REQUEST_QOS
        self.nodes = [rclpy.create_node(f'burst_client_{i}', context=context)
                      for i in range(count)]
        self.plans = [n.create_client(Plan, planner_node.PLAN_SERVICE, qos_profile=qos)
                      for n in self.nodes]
        self.actions = [LockedActionClient(n, PlanTrajectory, planner_node.PLAN_ACTION,
                                     goal_service_qos_profile=qos,
                                     result_service_qos_profile=qos,
                                     cancel_service_qos_profile=qos) for n in self.nodes]
        self.executor = MultiThreadedExecutor(num_threads=4, context=context)
        for n in self.nodes:
            self.executor.add_node(n)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=5.0)
        for n in self.nodes:
            n.destroy_node()


@pytest.fixture
def clients(ros_context, planner):
    c = Clients(ros_context, 8)
    try:
        for plan, action in zip(c.plans, c.actions):
            assert plan.wait_for_service(timeout_sec=TIMEOUT)
            assert action.wait_for_server(timeout_sec=TIMEOUT)
        yield c
    finally:
        c.close()


def _burst(plans, per_client: int):
    """Send ``per_client`` async requests from each client at once; wait for all answers."""
    t0 = time.monotonic()
    answered = {}
    futures = []
    for plan in plans:
        for _ in range(per_client):
            future = plan.call_async(Plan.Request(objective='tlqg'))
            index = len(futures)
            future.add_done_callback(
                lambda _f, i=index: answered.setdefault(i, time.monotonic() - t0))
            futures.append(future)
    try:
        wait_until(lambda: all(f.done() for f in futures), TIMEOUT, what='every answer')
    except Exception:
        pass  # reported below with the counts
    statuses = collections.Counter(f.result().solver_status if f.done() else 'UNANSWERED'
                                   for f in futures)
    return futures, statuses, answered


def test_every_plan_request_of_a_burst_is_answered(clients):
    # 100 async requests from one client.
    futures, statuses, answered = _burst(clients.plans[:1], 100)
    print(f'\n1 client x 100: {dict(statuses)}; last answer after '
          f'{max(answered.values()):.2f} s')
    assert sum(statuses.values()) == 100 and set(statuses) <= ANSWERS, dict(statuses)
    for f in futures:
        response = f.result()
        assert response.success == (response.solver_status == 'converged'), response.message
        if response.solver_status == 'busy':
            assert 'busy' in response.message and 'max_queued' in response.message
    # 8 clients at once, 25 requests each.
    futures, statuses, answered = _burst(clients.plans, 25)
    print(f'8 clients x 25: {dict(statuses)}; last answer after '
          f'{max(answered.values()):.2f} s')
    assert sum(statuses.values()) == 200 and set(statuses) <= ANSWERS, dict(statuses)
    # The node serves on: a single request after the bursts gets a plan.
    futures, statuses, _ = _burst(clients.plans[:1], 1)
    assert statuses == {'converged': 1}, futures[0].result().message


def test_every_goal_of_a_burst_is_answered(clients):
    action = clients.actions[0]
    t0 = time.monotonic()
    goals = [action.send_goal_async(PlanTrajectory.Goal(objective='tlqg')) for _ in range(50)]
    try:
        wait_until(lambda: all(g.done() for g in goals), TIMEOUT, what='every goal response')
    except Exception:
        pass
    answered = sum(g.done() for g in goals)
    assert answered == 50, f'{50 - answered} of 50 goal requests never answered'
    accepted = [g.result() for g in goals if g.result().accepted]
    results = [h.get_result_async() for h in accepted]
    try:
        wait_until(lambda: all(r.done() for r in results), TIMEOUT, what='every result')
    except Exception:
        pass
    statuses = collections.Counter(r.result().result.solver_status if r.done()
                                   else 'NO RESULT' for r in results)
    print(f'\n50 goals: {len(accepted)} accepted, {50 - len(accepted)} rejected; results '
          f'{dict(statuses)} after {time.monotonic() - t0:.2f} s')
    assert set(statuses) <= ANSWERS, dict(statuses)
