"""Test-session set-up shared by every test directory.

Runs before any test module imports rclpy: ROS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), every session has a ``ROS_DOMAIN_ID``
and ROS logs go under the workspace. Fixtures hand each ROS test its own leased domain id
(:func:`og_planner.processes.allocate_domain_id`), an rclpy context on it, and a list of
started processes that is stopped by PID afterwards, whatever the test did.
"""
import os
import sys
from pathlib import Path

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

import pytest  # noqa: E402

from og_planner.processes import allocate_domain_id, stop_all  # noqa: E402


@pytest.fixture
def ros_domain_id():
    """A ``ROS_DOMAIN_ID`` no other test or run on this machine holds, for one test."""
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_context(ros_domain_id):
    """An initialized rclpy context on the test's own domain; shut down afterwards."""
    rclpy = pytest.importorskip('rclpy')
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def node_processes():
    """Processes started by the test (append NodeProcess objects); all stopped afterwards."""
    procs = []
    try:
        yield procs
    finally:
        stop_all(procs)
