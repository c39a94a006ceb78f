"""No orphans: a node started through :mod:`og_planner.ros.processes` never outlives its parent.

A parent Python process starts ``sim_robot_node`` with :func:`og_planner.ros.processes.start_node`
and then ends without stopping it — by ``os._exit`` (what pytest-timeout's ``thread`` method
does on a timeout), by SIGKILL, or by a normal exit — and the node must be gone soon after
(``PR_SET_PDEATHSIG``; the ``atexit`` stop for the normal exit). Before, such a node kept
running on its domain id and poisoned the next test that leased it.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from og_planner.ros.processes import (
    ExecutableNotFoundError,
    find_executable,
    pid_alive,
    wait_until,
)

try:
    find_executable('sim_robot', 'sim_robot_node')
except ExecutableNotFoundError as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

WAIT = 60.0

PARENT = textwrap.dedent('''
    import os, sys, time
    from og_planner.ros.processes import start_node, wait_until
    proc = start_node('sim_robot', 'sim_robot_node', int(sys.argv[1]), [],
                      log_path=sys.argv[2])
    print(proc.pid, flush=True)
    # Wait until the node runs its main loop (its log says so), then end as asked.
    wait_until(lambda: 'true system' in open(sys.argv[2]).read(), 60.0, what='the node')
    print('started', flush=True)
    how = sys.argv[3]
    if how == 'os_exit':
        os._exit(1)
    if how == 'sigkill':
        time.sleep(3600)  # killed by the test
    sys.exit(0)  # normal exit: atexit stops the registered node
''')



@pytest.mark.parametrize('how', ['os_exit', 'sigkill', 'exit'])
def test_node_dies_with_its_parent(ros_domain_id, tmp_path, how):
    log = tmp_path / 'sim_robot_node.log'
    parent = subprocess.Popen([sys.executable, '-c', PARENT, str(ros_domain_id), str(log), how],
                              stdout=subprocess.PIPE, text=True)
    node_pid = None
    try:
        node_pid = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == 'started', log.read_text()
        assert pid_alive(node_pid)
        if how == 'sigkill':
            parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=WAIT)
        wait_until(lambda: not pid_alive(node_pid), WAIT,
                   what=f'sim_robot_node (pid {node_pid}) to end after its parent ({how})')
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=WAIT)
        if node_pid is not None and pid_alive(node_pid):
            os.killpg(node_pid, signal.SIGKILL)
