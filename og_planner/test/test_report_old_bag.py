"""og-report on a bag recorded by an older og_planner gives that version's summary figures.

``data/bag_before_issue10/`` is a ``make demo`` run of commit 2a258ea (before the report,
bag and node modules were split and before plans carried a ``filter`` field): its bag and
the ``summary.json`` that version wrote. Today's ``og-report`` must read the bag (its
BeliefTrajectory definition has no ``filter``) and give every figure of that summary again
— the new report only adds fields (IEKF executions, promise verdicts, the executions of
the bag, the seed-block checks, summary version 3). Its executions have no events: they are
matched by order (one per plan, outcome unknown) and the report has no "Executions" section.
"""
import json
import math
import shutil
from pathlib import Path

import pytest

pytest.importorskip('rosbags')

from og_planner.report.cli import main

DATA = Path(__file__).resolve().parent / 'data' / 'bag_before_issue10'
#: Wall-clock and location fields, and the summary's format version: not figures of the run.
NOT_FIGURES = {'timing', 'created', 'source', 'solve_time', 'elapsed', 'version'}
#: Relative tolerance of a number the report reads from the bag or computes from it by the
#: same arithmetic (the plans, their objectives, the executions, the claims' values).
REL_SAME_MATH = 1e-12
#: Relative tolerance of the Monte Carlo statistics (the report re-runs 200 closed loops of
#: 7 EKF/LQG steps and takes means, bands, percentiles and NEES: round-off propagates
#: through every run; measured up to 2e-14 with OpenBLAS's Prescott kernels).
REL_MONTE_CARLO = 1e-10
#: Fields of the table made from the Monte Carlo statistics.
MONTE_CARLO_FIELDS = ('mc_', 'mean_nees', 'ratio')
#: Absolute floor [the summary's units, figures of order 1e-3 and above]: a quantity that is
#: zero in exact arithmetic (the replay check's differences, an off-diagonal) is round-off
#: (8.9e-16 measured on another CPU), never 0.0 bit for bit.
ABS_FLOOR = 1e-12


def _rel_tol(path):
    monte_carlo = '.monte_carlo' in path or path.rsplit('.', 1)[-1].startswith(
        MONTE_CARLO_FIELDS)
    return REL_MONTE_CARLO if monte_carlo else REL_SAME_MATH


def _differences(old, new, path=''):
    if isinstance(old, dict):
        for key, value in old.items():
            if key in NOT_FIGURES:
                continue
            if key not in new:
                yield f'{path}.{key}: missing'
                continue
            yield from _differences(value, new[key], f'{path}.{key}')
    elif isinstance(old, list):
        if len(old) != len(new):
            yield f'{path}: {len(old)} entries, now {len(new)}'
            return
        for i, (a, b) in enumerate(zip(old, new)):
            yield from _differences(a, b, f'{path}[{i}]')
    elif isinstance(old, float) and isinstance(new, (int, float)) and not isinstance(new, bool):
        if not math.isclose(old, new, rel_tol=_rel_tol(path), abs_tol=ABS_FLOOR):
            yield f'{path}: {old!r} != {new!r} (beyond the tolerance)'
    elif old != new or type(old) is not type(new):
        yield f'{path}: {old!r} != {new!r}'


def test_old_bag_gives_the_old_summary(tmp_path, capsys):
    bag = tmp_path / 'bag'
    shutil.copytree(DATA / 'bag', bag)  # og-report only reads; the data is safe anyway
    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    capsys.readouterr()
    old = json.loads((DATA / 'summary.json').read_text())
    new = json.loads((out / 'summary.json').read_text())
    differences = list(_differences(old, new))
    assert differences == [], differences[:10]
    assert [p['filter'] for p in new['plans']] == ['ekf', 'ekf', 'ekf']
    assert old['version'] == 1 and new['version'] == 4
    assert [(e['plan'], e['matched'], e['outcome'], e['execution_id'], e['steps'])
            for e in new['executions']] == [
        (p['label'], 'order', 'unknown', '', p['executed']['steps']) for p in new['plans']]
    for e, p in zip(new['executions'], new['plans']):
        assert e['executed_trace'] == p['executed']['trace']
        assert e['planned_trace'] == p['planned_trace'][:len(e['planned_trace'])]
    assert '## Executions' not in (out / 'report.md').read_text()
