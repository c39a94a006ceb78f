"""The linearization-aware objective (core/lin_aware.py).

Exact gradients (single integrator and unicycle, every observation model, beacon
covariances), the statistical linearization against closed forms and against a full-state
quadrature (the heading), the closed-loop spread recursion against the joint
linear-Gaussian covariance, the limit of vanishing noise (-> T-LQG), and bad input.
"""

import numpy as np
import pytest

from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.lin_aware import CONSTRUCTIONS, LinAwareModel, check_construction
from og_planner.core.estimation.regression import QUADRATURES, quadrature_rule
from og_planner.core.planning.objectives import check_objective
from og_planner.core.planning.feedback import lqr_gains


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


def _unicycle(kind="range", coeff=0.0, beacon=0.0, weight=0.0):
    """Return a small unicycle problem (K = 7): ``kind`` rows, ``c``, beacon covariances."""
    d = load_scenario("paper_range_squared").to_dict()
    d.update(observation_model=kind, distance_coeff=coeff, initial_controls=None,
             motion_model="unicycle", motion_params={"dt": 0.8}, start_mean=[-1.5, -0.5, 0.4],
             initial_covariance=np.diag([0.025, 0.025, 0.01]).tolist(),
             process_noise=[[0.3, 0.01, 0.0], [0.01, 0.1, 0.0], [0.0, 0.0, 0.05]])
    if kind == "range_bearing":
        d["bearing_noise"] = 0.02
    if beacon:
        d["landmark_covariances"] = [(beacon * np.eye(2)).tolist()] * len(d["landmarks"])
    d["control_weight"] = (weight * np.array([[1.0, 0.2], [0.2, 0.5]])).tolist()
    return PlanningProblem.from_dict(d).validate()


def _fd_check(f, z, rel=1e-6):
    g = f.grad(z).copy()
    h = 1e-6
    num = np.array([(f.fun(z + h * e) - f.fun(z - h * e)) / (2 * h) for e in np.eye(f.n_vars)])
    assert np.linalg.norm(g - num) <= rel * np.linalg.norm(num)


@pytest.mark.parametrize("kind", ["range", "range_squared", "bearing", "range_bearing"])
@pytest.mark.parametrize("construction", CONSTRUCTIONS)
@pytest.mark.parametrize("quadrature", QUADRATURES)
@pytest.mark.parametrize("noise", ["constant", "state_dependent"])
def test_unicycle_gradient_matches_finite_differences(kind, construction, quadrature, noise):
    # F_t = A_t - B_t L_t depends on the plan: the adjoint runs through A_t, B_t, G_t and the
    # LQR recursion; bearings are relative to the heading; R through c r^2 and the beacons.
    coeff, beacon = (0.05, 0.01) if noise == "state_dependent" else (0.0, 0.0)
    p = _unicycle(kind, coeff, beacon, weight=0.3)
    f = PlanFunctions(p, "lin_aware", construction=construction, quadrature=quadrature)
    assert f.lin_aware.has_dR == (noise == "state_dependent")
    rng = np.random.default_rng(5)
    _fd_check(f, (p.initial_guess() + 0.1 * rng.normal(size=(p.horizon, 2))).ravel())


def _full_state_rule(name, n):
    """Return the n-D product Gauss-Hermite rule or the unscented transform, kappa = 3 - n."""
    if name == "gh":
        g = np.array(np.meshgrid(*[[-np.sqrt(3.0), 0.0, np.sqrt(3.0)]] * n, indexing="ij"))
        w = np.array(np.meshgrid(*[[1 / 6, 2 / 3, 1 / 6]] * n, indexing="ij"))
        return g.reshape(n, -1).T, w.reshape(n, -1).prod(axis=0)
    kappa = 3.0 - n
    xi = np.vstack([np.zeros(n), np.sqrt(n + kappa) * np.eye(n),
                    -np.sqrt(n + kappa) * np.eye(n)])
    return xi, np.r_[kappa / (n + kappa), np.full(2 * n, 0.5 / (n + kappa))]


@pytest.mark.parametrize("construction", CONSTRUCTIONS)
@pytest.mark.parametrize("quadrature", QUADRATURES)
def test_heading_information_equals_the_full_state_quadrature(construction, quadrature):
    # h = g(p) - theta on the bearing rows, R(p): the regression / expected information over
    # N(x, Sigma) in (x, y, theta) with the 3-D rule equals the position-node one with the
    # heading column (the module docstring's argument), with heading and cross terms, as
    # long as no node's bearing wraps around (the spread does not surround a beacon).
    p = _scaled(_unicycle("range_bearing", 0.05, 0.01), 0.2)
    la = LinAwareModel(p, construction, quadrature)
    U = p.initial_guess() + 0.1 * np.random.default_rng(2).normal(size=(p.horizon, 2))
    X = p.motion().rollout(p.start_mean, U)
    la.forward(X, U)
    obs = p.observation()
    xi, w = _full_state_rule(quadrature, 3)
    for t in range(1, p.horizon + 1):
        Lc = np.linalg.cholesky(la.Sigma[t])
        chi = X[t] + xi @ Lc.T
        R = obs.jacobians(chi)[1]
        if construction == "efim":
            H = np.array([obs.H(c) for c in chi])
            J = np.einsum("j,jla,jl,jlb->ab", w, H, 1.0 / R, H)
        else:
            y0 = obs.h(X[t])
            y = y0 + obs.residual(obs.values(chi), y0)
            assert np.abs(y - y0)[:, 3:].max() < 0.5 * np.pi  # no wrap near +-pi
            M = (w[:, None] * y).T @ xi
            Hb = M @ np.linalg.inv(Lc)
            dy = y - w @ y
            Om = (w[:, None] * dy).T @ dy - M @ M.T
            J = Hb.T @ np.linalg.solve(np.diag(w @ R) + Om, Hb)
            np.testing.assert_allclose(Hb[3:, 2], -1.0, rtol=1e-12)  # the heading column
        assert np.abs(J[2]).max() > 1e-3  # heading and cross terms are there
        np.testing.assert_allclose(la.J[t], J, rtol=1e-11, atol=1e-12 * np.abs(J).max())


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


@pytest.mark.parametrize("motion", ["single_integrator", "unicycle"])
def test_spread_recursion_is_the_joint_closed_loop_covariance(motion):
    # Joint covariance of (e, d) = (x - x_hat, x_hat - x^p) of the linear closed loop with
    # the regression H_bar and the effective noise R + Omega: e and d stay uncorrelated and
    # Cov d^+ = F D F^T + K S K^T, which eq. LA-7 writes as D^- + P^- - P^+.  The unicycle:
    # e^- = A e + w, d^- = (A - B L) d, with the LQR gains along the plan.
    p = load_scenario("paper_range").validate() if motion == "single_integrator" else (
        _unicycle("range_bearing"))
    la = LinAwareModel(p)
    U = p.initial_guess()
    X = p.motion().rollout(p.start_mean, U)
    la.forward(X, U)
    n = p.motion().n_x
    A_t, B_t, _ = p.motion().jacobians(X, U)
    gains = lqr_gains(A_t, B_t, np.eye(n), 0.1 * np.eye(2))
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = la.P0
    for t in range(1, p.horizon + 1):
        F = A_t[t - 1] - B_t[t - 1] @ gains[t - 1]
        np.testing.assert_allclose(la.F[t - 1], F, rtol=1e-12, atol=1e-14)
        A = np.block([[A_t[t - 1], np.zeros((n, n))], [np.zeros((n, n)), F]])
        C = A @ C @ A.T
        C[:n, :n] += la.Qw
        np.testing.assert_allclose(C[:n, :n] + C[n:, n:], la.Sigma[t], rtol=1e-10)
        Hb, Re = la._tapes[t]["N"], la._tapes[t]["Re"]
        if Hb.shape[1] < n:
            Hb = np.hstack([Hb, np.zeros((Hb.shape[0], n - Hb.shape[1]))])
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


@pytest.mark.parametrize("kind", ["range", "range_bearing"])
def test_unicycle_objective_tends_to_tlqg_as_the_noise_vanishes(kind):
    # the heading column of the bearings in lin_aware's J_t and in T-LQG's alike
    p = _unicycle(kind)
    gaps = []
    for k in (1e-2, 1e-3, 1e-4):
        q = _scaled(p, k).copy(bearing_noise=k * p.bearing_noise).validate()
        z = q.initial_guess().reshape(-1)
        t = PlanFunctions(q, "tlqg").fun(z)
        gaps.append(PlanFunctions(q, "lin_aware").fun(z) / t - 1.0)
    assert gaps[0] > gaps[1] > gaps[2] > 0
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
    with pytest.raises(ProblemError, match="^lqr_control_weight = "):
        LinAwareModel(p, lqr_control_weight=[1.0, 2.0, 3.0])


def test_unicycle_plans():
    # any motion model: SLSQP with the exact gradient; the plan carries its own covariances
    p = _unicycle("range_bearing", 0.05, 0.01)
    r = plan(p, PlanSettings("lin_aware"))
    assert r.success, r.message
    assert r.planned_P.shape == (p.horizon + 1, 3, 3)
    assert r.planned_sum_trace == pytest.approx(r.objective_value)
    # A local optimum: SLSQP started there finds nothing better (it may wander to a worse
    # point of the nonconvex problem, so only the lower side is checked).
    t = plan(p, PlanSettings("lin_aware", method="slsqp"), initial_controls=r.controls)
    assert t.objective_value >= r.objective_value * (1.0 - 1e-6)
