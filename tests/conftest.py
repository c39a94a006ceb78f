"""Fixtures shared by the cross-process tests of this directory.

The root ``conftest.py`` has the domain-id, context and process fixtures.
"""
import pytest

from og_planner.ros.processes import (
    ExecutableNotFoundError,
    find_executable,
    start_node,
    wait_until,
)

#: How long the installed ``planner_node`` may take to say ``ready`` (workers warm) [s].
PLANNER_READY_TIMEOUT = 60.0


@pytest.fixture
def planner(ros_domain_id, node_processes, tmp_path):
    """Start the installed ``planner_node`` on the test's domain; return it once ready."""
    try:
        find_executable('og_planner', 'planner_node')
    except ExecutableNotFoundError:
        pytest.skip('planner_node not installed (run scripts/setup.sh)')
    proc = start_node('og_planner', 'planner_node', ros_domain_id, ['--ros-args'],
                      log_path=tmp_path / 'planner.log')
    node_processes.append(proc)
    wait_until(lambda: 'ready' in proc.output() or not proc.running(), PLANNER_READY_TIMEOUT,
               what='planner_node ready')
    assert proc.running(), proc.output()
    return proc


@pytest.fixture
def start_installed(node_processes):
    """Return ``start(package, executable, domain_id, log_path, arguments=())``.

    It starts the installed executable with ``--ros-args *arguments`` (skipping the test
    when it is not installed) and registers the process with ``node_processes`` (stopped
    after the test).
    """
    def start(package, executable, domain_id, log_path, arguments=()):
        try:
            find_executable(package, executable)
        except ExecutableNotFoundError:
            pytest.skip(f'{executable} not installed (run scripts/setup.sh)')
        proc = start_node(package, executable, domain_id, ['--ros-args', *arguments],
                          log_path=log_path)
        node_processes.append(proc)
        return proc
    return start
