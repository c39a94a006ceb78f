"""The linearization-aware objective (core/lin_aware.py).

Exact gradients, the statistical linearization against closed forms, the closed-loop
spread recursion against the joint
linear-Gaussian covariance, the limit of vanishing noise (-> T-LQG), and bad input.
"""

import numpy as np
import pytest

from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.lin_aware import CONSTRUCTIONS, LinAwareModel, check_construction
from og_planner.core.estimation.regression import QUADRATURES, quadrature_rule
from og_planner.core.planning.objectives import check_objective


def _scaled(p, k):
    """Return the problem with every covariance (prior, process, measurement) times ``k``."""
    return p.copy(initial_covariance=(k * np.asarray(p.initial_covariance)).tolist(),
                  process_noise=(k * np.asarray(p.process_noise)).tolist(),
                  measurement_noise=k * p.measurement_noise).validate()


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
@pytest.mark.parametrize("construction", CONSTRUCTIONS)
@pytest.mark.parametrize("quadrature", QUADRATURES)
def test_gradient_matches_finite_differences(name, construction, quadrature):
    p = load_scenario(name).validate()
    f = PlanFunctions(p, "lin_aware", construction=construction, quadrature=quadrature)
    rng = np.random.default_rng(3)
    z = p.initial_guess().reshape(-1) + 0.02 * rng.standard_normal(f.n_vars)
    g = f.grad(z)
    h = 1e-6
    num = np.array([(f.fun(z + h * e) - f.fun(z - h * e)) / (2 * h) for e in np.eye(f.n_vars)])
    assert np.linalg.norm(g - num) <= 1e-6 * np.linalg.norm(num)


@pytest.mark.parametrize("name", QUADRATURES)
def test_quadrature_moments(name):
    xi, w = quadrature_rule(name)
    assert np.all(w > 0) and np.isclose(w.sum(), 1.0)
    np.testing.assert_allclose(w @ xi, 0.0, atol=1e-15)
    np.testing.assert_allclose((w[:, None] * xi).T @ xi, np.eye(2), atol=1e-14)


def test_slr_of_range_squared_is_the_closed_form():
    # h_i = |p - l_i|^2 / 2 with p ~ N(m, S): regression slope (m - l_i)^T, residual
    # (d^T d - tr S) / 2 shared by all landmarks, variance tr(S^2) / 2 (GH is exact here).
    p = load_scenario("paper_range_squared").validate()
    la = LinAwareModel(p, "slr", "gh")
    X = p.motion().rollout(p.start_mean, p.initial_guess())
    la.forward(X)
    obs = p.observation()
    for t in range(1, p.horizon + 1):
        S = la.Sigma[t][:2, :2]
        H = X[t, :2] - obs.landmarks
        L = H.shape[0]
        Re = p.measurement_noise * np.eye(L) + 0.5 * np.trace(S @ S) * np.ones((L, L))
        np.testing.assert_allclose(la.J[t], H.T @ np.linalg.solve(Re, H), rtol=1e-12)


def test_spread_recursion_is_the_joint_closed_loop_covariance():
    # Joint covariance of (e, d) = (x - x_hat, x_hat - x^p) of the linear closed loop with
    # the regression H_bar and the effective noise R + Omega: e and d stay uncorrelated and
    # Cov d^+ = F D F^T + K S K^T, which eq. LA-7 writes as D^- + P^- - P^+.
    p = load_scenario("paper_range").validate()
    la = LinAwareModel(p)
    X = p.motion().rollout(p.start_mean, p.initial_guess())
    la.forward(X)
    n = 2
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = la.P0
    for t in range(1, p.horizon + 1):
        F = la.F[t - 1]
        A = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), F]])
        C = A @ C @ A.T
        C[:n, :n] += la.Qw
        np.testing.assert_allclose(C[:n, :n] + C[n:, n:], la.Sigma[t], rtol=1e-10)
        Hb, Re = la._tapes[t]["N"], la._tapes[t]["Re"]
        Pm = C[:n, :n]
        S = Hb @ Pm @ Hb.T + Re
        K = Pm @ Hb.T @ np.linalg.inv(S)
        # e^+ = (I - K Hb) e^- - K v,  d^+ = d^- + K Hb e^- + K v,  v ~ N(0, Re)
        T = np.block([[np.eye(n) - K @ Hb, np.zeros((n, n))], [K @ Hb, np.eye(n)]])
        Kv = np.vstack([-K, K])
        C = T @ C @ T.T + Kv @ Re @ Kv.T
        np.testing.assert_allclose(C[:n, :n], la.P_post[t], rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(C[n:, n:], la.D_post[t], rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(C[:n, n:], 0.0, atol=1e-12)


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_objective_tends_to_tlqg_as_the_noise_vanishes(name):
    p = load_scenario(name)
    gaps = []
    for k in (1e-2, 1e-3, 1e-4):
        q = _scaled(p, k)
        z = q.initial_guess().reshape(-1)
        t = PlanFunctions(q, "tlqg").fun(z)
        gaps.append(PlanFunctions(q, "lin_aware").fun(z) / t - 1.0)
    assert gaps[0] > gaps[1] > gaps[2] > 0  # the spread only removes information
    assert gaps[2] < 1e-3


def test_optimum_tends_to_the_tlqg_optimum_range_squared():
    # range-squared: Omega = tr(S^2)/2 with S ~ k, R ~ k, so the gap is linear in k.
    p = load_scenario("paper_range_squared")
    q = _scaled(p, 1e-2)
    a, b = plan(q, PlanSettings("tlqg")), plan(q, PlanSettings("lin_aware"))
    assert a.success and b.success, (a.message, b.message)
    assert abs(b.sum_trace / a.sum_trace - 1.0) < 1e-3  # T-LQG's objective at both optima
    assert abs(b.objective_value / a.objective_value - 1.0) < 3e-3
    q = _scaled(p, 1e-3)
    a, b = plan(q, PlanSettings("tlqg")), plan(q, PlanSettings("lin_aware"))
    assert a.success and b.success
    rel = np.abs(b.controls - a.controls).max() / np.abs(a.controls).max()
    assert rel < 1e-3


def test_plan_result_carries_the_promise():
    p = load_scenario("paper_range_squared")
    r = plan(p, PlanSettings("lin_aware"))
    assert r.success, r.message
    assert r.construction == "slr" and r.quadrature == "gh"
    assert r.planned_P.shape == (p.horizon + 1, 2, 2)
    np.testing.assert_allclose(r.planned_sum_trace,
                               np.trace(r.planned_P[1:], axis1=1, axis2=2).sum())
    assert r.planned_sum_trace == pytest.approx(r.objective_value)
    assert r.planned_sum_trace > r.sum_trace  # the nominal linearization promises more
    d = r.to_dict()
    assert d["planned_sum_trace"] == pytest.approx(r.planned_sum_trace)
    t = plan(p, PlanSettings("tlqg"))
    assert "planned_sum_trace" not in t.to_dict()  # the other objectives' output unchanged
    assert t.planned_P is t.evolution.P_post


def test_interior_point_with_the_quasi_newton_hessian():
    p = load_scenario("paper_range_squared")
    a = plan(p, PlanSettings("lin_aware"))
    b = plan(p, PlanSettings("lin_aware", method="slsqp"))
    assert "interior point" in a.message and a.success and b.success
    assert a.objective_value == pytest.approx(b.objective_value, rel=1e-6)


def test_bad_input():
    p = load_scenario("paper_range_squared")
    assert check_objective("lin_aware") == ("lin_aware", None)
    with pytest.raises(ProblemError, match="^construction = 'ukf'"):
        plan(p, PlanSettings("lin_aware", construction="ukf"))
    with pytest.raises(ProblemError, match="^quadrature = 'mc'"):
        check_construction("slr", "mc")
    with pytest.raises(ProblemError, match="^objective = 'lin-aware'"):
        plan(p, PlanSettings("lin-aware"))
    u = load_scenario("paper_range").copy(
        motion_model="unicycle", start_mean=[-1.5, -0.5, 1.4],
        initial_covariance=np.diag([0.25, 0.25, 0.01]).tolist(),
        process_noise=np.diag([0.1, 1.0, 0.01]).tolist(), initial_controls=None)
    with pytest.raises(ProblemError, match="^objective = 'lin_aware'.*identity dynamics"):
        plan(u, PlanSettings("lin_aware"))
