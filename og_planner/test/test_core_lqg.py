"""LQR gains of the T-LQG tracker against scipy's DARE and an independent recursion."""

import numpy as np
import pytest
import scipy.linalg

from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import clip_control, lqg_control
from og_planner.core.planning.feedback import LQRRecursion, lqr_gains

SEED = 3


def test_lqr_gains_converge_to_dare():
    rng = np.random.default_rng(SEED)
    A = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    Wx, Wu = np.diag([1.0, 2.0, 0.5]), np.diag([0.3, 0.7])
    L = lqr_gains([A] * 300, [B] * 300, Wx, Wu)
    V = scipy.linalg.solve_discrete_are(A, B, Wx, Wu)
    L_inf = np.linalg.solve(Wu + B.T @ V @ B, B.T @ V @ A)
    np.testing.assert_allclose(L[0], L_inf, rtol=1e-9, atol=1e-12)


def test_lqr_gains_match_independent_recursion():
    rng = np.random.default_rng(SEED)
    K = 6
    As = [np.eye(2) + 0.2 * rng.normal(size=(2, 2)) for _ in range(K)]
    Bs = [rng.normal(size=(2, 2)) for _ in range(K)]
    Wx, Wu, Wf = np.eye(2), 0.5 * np.eye(2), 3.0 * np.eye(2)
    gains = lqr_gains(As, Bs, Wx, Wu, Wf)
    # independent: textbook V_t = Q + A^T V A - A^T V B (R + B^T V B)^-1 B^T V A
    V = Wf
    ref = [None] * K
    for t in reversed(range(K)):
        A, B = As[t], Bs[t]
        ref[t] = np.linalg.inv(Wu + B.T @ V @ B) @ B.T @ V @ A
        V = Wx + A.T @ V @ A - A.T @ V @ B @ ref[t]
    for g, r in zip(gains, ref):
        np.testing.assert_allclose(g, r, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("final", [False, True])
def test_lqr_gains_vjp_matches_finite_differences(final):
    # d/dA_t, d/dB_t of sum_t <Lbar_t, L_t> through the whole Riccati recursion
    rng = np.random.default_rng(SEED)
    K, n, m = 5, 3, 2
    A = np.eye(n) + 0.3 * rng.normal(size=(K, n, n))
    B = rng.normal(size=(K, n, m))
    Wx, Wu = np.diag([1.0, 2.0, 0.5]), np.array([[0.3, 0.1], [0.1, 0.7]])
    Wf = 2.0 * np.eye(n) if final else None
    Lbar = rng.normal(size=(K, m, n))

    def value(A, B):
        return float(np.sum(Lbar * np.array(lqr_gains(A, B, Wx, Wu, Wf))))

    rec = LQRRecursion(A, B, Wx, Wu, Wf)
    np.testing.assert_allclose(rec.gains, lqr_gains(A, B, Wx, Wu, Wf), rtol=1e-12, atol=1e-14)
    Abar, Bbar = rec.vjp(Lbar)
    h = 1e-6
    for M, Mbar in ((A, Abar), (B, Bbar)):
        num = np.zeros_like(M)
        for idx in np.ndindex(M.shape):
            M[idx] += h
            up = value(A, B)
            M[idx] -= 2 * h
            num[idx] = (up - value(A, B)) / (2 * h)
            M[idx] += h
        assert np.linalg.norm(Mbar - num) <= 1e-7 * np.linalg.norm(num)


def test_lqr_singular_weight_is_problem_error():
    with pytest.raises(ProblemError, match="^Wu = "):
        lqr_gains([np.eye(2)], [np.zeros((2, 2))], np.eye(2), np.zeros((2, 2)))


def test_clip_control():
    np.testing.assert_allclose(clip_control(np.array([3.0, 4.0]), 1.0), [0.6, 0.8])
    np.testing.assert_allclose(clip_control(np.array([0.3, 0.4]), 1.0), [0.3, 0.4])
    np.testing.assert_allclose(clip_control(np.zeros(2), 1.0), [0.0, 0.0])
    u = lqg_control(np.array([0.5, 0.0]), np.eye(2), np.array([1.0, 1.0]), np.array([0.0, 0.0]),
                    0.8)
    assert np.linalg.norm(u) == pytest.approx(0.8)
