"""Stage-wise Newton step of the T-LQG interior point: a backward Riccati recursion, O(K).

The interior point of :mod:`og_planner.core.ipm` needs, at every iteration, the solution of

    (H + D + delta I) dU = rhs,                                                     (N1)

with ``H = sum_t Z_t^T sym(M_t) Z_t + 2 kron(I, W)`` the exact single-shooting Hessian of
T-LQG on the 2-D single integrator (:func:`og_planner.core.hessian.tlqg_stage_hessians`),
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
Nothing of size ``N x N`` or ``(K+1) x N`` is formed: the constraint Jacobian is kept as
the ``K`` control-ball gradients and the goal gradient ``b``.

No rclpy import here (numpy only).
"""

from __future__ import annotations

import math
import time
from typing import Any, Optional

import numpy as np

from .ipm import DeadlineError

__all__ = ["StagewiseNewtonSystem"]

#: Stages between two looks at the clock inside a recursion.
_CLOCK_EVERY = 64


class StagewiseNewtonSystem:
    """Newton system (N1) of the T-LQG interior point, solved by the Riccati recursion (R1-R3).

    Implements the Newton-system protocol of :func:`og_planner.core.ipm.ipm_minimize`
    (``linearize``, ``jac``, ``jac_t``, ``assemble``, ``factor``, ``solve``) for the scaled
    constraints of :class:`og_planner.core.optimizer._BallConstraints`
    (``c_t = 1 - ||u_t||^2 / r_u^2``, ``c_goal = 1 - ||x_K - x_g||^2 / r_g^2``).

    Parameters
    ----------
    funcs : PlanFunctions
        T-LQG on the 2-D single integrator (``funcs.hess_stages``).
    scale : float
        The objective is ``funcs.fun / scale``.
    deadline : float, optional
        ``time.perf_counter()`` value; the recursions raise
        :class:`~og_planner.core.ipm.DeadlineError` once it has passed.
    """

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
        self._GT = np.swapaxes(self._G, 1, 2)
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
        """Set the barrier terms of (N2) for multipliers ``lam`` and ``sig = lam / c``."""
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
        self._Rl = list(zip(R[:, 0, 0].tolist(), (0.5 * (R[:, 0, 1] + R[:, 1, 0])).tolist(),
                            R[:, 1, 1].tolist()))
        b = self._b
        self._QK = sig[-1] * np.outer(b, b) + (2.0 * self.irg2 * lam[-1]) * np.eye(2)
        self._fact = None

    def _clock(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise DeadlineError

    def factor(self, delta: float) -> bool:
        """Riccati recursion (R1-R3) for ``H + D + delta I``; False if it is not positive definite.

        Parameters
        ----------
        delta : float
            Inertia correction added to every ``R_t``.

        Returns
        -------
        bool
            All pivots ``Quu_t`` are positive definite (their Cholesky factorizations exist).
        """
        K, G, GT, M = self.K, self._G, self._GT, self._M
        Rl = self._Rl
        V = np.zeros((5, 5))
        V[3:, 3:] = self._QK
        Ls: list = [None] * K  # L_t = Vw_t B Quu_t^{-1}
        Qis: list = [None] * K
        clock = self.deadline is not None
        for t in range(K - 1, -1, -1):
            if clock and not t % _CLOCK_EVERY:
                self._clock()
            Vw = GT[t] @ (V @ G[t])
            Vw += M[t]
            (q11, q12), (q21, q22) = Vw[3:, 3:].tolist()
            r11, r12, r22 = Rl[t]
            q11 += r11 + delta
            q22 += r22 + delta
            q12 = 0.5 * (q12 + q21) + r12
            # 2 x 2 Cholesky: the pivot tests of LAPACK's dpotrf
            s22 = q22 - q12 * q12 / q11 if q11 > 0.0 else -1.0
            if not (s22 > 0.0 and math.isfinite(s22)):
                self._fact = None
                return False
            idet = 1.0 / (q11 * s22)
            Qinv = np.array(((q22 * idet, -q12 * idet), (-q12 * idet, q11 * idet)))
            vb = Vw[:, 3:]
            L = vb @ Qinv
            V = Vw - L @ vb.T
            Ls[t] = L
            Qis[t] = Qinv
        L = np.array(Ls)  # (K, 5, 2)
        Lt = np.swapaxes(L, 1, 2)
        # closed loop s_{t+1} = Acl_t s_t + G_t B k_t with du_t = k_t - L_t^T s_t
        Acl = G.copy()
        Acl -= G[:, :, 3:] @ Lt
        self._fact = (L, Lt, np.array(Qis), Acl)
        return True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve (N1) for ``rhs`` with the last successful :meth:`factor`.

        The affine terms run backward as ``v_t = Acl_t^T v_{t+1} + L_t rhs_t`` and the state
        forward as ``s_{t+1} = Acl_t s_t + G_t B k_t``, each a product with one matrix per
        stage (homogeneous coordinates).
        """
        if self._fact is None:
            raise RuntimeError("factor() has not succeeded at this point")
        L, Lt, Qi, Acl = self._fact
        K, G = self.K, self._G
        r = rhs.reshape(K, 2)
        clock = self.deadline is not None
        # backward: [v_t; 1] = [[Acl_t^T, L_t r_t], [0, 1]] [v_{t+1}; 1]
        aug = np.zeros((K, 6, 6))
        aug[:, :5, :5] = np.swapaxes(Acl, 1, 2)
        aug[:, :5, 5] = (L @ r[:, :, None])[..., 0]
        aug[:, 5, 5] = 1.0
        vs = [None] * K  # v_{t+1}
        v = np.zeros(6)
        v[5] = 1.0
        for t in range(K - 1, -1, -1):
            if clock and not t % _CLOCK_EVERY:
                self._clock()
            vs[t] = v
            v = aug[t] @ v
        vnext = np.array(vs)[:, :5]
        # k_t = Quu_t^{-1} (rhs_t - B^T G_t^T v_{t+1})
        kff = (Qi @ (r - np.einsum("tij,ti->tj", G[:, :, 3:], vnext))[:, :, None])[..., 0]
        # forward: [s_{t+1}; 1] = [[Acl_t, G_t B k_t], [0, 1]] [s_t; 1]
        aug[:, :5, :5] = Acl
        aug[:, :5, 5] = (G[:, :, 3:] @ kff[:, :, None])[..., 0]
        ss = [None] * K  # s_t
        s = np.zeros(6)
        s[5] = 1.0
        for t in range(K):
            if clock and not t % _CLOCK_EVERY:
                self._clock()
            ss[t] = s
            s = aug[t] @ s
        st = np.array(ss)[:, :5]
        du = kff - (Lt @ st[:, :, None])[..., 0]
        return du.reshape(-1)
