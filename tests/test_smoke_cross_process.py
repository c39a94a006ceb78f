"""Cross-process smoke test: a Plan server and a Plan client in two processes.

Both run over localhost DDS on a leased ``ROS_DOMAIN_ID``; a third process on another
domain must not see the server (isolation). Waits are bounded; processes are stopped by PID.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.srv')

from og_planner.ros.processes import allocate_domain_id, ros_environment, wait_until

PEER = str(Path(__file__).with_name('plan_smoke_peer.py'))


def _start_server(domain_id, log):
    return subprocess.Popen([sys.executable, PEER, 'server', '30'], stdout=log,
                            stderr=subprocess.STDOUT, env=ros_environment(domain_id),
                            start_new_session=True)


def _client(domain_id, seconds):
    return subprocess.run([sys.executable, PEER, 'client', str(seconds)], capture_output=True,
                          text=True, env=ros_environment(domain_id), timeout=seconds + 15)


def _stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)


def test_plan_service_across_processes(ros_domain_id, tmp_path):
    log_path = tmp_path / 'server.log'
    with open(log_path, 'wb') as log:
        server = _start_server(ros_domain_id, log)
        try:
            wait_until(lambda: 'ready' in log_path.read_text(), 15, what='server ready')
            done = _client(ros_domain_id, 15)
            assert done.returncode == 0, done.stdout + done.stderr
            answer = json.loads(done.stdout.strip().splitlines()[-1])
            assert answer['success'] is True
            assert answer['message'] == 'echo tlqg K=7'
            assert answer['iterations'] == 14
            assert answer['beliefs'][3] == [3.0, -3.0] and len(answer['beliefs']) == 8
            # Another domain does not see the server: its client gives up.
            with allocate_domain_id() as other:
                assert other.domain_id != ros_domain_id
                lonely = _client(other.domain_id, 2)
                assert lonely.returncode == 3, lonely.stdout + lonely.stderr
        finally:
            _stop(server)
    assert server.returncode is not None
