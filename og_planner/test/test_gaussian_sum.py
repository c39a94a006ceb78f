"""The multi-modal filters (issue 22): the Gaussian-sum filter and the particle filter.

Closed forms: on a linear model the Gaussian sum is the bank of Kalman filters with the
closed-form mixture weights (filterpy's KalmanFilter, to 1e-12), one component without splits
is the EKF; a prior centred on the landmark line keeps the two mirror modes at equal weight;
the particle filter approaches the Kalman filter; every run is deterministic per seed.
"""

import numpy as np
import pytest
import scipy.optimize
import scipy.stats
from filterpy.kalman import KalmanFilter

from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.ekf import APPLIED, BeliefBatch
from og_planner.core.estimation.filters import FilterSpec, check_filter
from og_planner.core.estimation.gaussian_sum import (
    SPLIT_MEANS,
    SPLIT_STD,
    SPLIT_WEIGHTS,
    GaussianSumBatch,
    ambiguous_modes,
    mixture_moments,
    mode_weights,
)
from og_planner.core.estimation.particle import ParticleBatch, systematic_resample
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import SingleIntegrator
from og_planner.core.models.observation_model import make_observation_model
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.plan_result import evaluate


class LinearObservation:
    """``z = H x + nu``, ``nu ~ N(0, diag(r))``: the filters' observation protocol, linear."""

    kind = "linear"
    has_noise_gradient = False

    def __init__(self, H, r):
        self.Hm = np.asarray(H, dtype=float)
        self.r = np.asarray(r, dtype=float)
        self.n_z = self.Hm.shape[0]

    def values(self, X):
        return np.asarray(X) @ self.Hm.T

    def linearize(self, X):
        X = np.asarray(X, dtype=float)
        N = X.shape[0]
        return (self.values(X), np.broadcast_to(self.Hm, (N,) + self.Hm.shape).copy(),
                np.broadcast_to(self.r, (N, self.n_z)).copy(), np.ones(N, dtype=bool))

    def residual(self, z, h, rows=None):
        return np.asarray(z, dtype=float) - np.asarray(h, dtype=float)

    def R(self, x):
        return np.diag(self.r)


H_LIN = [[1.0, 0.5], [0.0, 1.0]]
R_LIN = [0.2, 0.3]
Q_LIN = np.diag([0.05, 0.02])


def _kalman(m, P, us, zs):
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.x, kf.P, kf.F, kf.Q = np.array(m, float), np.array(P, float), np.eye(2), Q_LIN
    kf.H, kf.R = np.array(H_LIN), np.diag(R_LIN)
    B = np.eye(2)
    loglik = 0.0
    for u, z in zip(us, zs):
        kf.predict(u=u, B=B)
        S = kf.H @ kf.P @ kf.H.T + kf.R
        loglik += scipy.stats.multivariate_normal(kf.H @ kf.x, S).logpdf(z)
        kf.update(z)
    return kf.x, kf.P, loglik


def test_split_is_the_moment_preserving_l2_nearest_three_component_split():
    w, mu, s = SPLIT_WEIGHTS, SPLIT_MEANS, SPLIT_STD
    assert np.isclose(w.sum(), 1.0, atol=1e-14) and np.isclose(w @ mu, 0.0, atol=1e-14)
    assert np.isclose(w @ (s * s + mu * mu), 1.0, atol=1e-14)

    def g(a, v):
        return np.exp(-0.5 * a * a / v) / np.sqrt(2 * np.pi * v)

    def l2(ws):
        m = np.sqrt((1 - s * s) / (2 * ws)) * np.array([-1.0, 0.0, 1.0])
        ww = np.array([ws, 1 - 2 * ws, ws])
        return (sum(ww[i] * ww[j] * g(m[i] - m[j], 2 * s * s) for i in range(3) for j in range(3))
                - 2 * sum(ww[i] * g(m[i], s * s + 1) for i in range(3)) + g(0.0, 2.0))

    best = scipy.optimize.minimize_scalar(l2, bounds=(0.01, 0.4999), method="bounded",
                                          options={"xatol": 1e-12})
    assert abs(best.x - w[0]) < 1e-6


def test_linear_model_gsf_is_the_kalman_filter_bank_with_closed_form_weights():
    motion, obs = SingleIntegrator(2), LinearObservation(H_LIN, R_LIN)
    w0 = np.array([0.3, 0.7])
    m0 = np.array([[0.0, 0.0], [1.5, -1.0]])
    P0 = np.array([[[0.5, 0.1], [0.1, 0.4]], [[0.2, 0.0], [0.0, 0.3]]])
    rng = np.random.default_rng(3)
    us, zs = rng.normal(size=(4, 2)), rng.normal(size=(4, 2))
    g = GaussianSumBatch(motion, obs, m0, P0, Q_LIN, weights=w0, runs=1,
                         filter=check_filter("gsf", prune_weight=0.0))
    for u, z in zip(us, zs):
        g.predict(u[None])
        out = g.update(z[None])
        assert out.status[0] == APPLIED
    ref = [_kalman(m0[c], P0[c], us, zs) for c in range(2)]
    lw = np.log(w0) + np.array([r[2] for r in ref])
    w = np.exp(lw - lw.max())
    w /= w.sum()
    assert g.component_counts[0] == 2  # linear: no linearization error, no split
    wg, mg, Pg = g.weights[0, :2], g.means[0, :2], g.covariances[0, :2]
    np.testing.assert_allclose(wg, w, rtol=1e-9, atol=1e-15)
    for c in range(2):
        np.testing.assert_allclose(mg[c], ref[c][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(Pg[c], ref[c][1], rtol=0, atol=1e-12)
    x, P = mixture_moments(g.weights, g.means, g.covariances)
    np.testing.assert_allclose(g.x, x, atol=1e-15)
    np.testing.assert_allclose(g.P, P, atol=1e-15)
    # one component: the Kalman filter itself
    one = GaussianSumBatch(motion, obs, m0[0], P0[0], Q_LIN)
    for u, z in zip(us, zs):
        one.predict(u[None])
        one.update(z[None])
    np.testing.assert_allclose(one.x[0], ref[0][0], atol=1e-12)
    np.testing.assert_allclose(one.P[0], ref[0][1], atol=1e-12)


def test_one_component_without_splits_is_the_ekf():
    p = load_scenario("paper_range").validate()
    motion, obs = p.motion(), p.observation()
    N = 5
    spec = check_filter("gsf", split_threshold=float("inf"))
    g = make_belief(motion, obs, p.start_mean, p.initial_covariance, p.process_noise, 0.99,
                    spec, runs=N)
    e = BeliefBatch(motion, obs, p.start_mean, p.initial_covariance, p.process_noise, 0.99,
                    runs=N)
    rng = np.random.default_rng(0)
    for u in p.initial_guess():
        U = np.tile(u, (N, 1)) + 0.1 * rng.normal(size=(N, 2))
        g.predict(U)
        e.predict(U)
        Z = obs.values(e.x + 0.3 * rng.normal(size=(N, 2)))
        og, oe = g.update(Z), e.update(Z)
        np.testing.assert_array_equal(og.status, oe.status)
        np.testing.assert_allclose(og.nis, oe.nis, rtol=1e-12)
        np.testing.assert_allclose(g.x, e.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g.P, e.P, rtol=0, atol=1e-12)
        assert not og.ambiguous.any()


def _mirror_problem():
    motion = SingleIntegrator(2)
    obs = make_observation_model("range", [[-1.0, 0.0], [1.0, 0.0]], 0.01)
    return motion, obs, np.diag([1e-4, 1e-4])


def test_prior_on_the_landmark_line_keeps_both_mirror_modes_at_equal_weight():
    motion, obs, Q = _mirror_problem()
    g = GaussianSumBatch(motion, obs, [0.0, 0.0], np.diag([0.02, 0.3]), Q)
    z = obs.values(np.array([[0.1, 0.6]]))
    for _ in range(4):
        g.predict(np.zeros((1, 2)))
        out = g.update(z)
        assert out.status[0] == APPLIED
    w, m, P = g.components(0)
    assert w.size >= 2  # the straddling prior split (its centre decays and is pruned)
    up, down = w[m[:, 1] > 1e-9].sum(), w[m[:, 1] < -1e-9].sum()
    assert up > 0.4 and abs(up - down) < 1e-9
    assert abs(g.x[0, 1]) < 1e-9  # the mixture mean sits on the line
    assert out.ambiguous[0] and ambiguous_modes(g.weights, g.means, g.covariances)[0]
    modes = mode_weights(g.weights, g.means, g.covariances)[0]
    assert abs(modes[0] - modes[1]) < 1e-9
    # both modes near the mirror points (0.1, +-0.6)
    for sign in (1.0, -1.0):
        k = np.argmax(np.where(sign * m[:, 1] > 0, w, -1.0))
        assert np.linalg.norm(m[k] - [0.1, sign * 0.6]) < 0.1


def test_two_mirror_components_keep_equal_weights():
    motion, obs, Q = _mirror_problem()
    m0 = np.array([[0.2, 0.5], [0.2, -0.5]])
    P0 = np.array([np.diag([0.01, 0.01])] * 2)
    g = GaussianSumBatch(motion, obs, m0, P0, Q, weights=[0.5, 0.5],
                         filter=check_filter("gsf", split_threshold=float("inf")))
    rng = np.random.default_rng(1)
    for _ in range(5):
        g.predict(np.array([[0.05, 0.0]]))
        g.update(obs.values(np.array([[0.25, 0.45]])) + 0.05 * rng.normal(size=(1, 2)))
    np.testing.assert_allclose(g.weights[0, :2], [0.5, 0.5], atol=1e-9)
    np.testing.assert_allclose(g.means[0, 0, 1], -g.means[0, 1, 1], atol=1e-9)


def test_particle_filter_approaches_the_kalman_filter_on_a_linear_model():
    motion, obs = SingleIntegrator(2), LinearObservation(H_LIN, R_LIN)
    m0, P0 = np.array([0.5, -0.2]), np.array([[0.5, 0.1], [0.1, 0.4]])
    rng = np.random.default_rng(4)
    us, x_true, zs = rng.normal(size=(3, 2)), rng.multivariate_normal(m0, P0), []
    for u in us:  # measurements of a simulated truth (a fair test: no outliers)
        x_true = x_true + u + rng.multivariate_normal(np.zeros(2), Q_LIN)
        zs.append(np.array(H_LIN) @ x_true + rng.normal(size=2) * np.sqrt(R_LIN))
    M = 40000
    pf = ParticleBatch(motion, obs, m0, P0, Q_LIN, filter=check_filter("pf", particles=M),
                       seeds=[11])
    for u, z in zip(us, zs):
        pf.predict(u[None])
        out = pf.update(z[None])
        assert out.status[0] == APPLIED and pf.ess[-1][0] > M / 10
    x, P, _ = _kalman(m0, P0, us, zs)
    sd = np.sqrt(np.diag(P))
    assert np.all(np.abs(pf.x[0] - x) < 5 * sd / np.sqrt(M / 10))
    np.testing.assert_allclose(pf.P[0], P, atol=0.05 * np.abs(P).max())


def test_systematic_resampling_keeps_the_weights_in_expectation():
    w = np.array([[0.1, 0.6, 0.3, 0.0]])
    idx = systematic_resample(w, np.array([0.5]))
    np.testing.assert_array_equal(np.bincount(idx[0], minlength=4), [0, 3, 1, 0])


def _plan(name="paper_range"):
    p = load_scenario(name).validate()
    ev = evaluate(p, p.initial_guess())
    return p, ev.states, ev.controls, ev.evolution.P_post


def test_monte_carlo_runs_with_gsf_and_pf_and_counts_ambiguous_steps():
    p, X, U, P = _plan()
    res = {}
    for f in ("ekf", check_filter("gsf"), check_filter("pf", particles=300)):
        mc = monte_carlo(p, X, U, P, MonteCarloSettings(
            runs=40, bootstrap=10, workers=1, execution=ExecutionSettings(filter=f)))
        name = mc.filter.name
        res[name] = mc
        assert np.isfinite(mc.sum_mse_trace) and mc.used_runs == 40
        assert mc.ambiguous_steps == sum(v.ambiguous_steps for v in mc.verdicts)
        assert mc.summary()["filter"]["name"] == name
    assert res["ekf"].ambiguous_steps == 0
    assert res["gsf"].ambiguous_steps > 0  # the mirror ambiguity of the range scenario
    assert res["gsf"].summary()["filter"]["max_components"] == 8
    assert res["pf"].summary()["filter"]["particles"] == 300


def test_runs_are_deterministic_per_seed_whatever_the_chunk():
    p, X, U, P = _plan()
    for f in (check_filter("gsf"), check_filter("pf", particles=100)):
        a = monte_carlo(p, X, U, P, MonteCarloSettings(
            runs=4, seed=3, bootstrap=10, workers=1, chunk=4, execution=ExecutionSettings(
                filter=f)))
        b = monte_carlo(p, X, U, P, MonteCarloSettings(
            runs=4, seed=3, bootstrap=10, workers=1, chunk=1, execution=ExecutionSettings(
                filter=f)))
        np.testing.assert_allclose(a.estimates, b.estimates, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.covariances, b.covariances, rtol=0, atol=1e-12)


def test_filter_choice_is_checked_naming_the_field():
    assert check_filter("gsf") == FilterSpec("gsf")
    assert check_filter(check_filter("pf", particles=50)).particles == 50
    assert check_filter("ekf").to_dict() == FilterSpec().to_dict()
    for kw, field in (({"max_components": 0}, "max_components"),
                      ({"split_threshold": 0.0}, "split_threshold"),
                      ({"prune_weight": 1.0}, "prune_weight")):
        with pytest.raises(ProblemError, match=field):
            check_filter("gsf", **kw)
    with pytest.raises(ProblemError, match="particles"):
        check_filter("pf", particles=1)
    with pytest.raises(ProblemError, match="particles"):
        check_filter("gsf", particles=10)
    p = load_scenario("paper_range")
    with pytest.raises(ProblemError, match="make_belief"):
        BeliefBatch(p.motion(), p.observation(), p.start_mean, p.initial_covariance,
                    p.process_noise, filter="gsf")


def test_report_runs_plans_with_gsf_and_counts_ambiguous_steps_per_plan(capsys):
    from og_planner.report.cli import main_all
    from og_planner.report.markdown import ambiguity_lines
    from og_planner.report.records import PlanRecord, RunRecord, count_cells, run_monte_carlo
    from og_planner.report.summary import promise_rows

    p, X, U, P = _plan()
    one = PlanRecord(label="initial", objective="initial", measure="", status="evaluated",
                     iterations=0, solve_time=0.0, states=X, controls=U, covariances=P)
    record = RunRecord(scenario="paper_range", problem=p, plans=[one],
                       seeds={"execution": None, "monte_carlo": 0}, monte_carlo_runs=30,
                       filters=("ekf", "gsf"))
    assert count_cells(record) == 2
    run_monte_carlo(record, False)
    rows = {r["filter"]: r for r in promise_rows(record)}
    assert rows["ekf"]["ambiguous_steps"] == 0
    assert rows["gsf"]["ambiguous_steps"] == one.executions["gsf"].ambiguous_steps > 0
    assert 0 < rows["gsf"]["ambiguous_runs"] <= 30
    lines = ambiguity_lines(list(rows.values()))
    assert any("| GSF |" in line for line in lines) and not any("| EKF |" in line
                                                                for line in lines)
    with pytest.raises(SystemExit) as exc:
        main_all(["--filters", "ekf,kalman", "--runs", "1"])
    assert exc.value.code == 2 and "--filters" in capsys.readouterr().err


def test_particle_filter_chunks_give_the_whole_batch_bit_for_bit(monkeypatch):
    from og_planner.core.estimation import particle

    w = np.random.default_rng(2).random((5, 7))
    w /= w.sum(axis=1, keepdims=True)
    u = np.random.default_rng(3).random(5)
    whole = systematic_resample(w, u)
    pieces = np.vstack([systematic_resample(w[:2], u[:2]),
                        systematic_resample(w[2:], u[2:], first=2)])
    np.testing.assert_array_equal(whole, pieces)
    p = load_scenario("paper_range").validate()
    runs = []
    for block in (1 << 15, 64):  # 4 runs of 50 particles per chunk, or one chunk
        monkeypatch.setattr(particle, "_BLOCK", block)
        pf = make_belief(p.motion(), p.observation(), p.start_mean, p.initial_covariance,
                         p.process_noise, None, check_filter("pf", particles=50), runs=9,
                         seeds=np.arange(9))
        for u_t in p.initial_guess()[:3]:
            pf.predict(np.tile(u_t, (9, 1)))
            pf.update(p.observation().values(pf.x + 0.2))
        runs.append(pf)
    a, b = runs
    assert np.any(np.concatenate(a.resampled))
    np.testing.assert_array_equal(a.particles, b.particles)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.P, b.P)


def test_particle_cloud_ambiguity_closed_forms():
    from og_planner.core.estimation.particle import cloud_ambiguous

    rng = np.random.default_rng(7)
    M = 20000

    def moments(X, w):
        x = w @ X
        D = X - x
        return x[None], ((D * w[:, None]).T @ D)[None]

    # one Gaussian (elongated, correlated): its halves are 1.87 apart, not two modes
    X = rng.multivariate_normal([1.0, -2.0], [[4.0, 1.5], [1.5, 1.0]], size=M)
    w = np.full(M, 1.0 / M)
    assert not cloud_ambiguous(X[None], w[None], *moments(X, w))[0]
    # two Gaussians 6 sigma apart: two modes when the lighter weighs >= 0.05
    for light, expect in ((0.3, True), (0.06, True), (0.03, False)):
        k = int(light * M)
        X = np.vstack([rng.normal([0.0, 3.0], 0.5, size=(k, 2)),
                       rng.normal([0.0, -3.0], 0.5, size=(M - k, 2))])
        assert cloud_ambiguous(X[None], w[None], *moments(X, w))[0] == expect


def test_particle_filter_keeps_both_mirror_modes_and_calls_them_ambiguous():
    motion, obs, Q = _mirror_problem()
    pf = ParticleBatch(motion, obs, [0.0, 0.0], np.diag([0.02, 0.3]), Q,
                       filter=check_filter("pf", particles=4000), seeds=[3])
    z = obs.values(np.array([[0.1, 0.6]]))
    for _ in range(3):
        pf.predict(np.zeros((1, 2)))
        out = pf.update(z)
    w, X = pf.weights[0], pf.particles[0]
    up = w[X[:, 1] > 0].sum()
    assert 0.35 < up < 0.65 and out.ambiguous[0]
    # a unimodal belief: the prior away from the landmark line
    one = ParticleBatch(motion, obs, [0.1, 0.6], np.diag([0.01, 0.01]), Q,
                        filter=check_filter("pf", particles=4000), seeds=[3])
    one.predict(np.zeros((1, 2)))
    assert not one.update(z).ambiguous[0]
