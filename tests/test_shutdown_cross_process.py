"""SIGINT/SIGTERM end tracker_node and sim_robot_node cleanly at any moment (issue 9).

The two installed executables run as separate processes on the test's leased domain; an
in-process client plans with the core library and drives the tracker's ``execute``
action. Each node is signalled while idle, while the tracker waits inside an execution (the
robot stopped with SIGSTOP, so the tracker is in its reset wait), and while executions run
back to back: every process exits with code 0, prints no ``Traceback``, and an execution
interrupted by the tracker's shutdown is aborted (the client gets a result), not left
pending.
"""
from __future__ import annotations

import signal
import time

import pytest

pytest.importorskip('og_interfaces_msgs.action')

from og_planner.ros.processes import ExecutableNotFoundError, find_executable

try:
    find_executable('og_planner', 'tracker_node')
    find_executable('sim_robot', 'sim_robot_node')
except ExecutableNotFoundError as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

SCENARIO = 'paper_range_squared'


class Client:
    """Action client, robot_info and feedback, spun by a single-threaded executor."""

    def __init__(self, context, timeout: float) -> None:
        import rclpy
        from action_client import LockedActionClient
        from rclpy.executors import SingleThreadedExecutor

        from og_interfaces_msgs.action import Execute
        from og_interfaces_msgs.msg import RobotInfo
        from og_planner.tracker.node import ROBOT_INFO_QOS

        self.timeout = timeout
        self.node = rclpy.create_node('shutdown_test_client', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.action = LockedActionClient(self.node, Execute, 'execute')
        self.infos = []
        self.feedback = []
        self.node.create_subscription(RobotInfo, 'robot_info', self.infos.append,
                                      ROBOT_INFO_QOS)
        self.Goal = Execute.Goal

    def spin_until(self, predicate, what: str, timeout: float = None):
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            assert time.monotonic() < deadline, f'waited {timeout:g} s for {what}'
            self.executor.spin_once(timeout_sec=0.02)

    def wait_ready(self) -> None:
        assert self.action.wait_for_server(timeout_sec=self.timeout), \
            f'waited {self.timeout:g} s for the execute action server'
        self.spin_until(lambda: self.infos and self.infos[-1].ready,
                        'the robot\'s ready signal (robot_info)')

    def send(self, plan_msg):
        future = self.action.send_goal_async(
            self.Goal(plan=plan_msg), feedback_callback=lambda fb: self.feedback.append(fb))
        self.spin_until(future.done, 'the goal response')
        return future.result()

    def result(self, handle):
        future = handle.get_result_async()
        self.spin_until(future.done, 'the execute result')
        return future.result()

    def set_parameters(self, node: str, **values):
        """Set parameters of ``node`` through its service (``ros2 param set``): results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters, f'/{node}/set_parameters')
        try:
            assert client.wait_for_service(timeout_sec=self.timeout)
            future = client.call_async(SetParameters.Request(parameters=[
                Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]))
            self.spin_until(future.done, f'{node}/set_parameters')
            return future.result().results
        finally:
            self.node.destroy_client(client)

    def destroy(self) -> None:
        self.action.destroy()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


@pytest.fixture
def plan_msg():
    from og_planner.ros.conversions import trajectory_to_msg
    from og_planner.core.planning.plan_result import evaluate
    from og_planner.core.models.scenarios import load_scenario

    problem = load_scenario(SCENARIO).validate()
    result = evaluate(problem, problem.initial_guess())
    return trajectory_to_msg(problem, result.states, result.evolution.P_post, result.controls,
                             'initial')


@pytest.fixture
def graph(ros_context, ros_domain_id, node_processes, tmp_path, graph_timeouts):
    """sim_robot_node and tracker_node (reset before each execution), and a client."""
    from og_planner.core.models.scenarios import load_scenario
    from og_planner.demo.graph import write_params_file
    from og_planner.ros.processes import start_node

    params = write_params_file(load_scenario(SCENARIO), tmp_path / 'params.yaml', {
        'sim_robot': {'mode': 'lockstep'},
        'tracker': {**graph_timeouts['tracker'], 'reset_robot_on_execute': True},
    })
    args = ['--ros-args', '--params-file', str(params)]
    robot = start_node('sim_robot', 'sim_robot_node', ros_domain_id, args,
                       tmp_path / 'sim_robot_node.log')
    node_processes.append(robot)
    tracker = start_node('og_planner', 'tracker_node', ros_domain_id, args,
                         tmp_path / 'tracker_node.log')
    node_processes.append(tracker)
    client = Client(ros_context, graph_timeouts['timeout'])
    try:
        client.wait_ready()
        yield client, robot, tracker
    finally:
        client.destroy()


def _signal_and_wait(proc, sig: int, timeout: float = 30.0) -> int:
    proc.popen.send_signal(sig)
    return proc.popen.wait(timeout=timeout)


def _assert_clean(proc, code: int) -> None:
    out = proc.output()
    assert code == 0, f'{proc.name} exited with {code}:\n{out[-3000:]}'
    assert 'Traceback' not in out, f'{proc.name} printed a traceback:\n{out[-3000:]}'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_idle_nodes_exit_cleanly(graph, sig):
    _client, robot, tracker = graph
    _assert_clean(tracker, _signal_and_wait(tracker, sig))
    _assert_clean(robot, _signal_and_wait(robot, sig))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_tracker_signalled_inside_an_execution(graph, plan_msg, sig):
    """The robot is frozen: the tracker waits for the reset answer when the signal comes."""
    client, robot, tracker = graph
    robot.popen.send_signal(signal.SIGSTOP)
    try:
        handle = client.send(plan_msg)
        assert handle.accepted
        result_future = handle.get_result_async()
        # The execution started (status executing) before the signal.
        client.spin_until(lambda: handle.status == 2, 'the goal to be executing')  # EXECUTING
        tracker.popen.send_signal(sig)
        client.spin_until(result_future.done, 'the result of the interrupted execution')
        result = result_future.result().result
        assert not result.success and 'shutting down' in result.message, result.message
        _assert_clean(tracker, tracker.popen.wait(timeout=30.0))
    finally:
        robot.popen.send_signal(signal.SIGCONT)
    # The robot answers the pending reset of a client that is gone, then is signalled.
    _assert_clean(robot, _signal_and_wait(robot, sig))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_nodes_signalled_while_executions_run(graph, plan_msg, sig):
    """Executions back to back; both nodes get the signal after some steps of the third."""
    client, robot, tracker = graph
    for _ in range(2):
        result = client.result(client.send(plan_msg)).result
        assert result.success, result.message
    before = len(client.feedback)
    handle = client.send(plan_msg)
    assert handle.accepted
    client.spin_until(lambda: len(client.feedback) >= before + 2, 'two steps of feedback')
    robot.popen.send_signal(sig)
    tracker.popen.send_signal(sig)
    _assert_clean(robot, robot.popen.wait(timeout=30.0))
    _assert_clean(tracker, tracker.popen.wait(timeout=30.0))


@pytest.fixture
def long_plan_msg():
    """Return a horizon-300 ``initial`` plan (an execution long enough to signal inside)."""
    from og_planner.ros.conversions import trajectory_to_msg
    from og_planner.core.models.problem import straight_line_controls
    from og_planner.core.planning.plan_result import evaluate
    from og_planner.core.models.scenarios import load_scenario

    problem = load_scenario(SCENARIO).copy(horizon=300, initial_controls=None)
    problem = problem.copy(initial_controls=straight_line_controls(problem).tolist())
    result = evaluate(problem, problem.initial_guess())
    return trajectory_to_msg(problem, result.states, result.evolution.P_post, result.controls,
                             'initial')


def test_wedging_parameters_refused_and_sigint_mid_execution_within_one_second(
        graph, plan_msg, long_plan_msg):
    """Issue 19: accepted IEKF parameters wedged the tracker; SIGINT did not stop it.

    On main ``iekf_max_iterations`` 4611686018427387904 (or 1e6) and ``iekf_tolerance``
    5e-324 (or 1e-20) were accepted at run time: the next goal aborted with a false reason,
    a core spun at 100 % and SIGINT did not end the node within 20 s. Now they are refused
    naming the parameter; at the caps (1000 iterations, 1e-15) a goal runs, a failing goal
    (the robot frozen: no measurement) leaves the tracker ready for the next one, and SIGINT
    in the middle of an execution ends the node within 1 s (exit 0, no traceback) after
    sending the aborted result.
    """
    client, robot, tracker = graph
    for name, value in (('iekf_max_iterations', 4611686018427387904),
                        ('iekf_max_iterations', 1000000), ('iekf_tolerance', 5e-324),
                        ('iekf_tolerance', 1e-20)):
        (result,) = client.set_parameters('tracker', **{name: value})
        assert not result.successful and name in result.reason, (name, value, result.reason)
    results = client.set_parameters('tracker', filter='iekf', iekf_max_iterations=1000,
                                    iekf_tolerance=1e-15, measurement_timeout=1.0)
    assert all(r.successful for r in results), [r.reason for r in results]
    start = time.monotonic()
    result = client.result(client.send(plan_msg)).result
    print(f'\nIEKF at its caps: K = 7 executed in {time.monotonic() - start:.2f} s')
    assert result.filter == 'iekf' and len(result.executed_beliefs) == 8, result.message
    # A failing goal (the robot frozen after its reset: no measurement), then a good one.
    robot.popen.send_signal(signal.SIGSTOP)
    try:
        handle = client.send(plan_msg)
        assert handle.accepted
        failed = client.result(handle).result
        assert not failed.success and 'reset_robot did not answer' in failed.message, \
            failed.message
    finally:
        robot.popen.send_signal(signal.SIGCONT)
    result = client.result(client.send(plan_msg)).result
    assert len(result.executed_beliefs) == 8, result.message
    # SIGINT while a long execution runs.
    before = len(client.feedback)
    handle = client.send(long_plan_msg)
    assert handle.accepted
    result_future = handle.get_result_async()
    client.spin_until(lambda: len(client.feedback) >= before + 3, 'three steps of feedback')
    start = time.monotonic()
    tracker.popen.send_signal(signal.SIGINT)
    code = tracker.popen.wait(timeout=30.0)
    elapsed = time.monotonic() - start
    print(f'SIGINT mid-execution (step {client.feedback[-1].feedback.step}): exit {code} in '
          f'{elapsed:.3f} s')
    _assert_clean(tracker, code)
    assert elapsed <= 1.0, elapsed
    client.spin_until(result_future.done, 'the result of the interrupted execution')
    result = result_future.result().result
    assert not result.success and 'shutting down' in result.message, result.message
