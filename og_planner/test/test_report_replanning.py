"""Tests of the reports' executions with and without replanning (issue 12).

``offline_record`` executes every plan without and with replanning on deviation (the same
seeds, the plan's own filter); the rows of ``replanning_rows`` against direct Monte Carlos;
the section of ``report.md``; a record without replanning modes keeps today's report.
"""
from __future__ import annotations

import json

import pytest

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.report.experiments import offline_record
from og_planner.report.markdown import render_markdown
from og_planner.report.records import REPLAN_POLICIES, ReportError, run_replanning_monte_carlo
from og_planner.report.summary import clean, replanning_rows, summarize


@pytest.fixture(scope='module')
def record():
    return offline_record('paper_range_squared', runs=3, seed=2, execution_seed=None)


def test_every_plan_with_and_without_replanning(record):
    rows = replanning_rows(record)
    assert [(r['label'], r['mode']) for r in rows] == [
        (p.label, m) for p in record.plans for m in ('off', 'deviation')]
    by = {(r['label'], r['mode']): r for r in rows}
    for p in record.plans:
        assert by[(p.label, 'off')]['executed_sum_mse'] == p.executions[p.filter].sum_mse_trace
        direct = monte_carlo(record.problem, p.states, p.controls, p.covariances,
                             MonteCarloSettings(runs=3, seed=2,
                                                execution=ExecutionSettings(
                                                    filter=p.filter, objective=p.objective,
                                                    measure=p.measure or None,
                                                    replan=REPLAN_POLICIES['deviation'])))
        row = by[(p.label, 'deviation')]
        assert row['executed_sum_mse'] == pytest.approx(direct.sum_mse_trace, rel=1e-12)
        assert row['replans_per_run'] == direct.replans_per_run
        assert row['success_fraction'] == direct.success_fraction
        assert row['attempted_replans'] == (row['accepted_replans'] + row['rejected_replans']
                                            + row['failed_replans']) == direct.attempted_replans
    assert any(r['replans_per_run'] > 0 for r in rows if r['mode'] == 'deviation')


def test_report_has_the_replanning_table(record):
    summary = json.loads(json.dumps(summarize(record), allow_nan=False))
    text = render_markdown(summary)
    assert '## Executed with and without replanning' in text
    table = [ln for ln in text.splitlines() if ln.startswith('| T-LQG | EKF | deviation |')]
    assert len(table) == 1
    row = next(r for r in summary['replanning']
               if (r['label'], r['mode']) == ('tlqg', 'deviation'))
    assert (f"| {row['attempted_replans']} / {row['accepted_replans']} / "
            f"{row['rejected_replans']} / {row['failed_replans']}") in table[0]
    assert summary['plans'][0]['replanned']['deviation']['replan']['mode'] == 'deviation'


def test_without_replan_modes_the_report_is_unchanged(record):
    record.replan_modes = ()
    try:
        summary = clean(summarize(record))
        assert summary['replanning'] == []
        assert 'with and without replanning' not in render_markdown(summary)
    finally:
        record.replan_modes = ('deviation',)


def test_unknown_replan_mode_is_refused(record):
    record.replan_modes = ('sometimes',)
    try:
        with pytest.raises(ReportError, match='replan_modes'):
            run_replanning_monte_carlo(record, False)
    finally:
        record.replan_modes = ('deviation',)


def test_replanning_figure_only_with_replanning(record, tmp_path):
    import matplotlib.text

    from og_planner.report.figures import FIGURES, PLOTS
    from og_planner.report.writer import write_report
    paths = write_report(record, tmp_path / 'with')
    assert paths['replanning'].is_file()
    summary = json.loads(paths['summary'].read_text())
    fig = PLOTS['replanning'](summary)
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legends) == 1
    gids = {a.get_gid() for a in fig.findobj() if a.get_gid()}
    assert {f'replan:{p.label}:{m}' for p in record.plans
            for m in ('off', 'deviation')} <= gids
    texts = [t.get_text() for t in fig.findobj(matplotlib.text.Text)]
    assert 'replanning deviation' in texts
    assert '![replanning](replanning.png)' in paths['report'].read_text()
    record.replan_modes = ()
    try:
        plain = write_report(record, tmp_path / 'without')
        assert 'replanning' not in plain and set(json.loads(
            plain['summary'].read_text())['figures']) == set(FIGURES)
    finally:
        record.replan_modes = ('deviation',)
