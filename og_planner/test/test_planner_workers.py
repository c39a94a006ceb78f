"""The planner node's solver workers, caps and the PlanTrajectory action (issue 13).

In-process ROS tests: a :class:`PlannerNode` (its solver workers are real processes) and a
client node in an rclpy context on a leased ``ROS_DOMAIN_ID``, spun in a background thread;
every wait is bounded and only catches hangs. Caps are set small in the tests. The long
solve is genuinely long, independent of solver speed-ups of T-LQG: the ``og`` objective
(SLSQP over K m = 3000 variables, seconds per iteration) at K = 1500.
"""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.action')

from rclpy.parameter import Parameter  # noqa: E402

from action_msgs.msg import GoalStatus  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from og_interfaces_msgs.action import PlanTrajectory  # noqa: E402
from og_interfaces_msgs.msg import BeliefTrajectory, Landmark  # noqa: E402
from og_interfaces_msgs.srv import Plan  # noqa: E402

from og_planner.planner import node as planner_node  # noqa: E402
from og_planner.planner.budget import estimate_solve_bytes  # noqa: E402
from og_planner.ros.executors import multi_threaded_executor  # noqa: E402
from og_planner.planner.worker import plan_accepts_progress  # noqa: E402
from og_planner.ros.processes import pid_alive, wait_until  # noqa: E402

from action_client import LockedActionClient  # noqa: E402

#: Bound of every wait (catches hangs only; the machine may be loaded).
TIMEOUT = 60.0
#: The long solve: og (SLSQP, dense in K m) at this horizon takes minutes.
LONG_HORIZON = 1500


def _long(msg_type=PlanTrajectory.Goal, **fields):
    request = msg_type(objective='og', **fields)
    request.problem.horizon = LONG_HORIZON
    return request



class Harness:
    """A planner node with ``overrides``, a client node with the service, action and topics."""

    def __init__(self, context, **overrides) -> None:
        self.node = planner_node.PlannerNode(
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.client = rclpy.create_node('workers_test_client', context=context)
        self.plan_client = self.client.create_client(Plan, planner_node.PLAN_SERVICE)
        self.action = LockedActionClient(self.client, PlanTrajectory, planner_node.PLAN_ACTION)
        self.trajectories = []
        self.client.create_subscription(BeliefTrajectory, planner_node.TRAJECTORY_TOPIC,
                                        self.trajectories.append, planner_node.LATCHED_QOS)
        self.executor = multi_threaded_executor(self.node.executor_threads() + 2,
                                                context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()
        assert self.plan_client.wait_for_service(timeout_sec=TIMEOUT)
        assert self.action.wait_for_server(timeout_sec=TIMEOUT)

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def call(self, request, timeout: float = TIMEOUT):
        future = self.plan_client.call_async(request)
        wait_until(future.done, timeout, what='the plan response')
        return future.result()

    def send_goal(self, goal, feedback=None):
        future = self.action.send_goal_async(goal, feedback_callback=feedback)
        wait_until(future.done, TIMEOUT, what='the goal response')
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle):
        future = handle.get_result_async()
        wait_until(future.done, TIMEOUT, what='the goal result')
        return future.result()

    def wait_running(self, count: int = 1) -> None:
        wait_until(lambda: self.node.pool.status()['running'] >= count, TIMEOUT,
                   what=f'{count} solve(s) running in the workers')

    def diagnostics(self) -> dict:
        return {kv.key: kv.value for kv in self.node.diagnostic_status().values}

    def close(self) -> None:
        try:
            self.node.request_stop()
        finally:
            self._stop.set()
            self.thread.join(timeout=TIMEOUT)
            self.executor.shutdown(timeout_sec=TIMEOUT)
            self.action.destroy()
            self.client.destroy_node()
            self.node.destroy_node()


@pytest.fixture
def harness_factory(ros_context):
    made = []

    def make(**overrides) -> Harness:
        made.append(Harness(ros_context, **overrides))
        return made[-1]
    try:
        yield make
    finally:
        pids = []
        for h in made:
            pids += h.node.pool.pids()
            h.close()
        # Every worker ended with its node.
        wait_until(lambda: not any(pid_alive(p) for p in pids), TIMEOUT,
                   what='the solver workers gone')


def _landmarks(count):
    out = []
    for i in range(count):
        lm = Landmark()
        lm.id = i
        lm.position.x, lm.position.y = float(i), 1.0
        out.append(lm)
    return out


def test_caps_refuse_naming_the_field_and_the_cap(harness_factory):
    """Requests beyond the node's caps (small ones, set here) are refused at once."""
    k7 = estimate_solve_bytes(7, 3, 'tlqg')
    h = harness_factory(max_horizon=20, max_landmarks=4, max_initial_guess=10,
                        max_request_bytes=k7 + 1)
    cases = []

    def req(**problem):
        r = Plan.Request()
        for key, value in problem.items():
            setattr(r.problem, key, value)
        return r
    cases.append((req(horizon=21), ['problem.horizon', 'max_horizon = 20']))
    cases.append((req(landmarks=_landmarks(5)), ['problem.landmarks', 'max_landmarks = 4']))
    cases.append((Plan.Request(initial_guess=[0.1] * 12),
                  ['initial_guess', '12 values', 'max_initial_guess = 10']))
    # K = 8 is within max_horizon but its solve is estimated beyond max_request_bytes.
    cases.append((req(horizon=8), ['problem.horizon = 8', f'max_request_bytes = {k7 + 1}']))
    cases.append((Plan.Request(og_measure='x' * 300), ['og_measure', '300 characters']))
    cases.append((Plan.Request(plan_id='a' * 300), ['plan_id', '300 characters']))
    cases.append((req(motion_model='m' * 10**5), ['problem.motion_model', '100000 characters']))
    cases.append((req(start_mean=[0.0] * 4), ['problem.start_mean', '4 values']))
    cases.append((req(process_noise=[0.0] * 10**6), ['problem.process_noise', '1000000 values']))
    cases.append((req(control_bound=1e308), ['problem.control_bound']))
    for request, expected in cases:
        response = h.call(request)
        assert response.solver_status == 'invalid_request', response.message
        assert all(e in response.message for e in expected), (expected, response.message)
        assert len(response.message) < 1000
    # The action refuses the same way (one code path), its goal aborted.
    goal = PlanTrajectory.Goal()
    goal.problem.horizon = 21
    handle = h.send_goal(goal)
    answer = h.result(handle)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.solver_status == 'invalid_request'
    assert 'max_horizon = 20' in answer.result.message
    # Within the caps: served.
    response = h.call(Plan.Request(objective='tlqg'))
    assert response.success, response.message
    assert int(h.diagnostics()['refused requests']) == len(cases) + 1
    # The caps change at run time; the pool's parameters are read-only.
    assert h.node.set_parameters([Parameter('max_horizon', value=7)])[0].successful
    assert 'max_horizon = 7' in h.call(req(horizon=8)).message
    for name, value in (('solver_workers', 3), ('max_queued_requests', 1),
                        ('worker_memory_limit', 2**31)):
        (result,) = h.node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, name
    assert len(h.node.pool.pids()) == 2


def test_a_request_is_answered_while_a_long_solve_runs_and_cancel(harness_factory):
    """A K = 7 request and the parameter services are served during a long solve.

    The long solve is an action goal: its feedback arrives (where the core reports
    progress), cancel ends it canceled, its worker is replaced and nothing is published.
    """
    h = harness_factory()
    feedback = []
    handle = h.send_goal(_long(), feedback=feedback.append)
    h.wait_running(1)
    result_future = handle.get_result_async()
    t0 = time.monotonic()
    response = h.call(Plan.Request(objective='tlqg'))
    latency = time.monotonic() - t0
    assert response.success, response.message
    assert not result_future.done(), 'the long solve ended before the short one'
    print(f'K = 7 answered in {1e3 * latency:.1f} ms during a K = {LONG_HORIZON} og solve')
    params = h.client.create_client(GetParameters, '/planner/get_parameters')
    assert params.wait_for_service(timeout_sec=TIMEOUT)
    future = params.call_async(GetParameters.Request(names=['solver_workers']))
    wait_until(future.done, TIMEOUT, what='get_parameters during the long solve')
    assert future.result().values[0].integer_value == 2
    assert plan_accepts_progress()  # the core reports progress (issue 13)
    wait_until(lambda: feedback, TIMEOUT, what='feedback of the long solve')
    fb = feedback[-1].feedback
    assert fb.iteration >= 0 and fb.elapsed >= 0.0
    busy = h.node.pool.busy_pids()
    assert len(busy) == 1
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, TIMEOUT, what='the cancel response')
    wait_until(result_future.done, TIMEOUT, what='the canceled goal result')
    answer = result_future.result()
    assert answer.status == GoalStatus.STATUS_CANCELED, answer.result.message
    assert answer.result.solver_status == 'canceled' and not answer.result.success
    wait_until(lambda: not pid_alive(busy[0]), TIMEOUT, what='the canceled worker ended')
    values = h.diagnostics()
    assert values['canceled requests'] == '1' and values['worker restarts'] == '1'
    # Only the K = 7 plan was published; the node keeps serving with a fresh worker.
    assert len(h.trajectories) <= 1
    assert all(len(t.beliefs) == 8 for t in h.trajectories)
    assert h.call(Plan.Request(objective='tlqg')).success


def test_busy_refusal_when_the_queue_is_full(harness_factory):
    h = harness_factory(solver_workers=1, max_queued_requests=0)
    handle = h.send_goal(_long())
    h.wait_running(1)
    response = h.call(Plan.Request(objective='tlqg'))
    assert not response.success and response.solver_status == 'busy', response.message
    assert 'solver_workers = 1, max_queued_requests = 0' in response.message
    values = h.diagnostics()
    assert values['busy refusals'] == '1' and values['running solves'] == '1'
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, TIMEOUT, what='the cancel response')
    assert h.result(handle).status == GoalStatus.STATUS_CANCELED
    assert h.call(Plan.Request(objective='tlqg')).success


def test_a_queued_request_waits_for_a_worker(harness_factory):
    """With one worker busy, a second request is queued (not refused) and then served."""
    h = harness_factory(solver_workers=1, max_queued_requests=1)
    handle = h.send_goal(_long())
    h.wait_running(1)
    future = h.plan_client.call_async(Plan.Request(objective='tlqg'))
    wait_until(lambda: h.node.pool.status()['queued'] == 1, TIMEOUT, what='a queued request')
    assert not future.done()
    handle.cancel_goal_async()
    wait_until(future.done, TIMEOUT, what='the queued request served')
    assert future.result().success, future.result().message
    # A queued goal canceled before it reached a worker ends canceled, unsolved.
    first = h.send_goal(_long())
    h.wait_running(1)
    second = h.send_goal(_long())
    wait_until(lambda: h.node.pool.status()['queued'] == 1, TIMEOUT, what='a queued goal')
    second.cancel_goal_async()
    answer = h.result(second)
    assert answer.status == GoalStatus.STATUS_CANCELED
    assert 'while queued' in answer.result.message, answer.result.message
    first.cancel_goal_async()
    assert h.result(first).status == GoalStatus.STATUS_CANCELED


def test_time_limit_backstop_abandons_an_overrunning_solve(harness_factory):
    """Objective og at K = 1500: one SLSQP iteration takes longer than the 0.3 s limit.

    The core checks its deadline between evaluations only; the node abandons the solve
    after 1.04 T + 15 ms, answers "time_limit" saying no plan was produced, and replaces
    the worker.
    """
    h = harness_factory()
    response = h.call(_long(Plan.Request, time_limit=0.3))
    assert not response.success and response.solver_status == 'time_limit', response.message
    assert 'no plan was produced' in response.message, response.message
    values = h.diagnostics()
    assert values['time-limit kills'] == '1' and values['worker restarts'] == '1'
    assert h.trajectories == []


def test_a_killed_worker_is_replaced_and_the_node_keeps_serving(harness_factory):
    """A worker killed mid-solve (as by the OOM killer): the request fails with the reason."""
    h = harness_factory()
    future = h.plan_client.call_async(_long(Plan.Request))
    h.wait_running(1)
    (pid,) = h.node.pool.busy_pids()
    os.kill(pid, signal.SIGKILL)
    wait_until(future.done, TIMEOUT, what='the answer of the killed solve')
    response = future.result()
    assert not response.success and response.solver_status == 'failed'
    assert 'SIGKILL' in response.message and 'replaced' in response.message, response.message
    values = h.diagnostics()
    assert values['worker deaths'] == '1' and values['worker restarts'] == '1'
    assert h.call(Plan.Request(objective='tlqg')).success


def test_memory_error_in_a_worker_is_reported(harness_factory):
    """A solve beyond worker_memory_limit ends in the worker's MemoryError, reported."""
    h = harness_factory(worker_memory_limit=700 * 2**20, max_request_bytes=2**40)
    response = h.call(_long(Plan.Request, max_iterations=1))
    assert not response.success and response.solver_status == 'failed', response.message
    assert 'out of memory' in response.message and 'MemoryError' in response.message
    assert 'planner error' not in response.message
    assert h.call(Plan.Request(objective='tlqg')).success


def test_request_stop_abandons_a_solve_and_publishes_nothing(harness_factory):
    """Stop mid-solve: the request is answered at once ("shutting down"), workers ended."""
    h = harness_factory()
    future = h.plan_client.call_async(_long(Plan.Request))
    h.wait_running(1)
    pids = h.node.pool.pids()
    h.node.request_stop()
    wait_until(future.done, TIMEOUT, what='the abandoned request answered')
    response = future.result()
    assert not response.success and response.solver_status == 'failed'
    assert 'shutting down' in response.message, response.message
    response = h.call(Plan.Request(objective='initial'))
    assert not response.success and 'shutting down' in response.message
    wait_until(lambda: not any(pid_alive(p) for p in pids), TIMEOUT, what='the workers ended')
    assert h.trajectories == []


#: Extreme values inside the validated ranges (core/problem.py): positions and variances
#: at +-1e6, the smallest measurement noise 1e-30, the largest control bound.
_EXTREMES = {
    'start_mean': ([-1.5, -0.5], [1e6, 1e6], [-1e6, 1e6]),
    'goal': ([-1.0, 2.25], [1e6, 1e6], [-1e6, -1e6]),
    'landmarks': ([(0.2, 0.0), (0.5, 0.3), (2.0, 1.0)], [(1e6, -1e6), (0.0, 1e6), (-1e6, 0.0)],
                  [(0.0, 0.0), (1e-9, 0.0), (0.0, 1e-9)]),
    'measurement_noise': (0.1, 1e6, 1e-30),
    'distance_noise_coeff': (0.0, 1e6),
    'initial_covariance': (0.025, 1e6, 1e-30),
    'process_noise': (0.3, 1e6, 1e-30),
    'control_bound': (0.8, 1e6, 1e-6),
    'goal_radius': (0.1, 1e6, 1e-6),
    'control_weight': (0.0, 1e6),
}


def _extreme_request(rng, horizon, objective):
    import numpy as np
    request = Plan.Request(objective=objective, max_iterations=5, time_limit=20.0)
    p = request.problem
    p.horizon = horizon
    pick = {k: v[rng.integers(len(v))] for k, v in _EXTREMES.items()}
    p.start_mean, p.goal = pick['start_mean'], pick['goal']
    p.landmarks = []
    for i, (x, y) in enumerate(pick['landmarks']):
        lm = Landmark()
        lm.id = i
        lm.position.x, lm.position.y = x, y
        p.landmarks.append(lm)
    for name in ('initial_covariance', 'process_noise', 'control_weight'):
        setattr(p, name, (pick[name] * np.eye(2)).reshape(-1).tolist())
    for name in ('measurement_noise', 'distance_noise_coeff', 'control_bound', 'goal_radius'):
        setattr(p, name, float(pick[name]))
    p.observation_model = ('range', 'range_squared', 'bearing')[rng.integers(3)]
    return request


def test_extreme_in_range_values_never_end_in_a_planner_error(harness_factory):
    """Fuzz the node with extreme values that pass validation (seeded).

    Each request is refused naming a request field or answered by the solver; none ends
    in "planner error" (an OverflowError, MemoryError, FloatingPointError escaping the
    core) and none is refused naming an internal quantity (e.g. the innovation matrix
    ``S`` of a numerically singular update). The horizon at the cap (K = 10000) is
    refused at once by the memory budget for every objective.
    """
    import numpy as np
    h = harness_factory()
    rng = np.random.default_rng(13)
    fields = ('problem.', 'objective', 'og_measure', 'initial_guess', 'time_limit')
    answered = 0
    for i in range(40):
        objective = ('tlqg', 'og', 'sfim', 'lin_aware', 'initial')[i % 5]
        horizon = (1, 7, 30)[rng.integers(3)] if i < 35 else 3000
        if horizon == 3000:
            objective = 'initial'
        response = h.call(_extreme_request(rng, horizon, objective))
        message = response.message
        for bad in ('planner error', 'OverflowError', 'MemoryError', 'FloatingPointError'):
            assert bad not in message, message
        if response.solver_status == 'invalid_request':
            assert message.startswith('invalid request: ')
            assert message[len('invalid request: '):].startswith(fields), message
        else:
            answered += 1
    assert answered >= 10
    # K = 10000: the dense single-shooting solvers do not fit the default budget; an
    # evaluation (and T-LQG's stage-wise interior point) are O(K) and do.
    for objective in ('og', 'lin_aware'):
        request = Plan.Request(objective=objective)
        request.problem.horizon = 10000
        response = h.call(request)
        assert response.solver_status == 'invalid_request', response.message
        assert 'max_request_bytes' in response.message, response.message
    request = Plan.Request(objective='initial')
    request.problem.horizon = 10000
    response = h.call(request)
    assert response.solver_status == 'evaluated', response.message


def test_the_action_has_the_service_fields():
    """PlanTrajectory's goal is Plan's request and its result Plan's response, field by field."""
    assert PlanTrajectory.Goal.get_fields_and_field_types() == \
        Plan.Request.get_fields_and_field_types()
    assert PlanTrajectory.Result.get_fields_and_field_types() == \
        Plan.Response.get_fields_and_field_types()
    assert PlanTrajectory.Feedback.get_fields_and_field_types() == {
        'iteration': 'uint32', 'objective': 'double', 'kkt_error': 'double',
        'elapsed': 'double'}


def test_worker_memory_limit_has_a_floor():
    """A worker_memory_limit below what the smallest solve needs is refused, naming it.

    (Before: 300 MB was accepted and the worker spun in OpenBLAS's allocation retries, the
    request never answered; at 250 MB every request failed "worker died (EOFError)".)
    """
    from og_planner.core.models.errors import ProblemError
    from og_planner.core.models.scenarios import load_scenario
    from og_planner.planner.settings import MIN_WORKER_MEMORY_LIMIT, settings_from_parameters
    base = load_scenario('paper_range_squared')
    for value in (1, 250_000_000, 300_000_000, MIN_WORKER_MEMORY_LIMIT - 1):
        with pytest.raises(ProblemError, match='worker_memory_limit') as err:
            settings_from_parameters({'worker_memory_limit': value}, base)
        assert str(MIN_WORKER_MEMORY_LIMIT) in str(err.value)
    for value in (0, MIN_WORKER_MEMORY_LIMIT):
        assert settings_from_parameters(
            {'worker_memory_limit': value}, base).pool['worker_memory_limit'] == value


def test_a_worker_that_cannot_solve_within_its_limit_does_not_start():
    """Below the floor (pool built directly): the pool's start says so, naming the limit.

    The worker solves the smallest problem before it says ready (``warm_up``), so a limit
    too small ends the start-up with the reason, never a request with silence.
    """
    from og_planner.planner.workers import WorkerPool, WorkerStartError
    pool = WorkerPool(1, 0, 250_000_000)
    try:
        t0 = time.monotonic()
        with pytest.raises(WorkerStartError, match='worker_memory_limit = 250000000'):
            pool.start(timeout=60.0)
        assert time.monotonic() - t0 < 60.0
    finally:
        pool.stop()
