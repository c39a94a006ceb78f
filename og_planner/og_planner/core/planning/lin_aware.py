"""Linearization-aware T-LQG objective: measurement information over the closed-loop spread.

The T-LQG objective (paper Problem 3, eq. riccati) counts the information
``J_t = H(x^p_t)^T R^{-1} H(x^p_t)`` of the measurement model linearized at the nominal
point.  In execution the true state is spread around the nominal: by the estimation error
(``P``) and by the LQR-controlled deviation of the estimate from the nominal.  Near a
range landmark the Jacobian turns at a rate ``1/r``, so the information that the plan
counts on is not there (``docs/LINEARIZATION_AWARE.md``).

This module evaluates ``J_t`` over the distribution of the true state
``x_t ~ N(x^p_t, Sigma_t)`` instead.  With ``e_t = x_t - x_hat_t`` and
``d_t = x_hat_t - x^p_t`` (uncorrelated in the linear-Gaussian closed loop) and the
tracker's feedback ``u_t = u^p_t - L_t d_t`` (:func:`og_planner.core.planning.feedback.lqr_gains`,
the default weights of the tracker and the Monte Carlo), for ``t = 1..K``::

    P^-_t      = A P^+_{t-1} A^T + G Sigma_w G^T                    (eq. LA-1)
    D^-_t      = F_{t-1} D^+_{t-1} F_{t-1}^T,  F_t = A - B L_t,  D^+_0 = 0   (eq. LA-2)
    Sigma_t    = P^-_t + D^-_t                                      (eq. LA-3)
    J_t        = information of h over N(x^p_t, Sigma_t)            (eq. LA-4 / LA-5)
    P^+_t      = (I + P^-_t J_t)^{-1} P^-_t                         (eq. LA-6)
    D^+_t      = D^-_t + P^-_t - P^+_t      (Cov K nu = K S K^T)    (eq. LA-7)

    objective  = sum_{t=1}^K tr P^+_t  (+ sum u^T W u)

Two constructions of ``J_t`` (quadrature nodes ``chi_j = m + L xi_j``, ``L L^T = Sigma``'s
position block, weights ``w_j > 0`` with ``sum w xi = 0``, ``sum w xi xi^T = I``):

``slr`` - statistical linear regression (the unscented / sigma-point linearization;
Lefebvre et al. 2002, Arasaratnam & Haykin 2007)::

    M     = sum_j w_j y_j xi_j^T,   y_j = h(chi_j)
    Hbar  = Cov(h, x)^T Sigma^{-1} = M L^{-1}                       (eq. LA-4a)
    Omega = Cov(h) - Hbar Sigma Hbar^T = Cov_w(y) - M M^T   (>= 0)  (eq. LA-4b)
    J_t   = Hbar^T (E[R] + Omega)^{-1} Hbar                         (eq. LA-4c)

The regression residual ``Omega`` acts as extra measurement noise: near a landmark the
information shrinks.

``efim`` - expected Fisher information (the information term of the posterior Cramér-Rao
bound, Tichavský, Muravchik & Nehorai 1998)::

    J_t   = E[ H(x)^T R(x)^{-1} H(x) ]  = sum_j w_j H(chi_j)^T R(chi_j)^{-1} H(chi_j)   (eq. LA-5)

Quadratures: ``gh`` - the 3 x 3 Gauss-Hermite product rule (nodes ``0, +-sqrt 3``,
weights ``2/3, 1/6``; exact for polynomials of degree 5 in each coordinate); ``ut`` - the
unscented transform with ``kappa = 3 - n = 1`` (``2 n + 1 = 5`` points, Julier & Uhlmann).

As ``Sigma -> 0`` both constructions tend to ``H(x^p)^T R^{-1} H(x^p)``, i.e. T-LQG.

Gradients are exact (reverse mode through eqs. LA-1..LA-7, the regression and the
Cholesky factor; Murray 2016 for the Cholesky adjoint ``Sbar = sym(L^{-T} Phi(L^T Lbar)
L^{-1})``).  The motion model must have constant Jacobians with the identity dynamics of
the paper (the 2-D single integrator): then ``F_t`` does not depend on the plan.

No rclpy import here (numpy only).
"""

from __future__ import annotations

import time
from typing import Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.ipm import DeadlineError
from og_planner.core.planning.feedback import (
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    lqr_gains,
    resolve_weight,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.gramian import information_vjp
from og_planner.core.estimation.regression import (
    DEFAULT_QUADRATURE,
    node_measurements,
    position_nodes,
    quadrature_rule,
    statistical_regression,
)

__all__ = ["CONSTRUCTIONS", "DEFAULT_CONSTRUCTION", "check_construction", "LinAwareModel"]

#: Constructions of the information over the spread (see the module docstring).
CONSTRUCTIONS = ("slr", "efim")
#: The construction of the ``lin_aware`` objective (chosen by measurement,
#: ``docs/LINEARIZATION_AWARE.md``).
DEFAULT_CONSTRUCTION = "slr"


def check_construction(construction: str, quadrature: str) -> Tuple[str, str]:
    """Validate a construction and a quadrature name (``ProblemError`` naming the field)."""
    if construction not in CONSTRUCTIONS:
        raise ProblemError.for_field("construction", construction,
                                     f"unknown construction; expected one of {CONSTRUCTIONS}")
    quadrature_rule(quadrature)
    return construction, quadrature


def _chol2(S: np.ndarray) -> np.ndarray:
    a = S[0, 0]
    if not a > 0.0:
        raise np.linalg.LinAlgError("spread covariance not positive definite")
    l11 = np.sqrt(a)
    l21 = S[1, 0] / l11
    q = S[1, 1] - l21 * l21
    if not q > 0.0:
        raise np.linalg.LinAlgError("spread covariance not positive definite")
    return np.array([[l11, 0.0], [l21, np.sqrt(q)]])


def _inv(A: np.ndarray) -> np.ndarray:
    """Inverse; closed form for 2 x 2 (numpy's call overhead dominates at this size)."""
    if A.shape == (2, 2):
        a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        idet = 1.0 / (a * d - b * c)
        return np.array([[d * idet, -b * idet], [-c * idet, a * idet]])
    return np.linalg.inv(A)


def _chol_vjp(Lc: np.ndarray, Linv: np.ndarray, Lbar: np.ndarray) -> np.ndarray:
    """Adjoint of ``L = chol(S)``: ``sym(L^{-T} Phi(L^T tril(Lbar)) L^{-1})`` (Murray 2016).

    ``Phi`` keeps the lower triangle and halves the diagonal.
    """
    l11, l21, l22 = Lc[0, 0], Lc[1, 0], Lc[1, 1]
    b11, b21, b22 = Lbar[0, 0], Lbar[1, 0], Lbar[1, 1]
    # X = Phi(L^T tril(Lbar)); L^T = [[l11, l21], [0, l22]]
    X = np.array([[0.5 * (l11 * b11 + l21 * b21), 0.0], [l22 * b21, 0.5 * l22 * b22]])
    Sb = Linv.T @ X @ Linv
    return 0.5 * (Sb + Sb.T)


class LinAwareModel:
    """Forward recursion (eqs. LA-1..LA-7) and its exact adjoint for one problem.

    Parameters
    ----------
    problem : PlanningProblem
        Validated problem with the identity dynamics (single integrator).
    construction : {"slr", "efim"}, optional
    quadrature : {"gh", "ut"}, optional
    lqr_state_weight, lqr_control_weight : sequence of float, optional
        The tracker's LQR weights (default: the tracker's and the Monte Carlo's defaults).

    Raises
    ------
    ProblemError
        Unknown names, or a motion model without identity dynamics (field ``objective``).

    Attributes (after :meth:`forward`)
    ----------------------------------
    P_post, D_post, Sigma : ndarray, shape (K + 1, n, n)
        ``P^+_t``, ``D^+_t`` and ``Sigma_t`` (index 0: the prior, 0, the prior).
    J : ndarray, shape (K + 1, 2, 2)
        Position information ``J_t`` (index 0 unused, zero).
    """

    def __init__(self, problem: PlanningProblem, construction: str = DEFAULT_CONSTRUCTION,
                 quadrature: str = DEFAULT_QUADRATURE,
                 lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                 lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT) -> None:
        self.construction, self.quadrature = check_construction(construction, quadrature)
        motion = problem.motion()
        if not getattr(motion, "identity_dynamics", False):
            raise ProblemError.for_field(
                "objective", "lin_aware",
                f"needs identity dynamics (single integrator), not {motion.name}")
        self.obs = problem.observation()
        self.K = K = int(problem.horizon)
        self.n = n = motion.n_x
        eye = np.eye(n)
        Wx = resolve_weight(lqr_state_weight, n, "lqr_state_weight")
        Wu = resolve_weight(lqr_control_weight, motion.n_u, "lqr_control_weight")
        gains = lqr_gains([eye] * K, [eye] * K, Wx, Wu)
        self.F = np.array([eye - L for L in gains])  # F_t = A - B L_t, t = 0..K-1
        self.P0 = 0.5 * (problem.initial_covariance + problem.initial_covariance.T)
        self.Qw = 0.5 * (problem.process_noise + problem.process_noise.T)
        self.xi, self.w = quadrature_rule(self.quadrature)
        self.bearing = self.obs.kind == "bearing"
        self.has_dR = self.obs.distance_coeff != 0.0

    # ------------------------------------------------------------------ forward
    def _information(self, x: np.ndarray, S: np.ndarray, tape: dict) -> np.ndarray:
        Lc = _chol2(S)
        Linv = _inv(Lc)
        Xs = position_nodes(x, Lc, self.xi)
        w = self.w
        if self.construction == "efim":
            Hs, Hess, Rs, dR = self.obs.derivatives(Xs)
            tape.update(Lc=Lc, Linv=Linv, Hs=Hs, Hess=Hess, Rs=Rs, dR=dR)
            Hw = Hs / Rs[..., None]
            return np.einsum("j,jla,jlb->ab", w, Hw, Hs)
        Hs, Rs = self.obs.jacobians(Xs)
        dR = (2.0 * self.obs.distance_coeff) * (Xs[:, None, :2] - self.obs.landmarks[None])
        tape.update(Lc=Lc, Linv=Linv, Hs=Hs, Rs=Rs, dR=dR)
        y = node_measurements(self.obs, Xs, x)
        _, M, Dy, Om = statistical_regression(y, self.xi, w)
        Re = np.diag(w @ Rs) + Om
        N = M @ Linv
        G = np.linalg.solve(Re, N)
        tape.update(M=M, Dy=Dy, N=N, G=G, Re=Re)
        J2 = N.T @ G
        return 0.5 * (J2 + J2.T)

    def forward(self, X: np.ndarray, deadline: Optional[float] = None) -> float:
        """``sum_{t=1}^K tr P^+_t`` along the nominal states ``X`` (shape ``(K + 1, n)``).

        ``deadline``: a ``time.perf_counter()`` value after which the pass raises
        :class:`~og_planner.core.planning.ipm.DeadlineError` (None: no limit).
        """
        K, n = self.K, self.n
        eye = np.eye(n)
        P = np.empty((K + 1, n, n))
        D = np.zeros((K + 1, n, n))
        Sig = np.empty((K + 1, n, n))
        J = np.zeros((K + 1, 2, 2))
        P[0] = Sig[0] = self.P0
        tapes = [None] * (K + 1)
        total = 0.0
        for t in range(1, K + 1):
            if deadline is not None and not t % 32 and time.perf_counter() > deadline:
                raise DeadlineError
            Pm = P[t - 1] + self.Qw
            Dm = self.F[t - 1] @ D[t - 1] @ self.F[t - 1].T
            Sg = Pm + Dm
            tape = {"Pm": Pm}
            J2 = self._information(X[t], Sg[:2, :2], tape)
            Jf = np.zeros((n, n))
            Jf[:2, :2] = J2
            T = _inv(eye + Pm @ Jf)
            Y = T @ Pm
            Y = 0.5 * (Y + Y.T)
            tape.update(T=T)
            P[t], D[t], Sig[t], J[t] = Y, Dm + Pm - Y, Sg, J2
            tapes[t] = tape
            total += float(np.trace(Y))
        self.P_post, self.D_post, self.Sigma, self.J = P, D, Sig, J
        self._tapes = tapes
        return total

    # ------------------------------------------------------------------ adjoint
    def _information_vjp(self, J2bar: np.ndarray, tape: dict) -> Tuple[np.ndarray, np.ndarray]:
        """``(xbar (2,), Sbar (2, 2))`` of ``<J2bar, J_t>``."""
        w, xi = self.w, self.xi
        Lc, Linv, Hs, Rs, dR = tape["Lc"], tape["Linv"], tape["Hs"], tape["Rs"], tape["dR"]
        if self.construction == "efim":
            nJ = xi.shape[0]
            chibar = information_vjp(np.broadcast_to(J2bar, (nJ, 2, 2)), Hs, tape["Hess"], Rs,
                               dR if self.has_dR else None) * w[:, None]
        else:
            M, Dy, N, G = tape["M"], tape["Dy"], tape["N"], tape["G"]
            Nbar = 2.0 * G @ J2bar
            Rebar = -G @ J2bar @ G.T
            Rebar = 0.5 * (Rebar + Rebar.T)
            Mbar = -2.0 * Rebar @ M + Nbar @ Linv.T
            Lbar0 = -N.T @ Nbar @ Linv.T
            ybar = w[:, None] * (xi @ Mbar.T + 2.0 * Dy @ Rebar)
            chibar = np.einsum("jl,jli->ji", ybar, Hs)
            if self.has_dR:
                chibar += w[:, None] * np.einsum("l,jli->ji", np.diag(Rebar), dR)
        xbar = chibar.sum(axis=0)
        Lbar = chibar.T @ xi
        if self.construction != "efim":
            Lbar = Lbar + Lbar0
        return xbar, _chol_vjp(Lc, Linv, Lbar)

    def backward(self, deadline: Optional[float] = None) -> np.ndarray:
        """Adjoint ``d objective / d x^p_t`` of the last :meth:`forward`, shape ``(K + 1, n)``.

        ``deadline`` as for :meth:`forward`.
        """
        K, n = self.K, self.n
        eye = np.eye(n)
        xbar = np.zeros((K + 1, n))
        Pb = np.zeros((n, n))  # adjoint of P^+_t from step t + 1
        Db = np.zeros((n, n))  # adjoint of D^+_t
        for t in range(K, 0, -1):
            if deadline is not None and not t % 32 and time.perf_counter() > deadline:
                raise DeadlineError
            tape = self._tapes[t]
            T, Y = tape["T"], self.P_post[t]
            Yb = eye + Pb - Db
            Pmb = Db + T.T @ Yb @ T
            Dmb = Db.copy()
            Jb = -(Y @ Yb @ Y)
            Jb = 0.5 * (Jb + Jb.T)
            xb, Sb = self._information_vjp(Jb[:2, :2], tape)
            xbar[t, :2] = xb
            Pmb[:2, :2] += Sb
            Dmb[:2, :2] += Sb
            Pmb = 0.5 * (Pmb + Pmb.T)
            Db = self.F[t - 1].T @ Dmb @ self.F[t - 1]
            Pb = Pmb
        return xbar
