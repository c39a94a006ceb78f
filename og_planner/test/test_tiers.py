"""Every test has exactly one tier (``unit``, ``ros``, ``graph``), the one the rules give.

The tiers are assigned by the root ``conftest.py`` (``tier_of``); ``make test-unit`` runs
``-m unit``. See ``pytest.ini`` for what each tier means.
"""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from og_planner.ros.processes import ExecutableNotFoundError, find_executable

ROOT = Path(__file__).resolve().parents[2]
TIERS = ('unit', 'ros', 'graph')


def test_every_collected_test_has_exactly_one_tier(request):
    items = request.session.items
    assert items
    wrong = {item.nodeid: tiers for item in items
             if len(tiers := [m.name for m in item.iter_markers() if m.name in TIERS]) != 1}
    assert not wrong, wrong


def test_the_rules_assign_the_expected_tiers(tmp_path):
    """One module of each kind, collected in a fresh session: directory, fixtures, imports."""
    (tmp_path / 'tier_report.py').write_text(textwrap.dedent('''
        def pytest_collection_finish(session):
            for item in session.items:
                tiers = [m.name for m in item.iter_markers() if m.name in ('unit', 'ros', 'graph')]
                print('TIER', ','.join(tiers), item.nodeid.split('::')[0])
    '''))
    files = {
        'og_planner/test/test_core_ipm.py': {'unit'},          # the pure core
        'og_planner/test/test_processes_domains.py': {'unit'},  # og_planner.ros, no rclpy
        'og_planner/test/test_executors.py': {'ros'},         # rclpy, ros_context
        'og_planner/test/test_core_geometry.py': {'ros'},     # messages via ros.conversions
        'og_planner/test/test_parameters.py': {'ros', 'graph'},  # node_processes: graph
        'tests/test_lint.py': {'graph'},                      # the tests/ directory
    }
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [str(tmp_path), os.environ.get('PYTHONPATH', '')])}
    proc = subprocess.run(
        [sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', '-p', 'tier_report',
         '--collect-only', '-q', *files], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    seen = {}
    for line in proc.stdout.splitlines():
        if line.startswith('TIER '):
            _, tiers, path = line.split(' ', 2)
            seen.setdefault(path, set()).add(tiers)
    # A module whose imports fail to resolve (ROS not built) is skipped at collection.
    for path, expected in files.items():
        if path in seen:
            assert seen[path] == expected, (path, seen[path])
    assert 'og_planner/test/test_core_ipm.py' in seen, proc.stdout


def test_a_unit_test_may_not_start_an_installed_executable():
    """The audit hook of ``conftest.py``: starting ``og-report`` here (a unit test) is refused."""
    try:
        exe = find_executable('og_planner', 'og-report')
    except ExecutableNotFoundError:
        pytest.skip('og-report is not installed (run scripts/setup.sh)')
    with pytest.raises(RuntimeError, match='is a .unit. test but starts the installed'):
        subprocess.run([str(exe), '--help'], capture_output=True, timeout=60)
