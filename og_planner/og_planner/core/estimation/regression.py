"""Statistical linear regression of a measurement model over a Gaussian spread.

The linearization of ``h`` over ``N(m, Sigma)`` (Lefebvre et al. 2002; Arasaratnam & Haykin
2007) with quadrature nodes ``chi_j = m + L xi_j`` (``L L^T`` the position block of
``Sigma``, weights ``w_j > 0``, ``sum w xi = 0``, ``sum w xi xi^T = I``)::

    M     = sum_j w_j y_j xi_j^T,   y_j = h(chi_j)
    Hbar  = M L^{-1}                                                 (eq. LA-4a)
    Omega = Cov_w(y) - M M^T   (>= 0)                                (eq. LA-4b)

Shared by the statistically linearized filter update
(:func:`og_planner.core.estimation.filters.slr_update`) and the ``lin_aware`` objective
(:mod:`og_planner.core.planning.lin_aware`), so that plan and filter linearize alike.
Quadratures: ``gh`` - the 3 x 3 Gauss-Hermite product rule (nodes ``0, +-sqrt 3``, weights
``2/3, 1/6``); ``ut`` - the unscented transform with ``kappa = 3 - n = 1`` (5 points).
numpy only.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError

__all__ = ["QUADRATURES", "DEFAULT_QUADRATURE", "quadrature_rule", "position_nodes",
           "node_measurements", "statistical_regression"]

#: Quadrature rules for the expectations over ``N(x^p_t, Sigma_t)``.
QUADRATURES = ("gh", "ut")
#: The quadrature of the ``lin_aware`` objective.
DEFAULT_QUADRATURE = "gh"


def quadrature_rule(name: str) -> Tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of a 2-D standard-normal quadrature.

    Parameters
    ----------
    name : {"gh", "ut"}

    Returns
    -------
    xi : ndarray, shape (J, 2)
        Nodes (``sum w xi = 0``, ``sum w xi xi^T = I``).
    w : ndarray, shape (J,)
        Positive weights summing to 1.
    """
    s3 = np.sqrt(3.0)
    if name == "gh":
        nodes = np.array([-s3, 0.0, s3])
        wts = np.array([1.0, 4.0, 1.0]) / 6.0
        a, b = np.meshgrid(nodes, nodes, indexing="ij")
        wa, wb = np.meshgrid(wts, wts, indexing="ij")
        return np.c_[a.ravel(), b.ravel()], (wa * wb).ravel()
    if name == "ut":
        xi = np.array([[0.0, 0.0], [s3, 0.0], [-s3, 0.0], [0.0, s3], [0.0, -s3]])
        return xi, np.array([1.0 / 3.0] + [1.0 / 6.0] * 4)
    raise ProblemError.for_field("quadrature", name,
                                 f"unknown quadrature; expected one of {QUADRATURES}")


def position_nodes(x: np.ndarray, Lc: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Return states ``x`` with the position replaced by the nodes ``x[:2] + Lc xi_j``.

    ``x`` (..., n) and ``Lc`` (..., 2, 2) may carry leading (run) axes; shape ``(..., J, n)``.
    """
    x = np.asarray(x, dtype=float)
    Xs = np.repeat(x[..., None, :], xi.shape[0], axis=-2)
    Xs[..., :2] = Xs[..., :2] + xi @ np.swapaxes(Lc, -1, -2)
    return Xs


def node_measurements(obs: Any, Xs: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``h`` at the nodes, shape ``(..., J, L)``; bearings made continuous around ``h(x)``.

    ``Xs`` (..., J, n) from :func:`position_nodes`, ``x`` (..., n) its centres.
    """
    d = Xs[..., :, None, :2] - obs.landmarks
    kind = obs.kind
    if kind == "range":
        return np.sqrt(np.einsum("...jli,...jli->...jl", d, d))
    if kind == "range_squared":
        return 0.5 * np.einsum("...jli,...jli->...jl", d, d)
    y = np.arctan2(d[..., 1], d[..., 0])
    x = np.asarray(x, dtype=float)
    y0 = obs.h(x) if x.ndim == 1 else obs.values(x.reshape(-1, x.shape[-1])).reshape(
        x.shape[:-1] + (1, obs.n_z))
    return y0 + np.mod(y - y0 + np.pi, 2.0 * np.pi) - np.pi


def statistical_regression(y: np.ndarray, xi: np.ndarray, w: np.ndarray
                           ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Statistical linear regression of node values on the standardized nodes (eq. LA-4).

    Parameters
    ----------
    y : ndarray, shape (..., J, L)
        ``h(chi_j)`` (leading axes: one regression per run).
    xi, w : ndarray
        The quadrature (:func:`quadrature_rule`).

    Returns
    -------
    ybar : ndarray, shape (..., L)
        ``E[h]``.
    M : ndarray, shape (..., L, 2)
        ``sum_j w_j y_j xi_j^T`` (``Hbar = M L^{-1}``).
    Dy : ndarray, shape (..., J, L)
        ``y_j - ybar``.
    Omega : ndarray, shape (..., L, L)
        The regression residual ``Cov_w(y) - M M^T`` (PSD).
    """
    ybar = w @ y
    M = np.swapaxes(w[:, None] * y, -1, -2) @ xi
    Dy = y - ybar[..., None, :]
    Om = np.swapaxes(w[:, None] * Dy, -1, -2) @ Dy - M @ np.swapaxes(M, -1, -2)
    return ybar, M, Dy, 0.5 * (Om + np.swapaxes(Om, -1, -2))
