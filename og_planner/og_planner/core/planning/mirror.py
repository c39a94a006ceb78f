"""The mirror hypothesis of range-only beacons on a line, and the plan's charge for it.

Range (or range-squared) measurements of beacons that lie on one line are invariant under the
reflection across that line: a belief cannot tell the true position from its mirror image by
the measurements alone (paper Section V-B: two beacons always lie on a line; issue 22: 85-99 %
of the executed error on V-B comes from steps with the estimate and the truth on opposite
sides of the beacon line).  What separates the two hypotheses is the motion: the controls are
known, so a mirror hypothesis moves with the SAME controls as the nominal one, and only a path
whose distance to the line changes makes the two predict different measurements.

The model (single integrator ``x_{t+1} = x_t + u_t``; ``docs/MIRROR_AMBIGUITY.md``)::

    x'_0   = reflection of the prior mean x_0 across the beacon line
    x'_t   = x'_0 + sum_{s<t} u_s = x_t - delta,   delta = x_0 - x'_0  (constant)  (eq. MA-1)
    Delta_t = h(x_t) - h(x'_t)                                                     (eq. MA-2)
    l_0    = 1/2 delta^T P_0^{-1} delta      (log prior density ratio x_0 : x'_0)   (eq. MA-3)
    l_t    = l_{t-1} + 1/2 Delta_t^T R(x_t)^{-1} Delta_t                           (eq. MA-4)
    w_t    = 1 / (1 + exp(l_t))              (the predicted mirror weight)          (eq. MA-5)
    M(U)   = sum_{t=1}^K w_t (1 - w_t) ||delta||^2                                  (eq. MA-6)

``1/2 Delta^T R^{-1} Delta`` is the expected log-likelihood ratio of one measurement drawn at
``x_t`` (the Kullback-Leibler divergence of ``N(h(x'_t), R)`` from ``N(h(x_t), R)``, with the
measurement noise ``R = R(x_t)`` of the true hypothesis), and ``w (1 - w) ||delta||^2`` is the
spread a two-component mixture with weights ``1 - w, w`` and means ``delta`` apart adds to
the trace of its covariance.  The objective ``mirror_aware`` is T-LQG plus ``M(U)``
(:class:`~og_planner.core.planning.objectives.PlanFunctions`).

Derivatives (exact, reverse mode).  With ``g_t = dM/dl_t = -||delta||^2 w_t (1 - w_t)
(1 - 2 w_t)`` and ``lbar_t = sum_{s >= t} g_s`` (the increment of step ``t`` enters every
later ``l_s``)::

    dM/dx_t = lbar_t [ sum_i (Delta_ti / R_ti) (H_i(x_t) - H_i(x'_t))
                       - 1/2 sum_i (Delta_ti / R_ti)^2 dR_i(x_t) ]                 (eq. MA-7)

since ``x'_t = x_t - delta`` moves with ``x_t``.

A mirror exists (:func:`mirror_line`) when the motion is the 2-D single integrator, every row
is a range or range-squared row of a known beacon (no landmark covariances, which would make
``R`` depend on the orientation), and the beacons lie on one line within
:data:`COLLINEAR_TOLERANCE`.  Otherwise ``M = 0`` and ``mirror_aware`` equals T-LQG exactly.

No rclpy import here (numpy and scipy only).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from scipy.special import expit

from og_planner.core.models.problem import PlanningProblem

__all__ = ["COLLINEAR_TOLERANCE", "mirror_line", "MirrorModel"]

#: Largest distance [m] of a beacon from the line fitted through all of them (total least
#: squares) for the beacons to count as collinear.
COLLINEAR_TOLERANCE = 1e-6


def mirror_line(problem: PlanningProblem, tol: float = COLLINEAR_TOLERANCE
                ) -> Tuple[Optional[Tuple[np.ndarray, np.ndarray]], str]:
    """Find the line whose reflection the measurements cannot see, if any.

    Parameters
    ----------
    problem : PlanningProblem
        Validated problem.
    tol : float, optional
        Collinearity tolerance [m] (:data:`COLLINEAR_TOLERANCE`).

    Returns
    -------
    line : (point (2,), unit normal (2,)) or None
        A point on the beacon line and its unit normal; None when no mirror exists.
    reason : str
        Why there is (or is not) a mirror, for messages.
    """
    motion = problem.motion()
    if not (getattr(motion, "identity_dynamics", False) and motion.n_x == 2):
        return None, f"no mirror: the motion model {motion.name} is not the 2-D single integrator"
    obs = problem.observation()
    if obs.kind not in ("range", "range_squared"):
        return None, f"no mirror: {obs.kind} rows see the reflection"
    if obs.landmark_covariances is not None:
        return None, "no mirror: uncertain landmarks (R depends on the orientation)"
    lm = np.asarray(obs.landmarks, dtype=float)
    c = lm.mean(axis=0)
    if lm.shape[0] < 2:
        return None, "no mirror: fewer than 2 beacons (a circle of positions, not two)"
    _, s, vt = np.linalg.svd(lm - c)
    normal = vt[-1] if s.size > 1 else np.array([-vt[0, 1], vt[0, 0]])
    dist = np.abs((lm - c) @ normal)
    if float(dist.max()) > tol:
        return None, (f"no mirror: the {lm.shape[0]} beacons are not collinear "
                      f"(largest distance {float(dist.max()):.3g} m > {tol:g} m)")
    return (c, normal / np.linalg.norm(normal)), f"mirror across the line of {lm.shape[0]} beacons"


class MirrorModel:
    """Forward pass (eqs. MA-1..MA-6) and its exact adjoint (eq. MA-7) for one problem.

    Parameters
    ----------
    problem : PlanningProblem
        Validated problem.
    tol : float, optional
        Collinearity tolerance (:func:`mirror_line`).

    Attributes
    ----------
    exists : bool
        A mirror exists (else :meth:`forward` returns 0 and :meth:`backward` zeros).
    reason : str
        :func:`mirror_line`'s reason.
    delta : ndarray, shape (2,)
        ``x_0 - x'_0`` (zeros without a mirror).
    l0 : float
        Eq. MA-3.
    log_ratio, weight : ndarray, shape (K + 1,)
        ``l_t`` and ``w_t`` of the last :meth:`forward` (index 0: the prior).
    """

    def __init__(self, problem: PlanningProblem, tol: float = COLLINEAR_TOLERANCE) -> None:
        line, self.reason = mirror_line(problem, tol)
        self.exists = line is not None
        self.obs = problem.observation()
        self.K = int(problem.horizon)
        x0 = np.asarray(problem.start_mean, dtype=float)[:2]
        if self.exists:
            c, nrm = line
            self.delta = 2.0 * float((x0 - c) @ nrm) * nrm
            P0 = 0.5 * (problem.initial_covariance + problem.initial_covariance.T)
            self.l0 = 0.5 * float(self.delta @ np.linalg.solve(P0[:2, :2], self.delta))
        else:
            self.delta = np.zeros(2)
            self.l0 = 0.0
        self.c2 = float(self.delta @ self.delta)

    def forward(self, X: np.ndarray) -> float:
        """``M(U)`` (eq. MA-6) along the nominal path ``X`` (K + 1, 2)."""
        if not self.exists:
            self.log_ratio = np.zeros(self.K + 1)
            self.weight = np.zeros(self.K + 1)
            return 0.0
        Xt = X[1:, :2]
        Xm = Xt - self.delta
        H, _, R, dR = self.obs.derivatives(Xt)
        Hm, _ = self.obs.jacobians(Xm)
        D = self.obs.values(Xt) - self.obs.values(Xm)
        a = 0.5 * np.sum(D * D / R, axis=1)  # eq. MA-4 increments, (K,)
        lr = np.empty(self.K + 1)
        lr[0] = self.l0
        lr[1:] = self.l0 + np.cumsum(a)
        w = expit(-lr)
        self.log_ratio, self.weight = lr, w
        self._tape = (H, Hm, R, dR, D)
        return self.c2 * float(np.sum(w[1:] * (1.0 - w[1:])))

    def backward(self) -> np.ndarray:
        """``dM/dx_t`` (eq. MA-7) of the last :meth:`forward`, shape (K + 1, 2) (row 0 zero)."""
        xbar = np.zeros((self.K + 1, 2))
        if not self.exists:
            return xbar
        H, Hm, R, dR, D = self._tape
        w = self.weight[1:]
        g = -self.c2 * w * (1.0 - w) * (1.0 - 2.0 * w)
        lbar = np.cumsum(g[::-1])[::-1]
        q = D / R
        da = np.einsum("ti,tij->tj", q, H - Hm)
        if self.obs.has_noise_gradient:
            da -= 0.5 * np.einsum("ti,tij->tj", q * q, dR)
        xbar[1:] = lbar[:, None] * da
        return xbar
