"""Cross-process: how the installed nodes start, or refuse to (issue 19).

* One node per name: a second ``planner_node``, ``tracker_node`` or ``sim_robot_node`` on a
  graph that already has one of that name refuses to start (exit code
  :data:`~og_planner.ros.node_runner.EXIT_DUPLICATE_NAME`, the reason logged, no
  traceback) and the first keeps serving. Before, both ran: two planners answered one
  request with different plans, two trackers executed one goal.
* SIGINT while a node is still importing its modules exits 0 without a traceback (before:
  ``KeyboardInterrupt`` and exit code -2).
* Start-up values the planner cannot work with are refused with a reason, exit code 1, no
  traceback: an empty ``frame_id`` (``-p frame_id:=``, which rcl cannot parse, and
  ``-p frame_id:="''"``) and a ``worker_memory_limit`` below what a solve needs.
"""
from __future__ import annotations

import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.srv')

import rclpy
from rclpy.executors import SingleThreadedExecutor

from og_interfaces_msgs.srv import Plan

from og_planner.planner import node as planner_node
from og_planner.planner.settings import MIN_WORKER_MEMORY_LIMIT
from og_planner.ros.node_runner import (
    DISCOVERY_WINDOW,
    EXIT_DUPLICATE_NAME,
    UNIQUE_LOG,
    same_name_count,
)
from og_planner.ros.processes import (
    wait_until,
)

TIMEOUT = 60.0
#: The executables that refuse a second node of their name: (package, executable, node).
UNIQUE = [('og_planner', 'planner_node', 'planner'),
          ('og_planner', 'tracker_node', 'tracker'),
          ('sim_robot', 'sim_robot_node', 'sim_robot')]


def _exit_code(proc, timeout=TIMEOUT) -> int:
    wait_until(lambda: not proc.running(), timeout, what=f'{proc.name} to exit')
    return proc.popen.returncode


def _no_traceback(proc) -> None:
    out = proc.output()
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out[-3000:]


@pytest.mark.parametrize('package, executable, name', UNIQUE)
def test_a_second_node_of_a_name_refuses_to_start(package, executable, name, ros_context,
                                                  start_installed, tmp_path):
    domain_id = ros_context.get_domain_id()
    first = start_installed(package, executable, domain_id, tmp_path / 'first.log')
    probe = rclpy.create_node('start_test_probe', context=ros_context)
    try:
        def first_seen() -> bool:
            assert first.running(), first.output()[-3000:]
            return any(n == name and ns == '/'
                       for n, ns in probe.get_node_names_and_namespaces())
        wait_until(first_seen, TIMEOUT, what=f'the first {name} on the graph')
        # The first has passed its own window (it spins) before the second starts.
        wait_until(lambda: not first.running() or UNIQUE_LOG in first.output(),
                   TIMEOUT + DISCOVERY_WINDOW, what=f'the first {name} spinning')
        assert first.running(), first.output()[-3000:]
        t0 = time.monotonic()
        second = start_installed(package, executable, domain_id,
                        tmp_path / 'second.log')
        code = _exit_code(second)
        print(f'\nsecond {name} refused after {time.monotonic() - t0:.2f} s')
        assert code == EXIT_DUPLICATE_NAME, second.output()[-3000:]
        assert f"another node named '/{name}'" in second.output(), second.output()[-3000:]
        _no_traceback(second)
        assert first.running(), first.output()[-3000:]
        if name == 'planner':  # the first still answers
            client = probe.create_client(Plan, planner_node.PLAN_SERVICE)
            assert client.wait_for_service(timeout_sec=TIMEOUT)
            future = client.call_async(Plan.Request(objective='tlqg'))
            executor = SingleThreadedExecutor(context=ros_context)
            executor.add_node(probe)
            executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
            executor.remove_node(probe)
            assert future.done() and future.result().success, future.result()
        wait_until(lambda: same_name_count(_Named(probe, name)) == 1, TIMEOUT,
                   what=f'one {name} left on the graph')
    finally:
        probe.destroy_node()


class _Named:
    """Look at the graph through ``probe`` as if it were the node ``name`` (root namespace)."""

    def __init__(self, probe, name: str) -> None:
        self._probe, self._name = probe, name

    def get_name(self) -> str:
        return self._name

    def get_namespace(self) -> str:
        return '/'

    def get_node_names_and_namespaces(self):
        return self._probe.get_node_names_and_namespaces()


def _wait_importing(proc, timeout=TIMEOUT) -> None:
    """Wait until the process has loaded numpy (its imports are under way)."""
    def importing() -> bool:
        assert proc.running(), proc.output()[-3000:]
        try:
            with open(f'/proc/{proc.pid}/maps') as f:
                return 'numpy' in f.read()
        except OSError:
            return False
    wait_until(importing, timeout, interval=0.005, what=f'{proc.name} importing')


@pytest.mark.parametrize('package, executable, name', UNIQUE)
def test_sigint_during_start_up_exits_cleanly(package, executable, name, ros_domain_id,
                                              start_installed, tmp_path):
    proc = start_installed(package, executable, ros_domain_id, tmp_path / 'node.log')
    _wait_importing(proc)
    proc.popen.send_signal(2)
    assert _exit_code(proc) == 0, proc.output()[-3000:]
    _no_traceback(proc)


@pytest.mark.parametrize('arguments, reason', [
    (['-p', 'frame_id:='], 'invalid command-line arguments'),
    (['-p', "frame_id:=''"], 'frame_id'),
    (['-p', 'worker_memory_limit:=300000000'], f'at least {MIN_WORKER_MEMORY_LIMIT}'),
])
def test_unusable_start_up_values_are_refused(arguments, reason, ros_domain_id,
                                              start_installed, tmp_path):
    proc = start_installed('og_planner', 'planner_node', ros_domain_id,
                  tmp_path / 'planner.log', arguments)
    assert _exit_code(proc) == 1, proc.output()[-3000:]
    assert reason in proc.output(), proc.output()[-3000:]
    _no_traceback(proc)
