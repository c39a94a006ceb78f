"""Tests of :mod:`og_planner.core.execution.replanning`: the policy, trigger and loop.

Policy validation naming the field; the trigger's modes (every N, NIS window outside its
chi-square band, estimate beyond k sigma of the planned P, no replan near the end); a replan
raises the revision and the controller follows the new plan; a failing replanner leaves the
execution on the old plan and is counted, or aborts per policy.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.consistency import chi2_band
from og_planner.core.estimation.ekf import BeliefEKF, UpdateOutcome
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.execution.replanning import (
    ReplanError,
    ReplannedPlan,
    ReplanSettings,
    ReplanningLoop,
    core_replanner,
    make_replan_request,
    tracker_factory,
)
from og_planner.core.estimation.ekf import BatchOutcome
from og_planner.core.execution.replan_policy import ReplanPolicy, ReplanTrigger
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.execution.simulation import RobotSimulator


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _outcome(nis, dim=2):
    return UpdateOutcome(True, False, float(nis), dim, float('inf'), np.zeros(dim),
                         np.eye(dim))


@pytest.mark.parametrize('field,value', [
    ('mode', 'sometimes'), ('period', 0), ('period', 1.5), ('nis_window', 0),
    ('nis_probability', 1.0), ('nis_probability', 0.0), ('sigma_bound', 0.0),
    ('sigma_bound', float('nan')), ('min_remaining', 0), ('on_failure', 'retry')])
def test_policy_validation_names_the_field(field, value):
    with pytest.raises(ProblemError) as info:
        ReplanPolicy(**{field: value})
    assert info.value.field == field


def test_mode_none_and_its_deprecated_spelling_off():
    """``none`` is the default mode; ``off`` is still taken as ``none``, with a warning."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert ReplanPolicy().mode == 'none' == ReplanPolicy(mode='none').mode
    with pytest.warns(DeprecationWarning, match="replan mode 'off' is deprecated; use 'none'"):
        old = ReplanPolicy(mode='off')
    assert old == ReplanPolicy(mode='none') and old.to_dict()['mode'] == 'none'


def _plan(name='paper_range_squared'):
    problem = load_scenario(name).validate()
    ev = evaluate(problem, problem.initial_guess())
    return problem, ev


def _observe(trig, ev, P, s, outcome, x):
    """Observe one run after the update to step ``s`` (plan ``ev`` with ``P``)."""
    return trig.observe(s, outcome, np.asarray(x)[None], ev.states[s][None], P[s][None],
                        ev.states.shape[0] - 1).get(0)


def test_trigger_every_period_and_not_near_the_end():
    problem, ev = _plan()
    P = ev.evolution.P_post
    trig = ReplanTrigger(ReplanPolicy(mode='every', period=2, min_remaining=2))
    fired = [s for s in range(1, 8) if _observe(trig, ev, P, s, _outcome(1.0), ev.states[s])]
    assert fired == [2, 4]  # step 6: 1 step left < min_remaining
    never = ReplanTrigger(ReplanPolicy(mode='none'))
    assert all(_observe(never, ev, P, s, _outcome(1e9), ev.states[s] + 100) is None
               for s in range(1, 8))


def test_trigger_deviation_nis_band_and_sigma_bound():
    problem, ev = _plan()
    P = ev.evolution.P_post
    pol = ReplanPolicy(mode='deviation', nis_window=3, nis_probability=0.99,
                       sigma_bound=float('inf'))
    lo, hi = chi2_band(0.99, 6)
    trig = ReplanTrigger(pol)
    assert _observe(trig, ev, P, 1, _outcome(hi / 3 * 1.1), ev.states[1]) is None  # not full
    assert _observe(trig, ev, P, 2, _outcome(hi / 3 * 1.1), ev.states[2]) is None
    assert 'NIS' in _observe(trig, ev, P, 3, _outcome(hi / 3 * 1.1), ev.states[3])
    trig.clear_window(np.array([0]))
    for s in (1, 2, 3):
        assert _observe(trig, ev, P, s, _outcome(2.0), ev.states[s]) is None  # 6 in [lo, hi]
    assert lo < 6.0 < hi
    low = ReplanTrigger(pol)
    assert [_observe(low, ev, P, s, _outcome(lo / 10), ev.states[s]) is None
            for s in (1, 2, 3)] == [True, True, False]  # too small a NIS is outside, too
    sig = ReplanTrigger(ReplanPolicy(mode='deviation', sigma_bound=3.0, nis_window=100))
    sd = np.sqrt(np.linalg.eigvalsh(P[2]))
    w, V = np.linalg.eigh(P[2])
    assert _observe(sig, ev, P, 2, _outcome(2.0), ev.states[2] + 2.9 * sd[0] * V[:, 0]) is None
    assert 'sigma' in _observe(sig, ev, P, 2, _outcome(2.0),
                               ev.states[2] + 3.1 * sd[0] * V[:, 0])


def test_trigger_of_many_runs_decides_run_by_run():
    """N runs at once: each run's window and deviation are its own."""
    problem, ev = _plan()
    P = ev.evolution.P_post
    pol = ReplanPolicy(mode='deviation', nis_window=2, nis_probability=0.99, sigma_bound=3.0)
    trig = ReplanTrigger(pol, runs=3)
    lo, hi = chi2_band(0.99, 4)
    outcome = BatchOutcome(np.zeros(3, int), np.array([hi, 1.0, 1.0]), np.full(3, 2),
                           np.full(3, np.inf), np.zeros((3, 2)), np.zeros((3, 2, 2)),
                           np.ones(3, int), np.zeros((3, 2)), None, problem.observation())
    x = np.repeat(ev.states[1][None], 3, axis=0)
    x[2] += 10.0  # run 2 far from the plan
    plan_x, plan_P = np.repeat(ev.states[1][None], 3, 0), np.repeat(P[1][None], 3, 0)
    first = trig.observe(1, outcome, x, plan_x, plan_P, 7)
    assert list(first) == [2] and 'sigma' in first[2]
    x2 = np.repeat(ev.states[2][None], 3, axis=0)
    second = trig.observe(2, outcome, x2, np.repeat(ev.states[2][None], 3, 0),
                          np.repeat(P[2][None], 3, 0), 7)
    assert list(second) == [0] and 'NIS' in second[0]  # 2 hi > hi: only run 0


def test_make_replan_request_takes_the_belief_and_the_rest_of_the_plan():
    problem, ev = _plan()
    x = np.array([-1.3, 0.2])
    P = np.array([[0.1, 0.01], [0.0100000001, 0.2]])
    req = make_replan_request(problem, ev.controls, 0, 'tlqg', None, 3, x, P, 1, 'test',
                              plan_id='p-1')
    assert req.problem.horizon == problem.horizon - 3 and req.revision == 1
    assert_same(req.problem.start_mean, x)
    assert_same(req.problem.initial_covariance,
                                  req.problem.initial_covariance.T)
    assert_same(req.warm_start, ev.controls[3:])
    assert_same(req.problem.goal, problem.goal)
    assert req.plan_id == 'p-1'
    init = make_replan_request(problem, ev.controls, 0, 'initial', None, 3, x, P, 1, 'test')
    np.testing.assert_allclose(init.warm_start.sum(axis=0), problem.goal - x)  # straight line
    with pytest.raises(ProblemError, match='step'):
        make_replan_request(problem, ev.controls, 0, 'tlqg', None, 7, x, P, 1, 'test')


def _loop(problem, ev, policy, replanner, seed=5):
    mk = tracker_factory()
    ekf = BeliefEKF(problem.motion(), problem.observation(), ev.states[0],
                    ev.evolution.P_post[0], problem.process_noise)
    loop = ClosedLoop(ekf, mk(problem, ev.states, ev.controls))
    return ReplanningLoop(loop, problem, ev.states, ev.controls, ev.evolution.P_post,
                          ReplanSettings('initial', None, policy, replanner, mk), plan_id='p-0')


def _run(rl, problem, seed=5):
    sim = RobotSimulator(problem, seed=seed)
    sim.reset(seed=seed)
    for t in range(rl.loop.horizon):
        if rl.done:
            break
        u = rl.control(t)
        rl.update_from(u, sim.step(u).measurement)


def test_replans_raise_the_revision_and_switch_the_controller():
    problem, ev = _plan()
    seen = []
    inner = core_replanner()

    def replanner(req):
        seen.append(req)
        return inner(req)
    rl = _loop(problem, ev, ReplanPolicy(mode='every', period=2, accept='always'), replanner)
    _run(rl, problem)
    assert [e.step for e in rl.events] == [2, 4] and all(e.ok for e in rl.events)
    assert rl.revision == 2 and [r.revision for r in seen] == [1, 2]
    assert rl.plan[3] == 4 and rl.loop.plan_start_step == 4
    assert rl.plan[0].shape == (4, 2) and seen[1].plan_id == "p-0"
    np.testing.assert_allclose(rl.plan[0][0], seen[1].problem.start_mean)


def test_failed_replan_continues_on_the_old_plan_or_aborts():
    problem, ev = _plan()

    def failing(req):
        raise ReplanError('planner did not answer within 0.1 s')
    rl = _loop(problem, ev, ReplanPolicy(mode='every', period=2), failing)
    ref = _loop(problem, ev, ReplanPolicy(), None)
    _run(rl, problem)
    _run(ref, problem)
    assert rl.failed_replans == 2 and rl.replans == 0 and rl.revision == 0
    assert 'did not answer' in rl.events[0].message and rl.aborted is None
    assert_same(rl.loop.x, ref.loop.x)  # the old plan, step for step
    ab = _loop(problem, ev, ReplanPolicy(mode='every', period=2, on_failure='abort'), failing)
    _run(ab, problem)
    assert ab.aborted and ab.loop.step == 2 and ab.done
    with pytest.raises(ProblemError, match='aborted'):
        ab.control(2)


def test_a_replan_of_the_wrong_length_is_refused():
    problem, ev = _plan()

    def wrong(req):
        return ReplannedPlan(ev.states, ev.controls, ev.evolution.P_post, req.revision,
                             req.step)
    rl = _loop(problem, ev, ReplanPolicy(mode='every', period=3), wrong)
    _run(rl, problem)
    assert rl.failed_replans == 1 and "controls for" in rl.events[0].message
    assert rl.loop.plan_start_step == 0


def test_the_execution_record_of_a_replanning_loop():
    """The core's record of each step: belief, the followed plan's P+, NEES, the replans."""
    from og_planner.core.estimation.consistency import nees
    from og_planner.core.execution.record import ExecutionRecord, StepRecord
    problem, ev = _plan()
    calls = {'n': 0}
    inner = core_replanner()

    def fails_once(req):  # the first replan fails, the second succeeds
        calls['n'] += 1
        if calls['n'] == 1:
            raise ReplanError('no answer')
        return inner(req)
    rl = _loop(problem, ev, ReplanPolicy(mode='every', period=2, accept='always'), fails_once)
    record = ExecutionRecord(plan_id='p-0', revision=0)
    record.add(StepRecord(0, rl.loop.x, rl.loop.P, ev.evolution.P_post[0]))
    sim = RobotSimulator(problem, seed=3)
    sim.reset(seed=3)
    for t in range(rl.loop.horizon):
        u = rl.control(t)
        result = sim.step(u)
        outcome = rl.update_from(u, result.measurement)
        given = result.state if t % 2 == 0 else None  # the truth of every other step
        step = record.add(record.step_of(rl, outcome, given))
        assert step.step == t + 1 and step.outcome is outcome
        assert_same(step.estimate, rl.loop.x)
        assert_same(step.predicted_covariance, rl.loop.P_prior)
        _x, _u, plan_P, start = rl.plan
        assert_same(step.planned_covariance, plan_P[t + 1 - start])
        if given is None:
            assert step.nees is None
        else:
            assert step.nees == pytest.approx(nees(given, rl.loop.x, rl.loop.P), rel=1e-12)
    assert [(s.step, [e.ok for e in s.replans]) for s in record.steps if s.replans] == [
        (2, [False]), (4, [True])]
    assert (record.revision, record.replans, record.replan_failures) == (1, 1, 1)
    assert record.revision == rl.revision and record.last_step == problem.horizon
    assert record.executed_traces == pytest.approx([np.trace(s.covariance)
                                                    for s in record.steps])
    assert record.gated_steps == 0
    # A step without a truth of the belief's dimension has no NEES.
    assert record.step_of(rl, outcome, [0.0]).nees is None
