"""The real graph, recorded, then ``og-report``: the ROS execution equals the offline replay.

planner_node, sim_robot_node and tracker_node run as in ``og-demo`` (the robot reset with a
seed before each execution, the tracker's own reset off); recorder_node records the plans,
the executed beliefs, the true states, the action feedback and a ``run_info`` record
published as og-demo does (:func:`og_planner.demo.cli.run_info_text`).
``og-report`` on that bag alone must then find, for every plan, that the offline replay of
the recorded seed — the same :class:`~og_planner.core.execution.simulation.RobotSimulator`,
:class:`~og_planner.core.estimation.ekf.BeliefEKF` and
:class:`~og_planner.core.execution.lqg.LQGTracker` —
gives the recorded true states and EKF beliefs exactly: one true system, the same random
numbers in the same order, offline and through the ROS graph. A plan executed twice is
reported twice, each execution with its id, the plan id and its outcome.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip('og_interfaces_msgs.srv')
pytest.importorskip('std_msgs.msg')

from og_planner.ros.processes import ExecutableNotFoundError, find_executable

try:
    find_executable('og_planner', 'recorder_node')
except ExecutableNotFoundError as err:  # pragma: no cover - workspace not built / not sourced
    pytestmark = pytest.mark.skip(reason=str(err))

SEED = 5


def _recording_graph(tmp_path, bag, graph_timeouts, *tracker_params: str):
    """Return the demo graph recording to ``bag``; the tracker does not reset the robot.

    ``tracker_params`` are further ``name:=value`` parameters of the tracker. Skips the test
    when the workspace is not installed.
    """
    from og_planner.demo.cli import default_params_file
    from og_planner.demo.graph import DemoGraph

    params = default_params_file()
    if params is None:
        pytest.skip('the workspace is not installed (config/paper_range_squared.yaml)')
    settings = ['reset_robot_on_execute:=false', *tracker_params,
                *(f'{name}:={value}' for name, value in graph_timeouts['tracker'].items())]
    return DemoGraph(params, tmp_path / 'logs',
                     [a for setting in settings for a in ('-p', f'tracker:{setting}')],
                     record=bag, timeout=graph_timeouts['timeout'])


@pytest.mark.timeout(300)
def test_recorded_run_equals_offline_replay(tmp_path, graph_timeouts):
    from og_planner.demo.cli import run_info_text
    from og_planner.demo.graph import run_plans
    from og_planner.report.cli import main

    bag = tmp_path / 'run_bag'
    # What og-demo does: the graph with the recorder, seeded executions, run_info, close.
    with _recording_graph(tmp_path, bag, graph_timeouts) as graph:
        results = run_plans(graph.client, seed=SEED)
        assert all(r.success and r.executed_success for r in results), results
        assert graph.finish_recording(run_info_text('paper_range_squared', results, SEED, 10,
                                                    0, graph.params_file)) == 0

    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert [p['label'] for p in summary['plans']] == [r.label for r in results]
    # A tracker without execution_events (before issue 12): the order rule, and a note.
    order_note = 'no execution_events recorded: executions matched to plans in order'
    assert [n for n in summary['notes'] if n != order_note] == [], summary['notes']
    assert [e['matched'] for e in summary['executions']] == \
        ['order' if order_note in summary['notes'] else 'identity'] * len(results)
    for plan, result in zip(summary['plans'], results):
        assert plan['status'] == result.solver_status
        assert plan['executed']['steps'] == 7 and plan['truth'] is not None
        assert plan['executed']['trace'] == pytest.approx(result.executed_traces, abs=0)
        check = plan['replay_check']
        assert check['seed'] == SEED
        # The execution equals its offline replay to round-off (state units, of order 1).
        for key in ('max_abs_truth_diff', 'max_abs_mean_diff', 'max_abs_cov_diff'):
            assert check[key] <= 1e-12, check
        assert plan['monte_carlo']['runs'] == 10
    assert Path(out / 'report.md').read_text().count('Offline replay with seed 5') == len(results)


def _tracker_publishes_events(node) -> bool:
    """Whether the tracker node offers ``execution_events`` itself (issue 12's tracker)."""
    return any(info.node_name == 'tracker'
               for info in node.get_publishers_info_by_topic('/execution_events'))


@pytest.mark.timeout(300)
def test_two_executions_of_one_plan_are_reported_with_the_plan_id(tmp_path, graph_timeouts):
    """One plan executed twice through the real graph, recorded: og-report lists both.

    The tracker of issue 12 publishes ``execution_events`` (execution id = the goal id);
    a tracker without them is stood in for by this client, which then publishes the same
    events around each goal with the goal id it chose: ``started`` before sending the goal
    (stamped before the tracker's prior), the final event after the result (stamped after
    its last belief). Either way og-report must report two executions of the plan, by id.
    """
    import uuid

    from og_interfaces_msgs.action import Execute
    from og_interfaces_msgs.msg import ExecutionEvent
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from unique_identifier_msgs.msg import UUID

    from og_planner.ros.processes import wait_until
    from og_planner.report.cli import main
    from og_planner.report.run_info import make_run_info

    bag = tmp_path / 'run_bag'
    results, ids = [], []
    with _recording_graph(tmp_path, bag, graph_timeouts) as graph:
        client, node = graph.client, graph.client.node
        own_events = not _tracker_publishes_events(node)
        events = None
        if own_events:  # the stand-in: recorded like the tracker's (the recorder subscribes)
            events = node.create_publisher(ExecutionEvent, 'execution_events',
                                           QoSProfile(depth=100))

            def subscribed() -> bool:
                client.executor.spin_once(timeout_sec=0.01)
                return events.get_subscription_count() >= 1
            wait_until(subscribed, graph_timeouts['timeout'],
                       what='the recorder to subscribe to execution_events')

        def publish(eid: str, plan_id: str, event: str, step: int = 0, message: str = ''):
            msg = ExecutionEvent(execution_id=eid, plan_id=plan_id, step=step, event=event,
                                 message=message)
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'map'
            events.publish(msg)

        response = client.plan('initial')
        assert response.success, response.message
        plan = response.trajectory
        assert plan.plan_id and plan.revision == 0
        for seed in (SEED, SEED + 1):
            client.reset(seed)
            goal_id = uuid.uuid4()
            eid = goal_id.hex
            ids.append(eid)
            if own_events:
                publish(eid, plan.plan_id, 'started')
            handle = client._wait(client.execute_client.send_goal_async(
                Execute.Goal(plan=plan), goal_uuid=UUID(uuid=list(goal_id.bytes))),
                'execute goal')
            assert handle.accepted
            result = client._wait(handle.get_result_async(), 'execute result',
                                  timeout=graph_timeouts['timeout'] + 60.0).result
            assert result.success, result.message
            if own_events:
                publish(eid, plan.plan_id, 'succeeded', len(plan.controls) // 2,
                        result.message)
            results.append(result)
        if own_events:
            assert events.wait_for_all_acked(Duration(seconds=30))
        info = make_run_info('paper_range_squared', [
            {'label': 'initial', 'objective': 'initial', 'executed': True}],
            execution_seed=None, monte_carlo_runs=10)
        assert graph.finish_recording(info) == 0

    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert [p['label'] for p in summary['plans']] == ['initial']
    assert summary['notes'] == [], summary['notes']
    got = [(e['execution_id'], e['plan'], e['plan_id'], e['matched'], e['outcome'], e['steps'])
           for e in summary['executions']]
    assert got == [(eid, 'initial', plan.plan_id, 'identity', 'succeeded', 7) for eid in ids]
    for e, result in zip(summary['executions'], results):
        assert e['executed_trace'] == pytest.approx(list(result.executed_traces), abs=0)
        assert e['planned_trace'] == pytest.approx(list(result.planned_traces), abs=0)
        assert e['revisions_followed'] == [0] and e['truth'] is not None
    report = (out / 'report.md').read_text()
    assert '## Executions' in report and f'`{plan.plan_id}`' in report
    assert all(f'`{eid}`' in report for eid in ids)


@pytest.mark.timeout(300)
def test_executions_with_replans_are_reported_with_their_revisions(tmp_path, graph_timeouts):
    """Two executions of one plan, replanning every 3 steps: each with its replans.

    Needs the tracker of issue 12 (it publishes ``execution_events`` and replans through the
    planner's ``plan`` service, which publishes every replan on ``planned_trajectory``);
    skipped with a tracker without events. The planned ``tr P⁺_t`` og-report compares
    at each step (the revision in force) must be the one the tracker's feedback reported.
    """
    import uuid

    from og_interfaces_msgs.action import Execute
    from unique_identifier_msgs.msg import UUID

    from og_planner.report.cli import main
    from og_planner.report.run_info import make_run_info

    bag = tmp_path / 'run_bag'
    runs = []
    # replan_accept always: noise-free, a replan is never predicted better than continuing
    with _recording_graph(tmp_path, bag, graph_timeouts, 'replan_mode:=every',
                          'replan_period:=3', 'replan_accept:=always') as graph:
        client = graph.client
        if not _tracker_publishes_events(client.node):
            pytest.skip('this tracker publishes no execution_events (before issue 12)')
        response = client.plan('initial')
        assert response.success, response.message
        plan = response.trajectory
        for seed in (SEED, SEED + 1):
            client.reset(seed)
            goal_id = uuid.uuid4()
            feedback = []
            handle = client._wait(client.execute_client.send_goal_async(
                Execute.Goal(plan=plan), feedback_callback=lambda f: feedback.append(
                    f.feedback), goal_uuid=UUID(uuid=list(goal_id.bytes))), 'execute goal')
            assert handle.accepted
            result = client._wait(handle.get_result_async(), 'execute result',
                                  timeout=graph_timeouts['timeout'] + 60.0).result
            graph.spin_until(lambda: len(feedback) >= len(result.executed_beliefs) - 1, 5.0)
            runs.append((goal_id.hex, result, list(feedback)))
        info = make_run_info('paper_range_squared', [
            {'label': 'initial', 'objective': 'initial', 'executed': True,
             'plan_id': plan.plan_id}], execution_seed=None, monte_carlo_runs=10)
        assert graph.finish_recording(info) == 0

    out = tmp_path / 'report'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert [p['label'] for p in summary['plans']] == ['initial']  # replans are no plans
    assert summary['notes'] == [], summary['notes']
    executions = summary['executions']
    assert [(e['execution_id'], e['plan_id'], e['matched']) for e in executions] == [
        (eid, plan.plan_id, 'identity') for eid, _, _ in runs]
    for e, (_, result, feedback) in zip(executions, runs):
        assert (e['outcome'] == 'succeeded') == bool(result.success), (e, result.message)
        assert e['steps'] == len(result.executed_beliefs) - 1 == 7
        assert e['executed_trace'] == pytest.approx(list(result.executed_traces), abs=0)
        assert int(result.replans) >= 1
        assert len([r for r in e['replans'] if r['ok']]) == int(result.replans)
        assert e['revisions_followed'] == list(range(int(result.revision) + 1))
        assert all(r['recorded'] for r in e['revisions']), e['revisions']
        assert [r['start_step'] for r in e['revisions']] == \
            [0] + [r['step'] for r in e['replans'] if r['ok']]
        # The planned covariance in force, step by step, is what the tracker compared with
        # (at the steps whose feedback arrived: rclpy drops feedback that comes after the
        # result).
        assert feedback and all(1 <= f.step <= 7 for f in feedback)
        for f in feedback:
            assert e['planned_trace'][f.step] == pytest.approx(f.planned_trace, rel=1e-12)
    report = (out / 'report.md').read_text()
    assert '## Executions' in report and 'revision in force' in report
