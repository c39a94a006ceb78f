"""Tests of the Monte Carlo with replanning (:mod:`og_planner.core.evaluation.monte_carlo`).

A zero-noise execution replanning every step against the loop stepped by hand (ClosedLoop,
``optimizer.plan`` from the belief, ``switch_plan``), to 1e-9; the same with noise through a
hand-stepped ReplanningLoop; determinism given the seed; a failing replanner counted and the
execution left on the old plan; the verdict of a diverging horizon-300 execution; bad input
naming the field.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.consistency import ConsistencyMonitor
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.models.errors import ProblemError
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo, simulate_run
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.models.problem import straight_line_controls
from og_planner.core.execution.replanning import (
    ReplanError,
    ReplanSettings,
    ReplanningLoop,
    core_replanner,
    tracker_factory,
)
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.execution.simulation import RobotSimulator


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)

#: Every replan followed (``accept='always'``): the loop by hand below follows each one.
EVERY_STEP = ReplanPolicy(mode='every', period=1, min_remaining=1, accept='always')


@pytest.fixture(scope='module')
def tlqg():
    problem = load_scenario('paper_range').validate()
    res = plan(problem, PlanSettings('tlqg'))
    assert res.success
    return problem, res


def test_zero_noise_replan_every_step_equals_the_loop_by_hand(tlqg):
    problem, res = tlqg
    run = simulate_run(problem, res.states, res.controls, res.planned_P,
                       ExecutionSettings(objective='tlqg', replan=EVERY_STEP), seed=4,
                       simulate_noise=False)
    K = problem.horizon
    assert [e.step for e in run.events] == list(range(1, K)) and run.revision == K - 1
    assert all(e.ok for e in run.events)
    # By hand: the filter and controller, optimizer.plan from the belief, switch_plan.
    make = tracker_factory()
    loop = ClosedLoop(BeliefEKF(problem.motion(), problem.observation(), res.states[0],
                                res.planned_P[0], problem.process_noise),
                      make(problem, res.states, res.controls))
    x = np.asarray(problem.start_mean, dtype=float)
    U = res.controls
    for t in range(K):
        u = loop.control(t)
        np.testing.assert_allclose(u, run.controls[t], rtol=0, atol=1e-9)
        x = problem.motion().f(x, u)
        loop.update(u, problem.observation().h(x))
        np.testing.assert_allclose(loop.x, run.estimates[t + 1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(loop.P, run.covariances[t + 1], rtol=0, atol=1e-9)
        if t + 1 < K:
            sub = problem.copy(start_mean=loop.x.tolist(),
                               initial_covariance=(0.5 * (loop.P + loop.P.T)).tolist(),
                               horizon=K - t - 1, initial_controls=None)
            new = plan(sub, PlanSettings('tlqg'), initial_controls=U[1:])
            U = new.controls
            loop.switch_plan(make(sub, new.states, new.controls), t + 1)
    np.testing.assert_allclose(run.true_states[-1], x, rtol=0, atol=1e-9)


def test_noisy_run_equals_a_hand_stepped_replanning_loop(tlqg):
    problem, res = tlqg
    policy = ReplanPolicy(mode='deviation', nis_window=2)
    run = simulate_run(problem, res.states, res.controls, res.planned_P,
                       ExecutionSettings(objective='tlqg', replan=policy), seed=11)
    make = tracker_factory()
    loop = ClosedLoop(BeliefEKF(problem.motion(), problem.observation(), res.states[0],
                                res.planned_P[0], problem.process_noise),
                      make(problem, res.states, res.controls))
    monitor = ConsistencyMonitor(tails='upper')  # the Monte Carlo's default, the tracker's
    rl = ReplanningLoop(loop, problem, res.states, res.controls, res.planned_P,
                        ReplanSettings('tlqg', None, policy, core_replanner(), make),
                        monitor=monitor)
    sim = RobotSimulator(problem, seed=11)
    sim.reset(seed=11)
    for t in range(problem.horizon):
        u = rl.control(t)
        rl.update_from(u, sim.step(u).measurement)
        assert_same(loop.x, run.estimates[t + 1])
    assert [(e.step, e.revision, e.reason) for e in rl.events] == \
        [(e.step, e.revision, e.reason) for e in run.events]
    assert len(run.events) >= 1 and run.revision == rl.revision
    v = monitor.verdict(loop.x, loop.P, problem.goal, problem.goal_radius,
                        goal_covariance=loop.P_prior)
    assert v.reasons == run.verdict.reasons


def test_monte_carlo_with_replanning_is_deterministic_and_counts(tlqg):
    problem, res = tlqg
    s = MonteCarloSettings(runs=4, seed=20, bootstrap=20, execution=ExecutionSettings(
        objective='tlqg', replan=ReplanPolicy(mode='every', period=3)))
    a = monte_carlo(problem, res.states, res.controls, res.planned_P, s)
    b = monte_carlo(problem, res.states, res.controls, res.planned_P, s)
    assert_same(a.estimates, b.estimates)
    assert [[e.step for e in ev] for ev in a.replan_events] == [[3], [3], [3], [3]]
    assert a.replans_per_run == 1.0 and a.replan_latencies.size == 4
    off = monte_carlo(problem, res.states, res.controls, res.planned_P,
                      MonteCarloSettings(runs=4, seed=20, bootstrap=20))
    assert not np.array_equal(a.estimates, off.estimates)
    assert_same(a.estimates[:, :4], off.estimates[:, :4])  # until step 3
    s = a.summary()
    assert s['replans_per_run'] == 1.0 and s['replan']['mode'] == 'every'
    assert s['success_fraction'] == a.success_fraction and len(a.verdicts) == 4


def test_failing_replanner_leaves_the_run_on_the_old_plan(tlqg):
    problem, res = tlqg
    calls = []

    def failing(request):
        calls.append(request.step)
        raise ReplanError('no answer within 0.5 s')
    kw = dict(runs=3, seed=1, bootstrap=10, workers=1)  # the calls are seen in-process
    a = monte_carlo(problem, res.states, res.controls, res.planned_P, MonteCarloSettings(
        **kw, execution=ExecutionSettings(objective='tlqg', replanner=failing,
                                          replan=ReplanPolicy(mode='every', period=2))))
    off = monte_carlo(problem, res.states, res.controls, res.planned_P, MonteCarloSettings(**kw))
    assert_same(a.estimates, off.estimates)
    # steps 2 and 4 of each run (step 6 leaves 1 < min_remaining); a request the problem
    # refuses (the goal out of reach from the belief) fails before the replanner is called
    assert a.failed_replans == 2 * 3 and a.replans_per_run == 0.0
    assert set(calls) <= {2, 4} and 0 < len(calls) <= 6
    messages = [e.message for ev in a.replan_events for e in ev]
    assert sum('no answer' in m for m in messages) == len(calls)
    abort = ReplanPolicy(mode='every', period=2, on_failure='abort')
    run = simulate_run(problem, res.states, res.controls, res.planned_P,
                       ExecutionSettings(objective='tlqg', replan=abort, replanner=failing), seed=1)
    assert run.aborted and not run.success and not run.within_sigma
    assert run.verdict.reasons[0].startswith('aborted: replan at step 2 failed')
    assert np.all(np.isfinite(run.estimates[:3])) and np.all(np.isnan(run.estimates[3:]))
    with pytest.raises(ProblemError, match='or aborted'):
        monte_carlo(problem, res.states, res.controls, res.planned_P, MonteCarloSettings(
            **kw, execution=ExecutionSettings(objective='tlqg', replan=abort,
                                              replanner=failing)))


def test_diverging_execution_is_not_a_success():
    problem = load_scenario('paper_range_squared').copy(horizon=300,
                                                        initial_controls=None).validate()
    ev = evaluate(problem, straight_line_controls(problem))
    mc = monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                     MonteCarloSettings(runs=3, seed=0, bootstrap=10))
    assert mc.within_sigma_fraction == 0.0 and mc.success_fraction == 0.0
    assert all(any('NIS' in r for r in v.reasons) for v in mc.verdicts)
    assert mc.failure_reasons['NIS inconsistent'] == 3


@pytest.mark.parametrize('kw,field', [
    (dict(replan=ReplanPolicy(mode='every')), 'objective'),
    (dict(replan='every'), 'replan'),
    (dict(consistency={'window': 0}), 'window'),
    (dict(goal_confidence=1.0), 'goal_confidence')])
def test_bad_replanning_input_names_the_field(tlqg, kw, field):
    problem, res = tlqg
    with pytest.raises(ProblemError) as info:
        monte_carlo(problem, res.states, res.controls, res.planned_P,
                    MonteCarloSettings(runs=2, execution=ExecutionSettings(**kw)))
    assert info.value.field == field
