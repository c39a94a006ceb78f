"""Tests of :mod:`og_planner.report`: summary, figures, claims, og-report and og-report-all.

A small synthetic record (the paper_range_squared initial path and two hand-made paths,
evaluated, a few Monte-Carlo runs) is written out; ``summary.json`` must hold what the
figures draw (they are drawn from it). The claim logic runs on hand-made numbers. og-report
reads bags written here with :class:`og_planner.bag.writer.BagWriter` (a good one recomputes the
same numbers as offline; bad ones exit 1 with a one-line message saying what is wrong),
and og-report-all runs one scenario with few runs.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo, simulate_run
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan as plan_problem
from og_planner.core.evaluation.promise import compare_executions
from og_planner.core.models.scenarios import load_scenario
from og_planner.report.claims import CLOSE_THRESHOLD, evaluate_claims
from og_planner.report.figures import (
    FIGURES,
    plot_planned_traces,
    plot_planned_vs_executed,
    plot_trajectories,
)
from og_planner.report.records import PlanRecord, ReportError, RunRecord
from og_planner.report.cli import main, main_all
from og_planner.report.run_info import make_run_info, parse_run_info
from og_planner.report.experiments import README_TABLE, offline_record
from og_planner.report.markdown import best_execution_text, readme_table
from og_planner.report.summary import summarize
from og_planner.report.writer import write_report
from og_planner.report.bag_matching import execution_filter, plan_filter
from og_planner.report.claims import fmt
from og_planner.report.figures import PLOTS
from og_planner.report.records import count_cells, run_monte_carlo
from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
from og_planner.core.evaluation.seed_blocks import DEFAULT_SEED_BLOCKS, assess_blocks
from og_planner.report.markdown import heavy_tail_flag, promise_table

RUNS = 12

#: What the replay check's differences may be [state units, of order 1]: round-off, not
#: bit for bit (the same arithmetic on another CPU differs in the last bits).
REPLAY_ROUND_OFF = 1e-12


def _record(runs: int = RUNS) -> RunRecord:
    """Three evaluated plans of paper_range_squared with an offline execution and MC each."""
    problem = load_scenario('paper_range_squared').validate()
    U0 = problem.initial_guess()
    bend = np.zeros_like(U0)
    bend[:3, 0], bend[4:, 0] = 0.25, -0.25  # out east for three steps, back for three
    plans = []
    for label, objective, measure, U in (('initial', 'initial', '', U0),
                                         ('og', 'og', 'condition_number', U0 + bend),
                                         ('tlqg', 'tlqg', '', U0 - 0.5 * bend)):
        ev = evaluate(problem, U)
        run = simulate_run(problem, ev.states, ev.controls, ev.evolution.P_post, seed=3)
        plans.append(PlanRecord(
            label=label, objective=objective, measure=measure, status='evaluated',
            iterations=0, solve_time=0.001, states=ev.states, controls=ev.controls,
            covariances=ev.evolution.P_post, objective_value=ev.objective_value,
            executed_means=run.estimates, executed_covariances=run.covariances,
            executed_source='offline replay', truth=run.true_states, execution_seed=3,
            monte_carlo=monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                                    MonteCarloSettings(runs=runs, seed=7))))
    return RunRecord(scenario='paper_range_squared', problem=problem, plans=plans,
                     seeds={'execution': 3, 'monte_carlo': 7}, monte_carlo_runs=runs,
                     source='test')


@pytest.fixture(scope='module')
def record() -> RunRecord:
    return _record()


@pytest.fixture(scope='module')
def written(record, tmp_path_factory):
    out = tmp_path_factory.mktemp('report')
    return out, write_report(record, out)


# -- files and re-draw data ---------------------------------------------------------------

def test_report_writes_every_file(written):
    out, paths = written
    for key in ('summary', 'report', *FIGURES):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    for name in FIGURES.values():
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    text = (out / 'report.md').read_text()
    for needle in ('| initial path |', '| OG (condition number) |', '| T-LQG |',
                   'planned Σ tr P⁺', 'MC Σ tr MSE', 'bootstrap', '## The paper\'s claims'):
        assert needle in text, needle


def test_summary_holds_the_numbers_of_the_record(written, record):
    out, _ = written
    s = json.loads((out / 'summary.json').read_text())
    assert [p['label'] for p in s['plans']] == ['initial', 'og', 'tlqg']
    for plan, rec, row in zip(s['plans'], record.plans, s['table']):
        np.testing.assert_allclose(plan['states'], rec.states, rtol=0, atol=0)
        np.testing.assert_allclose(plan['planned_covariances'], rec.covariances, rtol=0, atol=0)
        np.testing.assert_allclose(plan['planned_trace'], rec.planned_trace, rtol=0, atol=0)
        assert row['sum_planned_trace'] == rec.sum_planned_trace
        mc = rec.monte_carlo
        assert plan['monte_carlo']['sum_mse_trace'] == mc.sum_mse_trace
        assert row['ratio'] == mc.sum_ratio
        np.testing.assert_allclose(plan['monte_carlo']['mse_trace'], mc.mse_trace, rtol=0)
        np.testing.assert_allclose(plan['monte_carlo']['mse_trace_band'], mc.mse_trace_band)
        np.testing.assert_allclose(plan['executed']['trace'],
                                   np.trace(rec.executed_covariances, axis1=1, axis2=2))
        assert row['sum_executed_trace'] == pytest.approx(
            np.trace(rec.executed_covariances[1:], axis1=1, axis2=2).sum(), rel=1e-15)
        assert plan['replay_check'] is None  # the execution *is* the offline replay
    assert json.loads(json.dumps(s)) == s  # strict JSON (no NaN)


def _lines(fig, gid):
    return [a for ax in fig.axes for a in ax.get_children() if a.get_gid() == gid]


def test_figures_redraw_from_summary(written, record):
    """The figures are drawn from summary.json alone, with exactly its numbers."""
    out, _ = written
    s = json.loads((out / 'summary.json').read_text())
    fig = plot_planned_traces(s)
    for plan in record.plans:
        (line,) = _lines(fig, f'planned:{plan.label}')
        np.testing.assert_array_equal(line.get_ydata(), plan.planned_trace)
    fig = plot_planned_vs_executed(s)
    for plan in record.plans:
        (mse,) = _lines(fig, f'mse:{plan.label}')
        np.testing.assert_array_equal(mse.get_ydata(), plan.monte_carlo.mse_trace)
        (mean_P,) = _lines(fig, f'mean_P:{plan.label}')
        np.testing.assert_array_equal(mean_P.get_ydata(), plan.monte_carlo.mean_P_trace)
        (band,) = _lines(fig, f'mse_band:{plan.label}')
        verts = band.get_paths()[0].vertices
        assert np.isclose(verts[:, 1].max(), plan.monte_carlo.mse_trace_band[1].max())
    fig = plot_trajectories(s)
    from og_planner.core.models.geometry import covariance_ellipse
    for plan in record.plans:
        paths = _lines(fig, f'path:{plan.label}')
        assert paths, plan.label
        np.testing.assert_array_equal(paths[0].get_xydata(), plan.states[:, :2])
        for t in (0, 3, 7):
            (ell,) = _lines(fig, f'ellipse:{plan.label}:{t}')[:1]
            a, b, yaw = covariance_ellipse(plan.covariances[t][:2, :2])
            assert ell.center == pytest.approx(tuple(plan.states[t, :2]))
            assert ell.width == pytest.approx(2 * a) and ell.height == pytest.approx(2 * b)
            assert ell.angle == pytest.approx(np.degrees(yaw))


#: Recorded topic names (relative and as a namespace would give them): never in a figure.
_TOPICS = ('executed_belief', 'planned_trajectory', 'ground_truth_state', '_action',
           'run_info', '/ns/')


def _texts(fig):
    import matplotlib.text
    return [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()]


@pytest.mark.parametrize('key', sorted(FIGURES))
def test_figures_have_one_unclipped_legend_and_no_topic_names(written, key):
    """Check one legend per figure, inside the saved canvas, and the texts.

    No topic name in any text (a ROS execution's source names its topic); symbols in
    mathtext, not a literal ``P⁺_t``.
    """
    out, _ = written
    s = json.loads((out / 'summary.json').read_text())
    for plan in s['plans']:
        plan['executed']['source'] = 'ROS execution (/ns/executed_belief)'
    fig = PLOTS[key](s)
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert len(legends) == 1, f'{key}: {len(legends)} legends'
    fig.canvas.draw()
    box, page = legends[0].get_window_extent(), fig.bbox
    assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1, (key, box, page)
    assert page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1, (key, box, page)
    for ax in fig.axes:  # the legend covers no axes
        assert not box.overlaps(ax.get_window_extent()), (key, box, ax.get_window_extent())
    texts = _texts(fig)
    for text in texts:
        assert not any(topic in text for topic in _TOPICS), (key, text)
        assert '⁺_' not in text and 'P⁺' not in text, (key, text)
    if key != 'nees':
        assert any(r'P^+_t' in t and t.count('$') >= 2 for t in texts), key


def test_trajectory_panels_share_limits_and_aspect(written):
    """The OG and T-LQG panels have the same axis limits, equal aspect, all data inside."""
    out, _ = written
    fig = plot_trajectories(json.loads((out / 'summary.json').read_text()))
    axes = fig.axes
    assert len(axes) == 2
    assert axes[0].get_xlim() == axes[1].get_xlim()
    assert axes[0].get_ylim() == axes[1].get_ylim()
    for ax in axes:
        assert ax.get_aspect() == 1.0
        (x0, x1), (y0, y1), data = ax.get_xlim(), ax.get_ylim(), ax.dataLim
        assert x0 <= data.x0 and data.x1 <= x1 and y0 <= data.y0 and data.y1 <= y1
    fig.canvas.draw()
    w = [ax.get_window_extent() for ax in axes]
    assert w[0].width == pytest.approx(w[1].width) and w[0].height == pytest.approx(w[1].height)


# -- claims -----------------------------------------------------------------------------

def _verdicts(scenario, values):
    return {c.claim: c for c in evaluate_claims(scenario, values)}


def test_claims_confirmed_and_not_confirmed():
    v = _verdicts('paper_range_squared', {'initial': 0.57, 'og': 0.62, 'tlqg': 0.36})
    assert v['og_worse_than_initial'].confirmed is True
    assert v['tlqg_best'].confirmed is True
    assert '0.62 > initial 0.57' in v['og_worse_than_initial'].detail
    v = _verdicts('paper_range', {'initial': 2.6, 'og': 2.3, 'tlqg': 0.97})
    assert v['og_worse_than_initial'].confirmed is False
    assert v['og_worse_than_initial'].verdict == 'not confirmed'
    assert v['tlqg_best'].confirmed is True
    v = _verdicts('paper_range', {'initial': 2.6, 'og': 2.9, 'tlqg': 2.7})
    assert v['tlqg_best'].confirmed is False and 'smallest is initial path' in v['tlqg_best'].detail
    v = _verdicts('paper_range_low_noise', {'initial': 1.00, 'og': 1.09, 'tlqg': 0.995})
    assert v['all_close'].confirmed is True  # spread 9.5 %
    v = _verdicts('paper_range_low_noise', {'initial': 1.00, 'og': 1.12, 'tlqg': 1.0})
    assert v['all_close'].confirmed is False and '12.0%' in v['all_close'].detail
    assert f'{CLOSE_THRESHOLD:.0%}' in v['all_close'].statement
    # Ties are not "larger" / "smallest".
    v = _verdicts('paper_range_squared', {'initial': 1.0, 'og': 1.0, 'tlqg': 1.0})
    assert v['og_worse_than_initial'].confirmed is False and v['tlqg_best'].confirmed is False


def test_claims_not_evaluable_and_unknown_scenario():
    v = _verdicts('paper_range_squared', {'initial': 0.5, 'og': None, 'tlqg': float('nan')})
    assert v['og_worse_than_initial'].confirmed is None
    assert v['og_worse_than_initial'].verdict == 'not evaluable'
    assert 'og' in v['og_worse_than_initial'].detail
    assert evaluate_claims('my_problem', {'initial': 1.0, 'og': 2.0, 'tlqg': 0.5}) == []
    close = evaluate_claims('paper_range_low_noise', {'initial': 1, 'og': 1.2, 'tlqg': 1},
                            threshold=0.25)
    assert close[0].confirmed is True and '25%' in close[0].statement


def test_summary_claims_use_planned_and_monte_carlo_sums(record):
    s = summarize(record)
    metrics = {(c['claim'], c['metric']) for c in s['claims']}
    assert metrics == {(c, m) for c in ('og_worse_than_initial', 'tlqg_best')
                       for m in ('sum_planned_trace', 'mc_sum_mse_trace')}
    planned = {p.label: p.sum_planned_trace for p in record.plans}
    for c in s['claims']:
        if c['claim'] == 'og_worse_than_initial' and c['metric'] == 'sum_planned_trace':
            assert c['confirmed'] == (planned['og'] > planned['initial'])


# -- run info ------------------------------------------------------------------------------

def test_run_info_round_trip_and_errors():
    text = make_run_info('paper_range', [{'label': 'og', 'objective': 'og', 'executed': True}],
                         execution_seed=5, monte_carlo_runs=50, monte_carlo_seed=9,
                         params_file='/x.yaml')
    info = parse_run_info(text)
    assert info['scenario'] == 'paper_range' and info['monte_carlo'] == {'runs': 50, 'seed': 9}
    assert info['execution_seed'] == 5 and info['params_file'] == '/x.yaml'
    for bad, what in (('{', 'not JSON'), ('[]', 'JSON object'),
                      ('{"format": "other"}', 'format'),
                      ('{"monte_carlo": {"runs": "many"}}', 'monte_carlo.runs'),
                      ('{"execution_seed": 1.5}', 'execution_seed')):
        with pytest.raises(ReportError, match=what):
            parse_run_info(bad)


# -- og-report on bags -------------------------------------------------------------------------

def _ros():
    """``wire_bytes`` (rclpy and the message packages needed: skipped without them)."""
    pytest.importorskip('og_interfaces_msgs.msg')
    pytest.importorskip('std_msgs.msg')
    pytest.importorskip('rclpy.serialization')
    from wire import wire_bytes
    return wire_bytes


def _write_run_bag(path: Path, record: RunRecord, run_info: str | None,
                   flush_interval: float | None = 0.25) -> None:
    """Write a bag as og-demo + recorder_node would leave it for ``record``."""
    wire_bytes = _ros()
    from std_msgs.msg import String

    from og_planner.bag.writer import BagWriter
    from og_planner.bag.qos import qos_profile
    from og_planner.ros.conversions import belief_to_msg, trajectory_to_msg

    reliable, latched = qos_profile('reliable'), qos_profile('reliable', 'transient_local')
    topics = {'/planned_trajectory': ('og_interfaces_msgs/msg/BeliefTrajectory', latched),
              '/executed_belief': ('og_interfaces_msgs/msg/BeliefState', reliable),
              '/ground_truth_state': ('og_interfaces_msgs/msg/BeliefState', reliable),
              '/run_info': ('std_msgs/msg/String', latched)}
    t = [1_700_000_000_000_000_000]

    def write(writer, topic, msg):
        t[0] += 1_000_000
        writer.write(topic, t[0], wire_bytes(msg))

    n = record.problem.start_mean.size
    with BagWriter(path, flush_interval=flush_interval) as writer:
        for topic, (msgtype, qos) in topics.items():
            writer.add_topic(topic, msgtype, [qos])
        write(writer, '/ground_truth_state', belief_to_msg(record.problem.start_mean,
                                                           np.zeros((n, n)), 0))  # start-up
        for p in record.plans:
            write(writer, '/planned_trajectory', trajectory_to_msg(
                record.problem, p.states, p.covariances, p.controls, p.objective, p.measure,
                filter_name=p.filter or 'ekf'))
            for k, x in enumerate(p.truth):
                write(writer, '/ground_truth_state', belief_to_msg(x, np.zeros((n, n)), k))
                write(writer, '/executed_belief', belief_to_msg(
                    p.executed_means[k], p.executed_covariances[k], k))
        if run_info is not None:
            write(writer, '/run_info', String(data=run_info))


def _run_info(record: RunRecord) -> str:
    return make_run_info(
        record.scenario,
        [{'label': p.label, 'objective': p.objective, 'measure': p.measure,
          'status': p.status, 'iterations': p.iterations, 'solve_time': p.solve_time,
          'objective_value': p.objective_value, 'executed': True,
          'execution_seed': p.execution_seed} for p in record.plans],
        execution_seed=record.seeds['execution'], monte_carlo_runs=record.monte_carlo_runs,
        monte_carlo_seed=record.seeds['monte_carlo'])


def test_og_report_rebuilds_the_numbers_from_a_bag(record, tmp_path, capsys):
    bag = tmp_path / 'run_bag'
    _write_run_bag(bag, record, _run_info(record))
    out = tmp_path / 'from_bag'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    assert capsys.readouterr().out.strip() == str(out / 'report.md')
    s = json.loads((out / 'summary.json').read_text())
    assert s['scenario'] == 'paper_range_squared' and s['source'] == f'bag {bag}'
    assert s['seeds'] == {'execution': 3, 'monte_carlo': 7} and s['notes'] == []
    for plan, rec in zip(s['plans'], record.plans):
        assert plan['label'] == rec.label and plan['status'] == 'evaluated'
        np.testing.assert_array_equal(plan['planned_covariances'], rec.covariances)
        np.testing.assert_array_equal(plan['executed']['means'], rec.executed_means)
        np.testing.assert_array_equal(plan['truth'], rec.truth)
        # The Monte Carlo re-run from the bag gives the offline numbers (the same math).
        assert plan['monte_carlo']['sum_mse_trace'] == pytest.approx(
            rec.monte_carlo.sum_mse_trace, rel=1e-12)
        np.testing.assert_allclose(plan['monte_carlo']['mean_nees'], rec.monte_carlo.mean_nees,
                                   rtol=1e-12, atol=0.0)
        # The recorded execution equals the offline replay of its seed, to round-off
        # (REPLAY_ROUND_OFF: 0.0 here, 8.9e-16 seen on another CPU).
        rc = plan['replay_check']
        assert rc['seed'] == 3
        for key in ('max_abs_mean_diff', 'max_abs_cov_diff', 'max_abs_truth_diff'):
            assert rc[key] <= REPLAY_ROUND_OFF, (key, rc[key])
        # A bag without filter fields: plans and executions assumed EKF; also the IEKF.
        assert plan['filter'] == 'ekf' and plan['executed']['filter'] == 'ekf'
        assert set(plan['executions']) == {'ekf', 'iekf'}
        assert plan['executions']['ekf'] == plan['monte_carlo']
    assert [(r['label'], r['filter']) for r in s['promise']] == [
        (p.label, f) for p in record.plans for f in ('ekf', 'iekf')]
    for name in FIGURES.values():
        assert (out / name).is_file()
    # og-report checks no seed blocks unless asked (--seed-blocks).
    assert s['seed_blocks'] == 0 and all(r['seed_blocks'] is None for r in s['promise'])
    assert all(r['mc_seed_blocks'] is None for r in s['table'])


def test_og_report_checks_seed_blocks_when_asked(record, tmp_path, capsys, no_figures):
    bag = tmp_path / 'run_bag'
    _write_run_bag(bag, record, _run_info(record))
    out = tmp_path / 'from_bag'
    assert main([str(bag), '-o', str(out), '--runs', '3', '--seed-blocks', '2',
                 '--no-progress']) == 0
    capsys.readouterr()
    s = json.loads((out / 'summary.json').read_text())
    assert s['seed_blocks'] == 2
    for r in s['promise']:
        c = r['seed_blocks']
        assert c['block_seeds'] == [7, 10, 13] and c['blocks'] == 2 and c['runs'] == 3
        assert c['sum_mse_trace'][0] == pytest.approx(r['executed_sum_mse'], rel=1e-12)
        assert c['band'] == pytest.approx(r['executed_interval'], rel=1e-12)
        assert len(c['sum_mse_trace']) == len(c['sum_ratio']) == 3 and len(c['inside']) == 2
    ekf = {r['label']: r['seed_blocks'] for r in s['promise'] if r['filter'] == 'ekf'}
    assert {r['label']: r['mc_seed_blocks'] for r in s['table']} == ekf
    for plan in s['plans']:
        assert set(plan['seed_blocks']) == {'ekf', 'iekf'}
    assert 'checked against 2 further independent blocks of 3 runs' in (
        out / 'report.md').read_text()


def test_og_report_help_names_the_default_runs(capsys):
    with pytest.raises(SystemExit) as info:
        main(['--help'])
    assert info.value.code == 0
    assert f"else {DEFAULT_RUNS})" in ' '.join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit):
        main_all(['--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert f'(default {DEFAULT_RUNS})' in text and f'(default {DEFAULT_SEED_BLOCKS})' in text


def test_progress_bar_over_plans_and_filters(record, capsys):
    plan = record.plans[0]
    one = PlanRecord(label=plan.label, objective=plan.objective, measure='', status='evaluated',
                     iterations=0, solve_time=0.0, states=plan.states, controls=plan.controls,
                     covariances=plan.covariances)
    small = RunRecord(scenario='paper_range_squared', problem=record.problem, plans=[one],
                      seeds={'execution': None, 'monte_carlo': 0}, monte_carlo_runs=2)
    assert count_cells(small) == 2  # the EKF and the IEKF
    run_monte_carlo(small, True)
    err = capsys.readouterr().err
    assert 'paper_range_squared: plans × filters' in err and '2/2' in err
    run_monte_carlo(small, False)
    assert capsys.readouterr().err == ''


def test_heavy_tailed_cells_are_marked_in_the_tables(lin_written):
    _, s = lin_written
    rng = np.random.default_rng(0)
    light = [rng.chisquare(14, 500) for _ in range(5)]
    heavy = [b.copy() for b in light]
    for b in heavy[1:]:
        b[:2] *= 1000.0
    band = (float(np.quantile(light[0], 0.4)), float(np.quantile(light[0], 0.6)))
    rows = []
    for blocks in (light, heavy):
        row = dict(s['promise'][0])
        row['seed_blocks'] = assess_blocks(blocks, (13.5, 14.5) if blocks is light else band,
                                           bootstrap=100).to_dict()
        rows.append(row)
    assert not rows[0]['seed_blocks']['heavy_tailed'] and rows[1]['seed_blocks']['heavy_tailed']
    assert heavy_tail_flag(rows[0]['seed_blocks']) == '' and heavy_tail_flag(None) == ''
    lines = promise_table(rows)[2:]
    assert '⚠' not in lines[0]
    lo, hi = rows[1]['seed_blocks']['block_range']
    assert f'⚠ heavy-tailed: blocks range {fmt(lo)}–{fmt(hi)}; all 2500 runs' in lines[1]


def test_og_report_without_run_info_uses_defaults(record, tmp_path, capsys, no_figures):
    bag = tmp_path / 'no_info'
    _write_run_bag(bag, record, None)
    out = tmp_path / 'out'
    assert main([str(bag), '-o', str(out), '--runs', '3', '--no-progress']) == 0
    s = json.loads((out / 'summary.json').read_text())
    assert any('no run_info' in n for n in s['notes'])
    assert [p['label'] for p in s['plans']] == ['initial', 'og', 'tlqg']  # from objective
    assert s['plans'][0]['status'] == 'unknown' and s['monte_carlo_runs'] == 3
    assert s['plans'][0]['replay_check'] is None  # no seed recorded: no replay


def _killed_copy(record, tmp_path):
    """Write a finished run bag ``good`` and a copy of its storage alone, ``killed``."""
    good = tmp_path / 'good'
    _write_run_bag(good, record, _run_info(record))
    bag = tmp_path / 'killed'
    bag.mkdir()
    original = next(good.glob('*.mcap')).read_bytes()
    (bag / 'killed.mcap').write_bytes(original)
    return good, bag, original


def test_og_report_repairs_an_unfinished_bag(record, tmp_path, capsys, request):
    """A killed recording (no metadata.yaml) is reported from a repaired copy, and said so.

    The bag itself is left as it is unless --repair-in-place is asked for.
    """
    good, bag, original = _killed_copy(record, tmp_path)
    total = bag_info_count(good)
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / 'out'
    assert main([str(bag), '-o', str(out), '--runs', '3', '--no-progress']) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out / 'report.md')
    assert captured.err.startswith('og-report: unfinished bag') and \
        f'recovered {total} messages' in captured.err and 'repaired copy' in captured.err, \
        captured.err
    s = json.loads((out / 'summary.json').read_text())
    assert any(n.startswith('unfinished bag') and f'recovered {total} messages' in n
               for n in s['notes']), s['notes']
    assert 'unfinished bag' in (out / 'report.md').read_text()
    assert [p['label'] for p in s['plans']] == [p.label for p in record.plans]
    # Only read: the bag is as it was, nothing else written next to it but the report.
    assert sorted(p.name for p in bag.iterdir()) == ['killed.mcap']
    assert (bag / 'killed.mcap').read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(before + ['out'])

    # Asked to, og-report repairs the bag itself first (as og-bag-repair). The two reports
    # below check the repair and the notes; the first one above drew these plans' figures.
    request.getfixturevalue('no_figures')
    assert main([str(bag), '-o', str(tmp_path / 'fixed'), '--runs', '3', '--no-progress',
                 '--repair-in-place']) == 0
    assert f'recovered {total} messages' in capsys.readouterr().err
    assert (tmp_path / 'killed.unfinished' / 'killed.mcap').read_bytes() == original
    assert (bag / 'metadata.yaml').is_file()
    s = json.loads((tmp_path / 'fixed' / 'summary.json').read_text())
    assert [p['label'] for p in s['plans']] == [p.label for p in record.plans]
    # A report of the repaired bag still says that it was unfinished.
    assert main([str(bag), '-o', str(tmp_path / 'again'), '--runs', '3',
                 '--no-progress']) == 0
    s = json.loads((tmp_path / 'again' / 'summary.json').read_text())
    assert any('repaired earlier' in n and f'{total} messages' in n for n in s['notes'])


def test_read_bag_repair_modes(record, tmp_path):
    """read_bag: a copy by default (the bag as it was), never = refused, in_place = repaired."""
    from og_planner.bag.errors import BagError
    from og_planner.bag.contents import read_bag

    good, bag, original = _killed_copy(record, tmp_path)
    scratch = tmp_path / 'scratch'
    scratch.mkdir()
    contents = read_bag(bag, scratch=scratch)
    assert contents.path == bag and len(contents.notes) == 1
    assert 'repaired copy' in contents.notes[0] and str(bag) in contents.notes[0]
    assert sum(map(len, contents.by_topic.values())) == bag_info_count(good)
    assert contents.messages('planned_trajectory') and contents.topic('nope') is None
    assert sorted(p.name for p in bag.iterdir()) == ['killed.mcap']
    assert (bag / 'killed.mcap').read_bytes() == original
    assert list(scratch.iterdir()) == []  # the copy is gone
    with pytest.raises(BagError) as info:
        read_bag(bag, repair='never')
    assert info.value.kind == 'unfinished'
    with pytest.raises(ValueError, match='repair must be one of'):
        read_bag(bag, repair='always')
    assert sorted(p.name for p in bag.iterdir()) == ['killed.mcap']
    repaired = read_bag(bag, repair='in_place')
    assert {t: len(v) for t, v in repaired.by_topic.items()} == \
        {t: len(v) for t, v in contents.by_topic.items()}
    assert (tmp_path / 'killed.unfinished' / 'killed.mcap').read_bytes() == original
    assert 'repaired earlier' in read_bag(bag, repair='never').notes[0]


def bag_info_count(path: Path) -> int:
    from og_planner.bag.reader import bag_info
    return bag_info(path).message_count


def _expect_failure(argv, capsys, *needles):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith('og-report: ') and err.count('\n') == 1, err
    assert 'Traceback' not in err
    for needle in needles:
        assert needle in err, err


def test_og_report_on_bad_bags(record, tmp_path, capsys):
    _expect_failure([str(tmp_path / 'nope')], capsys, 'does not exist')
    empty = tmp_path / 'empty'
    empty.mkdir()
    _expect_failure([str(empty)], capsys, 'empty bag directory')
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    (foreign / 'notes.txt').write_text('hello')
    _expect_failure([str(foreign)], capsys, 'not a rosbag2 bag')
    (tmp_path / 'file.txt').write_text('x')
    _expect_failure([str(tmp_path / 'file.txt')], capsys, 'not a rosbag2 bag')

    good = tmp_path / 'good'
    _write_run_bag(good, record, _run_info(record), flush_interval=None)  # one chunk
    truncated = tmp_path / 'truncated'
    shutil.copytree(good, truncated)
    (storage,) = truncated.glob('*.mcap')
    storage.write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])
    before = sorted(p.name for p in tmp_path.iterdir())
    _expect_failure([str(truncated)], capsys, 'unfinished bag', 'nothing recoverable')
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written or moved
    empty_storage = tmp_path / 'killed_at_once'
    empty_storage.mkdir()
    (empty_storage / 'killed_at_once.mcap').write_bytes(b'')
    _expect_failure([str(empty_storage)], capsys, 'nothing recoverable', '0 bytes')
    assert not (tmp_path / 'killed_at_once_report').exists()
    # 1 GiB of zeros after the magic (a sparse file: no disk): refused at its first record.
    zeros = tmp_path / 'zeros'
    zeros.mkdir()
    with (zeros / 'zeros.mcap').open('wb') as handle:
        handle.write(storage.read_bytes()[:8])
        handle.truncate(8 + 2**30)
    _expect_failure([str(zeros)], capsys, 'nothing recoverable', 'zeros at byte 8')

    wire_bytes = _ros()
    from std_msgs.msg import String

    from og_planner.bag.writer import BagWriter
    from og_planner.bag.qos import qos_profile
    other = tmp_path / 'other'
    with BagWriter(other) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', [qos_profile()])
        writer.write('/chatter', 1, wire_bytes(String(data='hi')))
    _expect_failure([str(other)], capsys, 'no planned_trajectory messages', '/chatter')
    nothing = tmp_path / 'nothing'
    with BagWriter(nothing) as writer:
        writer.add_topic('/planned_trajectory', 'og_interfaces_msgs/msg/BeliefTrajectory',
                         [qos_profile()])
    _expect_failure([str(nothing)], capsys, 'empty bag', 'no messages')
    # Killed before its first flush (the header only): an empty bag, said so.
    header_only = tmp_path / 'header_only'
    header_only.mkdir()
    with BagWriter(tmp_path / 'header_source', flush_interval=None):
        (source,) = (tmp_path / 'header_source').glob('*.mcap')
        (header_only / 'header_only.mcap').write_bytes(source.read_bytes())
    _expect_failure([str(header_only)], capsys, 'empty bag', 'unfinished recording')
    assert sorted(p.name for p in header_only.iterdir()) == ['header_only.mcap']
    bad_info = tmp_path / 'bad_info'
    _write_run_bag(bad_info, record, '{"monte_carlo": 3')
    _expect_failure([str(bad_info)], capsys, 'run_info is not JSON')


@pytest.mark.graph  # starts the installed executable
def test_installed_og_report_exits_with_one_line():
    exe = None
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'lib' / 'og_planner' / 'og-report'
        if prefix and candidate.is_file():
            exe = candidate
    if exe is None:
        pytest.skip('og-report is not installed (run scripts/setup.sh)')
    proc = subprocess.run([str(exe), '/nonexistent/bag'], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 1
    assert proc.stderr == 'og-report: no bag at /nonexistent/bag: the path does not exist\n'


# -- og-report-all -------------------------------------------------------------------------------

def test_og_report_all_on_one_scenario(tmp_path, capsys, no_figures):
    code = main_all(['-o', str(tmp_path), '--runs', '10', '--scenario', 'paper_range_squared',
                     '--seed-blocks', '1', '--no-progress'])
    assert code == 0
    top = Path(capsys.readouterr().out.strip())
    assert top.name == 'report.md' and top.parent.parent == tmp_path
    text = top.read_text()
    assert '## Verdicts' in text and 'paper_range_squared' in text
    assert 'confirmed' in text
    folder = top.parent / 'paper_range_squared'
    for name in ('summary.json', 'report.md', *FIGURES.values()):
        assert (folder / name).is_file(), name
    s = json.loads((folder / 'summary.json').read_text())
    assert [p['status'] for p in s['plans']][0] == 'evaluated'
    assert s['plans'][1]['objective'] == 'og' and s['plans'][1]['measure'] == 'condition_number'
    assert s['monte_carlo_runs'] == 10
    # Every interval without replanning checked against one further block, seeds 10..19.
    assert s['seed_blocks'] == 1 and len(s['promise']) == 9
    assert all(r['seed_blocks']['block_seeds'] == [0, 10] for r in s['promise'])
    assert all(r['seed_blocks'] is None for r in s['replanning'] if r['mode'] != 'off')
    # Every plan × filter (EKF, IEKF, lin_aware also SLR) × replanning mode (off, deviation).
    assert len(s['replanning']) == 2 * len(s['promise'])
    top_summary = json.loads((top.parent / 'summary.json').read_text())
    assert top_summary['seed_blocks'] == 1
    assert set(top_summary['scenarios']) == {'paper_range_squared'}
    scenario = top_summary['scenarios']['paper_range_squared']
    assert scenario['replanning'] == s['replanning'] and scenario['promise'] == s['promise']
    low = scenario['lowest_executed']
    assert low == s['lowest_executed'] and low['mode'] in ('off', 'deviation')
    assert f'| paper_range_squared | {best_execution_text(low)} |' in text
    # The README's compact table, made from the top-level summary.json.
    readme = (top.parent / README_TABLE).read_text()
    assert readme == '\n'.join(readme_table(top_summary['scenarios'])) + '\n'
    assert readme.count('| paper_range_squared |') == len(s['plans'])
    assert '### Each plan × filter without and with replanning' in text
    # Every Gramian measure, for the OG and the SFIM; SFIM = OG / σ plans the same path.
    sweep = {(r['objective'], r['measure']): r for r in
             top_summary['measure_sweep']['paper_range_squared']}
    assert len(sweep) == 2 + 2 * 6 and '## Every Gramian measure' in text
    cond = sweep[('og', 'condition_number')]['sum_trace']
    assert cond == pytest.approx(s['plans'][1]['sum_planned_trace'], rel=1e-9)
    for m in ('det_inv', 'trace_inv', 'neg_trace', 'inv_lambda_min', 'inv_lambda_max'):
        assert sweep[('sfim', m)]['sum_trace'] == pytest.approx(sweep[('og', m)]['sum_trace'],
                                                                rel=1e-6)
    assert sweep[('tlqg', '')]['sum_trace'] <= min(r['sum_trace'] for r in sweep.values())


def test_offline_record_execution_is_monte_carlo_run_zero():
    """The replayed execution is run 0 of the Monte Carlo with the plan's own filter."""
    rec = offline_record('paper_range_squared', runs=2, seed=4, execution_seed=4)
    assert [(p.label, p.filter) for p in rec.plans] == [
        ('initial', 'ekf'), ('og', 'ekf'), ('tlqg', 'ekf'), ('lin_aware', 'slr')]
    for p in rec.plans:
        assert p.executed_filter == p.filter
        mc = p.executions[p.filter]
        np.testing.assert_array_equal(p.executed_means, mc.estimates[0])
        np.testing.assert_array_equal(p.truth, mc.true_states[0])


def test_og_report_all_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main_all(['--runs', '0'])
    assert info.value.code == 2
    assert capsys.readouterr().err.count('\n') == 1
    assert main_all(['--scenario', 'no_such_scenario', '-o', str(tmp_path), '--runs', '1',
                     '--no-progress']) == 1
    err = capsys.readouterr().err
    assert err.startswith('og-report-all: ') and 'no_such_scenario' in err


def test_repeated_delivery_of_a_latched_plan_is_one_plan():
    """A transient-local re-delivery (same header stamp) is the same sample; a new stamp is not."""
    from types import SimpleNamespace

    from og_planner.report.bag_read import unique_samples

    def sample(sec, nanosec, objective, controls=(0.1, 0.2)):
        header = SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id='map')
        return SimpleNamespace(message=SimpleNamespace(header=header, objective=objective,
                                                       controls=np.array(controls)))

    first, again, second = sample(5, 7, 'tlqg'), sample(5, 7, 'tlqg'), sample(5, 8, 'tlqg')
    other_content = sample(5, 7, 'tlqg', (0.3, 0.2))  # zero/equal stamps, another plan
    assert unique_samples([first, again, second, other_content]) == [first, second,
                                                                       other_content]


# -- lin_aware and the filters: promise kept? ----------------------------------------------

LIN_RUNS = 8


def _lin_plans():
    problem = load_scenario('paper_range_squared').validate()
    return problem, {'initial': evaluate(problem, problem.initial_guess()),
                     'tlqg': plan_problem(problem, PlanSettings('tlqg')),
                     'lin_aware': plan_problem(problem, PlanSettings('lin_aware'))}


@pytest.fixture(scope='module')
def lin_record():
    """Plan initial / T-LQG / lin_aware of paper_range_squared, MC with every filter."""
    problem, results = _lin_plans()
    plans = []
    for label, res in results.items():
        run = simulate_run(problem, res.states, res.controls, res.planned_P,
                           ExecutionSettings(filter=res.filter), seed=3)
        plans.append(PlanRecord(
            label=label, objective=res.objective, measure='', status=res.status,
            iterations=int(res.iterations), solve_time=float(res.solve_time),
            states=res.states, controls=res.controls, covariances=res.planned_P,
            objective_value=res.objective_value, filter=res.filter,
            executed_means=run.estimates, executed_covariances=run.covariances,
            executed_filter=res.filter, executed_source='offline replay',
            truth=run.true_states, execution_seed=3))
    record = RunRecord(scenario='paper_range_squared', problem=problem, plans=plans,
                       seeds={'execution': 3, 'monte_carlo': 5}, monte_carlo_runs=LIN_RUNS,
                       source='test')
    run_monte_carlo(record, False)
    return record


@pytest.fixture(scope='module')
def lin_written(lin_record, tmp_path_factory):
    out = tmp_path_factory.mktemp('lin_report')
    write_report(lin_record, out)
    return out, json.loads((out / 'summary.json').read_text())


def test_promise_verdicts_in_summary_and_report(lin_written):
    """Check the promise verdicts of every plan and filter in summary.json and report.md.

    Every plan with the EKF and the IEKF, lin_aware also with SLR: the verdicts of the
    core (compare_executions, same seeds).
    """
    out, s = lin_written
    problem, results = _lin_plans()
    cmp = compare_executions(problem, results, filters=('ekf', 'iekf', 'slr'),
                             settings=MonteCarloSettings(runs=LIN_RUNS, seed=5))
    expected = [(lab, f) for lab in ('initial', 'tlqg') for f in ('ekf', 'iekf')] + \
        [('lin_aware', f) for f in ('ekf', 'iekf', 'slr')]
    assert [(r['label'], r['filter']) for r in s['promise']] == expected
    text = (out / 'report.md').read_text()
    assert '## Promise kept? Every plan with every filter' in text
    for r in s['promise']:
        v = cmp.verdict(r['label'], r['filter'])
        assert r['plan_filter'] == ('slr' if r['label'] == 'lin_aware' else 'ekf')
        assert r['planned_sum_trace'] == pytest.approx(v.planned_sum_trace, rel=1e-12)
        assert r['executed_sum_mse'] == pytest.approx(v.executed_sum_mse, rel=1e-12)
        assert r['ratio'] == pytest.approx(v.ratio, rel=1e-12)
        np.testing.assert_allclose(r['ratio_interval'], v.ratio_interval, rtol=1e-12)
        assert (r['kept'], r['kept_surely']) == (v.kept, v.kept_surely)
        assert r['verdict'] == ('kept surely' if v.kept_surely else
                                'kept' if v.kept else 'not kept')
        verdict = f'**{r["verdict"]}**' if r['kept'] else r['verdict']
        assert (f'| {r["title"]} | {"SLR" if r["label"] == "lin_aware" else "EKF"} | '
                f'{fmt(r["planned_sum_trace"])} | {r["filter_title"]} | '
                f'{fmt(r["executed_sum_mse"])} [') in text, r
        assert f'{fmt(r["ratio"], 3)} [{fmt(r["ratio_interval"][0], 3)}, ' \
               f'{fmt(r["ratio_interval"][1], 3)}] | {verdict} |' in text, r
    best = cmp.best
    assert (s['best_execution']['label'], s['best_execution']['filter']) == \
        (best.label, best.filter)
    assert (f'Lowest executed Σ tr MSE without replanning: {s["best_execution"]["title"]} '
            f'executed with the '
            f'{s["best_execution"]["filter_title"]}: MC Σ tr MSE '
            f'{fmt(best.executed_sum_mse)}') in text
    lin = next(p for p in s['plans'] if p['label'] == 'lin_aware')
    assert lin['filter'] == 'slr' and lin['executed']['filter'] == 'slr'
    assert set(lin['executions']) == {'ekf', 'iekf', 'slr'}
    assert lin['sum_planned_trace'] == pytest.approx(results['lin_aware'].planned_sum_trace)
    assert 'Its planned covariances (the promise) assume the SLR filter.' in text
    assert 'Execution: offline replay with the SLR' in text
    # The table and the paper's columns stay the EKF executions.
    for row, p in zip(s['table'], s['plans']):
        assert row['mc_sum_mse_trace'] == p['executions']['ekf']['sum_mse_trace']


def test_paper_claims_ignore_the_lin_aware_plan(record):
    """Check that a lin_aware plan leaves the paper's claims as they were.

    The plan (better than every paper plan) gets its promise verdicts with its filter.
    """
    import dataclasses
    base = summarize(record)
    problem = record.problem
    res = plan_problem(problem, PlanSettings('lin_aware'))
    tiny = 1e-3 * np.asarray(res.planned_P)
    extra = PlanRecord(label='lin_aware', objective='lin_aware', measure='', status='x',
                       iterations=1, solve_time=0.0, states=res.states, controls=res.controls,
                       covariances=tiny, filter='slr',
                       monte_carlo=monte_carlo(problem, res.states, res.controls, tiny,
                                               MonteCarloSettings(runs=RUNS, seed=7)))
    s = summarize(dataclasses.replace(record, plans=list(record.plans) + [extra]))
    assert s['claims'] == base['claims']
    assert s['table'][:3] == base['table']
    rows = [r for r in s['promise'] if r['label'] == 'lin_aware']
    assert [(r['plan_filter'], r['filter']) for r in rows] == [('slr', 'ekf')]


def test_lin_aware_figures_one_legend_and_the_filters(lin_written, lin_record):
    out, s = lin_written
    for key in FIGURES:
        assert (out / FIGURES[key]).is_file(), key
        fig = PLOTS[key](s)
        assert len(fig.legends) + sum(ax.get_legend() is not None for ax in fig.axes) == 1
        assert not any(topic in t for t in _texts(fig) for topic in _TOPICS), key
    fig = PLOTS['promise'](s)
    for r in s['promise']:
        (pt,) = _lines(fig, f'ratio:{r["label"]}:{r["filter"]}')
        assert list(pt.get_ydata()) == [r['ratio']]
    fig = plot_planned_vs_executed(s)
    for p in lin_record.plans:
        for flt, mc in p.executions.items():
            gid = f'mse:{p.label}' if flt == 'ekf' else f'mse_{flt}:{p.label}'
            (line,) = _lines(fig, gid)
            np.testing.assert_array_equal(line.get_ydata(), mc.mse_trace)


def test_filter_of_recorded_plans_and_executions():
    """Check the filters read from a bag.

    The BeliefTrajectory ``filter`` field when the message has it (else run_info, else
    ekf); the execution's from run_info (``auto``: the plan's), else the plan's.
    """
    from types import SimpleNamespace
    old, new = SimpleNamespace(), SimpleNamespace(filter='SLR')
    assert plan_filter(old, {}) == 'ekf' and plan_filter(new, {}) == 'slr'
    assert plan_filter(SimpleNamespace(filter=''), {'filter': 'iekf'}) == 'iekf'
    assert execution_filter({}, {}, 'slr') == 'slr'
    assert execution_filter({'tracker_filter': 'ekf'}, {}, 'slr') == 'ekf'
    assert execution_filter({'tracker_filter': 'auto'}, {}, 'slr') == 'slr'
    assert execution_filter({'tracker_filter': 'ekf'}, {'execution_filter': 'iekf'},
                            'slr') == 'iekf'


def test_og_report_of_a_lin_aware_bag(lin_record, tmp_path, capsys, no_figures):
    """Check og-report on a bag with a lin_aware plan (run_info names the filters).

    It gives the offline numbers of every plan and filter, and its SLR execution matches
    the SLR replay.
    """
    bag = tmp_path / 'lin_bag'
    info = make_run_info(
        lin_record.scenario,
        [{'label': p.label, 'objective': p.objective, 'status': p.status, 'executed': True,
          'execution_seed': 3, 'filter': p.filter, 'execution_filter': p.filter}
         for p in lin_record.plans],
        execution_seed=3, monte_carlo_runs=LIN_RUNS, monte_carlo_seed=5)
    _write_run_bag(bag, lin_record, info)
    out = tmp_path / 'lin_out'
    assert main([str(bag), '-o', str(out), '--no-progress']) == 0
    capsys.readouterr()
    s = json.loads((out / 'summary.json').read_text())
    offline = summarize(lin_record)
    strip = ('title',)
    assert [{k: v for k, v in r.items() if k not in strip} for r in s['promise']] == \
        [{k: v for k, v in r.items() if k not in strip} for r in offline['promise']]
    lin = next(p for p in s['plans'] if p['label'] == 'lin_aware')
    assert lin['filter'] == 'slr' and lin['executed']['filter'] == 'slr'
    rc = lin['replay_check']
    assert rc['filter'] == 'slr' and rc['max_abs_mean_diff'] <= REPLAY_ROUND_OFF
