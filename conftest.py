"""Test-session set-up shared by every test directory.

Runs before any test module imports rclpy: ROS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), every session has a ``ROS_DOMAIN_ID``
and ROS logs go under the workspace. Fixtures hand each ROS test its own leased domain id
(:func:`og_planner.ros.processes.allocate_domain_id`), an rclpy context on it, a list of
started processes that is stopped by PID afterwards, whatever the test did, and the
generous waits of the cross-process tests (:data:`GRAPH_TIMEOUTS`).

No orphans: a process a test started is stopped by its fixture's finalizer (pytest-timeout's
default ``signal`` method fails the test with an exception, so finalizers run); whatever
is still registered in :mod:`og_planner.ros.processes` is stopped when the session ends (and
at interpreter exit); and every child has ``PR_SET_PDEATHSIG`` = SIGTERM, which covers the
``thread`` method's ``os._exit`` and a killed pytest.
"""
import os
import sys
from pathlib import Path

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '42')
_ROOT = Path(__file__).resolve().parent
os.environ.setdefault('ROS_LOG_DIR', str(_ROOT / 'ros2_ws' / 'log' / 'ros'))

# The source packages first, so that plain pytest without the workspace sourced still
# tests the pure core (the ROS tests skip when the workspace is not built).
for _pkg in ('og_planner', 'sim_robot'):
    _p = str(_ROOT / _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)

# After the sys.path set-up above, which makes og_planner importable.
from og_planner.ros.processes import allocate_domain_id, stop_all, stop_registered  # noqa: E402

#: Waits of the cross-process tests: generous, since the machine may be loaded (the test
#: fails with a message saying what it waited for, never by a fixed sleep). ``timeout``
#: bounds each client wait (services, action server, robot_info, results); ``tracker``
#: is the tracker's section of the parameter file.
GRAPH_TIMEOUTS = {
    'timeout': 60.0,
    'tracker': {'measurement_timeout': 20.0, 'ready_timeout': 60.0},
}


def pytest_sessionfinish(session, exitstatus):
    """Stop any process a test started and nothing stopped (by PID, its process group)."""
    left = stop_registered()
    if left:
        print(f'\nconftest: stopped processes left running by tests: {left}', file=sys.stderr)


@pytest.fixture(scope='session')
def graph_timeouts():
    """:data:`GRAPH_TIMEOUTS` (a copy) for ``DemoGraph`` and the tracker's parameters."""
    return {'timeout': GRAPH_TIMEOUTS['timeout'], 'tracker': dict(GRAPH_TIMEOUTS['tracker'])}


@pytest.fixture
def ros_domain_id():
    """Lease a ``ROS_DOMAIN_ID`` no other test or run on this machine holds, for one test."""
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_context(ros_domain_id):
    """Provide an initialized rclpy context on the test's own domain; shut down afterwards."""
    rclpy = pytest.importorskip('rclpy')
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def node_processes():
    """Collect the processes the test starts (append NodeProcess objects); stop all afterwards."""
    procs = []
    try:
        yield procs
    finally:
        stop_all(procs)
