"""Objectives and constraints of Problems 2 and 3 with exact adjoint gradients.

Decision variables: ``z = vec(u^p_0, ..., u^p_{K-1})`` (row-major ``(K, n_u)``).

Objectives
----------
``tlqg`` (Problem 3)::

    J(U) = sum_{t=1}^{K} [tr P^+_t + u_{t-1}^T W u_{t-1}]

with the Riccati recursion of eq. (riccati).  ``og`` / ``sfim`` (Problem 2)::

    J(U) = g(Q) + sum_t u_t^T W u_t,   Q = eq. (OG)  or  F = eq. (SFIM).

``lin_aware`` (:mod:`og_planner.core.planning.lin_aware`): the T-LQG sum with the measurement
information taken over the closed-loop spread of the true state (eqs. LA-1..LA-7); its
adjoint lives in that module, its Hessian for the interior point is the structured
quasi-Newton :class:`QuasiNewtonCorrection`.

``mirror_aware`` (:mod:`og_planner.core.planning.mirror`): ``lin_aware`` plus the spread
``sum_t w_t (1 - w_t) ||delta_t||^2`` that the mirror hypothesis of collinear range beacons
(weight ``w_t`` from ``lin_aware``'s spread ``Sigma_t`` across the beacon line) adds
(eqs. MA-1..MA-7); ``lin_aware`` exactly where no mirror exists.

Constraints (smooth squared forms, ``>= 0`` as SLSQP expects)::

    c_t     = r_u^2 - ||u_t||^2,               t = 0..K-1
    c_goal  = r_g^2 - ||x^p_K[:2] - x_g||^2

and, when the problem has obstacles, the ``K M`` chance constraints of
:class:`~og_planner.core.planning.obstacle_constraints.ObstacleConstraints` after them (in
metres; the same for every objective).

Forward recursion used for the T-LQG value
------------------------------------------
With ``J_t = H_t^T R_t^{-1} H_t`` the measurement update of eq. (riccati) is,
exactly (Woodbury identity)::

    P^+_t = (I + P^-_t J_t)^{-1} P^-_t = T_t P^-_t,     T_t = (I + P^-_t J_t)^{-1} = I - K_t H_t.

``I + P J`` has eigenvalues >= 1 for PSD ``P, J`` (always invertible and
well-conditioned, no ``L x L`` solve).  This is the same update as
:func:`og_planner.core.planning.riccati.kalman_update` (Joseph form) - the tests check
both to 1e-12 - evaluated with fewer operations; the planner's *reported*
covariances always come from :func:`~og_planner.core.planning.riccati.covariance_evolution`.
For the paper's 2-D single integrator the recursion runs on Python floats
(3 numbers per symmetric 2x2 matrix), which is ~10x faster than numpy calls
on 2x2 arrays.

Reverse mode (adjoint), O(K n^3) per gradient
---------------------------------------------
For ``Y = P^+ = T P^-``: ``dY = T dP^- T^T - Y dJ Y``.  Backward in ``t`` with
``Ybar_K = I``::

    Pbar^-_t    = T_t^T Ybar_t T_t
    Jbar_t      = -Y_t Ybar_t Y_t
    Abar_{t-1}  = 2 Pbar^-_t A_{t-1} P^+_{t-1}
    Gbar_{t-1}  = 2 Pbar^-_t G_{t-1} Sigma_w
    Ybar_{t-1}  = I + A_{t-1}^T Pbar^-_t A_{t-1}

For the Gramian ``Q = V_0``, ``V_t = C_t + A_t^T V_{t+1} A_t``; with
``Qbar = dg/dQ`` forward in ``t``: ``Cbar_t = Vbar_t``,
``Vbar_{t+1} = A_t Vbar_t A_t^T``, ``Abar_t = 2 V_{t+1} A_t Vbar_t``.

Information-matrix sensitivities to the position (``C = sum_i w_i h_i h_i^T``,
``w_i = 1/R_i`` or 1)::

    pbar_t = sum_i [2 w_i Hess_i (Cbar h_i) - (h_i^T Cbar h_i) w_i^2 dR_i]

Finally ``ubar`` follows from the co-state recursion of the dynamics
(:meth:`MotionModel.state_vjp`) and ``Abar, Gbar`` through
:meth:`MotionModel.jacobian_vjp`.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.gramian import (
    DEFAULT_MEASURE,
    INVERSE_MEASURES,
    check_measure,
    information_recursion,
    information_rows,
    information_vjp,
    is_singular,
    measure_value_and_gradient,
    position_information,
)
from og_planner.core.planning.hessian import tlqg_hessian, tlqg_stage_hessians
from og_planner.core.planning.lin_aware import DEFAULT_CONSTRUCTION, LinAwareModel
from og_planner.core.planning.obstacle_constraints import ObstacleConstraints
from og_planner.core.planning.mirror import MirrorModel
from og_planner.core.estimation.regression import DEFAULT_QUADRATURE
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.quasi_newton import QuasiNewtonCorrection

__all__ = [
    "OBJECTIVES",
    "GRAMIAN_OBJECTIVES",
    "check_objective",
    "PlanFunctions",
]

OBJECTIVES = ("tlqg", "og", "sfim", "lin_aware", "mirror_aware")
#: Objectives that optimize a Gramian measure (Problem 2).
GRAMIAN_OBJECTIVES = ("og", "sfim")


def check_objective(
    objective: str,
    measure: Optional[str] = None,
    *,
    extra_objectives: Tuple[str, ...] = (),
    objective_field: str = "objective",
    measure_field: str = "measure",
    default_measure: str = DEFAULT_MEASURE,
) -> Tuple[str, Optional[str]]:
    """Validate an objective name and its Gramian measure; the one check of these names.

    Parameters
    ----------
    objective : str
        One of :data:`OBJECTIVES` or ``extra_objectives``.
    measure : str, optional
        Gramian measure (:data:`~og_planner.core.planning.gramian.MEASURES`); checked whenever
        given, used only for :data:`GRAMIAN_OBJECTIVES`.
    extra_objectives : tuple of str, optional
        Further accepted names without a measure (``planner_node``'s ``"initial"``).
    objective_field, measure_field : str, optional
        Field names for the messages (``"default_objective"``, ``"og_measure"``, ...).
    default_measure : str, optional
        Measure of an ``og``/``sfim`` objective given without one (checked too, under
        ``measure_field``).

    Returns
    -------
    objective : str
    measure : str or None
        ``measure`` or ``default_measure`` for ``og``/``sfim``; ``None`` otherwise.

    Raises
    ------
    ProblemError
        An unknown name, naming its field.
    """
    allowed = OBJECTIVES + tuple(extra_objectives)
    if objective not in allowed:
        raise ProblemError.for_field(objective_field, objective,
                                     f"unknown objective; expected one of {allowed}")
    if measure is not None:
        check_measure(measure, measure_field)
    if objective not in GRAMIAN_OBJECTIVES:
        return objective, None
    return objective, check_measure(default_measure if measure is None else measure, measure_field)


def _same_point(z: Any, ref: Optional[np.ndarray]) -> bool:
    """``z`` equals the cached point ``ref`` bit for bit (cheaper than ``np.array_equal``)."""
    if ref is None:
        return False
    zf = np.asarray(z, dtype=float)
    return zf.shape == ref.shape and zf.tobytes() == ref.tobytes()


class PlanFunctions:
    """Objective, constraints and their exact gradients for one problem.

    Parameters
    ----------
    problem : PlanningProblem
        Validated problem.
    objective : {"tlqg", "og", "sfim", "lin_aware", "mirror_aware"}
    measure : str, optional
        Gramian measure for ``og``/``sfim`` (default ``"condition_number"``);
        ignored for ``tlqg`` and ``lin_aware``.
    construction, quadrature : str, optional
        ``lin_aware`` only: the information over the closed-loop spread
        (:mod:`og_planner.core.planning.lin_aware`; default ``"slr"`` with ``"gh"``).

    Notes
    -----
    Forward results are cached for the last ``z``, so ``fun``, ``grad``,
    ``constraints`` and ``constraints_jac`` at the same point share one
    rollout.  ``n_evals`` / ``n_grads`` count the work done.
    """

    def __init__(self, problem: PlanningProblem, objective: str = "tlqg",
                 measure: Optional[str] = None, *, construction: str = DEFAULT_CONSTRUCTION,
                 quadrature: str = DEFAULT_QUADRATURE):
        objective, measure = check_objective(objective, measure)
        self.lin_aware = (LinAwareModel(problem, construction, quadrature)
                          if objective in ("lin_aware", "mirror_aware") else None)
        self.mirror = MirrorModel(problem) if objective == "mirror_aware" else None
        self._qn: Optional[QuasiNewtonCorrection] = None
        self.problem = problem
        self.objective = objective
        self.measure = measure
        self.motion = problem.motion()
        self.obs = problem.observation()
        self.K = int(problem.horizon)
        self.n = self.motion.n_x
        self.n_u = self.motion.n_u
        self.n_vars = self.K * self.n_u
        self.x0 = np.array(problem.start_mean, dtype=float)
        self.P0 = 0.5 * (problem.initial_covariance + problem.initial_covariance.T)
        self.Sw = 0.5 * (problem.process_noise + problem.process_noise.T)
        W = np.asarray(problem.control_weight, dtype=float)
        self.W = 0.5 * (W + W.T)
        self.has_W = bool(np.any(self.W != 0.0))
        self.goal = np.asarray(problem.goal, dtype=float)
        self.rg2 = float(problem.goal_radius) ** 2
        self.ru2 = float(problem.control_bound) ** 2
        self.identity = bool(getattr(self.motion, "identity_dynamics", False))
        self.fast2 = self.identity and self.n == 2
        self.weighted = objective == "sfim"
        self.has_dR = self.obs.has_noise_gradient
        if self.identity:
            Qw = self.Sw  # G = I
            self._qw = (float(Qw[0, 0]), float(Qw[1, 1]), float(Qw[0, 1])) if self.n == 2 else None
        #: The obstacle chance constraints (None without obstacles: nothing changes then).
        self.obstacles: Optional[ObstacleConstraints] = (
            None if problem.obstacle_map().empty else ObstacleConstraints(problem))
        self._z: Optional[np.ndarray] = None
        self._grad_z: Optional[np.ndarray] = None
        self._grad: Optional[np.ndarray] = None
        self._adj_z: Optional[np.ndarray] = None
        self.n_evals = 0
        self.n_grads = 0
        # the dense constraint Jacobian (SLSQP only), allocated on first use
        self._cjac: Optional[np.ndarray] = None
        self._rows = np.repeat(np.arange(self.K), self.n_u)
        self._cols = np.arange(self.n_vars)

    # ------------------------------------------------------------------ forward
    def _forward(self, z: np.ndarray, deadline: Optional[float] = None) -> None:
        if _same_point(z, self._z):
            return
        U = np.asarray(z, dtype=float).reshape(self.K, self.n_u)
        self.U = U
        self.X = X = self.motion.rollout(self.x0, U)
        if not self.identity:
            self.A, self.B, self.G = self.motion.jacobians(X, U)
        if self.objective == "tlqg":
            self._forward_tlqg(X)
        elif self.lin_aware is not None:
            self.value = self.lin_aware.forward(X, U, deadline)
            if self.mirror is not None:
                self.value += self.mirror.forward(X, self.lin_aware.Sigma)
        else:
            self._forward_gramian(X)
        if self.has_W:
            self.value += float(np.einsum("ti,ij,tj->", U, self.W, U))
        self._z = np.array(z, dtype=float, copy=True)
        self.n_evals += 1

    def _forward_tlqg(self, X: np.ndarray) -> None:
        H, Hess, R, dR, self._offs = self.obs.derivatives(X[1:], with_offsets=True)
        H = information_rows(self.obs, H, self.n)  # the heading column when h depends on it
        self._H, self._Hess, self._R, self._dR = H, Hess, R, dR
        J2 = np.swapaxes(H / R[..., None], 1, 2) @ H  # (K, m, m): sum_i h_i h_i^T / R_i
        self._J2 = J2
        if self.fast2:
            self.value = self._tlqg_forward_2(J2)
        else:
            self.value = self._tlqg_forward_n(J2)

    def _tlqg_forward_2(self, J2: np.ndarray) -> float:
        """Scalar 2x2 recursion, identity dynamics (single integrator)."""
        qa, qb, qc = self._qw
        pa, pb, pc = float(self.P0[0, 0]), float(self.P0[1, 1]), float(self.P0[0, 1])
        ja_l = J2[:, 0, 0].tolist()
        jb_l = J2[:, 1, 1].tolist()
        jc_l = J2[:, 0, 1].tolist()
        tape = []
        total = 0.0
        for ja, jb, jc in zip(ja_l, jb_l, jc_l):
            ma = pa + qa
            mb = pb + qb
            mc = pc + qc
            m11 = 1.0 + ma * ja + mc * jc
            m12 = ma * jc + mc * jb
            m21 = mc * ja + mb * jc
            m22 = 1.0 + mc * jc + mb * jb
            idet = 1.0 / (m11 * m22 - m12 * m21)
            t11 = m22 * idet
            t12 = -m12 * idet
            t21 = -m21 * idet
            t22 = m11 * idet
            pa = t11 * ma + t12 * mc
            pb = t21 * mc + t22 * mb
            pc = 0.5 * (t11 * mc + t12 * mb + t21 * ma + t22 * mc)
            tape.extend((t11, t12, t21, t22, pa, pc, pc, pb))  # T and Y = P^+, row-major
            total += pa + pb
        self._tape = tape  # flat: 8 numbers per step
        return total

    def _tlqg_forward_n(self, J2: np.ndarray) -> float:
        n, K = self.n, self.K
        eye = np.eye(n)
        if self.identity:
            A, G = None, np.broadcast_to(np.eye(n), (K, n, n))
        else:
            A, G = self.A, self.G
        Qw = G @ self.Sw @ np.swapaxes(G, 1, 2)
        m = J2.shape[-1]
        J = np.zeros((K, n, n))
        J[:, :m, :m] = J2
        T = np.empty((K, n, n))
        Y = np.empty((K + 1, n, n))
        Y[0] = P = self.P0
        total = 0.0
        ident = self.identity
        for t in range(K):
            Pm = (P if ident else A[t] @ P @ A[t].T) + Qw[t]
            Tt = np.linalg.inv(eye + Pm @ J[t])
            P = Tt @ Pm
            P = 0.5 * (P + P.T)
            T[t] = Tt
            Y[t + 1] = P
            total += P.trace()
        self._T, self._Y, self._Amat, self._Gmat = T, Y, A, G
        return float(total)

    def _forward_gramian(self, X: np.ndarray) -> None:
        H, Hess, R, dR = self.obs.derivatives(X)
        H = information_rows(self.obs, H, self.n)
        self._H, self._Hess, self._R, self._dR = H, Hess, R, dR
        C2 = position_information(H, R, self.weighted)  # (K+1, m, m)
        self.Q, self._V = information_recursion(C2, None if self.identity else self.A, self.n)
        self.value, self._Qbar = measure_value_and_gradient(self.Q, self.measure)

    # ----------------------------------------------------------------- adjoint
    def _backward(self, deadline: Optional[float] = None) -> np.ndarray:
        K, n = self.K, self.n
        xbar = np.zeros((K + 1, n))
        Abar = Bbar = None
        if self.objective == "tlqg":
            if self.fast2:
                Jbar = self._tlqg_adjoint_2()
            else:
                Jbar, Abar, Gbar = self._tlqg_adjoint_n()
            R = self._R
            xbar[1:, :2] = information_vjp(Jbar, self._H, self._Hess, R,
                                     self._dR if self.has_dR else None)
        elif self.mirror is not None and self.mirror.exists:
            xm, Sm = self.mirror.backward()
            xbar, Abar, Bbar, Gbar = self.lin_aware.backward(deadline, Sm)
            xbar[:, :2] += xm
        elif self.lin_aware is not None:
            xbar, Abar, Bbar, Gbar = self.lin_aware.backward(deadline)
        else:
            Cbar, Abar = self._gramian_adjoint()
            R = self._R if self.weighted else None
            xbar[:, :2] = information_vjp(Cbar, self._H, self._Hess, R,
                                    self._dR if (self.has_dR and self.weighted) else None)
            Gbar = None
        if self.identity:
            ubar = self.motion.state_vjp(None, None, xbar)
        else:
            xa, ua = self.motion.jacobian_vjp(self.X, self.U, Abar, Gbar, Bbar)
            xbar[:K] += xa
            ubar = self.motion.state_vjp(self.A, self.B, xbar) + ua
        if self.has_W:
            ubar = ubar + 2.0 * self.U @ self.W
        return ubar.reshape(-1)

    def _tlqg_adjoint_2(self) -> np.ndarray:
        a, b, c = 1.0, 1.0, 0.0  # Ybar_K = I
        K = self.K
        out = [0.0] * (4 * K)
        lam = [0.0] * (4 * K)
        tape = self._tape
        for t in range(K - 1, -1, -1):
            i4 = 4 * t
            lam[i4: i4 + 4] = (a, c, c, b)  # Ybar_{t+1}, row-major
            t11, t12, t21, t22, ya, yc, _, yb = tape[8 * t: 8 * t + 8]
            # Jbar = -Y Ybar Y
            z11 = a * ya + c * yc
            z12 = a * yc + c * yb
            z21 = c * ya + b * yc
            z22 = c * yc + b * yb
            j12 = -0.5 * (ya * z12 + yc * z22 + yc * z11 + yb * z21)
            out[i4: i4 + 4] = (-(ya * z11 + yc * z21), j12, j12, -(yc * z12 + yb * z22))
            # Pbar^- = T^T Ybar T
            z11 = a * t11 + c * t21
            z12 = a * t12 + c * t22
            z21 = c * t11 + b * t21
            z22 = c * t12 + b * t22
            p11 = t11 * z11 + t21 * z21
            p22 = t12 * z12 + t22 * z22
            p12 = 0.5 * (t11 * z12 + t21 * z22 + t12 * z11 + t22 * z21)
            # Ybar_{t-1} = I + Pbar^-  (A = I)
            a, b, c = 1.0 + p11, 1.0 + p22, p12
        self._lam = lam  # flat: 4 numbers per step
        self._Jbar = Jbar = np.array(out).reshape(K, 2, 2)
        return Jbar

    def _tlqg_adjoint_n(self) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]:
        K, n = self.K, self.n
        T, Y, A, G = self._T, self._Y, self._Amat, self._Gmat
        eye = np.eye(n)
        m = self._H.shape[-1]
        Jbar = np.empty((K, m, m))
        ident = A is None
        Abar = None if ident else np.empty((K, n, n))
        Gbar = None if ident else np.empty((K, n, G.shape[2]))
        Yb = eye.copy()
        for t in range(K - 1, -1, -1):
            Yt = Y[t + 1]
            Jb = -(Yt @ Yb @ Yt)
            Jbar[t] = Jb[:m, :m]
            Pb = T[t].T @ Yb @ T[t]
            Pb = 0.5 * (Pb + Pb.T)
            if ident:
                Yb = eye + Pb
                continue
            Abar[t] = 2.0 * Pb @ A[t] @ Y[t]
            Gbar[t] = 2.0 * Pb @ G[t] @ self.Sw
            Yb = eye + A[t].T @ Pb @ A[t]
        Jbar = 0.5 * (Jbar + np.swapaxes(Jbar, 1, 2))
        return Jbar, Abar, Gbar

    def _gramian_adjoint(self) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        K, n = self.K, self.n
        m = self._H.shape[-1]
        Qbar = 0.5 * (self._Qbar + self._Qbar.T)
        if self.identity:
            return np.broadcast_to(Qbar[:m, :m], (K + 1, m, m)), None
        A, V = self.A, self._V
        Cbar = np.empty((K + 1, m, m))
        Abar = np.empty((K, n, n))
        Vb = Qbar
        for t in range(K):
            Cbar[t] = Vb[:m, :m]
            Abar[t] = 2.0 * V[t + 1] @ A[t] @ Vb
            Vb = A[t] @ Vb @ A[t].T
        Cbar[K] = Vb[:m, :m]
        return Cbar, Abar

    # ------------------------------------------------------------------ public
    def fun(self, z: np.ndarray, deadline: Optional[float] = None) -> float:
        """Objective value at ``z``.

        ``deadline``: a ``time.perf_counter()`` value after which ``lin_aware``'s forward pass
        raises :class:`~og_planner.core.planning.ipm.DeadlineError` (None: no limit; the other
        objectives' passes are short and do not look at the clock).
        """
        self._forward(z, deadline)
        return self.value

    def grad(self, z: np.ndarray, deadline: Optional[float] = None) -> np.ndarray:
        """Exact objective gradient at ``z`` (adjoint pass), shape ``(K n_u,)``.

        ``deadline`` as for :meth:`fun`.
        """
        if _same_point(z, self._grad_z):
            return self._grad
        self._forward(z, deadline)
        g = self._backward(deadline)
        self._grad_z, self._grad = self._z, g
        self._adj_z = self._z  # forward tape and adjoints now describe this point
        self.n_grads += 1
        return g

    def fun_and_grad(self, z: np.ndarray, deadline: Optional[float] = None
                     ) -> Tuple[float, np.ndarray]:
        """``(fun(z), grad(z))`` (``deadline`` as for :meth:`fun`)."""
        g = self.grad(z, deadline)
        return self.value, g

    def constraints(self, z: np.ndarray) -> np.ndarray:
        """Return :meth:`ball_constraints`, then the obstacle constraints (if any).

        Feasible: all >= 0.  Shape ``(K + 1 + K M,)`` (``(K + 1,)`` without obstacles).
        """
        if self.obstacles is None:
            return self.ball_constraints(z)
        return np.concatenate((self.ball_constraints(z), self.obstacles.values(z)))

    def constraints_jac(self, z: np.ndarray) -> np.ndarray:
        """Jacobian of :meth:`constraints`, shape ``(K + 1 + K M, K n_u)``."""
        if self.obstacles is None:
            return self.ball_constraints_jac(z)
        return np.vstack((self.ball_constraints_jac(z), self.obstacles.jacobian(z)))

    def ball_constraints(self, z: np.ndarray) -> np.ndarray:
        """Return ``[r_u^2 - ||u_t||^2 (t = 0..K-1), r_g^2 - ||x_K[:2] - x_g||^2]``.

        Feasible: all >= 0.
        """
        U = np.asarray(z, dtype=float).reshape(self.K, self.n_u)
        out = np.empty(self.K + 1)
        out[: self.K] = self.ru2 - np.einsum("ti,ti->t", U, U)
        xK = self._terminal_position(z, U)
        d = xK - self.goal
        out[self.K] = self.rg2 - float(d @ d)
        return out

    def _terminal_position(self, z: np.ndarray, U: np.ndarray) -> np.ndarray:
        if self.identity:
            return self.x0[:2] + U[:, :2].sum(axis=0)
        self._forward(z)
        return self.X[-1, :2]

    def ball_constraints_jac(self, z: np.ndarray) -> np.ndarray:
        """Jacobian of :meth:`ball_constraints`, shape ``(K + 1, K n_u)``."""
        zf = np.asarray(z, dtype=float)
        U = zf.reshape(self.K, self.n_u)
        if self._cjac is None:
            self._cjac = np.zeros((self.K + 1, self.n_vars))
        jac = self._cjac
        jac[self._rows, self._cols] = -2.0 * zf
        d = self._terminal_position(z, U) - self.goal
        if self.identity:
            row = np.zeros((self.K, self.n_u))
            row[:, :2] = -2.0 * d
        else:
            xbar = np.zeros((self.K + 1, self.n))
            xbar[self.K, :2] = -2.0 * d
            row = self.motion.state_vjp(self.A, self.B, xbar)
        jac[self.K] = row.reshape(-1)
        return jac.copy()

    # ----------------------------------------------------------------- Hessian
    @property
    def has_hessian(self) -> bool:
        """Tell whether :meth:`hess` is available (2-D single integrator; not og/sfim)."""
        return self.objective in ("tlqg", "lin_aware", "mirror_aware") and self.fast2

    def hess(self, z: np.ndarray, deadline: Optional[float] = None) -> np.ndarray:
        """Return the Hessian of the objective at ``z``.

        T-LQG (2-D single integrator): the exact Hessian; ``lin_aware`` and ``mirror_aware``:
        a structured quasi-Newton approximation.

        T-LQG: the second-order adjoint of :func:`og_planner.core.planning.hessian.tlqg_hessian` on
        this object's forward tape and reverse-pass adjoints at ``z``.  ``lin_aware``:
        :class:`QuasiNewtonCorrection` (the exact T-LQG Hessian plus an SR1 estimate of the
        Hessian of ``lin_aware - tlqg`` (with the mirror term of ``mirror_aware``); stateful:
        one object per solve,
        called once per iterate in order, as :func:`~og_planner.core.planning.ipm.ipm_solve` does).

        ``deadline`` as for :meth:`fun` (``lin_aware``'s gradient).

        Returns
        -------
        ndarray, shape (K n_u, K n_u)
        """
        if not self.has_hessian:
            raise NotImplementedError("exact Hessian only for T-LQG with the 2-D single integrator")
        if self.lin_aware is not None:
            if self._qn is None:
                self._qn = QuasiNewtonCorrection(PlanFunctions(self.problem, "tlqg"))
            return self._qn.hess(z, self.grad(z, deadline))
        self._at_adjoint_point(z)
        return tlqg_hessian(self)

    def hess_stages(self, z: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Stage terms ``(sym(M_t), F_t)`` of the exact T-LQG Hessian at ``z``.

        T-LQG on the 2-D single integrator only
        (:func:`og_planner.core.planning.hessian.tlqg_stage_hessians`; O(K) memory, used by
        :class:`og_planner.core.planning.stagewise.StagewiseNewtonSystem`).

        Returns
        -------
        M : ndarray, shape (K, 5, 5)
        F : ndarray, shape (K, 3, 5)
        """
        if not (self.has_hessian and self.objective == "tlqg"):
            raise NotImplementedError("stage Hessians only for T-LQG with the 2-D single "
                                      "integrator")
        self._at_adjoint_point(z)
        return tlqg_stage_hessians(self)

    def _at_adjoint_point(self, z: np.ndarray) -> None:
        """Make the forward tape and the reverse-pass adjoints describe ``z``."""
        self._forward(z)
        if self._adj_z is not self._z:  # adjoints are from another point: redo the reverse pass
            self._grad_z = None
            self.grad(z)

    # ------------------------------------------------------------------ helpers
    def singular(self) -> bool:
        """Tell whether the last Gramian evaluated is singular for an inverse-based measure."""
        if self.objective not in GRAMIAN_OBJECTIVES or self.measure not in INVERSE_MEASURES:
            return False
        return is_singular(self.Q)

    def stats(self) -> Dict[str, int]:
        """Return the evaluation counters."""
        return {"n_evals": self.n_evals, "n_grads": self.n_grads}
