"""The single integrator's constraints, scaled, for the interior point (:class:`BallConstraints`).

:func:`og_planner.core.planning.optimizer.plan` solves T-LQG (and ``lin_aware``) on the 2-D
single integrator with :func:`og_planner.core.planning.ipm.ipm_minimize`; these are its
constraints: the control balls and the goal ball of Problems 2/3, divided by ``r^2``, with
their Jacobian, Hessian and curvature along a line, and a strictly feasible start.  When the
problem has obstacles their chance constraints
(:class:`~og_planner.core.planning.obstacle_constraints.ObstacleConstraints`, in metres)
follow the balls: they are not quadratic along lines (:attr:`BallConstraints.general`
marks them for the interior point's backtracking fraction-to-the-boundary rule) and their
Hessian is the mean-dependent part. No rclpy import here.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.objectives import PlanFunctions

__all__ = ["BallConstraints"]


class BallConstraints:
    """Scaled single-integrator constraints for the interior-point method.

    ``c_t = 1 - ||u_t||^2 / r_u^2`` and ``c_goal = 1 - ||x_K - x_g||^2 / r_g^2``
    (the squared forms of :class:`PlanFunctions` divided by ``r^2``); both are
    quadratic along lines, as :func:`~og_planner.core.planning.ipm.ipm_minimize` requires.
    With obstacles, the ``K M`` obstacle constraints follow (unscaled, metres).

    Attributes
    ----------
    general : ndarray of bool, shape (K + 1 + K M,), or None
        The constraints that are not quadratic along lines (the obstacles'); None without
        obstacles.
    """

    def __init__(self, funcs: PlanFunctions):
        self.f = funcs
        K, n_u = funcs.K, funcs.n_u
        self.K, self.n_u = K, n_u
        self.scale = np.r_[np.full(K, 1.0 / funcs.ru2), 1.0 / funcs.rg2]
        self._goal_h: Optional[np.ndarray] = None  # dense goal Hessian, built on first use
        self.obstacles = funcs.obstacles
        self.general: Optional[np.ndarray] = None
        if self.obstacles is not None:
            self.general = np.r_[np.zeros(K + 1, dtype=bool),
                                 np.ones(self.obstacles.size, dtype=bool)]
        self._z: Optional[np.ndarray] = None  # the point of the last jac (for hess)
        self._sr1_z: Optional[np.ndarray] = None
        self._sr1_J: Optional[np.ndarray] = None
        self._sr1_B: Optional[np.ndarray] = None  # (obstacles only: N x N)

    def cons(self, z: np.ndarray) -> np.ndarray:
        """Return the constraints ``c(z)``, shape ``(K + 1 [+ K M],)`` (feasible: all ``>= 0``)."""
        if self.obstacles is None:
            return self.f.ball_constraints(z) * self.scale
        return np.concatenate((self.f.ball_constraints(z) * self.scale,
                               self.obstacles.values(z)))

    def jac(self, z: np.ndarray) -> np.ndarray:
        """Their Jacobian, shape ``(K + 1 [+ K M], K n_u)``; remembers ``z`` for :meth:`hess`."""
        self._z = z
        if self.obstacles is None:
            return self.f.ball_constraints_jac(z) * self.scale[:, None]
        return np.vstack((self.f.ball_constraints_jac(z) * self.scale[:, None],
                          self.obstacles.jacobian(z)))

    def hess(self, lam: np.ndarray) -> np.ndarray:
        """``sum_i lam_i Hess c_i``, shape ``(K n_u, K n_u)``.

        The balls' Hessians are constant; the obstacles' are their mean-dependent part
        (:meth:`~og_planner.core.planning.obstacle_constraints.ObstacleConstraints.hessian`)
        plus a symmetric-rank-one estimate ``B`` of the rest (the curvature through the
        spread ``S_t``), as :class:`~og_planner.core.planning.quasi_newton.
        QuasiNewtonCorrection` does for ``lin_aware``: with the multipliers ``lam`` of the
        current call, ``s = z_k - z_{k-1}``, ``y = (G(z_k) - G(z_{k-1}))^T lam - H_mean s``
        (``G`` the obstacle Jacobian), ``r = y - B s``, ``B += r r^T / (r^T s)`` (skipped when
        ``|r^T s| <= 1e-8 ||r|| ||s||``; ``B_0 = 0``).  Taken at the point of the last
        :meth:`jac` (the interior point's current iterate:
        :class:`~og_planner.core.planning.ipm.DenseNewtonSystem` linearizes there first);
        stateful, one object per solve, called once per iterate in order.  On the room of
        ``bench/bench_obstacles.py`` (T-LQG, K = 20) the estimate took the interior point
        from 17-18 to 15 iterations.
        """
        if self.obstacles is not None:
            nb = self.K + 1
            z, lo = np.array(self._z, dtype=float), lam[nb:]
            Hm = self.obstacles.hessian(z, lo)
            J = self.obstacles.jacobian(z)
            if self._sr1_B is None:
                self._sr1_B = np.zeros((z.size, z.size))
            if self._sr1_z is not None:  # SR1 on the rest of sum lam_i Hess g_i
                s = z - self._sr1_z
                y = (J - self._sr1_J).T @ lo - Hm @ s
                r = y - self._sr1_B @ s
                rs = float(r @ s)
                if abs(rs) > 1e-8 * float(np.linalg.norm(r) * np.linalg.norm(s)):
                    self._sr1_B += np.outer(r, r) / rs
            self._sr1_z, self._sr1_J = z, J
            return self._ball_hess(lam[:nb]) + Hm + self._sr1_B
        return self._ball_hess(lam)

    def _ball_hess(self, lam: np.ndarray) -> np.ndarray:
        ls = lam * self.scale
        if self._goal_h is None:
            ones = np.zeros((self.n_u, self.n_u))
            ones[:2, :2] = np.eye(2)
            self._goal_h = np.kron(np.ones((self.K, self.K)), ones)
        H = -2.0 * ls[-1] * self._goal_h
        idx = np.arange(self.K * self.n_u)
        H[idx, idx] -= 2.0 * np.repeat(ls[:-1], self.n_u)
        return H

    def curv(self, d: np.ndarray) -> np.ndarray:
        """``(1/2) d^T Hess c_i d`` for each constraint, shape ``(K + 1,)``."""
        D = d.reshape(self.K, self.n_u)
        out = np.empty(self.K + 1)
        out[:-1] = -np.einsum("ti,ti->t", D, D)
        s = D[:, :2].sum(axis=0)
        out[-1] = -float(s @ s)
        if self.obstacles is None:
            return out * self.scale
        return np.r_[out * self.scale, np.zeros(self.obstacles.size)]  # unused (general)

    def interior_start(self, problem: PlanningProblem, z0: np.ndarray,
                       margin: float = 1e-6) -> Optional[np.ndarray]:
        """``z0`` if strictly feasible, else a blend with a strictly feasible straight line.

        The feasible set is convex for the single integrator, so
        ``(1 - s) z0 + s z_line`` is strictly feasible for ``s in (0, 1]``
        when ``z0`` is feasible; an infeasible ``z0`` needs a larger ``s``.
        Returns None when the constraint set has no interior.
        """
        if self.cons(z0).min() > margin:
            return z0
        K, ru, rg = self.K, float(np.sqrt(self.f.ru2)), float(np.sqrt(self.f.rg2))
        delta = np.asarray(problem.goal, dtype=float) - problem.start_mean[:2]
        d = float(np.hypot(*delta))
        lo = max(0.0, d - K * ru)
        if lo >= rg:
            return None
        rho = 0.5 * (lo + rg) if lo > 0 else 0.0  # stop rho short of the goal
        U = np.zeros((K, self.n_u))
        if d > 0:
            U[:, :2] = delta * ((d - rho) / d) / K
        z_line = U.reshape(-1)
        if self.cons(z_line).min() <= margin:
            return None
        for s in (0.01, 0.03, 0.1, 0.3, 0.6, 1.0):
            z = (1.0 - s) * z0 + s * z_line
            if self.cons(z).min() > margin:
                return z
        return None  # pragma: no cover - s = 1 is z_line
