"""Tests of the reports' executions with and without replanning (issues 12 and 22).

``offline_record`` executes every plan with every filter (here the EKF and the Gaussian-sum
filter, and lin_aware also with its SLR) without and with replanning on deviation (the same
seeds); the rows of ``replanning_rows`` against direct Monte Carlos; a missing filter's
replanning cell fails; the section of ``report.md``; the lowest executed cell over every
mode; the compact README table; a record without replanning modes keeps today's report.
"""
from __future__ import annotations

import json

import pytest

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.evaluation.promise import promise_verdict
from og_planner.core.execution.run import ExecutionSettings
from og_planner.report.claims import fmt
from og_planner.report.experiments import offline_record
from og_planner.report.markdown import readme_table, render_markdown
from og_planner.report.records import (
    REPLAN_POLICIES,
    ReportError,
    count_cells,
    plan_filters,
    replan_filters,
    run_replanning_monte_carlo,
)
from og_planner.report.summary import clean, lowest_executed, replanning_rows, summarize

RUNS, SEED = 3, 2
FILTERS = ('ekf', 'gsf')


@pytest.fixture(scope='module')
def record():
    return offline_record('paper_range_squared', runs=RUNS, seed=SEED, execution_seed=None,
                          filters=FILTERS)


@pytest.fixture(scope='module')
def summary(record):
    return json.loads(json.dumps(summarize(record), allow_nan=False))


def _cells(record):
    return [(p.label, f, m) for p in record.plans for f in plan_filters(record, p)
            for m in ('off', 'deviation')]


def test_every_plan_with_every_filter_with_and_without_replanning(record):
    rows = replanning_rows(record)
    assert [(r['label'], r['filter'], r['mode']) for r in rows] == _cells(record)
    assert {r['filter'] for r in rows} == {'ekf', 'gsf', 'slr'}
    assert count_cells(record) == len(rows)
    by = {(r['label'], r['filter'], r['mode']): r for r in rows}
    for p in record.plans:
        for flt in plan_filters(record, p):
            off = by[(p.label, flt, 'off')]
            assert off['executed_sum_mse'] == p.executions[flt].sum_mse_trace
            assert off['plan_filter'] == p.filter and off['seed_blocks'] is None
            row = by[(p.label, flt, 'deviation')]
            mc = p.replanned['deviation'][flt]
            assert row['executed_sum_mse'] == mc.sum_mse_trace
            assert (row['runs'], row['seed']) == (RUNS, SEED)  # common random numbers
            assert row['attempted_replans'] == (row['accepted_replans'] + row['rejected_replans']
                                                + row['failed_replans']) == mc.attempted_replans
            verdict = promise_verdict(mc, label=p.label, objective=p.objective)
            assert row['ratio'] == pytest.approx(verdict.ratio, rel=1e-12)
            assert row['planned_sum_trace'] == pytest.approx(p.sum_planned_trace, rel=1e-12)
            assert row['multimodal'] == (flt == 'gsf')
    # Two cells against direct Monte Carlos with the same seeds.
    for label, flt in (('tlqg', 'gsf'), ('lin_aware', 'ekf')):
        p = next(p for p in record.plans if p.label == label)
        direct = monte_carlo(record.problem, p.states, p.controls, p.covariances,
                             MonteCarloSettings(runs=RUNS, seed=SEED, execution=ExecutionSettings(
                                 filter=flt, objective=p.objective, measure=p.measure or None,
                                 replan=REPLAN_POLICIES['deviation'])))
        row = by[(label, flt, 'deviation')]
        assert row['executed_sum_mse'] == pytest.approx(direct.sum_mse_trace, rel=1e-12)
        assert row['replans_per_run'] == direct.replans_per_run
        assert row['success_fraction'] == direct.success_fraction
    assert any(r['replans_per_run'] > 0 for r in rows if r['mode'] == 'deviation')


def test_a_missing_replanning_cell_of_a_filter_fails(record, summary):
    """Every plan has a replanning Monte Carlo with every filter, in summary.json too."""
    for p, entry in zip(record.plans, summary['plans']):
        assert set(entry['replanned']) == {'deviation'}
        assert list(entry['replanned']['deviation']) == plan_filters(record, p), p.label
        for flt, mc in entry['replanned']['deviation'].items():
            assert mc['filter']['name'] == flt and mc['replan']['mode'] == 'deviation'
    p = record.plans[1]
    kept = p.replanned['deviation'].pop('gsf')
    try:
        cells = {(r['label'], r['filter'], r['mode']) for r in replanning_rows(record)}
        assert (p.label, 'gsf', 'deviation') not in cells
        assert len(cells) == len(_cells(record)) - 1
    finally:
        p.replanned['deviation']['gsf'] = kept


def test_replan_filters_choose_the_replanning_cells(record, capsys):
    """``--replan-filters``: fewer replanning cells, each plan always with its own filter."""
    from og_planner.report.cli import main_all

    assert record.replan_filters is None
    assert all(replan_filters(record, p) == plan_filters(record, p) for p in record.plans)
    full = count_cells(record)
    record.replan_filters = ('gsf',)
    try:
        assert {p.label: replan_filters(record, p) for p in record.plans} == {
            p.label: (['gsf', 'slr'] if p.label == 'lin_aware' else ['ekf', 'gsf'])
            for p in record.plans}
        record.replan_filters = ('iekf',)  # not a filter of the record: only the own ones
        assert all(replan_filters(record, p) == [p.filter] for p in record.plans)
        assert count_cells(record) == full - sum(len(plan_filters(record, p)) - 1
                                                 for p in record.plans)
    finally:
        record.replan_filters = None
    with pytest.raises(SystemExit) as exc:
        main_all(['--filters', 'ekf,gsf', '--replan-filters', 'iekf', '--runs', '1'])
    assert exc.value.code == 2 and '--replan-filters' in capsys.readouterr().err


def test_report_has_the_replanning_table(record, summary):
    text = render_markdown(summary)
    assert '## Executed with and without replanning' in text
    section = text.split('## Executed with and without replanning', 1)[1].split('\n## ', 1)[0]
    titles = {'ekf': 'EKF', 'gsf': 'GSF', 'slr': 'SLR'}
    for r in summary['replanning']:
        head = f'| {r["title"]} | {titles[r["filter"]]} | {r["mode"]} | '
        lines = [ln for ln in section.splitlines() if ln.startswith(head)]
        assert len(lines) == 1, head
        cells = lines[0].split(' | ')
        assert (f"{r['attempted_replans']} / {r['accepted_replans']} / "
                f"{r['rejected_replans']} / {r['failed_replans']}") in lines[0]
        assert f'{fmt(r["ratio"], 3)} [' in lines[0]
        # the ambiguous steps where the filter is multi-modal, else a dash
        assert cells[-2] == (str(r['ambiguous_steps']) if r['filter'] == 'gsf' else '—')


def test_lowest_executed_over_every_plan_filter_and_mode(summary):
    cells = [{**r, 'mode': 'off'} for r in summary['promise']] + [
        r for r in summary['replanning'] if r['mode'] != 'off']
    low = min(cells, key=lambda r: r['executed_sum_mse'])
    got = summary['lowest_executed']
    assert (got['label'], got['filter'], got['mode']) == (low['label'], low['filter'],
                                                          low['mode'])
    assert got['verdict'] in ('kept surely', 'kept', 'not kept')
    assert summary['best_execution']['executed_sum_mse'] == min(
        r['executed_sum_mse'] for r in summary['promise'])
    # A replanning cell made the lowest is named with its mode, in the report too.
    rows = [dict(r) for r in summary['replanning']]
    target = next(r for r in rows if (r['label'], r['filter'], r['mode']) ==
                  ('og', 'gsf', 'deviation'))
    target['executed_sum_mse'] = 1e-6
    got = lowest_executed(summary['promise'], rows)
    assert (got['label'], got['filter'], got['mode']) == ('og', 'gsf', 'deviation')
    text = render_markdown({**summary, 'replanning': rows, 'lowest_executed': got})
    assert ('Lowest executed Σ tr MSE of every plan × filter × replanning mode: OG (condition '
            'number) executed with the GSF, replanning on deviation: MC Σ tr MSE 1e-06') in text
    assert 'Lowest executed Σ tr MSE without replanning: ' in text


def test_readme_table_the_best_filter_of_each_plan(summary):
    lines = readme_table({'paper_range_squared': summary})
    table = [ln for ln in lines if ln.startswith('| paper_range_squared |')]
    assert len(table) == len(summary['plans'])
    for line, plan in zip(table, summary['plans']):
        label = plan['label']
        off = min((r for r in summary['promise'] if r['label'] == label),
                  key=lambda r: r['executed_sum_mse'])
        on = min((r for r in summary['replanning']
                  if r['label'] == label and r['mode'] == 'deviation'),
                 key=lambda r: r['executed_sum_mse'])
        _, title, planned, without, with_ = line.split(' | ')
        assert title == plan['title'] and planned == fmt(plan['sum_planned_trace'], 3)
        assert without.startswith(f'{off["filter_title"]} ')
        assert f'({fmt(off["ratio"], 3)})' in without
        assert with_.startswith(f'{on["filter_title"]} ')
        assert f'({fmt(on["ratio"], 3)})' in with_
    low = summary['lowest_executed']
    assert sum(f'**{fmt(low["executed_sum_mse"], 3)}**' in ln for ln in table) >= 1


def test_without_replan_modes_the_report_is_unchanged(record):
    record.replan_modes = ()
    try:
        summary = clean(summarize(record))
        assert summary['replanning'] == []
        assert 'with and without replanning' not in render_markdown(summary)
        low = summary['lowest_executed']
        assert low['mode'] == 'off' and low['label'] == summary['best_execution']['label']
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
    assert {f'replan:{label}:{flt}:{m}' for label, flt, m in _cells(record)} <= gids
    texts = [t.get_text() for t in fig.findobj(matplotlib.text.Text)]
    assert 'replanning deviation' in texts
    assert {'executed with the EKF', 'executed with the GSF', 'executed with the SLR'} <= set(
        texts)
    assert '![replanning](replanning.png)' in paths['report'].read_text()
    record.replan_modes = ()
    try:
        plain = write_report(record, tmp_path / 'without')
        assert 'replanning' not in plain and set(json.loads(
            plain['summary'].read_text())['figures']) == set(FIGURES)
    finally:
        record.replan_modes = ('deviation',)
