"""The filter models of the execution: their names, validation and measurement updates.

The tracker, the closed loop and the Monte Carlo execute a plan with one of three filter
models (:data:`FILTERS`), all over the same prior ``N(x^-, P^-)`` and measurement ``z``:
the EKF (filterpy's Joseph-form update, in :class:`og_planner.core.estimation.ekf.BeliefEKF`), the
iterated EKF (:func:`iekf_update`) and the statistically linearized update
(:func:`slr_update`). :class:`FilterSpec` / :func:`check_filter` name and validate the choice.

Iterated EKF (option ``filter="iekf"``; Bell & Cathey 1993, the Gauss-Newton iteration
for the MAP estimate of ``x`` given the prior ``N(x^-, P^-)`` and ``z``)::

    x_0 = x^-
    for i = 0 .. max_iterations - 1:
        H_i = H(x_i),  S_i = H_i P^- H_i^T + R,  K_i = P^- H_i^T S_i^{-1}
        x_{i+1} = x^- + K_i (z - h(x_i) - H_i (x^- - x_i))              (eq. IEKF)
        stop when ||x_{i+1} - x_i|| <= tolerance
    P = (I - K H) P^- (I - K H)^T + K R K^T     with the last K_i, H_i (Joseph form)

``R = R(x^-)`` throughout (as the planner and the EKF evaluate it). One iteration is the
EKF update (filterpy's, to round-off); on a linear model the first iterate is the exact
posterior and the second confirms it. An iterate on a range landmark (Jacobian undefined)
ends the iteration at the previous one.

Statistically linearized update (option ``filter="slr"``, :func:`slr_update`): the
regression of the ``lin_aware`` planner (:mod:`og_planner.core.planning.lin_aware`, eq. LA-4) over
the predicted belief, i.e. the Gauss-Hermite Kalman filter - the filter model the
linearization-aware plan assumes.

:func:`iekf_update` is the one implementation of the iterated update, used by
:class:`~og_planner.core.estimation.ekf.BeliefEKF` and through it by
:class:`~og_planner.core.execution.closed_loop.ClosedLoop` and the Monte Carlo.

No rclpy import here (numpy and the core only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Optional, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.regression import (
    node_measurements,
    position_nodes,
    quadrature_rule,
    statistical_regression,
)
from og_planner.core.models.observation_model import ObservationModel

__all__ = [
    "FILTERS",
    "DEFAULT_IEKF_MAX_ITERATIONS",
    "DEFAULT_IEKF_TOLERANCE",
    "FilterSpec",
    "check_filter",
    "iekf_update",
    "slr_update",
]

#: Filter models of the execution: the EKF, the iterated EKF and the statistically
#: linearized (Gauss-Hermite) Kalman filter of the ``lin_aware`` plan.
FILTERS = ("ekf", "iekf", "slr")
#: Default iteration cap of the iterated EKF.
DEFAULT_IEKF_MAX_ITERATIONS = 20
#: Default stop tolerance of the iterated EKF, ``||x_{i+1} - x_i||`` [state units].
DEFAULT_IEKF_TOLERANCE = 1e-10


@dataclass(frozen=True)
class FilterSpec:
    """A validated filter choice (see :func:`check_filter`).

    Attributes
    ----------
    name : {"ekf", "iekf", "slr"}
    max_iterations : int
        Iteration cap of the iterated update (1 for the EKF).
    tolerance : float
        Stop tolerance of the iterated update.
    quadrature : str
        ``slr``: the quadrature rule
        (:func:`og_planner.core.estimation.regression.quadrature_rule`).
    """

    name: str = "ekf"
    max_iterations: int = 1
    tolerance: float = DEFAULT_IEKF_TOLERANCE
    quadrature: str = "gh"

    def to_dict(self) -> dict:
        """``{"name", "max_iterations", "tolerance", "quadrature"}`` (JSON-able)."""
        return {"name": self.name, "max_iterations": int(self.max_iterations),
                "tolerance": float(self.tolerance), "quadrature": self.quadrature}


def check_filter(filter: Any = "ekf", max_iterations: Optional[int] = None,
                 tolerance: Optional[float] = None) -> FilterSpec:
    """Validate a filter name and the iterated EKF's parameters.

    Parameters
    ----------
    filter : {"ekf", "iekf", "slr"} or FilterSpec
        A spec is re-checked and returned (``max_iterations``/``tolerance`` must then be None).
    max_iterations : int, optional
        ``iekf``: iteration cap ``>= 1`` (default :data:`DEFAULT_IEKF_MAX_ITERATIONS`);
        ``ekf``, ``slr``: must be None or 1.
    tolerance : float, optional
        Stop tolerance, finite and ``> 0`` (default :data:`DEFAULT_IEKF_TOLERANCE`).

    Returns
    -------
    FilterSpec

    Raises
    ------
    ProblemError
        Naming the field: ``filter``, ``iekf_max_iterations`` or ``iekf_tolerance``.
    """
    if isinstance(filter, FilterSpec):
        if max_iterations is not None or tolerance is not None:
            raise ProblemError.for_field("filter", filter, "a FilterSpec takes no extra parameters")
        spec = check_filter(filter.name, filter.max_iterations, filter.tolerance)
        quadrature_rule(filter.quadrature)
        return FilterSpec(spec.name, spec.max_iterations, spec.tolerance, filter.quadrature)
    if filter not in FILTERS:
        raise ProblemError.for_field("filter", filter, f"unknown filter; expected one of {FILTERS}")
    default_cap = DEFAULT_IEKF_MAX_ITERATIONS if filter == "iekf" else 1
    cap = default_cap if max_iterations is None else max_iterations
    if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap < 1:
        raise ProblemError.for_field("iekf_max_iterations", cap, "must be an integer >= 1")
    if filter != "iekf" and cap != 1:
        raise ProblemError.for_field("iekf_max_iterations", cap,
                                     f"the {filter} filter does one update; use filter='iekf' "
                                     "to iterate")
    tol = DEFAULT_IEKF_TOLERANCE if tolerance is None else tolerance
    try:
        tol_f = float(tol)
    except (TypeError, ValueError):
        raise ProblemError.for_field("iekf_tolerance", tol, "must be a finite number > 0") from None
    if isinstance(tol, bool) or not (np.isfinite(tol_f) and tol_f > 0.0):
        raise ProblemError.for_field("iekf_tolerance", tol, "must be a finite number > 0")
    return FilterSpec(str(filter), int(cap), tol_f)


def iekf_update(x_prior: np.ndarray, P_prior: np.ndarray, z: np.ndarray,
                h: Callable[[np.ndarray], np.ndarray], H: Callable[[np.ndarray], np.ndarray],
                R: np.ndarray, residual: Callable[[np.ndarray, np.ndarray], np.ndarray],
                max_iterations: int, tolerance: float
                ) -> Tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray]:
    """Apply the iterated EKF measurement update (Gauss-Newton; eq. IEKF of the module docstring).

    Parameters
    ----------
    x_prior, P_prior : ndarray
        Predicted mean and covariance ``x^-, P^-``.
    z : ndarray, shape (dim,)
    h, H : callable
        ``h(x)`` (dim,) and its Jacobian ``H(x)`` (dim, n_x) for the measured rows.
    R : ndarray, shape (dim, dim)
        Noise covariance (at ``x^-``).
    residual : callable
        ``residual(z, h(x))`` (angle wrapping for bearing).
    max_iterations : int
        Iteration cap ``>= 1`` (1 = the EKF update).
    tolerance : float
        Stop when ``||x_{i+1} - x_i|| <= tolerance``.

    Returns
    -------
    x, P : ndarray
        Posterior mean and Joseph-form covariance.
    iterations : int
        Gauss-Newton steps taken.
    K, S : ndarray
        Gain and innovation covariance of the last iteration.

    Raises
    ------
    ObservationSingularityError
        Only when ``H(x^-)`` itself is undefined (later iterates on a landmark stop the
        iteration at the previous one).
    """
    xp = np.asarray(x_prior, dtype=float).reshape(-1)
    Pp = np.asarray(P_prior, dtype=float)
    x_i = xp
    Hi = H(x_i)
    x_new, K, S, Hk = xp, None, None, Hi
    it = 0
    for it in range(1, int(max_iterations) + 1):
        PHT = Pp @ Hi.T
        S = Hi @ PHT + R
        K = PHT @ np.linalg.inv(S)
        Hk = Hi
        x_new = xp + K @ (residual(z, h(x_i)) - Hi @ (xp - x_i))
        if it == max_iterations or float(np.linalg.norm(x_new - x_i)) <= tolerance:
            break
        try:
            Hi = H(x_new)
        except ProblemError:  # an iterate on a landmark: keep the last full step
            break
        x_i = x_new
    I_KH = np.eye(xp.size) - K @ Hk
    P = I_KH @ Pp @ I_KH.T + K @ R @ K.T
    return x_new, 0.5 * (P + P.T), it, K, S


def slr_update(x_prior: np.ndarray, P_prior: np.ndarray, z: np.ndarray, rows: np.ndarray,
               observation: ObservationModel, R: np.ndarray,
               residual: Callable[[np.ndarray, np.ndarray], np.ndarray], quadrature: str = "gh"
               ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Statistically linearized measurement update (the filter model of ``lin_aware``).

    The regression of :func:`og_planner.core.estimation.regression.statistical_regression` over the
    predicted belief ``N(x^-, P^-)`` (nodes on the position marginal, ``L L^T = P^-_pp``;
    exact for a Gaussian since ``h`` depends on the position only)::

        Hbar  = [M L^{-1}, 0],  Omega = Cov_w(h) - M M^T,  S = Hbar P^- Hbar^T + R + Omega
        K     = P^- Hbar^T S^{-1},   x = x^- + K (z - E_w[h])
        P     = (I - K Hbar) P^- (I - K Hbar)^T + K (R + Omega) K^T

    With the Gauss-Hermite rule this is the Gauss-Hermite Kalman filter (Ito & Xiong 2000);
    ``S`` equals ``Cov_w(h) + R``.

    Parameters
    ----------
    x_prior, P_prior : ndarray
    z : ndarray, shape (dim,)
    rows : ndarray of int
        Observation-model rows of ``z``.
    observation : ObservationModel
    R : ndarray, shape (dim, dim)
    residual : callable
    quadrature : {"gh", "ut"}, optional

    Returns
    -------
    x, P, K, S : ndarray

    Raises
    ------
    numpy.linalg.LinAlgError
        ``P^-_pp`` not positive definite.
    """
    xp = np.asarray(x_prior, dtype=float).reshape(-1)
    Pp = np.asarray(P_prior, dtype=float)
    xi, w = quadrature_rule(quadrature)
    Lc = np.linalg.cholesky(Pp[:2, :2])
    Xs = position_nodes(xp, Lc, xi)
    y = node_measurements(observation, Xs, xp)[:, rows]
    ybar, M, _, Om = statistical_regression(y, xi, w)
    Hb = np.zeros((y.shape[1], xp.size))
    Hb[:, :2] = M @ np.linalg.inv(Lc)
    Re = R + Om
    PHT = Pp @ Hb.T
    S = Hb @ PHT + Re
    K = PHT @ np.linalg.inv(S)
    x = xp + K @ residual(z, ybar)
    I_KH = np.eye(xp.size) - K @ Hb
    P = I_KH @ Pp @ I_KH.T + K @ Re @ K.T
    return x, 0.5 * (P + P.T), K, 0.5 * (S + S.T)
