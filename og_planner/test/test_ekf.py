"""Tests of :mod:`og_planner.core.estimation.ekf`: the tracker's EKF step and its LQG controller.

Levels: the EKF against the planner's Riccati recursion (zero noise: P_t = P^+_t to 1e-12),
against a hand-written textbook EKF step (1e-12), measurement validation and id reordering,
the Mahalanobis gate, the LQG law against :mod:`og_planner.core.execution.lqg`, and the consistency
(mean NEES per step inside the 99 % chi-square band) over seeded Monte-Carlo runs.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.stats

from og_planner.core.estimation.ekf import BeliefEKF, MeasurementError
from og_planner.core.models.observation_model import wrap_angle
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.planning.feedback import resolve_weight
from og_planner.core.estimation.consistency import mean_nees_band, nees, nis_quantile
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import clip_control
from og_planner.core.planning.feedback import lqr_gains
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.riccati import covariance_evolution, kalman_update, rollout
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario


def assert_same(actual, desired):
    """Assert equality to 1e-12: the same arithmetic, perhaps in another order."""
    np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-14)


def _unicycle_bearing_problem() -> PlanningProblem:
    return PlanningProblem(
        start_mean=np.array([0.0, 0.0, 0.3]), initial_covariance=np.diag([0.02, 0.03, 0.01]),
        goal=np.array([2.0, 1.5]), goal_radius=0.2, horizon=6, control_bound=1.0,
        control_weight=np.zeros((2, 2)), process_noise=np.diag([0.01, 0.01, 0.002]),
        measurement_noise=0.004, motion_model='unicycle', observation_model='bearing',
        landmarks=np.array([[1.0, 2.0], [3.0, -1.0], [-1.0, 1.0]]),
        landmark_ids=np.array([7, 3, 11]), distance_coeff=0.01).validate()


def _problems():
    out = [load_scenario(name).validate() for name in PAPER_SCENARIOS]
    out.append(_unicycle_bearing_problem())
    return out


def _textbook_step(motion, obs, x, P, Sw, u, z, rows):
    """One EKF step written out by hand (explicit inverse, non-Joseph algebra re-derived)."""
    A, G = motion.A(x, u), motion.G(x, u)
    xm = motion.f(x, u)
    Pm = A @ P @ A.T + G @ Sw @ G.T
    H = obs.H(xm)[rows]
    R = obs.R(xm)[np.ix_(rows, rows)]
    S = H @ Pm @ H.T + R
    K = Pm @ H.T @ np.linalg.inv(S)
    nu = z - obs.h(xm)[rows]
    if obs.kind == 'bearing':
        nu = (nu + np.pi) % (2 * np.pi) - np.pi
    I_KH = np.eye(len(x)) - K @ H
    return xm + K @ nu, I_KH @ Pm @ I_KH.T + K @ R @ K.T, xm, Pm, nu, S


@pytest.mark.parametrize('problem', _problems(), ids=[*PAPER_SCENARIOS, 'unicycle_bearing'])
def test_zero_noise_equals_planned_covariance(problem):
    """Noise-free system started at x_hat_0: x_hat_t = x^p_t and P_t = P^+_t to 1e-12."""
    motion, obs = problem.motion(), problem.observation()
    U = problem.initial_guess()
    X = rollout(motion, problem.start_mean, U)
    planned = covariance_evolution(motion, obs, X, U, problem.initial_covariance,
                                   problem.process_noise)
    tracker = LQGTracker(motion, X, U, np.eye(motion.n_x), 0.1 * np.eye(motion.n_u),
                         problem.control_bound * 10)  # no clipping of the nominal guess
    ekf = BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                    problem.process_noise)
    x_true = problem.start_mean.copy()
    assert np.array_equal(ekf.P, planned.P_post[0])
    for t in range(problem.horizon):
        u = tracker.control(t, ekf.x)
        np.testing.assert_allclose(u, U[t], rtol=0, atol=1e-12)
        x_true = motion.f(x_true, u)
        outcome = ekf.step_with(u, obs.h(x_true))
        assert outcome.applied and not outcome.gated
        np.testing.assert_allclose(ekf.P, planned.P_post[t + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ekf.P_prior, planned.P_prior[t + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ekf.x, X[t + 1], rtol=0, atol=1e-12)
        assert np.array_equal(ekf.P, ekf.P.T)


def test_zero_noise_equals_evaluated_plan():
    """The same along og_planner.core.planning.plan_result.evaluate (what the planner returns)."""
    problem = load_scenario('paper_range_squared').validate()
    ev = evaluate(problem, problem.initial_guess())
    motion, obs = problem.motion(), problem.observation()
    ekf = BeliefEKF(motion, obs, ev.states[0], ev.evolution.P_post[0], problem.process_noise)
    for t in range(problem.horizon):
        ekf.step_with(ev.controls[t], obs.h(ev.states[t + 1]))
        np.testing.assert_allclose(ekf.P, ev.evolution.P_post[t + 1], rtol=0, atol=1e-12)


@pytest.mark.parametrize('problem', _problems(), ids=[*PAPER_SCENARIOS, 'unicycle_bearing'])
def test_step_equals_textbook_ekf(problem):
    """Predict + update equal a hand-written EKF step and the project's kalman_update."""
    rng = np.random.default_rng(7)
    motion, obs = problem.motion(), problem.observation()
    n = motion.n_x
    for _ in range(5):
        x = problem.start_mean + 0.3 * rng.standard_normal(n)
        M = rng.standard_normal((n, n))
        P = 0.05 * M @ M.T + 0.01 * np.eye(n)
        u = 0.3 * rng.standard_normal(motion.n_u)
        rows = rng.permutation(obs.n_z)[: max(1, obs.n_z - 1)]
        z = obs.h(motion.f(x, u) + 0.2 * rng.standard_normal(n))[rows]
        ekf = BeliefEKF(motion, obs, x, P, problem.process_noise)
        ids = obs.landmark_ids[rows]
        rows_checked, z_checked = ekf.check_measurement(obs.kind, ids, z, np.ones(rows.size))
        assert_same(rows_checked, rows)
        outcome = ekf.step_with(u, z_checked, rows_checked)
        x_ref, P_ref, xm, Pm, nu, S = _textbook_step(motion, obs, x, P, problem.process_noise,
                                                     u, z, rows)
        assert outcome.applied
        np.testing.assert_allclose(ekf.x, x_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ekf.P, P_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(outcome.innovation, nu, rtol=0, atol=1e-12)
        np.testing.assert_allclose(outcome.S, S, rtol=0, atol=1e-12)
        assert outcome.nis == pytest.approx(float(nu @ np.linalg.solve(S, nu)), rel=1e-10)
        P_planner, _, _ = kalman_update(Pm, obs.H(xm)[rows], obs.R(xm)[np.ix_(rows, rows)])
        np.testing.assert_allclose(ekf.P, P_planner, rtol=0, atol=1e-12)


def test_bearing_residual_is_wrapped():
    """A bearing off by 2 pi is the same measurement."""
    problem = _unicycle_bearing_problem()
    motion, obs = problem.motion(), problem.observation()
    u = np.array([0.4, 0.1])
    z = obs.h(motion.f(problem.start_mean, u)) + np.array([0.01, -0.02, 0.015])
    results = []
    for shift in (0.0, 2 * np.pi, -2 * np.pi):
        ekf = BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                        problem.process_noise)
        ekf.step_with(u, wrap_angle(z + shift) + shift)
        results.append((ekf.x, ekf.P))
    for x, P in results[1:]:
        np.testing.assert_allclose(x, results[0][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, results[0][1], rtol=0, atol=1e-12)


def test_measurement_order_does_not_matter():
    """Landmark ids in any order (values permuted with them) give the same update."""
    problem = load_scenario('paper_range_squared').validate()
    motion, obs = problem.motion(), problem.observation()
    u = problem.initial_guess()[0]
    z = obs.h(motion.f(problem.start_mean, u)) + np.array([0.05, -0.1, 0.02])
    out = []
    for order in ([0, 1, 2], [2, 0, 1], [1, 2, 0]):
        ekf = BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                        problem.process_noise)
        rows, zz = ekf.check_measurement('range_squared', order, z[order], [])
        ekf.step_with(u, zz, rows)
        out.append((ekf.x, ekf.P))
    for x, P in out[1:]:
        np.testing.assert_allclose(x, out[0][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(P, out[0][1], rtol=0, atol=1e-12)


def test_ids_map_to_rows_of_the_model():
    problem = _unicycle_bearing_problem()  # ids 7, 3, 11
    ekf = BeliefEKF(problem.motion(), problem.observation(), problem.start_mean,
                    problem.initial_covariance, problem.process_noise)
    assert_same(ekf.rows([11, 7]), [2, 0])
    assert_same(ekf.rows([3]), [1])


@pytest.mark.parametrize('model, ids, values, variances, field', [
    ('range', [0, 1, 2], [1.0, 1.0, 1.0], None, 'model'),
    ('', [0, 1, 2], [1.0, 1.0, 1.0], None, 'model'),
    ('range_squared', [0, 1, 5], [1.0, 1.0, 1.0], None, 'landmark_ids'),
    ('range_squared', [0, 0], [1.0, 1.0], None, 'landmark_ids'),
    ('range_squared', [], [], None, 'landmark_ids'),
    ('range_squared', [0, 1, 2], [1.0, 1.0], None, 'values'),
    ('range_squared', [0, 1], [1.0, np.nan], None, 'values'),
    ('range_squared', [0, 1], [np.inf, 1.0], None, 'values'),
    ('range_squared', [0, 1], [1.0, 1.0], [0.1], 'variances'),
    ('range_squared', [0, 1], [1.0, 1.0], [0.1, np.nan], 'variances'),
    ('range_squared', [0, 1], [1.0, 1.0], [0.1, -0.1], 'variances'),
])
def test_bad_measurements_are_rejected(model, ids, values, variances, field):
    problem = load_scenario('paper_range_squared').validate()
    ekf = BeliefEKF(problem.motion(), problem.observation(), problem.start_mean,
                    problem.initial_covariance, problem.process_noise)
    with pytest.raises(MeasurementError) as info:
        ekf.check_measurement(model, ids, values, variances)
    assert str(info.value).startswith(field)
    assert isinstance(info.value, ProblemError)


def test_mahalanobis_gate():
    """Gate on: an outlier leaves the predicted belief; an inlier is applied; gate off: all."""
    problem = load_scenario('paper_range_squared').validate()
    motion, obs = problem.motion(), problem.observation()
    u = problem.initial_guess()[0]
    x1 = motion.f(problem.start_mean, u)

    def fresh(q):
        return BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                         problem.process_noise, gate_probability=q)

    outlier = obs.h(x1) + np.array([30.0, 0.0, 0.0])
    ekf = fresh(0.99)
    outcome = ekf.step_with(u, outlier)
    assert outcome.gated and not outcome.applied
    assert outcome.threshold == pytest.approx(scipy.stats.chi2.ppf(0.99, 3))
    assert outcome.nis > outcome.threshold
    assert_same(ekf.x, x1)
    assert_same(ekf.P, ekf.P_prior)

    inlier = obs.h(x1) + np.array([0.1, -0.1, 0.05])
    ekf = fresh(0.99)
    outcome = ekf.step_with(u, inlier)
    assert outcome.applied and not outcome.gated and outcome.nis < outcome.threshold

    ekf = fresh(None)
    outcome = ekf.step_with(u, outlier)
    assert outcome.applied and outcome.threshold == np.inf
    assert nis_quantile(0.99, 2) == pytest.approx(scipy.stats.chi2.ppf(0.99, 2))

    with pytest.raises(ProblemError, match='gate_probability'):
        fresh(1.0)


def test_singular_jacobian_gives_predict_only():
    """A predicted state on a range landmark cannot be linearized: no update, no crash."""
    problem = load_scenario('paper_range').validate()
    motion, obs = problem.motion(), problem.observation()
    lm = obs.landmarks[0]
    ekf = BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                    problem.process_noise)
    outcome = ekf.step_with(lm - problem.start_mean, obs.h(lm))
    assert not outcome.applied and 'landmark' in outcome.reason
    assert_same(ekf.P, ekf.P_prior)


def test_invalid_prior_is_refused():
    problem = load_scenario('paper_range_squared').validate()
    with pytest.raises(ProblemError, match='covariance'):
        BeliefEKF(problem.motion(), problem.observation(), problem.start_mean,
                  -np.eye(2), problem.process_noise)
    with pytest.raises(ProblemError, match='mean'):
        BeliefEKF(problem.motion(), problem.observation(), [0.0, np.nan],
                  np.eye(2), problem.process_noise)


def test_lqg_tracker_uses_core_lqg():
    problem = load_scenario('paper_range_squared').validate()
    motion = problem.motion()
    ev = evaluate(problem, problem.initial_guess())
    Wx, Wu = np.eye(2), 0.1 * np.eye(2)
    tracker = LQGTracker(motion, ev.states, ev.controls, Wx, Wu, problem.control_bound)
    A, B, _ = motion.jacobians(ev.states, ev.controls)
    for L, L_ref in zip(tracker.gains, lqr_gains(list(A), list(B), Wx, Wu)):
        assert_same(L, L_ref)
    dx = np.array([0.05, -0.02])
    for t in range(problem.horizon):
        assert_same(tracker.control(t, ev.states[t]), ev.controls[t])
        expected = clip_control(ev.controls[t] - tracker.gains[t] @ dx, problem.control_bound)
        np.testing.assert_allclose(tracker.control(t, ev.states[t] + dx), expected, atol=1e-15)
    far = tracker.control(0, ev.states[0] + np.array([10.0, 10.0]))
    assert np.linalg.norm(far) == pytest.approx(problem.control_bound)
    with pytest.raises(ProblemError, match='control_weight'):
        LQGTracker(motion, ev.states, ev.controls, Wx, np.zeros((2, 2)), 0.8)
    with pytest.raises(ProblemError, match='states'):
        LQGTracker(motion, ev.states[:-1], ev.controls, Wx, Wu, 0.8)


def test_resolve_weight():
    assert_same(resolve_weight([2.0], 3, 'w'), 2.0 * np.eye(3))
    assert_same(resolve_weight([1.0, 2.0], 2, 'w'), np.diag([1.0, 2.0]))
    assert_same(resolve_weight([1.0, 0.5, 0.5, 2.0], 2, 'w'),
                                  [[1.0, 0.5], [0.5, 2.0]])
    with pytest.raises(ProblemError, match='^w = '):
        resolve_weight([1.0, 2.0, 3.0], 2, 'w')


def test_nees_helpers():
    P = np.array([[2.0, 0.3], [0.3, 0.5]])
    e = np.array([0.4, -0.7])
    assert nees(e, np.zeros(2), P) == pytest.approx(float(e @ np.linalg.inv(P) @ e), rel=1e-12)
    lo, hi = mean_nees_band(100, 2, 0.99)
    assert lo == pytest.approx(scipy.stats.chi2.ppf(0.005, 200) / 100)
    assert hi == pytest.approx(scipy.stats.chi2.ppf(0.995, 200) / 100)


def test_nees_is_consistent_over_monte_carlo():
    """Closed loop EKF + LQG, 200 seeded runs: the mean NEES of every step is in the 99 % band.

    The paper's noise levels (Sigma_w = diag(0.3, 0.1) per step) are far outside the EKF's
    linear regime (mean NEES 5-8 instead of 2 for range-squared); with every noise scaled by
    0.01 the linearization error is small and the EKF must be consistent.
    """
    scale, runs = 0.01, 200
    base = load_scenario('paper_range_squared').validate()
    problem = replace(base, initial_covariance=scale * base.initial_covariance,
                      process_noise=scale * base.process_noise,
                      measurement_noise=scale * base.measurement_noise)
    motion, obs = problem.motion(), problem.observation()
    ev = evaluate(problem, problem.initial_guess())
    tracker = LQGTracker(motion, ev.states, ev.controls, np.eye(2), 0.1 * np.eye(2),
                         problem.control_bound)
    rng = np.random.default_rng(1)
    chol0 = np.linalg.cholesky(problem.initial_covariance)
    cholw = np.linalg.cholesky(problem.process_noise)
    K = problem.horizon
    values = np.empty((runs, K + 1))
    for r in range(runs):
        x = problem.start_mean + chol0 @ rng.standard_normal(2)
        ekf = BeliefEKF(motion, obs, problem.start_mean, problem.initial_covariance,
                        problem.process_noise)
        values[r, 0] = ekf.nees(x)
        for t in range(K):
            u = tracker.control(t, ekf.x)
            x = motion.f(x, u, cholw @ rng.standard_normal(2))
            z = obs.h(x) + np.sqrt(np.diag(obs.R(x))) * rng.standard_normal(obs.n_z)
            ekf.step_with(u, z)
            values[r, t + 1] = ekf.nees(x)
    lo, hi = mean_nees_band(runs, motion.n_x, 0.99)
    mean = values.mean(axis=0)
    assert np.all((mean > lo) & (mean < hi)), (mean, lo, hi)
