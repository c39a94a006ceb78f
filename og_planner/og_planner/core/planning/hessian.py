"""Exact Hessian of the T-LQG objective on the 2-D single integrator (second-order adjoint).

Second-order adjoint: with ``Y_{t+1} = Psi(Y_t, x_{t+1})`` and the adjoints
``Lambda_{t+1} = Ybar_{t+1}`` of the gradient pass, ``d^2 J / dU^2 = sum_t Z_t^T M_t Z_t``
where ``Z_t`` are the forward sensitivities of ``(Y_t, x_{t+1})`` and ``M_t`` is the Hessian
of ``<Lambda_{t+1}, Psi>`` in ``(P, x)`` (5 x 5, batched over ``t``)::

    d^2 Y[1,2] = dT_2 dP_1 T^T + T dP_1 dT_2^T - dY_2 dJ_1 Y - Y dJ_1 dY_2 - Y J''[1,2] Y
    dT = -T (dP J + P^- dJ) T,    dY = T dP T^T - Y dJ Y

``J''`` uses third derivatives of ``h`` (:meth:`ObservationModel.third_contracted`) and the
second derivatives of ``1/R_ii``: with ``R_ii = sigma + c r_i^2 + h_i Sigma_l h_i^T`` (the
beacon covariances, ``h_i = dh_i/dp``)::

    d^2 R_ii / dp^2 = 2 c I + 2 (Hess_i Sigma_l Hess_i + sum_a (Sigma_l h_i)_a d^3 h_i / dp_a)

exactly (beacon covariances extend this Hessian, they do not route to the quasi-Newton
path; the single integrator has no heading, so ``h_i`` is the position gradient).
Cost O(K n^3) for the stage terms plus one (5K x N)^T (5K x N) product.

The inputs are the forward tape and the adjoints of
:class:`~og_planner.core.planning.objectives.PlanFunctions` at one point (its ``hess`` calls
:func:`tlqg_hessian` after making sure both describe that point).

No rclpy import here (numpy only).
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

__all__ = ["tlqg_hessian", "tlqg_stage_hessians"]

# basis of (P coords a, b, c with P = [[a, c], [c, b]], x_1, x_2) used by the Hessian
_SYM_BASIS5 = np.zeros((5, 2, 2))
_SYM_BASIS5[0, 0, 0] = 1.0
_SYM_BASIS5[1, 1, 1] = 1.0
_SYM_BASIS5[2, 0, 1] = _SYM_BASIS5[2, 1, 0] = 1.0
# maps a row-major 2x2 block (g00, g01, g10, g11) to 2 (g00, g11, g01 + g10)
_GM_ROWS = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 2.0], [0.0, 2.0, 0.0]])


def _mm2_entries(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Stacked 2 x 2 products ``A @ B`` (broadcast) from their entries.

    numpy's matmul loops over tiny matrices one by one; on thousands of 2 x 2 blocks the
    eight entry-wise products below are several times faster.
    """
    a00, a01, a10, a11 = A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1]
    b00, b01, b10, b11 = B[..., 0, 0], B[..., 0, 1], B[..., 1, 0], B[..., 1, 1]
    out = np.empty(np.broadcast_shapes(A.shape, B.shape))
    np.add(a00 * b00, a01 * b10, out=out[..., 0, 0])
    np.add(a00 * b01, a01 * b11, out=out[..., 0, 1])
    np.add(a10 * b00, a11 * b10, out=out[..., 1, 0])
    np.add(a10 * b01, a11 * b11, out=out[..., 1, 1])
    return out


#: Horizon from which :func:`tlqg_stage_hessians` multiplies its 2 x 2 stacks entry-wise.
_ENTRYWISE_FROM = 256


def tlqg_stage_hessians(f: Any) -> Tuple[np.ndarray, np.ndarray]:
    """Stage terms of the exact T-LQG Hessian: ``sym(M_t)`` and the stage Jacobians ``F_t``.

    With the stage variables ``w_t = (Y_t coords (Y11, Y22, Y12), x_{t+1})`` (5 numbers) the
    Hessian is ``sum_t Z_t^T sym(M_t) Z_t (+ 2 kron(I, W))`` (:func:`tlqg_hessian`), and the
    forward sensitivities obey ``dY_{t+1} = F_t dw_t``; :mod:`og_planner.core.planning.stagewise`
    solves Newton systems with it in O(K) without forming ``Z``.

    Parameters
    ----------
    f : PlanFunctions
        As for :func:`tlqg_hessian`.

    Returns
    -------
    M : ndarray, shape (K, 5, 5)
        Symmetric stage Hessians ``sym(M_t)`` (of ``<Lambda_{t+1}, Psi>`` in ``w_t``).
    F : ndarray, shape (K, 3, 5)
        ``dY_{t+1} coords / dw_t``.
    """
    K = f.K
    mm = _mm2_entries if K >= _ENTRYWISE_FROM else np.matmul
    tape = np.array(f._tape).reshape(K, 8)
    T = tape[:, :4].reshape(K, 2, 2)
    Tt = np.swapaxes(T, 1, 2)
    Y = tape[:, 4:].reshape(K, 2, 2)
    Lam = np.array(f._lam).reshape(K, 2, 2)
    Pm = np.concatenate((f.P0[None], Y[:-1])) + f.Sw
    J = f._J2
    YL = mm(Y, Lam)
    Jbar = f._Jbar  # -Y Lam Y, from the reverse pass
    g, Hs, R, dR = f._H, f._Hess, f._R, f._dR
    w = 1.0 / R
    # dJ[e_j]_{ab} = sum_i w (Hs[a, j] g_b + g_a Hs[b, j])  (+ dw_j g_a g_b)
    Qw = np.swapaxes(Hs * w[..., None, None], 1, 3)  # (K, 2j, 2a, L)
    X1 = Qw @ g[:, None]  # (K, 2j, 2a, 2b)
    dJ = X1 + np.swapaxes(X1, 2, 3)
    v = g @ Jbar  # (K, L, 2): Jbar g
    HJH = mm(mm(Hs, Jbar[:, None]), Hs)
    J2nd = 2.0 * ((HJH + f.obs.third_contracted(f.X[1:], v, f._offs))
                  * w[..., None, None]).sum(axis=1)
    if f.has_dR:
        Hv = (Hs @ v[..., None])[..., 0]
        gw = -dR * (w * w)[..., None]
        dJ += np.einsum("tlj,tla,tlb->tjab", gw, g, g)
        alpha = np.einsum("tla,tla->tl", g, v)
        c2 = 2.0 * f.obs.distance_coeff
        # d^2 (1/R) = 2 dR dR^T / R^3 - d^2 R / R^2
        Hw = 2.0 * (dR[..., :, None] * dR[..., None, :]) * (w**3)[..., None, None]
        Hw[..., 0, 0] -= c2 * w * w
        Hw[..., 1, 1] -= c2 * w * w
        cov = f.obs.landmark_covariances
        if cov is not None:
            # d^2 (h Sigma h^T) = 2 (Hess Sigma Hess + sum_a (Sigma h)_a d^3 h / dp_a)
            Sg = cov[f.obs.row_landmarks]  # (L, 2, 2), one per row
            d2R = np.matmul(np.matmul(Hs, Sg), Hs)
            d2R += f.obs.third_contracted(f.X[1:], np.einsum("lij,tlj->tli", Sg, g), f._offs)
            Hw -= (2.0 * w * w)[..., None, None] * d2R
        cross = np.einsum("tlj,tlk->tjk", gw, Hv)
        J2nd += np.einsum("tl,tljk->tjk", alpha, Hw) + 2.0 * (cross + np.swapaxes(cross, 1, 2))
    dJb = np.zeros((K, 5, 2, 2))
    dJb[:, 3:] = dJ
    Tn, Ttn, Yn = T[:, None], Tt[:, None], Y[:, None]
    dT = -mm(mm(Tn, mm(_SYM_BASIS5[None], J[:, None]) + mm(Pm[:, None], dJb)), Tn)
    dY = mm(mm(Tn, _SYM_BASIS5[None]), Ttn) - mm(mm(Yn, dJb), Yn)
    Gm = mm(mm(Tt, Lam)[:, None], dT)  # (K, 5b, 2, 2)
    Fm = mm(YL[:, None], dY)
    M = np.empty((K, 5, 5))
    # rows (P11, P22, P12) of M: 2 (Gm_00, Gm_11, Gm_01 + Gm_10)
    M[:, :3] = np.swapaxes(Gm.reshape(K, 5, 4) @ _GM_ROWS, 1, 2)
    # M2[t, a, b] = tr(Fm_b dJ_a) = sum_ij Fm_b[i, j] dJ_a[i, j]  (dJ_a symmetric), a = x directions
    M[:, 3:] = dJ.reshape(K, 2, 4) @ np.swapaxes(Fm.reshape(K, 5, 4), 1, 2)
    M[:, 3:] *= -2.0
    M[:, 3:, 3:] += J2nd
    # only sym(M) enters the quadratic form z^T M z
    M += np.swapaxes(M, 1, 2)
    M *= 0.5
    # Jacobian of Y_{t+1} coords (Y11, Y22, Y12) w.r.t. (P coords, x_{t+1})
    Fj = dY.reshape(K, 5, 4)[:, :, (0, 3, 1)].transpose(0, 2, 1)  # (K, 3, 5)
    return M, np.ascontiguousarray(Fj)


def tlqg_hessian(f: Any) -> np.ndarray:
    """Compute the exact T-LQG Hessian from the tape and adjoints of a :class:`PlanFunctions`.

    The dense ``N x N`` matrix ``sum_t Z_t^T sym(M_t) Z_t (+ 2 kron(I, W))`` of the stage
    terms of :func:`tlqg_stage_hessians` (O(K^2) memory, O(K^3) to factor): for the
    quasi-Newton ``lin_aware`` Hessian, the dense Newton system and the tests.  The interior
    point on T-LQG uses :class:`og_planner.core.planning.stagewise.StagewiseNewtonSystem` instead.

    Parameters
    ----------
    f : PlanFunctions
        T-LQG on the 2-D single integrator, with its forward pass (``_tape``, ``_J2``,
        observation derivatives) and reverse pass (``_lam``, ``_Jbar``) at the same point.

    Returns
    -------
    ndarray, shape (K n_u, K n_u)
    """
    K, N = f.K, f.n_vars
    M, Fj = tlqg_stage_hessians(f)
    Z = _position_sensitivities(f)
    FxD = Fj[:, :, 3:] @ Z[:, 3:]  # (K, 3, N)
    Fp = Fj[:, :, :3]
    # S_0 = 0 (P_0 is fixed), S_{t+1} = Fp_t S_t + FxD_t
    S = Z[:, :3]
    if K > 1:
        S[1] = FxD[0]
    for t in range(2, K):
        np.matmul(Fp[t - 1], S[t - 1], out=S[t])
        S[t] += FxD[t - 1]
    Zf = Z.reshape(-1, N)
    Hmat = Zf.T @ (M @ Z).reshape(-1, N)
    Hmat += Hmat.T
    Hmat *= 0.5
    if f.has_W:
        Hmat += 2.0 * np.kron(np.eye(K), f.W)
    return Hmat


def _position_sensitivities(f: Any) -> np.ndarray:
    """``Z`` with the constant position sensitivities ``dx_{t+1}/dU`` filled in."""
    if getattr(f, "_Ztpl", None) is None:
        K, N = f.K, f.n_vars
        Z = np.zeros((K, 5, N))
        for t in range(K):  # x_{t+1} = x_0 + sum_{s <= t} u_s
            Z[t, 3, 0 : 2 * t + 2 : 2] = 1.0
            Z[t, 4, 1 : 2 * t + 2 : 2] = 1.0
        f._Ztpl = Z
    return f._Ztpl.copy()
