"""Tests of :mod:`og_planner.core.estimation.stamped`: fusion by stamp with a history.

Against the lockstep filter (:class:`~og_planner.core.estimation.ekf.BeliefEKF`): whole steps
in order give its beliefs to 1e-12; an out-of-order measurement inside the history gives the
in-order belief to 1e-12; too-old measurements are refused and counted; part-step
predictions compose (the single integrator exactly, the unicycle as the partial models);
a measured input's covariance enters through ``B``; rows by (landmark id, kind).
"""
from __future__ import annotations

import numpy as np
import pytest

from og_planner.core.estimation.ekf import BeliefEKF, MeasurementError
from og_planner.core.estimation.stamped import StampedFusion, stamped_rows
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import load_scenario


def assert_same(actual, desired):
    """Equal to 1e-12 (the same arithmetic, perhaps in another order)."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _unicycle_problem() -> PlanningProblem:
    return PlanningProblem(
        start_mean=np.array([0.0, 0.0, 0.3]), initial_covariance=np.diag([0.02, 0.03, 0.01]),
        goal=np.array([0.3, 0.1]), goal_radius=0.2, horizon=6, control_bound=1.0,
        control_weight=np.zeros((2, 2)), process_noise=np.diag([0.01, 0.01, 0.002]),
        measurement_noise=0.004, motion_model='unicycle', observation_model='range',
        landmarks=np.array([[1.0, 2.0], [3.0, -1.0], [-1.0, 1.0]]),
        landmark_ids=np.array([7, 3, 11]), distance_coeff=0.01,
        motion_params={'dt': 0.05}).validate()


def _problems():
    return [load_scenario('paper_range').validate(), _unicycle_problem()]


def _ekf(problem, gate=None):
    return BeliefEKF(problem.motion(), problem.observation(), problem.start_mean,
                     problem.initial_covariance, problem.process_noise, gate_probability=gate)


def _run(problem, seed=0):
    """Return the controls and noisy z_1..z_K along the rollout of the initial guess."""
    rng = np.random.default_rng(seed)
    U = problem.initial_guess()
    X = problem.motion().rollout(problem.start_mean, U)
    obs = problem.observation()
    Z = np.array([obs.h(X[t + 1]) + 0.01 * rng.standard_normal(obs.n_z)
                  for t in range(len(U))])
    return U, Z


def _step(problem):
    return problem.motion().step_duration(20.0)


@pytest.mark.parametrize('problem', _problems(), ids=['single_integrator', 'unicycle'])
def test_whole_steps_in_order_equal_the_lockstep_filter(problem):
    U, Z = _run(problem)
    dt, t0 = _step(problem), 12.5
    lockstep, timed = _ekf(problem), StampedFusion(_ekf(problem), t0, dt, history_length=1.0)
    rows = np.arange(problem.observation().n_z)
    for t, (u, z) in enumerate(zip(U, Z)):
        a = lockstep.step_with(u, z)
        assert timed.set_input(t0 + t * dt, u).accepted
        b = timed.fuse(t0 + (t + 1) * dt, rows, z)
        assert b.accepted and not b.late
        assert_same(b.outcome.nis, a.nis)
        assert_same(timed.x, lockstep.x)
        assert_same(timed.P, lockstep.P)
    assert timed.counts['fused'] == len(U) and timed.counts['refused'] == 0


@pytest.mark.parametrize('problem', _problems(), ids=['single_integrator', 'unicycle'])
def test_out_of_order_within_the_history_equals_in_order(problem):
    U, Z = _run(problem, seed=1)
    dt, t0 = _step(problem), 3.0
    obs = problem.observation()
    events = []  # (stamp, kind, payload): inputs at the ticks, measurements in between
    for t, (u, z) in enumerate(zip(U, Z)):
        events.append((t0 + t * dt, 'input', u))
        events.append((t0 + (t + 0.6) * dt, 'fuse', (np.arange(obs.n_z)[:2], z[:2])))
        events.append((t0 + (t + 0.9) * dt, 'fuse', (np.arange(obs.n_z)[1:], z[1:])))

    def play(order):
        f = StampedFusion(_ekf(problem), t0, dt, history_length=1.0)
        for i in order:
            stamp, kind, payload = events[i]
            r = f.set_input(stamp, payload) if kind == 'input' else f.fuse(stamp, *payload)
            assert r.accepted
        return f

    in_order = play(range(len(events)))
    shuffled = list(range(len(events)))
    # measurements arrive late: swap each measurement with the input of the next tick
    # and hold back one measurement by three events
    shuffled[1], shuffled[4] = shuffled[4], shuffled[1]
    shuffled[6], shuffled[8] = shuffled[8], shuffled[6]
    late = play(shuffled)
    assert late.counts['late'] >= 1 and late.counts['replayed'] >= 1
    assert_same(late.x, in_order.x)
    assert_same(late.P, in_order.P)
    assert late.stamp == in_order.stamp


def test_too_old_measurements_are_refused_and_counted():
    problem = load_scenario('paper_range').validate()
    U, Z = _run(problem)
    f = StampedFusion(_ekf(problem), 0.0, 0.05, history_length=0.2)
    rows = np.arange(2)
    for t in range(6):
        f.set_input(t * 0.05, U[t])
        assert f.fuse((t + 1) * 0.05, rows, Z[t]).accepted
    x, P = f.x, f.P
    old = f.fuse(0.05, rows, Z[0])  # 0.3 - 0.2 = 0.1 is the oldest accepted stamp
    assert not old.accepted and 'older than the history' in old.reason
    assert f.counts['refused'] == 1
    before_start = StampedFusion(_ekf(problem), 1.0, 0.05).fuse(0.5, rows, Z[0])
    assert not before_start.accepted
    assert_same(f.x, x)
    assert_same(f.P, P)
    assert f.fuse(0.15, rows, Z[2]).accepted  # inside the history: rewound
    assert f.counts['late'] == 1


def test_single_integrator_two_half_steps_equal_one_step():
    problem = load_scenario('paper_range').validate()
    u = np.array([0.3, -0.2])
    one = StampedFusion(_ekf(problem), 0.0, 0.05)
    one.set_input(0.0, u)
    one.predict_to(0.05)
    two = StampedFusion(_ekf(problem), 0.0, 0.05)
    two.set_input(0.0, u)
    two.predict_to(0.025)
    two.predict_to(0.05)
    assert_same(two.x, one.x)
    assert_same(two.P, one.P)
    assert_same(one.x, problem.start_mean + u)
    assert_same(one.P, problem.initial_covariance + problem.process_noise)


def test_unicycle_part_steps_compose_the_partial_models():
    problem = _unicycle_problem()
    motion, Sw = problem.motion(), problem.process_noise
    u = np.array([0.8, 0.6])
    f = StampedFusion(_ekf(problem), 0.0, motion.dt)
    f.set_input(0.0, u)
    f.predict_to(0.3 * motion.dt)
    f.predict_to(motion.dt)
    x, P = problem.start_mean, problem.initial_covariance
    for fraction in (0.3, 0.7):
        m = motion.partial(fraction)
        A = m.A(x, u)
        P = A @ P @ A.T + fraction * Sw
        x = m.f(x, u)
    assert_same(f.x, x)
    assert_same(f.P, P)
    # the composition differs from one whole step (the heading turns in between)
    assert not np.allclose(f.x, motion.f(problem.start_mean, u), atol=1e-9)
    # a gap of 2.5 steps is predicted in whole steps and a half
    g = StampedFusion(_ekf(problem), 0.0, motion.dt)
    g.set_input(0.0, u)
    x2 = g.belief_at(2.5 * motion.dt)[0]
    y = problem.start_mean
    for m in (motion, motion, motion.partial(0.5)):
        y = m.f(y, u)
    assert_same(x2, y)
    assert g.stamp == 0.0  # belief_at does not commit


def test_measured_input_covariance_enters_through_B():
    problem = _unicycle_problem()
    motion = problem.motion()
    u, cov = np.array([0.5, 0.1]), np.diag([0.04, 0.09])
    f = StampedFusion(_ekf(problem), 0.0, motion.dt)
    f.set_input(0.0, u, covariance=cov)
    f.predict_to(motion.dt)
    x = problem.start_mean
    A, B = motion.A(x, u), motion.B(x, u)
    expected = A @ problem.initial_covariance @ A.T + problem.process_noise + B @ cov @ B.T
    assert_same(f.P, expected)


def test_rows_by_landmark_id_and_kind():
    obs = _unicycle_problem().observation()  # range, ids 7, 3, 11
    np.testing.assert_array_equal(stamped_rows(obs, [11, 7], [], 'range'), [2, 0])
    np.testing.assert_array_equal(stamped_rows(obs, [3], ['range'], 'range'), [1])
    with pytest.raises(MeasurementError, match='unknown'):
        stamped_rows(obs, [3], ['bearing'], 'range')
    with pytest.raises(MeasurementError, match='kinds'):
        stamped_rows(obs, [3, 7], ['range'], 'range')
    with pytest.raises(MeasurementError, match='model'):
        stamped_rows(obs, [3], [], 'bearing')
    with pytest.raises(MeasurementError, match='duplicate'):
        stamped_rows(obs, [3, 3], [], 'range')


def test_bad_construction_is_refused():
    problem = load_scenario('paper_range').validate()
    with pytest.raises(ProblemError, match='step_duration'):
        StampedFusion(_ekf(problem), 0.0, 0.0)
    with pytest.raises(ProblemError, match='history_length'):
        StampedFusion(_ekf(problem), 0.0, 0.05, history_length=-1.0)


def test_rows_of_a_model_of_several_kinds():
    """A range + bearing model (``row_kinds`` / ``row_landmarks``, as on obs-rows)."""
    class RangeBearing:
        kind = 'range_bearing'
        landmark_ids = np.array([7, 3])
        row_kinds = np.array(['range', 'range', 'bearing', 'bearing'])
        row_landmarks = np.array([0, 1, 0, 1])

    obs = RangeBearing()
    rows = stamped_rows(obs, [3, 7, 3], ['bearing', 'range', 'range'], 'range_bearing')
    np.testing.assert_array_equal(rows, [3, 0, 1])
    with pytest.raises(MeasurementError, match='unknown'):
        stamped_rows(obs, [3], [], 'range_bearing')  # empty kinds: not one kind


def test_too_old_inputs_are_refused_and_counted():
    problem = load_scenario('paper_range').validate()
    f = StampedFusion(_ekf(problem), 0.0, 0.05, history_length=0.1)
    f.predict_to(1.0)
    assert not f.set_input(0.5, [0.1, 0.1]).accepted
    assert f.set_input(0.95, [0.1, 0.1]).accepted  # late, inside the history: replayed
    assert f.counts['refused_inputs'] == 1 and f.counts['inputs'] == 1
    assert_same(f.x, problem.start_mean + np.array([0.1, 0.1]))  # 0.05 s = one step
