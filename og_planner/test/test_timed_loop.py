"""Tests of :mod:`og_planner.core.execution.timed`: the timed execution of a plan.

With one full measurement stamped at every tick the timed loop is the lockstep
:class:`~og_planner.core.execution.closed_loop.ClosedLoop` (controls and beliefs to 1e-12);
with a robot integrating at 100 Hz, ranges at 10 Hz and ticks at 20 Hz (zero noise) it
reaches the goal with one entry per tick; the combined outcome of a step; the unicycle's
``dt`` must be ``1 / control_rate``.
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.estimation.consistency import ConsistencyMonitor
from og_planner.core.estimation.ekf import BeliefEKF, UpdateOutcome
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.execution.timed import TimedLoop, step_outcome, timed_step_duration
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import SingleIntegrator, Unicycle
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.plan_result import evaluate


def assert_same(actual, desired):
    """Equal to 1e-12 (the same arithmetic, perhaps in another order)."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _unicycle_problem() -> PlanningProblem:
    return PlanningProblem(
        start_mean=np.array([0.0, 0.0, 0.3]), initial_covariance=np.diag([0.02, 0.03, 0.01]),
        goal=np.array([0.5, 0.3]), goal_radius=0.2, horizon=20, control_bound=1.5,
        control_weight=np.zeros((2, 2)), process_noise=np.diag([1e-4, 1e-4, 1e-5]),
        measurement_noise=0.004, motion_model='unicycle', observation_model='range',
        landmarks=np.array([[1.0, 2.0], [3.0, -1.0], [-1.0, 1.0]]),
        landmark_ids=np.array([7, 3, 11]), motion_params={'dt': 0.05}).validate()


def _pieces(problem):
    ev = evaluate(problem, np.clip(problem.initial_guess(), -1.0, 1.0))
    motion, obs = problem.motion(), problem.observation()
    n, m = motion.n_x, motion.n_u
    tracker = LQGTracker(motion, ev.states, ev.controls, np.eye(n), 0.1 * np.eye(m),
                         problem.control_bound)

    def ekf():
        return BeliefEKF(motion, obs, ev.states[0], ev.evolution.P_post[0],
                         problem.process_noise)
    return ev, tracker, ekf


def _problems():
    return [load_scenario('paper_range').validate(), _unicycle_problem()]


@pytest.mark.parametrize('problem', _problems(), ids=['single_integrator', 'unicycle'])
def test_measurements_at_the_ticks_equal_the_lockstep_loop(problem):
    ev, tracker, ekf = _pieces(problem)
    dt = problem.motion().step_duration(20.0)
    obs, motion = problem.observation(), problem.motion()
    lockstep = ClosedLoop(ekf(), tracker)
    timed = TimedLoop(ekf(), tracker, ev.evolution.P_post, 100.0, dt)
    x = ev.states[0] + 0.01  # the true state, off the plan
    rows = np.arange(obs.n_z)
    for t in range(tracker.horizon):
        u_ref = lockstep.control(t)
        u, entry = timed.control(timed.tick_stamp(t))
        assert_same(u, u_ref)
        assert entry.step == t
        assert_same(entry.estimate, lockstep.x)
        x = motion.f(x, u)
        z = obs.h(x)
        lockstep.update(u_ref, z)
        assert timed.fuse(timed.tick_stamp(t + 1), rows, z).accepted
    last = timed.finish(timed.tick_stamp(tracker.horizon))
    assert last.step == tracker.horizon and last.outcome.applied
    assert_same(last.estimate, lockstep.x)
    assert_same(last.covariance, lockstep.P)


@pytest.mark.parametrize('problem', _problems(), ids=['single_integrator', 'unicycle'])
def test_a_robot_at_its_own_rates_reaches_the_goal(problem):
    ev, tracker, ekf = _pieces(problem)
    motion, obs = problem.motion(), problem.observation()
    dt = motion.step_duration(20.0)
    monitor = ConsistencyMonitor(window=5, tails='upper')
    timed = TimedLoop(ekf(), tracker, ev.evolution.P_post, 0.0, dt, monitor=monitor)
    sim_rate = 100.0
    sub = motion.partial(1.0 / (sim_rate * dt))  # one integration step of the robot
    x, u, entries = ev.states[0].copy(), np.zeros(motion.n_u), []
    ticks = int(round(tracker.horizon * dt * sim_rate))
    for i in range(ticks):
        now = i / sim_rate
        if i % 10 == 0 and i:  # ranges at 10 Hz, stamped with the sample time
            assert timed.fuse(now, np.arange(obs.n_z), obs.h(x)).accepted
        if not timed.done and now >= timed.tick_stamp(timed.step) - 1e-12:
            u, entry = timed.control(now)
            entries.append(entry)
        x = sub.f(x, u)
    entries.append(timed.finish(timed.tick_stamp(tracker.horizon)))
    assert [e.step for e in entries] == list(range(tracker.horizon + 1))
    assert np.linalg.norm(entries[-1].estimate[:2] - problem.goal) <= problem.goal_radius
    assert np.linalg.norm(x[:2] - entries[-1].estimate[:2]) < 0.05
    assert monitor.steps[0] == tracker.horizon
    assert timed.fusion.counts['fused'] == (ticks - 1) // 10


def test_step_outcome_sums_the_applied_updates():
    a = UpdateOutcome(True, False, 1.5, 2, 9.0, np.ones(2), np.eye(2))
    b = UpdateOutcome(True, False, 0.5, 1, 7.0, np.ones(1), 2 * np.eye(1))
    g = UpdateOutcome(False, True, 30.0, 1, 7.0, np.ones(1), np.eye(1), 'gated: ...')
    c = step_outcome([a, g, b])
    assert c.applied and c.nis == 2.0 and c.dim == 3 and c.S.shape == (3, 3)
    assert step_outcome([g]).gated and not step_outcome([g]).applied
    none = step_outcome([])
    assert not none.applied and not none.gated and 'no measurement' in none.reason


def test_the_unicycle_dt_must_match_the_control_rate():
    assert timed_step_duration(SingleIntegrator(), 20.0) == pytest.approx(0.05)
    assert timed_step_duration(Unicycle(0.05), 20.0) == 0.05
    with pytest.raises(ProblemError, match=r'dt = 0\.1 s is not 1 / control_rate = 0\.05'):
        timed_step_duration(Unicycle(0.1), 20.0)
    with pytest.raises(ProblemError, match='control_rate'):
        timed_step_duration(SingleIntegrator(), 0.0)
