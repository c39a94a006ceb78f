"""Domain leases skip ids that a live process outside the lease still uses."""
import os
import subprocess
import sys

import pytest

from og_planner.ros import processes
from og_planner.ros.processes import allocate_domain_id, processes_on_domain


@pytest.mark.skipif(not os.path.isdir('/proc'), reason='needs Linux /proc')
def test_an_id_used_by_a_live_process_is_not_leased(tmp_path, monkeypatch):
    # Private lock files: no other test session's lease can interfere with this test.
    monkeypatch.setattr(processes, '_LOCK_DIR', tmp_path / 'locks')
    domain = 99
    squatter = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'],
                                env={**os.environ, 'ROS_DOMAIN_ID': str(domain)})
    try:
        # Until the child has exec'd, /proc/<pid>/environ is still the parent's (a loaded
        # clean-clone run caught it there): wait for the exec, bounded.
        assert processes.wait_until(lambda: squatter.pid in processes_on_domain(domain), 30.0,
                                    what='the squatter started with ROS_DOMAIN_ID 99')
        with pytest.raises(RuntimeError, match='used by a live process'):
            allocate_domain_id(candidates=[domain])
    finally:
        squatter.kill()
        squatter.wait(timeout=10)
    assert squatter.pid not in processes_on_domain(domain)
    others = [p for p in processes_on_domain(domain) if p != squatter.pid]
    if others:  # pragma: no cover - another session's process really uses 99 now
        pytest.skip(f'domain {domain} is in use by {others}')
    with allocate_domain_id(candidates=[domain]) as lease:
        assert lease.domain_id == domain
