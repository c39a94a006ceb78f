"""The obstacle chance constraints (core/planning/obstacle_constraints.py): values, Jacobian."""
import dataclasses

import numpy as np
import pytest
from scipy.stats import norm

from og_planner.core.models.obstacles import Disc, wall
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.feedback import LQRRecursion
from og_planner.core.planning.obstacle_constraints import ObstacleConstraints


def room(motion="single_integrator", K=8, obstacles=None, noise=1.0):
    """Return a 4 x 4 m room split at x = 2 by a wall (door at y in [1.5, 2.5]), a pillar."""
    if obstacles is None:
        obstacles = (wall([2.0, 0.0], [2.0, 1.5], 0.1), wall([2.0, 2.5], [2.0, 4.0], 0.1),
                     Disc([3.0, 1.9], 0.25))
    uni = motion == "unicycle"
    start = [0.7, 3.2] + ([-0.6] if uni else [])
    n = 3 if uni else 2
    return PlanningProblem(
        start_mean=np.array(start), initial_covariance=noise * np.diag([0.0025, 0.0025, 0.002][:n]),
        goal=np.array([3.3, 0.8]), goal_radius=0.1, horizon=K, control_bound=0.8,
        control_weight=0.1 * np.eye(2), process_noise=noise * 0.0005 * np.eye(n),
        measurement_noise=0.01, motion_model=motion, observation_model="range",
        landmarks=np.array([[1.0, 1.0], [3.0, 3.0], [0.5, 2.0]]), distance_coeff=0.05,
        obstacles=tuple(obstacles), robot_radius=0.1, collision_probability=0.05).validate()


def _point(p, seed=0):
    rng = np.random.default_rng(seed)
    return p.initial_guess().reshape(-1) + 0.05 * rng.standard_normal(p.horizon * 2)


@pytest.mark.parametrize("motion", ["single_integrator", "unicycle"])
def test_jacobian_matches_central_differences(motion):
    p = room(motion)
    oc = ObstacleConstraints(p)
    z = _point(p)
    J = oc.jacobian(z)
    assert J.shape == (p.horizon * 3, p.horizon * 2)
    k = oc._geo[2][:, :2]  # the walls: both a face (k = 0) and a corner (k > 0) on the path
    assert np.any(k == 0.0) and np.any(k > 0.0)
    h = 1e-6
    num = np.array([(oc.values(z + h * e) - oc.values(z - h * e)) / (2 * h)
                    for e in np.eye(z.size)]).T
    assert np.abs(J - num).max() <= 1e-7 * max(1.0, np.abs(num).max())
    # the spread depends on the controls: the kappa sqrt(S) part is not negligible
    oc0 = ObstacleConstraints(room(motion, noise=1e-12))
    assert np.abs(oc0.jacobian(z) - J).max() > 1e-3


def test_values_cross_each_separating_half_plane_with_probability_delta_over_M():
    # shift each obstacle's separating half-plane out by the constraint value g: the
    # robot (N(p_t, S_t), radius r) then crosses it with probability delta / M (eq. OC-3)
    p = room("unicycle")
    oc = ObstacleConstraints(p)
    z = _point(p, 1)
    g = oc.values(z).reshape(p.horizon, 3)
    rng = np.random.default_rng(5)
    n_draws = 200_000
    q = p.obstacle_map().risk_per_obstacle
    tol = 4.0 * np.sqrt(q * (1 - q) / n_draws)
    for t in (2, 5, 7):
        mean, S = oc.X[t + 1, :2], oc.S[t]
        x = rng.multivariate_normal(mean, S, size=n_draws)
        for o, obstacle in enumerate(p.obstacles):
            if isinstance(obstacle, Disc):
                nv = (mean - obstacle.center) / np.linalg.norm(mean - obstacle.center)
                margin = (x - obstacle.center) @ nv - obstacle.radius
            else:  # the tangent at the nearest point of the (densely sampled) boundary
                V = obstacle.vertices
                s = np.linspace(0.0, 1.0, 20001)[:, None]
                pts = np.concatenate([V[j] + s * (V[(j + 1) % len(V)] - V[j])
                                      for j in range(len(V))])
                near = pts[np.argmin(np.linalg.norm(pts - mean, axis=1))]
                nv = (mean - near) / np.linalg.norm(mean - near)
                margin = (x - near) @ nv
            crossed = float(np.mean(margin - p.robot_radius - g[t, o] < 0.0))
            assert abs(crossed - q) <= tol, (t, o, crossed, q)
    bounds = oc.collision_bounds(z)
    assert bounds.shape == (p.horizon,)
    assert np.all(bounds >= 0.0)


@pytest.mark.parametrize("motion", ["single_integrator", "unicycle"])
def test_spread_is_the_closed_loop_covariance_of_the_true_state(motion):
    # the joint covariance of (e, d) = (x - x_hat, x_hat - x^p) of the linear closed loop:
    # Kalman filter with the nominal H_t, R_t, LQR feedback u = u^p - L_t d; S_t is the
    # position block of Cov(e + d)
    p = room(motion)
    oc = ObstacleConstraints(p)
    z = _point(p, 2)
    oc.values(z)
    motion_model, obs = p.motion(), p.observation()
    U = z.reshape(p.horizon, 2)
    X = motion_model.rollout(p.start_mean, U)
    A_t, B_t, G_t = motion_model.jacobians(X, U)
    n = motion_model.n_x
    L = LQRRecursion(A_t, B_t, np.eye(n), 0.1 * np.eye(2)).gains
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n] = p.initial_covariance
    for t in range(1, p.horizon + 1):
        F = A_t[t - 1] - B_t[t - 1] @ L[t - 1]
        Ab = np.block([[A_t[t - 1], np.zeros((n, n))], [np.zeros((n, n)), F]])
        C = Ab @ C @ Ab.T
        C[:n, :n] += G_t[t - 1] @ p.process_noise @ G_t[t - 1].T
        Hp, R = obs.jacobians(X[t][None])
        H = np.zeros((Hp.shape[1], n))
        H[:, :2] = Hp[0]
        Pm = C[:n, :n]
        Kg = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + np.diag(R[0]))
        T = np.block([[np.eye(n) - Kg @ H, np.zeros((n, n))], [Kg @ H, np.eye(n)]])
        Kv = np.vstack([-Kg, Kg])
        C = T @ C @ T.T + Kv @ np.diag(R[0]) @ Kv.T
        true = C[:n, :n] + C[n:, n:] + C[:n, n:] + C[n:, :n]
        np.testing.assert_allclose(oc.S[t - 1], true[:2, :2], rtol=1e-9, atol=1e-14)


def test_mean_hessian_is_the_hessian_without_spread():
    # with (almost) no noise the spread terms vanish: sum lam_i Hess g_i is then the
    # derivative of lam^T Jacobian
    p = room(noise=1e-14)
    oc = ObstacleConstraints(p)
    z = _point(p, 3)
    lam = np.random.default_rng(4).uniform(0.5, 1.5, oc.size)
    H = oc.hessian(z, lam)
    h = 1e-6
    num = np.array([(lam @ oc.jacobian(z + h * e) - lam @ oc.jacobian(z - h * e)) / (2 * h)
                    for e in np.eye(z.size)])
    np.testing.assert_allclose(H, num, atol=1e-6 * np.abs(num).max())
    assert np.abs(num).max() > 0.1


def test_lqr_jvp_is_the_transpose_of_the_vjp():
    p = room("unicycle")
    z = _point(p, 6)
    U = z.reshape(p.horizon, 2)
    X = p.motion().rollout(p.start_mean, U)
    A, B, _ = p.motion().jacobians(X, U)
    lqr = LQRRecursion(A, B, np.eye(3), 0.1 * np.eye(2))
    rng = np.random.default_rng(7)
    Ad = rng.standard_normal((p.horizon, 2) + A.shape[1:])
    Bd = rng.standard_normal((p.horizon, 2) + B.shape[1:])
    Lbar = rng.standard_normal(lqr.gains.shape)
    Ld = lqr.jvp(Ad, Bd)
    Ab, Bb = lqr.vjp(Lbar)
    for k in range(2):
        lhs = float(np.sum(Lbar * Ld[:, k]))
        rhs = float(np.sum(Ab * Ad[:, k]) + np.sum(Bb * Bd[:, k]))
        assert lhs == pytest.approx(rhs, rel=1e-10)


def test_no_obstacles_no_constraints():
    p = dataclasses.replace(room(), obstacles=())
    oc = ObstacleConstraints(p)
    z = _point(p)
    assert oc.values(z).shape == (0,)
    assert oc.jacobian(z).shape == (0, z.size)
    assert norm.ppf(1 - 0.05 / 3) == pytest.approx(ObstacleConstraints(room()).kappa)
