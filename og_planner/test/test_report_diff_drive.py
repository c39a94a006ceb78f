"""Reports of the diff-drive robot (unicycle, n_x = 3; issue 17).

A record of three evaluated unicycle plans of ``diff_drive_range_bearing`` (with their
Monte Carlo) and one the core refused: the report folder is written, the tables hold n_x = 3
numbers, the trajectory figure draws the planned headings, the traces are labelled with
their mixed unit, no paper claim is evaluated on a scenario that is not the paper's (the
report says so), and ``og-report-all --scenario diff_drive_range`` runs end to end.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('matplotlib')

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.planning.plan_result import evaluate
from og_planner.report.claims import CLAIMS
from og_planner.report.cli import main_all
from og_planner.report.experiments import refused_plan, write_overview
from og_planner.report.figures import (
    MAX_HEADING_ARROWS,
    plot_planned_traces,
    plot_trajectories,
    trace_unit,
)
from og_planner.report.records import PlanRecord, RunRecord
from og_planner.report.writer import write_report

SCENARIO = 'diff_drive_range_bearing'
RUNS = 4


def _unicycle_record() -> RunRecord:
    problem = load_scenario(SCENARIO).validate()
    U0 = problem.initial_guess()
    plans = []
    for label, objective, measure, U in (('initial', 'initial', '', U0),
                                         ('og', 'og', 'condition_number', 0.9 * U0),
                                         ('tlqg', 'tlqg', '', 1.05 * U0)):
        ev = evaluate(problem, U)
        plans.append(PlanRecord(
            label=label, objective=objective, measure=measure, status='evaluated',
            iterations=0, solve_time=0.001, states=ev.states, controls=ev.controls,
            covariances=ev.evolution.P_post, objective_value=ev.objective_value,
            monte_carlo=monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                                    MonteCarloSettings(runs=RUNS, seed=5))))
    plans.append(refused_plan(problem, 'lin_aware', 'lin_aware', '', 'not for this model'))
    return RunRecord(scenario=SCENARIO, problem=problem, plans=plans,
                     seeds={'execution': None, 'monte_carlo': 5}, monte_carlo_runs=RUNS,
                     source='test')


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    record = _unicycle_record()
    out = tmp_path_factory.mktemp('diff_drive')
    paths = write_report(record, out)
    return record, out, json.loads(paths['summary'].read_text()), paths


def test_report_of_a_unicycle_record(written):
    record, out, summary, paths = written
    for key, path in paths.items():
        assert path.is_file(), key
    table = {r['label']: r for r in summary['table']}
    assert set(table) == {'initial', 'og', 'tlqg', 'lin_aware'}
    for label in ('initial', 'og', 'tlqg'):
        p = next(p for p in record.plans if p.label == label)
        assert table[label]['sum_planned_trace'] == pytest.approx(p.sum_planned_trace,
                                                                  rel=1e-12)
        assert np.asarray(summary['plans'][0]['states']).shape == (101, 3)
    refused = next(p for p in summary['plans'] if p['label'] == 'lin_aware')
    assert refused['status'] == 'refused' and refused['monte_carlo'] is None
    assert refused['ellipses'] == [] and 'not for this model' in refused['message']
    text = paths['report'].read_text()
    assert 'n_x = 3' in text
    # Not a paper scenario: no claim is evaluated, and the report says so.
    assert summary['claims'] == []
    assert 'No paper claim' in text and 'confirmed' not in text.split('## The paper')[1][:400]


def test_trajectory_figure_draws_the_planned_headings(written):
    record, _, summary, _ = written
    fig = plot_trajectories(summary)
    for plan in record.plans[1:3]:
        (quiver,) = [a for ax in fig.axes for a in ax.get_children()
                     if a.get_gid() == f'heading:{plan.label}']
        offsets = np.asarray(quiver.get_offsets())
        assert 2 <= len(offsets) <= MAX_HEADING_ARROWS + 1
        angles = np.arctan2(quiver.V, quiver.U)
        for (x, y), angle in zip(offsets, angles):
            # the planned poses at that position (a unicycle turning on the spot has several)
            at = np.hypot(plan.states[:, 0] - x, plan.states[:, 1] - y) <= 1e-12
            assert at.any()
            error = np.abs([math.remainder(angle - th, 2 * math.pi)
                            for th in plan.states[at, 2]])
            assert error.min() == pytest.approx(0.0, abs=1e-9)
    # The initial path's arrows are drawn in every panel; the refused plan has no panel data.
    assert not [a for ax in fig.axes for a in ax.get_children()
                if a.get_gid() == 'heading:lin_aware']
    assert trace_unit(summary) == '[m² + rad²]'
    assert 'rad²' in plot_planned_traces(summary).axes[0].get_ylabel()
    assert trace_unit({'problem': {'start_mean': [0.0, 0.0]}}) == '[m²]'


def test_overview_states_no_paper_claim(written, tmp_path):
    _, _, summary, _ = written
    assert set(CLAIMS) == set(PAPER_SCENARIOS)
    path = write_overview(tmp_path, [(SCENARIO, summary)], RUNS, 5, None, 'test intro')
    text = path.read_text()
    verdicts = text.split('## Verdicts')[1].split('## Lowest')[0]
    assert verdicts.count(f'| {SCENARIO} | — | — | no paper claim |') == 2
    assert f'{SCENARIO} 3' in text  # n_x of the scenario in the consistency section
    # No Gramian-measure sweep of a scenario that is not the paper's.
    assert json.loads((tmp_path / 'summary.json').read_text())['measure_sweep'] == {}


def test_og_report_all_on_a_diff_drive_scenario(tmp_path, capsys, no_figures):
    code = main_all(['-o', str(tmp_path), '--runs', '2', '--scenario', 'diff_drive_range',
                     '--seed-blocks', '0', '--replan', 'none', '--no-progress'])
    assert code == 0
    top = Path(capsys.readouterr().out.strip())
    text = top.read_text()
    assert 'no paper claim' in text
    s = json.loads((top.parent / 'diff_drive_range' / 'summary.json').read_text())
    assert s['claims'] == [] and s['monte_carlo_runs'] == 2
    assert np.asarray(s['plans'][0]['states']).shape == (101, 3)
    assert {p['status'] for p in s['plans']} <= {'evaluated', 'converged', 'iteration_limit',
                                                 'refused', 'infeasible', 'failed'}
