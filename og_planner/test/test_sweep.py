"""og-bench on Dask distributed (issue 18): determinism 1 vs 2 workers, resume, failures, report.

A tiny sweep of a library subset (a room with a door and obstacles, K = 24; a line of two
beacons, K = 20; the initial path and T-LQG; the EKF; 10 runs: 4 plans and 4 Monte Carlos, all
of well under a second, far within the plans' time limit) on two LocalClusters made once for
the module (1 and 2 worker processes, one thread each), closed by their fixture. The
resume test resumes a prefix of that sweep's lines (what an interrupted sweep leaves), so the
module runs the sweep about two and a half times. Every wait is bounded
(``run_sweep(timeout=...)``). The tests with a cluster start processes: the ``graph`` tier
(their fixtures are in ``conftest.GRAPH_FIXTURES``); the others are ``unit``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from og_planner.core.models.errors import ProblemError
from og_planner.sweep.cli import main
from og_planner.sweep.report import FIGURE_FILES, REPORT_FILE
from og_planner.sweep.results import RESULTS_FILE, read_results, result_table
from og_planner.sweep.runner import run_sweep, sweep_client
from og_planner.sweep.tasks import SweepTask, derive_seed, sweep_tasks

pytestmark = pytest.mark.timeout(300)

SCENARIOS = ('room_one_door', 'beacon_line_two')
TASKS = sweep_tasks(SCENARIOS, ('initial', 'tlqg'), ('ekf',), ('none',), runs=10, seed=0)
WAIT = 240.0


@pytest.fixture(scope='module')
def dask_one_worker():
    with sweep_client(workers=1) as client:
        yield client


@pytest.fixture(scope='module')
def dask_two_workers():
    with sweep_client(workers=2) as client:
        yield client


@pytest.fixture(scope='module')
def fresh(dask_two_workers, tmp_path_factory):
    """Run the tiny sweep at once on two workers: its folder, outcome and the workers used."""
    from distributed import get_task_stream

    out = tmp_path_factory.mktemp('fresh')
    with get_task_stream(dask_two_workers) as stream:
        outcome = run_sweep(dask_two_workers, TASKS, out, progress=False, timeout=WAIT)
    return out, outcome, {t['worker'] for t in stream.data}


def _assert_same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for key in a:
        assert sorted(a[key]) == sorted(b[key]), key
        for name, va in a[key].items():
            vb = b[key][name]
            if isinstance(va, float) and isinstance(vb, float):
                assert math.isclose(va, vb, rel_tol=1e-12, abs_tol=1e-300), (key, name, va, vb)
            else:
                assert va == vb, (key, name, va, vb)


def test_task_keys_and_seeds():
    plan = SweepTask('paper_range', 'tlqg')
    mc = SweepTask('paper_range', 'tlqg', 'iekf', 'none', 20, 0)
    assert plan.key == 'plan/paper_range/tlqg' and mc.plan_task == plan
    assert mc.key == 'mc/paper_range/tlqg/iekf/none/runs=20/seed=0'
    # Common random numbers within a scenario; another scenario, runs or seed: another seed.
    assert mc.mc_seed == SweepTask('paper_range', 'initial', 'ekf', 'none', 20, 0).mc_seed
    assert mc.mc_seed == derive_seed('paper_range/runs=20/seed=0')
    assert len({mc.mc_seed, SweepTask('paper_range_squared', 'tlqg', 'iekf', 'none', 20, 0)
                .mc_seed, SweepTask('paper_range', 'tlqg', 'iekf', 'none', 21, 0).mc_seed,
                SweepTask('paper_range', 'tlqg', 'iekf', 'none', 20, 1).mc_seed}) == 4
    lin = sweep_tasks(['paper_range'], ['lin_aware'], ['ekf'], ['none'], runs=5)
    assert [t.filter for t in lin] == ['', 'ekf', 'slr']  # + the filter of its promise
    # The plan's time limit is in the keys of the plan and its Monte Carlos (a resume with
    # another limit never mixes), not in those of the evaluated initial path.
    assert lin[0].key == 'plan/paper_range/lin_aware/limit=30s'
    assert lin[1].key == 'mc/paper_range/lin_aware/ekf/none/runs=5/seed=0/limit=30s'
    assert lin[1].plan_task == lin[0] and lin[1].mc_seed == derive_seed('paper_range/runs=5/seed=0')
    other = sweep_tasks(['paper_range'], ['lin_aware', 'initial'], ['ekf'], runs=5, time_limit=2)
    assert other[0].key == 'plan/paper_range/lin_aware/limit=2s'
    assert other[3].key == 'plan/paper_range/initial'
    unlimited = sweep_tasks(['paper_range'], ['og'], runs=5, time_limit=None)
    assert unlimited[0].key == 'plan/paper_range/og'
    with pytest.raises(ProblemError, match='plan_time_limit'):
        sweep_tasks(['paper_range'], ['og'], runs=5, time_limit=0)


def test_time_limit_stops_a_plan_and_it_is_executed():
    """A plan cut by its time limit has status time_limit, a feasible path and a Monte Carlo."""
    from og_planner.sweep.tasks import run_mc_task, run_plan_task

    # lin_aware's interior point: every iterate is strictly feasible, so a time limit always
    # ends in 'time_limit' (OG's SLSQP at 0.5 s ended 'infeasible' under the stress test, with
    # no feasible iterate yet); 3 s is far from its 4 minutes to converge at K = 500
    plan, mc = sweep_tasks(['long_horizon_far_500'], ['lin_aware'], ['ekf'], runs=3,
                           time_limit=3.0)[:2]
    line = run_plan_task(plan)
    assert (line['status'], line['plan_status'], line['time_limit']) == ('ok', 'time_limit', 3.0)
    assert line['solve_time'] < 20 and line['covariances'] is not None
    executed = run_mc_task(mc, line)
    assert executed['status'] == 'ok' and executed['summary']['sum_mse_trace'] > 0


def test_mirror_aware_is_swept_with_its_promise_filter():
    """mirror_aware (issue 22) is a planner of og-bench: planned, executed also with the SLR."""
    from og_planner.sweep.tasks import PLANNERS, run_mc_task, run_plan_task

    assert PLANNERS['mirror_aware'] == ('mirror_aware', '')
    plan, *mcs = sweep_tasks(['beacon_line_two'], ['mirror_aware'], ['ekf'], runs=2)
    assert [t.filter for t in mcs] == ['ekf', 'slr']  # + the filter of its promise
    line = run_plan_task(plan)
    assert (line['status'], line['objective'], line['plan_filter']) == \
        ('ok', 'mirror_aware', 'slr')
    executed = run_mc_task(mcs[1], line)
    assert executed['status'] == 'ok' and executed['filter'] == 'slr'
    assert executed['verdict']['ratio'] > 0


def test_dearest_tasks_first():
    from og_planner.sweep.runner import mc_priority, plan_priority

    k = {'long': 500, 'short': 7}
    order = [plan_priority(SweepTask('long', 'og'), k), plan_priority(SweepTask('short', 'og'), k),
             plan_priority(SweepTask('short', 'initial'), k),
             mc_priority(SweepTask('long', 'og', 'iekf', 'deviation', 10**6, 0), k),
             mc_priority(SweepTask('long', 'og', 'iekf', 'none', 2000, 0), k),
             mc_priority(SweepTask('long', 'og', 'ekf', 'none', 2000, 0), k),
             mc_priority(SweepTask('short', 'og', 'ekf', 'none', 2000, 0), k)]
    assert order == sorted(order, reverse=True) and len(set(order)) == len(order)


def test_one_and_two_workers_give_the_same_numbers(dask_one_worker, fresh, tmp_path):
    out2, outcome2, workers = fresh
    assert outcome2.statuses == {'ok': len(TASKS)}
    assert len(workers) == 2  # the tasks really went to both workers
    out1 = tmp_path / 'one'
    outcome1 = run_sweep(dask_one_worker, TASKS, out1, progress=False, timeout=WAIT)
    assert outcome1.statuses == {'ok': len(TASKS)}
    t1, t2 = (result_table(read_results(o).values()) for o in (out1, out2))
    assert set(t1) == {t.key for t in TASKS}
    _assert_same(t1, t2)
    # The room has obstacles: its plans carry the planned bound, its Monte Carlos count
    # collisions; the beacon line has none of these fields.
    room = t1['mc/room_one_door/tlqg/ekf/none/runs=10/seed=0/limit=30s']
    assert room['summary.sum_mse_trace'] > 0 and 0 <= room['summary.collision_fraction'] <= 1
    plan = t1['plan/room_one_door/tlqg/limit=30s']
    assert plan['plan_status'] == 'converged' and plan['obstacle_margin'] >= -1e-9
    assert 0 <= plan['max_collision_bound'] <= plan['collision_probability'] == 0.05
    assert plan['min_clearance'] > 0
    assert 'obstacle_margin' not in t1['plan/beacon_line_two/tlqg/limit=30s']
    line = t1['mc/beacon_line_two/tlqg/ekf/none/runs=10/seed=0/limit=30s']
    assert 'summary.collision_fraction' not in line


def test_resume_runs_only_the_missing_keys(dask_two_workers, fresh, tmp_path):
    """Resume what an interrupted sweep leaves: a prefix of the lines (in finishing order)."""
    lines = (fresh[0] / RESULTS_FILE).read_text().splitlines()
    first = [json.loads(x)['key'] for x in lines[:len(lines) // 2]]
    out = tmp_path / 'resumed'
    out.mkdir()
    (out / RESULTS_FILE).write_text(''.join(x + '\n' for x in lines[:len(lines) // 2]))
    b = run_sweep(dask_two_workers, TASKS, out, progress=False, timeout=WAIT)
    assert sorted(b.skipped) == sorted(first)
    assert sorted(b.ran) == sorted({t.key for t in TASKS} - set(first))
    keys = [json.loads(x)['key'] for x in (out / RESULTS_FILE).read_text().splitlines()]
    assert sorted(keys) == sorted(t.key for t in TASKS)  # each key once
    # The interrupted-then-resumed sweep has the numbers of the uninterrupted one.
    _assert_same(result_table(read_results(out).values()),
                 result_table(read_results(fresh[0]).values()))
    c = run_sweep(dask_two_workers, TASKS, out, progress=False, timeout=WAIT)
    assert c.ran == [] and len(c.skipped) == len(TASKS)


def test_failed_tasks_are_result_lines(dask_two_workers, tmp_path):
    bad_plan = SweepTask('no_such_scenario', 'tlqg')
    tasks = [bad_plan, SweepTask('no_such_scenario', 'tlqg', 'ekf', 'none', 5, 0),
             SweepTask('paper_range', 'initial', 'no_such_filter', 'none', 5, 0),
             SweepTask('paper_range', 'initial', 'ekf', 'none', 5, 0)]
    out = tmp_path / 'failed'
    outcome = run_sweep(dask_two_workers, tasks, out, progress=False, timeout=WAIT)
    lines = read_results(out)
    assert lines[bad_plan.key]['status'] == 'failed'
    assert 'no_such_scenario' in lines[bad_plan.key]['message']
    assert lines[tasks[1].key]['status'] == 'skipped'
    assert lines[tasks[2].key]['status'] == 'failed'
    assert 'filter' in lines[tasks[2].key]['message']
    assert lines[tasks[3].key]['status'] == 'ok'
    assert 'plan/paper_range/initial' in lines  # the plan a listed Monte Carlo needs
    assert outcome.statuses == {'failed': 2, 'skipped': 1, 'ok': 2}
    again = run_sweep(dask_two_workers, tasks, out, progress=False, timeout=WAIT,
                      retry_failed=True)
    assert sorted(again.ran) == sorted([bad_plan.key, tasks[2].key])


def test_report_is_written(fresh, capsys):
    out = fresh[0]
    assert main(['report', str(out)]) == 0
    text = (out / REPORT_FILE).read_text(encoding='utf-8')
    for heading in ('Best plan + filter per scenario', 'Win rates', 'Executed / planned',
                    'Collisions', 'Solve times'):
        assert f'## {heading}' in text
    for scenario in SCENARIOS:
        assert f'| {scenario} |' in text
    for name in FIGURE_FILES.values():
        assert (out / name).stat().st_size > 1000
    assert main(['report', str(out / 'nothing')]) == 1
    assert 'no results table' in capsys.readouterr().err


def test_one_writer_per_folder(tmp_path):
    from og_planner.sweep.results import ResultsWriter

    with ResultsWriter(tmp_path):
        with pytest.raises(OSError, match='another og-bench run'):
            ResultsWriter(tmp_path)
    with ResultsWriter(tmp_path) as w:  # released on close
        w.write({'key': 'k', 'x': float('nan')})
    assert read_results(tmp_path) == {'k': {'key': 'k', 'x': None}}


def test_bad_arguments_are_one_line(tmp_path, capsys):
    assert main(['run', '--output', str(tmp_path), '--planners', 'bogus']) == 1
    assert 'planners' in capsys.readouterr().err
    assert main(['run', '--output', str(tmp_path), '--runs', '0']) == 1
    assert main(['run', '--output', str(tmp_path), '--filters', 'ekff']) == 1
    assert 'ekff' in capsys.readouterr().err
    assert main(['run', '--output', str(tmp_path), '--scenarios', 'no_such_scenario']) == 1
    assert 'no_such_scenario' in capsys.readouterr().err
    assert not (tmp_path / RESULTS_FILE).exists()


def test_sweep_imports_no_rclpy():
    code = ('import sys\nimport og_planner.sweep.cli, og_planner.sweep.runner, '
            'og_planner.sweep.report, og_planner.sweep.tasks\n'
            'assert not [m for m in sys.modules if m.split(".")[0] == "rclpy"]\n')
    subprocess.run([sys.executable, '-c', code], check=True, timeout=120,
                   cwd=str(Path(__file__).resolve().parents[1]))


def test_report_of_collisions_and_winners(tmp_path, capsys):
    """Synthetic lines: the best execution wins its scenario; collisions next to delta."""
    from og_planner.sweep.report import sweep_report
    from og_planner.sweep.results import ResultsWriter

    def mc(scenario, planner, executed, fraction):
        task = SweepTask(scenario, planner, 'ekf', 'none', 10, 0)
        return {'key': task.key, 'kind': 'mc', 'scenario': scenario, 'planner': planner,
                'filter': 'ekf', 'replan': 'none', 'runs': 10, 'seed': 0, 'status': 'ok',
                'summary': {'sum_mse_trace': executed, 'sum_planned_trace': 1.0,
                            'sum_ratio': executed, 'collision_fraction': fraction,
                            'collision_probability': 0.05, 'runs_with_collision': fraction}}

    plan = SweepTask('room_a', 'og')
    with ResultsWriter(tmp_path) as w:
        for line in (mc('room_a', 'tlqg', 2.0, 0.01), mc('room_a', 'og', 3.0, 0.2),
                     mc('room_b', 'tlqg', 5.0, 0.0), mc('room_b', 'og', 4.0, 0.07),
                     mc('generated:room:5', 'og', 1.5, 0.03),
                     mc('room_one_door', 'tlqg', 0.5, 0.0)):
            w.write(line)
        w.write({'key': plan.key, 'kind': 'plan', 'scenario': 'room_a', 'planner': 'og',
                 'status': 'ok', 'plan_status': 'time_limit', 'max_collision_bound': 0.04,
                 'obstacle_margin': 0.125, 'solve_time': 30.5})
    text = sweep_report(tmp_path).read_text(encoding='utf-8')
    assert '| room_a | tlqg + EKF | — | 2 |' in text and '| room_b | og + EKF | — | 4 |' in text
    assert '| T-LQG | 2 | 3 | 0.667 |' in text
    assert '| OG (condition number) | 2 | 3 | 0.667 |' in text
    # The planned bound next to the executed fraction; the plan's status in the tables.
    assert '| room_a | og + EKF | 0.04 | 0.125 | 0.2 |' in text and '**no**' in text
    assert '| room_b | og + EKF | — | — | 0.07 |' in text
    assert '| og + EKF | time_limit | 3 |' in text
    assert '| OG (condition number) | 1 |' in text  # plans by solver status
    assert text.count('**no**') == 2  # og in both rooms is above delta
    # The README table: a row per group (library kind, bundled, held-out), the seeds named.
    assert main(['report', str(tmp_path), '--readme-table']) == 0
    table = capsys.readouterr().out
    assert table.strip() in text
    rows = {r.split(' | ')[0].strip('| '): r for r in table.splitlines() if r.startswith('| ')}
    assert rows['room'] == '| room | 1 | tlqg + EKF (1) | — | 1/1 | 0.5 | 0 / 0.05 | 0/1 |'
    assert rows['bundled'].startswith('| bundled | 2 | og + EKF (1) | 1/2 | 1/2 |')
    assert rows['bundled'].endswith('| 3 | 0.07 / 0.05 | 2/4 |')  # best: 2 and 4; og above δ
    assert rows['held-out'].startswith('| held-out | 1 | og + EKF (1) | 1/1 |')
    assert list(rows)[1:] == ['room', 'bundled', 'held-out'] and '`generated:room:5`' in table
