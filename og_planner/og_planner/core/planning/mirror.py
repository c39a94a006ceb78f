"""The mirror hypothesis of range-only beacons on a line, and the plan's charge for it.

Range (or range-squared) measurements of beacons that lie on one line are invariant under the
reflection across that line: a belief cannot tell a position from its mirror image by the
measurements alone (paper Section V-B: two beacons always lie on a line).  On V-B 85-99 % of
the executed error comes from steps with the estimate and the truth on opposite sides of the
line, mostly because the TRUTH crosses it (issue 22): the process noise spreads the true
state around the plan, and whatever part of that spread lies across the line is seen by the
measurements as its mirror image.

The model (``docs/MIRROR_AMBIGUITY.md``), per step ``t = 1..K``, with ``Sigma_t`` the
spread of the true state around the plan that ``lin_aware`` predicts (eq. LA-3 of
:mod:`og_planner.core.planning.lin_aware`: estimation error plus controlled deviation; its
position block), ``c`` a point of the beacon line and ``n`` its unit normal::

    s_t     = n^T (x_t - c)            (signed distance of the plan from the line)  (eq. MA-1)
    delta_t = 2 s_t n = x_t - x'_t     (x'_t: the reflection of x_t)                (eq. MA-2)
    l_t     = 1/2 delta_t^T Sigma_t^{-1} delta_t = 2 s_t^2 n^T Sigma_t^{-1} n        (eq. MA-3)
    w_t     = 1 / (1 + exp(l_t))                                                    (eq. MA-4)
    M(U)    = sum_{t=1}^K w_t (1 - w_t) ||delta_t||^2                               (eq. MA-5)

The measurements are equal at ``x_t`` and ``x'_t``, so the posterior odds of the mirror
hypothesis are its prior odds: the density ratio ``exp(-l_t)`` of the spread at the two
points (two modes of equal width).  ``w (1 - w) ||delta||^2`` is the trace the two-component
mixture with weights ``1 - w, w`` and means ``delta`` apart adds to the covariance of one
Gaussian.  A plan pays for running close to the line while its spread across it is large.
The objective ``mirror_aware`` is ``lin_aware`` plus ``M(U)``
(:class:`~og_planner.core.planning.objectives.PlanFunctions`); its promise is ``lin_aware``'s
``P^+_t`` and its filter the Gaussian sum (``gsf``), which keeps the mirror as a component.

Derivatives (exact).  With ``a = w (1 - w)``, ``da/dl = -a (1 - 2 w)``, ``q = n^T S^{-1} n``,
``l = 2 s^2 q``, ``m = S^{-1} n``::

    dM/dx_t     = [8 s a + 4 s^2 (da/dl) 4 s q] n                                   (eq. MA-6)
    dM/dSigma_t = 4 s^2 (da/dl) 2 s^2 (-m m^T) = -8 s^4 (da/dl) m m^T               (eq. MA-7)

``dM/dSigma_t`` is handed to the adjoint of ``lin_aware``
(:meth:`~og_planner.core.planning.lin_aware.LinAwareModel.backward`), which carries it into
the controls through eqs. LA-1..LA-7.

A mirror exists (:func:`mirror_line`) when the motion is the 2-D single integrator, every row
is a range or range-squared row of a known beacon (no landmark covariances, which would make
``R`` depend on the orientation), and the beacons lie on one line within
:data:`COLLINEAR_TOLERANCE`.  Otherwise ``M = 0`` and ``mirror_aware`` equals ``lin_aware``
exactly.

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
    if lm.shape[0] < 2:
        return None, "no mirror: fewer than 2 beacons (a circle of positions, not two)"
    c = lm.mean(axis=0)
    _, _, vt = np.linalg.svd(lm - c)
    normal = vt[-1] / np.linalg.norm(vt[-1])
    dist = float(np.abs((lm - c) @ normal).max())
    if dist > tol:
        return None, (f"no mirror: the {lm.shape[0]} beacons are not collinear "
                      f"(largest distance {dist:.3g} m > {tol:g} m)")
    return (c, normal), f"mirror across the line of {lm.shape[0]} beacons"


class MirrorModel:
    """Forward pass (eqs. MA-1..MA-5) and its exact adjoint (eqs. MA-6, MA-7) for one problem.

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
    point, normal : ndarray, shape (2,)
        A point of the beacon line and its unit normal (zeros without a mirror).
    log_ratio, weight : ndarray, shape (K + 1,)
        ``l_t`` and ``w_t`` of the last :meth:`forward` (index 0 unused: 0 and 0).
    """

    def __init__(self, problem: PlanningProblem, tol: float = COLLINEAR_TOLERANCE) -> None:
        line, self.reason = mirror_line(problem, tol)
        self.exists = line is not None
        self.K = int(problem.horizon)
        self.point, self.normal = line if self.exists else (np.zeros(2), np.zeros(2))
        self.log_ratio = np.zeros(self.K + 1)
        self.weight = np.zeros(self.K + 1)

    def forward(self, X: np.ndarray, Sigma: np.ndarray) -> float:
        """``M(U)`` (eq. MA-5) along the plan ``X`` (K + 1, n) with the spreads ``Sigma``.

        ``Sigma`` (K + 1, n, n): ``Sigma_t`` (index 0 unused); its position block is used.
        """
        if not self.exists:
            return 0.0
        nrm = self.normal
        s = (X[1:, :2] - self.point) @ nrm  # eq. MA-1
        m = np.linalg.solve(Sigma[1:, :2, :2], np.broadcast_to(nrm, (self.K, 2))[..., None])
        m = m[..., 0]
        q = m @ nrm
        lr = 2.0 * s * s * q  # eq. MA-3
        w = expit(-lr)
        self.log_ratio[1:], self.weight[1:] = lr, w
        self._tape = (s, m, q, w)
        return float(np.sum(4.0 * s * s * w * (1.0 - w)))

    def backward(self) -> Tuple[np.ndarray, np.ndarray]:
        """Adjoint of the last :meth:`forward`.

        Returns
        -------
        xbar : ndarray, shape (K + 1, 2)
            ``dM/dx_t`` (eq. MA-6; row 0 zero).
        Sbar : ndarray, shape (K + 1, 2, 2)
            ``dM/dSigma_t`` of the position block (eq. MA-7; index 0 zero).
        """
        xbar = np.zeros((self.K + 1, 2))
        Sbar = np.zeros((self.K + 1, 2, 2))
        if not self.exists:
            return xbar, Sbar
        s, m, q, w = self._tape
        a = w * (1.0 - w)
        da = -a * (1.0 - 2.0 * w)  # d a / d l
        s2 = s * s
        xbar[1:] = (8.0 * s * a + 4.0 * s2 * da * 4.0 * s * q)[:, None] * self.normal
        Sbar[1:] = (-8.0 * s2 * s2 * da)[:, None, None] * np.einsum("ti,tj->tij", m, m)
        return xbar, Sbar
