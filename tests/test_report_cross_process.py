"""The real graph, recorded, then ``og-report``: the ROS execution equals the offline replay.

planner_node, sim_robot_node and tracker_node run as in ``og-demo`` (the robot reset with a
seed before each execution, the tracker's own reset off); recorder_node records the plans,
the executed beliefs, the true states, the action feedback and a ``run_info`` record
published as og-demo does (:func:`og_planner.demo.run_info_text`).
``og-report`` on that bag alone must then find, for every plan, that the offline replay of
the recorded seed — the same :class:`~og_planner.core.simulation.RobotSimulator`,
:class:`~og_planner.core.ekf.BeliefEKF` and :class:`~og_planner.core.ekf.LQGTracker` —
gives the recorded true states and EKF beliefs exactly: one true system, the same random
numbers in the same order, offline and through the ROS graph.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.srv')
pytest.importorskip('std_msgs.msg')

from og_planner.processes import ExecutableNotFoundError, find_executable

try:
    find_executable('og_planner', 'recorder_node')
except ExecutableNotFoundError as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

SEED = 5


@pytest.mark.timeout(300)
def test_recorded_run_equals_offline_replay(tmp_path, graph_timeouts):
    from og_planner.demo import default_params_file, run_info_text
    from og_planner.demo_graph import DemoGraph, run_plans
    from og_planner.report import main

    params = default_params_file()
    if params is None:
        pytest.skip('the workspace is not installed (config/paper_range_squared.yaml)')
    bag = tmp_path / 'run_bag'
    # What og-demo does: the graph with the recorder, seeded executions, run_info, close.
    tracker_args = [a for name, value in graph_timeouts['tracker'].items()
                    for a in ('-p', f'tracker:{name}:={value}')]
    with DemoGraph(params, tmp_path / 'logs',
                   ['-p', 'tracker:reset_robot_on_execute:=false', *tracker_args],
                   record=bag, timeout=graph_timeouts['timeout']) as graph:
        results = run_plans(graph.client, seed=SEED)
        assert all(r.success and r.executed_success for r in results), results
        assert graph.finish_recording(run_info_text('paper_range_squared', results, SEED, 10,
                                                    0, params)) == 0

    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert [p['label'] for p in summary['plans']] == [r.label for r in results]
    assert summary['notes'] == [], summary['notes']
    for plan, result in zip(summary['plans'], results):
        assert plan['status'] == result.solver_status
        assert plan['executed']['steps'] == 7 and plan['truth'] is not None
        assert plan['executed']['trace'] == pytest.approx(result.executed_traces, abs=0)
        check = plan['replay_check']
        assert check['seed'] == SEED
        assert check['max_abs_truth_diff'] == 0.0, check
        assert check['max_abs_mean_diff'] == 0.0, check
        assert check['max_abs_cov_diff'] == 0.0, check
        assert plan['monte_carlo']['runs'] == 10
    assert Path(out / 'report.md').read_text().count('Offline replay with seed 5') == len(results)
