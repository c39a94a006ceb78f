"""Tests of replanning that does no harm (issue 22, item 4).

A replan is followed only when its predicted remaining cost is lower than continuing the
current plan from the same belief (policy ``accept = "better"``): a replan predicted worse is
rejected and the run continues its plan exactly as without replanning; a clearly better one is
followed; a goal out of reach from the estimate is asked for with a grown goal ball instead of
refused; the counts (attempted = accepted + rejected + failed) add up in the Monte Carlo.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.execution.replanning import (
    ReplannedPlan,
    acceptance_objective,
    continuation_controls,
    core_replanner,
    failure_kind,
    make_replan_request,
    predicted_cost,
    reachable_goal_radius,
    tracker_factory,
)
from og_planner.core.evaluation.monte_carlo import simulate_run
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import straight_line_controls
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


@pytest.fixture(scope='module')
def tlqg():
    problem = load_scenario('paper_range').validate()
    res = plan(problem, PlanSettings('tlqg'))
    assert res.success
    return problem, res


def _detour(request):
    """Answer a replan with a detour away from the landmarks (evaluated, not optimized).

    The straight line to the goal with 0.35 m more of -x in its first half and of +x in its
    second: the same end, farther from the two landmarks (at x >= 0.2) than any plan.
    """
    U = straight_line_controls(request.problem)
    K = U.shape[0]
    U[: (K + 1) // 2, 0] -= 0.35
    U[(K + 1) // 2:, 0] += 0.35 * ((K + 1) // 2) / max(1, K - (K + 1) // 2)
    ev = evaluate(request.problem, U)
    return ReplannedPlan(ev.states, ev.controls, ev.evolution.P_post, request.revision,
                         request.step, request.plan_id)


@pytest.mark.parametrize('field,value', [('accept', 'sometimes'), ('accept_cost', 'mse'),
                                         ('relax_goal', 'yes')])
def test_policy_fields_are_validated(field, value):
    with pytest.raises(ProblemError) as info:
        ReplanPolicy(**{field: value})
    assert info.value.field == field
    d = ReplanPolicy().to_dict()
    assert (d['accept'], d['accept_cost'], d['relax_goal']) == ('better', 'estimation', True)


def test_continuing_on_the_plan_is_the_plan_and_the_objectives_judged(tlqg):
    problem, res = tlqg
    tr = tracker_factory()(problem, res.states, res.controls)
    U = continuation_controls(problem.motion(), res.states[0], res.states, res.controls,
                              tr.gains, problem.control_bound)
    assert_same(U, res.controls)  # on the plan the feedback adds nothing
    assert predicted_cost(problem, U, 'tlqg') == pytest.approx(res.objective_value, rel=1e-9)
    off = res.states[0] + np.array([0.3, -0.2])
    V = continuation_controls(problem.motion(), off, res.states, res.controls, tr.gains,
                              problem.control_bound)
    assert not np.allclose(V, res.controls)
    assert np.all(np.linalg.norm(V, axis=1) <= problem.control_bound * (1 + 1e-12))
    assert [acceptance_objective(o) for o in ('initial', 'og', 'sfim', 'tlqg', 'lin_aware')] \
        == ['tlqg', 'tlqg', 'tlqg', 'tlqg', 'lin_aware']
    assert acceptance_objective('og', 'objective') == 'og'
    assert acceptance_objective('tlqg', 'lin_aware') == 'lin_aware'


def test_a_replan_predicted_worse_is_rejected_and_the_run_is_the_unreplanned_one(tlqg):
    """Noise-free: continuing is the tail of the optimal plan, any detour is predicted worse.

    (With noise, a detour from a far estimate can beat continuing, whose feedback first
    has to bring the robot back: then it is followed.)
    """
    problem, res = tlqg
    every = ReplanPolicy(mode='every', period=2, on_failure='abort')
    run = simulate_run(problem, res.states, res.controls, res.planned_P,
                       ExecutionSettings(objective='tlqg', replan=every,
                                         replanner=_detour), seed=3,
                       simulate_noise=False)
    ref = simulate_run(problem, res.states, res.controls, res.planned_P, seed=3,
                       simulate_noise=False)
    assert [e.step for e in run.events] == [2, 4]  # step 6: 1 step left
    assert all(e.rejected and not e.ok and e.outcome == 'rejected' for e in run.events), [
        (e.predicted_cost, e.continue_cost) for e in run.events]
    assert all(e.predicted_cost >= e.continue_cost for e in run.events)
    assert 'not below' in run.events[0].message
    assert run.aborted is None and run.revision == 0  # a rejection never aborts
    for name in ('true_states', 'estimates', 'covariances', 'controls'):
        assert_same(getattr(run, name), getattr(ref, name))
    # the same replans followed (accept='always') change the run
    always = simulate_run(problem, res.states, res.controls, res.planned_P,
                          ExecutionSettings(objective='tlqg', replanner=_detour,
                                            replan=ReplanPolicy(mode='every', period=2,
                                                                accept='always')),
                          seed=3, simulate_noise=False)
    assert all(e.ok for e in always.events) and always.revision == 2
    assert not np.allclose(always.controls, ref.controls)


def test_a_clearly_better_replan_is_followed():
    """The straight initial path replanned by T-LQG: its optimum beats continuing the line."""
    problem = load_scenario('paper_range').validate()
    ev = evaluate(problem, problem.initial_guess())
    run = simulate_run(problem, ev.states, ev.controls, ev.evolution.P_post,
                       ExecutionSettings(objective='tlqg', replan=ReplanPolicy(
                           mode='every', period=3)), seed=2, simulate_noise=False)
    first = run.events[0]
    assert first.step == 3 and first.ok and first.outcome == 'accepted'
    assert first.predicted_cost < 0.9 * first.continue_cost
    assert run.revision >= 1


def test_an_out_of_reach_goal_is_asked_with_a_grown_ball(tlqg):
    problem, res = tlqg
    far = np.array(problem.goal) + np.array([0.0, -3.0])  # 3 m away, 1 step of 0.8 m left
    P = 0.1 * np.eye(2)
    with pytest.raises(ProblemError, match='unreachable'):
        make_replan_request(problem, res.controls, 0, 'tlqg', None, 6, far, P, 1, 'test')
    req = make_replan_request(problem, res.controls, 0, 'tlqg', None, 6, far, P, 1, 'test',
                              relax_goal=True)
    r = reachable_goal_radius(problem, far, 1)
    assert req.problem.goal_radius == pytest.approx(3.0 - 0.8 + problem.goal_radius)
    assert r == pytest.approx(req.problem.goal_radius)
    assert reachable_goal_radius(problem, res.states[6], 1) == problem.goal_radius
    out = core_replanner()(req)
    assert out.controls.shape == (1, 2)
    np.testing.assert_allclose(np.linalg.norm(out.controls[0]), 0.8, rtol=1e-3)
    assert failure_kind('goal = [..]: unreachable: distance 3') == 'goal out of reach'
    assert failure_kind('replan infeasible: no point') == 'infeasible'
    assert failure_kind('something else') == 'other'


def test_monte_carlo_counts_add_up_per_plan(tlqg):
    problem, res = tlqg
    mc = monte_carlo(problem, res.states, res.controls, res.planned_P, MonteCarloSettings(
        runs=6, seed=0, bootstrap=10, workers=1,
        execution=ExecutionSettings(objective='tlqg', replan=ReplanPolicy(mode='deviation'))))
    s = mc.summary()
    assert s['attempted_replans'] == (s['accepted_replans'] + s['rejected_replans']
                                      + s['failed_replans']) > 0
    assert s['accepted_replans'] == round(mc.replans_per_run * mc.runs)
    assert sum(s['replan_failure_kinds'].values()) == s['failed_replans']
    assert s['replan']['accept'] == 'better'
    # until its first followed replan (rejected ones before it), a run is the run without
    # replanning, exactly; after it, not
    off = monte_carlo(problem, res.states, res.controls, res.planned_P, MonteCarloSettings(
        runs=6, seed=0, bootstrap=10))
    assert s['rejected_replans'] > 0
    K = problem.horizon
    for i, ev in enumerate(mc.replan_events):
        first = min([e.step for e in ev if e.ok], default=K)
        assert_same(mc.estimates[i, :first + 1], off.estimates[i, :first + 1])
        assert_same(mc.true_states[i, :first + 1], off.true_states[i, :first + 1])
        if first < K:
            assert not np.allclose(mc.true_states[i, first + 1:], off.true_states[i, first + 1:])
