"""The filters and the true system on issue 17's observation rows (range + bearing beacons).

Levels: measurement rows found by (landmark id, kind) and the refusals naming the field; the
EKF update of a bearing across the ``+-pi`` cut against filterpy's EKF with a wrapped residual
(1e-12), on any subset of rows; the n-D quadratures' moments; the SLR update against the Kalman
filter on a linear-Gaussian model that depends on the heading (1e-12) and tending to the EKF on
the unicycle's range + bearing rows as the covariance shrinks; the simulated beacons (drawn once
per run from their own stream: mean and covariance over many runs within chi-square bounds,
zero covariance draws nothing); the simulator's wrapped bearings and kinds, the batch against
the single robot.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats
from filterpy.kalman import ExtendedKalmanFilter

from og_planner.core.estimation.ekf import BeliefBatch, BeliefEKF, MeasurementError
from og_planner.core.estimation.filters import slr_update
from og_planner.core.estimation.regression import (
    node_measurements,
    node_values,
    position_nodes,
    quadrature_rule,
    state_quadrature,
    statistical_regression,
)
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.execution.simulation import RobotBatch, RobotSimulator, beacon_offsets
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.observation_model import wrap_angle
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.planning.plan_result import evaluate


def _rb():
    return load_scenario('diff_drive_range_bearing').validate()


def _ekf(problem, x=None, P=None, **kw) -> BeliefEKF:
    return BeliefEKF(problem.motion(), problem.observation(),
                     problem.start_mean if x is None else x,
                     problem.initial_covariance if P is None else P, problem.process_noise, **kw)


# -- rows by (landmark id, kind) -------------------------------------------------------------
def test_rows_by_id_and_kind():
    ekf = _ekf(_rb())  # rows 0..2 the ranges of ids 0..2, 3..5 their bearings
    assert ekf.rows([2, 0, 1, 0], ['bearing', 'range', 'bearing', 'bearing']).tolist() == [
        5, 0, 4, 3]
    assert ekf.rows([1], ['bearing']).tolist() == [4]  # a bearing-only message (timed mode)
    rows, z = ekf.check_measurement('range_bearing', [0, 0], [1.0, 0.5], [0.1, 0.01],
                                    ['range', 'bearing'])
    assert rows.tolist() == [0, 3] and z.tolist() == [1.0, 0.5]
    single = _ekf(load_scenario('paper_range').validate())
    assert single.rows([1, 0]).tolist() == [1, 0]
    assert single.rows([1, 0], []).tolist() == [1, 0]
    assert single.rows([1, 0], ['range', 'range']).tolist() == [1, 0]


@pytest.mark.parametrize('scenario, ids, kinds, field, words', [
    ('diff_drive_range_bearing', [0, 1], None, 'kinds', 'must name the kind'),
    ('diff_drive_range_bearing', [0, 1], [], 'kinds', 'must name the kind'),
    ('diff_drive_range_bearing', [0, 1], ['range'], 'kinds', '1 kinds for 2'),
    ('diff_drive_range_bearing', [0, 1], ['range', 'range_squared'], 'kinds', 'not measured'),
    ('diff_drive_range_bearing', [0, 1], ['range', 'sonar'], 'kinds', 'not measured'),
    ('diff_drive_range_bearing', [0, 0], ['bearing', 'bearing'], 'landmark_ids', 'duplicate'),
    ('diff_drive_range_bearing', [0, 7], ['range', 'bearing'], 'landmark_ids', 'unknown ids'),
    ('paper_range', [0, 1], ['range', 'bearing'], 'kinds', 'not measured'),
])
def test_bad_kinds_are_refused(scenario, ids, kinds, field, words):
    ekf = _ekf(load_scenario(scenario).validate())
    with pytest.raises(MeasurementError) as info:
        ekf.check_measurement(ekf.observation.kind, ids, [1.0] * len(ids), None, kinds)
    assert str(info.value).startswith(field) and words in str(info.value)


# -- wrapped innovations --------------------------------------------------------------------
class _RowsEKF(ExtendedKalmanFilter):
    pass


@pytest.mark.parametrize('rows', [None, [4, 1, 3], [5]])
def test_bearing_across_the_cut_equals_filterpy(rows):
    """A bearing measured at +pi - e, predicted at -pi + e: innovation 2e, not 2 pi - 2e."""
    problem = _rb().copy(landmarks=[[1.0, -0.8], [2.6, 0.4], [-1.0, 0.0]])
    obs = problem.observation()
    x = np.array([0.0, 0.0005, 0.0])  # beacon 2 right behind, its bearing close to +-pi
    P = np.diag([0.01, 0.02, 0.005])
    h = obs.h(x)
    assert h[5] < -np.pi + 1e-3
    r = np.arange(obs.n_z) if rows is None else np.asarray(rows)
    z = h[r] + 0.002
    z = np.where(obs.angular[r], wrap_angle(z + 0.0), z)
    if 5 in r.tolist():
        z[r.tolist().index(5)] = np.pi - 0.001  # measured across the cut
    ekf = _ekf(problem, x, P)
    out = ekf.update(z, rows)
    kf = _RowsEKF(dim_x=3, dim_z=r.size)
    kf.x, kf.P = x.copy(), P.copy()
    kf.update(z, HJacobian=lambda s: obs.H(s)[r], Hx=lambda s: obs.h(s)[r],
              R=obs.R(x)[np.ix_(r, r)],
              residual=lambda a, b: np.where(obs.angular[r], wrap_angle(a - b), a - b))
    np.testing.assert_allclose(ekf.x, kf.x, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ekf.P, kf.P, rtol=1e-12, atol=1e-15)
    assert np.all(np.abs(out.innovation) < 0.01)  # wrapped, also in the NIS
    S = obs.H(x)[r] @ P @ obs.H(x)[r].T + obs.R(x)[np.ix_(r, r)]
    nu = out.innovation
    assert out.nis == pytest.approx(float(nu @ np.linalg.solve(S, nu)), rel=1e-12)


def test_gate_judges_the_wrapped_innovation():
    problem = _rb().copy(landmarks=[[1.0, -0.8], [2.6, 0.4], [-1.0, 0.0]])
    x = np.array([0.0, 0.0005, 0.0])
    ekf = _ekf(problem, x, np.diag([0.01, 0.02, 0.005]), gate_probability=0.99)
    out = ekf.update([np.pi - 0.001], [5])
    assert out.applied and not out.gated and out.nis < 1.0


# -- quadratures and the SLR ----------------------------------------------------------------
@pytest.mark.parametrize('name', ['gh', 'ut'])
@pytest.mark.parametrize('n', [1, 2, 3])
def test_state_quadrature_moments(name, n):
    xi, w = state_quadrature(name, n)
    assert xi.shape == (w.size, n) and np.all(w >= 0.0)
    np.testing.assert_allclose(w.sum(), 1.0, atol=1e-15)
    np.testing.assert_allclose(w @ xi, np.zeros(n), atol=1e-15)
    np.testing.assert_allclose((w[:, None] * xi).T @ xi, np.eye(n), atol=1e-14)
    if n == 2:
        for a, b in zip(state_quadrature(name, n), quadrature_rule(name)):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ProblemError):
        state_quadrature('simpson', n)


@pytest.mark.parametrize('name', PAPER_SCENARIOS)
def test_node_values_are_node_measurements_without_heading(name):
    obs = load_scenario(name).validate().observation()
    xi, _ = quadrature_rule('gh')
    x = np.array([[0.3, -0.2], [1.0, 0.5]])
    Xs = position_nodes(x, np.repeat(0.1 * np.eye(2)[None], 2, axis=0), xi)
    rows = np.arange(obs.n_z)[::-1]
    np.testing.assert_array_equal(node_values(obs, Xs, x, rows),
                                  node_measurements(obs, Xs, x)[..., rows])


class _LinearObservation:
    """``h(x) = A x + b`` over the full unicycle state (heading column nonzero)."""

    kind = 'linear'
    heading_index = 2

    def __init__(self, A, b):
        self.A, self.b = A, b
        self.n_z = A.shape[0]
        self.angular = np.zeros(self.n_z, dtype=bool)
        self.heading_jacobian = A[:, 2]

    def values(self, X):
        return X @ self.A.T + self.b


@pytest.mark.parametrize('quadrature', ['gh', 'ut'])
def test_slr_on_a_linear_gaussian_model_is_the_kalman_filter(quadrature):
    rng = np.random.default_rng(4)
    A = rng.normal(size=(4, 3))
    b = rng.normal(size=4)
    obs = _LinearObservation(A, b)
    N = 5
    x = rng.normal(size=(N, 3))
    M = rng.normal(size=(N, 3, 3))
    P = M @ np.swapaxes(M, 1, 2) + 0.1 * np.eye(3)
    R = np.repeat(np.diag([0.1, 0.2, 0.05, 0.3])[None], N, axis=0)
    z = rng.normal(size=(N, 4))
    xs, Ps, K, S, ok = slr_update(x, P, z, np.arange(4), obs, R, lambda a, c: a - c,
                                  quadrature)
    assert ok.all()
    for i in range(N):
        Si = A @ P[i] @ A.T + R[i]
        Ki = P[i] @ A.T @ np.linalg.inv(Si)
        np.testing.assert_allclose(xs[i], x[i] + Ki @ (z[i] - A @ x[i] - b), rtol=1e-10,
                                   atol=1e-12)
        np.testing.assert_allclose(Ps[i], P[i] - Ki @ Si @ Ki.T, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(S[i], Si, rtol=1e-10, atol=1e-12)


def test_slr_tends_to_the_ekf_on_range_bearing():
    """Unicycle range + bearing: ``|x_slr - x_ekf| = O(scale^2)``, the heading column used."""
    problem = _rb()
    obs = problem.observation()
    x0 = np.array([0.5, 0.2, 2.9])
    z = obs.h(x0) + 1e-3
    gaps = []
    for scale in (1e-2, 1e-4, 1e-6):
        P0 = np.diag([1.0, 2.0, 1.5]) * scale
        xs = {}
        for f in ('ekf', 'slr'):
            b = BeliefBatch(problem.motion(), obs, x0, P0, problem.process_noise, filter=f)
            assert b.update(z[None]).applied.all()
            xs[f] = (b.x[0], b.P[0])
        gaps.append((np.abs(xs['slr'][0] - xs['ekf'][0]).max(),
                     np.abs(xs['slr'][1] - xs['ekf'][1]).max() / scale))
    for (dx0, dp0), (dx1, dp1) in zip(gaps, gaps[1:]):
        assert dx1 < 1e-3 * dx0 and dp1 < 1e-1 * dp0
    assert gaps[-1][0] < 1e-9
    # the heading's spread enters the bearing rows (h is linear in theta: Hbar's column -1)
    P0 = np.diag([0.01, 0.02, 0.3])
    R = np.diag(obs.R(x0))[None]
    _, _, _, S, ok = slr_update(x0[None], P0[None], z[None], np.arange(6), obs,
                                np.diag(R[0])[None], lambda a, c: obs.residual(a, c))
    H = obs.H(x0)
    assert ok.all() and np.all(S[0].diagonal()[3:] > 0.3)
    np.testing.assert_allclose(S[0].diagonal(), (H @ P0 @ H.T).diagonal() + R[0], rtol=0.1)


@pytest.mark.parametrize('quadrature', ['gh', 'ut'])
def test_slr_over_the_heading_equals_position_nodes_with_the_heading_column(quadrature):
    """Linear in theta (the contract), h regresses over (p, theta) as over p plus dh/dtheta.

    (What the ``lin_aware`` planner does: position nodes, the constant heading column.)
    """
    problem = _rb().copy(landmarks=[[1.0, -0.8], [2.6, 0.4], [-1.0, 0.02]])
    obs = problem.observation()
    rng = np.random.default_rng(7)
    N = 6
    x = np.c_[rng.uniform(-0.3, 0.3, (N, 2)), rng.uniform(-np.pi, np.pi, N)]
    M = rng.normal(size=(N, 3, 3)) * 0.2
    P = M @ np.swapaxes(M, 1, 2) + 0.01 * np.eye(3)
    rows = np.array([3, 0, 5, 4])
    R = np.repeat(np.diag(obs.R(x[0]).diagonal()[rows])[None], N, axis=0)
    z = obs.values(x)[:, rows] + 0.01
    residual = lambda a, c: obs.residual(a, c, rows)  # noqa: E731
    xs, Ps, _, S, ok = slr_update(x, P, z, rows, obs, R, residual, quadrature)
    assert ok.all()
    xi, w = quadrature_rule(quadrature)
    Lc = np.linalg.cholesky(P[:, :2, :2])
    y = node_values(obs, position_nodes(x, Lc, xi), x, rows)
    ybar, Mr, _, Om = statistical_regression(y, xi, w)
    Hb = np.zeros((N, rows.size, 3))
    Hb[..., :2] = Mr @ np.linalg.inv(Lc)
    Hb[..., 2] = obs.heading_jacobian[rows]
    S2 = Hb @ P @ np.swapaxes(Hb, 1, 2) + R + Om
    K = P @ np.swapaxes(Hb, 1, 2) @ np.linalg.inv(S2)
    np.testing.assert_allclose(S, S2, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(xs, x + (K @ residual(z, ybar)[..., None])[..., 0], rtol=1e-11,
                               atol=1e-13)
    I_KH = np.eye(3) - K @ Hb
    np.testing.assert_allclose(Ps, I_KH @ P @ np.swapaxes(I_KH, 1, 2)
                               + K @ (R + Om) @ np.swapaxes(K, 1, 2), rtol=1e-11, atol=1e-13)


# -- the true beacons -----------------------------------------------------------------------
def test_beacon_draws_have_the_beacon_covariance():
    """Over 4000 runs: mean within a chi-square bound of 0, covariance within its bound."""
    problem = _rb().copy(landmark_covariances=[np.diag([0.0025, 0.0025]),
                                               np.diag([0.01, 0.01]), np.zeros((2, 2))])
    obs = problem.validate().observation()
    N = 4000
    D = beacon_offsets(obs, range(N))
    assert D.shape == (N, 3, 2)
    np.testing.assert_array_equal(D[:, 2], 0.0)  # a zero covariance: the mapped beacon
    for k in range(2):
        S = obs.landmark_covariances[k]
        m = D[:, k].mean(axis=0)
        assert N * m @ np.linalg.solve(S, m) < scipy.stats.chi2.ppf(0.999, 2)
        # (N - 1) tr(S^-1 C) ~ chi2 with 2 (N - 1) dof for an isotropic S
        C = np.cov(D[:, k].T)
        stat = (N - 1) * np.trace(np.linalg.solve(S, C))
        lo, hi = scipy.stats.chi2.ppf([0.0005, 0.9995], 2 * (N - 1))
        assert lo < stat < hi
    # its own stream: the run's draws are those without beacon covariances
    np.testing.assert_array_equal(beacon_offsets(obs, [5, 3])[1], D[3])


def test_zero_beacon_covariance_draws_nothing():
    problem = _rb()
    zero = problem.copy(landmark_covariances=np.zeros((3, 2, 2))).validate()
    none = problem.copy(landmark_covariances=None).validate()
    assert zero.observation().landmark_covariances is None
    U = problem.initial_guess()
    a, b = RobotBatch(zero, [1, 2], 5), RobotBatch(none, [1, 2], 5)
    assert a.offsets is None
    for t in range(5):
        for p, q in zip(a.step(U[t][None].repeat(2, 0)), b.step(U[t][None].repeat(2, 0))):
            np.testing.assert_array_equal(p, q)


def test_uncertain_beacons_move_the_measurements_not_the_other_draws():
    problem = _rb()
    known = problem.copy(landmark_covariances=None).validate()
    seeds = [0, 1, 2]
    a, b = RobotBatch(problem, seeds, 3), RobotBatch(known, seeds, 3)
    np.testing.assert_array_equal(a.state, b.state)  # x_0 unchanged
    U = problem.initial_guess()[:1].repeat(3, 0)
    xa, za, va, _ = a.step(U)
    xb, zb, vb, _ = b.step(U)
    np.testing.assert_array_equal(xa, xb)  # w_t unchanged
    np.testing.assert_allclose(va, vb, rtol=1e-12)  # the sensor's own variances
    assert np.abs(za - zb).max() > 1e-3  # measured at the drawn beacons
    sim = RobotSimulator(problem, seed=2)
    true = problem.landmarks + a.offsets[2]
    np.testing.assert_allclose(sim.true_landmarks, true, rtol=1e-15)
    m = sim.step(problem.initial_guess()[0]).measurement
    np.testing.assert_allclose(m.values, za[2], rtol=1e-12, atol=1e-14)
    d = xa[2, :2] - true
    np.testing.assert_allclose(m.values[:3], np.hypot(d[:, 0], d[:, 1]), atol=5 * 0.1)
    sim.reset(seed=-1)  # keeps the run's beacons
    np.testing.assert_array_equal(sim.true_landmarks, true)
    sim.reset(seed=3)  # a new run: new beacons
    assert np.abs(sim.true_landmarks - true).max() > 1e-4


def test_simulated_bearings_are_wrapped_and_named():
    problem = _rb().copy(landmarks=[[1.0, -0.8], [2.6, 0.4], [-1.0, 0.0]],
                         landmark_covariances=None).validate()
    seeds = list(range(200))
    robots = RobotBatch(problem, seeds, 1)
    _, z, _, measured = robots.step(np.zeros((len(seeds), 2)))
    assert measured.all()
    b = z[:, 3:]
    assert np.all((b >= -np.pi) & (b < np.pi))
    assert (b[:, 2] > 3.0).any() and (b[:, 2] < -3.0).any()  # both sides of the cut
    sim = RobotSimulator(problem, seed=0)
    m = sim.step([0.0, 0.0]).measurement
    assert m.kinds.tolist() == ['range'] * 3 + ['bearing'] * 3
    assert m.landmark_ids.tolist() == [0, 1, 2, 0, 1, 2]
    ev = evaluate(problem, problem.initial_guess())
    ekf = _ekf(problem, ev.states[0], ev.planned_P[0])
    tracker = LQGTracker(problem.motion(), ev.states, ev.controls, np.eye(3), 0.1 * np.eye(2),
                         problem.control_bound)
    loop = ClosedLoop(ekf, tracker)
    u = loop.control(0)
    assert loop.update_from(u, sim.step(u).measurement).applied  # by (id, kind)
