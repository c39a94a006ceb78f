"""The iterated EKF (Gauss-Newton measurement update, Bell & Cathey 1993) of core/ekf.py.

Through BeliefEKF, ClosedLoop and the Monte Carlo: one iteration is filterpy's EKF update,
a linear model is exact in one iteration, the iterate is the MAP estimate, bad parameters
are refused naming the field.
"""

import numpy as np
import pytest
import scipy.optimize
from filterpy.kalman import ExtendedKalmanFilter

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.filters import (
    DEFAULT_IEKF_MAX_ITERATIONS,
    FilterSpec,
    check_filter,
    iekf_update,
)
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.estimation.regression import quadrature_rule
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo, simulate_run
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario


def _after_predict(p, filt, x_off=(0.3, -0.2), **kw):
    ekf = BeliefEKF(p.motion(), p.observation(), np.asarray(p.start_mean) + x_off,
                    p.initial_covariance, p.process_noise, filter=filt, **kw)
    u = p.initial_guess()[0]
    ekf.predict(u)
    z = p.observation().h(p.motion().f(p.start_mean, u)) + 0.05
    return ekf, z


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_one_iteration_is_filterpys_ekf_update(name):
    p = load_scenario(name).validate()
    a, z = _after_predict(p, "ekf")
    b, _ = _after_predict(p, "iekf", iekf_max_iterations=1)
    ref = ExtendedKalmanFilter(dim_x=p.motion().n_x, dim_z=p.observation().n_z)
    ref.x, ref.P = a.x, a.P
    obs = p.observation()
    ref.update(z, HJacobian=obs.H, Hx=obs.h, R=obs.R(a.x))
    oa, ob = a.update(z), b.update(z)
    assert oa.applied and ob.applied and ob.iterations == 1
    for f in (a, b):  # filterpy, an independent implementation of the EKF update
        np.testing.assert_allclose(f.x, ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.P, 0.5 * (ref.P + ref.P.T), rtol=0, atol=1e-12)


def test_linear_model_is_exact_in_one_iteration():
    rng = np.random.default_rng(0)
    n, m = 3, 2
    Hm = rng.standard_normal((m, n))
    b = rng.standard_normal(m)
    A = rng.standard_normal((n, n))
    Pp = A @ A.T + np.eye(n)
    R = np.diag([0.3, 0.5])
    xp = rng.standard_normal(n)
    z = rng.standard_normal(m)
    # the exact posterior (information form)
    P_exact = np.linalg.inv(np.linalg.inv(Pp) + Hm.T @ np.linalg.solve(R, Hm))
    x_exact = P_exact @ (np.linalg.solve(Pp, xp) + Hm.T @ np.linalg.solve(R, z - b))
    def linearize(X):  # the batched model: h, H and "H defined" of each row
        return X @ Hm.T + b, np.broadcast_to(Hm, (X.shape[0], m, n)), np.ones(len(X), bool)

    args = ((Hm @ xp + b)[None], Hm[None], R[None], linearize, lambda a, c: a - c)
    x1, P1, it1, _, _ = iekf_update(xp[None], Pp[None], z[None], *args, 1, 1e-10)
    np.testing.assert_allclose(x1[0], x_exact, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P1[0], P_exact, rtol=1e-12, atol=1e-12)
    x2, P2, it2, _, _ = iekf_update(xp[None], Pp[None], z[None], *args, 20, 1e-10)
    x1, it1, x2, it2 = x1[0], it1[0], x2[0], it2[0]
    assert it1 == 1 and it2 == 2  # the second iteration only confirms the first
    np.testing.assert_allclose(x2, x1, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_iterate_is_the_map_estimate(name):
    p = load_scenario(name).validate()
    # Gauss-Newton converges linearly on this large-residual problem (range: ~0.5 per step)
    ekf, z = _after_predict(p, "iekf", x_off=(0.5, 0.4), iekf_max_iterations=500,
                            iekf_tolerance=1e-13)
    xp, Pp = ekf.x, ekf.P
    out = ekf.update(z)
    assert out.applied and 1 < out.iterations < 500
    obs = p.observation()
    R = obs.R(xp)

    def cost(x):
        e, r = x - xp, z - obs.h(x)
        return 0.5 * (e @ np.linalg.solve(Pp, e) + r @ np.linalg.solve(R, r))

    def grad(x):
        return np.linalg.solve(Pp, x - xp) - obs.H(x).T @ np.linalg.solve(R, z - obs.h(x))

    g = grad(ekf.x)
    assert np.linalg.norm(g) <= 1e-7 * np.linalg.norm(grad(xp))
    ref = scipy.optimize.minimize(cost, ekf.x, jac=grad, method="BFGS", options={"gtol": 1e-12})
    np.testing.assert_allclose(ekf.x, ref.x, atol=1e-8)
    # EKF differs: one Gauss-Newton step only
    ekf1, _ = _after_predict(p, "ekf", x_off=(0.5, 0.4))
    ekf1.update(z)
    assert np.linalg.norm(grad(ekf1.x)) > 10 * np.linalg.norm(g)


def test_closed_loop_and_monte_carlo_use_the_filter():
    p = load_scenario("paper_range_low_noise").validate()
    ev = evaluate(p, p.initial_guess())
    X, U, P = ev.states, ev.controls, ev.evolution.P_post
    ekf = BeliefEKF(p.motion(), p.observation(), X[0], P[0], p.process_noise, filter="iekf")
    tracker = LQGTracker(p.motion(), X, U, np.eye(2), 0.1 * np.eye(2), p.control_bound)
    assert ClosedLoop(ekf, tracker).filter == FilterSpec("iekf", DEFAULT_IEKF_MAX_ITERATIONS)
    a = monte_carlo(p, X, U, P, MonteCarloSettings(runs=20, seed=1))
    b = monte_carlo(p, X, U, P,
                    MonteCarloSettings(runs=20, seed=1, execution=ExecutionSettings(filter="iekf")))
    c = monte_carlo(p, X, U, P,
                    MonteCarloSettings(runs=20, seed=1,
                                       execution=ExecutionSettings(
                                           filter=check_filter("iekf", 1, None))))
    assert a.filter.name == "ekf" and b.filter.name == "iekf" and c.filter.max_iterations == 1
    assert b.summary()["filter"] == {"name": "iekf", "max_iterations": DEFAULT_IEKF_MAX_ITERATIONS,
                                     "tolerance": b.filter.tolerance, "quadrature": "gh"}
    np.testing.assert_allclose(c.estimates, a.estimates, rtol=0, atol=1e-10)
    assert b.sum_mse_trace < a.sum_mse_trace  # low noise: the EKF's linearization error
    r = simulate_run(p, X, U, P, ExecutionSettings(filter="iekf"), seed=1)
    np.testing.assert_allclose(r.estimates, b.estimates[0], rtol=0, atol=0)


@pytest.mark.parametrize("kw, field", [
    ({"filter": "ukf"}, "filter"),
    ({"filter": "iekf", "iekf_max_iterations": 0}, "iekf_max_iterations"),
    ({"filter": "iekf", "iekf_max_iterations": -3}, "iekf_max_iterations"),
    ({"filter": "iekf", "iekf_max_iterations": 2.5}, "iekf_max_iterations"),
    ({"filter": "iekf", "iekf_max_iterations": True}, "iekf_max_iterations"),
    ({"filter": "ekf", "iekf_max_iterations": 3}, "iekf_max_iterations"),
    ({"filter": "slr", "iekf_max_iterations": 2}, "iekf_max_iterations"),
    ({"filter": "iekf", "iekf_tolerance": float("nan")}, "iekf_tolerance"),
    ({"filter": "iekf", "iekf_tolerance": float("inf")}, "iekf_tolerance"),
    ({"filter": "iekf", "iekf_tolerance": 0.0}, "iekf_tolerance"),
    ({"filter": "iekf", "iekf_tolerance": -1e-9}, "iekf_tolerance"),
    ({"filter": "iekf", "iekf_tolerance": "small"}, "iekf_tolerance"),
])
def test_bad_filter_parameters_are_refused(kw, field):
    p = load_scenario("paper_range").validate()
    ev = evaluate(p, p.initial_guess())
    X, P = ev.states, ev.evolution.P_post
    with pytest.raises(ProblemError, match=f"^{field} = "):
        check_filter(kw.get("filter"), kw.get("iekf_max_iterations"), kw.get("iekf_tolerance"))
    with pytest.raises(ProblemError, match=f"^{field} = "):
        BeliefEKF(p.motion(), p.observation(), X[0], P[0], p.process_noise, **kw)
    with pytest.raises(ProblemError, match=f"^{field} = "):
        ExecutionSettings(filter=FilterSpec(kw["filter"], kw.get("iekf_max_iterations", 1),
                                            kw.get("iekf_tolerance", 1e-10)))


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_slr_filter_is_the_gauss_hermite_kalman_update(name):
    # The plan's filter model: sigma points of the predicted belief, the textbook GHKF
    # update (cross covariance, innovation covariance Cov h + R) over the full state.
    p = load_scenario(name).validate()
    ekf, z = _after_predict(p, "slr", x_off=(0.2, -0.3))
    xp, Pp = ekf.x, ekf.P
    out = ekf.update(z)
    assert out.applied and ekf.filter_spec.name == "slr"
    xi, w = quadrature_rule("gh")
    X = xp + xi @ np.linalg.cholesky(Pp).T
    Y = np.array([p.observation().h(x) for x in X])
    yb = w @ Y
    Pxy = (w[:, None] * (X - xp)).T @ (Y - yb)
    S = (w[:, None] * (Y - yb)).T @ (Y - yb) + p.observation().R(xp)
    K = Pxy @ np.linalg.inv(S)
    np.testing.assert_allclose(ekf.x, xp + K @ (z - yb), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ekf.P, Pp - K @ S @ K.T, rtol=0, atol=1e-12)
