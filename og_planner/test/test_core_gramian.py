"""Observability Gramian, SFIM and measures (paper eqs. OG, SFIM, trace OG rs)."""

import numpy as np
import pytest

from og_planner.core.planning.gramian import (
    MEASURES,
    all_measures,
    gramian_measure,
    is_singular,
    measure_value_and_gradient,
    observability_gramian,
    sfim,
)
from og_planner.core.models.motion_model import SingleIntegrator, Unicycle
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.models.observation_model import make_observation_model
from og_planner.core.planning.riccati import rollout

SEED = 11


def _random_traj(rng, K=7, n=2):
    U = rng.normal(size=(K, n)) * 0.5
    x0 = rng.normal(size=n) + 1.5
    return rollout(SingleIntegrator(n), x0, U), U


def test_trace_range_origin_is_K_plus_1():
    rng = np.random.default_rng(SEED)
    obs = make_observation_model("range", [[0.0, 0.0]], 0.1)
    for K in (1, 5, 9):
        X, U = _random_traj(rng, K)
        Q = observability_gramian(SingleIntegrator(), obs, X, U)
        assert np.trace(Q) == pytest.approx(K + 1, rel=1e-13)  # paper eq. (trace OG rs)


def test_trace_range_squared_is_sum_r2():
    rng = np.random.default_rng(SEED)
    obs = make_observation_model("range_squared", [[0.0, 0.0]], 0.1)
    for _ in range(5):
        X, U = _random_traj(rng)
        Q = observability_gramian(SingleIntegrator(), obs, X, U)
        # h = r^2/2 -> H = x^T, so tr Q = sum_t r_t^2
        assert np.trace(Q) == pytest.approx(np.sum(X**2), rel=1e-13)


@pytest.mark.parametrize("kind", ["range", "range_squared", "bearing"])
def test_sfim_is_gramian_over_sigma(kind):
    rng = np.random.default_rng(SEED)
    sigma = 0.037
    obs = make_observation_model(kind, rng.normal(size=(3, 2)), sigma)
    X, U = _random_traj(rng)
    Q = observability_gramian(SingleIntegrator(), obs, X, U)
    np.testing.assert_allclose(sfim(SingleIntegrator(), obs, X, U), Q / sigma, rtol=1e-13)


@pytest.mark.parametrize("kind", ["range", "bearing", "range_bearing"])
def test_gramian_unicycle_matches_definition(kind):
    # bearings relative to the heading: H has the heading column (the full-state H of the
    # observation model), R the beacon covariances
    rng = np.random.default_rng(SEED)
    model = Unicycle(dt=0.5)
    obs = make_observation_model(kind, rng.normal(size=(2, 2)), 0.1, bearing_variance=0.02,
                                 landmark_covariances=[0.01 * np.eye(2)] * 2,
                                 heading_index=model.heading_index)
    U = rng.normal(size=(5, 2))
    X = model.rollout(np.array([1.0, 2.0, 0.3]), U)
    Q_ref, F_ref = np.zeros((3, 3)), np.zeros((3, 3))
    Phi = np.eye(3)
    for t in range(6):
        H = obs.H(X[t])
        Q_ref += Phi.T @ H.T @ H @ Phi
        F_ref += Phi.T @ H.T @ np.linalg.solve(obs.R(X[t]), H) @ Phi
        if t < 5:
            Phi = model.A(X[t], U[t]) @ Phi
    if kind != "range":
        assert np.abs(obs.H(X[0])[:, 2]).max() == 1.0
    np.testing.assert_allclose(observability_gramian(model, obs, X, U), Q_ref, rtol=1e-12,
                               atol=1e-14)
    np.testing.assert_allclose(sfim(model, obs, X, U), F_ref, rtol=1e-12, atol=1e-14)


def test_measures_match_definitions():
    rng = np.random.default_rng(SEED)
    A = rng.normal(size=(3, 3))
    Q = A @ A.T + 0.2 * np.eye(3)
    lam = np.linalg.eigvalsh(Q)
    ref = {
        "det_inv": 1.0 / np.linalg.det(Q),
        "trace_inv": np.trace(np.linalg.inv(Q)),
        "neg_trace": -np.trace(Q),
        "inv_lambda_min": 1.0 / lam[0],
        "inv_lambda_max": 1.0 / lam[-1],
        "condition_number": np.linalg.cond(Q),
    }
    got = all_measures(Q)
    assert set(got) == set(MEASURES)
    for name in MEASURES:
        assert got[name] == pytest.approx(ref[name], rel=1e-12)
        assert gramian_measure(Q, name) == pytest.approx(ref[name], rel=1e-12)


@pytest.mark.parametrize("name", MEASURES)
def test_measure_gradients_match_fd(name):
    rng = np.random.default_rng(SEED)
    A = rng.normal(size=(3, 3))
    Q = A @ A.T + 0.5 * np.eye(3)
    _, G = measure_value_and_gradient(Q, name)
    h = 1e-6
    for i in range(3):
        for j in range(i, 3):
            E = np.zeros((3, 3))
            E[i, j] = E[j, i] = h
            fd = (gramian_measure(Q + E, name) - gramian_measure(Q - E, name)) / (2 * h)
            an = G[i, j] * (1 if i == j else 2)
            assert an == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_singular_gramian_gives_finite_measures():
    Q = np.array([[1.0, 0.0], [0.0, 0.0]])
    assert is_singular(Q)
    vals = all_measures(Q)
    assert all(np.isfinite(v) for v in vals.values())
    assert vals["condition_number"] >= 1e11
    for name in MEASURES:
        v, g = measure_value_and_gradient(Q, name)
        assert np.isfinite(v) and np.all(np.isfinite(g))
    assert all(np.isfinite(v) for v in all_measures(np.zeros((2, 2))).values())


def test_og_insensitive_to_covariances():
    """Changing Sigma_x0, Sigma_w, Sigma_nu leaves Q unchanged (paper Section III)."""
    p = load_scenario("paper_range_squared")
    q = p.copy(
        initial_covariance=[[0.5, 0.1], [0.1, 0.4]],
        process_noise=[[0.01, 0.0], [0.0, 0.02]],
        measurement_noise=3.0,
    )
    U = p.initial_controls
    X = rollout(p.motion(), p.start_mean, U)
    Qp = observability_gramian(p.motion(), p.observation(), X, U)
    Qq = observability_gramian(q.motion(), q.observation(), X, U)
    np.testing.assert_array_equal(Qp, Qq)


def test_one_information_recursion_for_gramian_and_objective():
    """Check information_recursion against the explicit sum Phi_t^T C_t Phi_t.

    The planner's OG objective and observability_gramian both run it (the same Q bit for
    bit).
    """
    from og_planner.core.planning.gramian import information_recursion, position_information
    from og_planner.core.planning.objectives import PlanFunctions

    rng = np.random.default_rng(SEED)
    model = Unicycle(dt=0.5)
    K = 6
    U = rng.normal(size=(K, 2)) * 0.4
    X = rollout(model, np.array([0.3, -0.2, 0.7]), U)
    obs = make_observation_model("range", [[2.0, 1.0], [-1.0, 2.0]], 0.1, distance_coeff=0.3)
    H, R = obs.jacobians(X)
    A = model.jacobians(X, U)[0]
    for weighted in (False, True):
        C2 = position_information(H, R, weighted)
        Q, V = information_recursion(C2, A, 3)
        expected, Phi = np.zeros((3, 3)), np.eye(3)
        for t in range(K + 1):
            C = np.zeros((3, 3))
            C[:2, :2] = C2[t]
            expected += Phi.T @ C @ Phi
            if t < K:
                Phi = A[t] @ Phi
        np.testing.assert_allclose(Q, expected, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(V[0] + V[0].T, 2.0 * Q)
    p = load_scenario("paper_range").copy(
        motion_model="unicycle", start_mean=[-1.5, -0.5, 1.4], initial_controls=None,
        initial_covariance=np.diag([0.25, 0.25, 0.01]).tolist(),
        process_noise=np.diag([0.1, 1.0, 0.01]).tolist()).validate()
    f = PlanFunctions(p, "og", "det_inv")
    z = p.initial_guess().reshape(-1)
    f.fun(z)
    Xp = p.motion().rollout(p.start_mean, p.initial_guess())
    np.testing.assert_array_equal(f.Q, observability_gramian(p.motion(), p.observation(), Xp,
                                                             p.initial_guess()))


def test_all_measures_are_the_measures_of_measure_value_and_gradient():
    rng = np.random.default_rng(SEED)
    M = rng.normal(size=(3, 3))
    for Q in (M @ M.T, np.diag([2.0, 1e-20, 1.0])):
        values = all_measures(Q)
        assert list(values) == list(MEASURES)
        for name in MEASURES:
            assert (values[name] == measure_value_and_gradient(Q, name)[0]
                    == gramian_measure(Q, name))
