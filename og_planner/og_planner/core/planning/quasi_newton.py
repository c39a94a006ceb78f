"""The structured quasi-Newton Hessian of ``lin_aware``: the exact T-LQG Hessian plus SR1.

Used by :meth:`og_planner.core.planning.objectives.PlanFunctions.hess`;
docs/LINEARIZATION_AWARE.md says why it was chosen. The T-LQG part is any object with the
:class:`ExactHessian` protocol (the T-LQG ``PlanFunctions`` of the same problem).
"""

from __future__ import annotations

from typing import Optional, Protocol

import numpy as np

__all__ = ["ExactHessian", "QuasiNewtonCorrection"]


class ExactHessian(Protocol):
    """An objective of ``n_vars`` variables with its exact gradient and Hessian."""

    n_vars: int

    def grad(self, z: np.ndarray) -> np.ndarray:
        """Return the gradient at ``z``."""

    def hess(self, z: np.ndarray) -> np.ndarray:
        """Return the Hessian at ``z``."""


class QuasiNewtonCorrection:
    """Structured quasi-Newton Hessian of ``lin_aware``: ``H_tlqg(z) + B``.

    ``lin_aware = tlqg + (lin_aware - tlqg)``: the first part gets its exact Hessian
    (:func:`og_planner.core.planning.hessian.tlqg_hessian`), the correction ``d(z) = grad lin_aware
    - grad tlqg`` (zero as the noise goes to zero) a symmetric-rank-one estimate ``B``
    (Nocedal & Wright 2006, eq. 6.24; ``B_0 = 0``, the update skipped when
    ``|r^T s| <= 1e-8 ||r|| ||s||``)::

        s = z_k - z_{k-1},  y = d(z_k) - d(z_{k-1}),  r = y - B s,  B <- B + r r^T / (r^T s)

    SR1, not BFGS: the correction need not be convex. The interior point's inertia
    correction keeps the Newton matrix positive definite.

    Parameters
    ----------
    tlqg : ExactHessian
        T-LQG of the same problem (2-D single integrator).
    """

    def __init__(self, tlqg: ExactHessian) -> None:
        self.tlqg = tlqg
        self._z: Optional[np.ndarray] = None
        self._d: Optional[np.ndarray] = None
        self.B = np.zeros((tlqg.n_vars, tlqg.n_vars))
        self.updates = 0

    def hess(self, z: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """``H_tlqg(z) + B`` after the SR1 update with the step to ``z``.

        Parameters
        ----------
        z : ndarray
            The iterate.
        grad : ndarray
            The exact ``lin_aware`` gradient at ``z``.
        """
        z = np.array(z, dtype=float)
        Ht = self.tlqg.hess(z)
        d = np.asarray(grad, dtype=float) - self.tlqg.grad(z)
        if self._z is not None:
            s = z - self._z
            r = (d - self._d) - self.B @ s
            rs = float(r @ s)
            if abs(rs) > 1e-8 * float(np.linalg.norm(r) * np.linalg.norm(s)):
                self.B += np.outer(r, r) / rs
                self.updates += 1
        self._z, self._d = z, d.copy()
        return Ht + self.B
