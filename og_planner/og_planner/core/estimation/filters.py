"""The filter models of the execution: their names, validation and measurement updates.

The tracker, the closed loop and the Monte Carlo execute a plan with one of three filter
models (:data:`FILTERS`), all over the same prior ``N(x^-, P^-)`` and measurement ``z``:
the EKF (the Joseph-form update of filterpy's EKF, :func:`iekf_update` with one iteration),
the iterated EKF (:func:`iekf_update`) and the statistically linearized update
(:func:`slr_update`), each on a stack of N runs (arrays with a leading run axis).
:class:`FilterSpec` / :func:`check_filter` name and validate the choice.
Two more names select a multi-modal belief, built by
:func:`og_planner.core.estimation.beliefs.make_belief` instead of
:class:`~og_planner.core.estimation.ekf.BeliefBatch`: ``gsf``, the Gaussian-sum filter of
:mod:`og_planner.core.estimation.gaussian_sum` (a bank of EKF components; parameters
``max_components``, ``split_threshold``, ``prune_weight``), and ``pf``, the bootstrap particle
filter of :mod:`og_planner.core.estimation.particle` (parameter ``particles``), the reference
the Gaussian sum is measured against.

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

:func:`iekf_update` is the one implementation of the EKF and the iterated update, used by
:class:`~og_planner.core.estimation.ekf.BeliefBatch` and through it by the tracker's filter
and the Monte Carlo. Runs that iterate a different number of times, or stop on a landmark,
are masks, not Python branches.

No rclpy import here (numpy and the core only).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Optional, Tuple

import numpy as np

from og_planner.core.models.checks import positive_definite
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.regression import (
    node_values,
    quadrature_rule,
    regression_dims,
    state_nodes,
    state_quadrature,
    statistical_regression,
)
from og_planner.core.models.observation_model import ObservationModel

__all__ = [
    "FILTERS",
    "DEFAULT_IEKF_MAX_ITERATIONS",
    "DEFAULT_IEKF_TOLERANCE",
    "DEFAULT_MAX_COMPONENTS",
    "DEFAULT_PARTICLES",
    "DEFAULT_PRUNE_WEIGHT",
    "DEFAULT_SPLIT_THRESHOLD",
    "MULTIMODAL_FILTERS",
    "FilterSpec",
    "check_filter",
    "iekf_update",
    "joseph_covariance",
    "slr_update",
]

#: Filter models of the execution: the EKF, the iterated EKF, the statistically
#: linearized (Gauss-Hermite) Kalman filter of the ``lin_aware`` plan, the Gaussian-sum
#: filter and the bootstrap particle filter.
FILTERS = ("ekf", "iekf", "slr", "gsf", "pf")
#: The filters whose belief is not one Gaussian (built by ``beliefs.make_belief``).
MULTIMODAL_FILTERS = ("gsf", "pf")
#: Default bound on the Gaussian-sum filter's components per run.
DEFAULT_MAX_COMPONENTS = 8
#: Default split threshold of the Gaussian-sum filter: a component splits when the variance of
#: its linearization error along a direction exceeds this fraction of the noise variance of a
#: measured row (:mod:`og_planner.core.estimation.gaussian_sum`).
DEFAULT_SPLIT_THRESHOLD = 0.25
#: Default weight below which a Gaussian-sum component is pruned.
DEFAULT_PRUNE_WEIGHT = 1e-4
#: Default particles per run of the particle filter.
DEFAULT_PARTICLES = 4000
#: Default iteration cap of the iterated EKF.
DEFAULT_IEKF_MAX_ITERATIONS = 20
#: Default stop tolerance of the iterated EKF, ``||x_{i+1} - x_i||`` [state units].
DEFAULT_IEKF_TOLERANCE = 1e-10


@dataclass(frozen=True)
class FilterSpec:
    """A validated filter choice (see :func:`check_filter`).

    Attributes
    ----------
    name : {"ekf", "iekf", "slr", "gsf", "pf"}
    max_iterations : int
        Iteration cap of the iterated update (1 for the EKF).
    tolerance : float
        Stop tolerance of the iterated update.
    quadrature : str
        ``slr``: the quadrature rule
        (:func:`og_planner.core.estimation.regression.quadrature_rule`).
    max_components : int
        ``gsf``: components per run, ``>= 1`` (default :data:`DEFAULT_MAX_COMPONENTS`).
    split_threshold : float
        ``gsf``: the split threshold, ``> 0`` (``inf``: never split; default
        :data:`DEFAULT_SPLIT_THRESHOLD`).
    prune_weight : float
        ``gsf``: components lighter than this are pruned, in ``[0, 1)`` (default
        :data:`DEFAULT_PRUNE_WEIGHT`).
    particles : int
        ``pf``: particles per run, ``>= 2`` (default :data:`DEFAULT_PARTICLES`).
    """

    name: str = "ekf"
    max_iterations: int = 1
    tolerance: float = DEFAULT_IEKF_TOLERANCE
    quadrature: str = "gh"
    max_components: int = DEFAULT_MAX_COMPONENTS
    split_threshold: float = DEFAULT_SPLIT_THRESHOLD
    prune_weight: float = DEFAULT_PRUNE_WEIGHT
    particles: int = DEFAULT_PARTICLES

    def to_dict(self) -> dict:
        """Return the spec as JSON-able data.

        ``{"name", "max_iterations", "tolerance", "quadrature"}``, plus the parameters of
        ``gsf`` (``max_components``, ``split_threshold``, ``prune_weight``) or of ``pf``
        (``particles``) for those filters.
        """
        out = {"name": self.name, "max_iterations": int(self.max_iterations),
               "tolerance": float(self.tolerance), "quadrature": self.quadrature}
        if self.name == "gsf":
            out.update(max_components=int(self.max_components),
                       split_threshold=float(self.split_threshold),
                       prune_weight=float(self.prune_weight))
        elif self.name == "pf":
            out["particles"] = int(self.particles)
        return out


def check_filter(filter: Any = "ekf", max_iterations: Optional[int] = None,
                 tolerance: Optional[float] = None, *, max_components: Optional[int] = None,
                 split_threshold: Optional[float] = None, prune_weight: Optional[float] = None,
                 particles: Optional[int] = None) -> FilterSpec:
    """Validate a filter name and its parameters.

    Parameters
    ----------
    filter : {"ekf", "iekf", "slr", "gsf", "pf"} or FilterSpec
        A spec is re-checked and returned (the other parameters must then be None).
    max_iterations : int, optional
        ``iekf``: iteration cap ``>= 1`` (default :data:`DEFAULT_IEKF_MAX_ITERATIONS`);
        the other filters: must be None or 1.
    tolerance : float, optional
        Stop tolerance, finite and ``> 0`` (default :data:`DEFAULT_IEKF_TOLERANCE`).
    max_components, split_threshold, prune_weight : optional
        ``gsf`` only (:class:`FilterSpec`).
    particles : int, optional
        ``pf`` only (:class:`FilterSpec`).

    Returns
    -------
    FilterSpec

    Raises
    ------
    ProblemError
        Naming the field: ``filter``, ``iekf_max_iterations``, ``iekf_tolerance``,
        ``max_components``, ``split_threshold``, ``prune_weight`` or ``particles``.
    """
    extra = {"max_components": max_components, "split_threshold": split_threshold,
             "prune_weight": prune_weight, "particles": particles}
    if isinstance(filter, FilterSpec):
        if max_iterations is not None or tolerance is not None or any(
                v is not None for v in extra.values()):
            raise ProblemError.for_field("filter", filter, "a FilterSpec takes no extra parameters")
        given = {k: getattr(filter, k) for k in extra} if filter.name in MULTIMODAL_FILTERS \
            else {}
        if filter.name == "gsf":
            given.pop("particles")
        elif filter.name == "pf":
            for k in ("max_components", "split_threshold", "prune_weight"):
                given.pop(k)
        spec = check_filter(filter.name, filter.max_iterations, filter.tolerance, **given)
        quadrature_rule(filter.quadrature)
        return replace(spec, quadrature=filter.quadrature)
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
    own = {"gsf": ("max_components", "split_threshold", "prune_weight"),
           "pf": ("particles",)}.get(filter, ())
    for k, v in extra.items():
        if v is not None and k not in own:
            raise ProblemError.for_field(k, v, f"not a parameter of the {filter} filter")
    spec = FilterSpec(str(filter), int(cap), tol_f)
    if max_components is not None:
        if isinstance(max_components, bool) or not isinstance(
                max_components, (int, np.integer)) or max_components < 1:
            raise ProblemError.for_field("max_components", max_components,
                                         "must be an integer >= 1")
        spec = replace(spec, max_components=int(max_components))
    if particles is not None:
        if isinstance(particles, bool) or not isinstance(particles, (int, np.integer)) \
                or particles < 2:
            raise ProblemError.for_field("particles", particles, "must be an integer >= 2")
        spec = replace(spec, particles=int(particles))
    for name, value, ok, what in (
            ("split_threshold", split_threshold, lambda v: v > 0.0, "a number > 0 (inf: never)"),
            ("prune_weight", prune_weight, lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")):
        if value is None:
            continue
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ProblemError.for_field(name, value, f"must be {what}") from None
        if isinstance(value, bool) or np.isnan(v) or not ok(v):
            raise ProblemError.for_field(name, value, f"must be {what}")
        spec = replace(spec, **{name: v})
    return spec


def _mv(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix-vector product ``A_r v_r``: (N, a, b) x (N, b) -> (N, a)."""
    return (A @ v[..., None])[..., 0]


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def joseph_covariance(P_prior: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray
                      ) -> np.ndarray:
    """``(I - K H) P^- (I - K H)^T + K R K^T``, symmetrized, for a stack of runs (Joseph form)."""
    I_KH = np.eye(P_prior.shape[-1]) - K @ H
    return _sym(I_KH @ P_prior @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2))


def iekf_update(x_prior: np.ndarray, P_prior: np.ndarray, z: np.ndarray, h_prior: np.ndarray,
                H_prior: np.ndarray, R: np.ndarray, linearize: Callable[[np.ndarray], Tuple[
                    np.ndarray, np.ndarray, np.ndarray]],
                residual: Callable[[np.ndarray, np.ndarray], np.ndarray],
                max_iterations: int, tolerance: float
                ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Apply the iterated EKF measurement update to N runs at once (eq. IEKF, module docstring).

    One iteration (``max_iterations = 1``) is the EKF update, in filterpy's arithmetic
    (``K = P^- H^T S^{-1}``, ``x = x^- + K nu``, Joseph form). Runs iterate independently:
    a run stops when its step is below ``tolerance``, at the cap, or when its next iterate
    sits where ``H`` is undefined (it keeps that last full step); the others go on.

    Parameters
    ----------
    x_prior, P_prior : ndarray, shape (N, n), (N, n, n)
        Predicted means and covariances ``x^-, P^-``.
    z : ndarray, shape (N, d)
    h_prior, H_prior : ndarray, shape (N, d), (N, d, n)
        ``h(x^-)`` and ``H(x^-)`` of the measured rows (defined for every run).
    R : ndarray, shape (N, d, d)
        Noise covariances (at ``x^-``).
    linearize : callable
        ``linearize(X) -> (h, H, defined)`` of the measured rows at states ``X`` (M, n).
    residual : callable
        ``residual(z, h)`` (angle wrapping for bearing), elementwise.
    max_iterations : int
        Iteration cap ``>= 1``.
    tolerance : float
        Stop when ``||x_{i+1} - x_i|| <= tolerance``.

    Returns
    -------
    x, P : ndarray
        Posterior means and Joseph-form covariances.
    iterations : ndarray of int, shape (N,)
        Gauss-Newton steps taken per run.
    K, S : ndarray
        Gains and innovation covariances of each run's last iteration.
    """
    xp = np.asarray(x_prior, dtype=float)
    Pp = np.asarray(P_prior, dtype=float)
    N, n = xp.shape
    d = z.shape[1]
    x_i, h_i, H_i = xp.copy(), np.array(h_prior, dtype=float), np.array(H_prior, dtype=float)
    x_new = xp.copy()
    K = np.zeros((N, n, d))
    S = np.zeros((N, d, d))
    H_last = H_i.copy()
    iterations = np.zeros(N, dtype=int)
    active = np.arange(N)
    for it in range(1, int(max_iterations) + 1):
        if active.size == 0:
            break
        a = slice(None) if active.size == N else active  # every run: no gathers
        Ha = H_i[a]
        PHT = Pp[a] @ np.swapaxes(Ha, -1, -2)
        Sa = Ha @ PHT + R[a]
        Ka = PHT @ np.linalg.inv(Sa)
        innovation = residual(z[a], h_i[a]) - _mv(Ha, xp[a] - x_i[a])
        xn = xp[a] + _mv(Ka, innovation)
        K[a], S[a], H_last[a], x_new[a] = Ka, Sa, Ha, xn
        iterations[a] = it
        if it == max_iterations:
            break
        going = ~(np.linalg.norm(xn - x_i[a], axis=1) <= tolerance)
        cont, xc = active[going], xn[going]
        if cont.size:
            hc, Hc, ok = linearize(xc)
            cont, xc, hc, Hc = cont[ok], xc[ok], hc[ok], Hc[ok]
            x_i[cont], h_i[cont], H_i[cont] = xc, hc, Hc
        active = cont
    return x_new, joseph_covariance(Pp, K, H_last, R), iterations, K, S


def slr_update(x_prior: np.ndarray, P_prior: np.ndarray, z: np.ndarray, rows: np.ndarray,
               observation: ObservationModel, R: np.ndarray,
               residual: Callable[[np.ndarray, np.ndarray], np.ndarray], quadrature: str = "gh"
               ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Statistically linearized measurement update of N runs (the filter model of ``lin_aware``).

    The regression of :func:`og_planner.core.estimation.regression.statistical_regression` over the
    predicted belief ``N(x^-, P^-)``, on the state components ``d`` the measured rows depend on
    (:func:`~og_planner.core.estimation.regression.regression_dims`: the position, and the
    heading for the bearing rows of a unicycle; nodes ``x^-_d + L xi_j``, ``L L^T = P^-_dd``;
    the regression over the full state for a Gaussian, since ``h`` depends on ``x_d`` only),
    angular rows' node values unwrapped around their value at ``x^-``::

        Hbar  = M L^{-1} on the columns d (0 elsewhere),  Omega = Cov_w(h) - M M^T
        S     = Hbar P^- Hbar^T + R + Omega
        K     = P^- Hbar^T S^{-1},   x = x^- + K (z - E_w[h])
        P     = (I - K Hbar) P^- (I - K Hbar)^T + K (R + Omega) K^T

    With the Gauss-Hermite rule this is the Gauss-Hermite Kalman filter (Ito & Xiong 2000);
    ``S`` equals ``Cov_w(h) + R``.

    Parameters
    ----------
    x_prior, P_prior : ndarray, shape (N, n), (N, n, n)
    z : ndarray, shape (N, d)
    rows : ndarray of int, shape (d,)
        Observation-model rows of ``z``.
    observation : ObservationModel
    R : ndarray, shape (N, d, d)
    residual : callable
    quadrature : {"gh", "ut"}, optional

    Returns
    -------
    x, P, K, S : ndarray
        Posterior means and covariances, gains, innovation covariances (prior values for the
        runs that failed).
    ok : ndarray of bool, shape (N,)
        False where ``P^-_dd`` is not positive definite (no update).
    """
    xp = np.asarray(x_prior, dtype=float)
    Pp = np.asarray(P_prior, dtype=float)
    N, n = xp.shape
    d = z.shape[1]
    dims = regression_dims(observation, rows, n)
    position = dims.size == 2
    Pd = Pp[:, :2, :2] if position else Pp[:, dims[:, None], dims[None, :]]
    ok = positive_definite(Pd)
    x, P = xp.copy(), Pp.copy()
    K, S = np.zeros((N, n, d)), np.zeros((N, d, d))
    i = np.flatnonzero(ok)
    if i.size == 0:
        return x, P, K, S, ok
    xi, w = state_quadrature(quadrature, dims.size)
    Lc = np.linalg.cholesky(Pd[i])
    Xs = state_nodes(xp[i], Lc, xi, dims)
    y = node_values(observation, Xs, xp[i], rows)
    ybar, M, _, Om = statistical_regression(y, xi, w)
    Hb = np.zeros((i.size, d, n))
    if position:
        Hb[..., :2] = M @ np.linalg.inv(Lc)
    else:
        Hb[..., dims] = M @ np.linalg.inv(Lc)
    Re = R[i] + Om
    PHT = Pp[i] @ np.swapaxes(Hb, -1, -2)
    Si = Hb @ PHT + Re
    Ki = PHT @ np.linalg.inv(Si)
    x[i] = xp[i] + _mv(Ki, residual(z[i], ybar))
    P[i] = joseph_covariance(Pp[i], Ki, Hb, Re)
    K[i], S[i] = Ki, _sym(Si)
    return x, P, K, S, ok
