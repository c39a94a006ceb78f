"""og-demo's plans (issue 11): the paper's three and the linearization-aware plan.

And the run_info record that names each plan's label and filter (what og-report reads).
"""
import json

from og_planner.demo import cli as demo
from og_planner.demo.graph import DEFAULT_PLANS, ExecutedPlan
from og_planner.report.run_info import parse_run_info


def test_default_plans_are_the_papers_three_and_lin_aware():
    assert [label for label, _, _ in DEFAULT_PLANS] == ['initial', 'og', 'tlqg', 'lin_aware']
    assert DEFAULT_PLANS[-1] == ('lin_aware', 'lin_aware', '')


def _executed(label, objective, filter_name):
    return ExecutedPlan(label=label, objective=objective, measure='', success=True,
                        message='ok', solver_status='converged', iterations=3,
                        solve_time=0.01, objective_value=0.4, planned_sum_trace=0.4,
                        executed_success=True, executed_message='done', filter=filter_name,
                        executed_filter=filter_name)


def test_run_info_lists_every_plan_with_its_filter(tmp_path):
    results = [_executed('tlqg', 'tlqg', 'ekf'), _executed('lin_aware', 'lin_aware', 'slr')]
    text = demo.run_info_text('paper_range_squared', results, 0, 10, 0, tmp_path / 'p.yaml')
    info = parse_run_info(text)
    assert [(p['label'], p['filter'], p['executed_filter']) for p in info['plans']] == [
        ('tlqg', 'ekf', 'ekf'), ('lin_aware', 'slr', 'slr')]
    assert json.loads(text)['plans'][1]['objective'] == 'lin_aware'


def test_format_table_names_the_filter():
    text = demo.format_table([_executed('lin_aware', 'lin_aware', 'slr')])
    assert 'filter=slr' in text and 'lin_aware' in text


def test_a_failed_verdict_is_shown_and_is_not_a_graph_failure():
    ok = _executed('tlqg', 'tlqg', 'ekf')
    ok.planned_traces, ok.executed_traces = [0.05, 0.04, 0.03], [0.05, 0.04, 0.03]
    bad = _executed('og', 'og', 'ekf')
    bad.planned_traces, bad.executed_traces = [0.05, 0.04, 0.03], [0.05, 0.04, 0.03]
    bad.executed_success, bad.executed_steps = False, 2
    bad.verdict_reasons = ['final estimate not inside the goal ball']
    text = demo.format_table([ok, bad])
    assert 'execution verdict: consistent' in text
    assert 'execution verdict: failed (final estimate not inside the goal ball)' in text
    assert ok.graph_ok and bad.graph_ok  # every step ran: a finding, not a graph failure
    bad.executed_steps = 1  # stopped early: the graph did fail
    assert not bad.graph_ok
    bad.verdict_reasons, bad.executed_steps = [], 2  # aborted without a verdict
    assert not bad.graph_ok


def test_replans_are_shown():
    r = _executed('tlqg', 'tlqg', 'ekf')
    r.planned_traces, r.executed_traces = [0.05, 0.04], [0.05, 0.04]
    assert 'replanned' not in demo.format_table([r])
    r.replans, r.replan_failures, r.revision = 3, 1, 3
    assert 'replanned 3 times from the live belief (revision 3; 1 replans failed)' in (
        demo.format_table([r]))
