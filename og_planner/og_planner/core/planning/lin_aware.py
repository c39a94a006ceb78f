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
tracker's feedback ``u_t = u^p_t - L_t d_t`` (:func:`og_planner.core.planning.feedback.lqr_gains`
along the nominal path, ``A_t, B_t, G_t`` at ``(x^p_t, u^p_t)``, the default weights of the
tracker and the Monte Carlo), for ``t = 1..K``::

    P^-_t      = A_{t-1} P^+_{t-1} A_{t-1}^T + G_{t-1} Sigma_w G_{t-1}^T       (eq. LA-1)
    D^-_t      = F_{t-1} D^+_{t-1} F_{t-1}^T,  F_t = A_t - B_t L_t,  D^+_0 = 0   (eq. LA-2)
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

The heading.  Every observation row is ``h_i(x) = g_i(p) + c_i theta`` with a constant
``c_i`` (``ObservationModel.heading_jacobian``: -1 on a bearing relative to the heading,
else 0) and ``R_ii`` a function of the position ``p`` only.  Then the expectation over the
full state ``N(x^p, Sigma)`` needs the position marginal ``N(p^p, Sigma_pp)`` only: for
``efim`` ``H(x) = [dg/dp(p), c]`` and ``R(p)``; for ``slr`` (Stein's lemma, exact for a
Gaussian) ``Hbar = [E dg/dp, c]`` and ``Omega = Cov(g) - E[dg/dp] Sigma_pp E[dg/dp]^T``, the
position regression.  The same holds for the quadratures themselves, not only in the limit:
the 3-D product rule ``gh`` (27 nodes) and the 3-D ``ut`` with ``kappa = 3 - n = 0``
(lower-triangular ``L``, position first) project onto the 2-D rules used here, and the
linear heading term is integrated exactly, so the full-state regression equals the
position-node regression with the heading column appended (tested to 1e-11), as long as
no node's bearing wraps around (a spread that surrounds a beacon: then the regression of a
wrapped angle is ill-defined either way, and the position nodes, which keep the heading's
linear part out of the wrap, are the better behaved).  Hence the
nodes are position nodes (the heading held at its nominal value) and ``J_t`` is the
full-state ``Hbar^T (E[R] + Omega)^{-1} Hbar`` with the heading column: position, heading
and cross terms.  ``J_t`` depends on ``(p^p_t, Sigma_t,pp)`` only, so its adjoint has no
heading or heading-covariance component.  (Were ``h`` non-linear in the heading, the
nodes would have to cover it.)

Gradients are exact: reverse mode through eqs. LA-1..LA-7, the regression and the
Cholesky factor (Murray 2016 for the Cholesky adjoint ``Sbar = sym(L^{-T} Phi(L^T Lbar)
L^{-1})``) and, when the Jacobians depend on the plan (the unicycle), through ``A_t, G_t``
in eq. LA-1, through ``F_t = A_t - B_t L_t`` in eq. LA-2 and through the LQR Riccati
recursion of ``L_t`` (:meth:`~og_planner.core.planning.feedback.LQRRecursion.vjp`); the
caller maps ``(Abar, Bbar, Gbar)`` to the controls with
:meth:`~og_planner.core.models.motion_model.MotionModel.jacobian_vjp`.  With the identity
dynamics of the paper (the single integrator) ``F_t`` does not depend on the plan and the
gains are computed once.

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
    LQRRecursion,
    lqr_gains,
    resolve_weight,
)
from og_planner.core.models.observation_model import ObservationModel, wrap_angle
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.gramian import information_rows, information_vjp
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


def _node_values(obs: ObservationModel, Xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``h`` at the nodes ``Xs`` (J, n), shape (J, n_z); angular rows unwrapped around ``h(x)``.

    One kind of row without a heading: :func:`~og_planner.core.estimation.regression.
    node_measurements` (the paper's models, as before); otherwise the model's own rows
    (``range_bearing``, bearings relative to the heading) as ``h(x) + wrap(h(chi_j) - h(x))``
    on the angular rows.
    """
    if obs.heading_index is None and obs.kind != "range_bearing":
        return node_measurements(obs, Xs, x)
    y = obs.values(Xs)
    if obs.angular.any():
        y0 = obs.h(x)
        y = np.where(obs.angular, y0 + wrap_angle(y - y0), y)
    return y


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
        Validated problem (any motion and observation model).
    construction : {"slr", "efim"}, optional
    quadrature : {"gh", "ut"}, optional
    lqr_state_weight, lqr_control_weight : sequence of float, optional
        The tracker's LQR weights (default: the tracker's and the Monte Carlo's defaults).

    Raises
    ------
    ProblemError
        Unknown names or bad weights.

    Attributes (after :meth:`forward`)
    ----------------------------------
    P_post, D_post, Sigma : ndarray, shape (K + 1, n, n)
        ``P^+_t``, ``D^+_t`` and ``Sigma_t`` (index 0: the prior, 0, the prior).
    J : ndarray, shape (K + 1, m, m)
        Information ``J_t`` (index 0 unused, zero): its position block (``m = 2``) when ``h``
        does not depend on the heading, else the full state (``m = n``).
    F : ndarray, shape (K, n, n)
        ``F_t = A_t - B_t L_t`` (set at construction for identity dynamics).
    """

    def __init__(self, problem: PlanningProblem, construction: str = DEFAULT_CONSTRUCTION,
                 quadrature: str = DEFAULT_QUADRATURE,
                 lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                 lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT) -> None:
        self.construction, self.quadrature = check_construction(construction, quadrature)
        self.motion = motion = problem.motion()
        self.identity = bool(getattr(motion, "identity_dynamics", False))
        self.obs = problem.observation()
        self.K = K = int(problem.horizon)
        self.n = n = motion.n_x
        eye = np.eye(n)
        self.Wx = Wx = resolve_weight(lqr_state_weight, n, "lqr_state_weight")
        self.Wu = Wu = resolve_weight(lqr_control_weight, motion.n_u, "lqr_control_weight")
        if self.identity:
            gains = lqr_gains([eye] * K, [eye] * K, Wx, Wu)
            self.F = np.array([eye - L for L in gains])  # F_t = A - B L_t, t = 0..K-1
        self.P0 = 0.5 * (problem.initial_covariance + problem.initial_covariance.T)
        self.Qw = 0.5 * (problem.process_noise + problem.process_noise.T)
        self.xi, self.w = quadrature_rule(self.quadrature)
        self.has_dR = self.obs.has_noise_gradient
        # rows of the information: position (m = 2) or full state with the heading column
        self.m = information_rows(self.obs, np.zeros((self.obs.n_z, 2)), n).shape[-1]

    # ------------------------------------------------------------------ forward
    def _information(self, x: np.ndarray, S: np.ndarray, tape: dict) -> np.ndarray:
        """``J_t`` (m, m) over ``N(x[:2], S)`` (``S`` the 2 x 2 position block)."""
        Lc = _chol2(S)
        Linv = _inv(Lc)
        Xs = position_nodes(x, Lc, self.xi)
        w = self.w
        if self.construction == "efim":
            Hs, Hess, Rs, dR = self.obs.derivatives(Xs)
            Hm = information_rows(self.obs, Hs, self.n)
            tape.update(Lc=Lc, Linv=Linv, Hs=Hm, Hess=Hess, Rs=Rs, dR=dR)
            Hw = Hm / Rs[..., None]
            return np.einsum("j,jla,jlb->ab", w, Hw, Hm)
        if self.has_dR:
            Hs, Hess, Rs, dR = self.obs.derivatives(Xs)
        else:
            Hs, Rs = self.obs.jacobians(Xs)
            dR = None
        tape.update(Lc=Lc, Linv=Linv, Hs=Hs, Rs=Rs, dR=dR)
        y = _node_values(self.obs, Xs, x)
        _, M, Dy, Om = statistical_regression(y, self.xi, w)
        Re = np.diag(w @ Rs) + Om
        N = information_rows(self.obs, M @ Linv, self.n)  # Hbar (with the heading column)
        G = np.linalg.solve(Re, N)
        tape.update(M=M, Dy=Dy, N=N, G=G, Re=Re)
        J = N.T @ G
        return 0.5 * (J + J.T)

    def forward(self, X: np.ndarray, U: Optional[np.ndarray] = None,
                deadline: Optional[float] = None) -> float:
        """``sum_{t=1}^K tr P^+_t`` along the nominal path ``X`` (K + 1, n), ``U`` (K, n_u).

        ``U`` may be omitted for identity dynamics (the Jacobians do not depend on it).
        ``deadline``: a ``time.perf_counter()`` value after which the pass raises
        :class:`~og_planner.core.planning.ipm.DeadlineError` (None: no limit).
        """
        K, n, m = self.K, self.n, self.m
        eye = np.eye(n)
        if self.identity:
            F, A, Qw = self.F, None, None
        else:
            if U is None:
                raise ValueError(f"lin_aware on {self.motion.name}: forward needs the controls")
            self.X, self.U = X, U
            A, B, G = self.motion.jacobians(X, U)
            self._lqr = LQRRecursion(A, B, self.Wx, self.Wu)
            self.L = self._lqr.gains
            self.A, self.B, self.G = A, B, G
            self.F = F = A - B @ self.L
            Qw = G @ self.Qw @ np.swapaxes(G, 1, 2)
        P = np.empty((K + 1, n, n))
        D = np.zeros((K + 1, n, n))
        Sig = np.empty((K + 1, n, n))
        J = np.zeros((K + 1, m, m))
        P[0] = Sig[0] = self.P0
        tapes = [None] * (K + 1)
        total = 0.0
        for t in range(1, K + 1):
            if deadline is not None and not t % 32 and time.perf_counter() > deadline:
                raise DeadlineError
            if A is None:
                Pm = P[t - 1] + self.Qw
            else:
                Pm = A[t - 1] @ P[t - 1] @ A[t - 1].T + Qw[t - 1]
                Pm = 0.5 * (Pm + Pm.T)
            Dm = F[t - 1] @ D[t - 1] @ F[t - 1].T
            Sg = Pm + Dm
            tape = {"Pm": Pm}
            Jm = self._information(X[t], Sg[:2, :2], tape)
            if m == n:
                Jf = Jm
            else:
                Jf = np.zeros((n, n))
                Jf[:m, :m] = Jm
            T = _inv(eye + Pm @ Jf)
            Y = T @ Pm
            Y = 0.5 * (Y + Y.T)
            tape.update(T=T)
            P[t], D[t], Sig[t], J[t] = Y, Dm + Pm - Y, Sg, Jm
            tapes[t] = tape
            total += float(np.trace(Y))
        self.P_post, self.D_post, self.Sigma, self.J = P, D, Sig, J
        self._tapes = tapes
        return total

    # ------------------------------------------------------------------ adjoint
    def _information_vjp(self, Jbar: np.ndarray, tape: dict) -> Tuple[np.ndarray, np.ndarray]:
        """``(xbar (2,), Sbar (2, 2))`` of ``<Jbar, J_t>`` (``Jbar`` (m, m))."""
        w, xi = self.w, self.xi
        Lc, Linv, Hs, Rs, dR = tape["Lc"], tape["Linv"], tape["Hs"], tape["Rs"], tape["dR"]
        if self.construction == "efim":
            nJ = xi.shape[0]
            chibar = information_vjp(np.broadcast_to(Jbar, (nJ,) + Jbar.shape), Hs,
                                     tape["Hess"], Rs,
                                     dR if self.has_dR else None) * w[:, None]
        else:
            M, Dy, N, G = tape["M"], tape["Dy"], tape["N"], tape["G"]
            Nbar = (2.0 * G @ Jbar)[:, :2]  # the heading column is constant
            Np = N[:, :2]
            Rebar = -G @ Jbar @ G.T
            Rebar = 0.5 * (Rebar + Rebar.T)
            Mbar = -2.0 * Rebar @ M + Nbar @ Linv.T
            Lbar0 = -Np.T @ Nbar @ Linv.T
            ybar = w[:, None] * (xi @ Mbar.T + 2.0 * Dy @ Rebar)
            chibar = np.einsum("jl,jli->ji", ybar, Hs)
            if self.has_dR:
                chibar += w[:, None] * np.einsum("l,jli->ji", np.diag(Rebar), dR)
        xbar = chibar.sum(axis=0)
        Lbar = chibar.T @ xi
        if self.construction != "efim":
            Lbar = Lbar + Lbar0
        return xbar, _chol_vjp(Lc, Linv, Lbar)

    def backward(self, deadline: Optional[float] = None,
                 sigma_bar: Optional[np.ndarray] = None
                 ) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray],
                            Optional[np.ndarray]]:
        """Adjoint of the last :meth:`forward`.

        ``deadline`` as for :meth:`forward`; ``sigma_bar`` (K + 1, 2, 2), optional: the
        sensitivity of a further term of the objective to the spread's position block
        ``Sigma_t`` (eq. LA-3; index 0 unused), added to the adjoint (``mirror_aware``).

        Returns
        -------
        xbar : ndarray, shape (K + 1, n)
            Direct sensitivities ``d objective / d x^p_t`` (through ``J_t``).
        Abar, Bbar, Gbar : ndarray, shapes (K, n, n), (K, n, n_u), (K, n, n_w), or None
            Sensitivities to ``A_t, B_t, G_t`` (eqs. LA-1, LA-2 and the LQR gains), for
            :meth:`~og_planner.core.models.motion_model.MotionModel.jacobian_vjp`; None
            for identity dynamics (nothing depends on them).
        """
        K, n, m = self.K, self.n, self.m
        eye = np.eye(n)
        xbar = np.zeros((K + 1, n))
        ident = self.identity
        if not ident:
            A, G, F = self.A, self.G, self.F
            Abar = np.empty((K, n, n))
            Gbar = np.empty((K, n, G.shape[2]))
            Fbar = np.empty((K, n, n))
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
            xb, Sb = self._information_vjp(Jb[:m, :m], tape)
            xbar[t, :2] = xb
            if sigma_bar is not None:
                Sb = Sb + sigma_bar[t]
            Pmb[:2, :2] += Sb
            Dmb[:2, :2] += Sb
            Pmb = 0.5 * (Pmb + Pmb.T)
            if ident:
                Db = self.F[t - 1].T @ Dmb @ self.F[t - 1]
                Pb = Pmb
                continue
            At, Ft = A[t - 1], F[t - 1]
            Abar[t - 1] = 2.0 * Pmb @ At @ self.P_post[t - 1]
            Gbar[t - 1] = 2.0 * Pmb @ G[t - 1] @ self.Qw
            Fbar[t - 1] = 2.0 * Dmb @ Ft @ self.D_post[t - 1]
            Pb = At.T @ Pmb @ At
            Db = Ft.T @ Dmb @ Ft
        if ident:
            return xbar, None, None, None
        # F_t = A_t - B_t L_t, and L_t through the Riccati recursion of the LQR gains
        Lbar = -np.swapaxes(self.B, 1, 2) @ Fbar
        Abar += Fbar
        Bbar = -Fbar @ np.swapaxes(self.L, 1, 2)
        Ab, Bb = self._lqr.vjp(Lbar)
        return xbar, Abar + Ab, Bbar + Bb, Gbar
