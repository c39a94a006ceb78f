"""The single integrator's constraints, scaled, for the interior point (:class:`BallConstraints`).

:func:`og_planner.core.planning.optimizer.plan` solves T-LQG (and ``lin_aware``) on the 2-D
single integrator with :func:`og_planner.core.planning.ipm.ipm_minimize`; these are its
constraints: the control balls and the goal ball of Problems 2/3, divided by ``r^2``, with
their Jacobian, Hessian and curvature along a line, and a strictly feasible start. No rclpy
import here.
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
    """

    def __init__(self, funcs: PlanFunctions):
        self.f = funcs
        K, n_u = funcs.K, funcs.n_u
        self.K, self.n_u = K, n_u
        self.scale = np.r_[np.full(K, 1.0 / funcs.ru2), 1.0 / funcs.rg2]
        self._goal_h: Optional[np.ndarray] = None  # dense goal Hessian, built on first use

    def cons(self, z: np.ndarray) -> np.ndarray:
        """Return the scaled constraints ``c(z)``, shape ``(K + 1,)`` (feasible: all ``>= 0``)."""
        return self.f.constraints(z) * self.scale

    def jac(self, z: np.ndarray) -> np.ndarray:
        """Their Jacobian, shape ``(K + 1, K n_u)``."""
        return self.f.constraints_jac(z) * self.scale[:, None]

    def hess(self, lam: np.ndarray) -> np.ndarray:
        """``sum_i lam_i Hess c_i``, shape ``(K n_u, K n_u)`` (constant Hessians)."""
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
        return out * self.scale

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
