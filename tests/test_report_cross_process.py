"""The real graph, recorded, then ``og-report``: the ROS execution equals the offline replay.

planner_node, sim_robot_node and tracker_node run as in ``og-demo`` (the robot reset with a
seed before each execution, the tracker's own reset off); recorder_node records the plans,
the executed beliefs, the true states, the action feedback and a ``run_info`` record
published here (the form :func:`og_planner.report.make_run_info` proposes for og-demo).
``og-report`` on that bag alone must then find, for every plan, that the offline replay of
the recorded seed — the same :class:`~og_planner.core.simulation.RobotSimulator`,
:class:`~og_planner.core.ekf.BeliefEKF` and :class:`~og_planner.core.ekf.LQGTracker` —
gives the recorded true states and EKF beliefs exactly: one true system, the same random
numbers in the same order, offline and through the ROS graph.
"""
from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.srv')
pytest.importorskip('std_msgs.msg')

from og_planner.processes import ExecutableNotFound, find_executable  # noqa: E402
from og_planner.processes import start_node, wait_until  # noqa: E402

try:
    find_executable('og_planner', 'recorder_node')
except ExecutableNotFound as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

SEED = 5
TOPICS = ('planned_trajectory', 'executed_belief', 'ground_truth_state', 'run_info',
          'execute/_action/feedback')


def test_recorded_run_equals_offline_replay(tmp_path):
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from og_planner.demo import DemoGraph, default_params_file, run_plans
    from og_planner.report import main, make_run_info

    params = default_params_file()
    if params is None:
        pytest.skip('the workspace is not installed (config/paper_range_squared.yaml)')
    bag = tmp_path / 'run_bag'
    graph = DemoGraph(params, tmp_path / 'logs', ['-p', 'tracker:reset_robot_on_execute:=false'])
    recorder = None
    try:
        node = graph.client.node
        info_pub = node.create_publisher(
            String, 'run_info', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        recorder = start_node('og_planner', 'recorder_node', graph.domain_id,
                              ['--ros-args', '-p', f'output:={bag}',
                               '-p', 'discovery_period:=0.05',
                               '-p', f'topics:=[{",".join(TOPICS)}]'],
                              log_path=tmp_path / 'recorder.log')

        def subscribed():
            assert recorder.running(), recorder.output()
            graph.client.executor.spin_once(timeout_sec=0.01)
            return all(node.count_subscribers('/' + t) >= 1 for t in TOPICS[:4])
        wait_until(subscribed, 20.0, what='the recorder to subscribe')

        results = run_plans(graph.client, seed=SEED)
        assert all(r.success and r.executed_success for r in results), results
        info_pub.publish(String(data=make_run_info(
            'paper_range_squared',
            [{'label': r.label, 'objective': r.objective, 'measure': r.measure,
              'status': r.solver_status, 'iterations': r.iterations,
              'solve_time': r.solve_time, 'objective_value': r.objective_value,
              'message': r.message, 'executed': True, 'execution_seed': SEED}
             for r in results],
            execution_seed=SEED, monte_carlo_runs=10, monte_carlo_seed=0,
            params_file=str(params))))
        assert info_pub.wait_for_all_acked(Duration(seconds=5))
        recorder.popen.send_signal(signal.SIGINT)
        assert recorder.popen.wait(timeout=15) == 0, recorder.output()
    finally:
        if recorder is not None:
            recorder.stop()
        graph.close()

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
    assert Path(out / 'report.md').read_text().count('Offline replay with seed 5') == 3
