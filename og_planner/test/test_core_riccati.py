"""Kalman update and Riccati recursion.

Naive formula, paper closed forms (eq. trace cov, eq. trace cov example 3), planner kernel
equivalence.
"""

import numpy as np
import pytest

from og_planner.core.models.motion_model import SingleIntegrator, Unicycle
from og_planner.core.planning.riccati import (
    covariance_evolution,
    kalman_update,
    rollout,
    tlqg_cost,
)
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.models.observation_model import make_observation_model
from og_planner.core.planning.objectives import PlanFunctions

SEED = 7


def _random_spd(rng, n, scale=1.0):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.1 * np.eye(n))


def test_kalman_update_matches_naive_formula():
    rng = np.random.default_rng(SEED)
    for n, m in [(2, 1), (2, 3), (3, 2), (4, 4)]:
        P = _random_spd(rng, n)
        H = rng.normal(size=(m, n))
        R = _random_spd(rng, m, 0.3)
        P_post, S, K = kalman_update(P, H, R)
        S_ref = H @ P @ H.T + R
        K_ref = P @ H.T @ np.linalg.inv(S_ref)
        P_ref = (np.eye(n) - K_ref @ H) @ P  # paper eq. (riccati 4)
        np.testing.assert_allclose(S, S_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(K, K_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(P_post, P_ref, rtol=1e-10, atol=1e-12)
        assert np.array_equal(P_post, P_post.T)
        # information form
        P_info = np.linalg.inv(np.linalg.inv(P) + H.T @ np.linalg.inv(R) @ H)
        np.testing.assert_allclose(P_post, P_info, rtol=1e-9, atol=1e-12)


def test_kalman_update_with_M_and_diagonal_R():
    rng = np.random.default_rng(SEED)
    P = _random_spd(rng, 3)
    H = rng.normal(size=(2, 3))
    M = rng.normal(size=(2, 2))
    R = np.array([0.2, 0.5])
    P1, S1, _ = kalman_update(P, H, R, M)
    P2, S2, _ = kalman_update(P, H, M @ np.diag(R) @ M.T)
    np.testing.assert_allclose(P1, P2, atol=1e-14)
    np.testing.assert_allclose(S1, S2, atol=1e-14)


def test_kalman_update_joseph_stays_psd_with_tiny_noise():
    P = np.diag([1e4, 1e-4])
    H = np.array([[1.0, 1.0]])
    P_post, _, _ = kalman_update(P, H, np.array([[1e-12]]))
    assert np.linalg.eigvalsh(P_post).min() > -1e-12


def _trace_cov_closed_form(kind, sx0, sy0, swx, swy, snu, x, y):
    a, b = sx0 + swx, sy0 + swy
    r2 = x * x + y * y
    if kind == "range":  # paper eq. (trace cov)
        return (a * b + (a + b) * snu) / (a * x * x / r2 + b * y * y / r2 + snu)
    # paper eq. (trace cov example 3)
    return (a * b * r2 + (a + b) * snu) / (a * x * x + b * y * y + snu)


@pytest.mark.parametrize("kind", ["range", "range_squared"])
def test_paper_closed_form_trace_after_one_step(kind):
    rng = np.random.default_rng(SEED)
    motion = SingleIntegrator()
    obs_lm = [[0.0, 0.0]]
    for _ in range(20):
        sx0, sy0, swx, swy = rng.uniform(0.01, 1.0, size=4)
        snu = rng.uniform(0.001, 0.5)
        obs = make_observation_model(kind, obs_lm, snu)
        x0 = rng.normal(size=2)
        U = rng.normal(size=(1, 2))
        X = rollout(motion, x0, U)
        ev = covariance_evolution(motion, obs, X, U, np.diag([sx0, sy0]), np.diag([swx, swy]))
        x1, y1 = X[1]  # H_1 at the predicted state x^p_1
        expected = _trace_cov_closed_form(kind, sx0, sy0, swx, swy, snu, x1, y1)
        assert np.trace(ev.P_post[1]) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("scenario",
                         ["paper_range_squared", "paper_range", "paper_range_low_noise"])
def test_planner_kernel_equals_joseph_recursion(scenario):
    rng = np.random.default_rng(SEED)
    p = load_scenario(scenario)
    funcs = PlanFunctions(p, "tlqg")
    motion, obs = p.motion(), p.observation()
    for _ in range(5):
        U = p.initial_controls + 0.2 * rng.normal(size=p.initial_controls.shape)
        X = rollout(motion, p.start_mean, U)
        ev = covariance_evolution(motion, obs, X, U, p.initial_covariance, p.process_noise)
        assert funcs.fun(U.ravel()) == pytest.approx(tlqg_cost(ev, U, p.control_weight), rel=1e-12)
        assert ev.sum_trace == pytest.approx(np.trace(ev.P_post[1:], axis1=1, axis2=2).sum(),
                                             rel=1e-14)


@pytest.mark.parametrize("kind", ["range", "bearing", "range_bearing"])
def test_planner_kernel_equals_joseph_recursion_unicycle(kind):
    # bearings relative to the heading (the heading column of H), uncertain beacons
    rng = np.random.default_rng(SEED)
    p = load_scenario("paper_range").copy(
        motion_model="unicycle",
        observation_model=kind,
        bearing_noise=0.02,
        landmark_covariances=[(0.01 * np.eye(2)).tolist()] * 2,
        start_mean=[-1.5, -0.5, 1.2],
        initial_covariance=np.diag([0.2, 0.2, 0.05]).tolist(),
        process_noise=np.diag([0.1, 0.3, 0.01]).tolist(),
        initial_controls=None,
    )
    funcs = PlanFunctions(p, "tlqg")
    U = p.initial_guess() + 0.1 * rng.normal(size=(7, 2))
    X = rollout(Unicycle(), p.start_mean, U)
    ev = covariance_evolution(Unicycle(), p.observation(), X, U, p.initial_covariance,
                              p.process_noise, form="joseph")
    assert funcs.fun(U.ravel()) == pytest.approx(ev.sum_trace, rel=1e-12)
    if kind != "range":
        assert np.abs(ev.H[0][:, 2]).max() == 1.0


def test_covariance_evolution_indexing_and_linearization_point():
    p = load_scenario("paper_range")
    motion, obs = p.motion(), p.observation()
    U = p.initial_controls
    X = rollout(motion, p.start_mean, U)
    ev = covariance_evolution(motion, obs, X, U, p.initial_covariance, p.process_noise)
    K = p.horizon
    assert ev.P_prior.shape == ev.P_post.shape == (K + 1, 2, 2)
    np.testing.assert_array_equal(ev.P_post[0], p.initial_covariance)
    np.testing.assert_array_equal(ev.P_prior[0], p.initial_covariance)
    assert len(ev.S) == len(ev.gains) == len(ev.H) == K
    for t in range(1, K + 1):
        np.testing.assert_allclose(ev.P_prior[t], ev.P_post[t - 1] + p.process_noise, atol=1e-15)
        np.testing.assert_allclose(ev.H[t - 1], obs.H(X[t]), atol=1e-15)  # predicted state
        P_ref, _, _ = kalman_update(ev.P_prior[t], obs.H(X[t]), obs.R(X[t]))
        np.testing.assert_allclose(ev.P_post[t], P_ref, atol=1e-15)


def test_tlqg_cost_includes_control_weight():
    p = load_scenario("paper_range")
    motion, obs = p.motion(), p.observation()
    U = p.initial_controls
    X = rollout(motion, p.start_mean, U)
    ev = covariance_evolution(motion, obs, X, U, p.initial_covariance, p.process_noise)
    W = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert tlqg_cost(ev, U, W) == pytest.approx(ev.sum_trace + sum(u @ W @ u for u in U), rel=1e-14)
