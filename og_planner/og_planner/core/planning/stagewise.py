"""Stage-wise Newton step of the T-LQG interior point: a backward Riccati recursion, O(K).

The interior point of :mod:`og_planner.core.planning.ipm` needs, at every iteration, the solution of

    (H + D + delta I) dU = rhs,                                                     (N1)

with ``H = sum_t Z_t^T sym(M_t) Z_t + 2 kron(I, W)`` the exact single-shooting Hessian of
T-LQG on the 2-D single integrator (:func:`og_planner.core.planning.hessian.tlqg_stage_hessians`),
``D = -sum_i lam_i Hess c_i + A^T diag(lam / c) A`` the barrier terms of the ``K`` control
balls and the goal ball, and ``delta`` the inertia correction.  ``H`` is dense in ``U``
(``N = 2K``): factoring it costs O(K^3) time and O(K^2) memory.  But ``Z_t``, the
sensitivities of the stage variables ``w_t = (Y_t coords, x_{t+1})`` (``Y_t = P^+_t``, 3
coords; ``x_{t+1}`` the position), obey a linear recursion::

    dY_{t+1} = Fp_t dY_t + Fx_t dx_{t+1},    dx_{t+1} = dx_t + du_t,    dY_0 = 0, dx_0 = 0,

so (N1) is the stationarity system of a time-varying LQ problem (Dunn & Bertsekas 1989,
"Efficient dynamic programming implementations of Newton's method for unconstrained
optimal control problems", JOTA 63; the DDP / iLQG backward pass of van den Berg, Patil &
Alterovitz, IJRR 2012, without its approximation: the second-order terms of the dynamics
are in ``M_t``)::

    min  sum_t [ 1/2 w_t^T M_t w_t + 1/2 du_t^T R_t du_t - rhs_t^T du_t ] + 1/2 dx_K^T Q_K dx_K
    s.t. s_t = (dY_t, dx_t),  w_t = s_t + B du_t,  s_{t+1} = G_t w_t,                  (N2)

with ``B = [0; I_2]``, ``G_t = [[Fp_t, Fx_t], [0, I_2]]``, ``R_t = 2 W + 2 lam_t / r_u^2 I +
sig_t a_t a_t^T + delta I`` (control ball ``t``: ``a_t = -2 u_t / r_u^2``, ``sig = lam / c``),
and the goal terms as a terminal cost ``Q_K = 2 lam_g / r_g^2 I + sig_g b b^T`` (``b = -2
(x_K - x_g) / r_g^2``; the goal row of ``A`` is dense in ``U`` but only through ``x_K``).
The backward Riccati recursion (``V_K = diag(0, Q_K)``)::

    Vw_t   = M_t + G_t^T V_{t+1} G_t                                               (R1)
    Quu_t  = B^T Vw_t B + R_t,     L_t = Vw_t B Quu_t^{-1}                         (R2)
    V_t    = Vw_t - L_t B^T Vw_t                                                    (R3)

factors (N1) in O(K): it is a block LDL^T factorization of ``H + D + delta I`` eliminating
``du_{K-1}, ..., du_0`` in turn, so the pivots ``Quu_t`` are all positive definite iff the
matrix is (what the inertia correction asks, exactly as a dense Cholesky does).  A
right-hand side then costs one backward pass for the affine terms and one forward rollout::

    vw_t = G_t^T v_{t+1},  k_t = Quu_t^{-1} (rhs_t - B^T vw_t),  v_t = vw_t + Vw_t B k_t
    du_t = k_t - Quu_t^{-1} B^T Vw_t s_t,     s_{t+1} = G_t (s_t + B du_t)

and reuses the factorization (the second-order correction is a second right-hand side).

Blocks.  A Python-level step costs about ten numpy calls whatever its size, so the stages
are condensed into blocks of ``m = 8`` (the last block takes the rest) and (R1-R3) runs
over blocks: with ``y = (s_t0, du_t0, ..., du_{t0+m-1})`` (5 + 2m numbers), the stage
variables of the block are ``w_{t0+j} = E_j y`` (``E_0 = [I, B, 0..]``, ``E_{j+1} = G E_j +
B e_{j+1}``) and ``s_{t0+m} = C y``, so, batched over all blocks once per iteration::

    Q0_b = sum_j E_j^T M_{t0+j} E_j + blockdiag(0, R_t0, ..., R_{t0+m-1})          (B1)

and, per block backward from ``V = diag(0, Q_K)``::

    Q = Q0_b + C^T V C,  Quu = Q[u, u] + delta I  (Cholesky, 2m x 2m),
    V <- Q[s, s] - Q[s, u] Quu^{-1} Q[u, s]                                         (B2)

(B2) is (R1-R3) applied to ``m`` stages at once: the block pivot ``Quu`` is positive
definite iff the ``m`` stage pivots it condenses are, so the inertia decision is unchanged,
and the cost is ``K / m`` LAPACK Cholesky factorizations of 16 x 16 matrices.
Nothing of size ``N x N`` or ``(K+1) x N`` is formed: the constraint Jacobian is kept as
the ``K`` control-ball gradients and the goal gradient ``b``.

No rclpy import here (numpy only).
"""

from __future__ import annotations

import time
from typing import Any, Optional

import numpy as np
from scipy.linalg import lapack

from og_planner.core.planning.ipm import DeadlineError

__all__ = ["StagewiseNewtonSystem"]

_potrf, _potrs = lapack.dpotrf, lapack.dpotrs


class StagewiseNewtonSystem:
    """Newton system (N1) of the T-LQG interior point, solved by the Riccati recursion (R1-R3).

    Implements the Newton-system protocol of :func:`og_planner.core.planning.ipm.ipm_minimize`
    (``linearize``, ``jac``, ``jac_t``, ``assemble``, ``factor``, ``solve``) for the scaled
    constraints of :class:`og_planner.core.planning.ball_constraints.BallConstraints`
    (``c_t = 1 - ||u_t||^2 / r_u^2``, ``c_goal = 1 - ||x_K - x_g||^2 / r_g^2``).

    Parameters
    ----------
    funcs : PlanFunctions
        T-LQG on the 2-D single integrator (``funcs.hess_stages``).
    scale : float
        The objective is ``funcs.fun / scale``.
    deadline : float, optional
        ``time.perf_counter()`` value; the recursions raise
        :class:`~og_planner.core.planning.ipm.DeadlineError` once it has passed (checked once per
        block).

    Attributes
    ----------
    block : int
        Stages per block of (B1-B2) (8: the recursion takes ``K / 8`` Python-level steps,
        each a 16 x 16 Cholesky; 1 would be the plain stage recursion (R1-R3)).
    """

    block = 8

    def __init__(self, funcs: Any, scale: float, deadline: Optional[float] = None) -> None:
        if not (funcs.has_hessian and funcs.objective == "tlqg"):
            raise ValueError("the stage-wise Newton system needs T-LQG on the 2-D single "
                             "integrator")
        self.f = funcs
        self.K = K = funcs.K
        self.scale = float(scale)
        self.deadline = deadline
        self.iru2 = 1.0 / funcs.ru2
        self.irg2 = 1.0 / funcs.rg2
        self._W2 = 2.0 * funcs.W / self.scale if funcs.has_W else np.zeros((2, 2))
        self._G = np.zeros((K, 5, 5))
        self._G[:, 3, 3] = self._G[:, 4, 4] = 1.0
        self._z: Optional[np.ndarray] = None
        self._M: Optional[np.ndarray] = None
        self._fact: Optional[tuple] = None

    # -------------------------------------------------------------- constraints
    def linearize(self, z: np.ndarray) -> None:
        """Take ``z`` as the current iterate (constraint gradients; the Hessian lazily)."""
        self._z = z
        U = z.reshape(self.K, 2)
        self._a = (-2.0 * self.iru2) * U  # gradient of control ball t, stage t only
        xK = self.f.x0[:2] + U.sum(axis=0)
        self._b = (-2.0 * self.irg2) * (xK - self.f.goal)  # goal gradient w.r.t. x_K
        self._M = None
        self._fact = None

    def jac(self, d: np.ndarray) -> np.ndarray:
        """Return ``A d`` (``K + 1`` constraint directional derivatives)."""
        D = d.reshape(self.K, 2)
        out = np.empty(self.K + 1)
        out[:-1] = np.einsum("ti,ti->t", self._a, D)
        out[-1] = float(self._b @ D.sum(axis=0))
        return out

    def jac_t(self, v: np.ndarray) -> np.ndarray:
        """Return ``A^T v``."""
        out = self._a * v[:-1, None]
        out += v[-1] * self._b
        return out.reshape(-1)

    # ------------------------------------------------------------------ Newton
    def assemble(self, lam: np.ndarray, sig: np.ndarray) -> None:
        """Set the barrier terms of (N2) for multipliers ``lam`` and ``sig = lam / c``.

        Also condenses the stages into blocks of :attr:`block` (the block terms (B1) of the
        module notes; batched over blocks, independent of ``delta``).
        """
        if self._M is None:
            M, F = self.f.hess_stages(self._z)
            self._M = M / self.scale
            self._G[:, :3, :] = F
        a = self._a
        R = sig[:-1, None, None] * (a[:, :, None] * a[:, None, :])
        diag = 2.0 * self.iru2 * lam[:-1]
        R[:, 0, 0] += diag
        R[:, 1, 1] += diag
        R += self._W2
        R = 0.5 * (R + np.swapaxes(R, 1, 2))
        b = self._b
        self._QK = sig[-1] * np.outer(b, b) + (2.0 * self.irg2 * lam[-1]) * np.eye(2)
        K, m = self.K, self.block
        nb, rem = divmod(K, m)
        blocks = []
        if nb:
            Q0, C = self._block_terms(0, nb, m, R)
            blocks += [(b * m, m, Q0[b], C[b]) for b in range(nb)]
        if rem:
            Q0, C = self._block_terms(nb * m, 1, rem, R)
            blocks.append((nb * m, rem, Q0[0], C[0]))
        self._blocks = blocks
        self._fact = None

    def _block_terms(self, t0: int, nb: int, m: int, R: np.ndarray) -> tuple:
        """Block terms (B1) of ``nb`` blocks of ``m`` stages from stage ``t0`` (batched).

        Returns
        -------
        Q0 : ndarray, shape (nb, 5 + 2m, 5 + 2m)
            ``sum_j E_j^T M_j E_j + blockdiag(0, R_j)`` in ``y = (s, du_0..du_{m-1})``.
        C : ndarray, shape (nb, 5, 5 + 2m)
            ``s_next = C y``.
        """
        idx = t0 + np.arange(nb)[:, None] * m + np.arange(m)  # (nb, m) stage numbers
        G, M = self._G[idx], self._M[idx]
        n = 5 + 2 * m
        E = np.zeros((nb, 5, n))
        E[:, :, :5] = np.eye(5)
        Q0 = np.zeros((nb, n, n))
        for j in range(m):
            if j:
                E = G[:, j - 1] @ E
            E[:, 3, 5 + 2 * j] += 1.0
            E[:, 4, 6 + 2 * j] += 1.0
            Q0 += np.swapaxes(E, 1, 2) @ (M[:, j] @ E)
            Q0[:, 5 + 2 * j: 7 + 2 * j, 5 + 2 * j: 7 + 2 * j] += R[idx[:, j]]
        Q0 = 0.5 * (Q0 + np.swapaxes(Q0, 1, 2))
        return Q0, G[:, m - 1] @ E

    def _clock(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise DeadlineError

    def factor(self, delta: float) -> bool:
        """Block Riccati recursion (B2) for ``H + D + delta I``; False if not positive definite.

        Parameters
        ----------
        delta : float
            Inertia correction added to every ``R_t``.

        Returns
        -------
        bool
            All block pivots ``Quu_b`` are positive definite (LAPACK's Cholesky succeeds),
            which holds iff ``H + D + delta I`` is.
        """
        V = np.zeros((5, 5))
        V[3:, 3:] = self._QK
        facts: list = [None] * len(self._blocks)
        clock = self.deadline is not None
        for i in range(len(self._blocks) - 1, -1, -1):
            if clock:
                self._clock()
            _, m, Q0, C = self._blocks[i]
            Q = Q0 + C.T @ V @ C
            Quu = Q[5:, 5:]
            if delta:
                Quu = Quu + delta * np.eye(2 * m)
            L, info = _potrf(Quu, lower=1)
            if info != 0:
                self._fact = None
                return False
            Qus = Q[5:, :5]
            X, _ = _potrs(L, Qus, lower=1)
            V = Q[:5, :5] - Qus.T @ X
            V = 0.5 * (V + V.T)
            facts[i] = (L, X, Qus)
        self._fact = facts
        return True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve (N1) for ``rhs`` with the last successful :meth:`factor`.

        One backward pass over the blocks for the affine terms, one forward rollout.
        """
        if self._fact is None:
            raise RuntimeError("factor() has not succeeded at this point")
        r = rhs.reshape(-1)
        blocks, facts = self._blocks, self._fact
        ks: list = [None] * len(blocks)
        v = np.zeros(5)
        clock = self.deadline is not None
        for i in range(len(blocks) - 1, -1, -1):
            if clock:
                self._clock()
            t0, m, _, C = blocks[i]
            L, _, Qus = facts[i]
            q = v @ C  # C^T v
            k, _ = _potrs(L, q[5:] - r[2 * t0: 2 * (t0 + m)], lower=1)
            ks[i] = k
            v = q[:5] - k @ Qus
        du = np.empty(self.K * 2)
        s = np.zeros(5)
        for i, (t0, m, _, C) in enumerate(blocks):
            X = facts[i][1]
            d = -(X @ s) - ks[i]
            du[2 * t0: 2 * (t0 + m)] = d
            s = C[:, :5] @ s + C[:, 5:] @ d
        return du
