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

Over more than the position (issue 17: the bearing rows of a unicycle depend on its heading)
the regression spans the state components ``d`` the measured rows depend on
(:func:`regression_dims`: the position, and the heading when a measured row's
``dh/dtheta != 0``), with the ``n_d``-D rules of :func:`state_quadrature` (``gh``: ``3^{n_d}``
nodes; ``ut``: ``2 n_d + 1``, ``kappa = 3 - n_d``), nodes ``chi_j = m + L xi_j`` on those
components (:func:`state_nodes`, ``L L^T = Sigma_dd``) and node values whose angular rows are
unwrapped around the value at the mean (:func:`node_values`). As ``h`` depends on ``x_d``
only, this is the regression over the full state for a Gaussian: ``Cov(h, x) Sigma^{-1} =
[Cov(h, x_d) Sigma_dd^{-1}, 0]`` (``E[x_o | x_d]`` is linear in ``x_d``), so ``Hbar`` is
``M L^{-1}`` on the columns ``d`` and 0 elsewhere. The functions above stay the position's
(:mod:`og_planner.core.planning.lin_aware` uses them); :func:`node_values` equals
:func:`node_measurements` where that one applies (no heading, one kind of row).
numpy only.
"""

from __future__ import annotations

from typing import Any, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.observation_model import wrap_angle

__all__ = ["QUADRATURES", "DEFAULT_QUADRATURE", "quadrature_rule", "position_nodes",
           "node_measurements", "statistical_regression", "state_quadrature",
           "regression_dims", "state_nodes", "node_values"]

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


def state_quadrature(name: str, n: int) -> Tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of an ``n``-D standard-normal quadrature (:func:`quadrature_rule` at 2).

    ``gh``: the ``3^n`` Gauss-Hermite product rule (nodes ``0, +-sqrt 3``, weights ``2/3,
    1/6``, the product order of :func:`quadrature_rule`); ``ut``: the unscented transform with
    ``kappa = 3 - n`` (``2 n + 1`` points ``0, +-sqrt(n + kappa) e_k``, weights ``kappa / (n +
    kappa)`` and ``1 / (2 (n + kappa))``; the centre weight is 0 at ``n = 3``). Both
    integrate polynomials up to degree 3 exactly (``gh``: degree 5 per axis).

    Parameters
    ----------
    name : {"gh", "ut"}
    n : int
        Dimension, 1..3.

    Returns
    -------
    xi : ndarray, shape (J, n)
    w : ndarray, shape (J,)
        Weights summing to 1 (``sum w xi = 0``, ``sum w xi xi^T = I``).
    """
    if name not in QUADRATURES:
        quadrature_rule(name)  # raises naming the quadrature
    if isinstance(n, bool) or int(n) != n or not 1 <= n <= 3:
        raise ProblemError.for_field("n", n, "the regression spans 1 to 3 state components")
    n = int(n)
    if n == 2:
        return quadrature_rule(name)
    s3 = np.sqrt(3.0)
    if name == "gh":
        grids = np.meshgrid(*([np.array([-s3, 0.0, s3])] * n), indexing="ij")
        wgrids = np.meshgrid(*([np.array([1.0, 4.0, 1.0]) / 6.0] * n), indexing="ij")
        return (np.stack([g.ravel() for g in grids], axis=1),
                np.prod(np.stack([g.ravel() for g in wgrids], axis=1), axis=1))
    kappa = 3.0 - n
    xi = np.zeros((2 * n + 1, n))
    for k in range(n):
        xi[1 + 2 * k, k], xi[2 + 2 * k, k] = s3, -s3
    return xi, np.array([kappa / 3.0] + [1.0 / 6.0] * (2 * n))


def regression_dims(obs: Any, rows: np.ndarray, n_x: int) -> np.ndarray:
    """State components the rows ``rows`` of ``obs`` depend on, shape ``(2,)`` or ``(3,)``.

    The position ``(0, 1)``, and ``obs.heading_index`` when a measured row has
    ``heading_jacobian != 0`` (a heading-relative bearing).
    """
    h = getattr(obs, "heading_index", None)
    rows = np.asarray(rows, dtype=int).reshape(-1)
    if h is not None and h < n_x and np.any(np.asarray(obs.heading_jacobian)[rows] != 0.0):
        return np.array([0, 1, int(h)])
    return np.array([0, 1])


def state_nodes(x: np.ndarray, Lc: np.ndarray, xi: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Return states ``x`` with the components ``dims`` replaced by ``x[dims] + Lc xi_j``.

    ``x`` (..., n), ``Lc`` (..., n_d, n_d), ``xi`` (J, n_d); shape ``(..., J, n)``.
    :func:`position_nodes` for ``dims = (0, 1)``.
    """
    dims = np.asarray(dims, dtype=int)
    if dims.size == 2 and dims[0] == 0 and dims[1] == 1:
        return position_nodes(x, Lc, xi)
    x = np.asarray(x, dtype=float)
    Xs = np.repeat(x[..., None, :], xi.shape[0], axis=-2)
    Xs[..., dims] = Xs[..., dims] + xi @ np.swapaxes(Lc, -1, -2)
    return Xs


def node_values(obs: Any, Xs: np.ndarray, x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``h`` of the rows ``rows`` at the nodes, shape ``(..., J, d)``; angular rows unwrapped.

    Each angular row's node values are made continuous around its value at the centre,
    ``y_0 + wrap(y_j - y_0)``, ``y_0 = h(x)`` (the regression of a wrapped angle would see
    a jump of ``2 pi`` across the cut). ``Xs`` (..., J, n) from :func:`state_nodes`, ``x``
    (..., n) its centres. Equals :func:`node_measurements` (of those rows) for a model
    without heading and of one kind.
    """
    rows = np.asarray(rows, dtype=int).reshape(-1)
    x = np.asarray(x, dtype=float)
    if obs.heading_index is None and obs.kind in ("range", "range_squared", "bearing"):
        return node_measurements(obs, Xs, x)[..., rows]
    n = Xs.shape[-1]
    y = obs.values(Xs.reshape(-1, n)).reshape(Xs.shape[:-1] + (-1,))[..., rows]
    angular = np.asarray(obs.angular)[rows]
    if angular.any():
        y0 = obs.values(x.reshape(-1, n)).reshape(x.shape[:-1] + (1, -1))[..., rows]
        y = np.where(angular, y0 + wrap_angle(y - y0), y)
    return y
