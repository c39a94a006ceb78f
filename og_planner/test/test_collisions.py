"""Executed collisions of the Monte Carlo, the collision promise and the reports (issue 18).

The collision counts of :func:`og_planner.core.evaluation.monte_carlo.monte_carlo` against a
direct loop over runs, steps and obstacles with each obstacle's own signed distance; a
synthetic case of known probability (a wall across the spread of a path whose filter
cannot correct: the true position at step t is Gaussian around the plan, with covariance
Sigma_x0 + t Q) against the closed-form Gaussian probability of the wall's band, within
the binomial error; the interval against scipy's exact binomial one; the summary keys only
with obstacles; the promise broken by a refuted collision fraction; the report with the
collision table, the figure and the obstacles drawn. Plans are hand-made (evaluated paths),
never the planner's: these tests do not depend on the planner honouring obstacles.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.stats

from og_planner.core.evaluation.monte_carlo import (
    MonteCarloSettings,
    collision_interval,
    executed_collisions,
    monte_carlo,
)
from og_planner.core.evaluation.promise import promise_verdict
from og_planner.core.models.obstacles import ConvexPolygon, Disc, ObstacleMap, wall
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.plan_result import evaluate
from og_planner.report.figures import plot_collisions, plot_trajectories
from og_planner.report.markdown import render_markdown
from og_planner.report.records import ExecutionRecord, PlanRecord, RunRecord
from og_planner.report.summary import execution_rows, summarize
from og_planner.report.writer import write_report

#: The collision keys of ``MonteCarloResult.summary()`` (only with obstacles).
COLLISION_KEYS = {'collision_probability', 'collision_fraction', 'collision_fraction_per_step',
                  'runs_with_collision', 'collision_step', 'collision_interval',
                  'collision_level', 'collision_verdict'}

#: A wall x in [-0.6, -0.5] across paper_range's initial path (x from -1.5 to -1.0), long
#: enough in y that its ends never matter, a disc and a triangle near the path.
WALL = wall([-0.55, -50.0], [-0.55, 50.0], 0.1)
OBSTACLES = (WALL, Disc([-2.0, 1.0], 0.3),
             ConvexPolygon([[-2.2, -0.6], [-1.9, -0.6], [-2.05, -0.2]]))
RADIUS = 0.1


def _problem(obstacles=OBSTACLES, delta=0.05, **changes):
    p = load_scenario('paper_range')
    return dataclasses.replace(p, obstacles=obstacles, robot_radius=RADIUS,
                               collision_probability=delta, **changes).validate()


def _mc(problem, runs, seed=0):
    ev = evaluate(problem, problem.initial_guess())
    mc = monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                     MonteCarloSettings(runs=runs, seed=seed, bootstrap=20))
    return ev, mc


@pytest.fixture(scope='module')
def walled():
    """paper_range's initial path among the obstacles, 60 runs."""
    problem = _problem()
    ev, mc = _mc(problem, 60)
    return problem, ev, mc


def test_collisions_match_a_direct_loop_over_runs_steps_and_obstacles(walled):
    problem, _, mc = walled
    assert mc.used_runs == mc.runs  # so true_states holds every run, in order
    X = mc.true_states
    expected = np.zeros(mc.collisions.shape, dtype=bool)
    for i in range(X.shape[0]):
        for t in range(X.shape[1]):
            d = min(float(o.signed_distance(X[i, t, :2])) for o in OBSTACLES)
            expected[i, t] = d - RADIUS < 0.0
    assert mc.collisions.shape == (60, problem.horizon + 1)
    np.testing.assert_array_equal(mc.collisions, expected)
    assert 0 < expected[:, 1:].sum() < expected[:, 1:].size  # the test can fail both ways
    per_step = expected.mean(axis=0)
    np.testing.assert_allclose(mc.collision_fraction_per_step, per_step, rtol=0, atol=1e-15)
    assert mc.collision_fraction == pytest.approx(per_step[1:].max(), abs=1e-15)
    assert per_step[mc.collision_step] == pytest.approx(mc.collision_fraction, abs=1e-15)
    assert mc.runs_with_collision == pytest.approx(expected[:, 1:].any(axis=1).mean())


def test_a_stopped_run_stands_where_it_stopped():
    omap = ObstacleMap((Disc([0.0, 0.0], 1.0),), 0.0, 0.05)
    X = np.array([[[2.0, 0.0], [0.5, 0.0], [np.nan, np.nan], [np.nan, np.nan]],
                  [[2.0, 0.0], [2.0, 2.0], [0.0, 0.2], [np.nan, np.nan]]])
    np.testing.assert_array_equal(executed_collisions(omap, X),
                                  [[False, True, True, True], [False, False, True, True]])
    empty = ObstacleMap((), 0.0, 0.05)
    assert not executed_collisions(empty, X).any()


def test_collision_interval_is_scipys_exact_binomial_with_bonferroni():
    for k, n in ((0, 50), (7, 50), (50, 50), (123, 2000)):
        ci = scipy.stats.binomtest(k, n).proportion_ci(0.95, method='exact')
        assert collision_interval([k], n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    counts = [3, 11, 8]
    cis = [scipy.stats.binomtest(k, 80).proportion_ci(1 - 0.05 / 3, method='exact')
           for k in counts]
    assert collision_interval(counts, 80) == pytest.approx(
        (max(c.low for c in cis), max(c.high for c in cis)), abs=1e-12)


def test_collision_fraction_matches_the_gaussian_probability_of_a_wall():
    # R huge: the filter's gain ~ 1e-8, so x_hat stays on the plan, the controls are the
    # plan's and x_t ~ N(x^p_t, Sigma_x0 + t Q) (single integrator, x + u + w).
    problem = _problem(obstacles=(WALL,), delta=0.05, measurement_noise=1e6)
    runs = 1000
    ev, mc = _mc(problem, runs, seed=11)
    t = np.arange(problem.horizon + 1)
    sd = np.sqrt(problem.initial_covariance[0, 0] + t * problem.process_noise[0, 0])
    x = ev.states[:, 0]
    # in collision when the robot's centre is within r of the band -0.6 <= x <= -0.5
    p = (scipy.stats.norm.cdf((-0.5 + RADIUS - x) / sd)
         - scipy.stats.norm.cdf((-0.6 - RADIUS - x) / sd))
    assert p[1:].max() > 0.08  # a spread that reaches the wall
    err = np.sqrt(p * (1 - p) / runs)
    assert np.all(np.abs(mc.collision_fraction_per_step - p) <= 4.0 * err + 1e-12)
    lo, hi = mc.collision_interval
    assert lo <= p[1:].max() <= hi
    assert mc.collision_verdict == 'refuted'  # max p ~ 0.11 > delta = 0.05
    verdict = promise_verdict(mc, label='initial', objective='initial')
    assert verdict.collision_verdict == 'refuted' and verdict.collision_kept is False
    assert not verdict.kept and not verdict.kept_surely
    assert verdict.to_dict()['collision_fraction'] == pytest.approx(mc.collision_fraction)


def test_summary_keys_only_with_obstacles(walled):
    problem, ev, mc = walled
    bare = dataclasses.replace(problem, obstacles=()).validate()
    plain = monte_carlo(bare, ev.states, ev.controls, ev.evolution.P_post,
                        MonteCarloSettings(runs=60, seed=0, bootstrap=20))
    s_obs, s_plain = mc.summary(), plain.summary()
    assert COLLISION_KEYS <= set(s_obs) and not COLLISION_KEYS & set(s_plain)
    assert set(s_obs) - COLLISION_KEYS == set(s_plain)
    # the obstacles change no other number (the robot is not stopped by a wall)
    np.testing.assert_allclose(plain.mse_trace, mc.mse_trace, rtol=1e-12, atol=0)
    assert plain.collision_probability is None and not plain.collisions.any()
    v_plain = promise_verdict(plain).to_dict()
    assert not {k for k in v_plain if k.startswith('collision')}
    v_obs = promise_verdict(mc).to_dict()
    assert v_obs['collision_probability'] == 0.05 and v_obs['ratio_kept'] == (
        v_plain['kept'])


def test_a_far_obstacle_confirms_the_bound_and_keeps_the_ratio_verdict():
    problem = _problem(obstacles=(Disc([30.0, 30.0], 1.0),), delta=0.2)
    _, mc = _mc(problem, 40)
    assert mc.collision_fraction == 0.0 and mc.collision_verdict == 'confirmed'
    v = promise_verdict(mc)
    assert v.collision_kept is True and v.kept == v.ratio_kept


def _walled_record(problem, ev, mc) -> RunRecord:
    truth = mc.true_states[0]
    plan = PlanRecord(label='initial', objective='initial', measure='', status='evaluated',
                      iterations=0, solve_time=0.001, states=ev.states, controls=ev.controls,
                      covariances=ev.evolution.P_post, truth=truth, execution_seed=0,
                      monte_carlo=mc, executions={'ekf': mc},
                      verdicts={'ekf': promise_verdict(mc, label='initial',
                                                       objective='initial')})
    return RunRecord(scenario='walled', problem=problem, plans=[plan],
                     seeds={'execution': 0, 'monte_carlo': 0}, monte_carlo_runs=mc.runs,
                     source='test',
                     executions=[ExecutionRecord(
                         plan_index=0, execution_id='0123456789abcdef', matched='identity',
                         outcome='succeeded', truth=truth, steps=list(range(len(truth))),
                         means=mc.estimates[0], covariances=mc.covariances[0])])


def test_report_with_obstacles_has_the_collision_table_and_figure(walled, tmp_path):
    problem, ev, mc = walled
    record = _walled_record(problem, ev, mc)
    paths = write_report(record, tmp_path / 'walled')
    summary = json.loads(paths['summary'].read_text(encoding='utf-8'))
    assert paths['collisions'].is_file() and summary['figures']['collisions'] == 'collisions.png'
    (row,) = summary['collisions']
    assert row['label'] == 'initial' and row['filter'] == 'ekf' and row['mode'] == 'off'
    assert row['collision_fraction'] == pytest.approx(mc.collision_fraction)
    assert row['collision_probability'] == 0.05
    assert summary['table'][0]['mc_collision_fraction'] == pytest.approx(mc.collision_fraction)
    steps = [int(t) for t in np.flatnonzero(mc.collisions[0])]
    assert summary['plans'][0]['truth_collision_steps'] == steps
    assert summary['executions'][0]['collision_steps'] == steps
    text = paths['report'].read_text(encoding='utf-8')
    assert '## Executed collisions' in text and '| collision fraction (step) [95 %]' in text
    assert f'{mc.collision_fraction:.3g} (t = {mc.collision_step})' in text
    assert 'Obstacles: 3 (1 disc, 2 convex polygons), robot radius r = 0.1 m' in text
    assert 'Of 1 plan × filter executions, the collision bound is' in text
    assert (f'Ground truth: in collision at steps {steps}.' if steps
            else 'Ground truth: no collision.') in text
    fig = plot_trajectories(summary)
    gids = {a.get_gid() for ax in fig.axes for a in ax.patches + ax.collections}
    assert {'obstacle:0', 'obstacle:1', 'obstacle:2', 'robot', 'robot:initial'} <= gids
    fig = plot_collisions(summary)
    assert [ln.get_gid() for ln in fig.axes[0].lines if ln.get_gid()] == [
        'collisions:initial:ekf:off', 'delta']


def test_report_without_obstacles_has_no_collision_part(walled):
    problem, ev, mc = walled
    bare = dataclasses.replace(problem, obstacles=()).validate()
    plain = monte_carlo(bare, ev.states, ev.controls, ev.evolution.P_post,
                        MonteCarloSettings(runs=10, seed=0, bootstrap=20))
    record = _walled_record(bare, ev, plain)
    summary = json.loads(json.dumps(summarize(record)))
    assert 'collisions' not in summary and 'collisions' not in summary['figures']
    assert 'truth_collision_steps' not in summary['plans'][0]
    assert 'collision_steps' not in execution_rows(record)[0]
    assert not any(k.startswith('mc_collision') for k in summary['table'][0])
    text = render_markdown(summary)
    assert 'collision' not in text.lower() and 'Obstacles:' not in text


ROOM = """\
name: walled_range
motion_model: single_integrator
observation_model: range
horizon: 7
start_mean: [-1.5, -0.5]
goal: [-1.0, 2.25]
goal_radius: 0.1
control_bound: 0.8
control_weight: [[0.0, 0.0], [0.0, 0.0]]
landmarks: [[0.2, 0.0], [0.6, 0.3]]
initial_covariance: [[0.25, 0.0], [0.0, 0.25]]
process_noise: [[0.1, 0.0], [0.0, 1.0]]
measurement_noise: 0.015
obstacles:
  - {type: wall, start: [-0.55, -1.5], end: [-0.55, 3.0], thickness: 0.1}
  - {type: disc, center: [-2.3, 1.0], radius: 0.3}
robot_radius: 0.1
collision_probability: 0.05
"""


def test_og_report_all_on_a_problem_file_with_obstacles(tmp_path, capsys):
    from og_planner.report.cli import main_all

    path = tmp_path / 'walled_range.yaml'
    path.write_text(ROOM, encoding='utf-8')
    code = main_all(['-o', str(tmp_path / 'out'), '--runs', '8', '--scenario', str(path),
                     '--seed-blocks', '0', '--replan', 'none', '--no-progress'])
    assert code == 0
    top = tmp_path / capsys.readouterr().out.strip()
    text = top.read_text(encoding='utf-8')
    assert '## Executed collisions' in text and '| walled_range | initial path | EKF |' in text
    folder = top.parent / 'walled_range'
    s = json.loads((folder / 'summary.json').read_text(encoding='utf-8'))
    assert (folder / 'collisions.png').is_file() and len(s['problem']['obstacles']) == 2
    # every plan x filter cell of the promise has its collision row, next to delta
    assert len(s['collisions']) == len(s['promise']) >= 8
    assert all(r['collision_probability'] == 0.05 for r in s['collisions'] + s['promise'])
    overview = json.loads((top.parent / 'summary.json').read_text(encoding='utf-8'))
    assert overview['scenarios']['walled_range']['collisions'] == s['collisions']
