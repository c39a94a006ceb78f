"""Tests of :mod:`og_planner.core.execution.closed_loop` (the closed-loop step), :mod:`.checks`.

The step against the filter and controller called by hand (exactly equal), the noise-free
execution reproducing the planned covariances, the order of the two halves, predict-only
steps, and the shared finite-array checks.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.models.checks import finite_array, finite_vector
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.ekf import BeliefEKF, MeasurementError
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.execution.simulation import RobotSimulator


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _pieces(name='paper_range_squared'):
    problem = load_scenario(name).validate()
    ev = evaluate(problem, problem.initial_guess())
    motion, obs = problem.motion(), problem.observation()
    tracker = LQGTracker(motion, ev.states, ev.controls, np.eye(2), 0.1 * np.eye(2),
                         problem.control_bound)

    def ekf():
        return BeliefEKF(motion, obs, ev.states[0], ev.evolution.P_post[0],
                         problem.process_noise)
    return problem, ev, tracker, ekf


def test_step_equals_the_filter_and_controller_by_hand():
    problem, ev, tracker, ekf = _pieces()
    loop, ref = ClosedLoop(ekf(), tracker), ekf()
    sim = RobotSimulator(problem, seed=7)
    for t in range(loop.horizon):
        u = loop.control(t)
        assert_same(u, tracker.control(t, ref.x))
        m = sim.step(u).measurement
        outcome = loop.update_from(u, m)
        rows, z = ref.check_measurement(m.model, m.landmark_ids, m.values, m.variances)
        assert outcome.applied == ref.step_with(u, z, rows).applied
        assert_same(loop.x, ref.x)
        assert_same(loop.P, ref.P)
    assert loop.done and loop.step == loop.horizon and loop.finite


def test_noise_free_execution_reproduces_the_plan():
    problem, ev, tracker, ekf = _pieces('paper_range')
    loop = ClosedLoop(ekf(), tracker)
    obs, motion = problem.observation(), problem.motion()
    x = ev.states[0]
    for t in range(loop.horizon):
        u = loop.control(t)
        x = motion.f(x, u)
        assert loop.update(u, obs.h(x)).applied
        np.testing.assert_allclose(loop.P, ev.evolution.P_post[t + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(loop.x, ev.states[t + 1], rtol=0, atol=1e-12)


def test_halves_must_alternate():
    _, _, tracker, ekf = _pieces()
    loop = ClosedLoop(ekf(), tracker)
    with pytest.raises(ProblemError, match='control'):
        loop.update(np.zeros(2))  # no control(0) yet
    with pytest.raises(ProblemError, match='step 0'):
        loop.control(1)
    u = loop.control(0)
    outcome = loop.update(u)  # no measurement: predict-only
    assert not outcome.applied and 'no measurement' in outcome.reason and loop.step == 1
    with pytest.raises(ProblemError, match='control'):
        loop.update(u)  # the control of step 1 was not asked for
    for t in range(1, loop.horizon):
        loop.update(loop.control(t))
    with pytest.raises(ProblemError, match='t = 7'):
        loop.control(loop.horizon)
    started = ekf()
    started.predict(np.zeros(2))
    with pytest.raises(ProblemError, match='ekf'):
        ClosedLoop(started, tracker)


def test_bad_measurement_is_refused_and_the_step_can_be_redone():
    problem, _, tracker, ekf = _pieces()
    loop = ClosedLoop(ekf(), tracker)
    m = RobotSimulator(problem, seed=1).step(loop.control(0)).measurement

    class Bad:
        model, landmark_ids, variances = m.model, m.landmark_ids, m.variances
        values = np.r_[m.values[:-1], np.nan]

    u = loop.control(0)
    with pytest.raises(MeasurementError, match='values'):
        loop.update_from(u, Bad())
    assert loop.step == 0
    assert loop.update_from(u, m).applied and loop.step == 1


def test_finite_checks_name_the_field():
    assert_same(finite_vector('u', [[1, 2]], 2), [1.0, 2.0])
    with pytest.raises(ProblemError, match=r'^u = .*expected 3 values for x, got 2'):
        finite_vector('u', [1, 2], 3, 'for x')
    with pytest.raises(ProblemError, match=r'^u = .*finite'):
        finite_vector('u', [1, np.inf])
    with pytest.raises(ProblemError, match=r'^u = .*numeric'):
        finite_vector('u', ['a'])
    with pytest.raises(ProblemError, match=r'^P = .*shape \(1, 2\), expected \(2, 2\)'):
        finite_array('P', [[1, 2]], (2, 2))
    with pytest.raises(MeasurementError, match='values'):
        finite_vector('values', [np.nan], error=MeasurementError)


def test_switch_plan_follows_the_new_plan_from_its_step():
    problem, ev, tracker, ekf = _pieces()
    loop = ClosedLoop(ekf(), tracker)
    sim = RobotSimulator(problem, seed=3)
    u = loop.control(0)
    loop.update_from(u, sim.step(u).measurement)
    K = loop.horizon
    rest = LQGTracker(problem.motion(), ev.states[1:] + 0.05, ev.controls[1:], np.eye(2),
                      0.1 * np.eye(2), problem.control_bound)
    with pytest.raises(ProblemError, match='at_step'):
        loop.switch_plan(rest, 2)
    short = LQGTracker(problem.motion(), ev.states[2:], ev.controls[2:], np.eye(2),
                       0.1 * np.eye(2), problem.control_bound)
    with pytest.raises(ProblemError, match='tracker'):
        loop.switch_plan(short, 1)
    assert loop.plan_start_step == 0 and loop.batch.plans.plans == 1  # unchanged
    loop.switch_plan(rest, 1)
    assert loop.horizon == K and loop.plan_start_step == 1
    np.testing.assert_allclose(loop.control(1), rest.control(0, loop.x), rtol=1e-14, atol=1e-15)
    with pytest.raises(ProblemError, match='at_step'):
        loop.switch_plan(rest, 1)  # a control is pending
