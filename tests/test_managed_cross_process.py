"""Cross-process: the managed (lifecycle) planner and its start-up parameters (issue 17).

* ``autostart: false``: the installed ``planner_node`` comes up unconfigured; the standard
  lifecycle services (``/planner/change_state``, ``/planner/get_state``, lifecycle_msgs)
  drive it through configure / activate / deactivate / cleanup / shutdown, and each state
  serves what it should: nothing (unconfigured), refusals naming the state (inactive),
  plans (active); shutdown ends the process with exit code 0.
* ``autostart: false`` with an invalid start-up value: the configure transition fails
  (the node stays unconfigured, the reason in its log); with ``autostart`` true the process
  exits 1 with the reason (as ``tests/test_node_start_cross_process.py`` checks).
* A parameter file may set any ``horizon`` without ``initial_path`` (a straight line),
  and ``initial_path: []`` works (rcl cannot type an empty list).
* A time-limited answer carries the real iterations and solve time.
"""
from __future__ import annotations

import math

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('lifecycle_msgs.srv')

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor

from og_interfaces_msgs.srv import Plan

from og_planner.planner import node as planner_node
from og_planner.ros.processes import (
    wait_until,
)

TIMEOUT = 60.0


class Lifecycle:
    """A client of one node's lifecycle services and of any other service (bounded waits)."""

    def __init__(self, context, node_name: str, proc) -> None:
        self.node = rclpy.create_node(f'lifecycle_probe_{node_name}', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.proc = proc
        self.name = node_name
        self.change = self.node.create_client(ChangeState, f'/{node_name}/change_state')
        self.get = self.node.create_client(GetState, f'/{node_name}/get_state')

    def call(self, client, request, timeout: float = TIMEOUT):
        assert client.wait_for_service(timeout_sec=timeout), \
            f'{client.srv_name} not served\n{self.proc.output()[-3000:]}'
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f'{client.srv_name}: no answer\n{self.proc.output()[-3000:]}'
        return future.result()

    def state(self) -> str:
        return self.call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return self.call(self.change, request).success

    def served(self, service: str) -> bool:
        """Whether the node (in the root namespace) serves ``service`` (not: a client)."""
        try:
            names = self.node.get_service_names_and_types_by_node(self.name, '/')
        except rclpy.node.NodeNameNonExistentError:
            return False
        return any(name == service for name, _ in names)

    def destroy(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def _exit_code(proc, timeout=TIMEOUT) -> int:
    wait_until(lambda: not proc.running(), timeout, what=f'{proc.name} to exit')
    return proc.popen.returncode


def test_planner_lifecycle_serves_per_state(ros_context, start_installed, tmp_path):
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner.log', ['-p', 'autostart:=false', '-p',
                                             'solver_workers:=1'])
    life = Lifecycle(ros_context, 'planner', proc)
    plan = life.node.create_client(Plan, '/plan')
    try:
        assert life.state() == 'unconfigured'
        assert not life.served('/plan')
        assert life.transition(Transition.TRANSITION_CONFIGURE), proc.output()[-3000:]
        assert life.state() == 'inactive'
        answer = life.call(plan, Plan.Request(objective='tlqg'))
        assert not answer.success and answer.solver_status == planner_node.INACTIVE, answer
        assert 'ros2 lifecycle set /planner activate' in answer.message, answer.message

        assert life.transition(Transition.TRANSITION_ACTIVATE), proc.output()[-3000:]
        assert life.state() == 'active'
        answer = life.call(plan, Plan.Request(objective='tlqg'))
        assert answer.success and answer.solver_status == 'converged', answer.message

        assert life.transition(Transition.TRANSITION_DEACTIVATE)
        assert life.state() == 'inactive'
        answer = life.call(plan, Plan.Request(objective='tlqg'))
        assert answer.solver_status == planner_node.INACTIVE, answer
        assert proc.running(), proc.output()[-3000:]

        assert life.transition(Transition.TRANSITION_CLEANUP)
        assert life.state() == 'unconfigured'
        wait_until(lambda: not life.served('/plan'), TIMEOUT, what='/plan withdrawn')
        # Configured and activated again: serves again (the parameters kept).
        assert life.transition(Transition.TRANSITION_CONFIGURE), proc.output()[-3000:]
        assert life.transition(Transition.TRANSITION_ACTIVATE)
        answer = life.call(plan, Plan.Request(objective='tlqg'))
        assert answer.success, answer.message

        assert life.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert _exit_code(proc) == 0, proc.output()[-3000:]
        assert 'finalized' in proc.output()
        assert 'Traceback' not in proc.output(), proc.output()[-3000:]
    finally:
        life.destroy()


def test_invalid_start_up_value_fails_configure(ros_context, start_installed, tmp_path):
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner.log', ['-p', 'autostart:=false', '-p',
                                             'goal_radius:=-1.0'])
    life = Lifecycle(ros_context, 'planner', proc)
    try:
        assert life.state() == 'unconfigured'
        assert not life.transition(Transition.TRANSITION_CONFIGURE)
        assert life.state() == 'unconfigured'
        wait_until(lambda: 'configure failed' in proc.output(), TIMEOUT,
                   what='the logged reason')
        assert 'goal_radius' in proc.output(), proc.output()[-3000:]
        assert proc.running()
        assert life.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert _exit_code(proc) == 0, proc.output()[-3000:]
    finally:
        life.destroy()
    # With autostart (the default) the same value ends the process: exit code 1, the reason.
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner2.log', ['-p', 'goal_radius:=-1.0'])
    assert _exit_code(proc) == 1, proc.output()[-3000:]
    assert 'goal_radius' in proc.output() and 'Traceback' not in proc.output()


@pytest.mark.parametrize('lines, horizon, straight', [
    (['    horizon: 12'], 12, True),                         # no initial_path: a straight line
    (['    initial_path: []'], 7, True),                     # rcl cannot type [] by itself
    (['    horizon: 5', '    initial_path: []'], 5, True),
    (['    horizon: 4', '    initial_path: [0.125, 0.6875, 0.125, 0.6875, 0.125, 0.6875, '
      '0.125, 0.6875]'], 4, False),
])
def test_any_horizon_and_an_empty_initial_path(lines, horizon, straight, ros_context,
                                               start_installed, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n' + '\n'.join(lines)
                      + '\n    solver_workers: 1\n')
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner.log', ['--params-file', str(params)])
    life = Lifecycle(ros_context, 'planner', proc)
    plan = life.node.create_client(Plan, '/plan')
    try:
        answer = life.call(plan, Plan.Request(objective='initial'))
        assert len(answer.trajectory.beliefs) == horizon + 1, answer.message
        assert f'K = {horizon}' in proc.output(), proc.output()[-3000:]
        assert ('initial path straight' in proc.output()) == straight, proc.output()[-3000:]
    finally:
        life.destroy()


def test_time_limited_answer_carries_iterations_and_solve_time(ros_context, start_installed,
                                                               tmp_path):
    """K = 10000 under a 2 s limit (issue 17): the answer says how far the solve got.

    The core honours the limit inside its iterations but then evaluates the final controls
    (about 0.5 s at K = 10000), so the node's backstop ends the worker: that answer used to
    carry ``iterations`` 0 and ``solve_time`` 0.
    """
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner.log', ['-p', 'solver_workers:=1'])
    life = Lifecycle(ros_context, 'planner', proc)
    plan = life.node.create_client(Plan, '/plan')
    try:
        request = Plan.Request(objective='tlqg', time_limit=2.0)
        request.problem.horizon = 10000
        answer = life.call(plan, request, timeout=2 * TIMEOUT)
        assert answer.solver_status == planner_node.TIME_LIMIT, answer.message
        assert answer.iterations >= 1, answer.message
        assert math.isfinite(answer.solve_time) and 1.9 <= answer.solve_time <= 5.0, \
            (answer.solve_time, answer.message)
        assert f'{answer.iterations} iterations' in answer.message, answer.message
    finally:
        life.destroy()


def test_tracker_parameters_carry_their_ranges(ros_context, start_installed, tmp_path):
    """``ros2 param describe /tracker <number>`` shows its range (the describe service)."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters
    from og_planner.tracker.parameters import PARAMETER_SPECS
    numbers = [s for s in PARAMETER_SPECS if s.kind in ('double', 'integer')]
    proc = start_installed('og_planner', 'tracker_node', ros_context.get_domain_id(),
                  tmp_path / 'tracker.log')
    life = Lifecycle(ros_context, 'tracker', proc)
    try:
        describe = life.node.create_client(DescribeParameters, '/tracker/describe_parameters')
        answer = life.call(describe, DescribeParameters.Request(names=[s.name for s in numbers]))
        assert len(answer.descriptors) == len(numbers) >= 20
        for spec, descriptor in zip(numbers, answer.descriptors):
            ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
            assert len(ranges) == 1, (spec.name, descriptor)
            assert (ranges[0].from_value, ranges[0].to_value) == pytest.approx(spec.range)
            integer = descriptor.type == ParameterType.PARAMETER_INTEGER
            assert integer == (spec.kind == 'integer'), (spec.name, descriptor.type)
            assert descriptor.additional_constraints.startswith('in '), spec.name
            assert spec.description and descriptor.description == spec.description
    finally:
        life.destroy()


def _send_goal(life, client):
    """Send an empty ``execute`` goal; return whether it was accepted."""
    from og_interfaces_msgs.action import Execute
    assert client.wait_for_server(timeout_sec=TIMEOUT), life.proc.output()[-3000:]
    future = client.send_goal_async(Execute.Goal())
    life.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
    assert future.done(), life.proc.output()[-3000:]
    return future.result().accepted


def test_tracker_lifecycle_serves_per_state(ros_context, start_installed, tmp_path):
    from action_client import LockedActionClient
    from og_interfaces_msgs.action import Execute
    proc = start_installed('og_planner', 'tracker_node', ros_context.get_domain_id(),
                  tmp_path / 'tracker.log', ['-p', 'autostart:=false'])
    life = Lifecycle(ros_context, 'tracker', proc)
    client = LockedActionClient(life.node, Execute, '/execute')
    try:
        assert life.state() == 'unconfigured'
        assert not life.served('/execute/_action/send_goal')
        assert life.transition(Transition.TRANSITION_CONFIGURE), proc.output()[-3000:]
        assert life.state() == 'inactive'
        assert not _send_goal(life, client)
        wait_until(lambda: 'execute goal rejected: /tracker is inactive, not active'
                   in proc.output(), TIMEOUT, what='the inactive refusal')
        assert 'ros2 lifecycle set /tracker activate' in proc.output()

        assert life.transition(Transition.TRANSITION_ACTIVATE)
        assert life.state() == 'active'
        # Active: the goal is judged (no plan was published: rejected for that reason).
        assert not _send_goal(life, client)
        wait_until(lambda: proc.output().count('execute goal rejected') == 2, TIMEOUT,
                   what='the active refusal')
        last = proc.output().split('execute goal rejected')[-1]
        assert 'not active' not in last.splitlines()[0], last[:500]

        assert life.transition(Transition.TRANSITION_DEACTIVATE)
        assert life.transition(Transition.TRANSITION_CLEANUP)
        assert life.state() == 'unconfigured'
        wait_until(lambda: not life.served('/execute/_action/send_goal'), TIMEOUT,
                   what='execute withdrawn')
        assert life.transition(Transition.TRANSITION_CONFIGURE), proc.output()[-3000:]
        assert life.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
        assert _exit_code(proc) == 0, proc.output()[-3000:]
        assert 'Traceback' not in proc.output(), proc.output()[-3000:]
    finally:
        client.destroy()
        life.destroy()


def test_deactivate_abandons_a_solve_in_progress(ros_context, start_installed, tmp_path):
    """A long solve running when the planner is deactivated is answered ``inactive`` at once."""
    proc = start_installed('og_planner', 'planner_node', ros_context.get_domain_id(),
                  tmp_path / 'planner.log', ['-p', 'solver_workers:=1'])
    life = Lifecycle(ros_context, 'planner', proc)
    plan = life.node.create_client(Plan, '/plan')
    try:
        from diagnostic_msgs.msg import DiagnosticArray
        running = []
        life.node.create_subscription(
            DiagnosticArray, '/diagnostics', lambda msg: running.extend(
                kv.value for st in msg.status for kv in st.values if kv.key == 'running solves'),
            10)
        assert plan.wait_for_service(timeout_sec=TIMEOUT), proc.output()[-3000:]
        request = Plan.Request(objective='tlqg', max_iterations=100000)
        request.problem.horizon = 10000  # minutes of solving
        pending = plan.call_async(request)

        def solving() -> bool:
            life.executor.spin_once(timeout_sec=0.05)
            assert not pending.done(), pending.result()
            return '1' in running
        wait_until(solving, TIMEOUT, what='the solve running')
        assert life.transition(Transition.TRANSITION_DEACTIVATE), proc.output()[-3000:]
        life.executor.spin_until_future_complete(pending, timeout_sec=TIMEOUT)
        assert pending.done(), proc.output()[-3000:]
        answer = pending.result()
        assert not answer.success and answer.solver_status == planner_node.INACTIVE, answer
        assert 'deactivated' in answer.message, answer.message
        assert life.state() == 'inactive'
        # Activated again, it serves (the abandoned worker was replaced).
        assert life.transition(Transition.TRANSITION_ACTIVATE)
        answer = life.call(plan, Plan.Request(objective='tlqg'))
        assert answer.success, answer.message
    finally:
        life.destroy()
