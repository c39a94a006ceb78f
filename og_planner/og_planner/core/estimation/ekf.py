"""The EKF of the tracker and of the Monte-Carlo evaluation.

One extended Kalman filter step, with the same models and the same linearization
convention as the planner (``docs/ARCHITECTURE.md`` "Time indexing", paper eq. riccati)::

    predict   x^-_{t+1} = f(x_t, u_t, 0)
              P^-_{t+1} = A_t P_t A_t^T + G_t Sigma_w G_t^T      A_t, G_t at (x_t, u_t)
    update    nu        = z_{t+1} - h(x^-_{t+1})                  (angles wrapped for bearing)
              S         = H P^- H^T + R                           H, R at x^-_{t+1}
              K         = P^- H^T S^{-1}
              x_{t+1}   = x^- + K nu
              P_{t+1}   = (I - K H) P^- (I - K H)^T + K R K^T     (Joseph form, symmetrized)

The filter is :class:`filterpy.kalman.ExtendedKalmanFilter` (its ``predict`` and its
Joseph-form ``update``) with the nonlinear motion model in ``predict_x``. With the true
system's noises zero and ``x_0 = x_hat_0`` the estimate stays on the nominal path, so
``A, G, H, R`` are evaluated exactly where the planner evaluates them and ``P_t`` equals
the planned ``P^+_t`` of :func:`og_planner.core.planning.riccati.covariance_evolution` to
round-off.

The measurement update is the EKF's (default), the iterated EKF's
(:func:`~og_planner.core.estimation.filters.iekf_update`, option ``filter="iekf"``) or the
statistically linearized one of the ``lin_aware`` plan
(:func:`~og_planner.core.estimation.filters.slr_update`, option ``filter="slr"``); those
updates and :class:`~og_planner.core.estimation.filters.FilterSpec` /
:func:`~og_planner.core.estimation.filters.check_filter`, which name and validate the choice,
live in :mod:`og_planner.core.estimation.filters`.

Measurements may cover a subset of the landmarks in any order: :meth:`BeliefEKF.rows`
maps landmark ids to the observation model's rows. An optional Mahalanobis gate
rejects a measurement whose normalized innovation squared ``nu^T S^{-1} nu`` exceeds the
chi-square quantile ``chi2.ppf(gate_probability, dim z)``; the step is then predict-only.

The consistency statistics (:func:`~og_planner.core.estimation.consistency.nees`,
:func:`~og_planner.core.estimation.consistency.nis_quantile`,
:func:`~og_planner.core.estimation.consistency.mean_nees_band`) live in their own module; the
closed-loop step that joins this filter and the LQG controller is
:class:`og_planner.core.execution.closed_loop.ClosedLoop` (a higher layer).

No rclpy import here (numpy, scipy and filterpy only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter

from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.consistency import nees, nis_quantile
from og_planner.core.estimation.filters import (
    check_filter,
    iekf_update,
    slr_update,
)
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel
from og_planner.core.models.problem import check_covariance

__all__ = [
    "check_gate_probability",
    "MeasurementError",
    "UpdateOutcome",
    "BeliefEKF",
    "wrap_angle",
]


class MeasurementError(ProblemError):
    """A measurement the filter cannot use (wrong model, unknown ids, bad values).

    The message names the offending field (``model``, ``landmark_ids``, ``values``,
    ``variances``) and its value, like every :class:`ProblemError`.
    """


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``.

    Parameters
    ----------
    a : array_like
        Angles [rad].

    Returns
    -------
    ndarray
        ``(a + pi) mod 2 pi - pi``.
    """
    return np.mod(np.asarray(a, dtype=float) + np.pi, 2.0 * np.pi) - np.pi


@dataclass
class UpdateOutcome:
    """What one measurement update did.

    Attributes
    ----------
    applied : bool
        True when the state and covariance were corrected; False for a predict-only
        step (gated measurement or singular Jacobian).
    gated : bool
        True when the Mahalanobis gate rejected the measurement.
    nis : float
        Normalized innovation squared ``nu^T S^{-1} nu`` (NaN if not computed).
    dim : int
        Number of scalar measurements used (the chi-square degrees of freedom).
    threshold : float
        Gate threshold ``chi2.ppf(gate_probability, dim)`` (``inf`` when the gate is off).
    innovation : ndarray, shape (dim,)
        ``nu = z - h(x^-)`` (wrapped for bearing).
    S : ndarray, shape (dim, dim)
        Innovation covariance ``H P^- H^T + R``.
    reason : str
        Empty when applied, else why not.
    iterations : int
        Gauss-Newton iterations of the update (1 for the EKF, 0 when not applied).
    """

    applied: bool
    gated: bool
    nis: float
    dim: int
    threshold: float
    innovation: np.ndarray
    S: np.ndarray
    reason: str = ""
    iterations: int = 0


class _ModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the state prediction ``x^- = f(x, u, 0)`` of a motion model."""

    def __init__(self, motion: MotionModel, dim_z: int) -> None:
        super().__init__(dim_x=motion.n_x, dim_z=dim_z, dim_u=motion.n_u)
        self._motion = motion

    def predict_x(self, u=0) -> None:  # filterpy hook
        self.x = np.asarray(self._motion.f(self.x, u), dtype=float)


def _symmetrize(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)



def check_gate_probability(q: Optional[float]) -> Optional[float]:
    """Check a Mahalanobis gate probability: ``None`` (no gate) or a float in ``(0, 1)``.

    Raises
    ------
    ProblemError
        ``q`` not a number in ``(0, 1)`` (naming ``gate_probability``).
    """
    if q is None:
        return None
    try:
        value = float(q)
    except (TypeError, ValueError):
        raise ProblemError.for_field("gate_probability", q, "must be a number in (0, 1)") from None
    if isinstance(q, bool) or not (0.0 < value < 1.0):
        raise ProblemError.for_field("gate_probability", q, "must be in (0, 1)")
    return value


class BeliefEKF:
    """Extended Kalman filter over a planning problem's motion and observation models.

    Parameters
    ----------
    motion : MotionModel
        ``f``, ``A``, ``G`` of the true system (paper eq. 1a).
    observation : ObservationModel
        ``h``, ``H``, ``R`` and the landmark ids of its rows.
    mean : array_like, shape (n_x,)
        Prior mean ``x_hat_0``.
    covariance : array_like, shape (n_x, n_x)
        Prior covariance ``Sigma_x0`` (symmetric PSD).
    process_noise : array_like, shape (n_w, n_w)
        ``Sigma_w``; the predict step adds ``G Sigma_w G^T``.
    gate_probability : float, optional
        Enables the Mahalanobis gate at this chi-square probability in ``(0, 1)``;
        ``None`` (default) disables it.
    filter : {"ekf", "iekf", "slr"} or FilterSpec, optional
        The measurement update: filterpy's EKF update (default), the iterated EKF
        (:func:`iekf_update`) or the statistically linearized update of the ``lin_aware``
        plan's model (:func:`slr_update`, Gauss-Hermite).
    iekf_max_iterations, iekf_tolerance : optional
        The iterated EKF's cap (``>= 1``) and stop tolerance (finite, ``> 0``); see
        :func:`check_filter`.

    Raises
    ------
    ProblemError
        Shapes or covariances that do not fit the models.

    Attributes
    ----------
    filter : filterpy.kalman.ExtendedKalmanFilter
        The wrapped filter (its ``x``, ``P``, ``x_prior``, ``P_prior``, ``y``, ``S``,
        ``K`` hold the last step).
    step : int
        Index ``t`` of the current belief (0 = the prior).

    Examples
    --------
    >>> from og_planner.core.models.scenarios import load_scenario
    >>> p = load_scenario('paper_range_squared')
    >>> ekf = BeliefEKF(p.motion(), p.observation(), p.start_mean,
    ...                 p.initial_covariance, p.process_noise)
    >>> u = p.initial_guess()[0]
    >>> z = p.observation().h(p.motion().f(p.start_mean, u))
    >>> ekf.step_with(u, z).applied
    True
    """

    def __init__(
        self,
        motion: MotionModel,
        observation: ObservationModel,
        mean: Sequence[float],
        covariance: np.ndarray,
        process_noise: np.ndarray,
        gate_probability: Optional[float] = None,
        filter: Any = "ekf",
        iekf_max_iterations: Optional[int] = None,
        iekf_tolerance: Optional[float] = None,
    ) -> None:
        self.filter_spec = check_filter(filter, iekf_max_iterations, iekf_tolerance)
        self.motion = motion
        self.observation = observation
        n = motion.n_x
        x0 = finite_vector("mean", mean, n, f"for {motion.name}")
        P0 = np.asarray(covariance, dtype=float)
        check_covariance("covariance", P0, n)
        Sw = np.asarray(process_noise, dtype=float)
        check_covariance("process_noise", Sw, motion.n_w)
        self.process_noise = Sw
        self.gate_probability = check_gate_probability(gate_probability)
        self.filter = _ModelEKF(motion, observation.n_z)
        self.filter.x = x0.copy()
        self.filter.P = _symmetrize(P0)
        self.filter.x_prior, self.filter.P_prior = x0.copy(), self.filter.P.copy()
        self.filter.x_post, self.filter.P_post = x0.copy(), self.filter.P.copy()
        self.step = 0
        self._id_to_row = {int(i): r for r, i in enumerate(observation.landmark_ids)}

    # -- state -----------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """Current estimate ``x_hat_t`` (a copy), shape ``(n_x,)``."""
        return np.array(self.filter.x, dtype=float).reshape(-1)

    @property
    def P(self) -> np.ndarray:
        """Current covariance ``P_t`` (a copy), shape ``(n_x, n_x)``."""
        return np.array(self.filter.P, dtype=float)

    # -- measurements --------------------------------------------------------------
    def rows(self, landmark_ids: Sequence[int]) -> np.ndarray:
        """Observation-model rows of the given landmark ids, in the given order.

        Parameters
        ----------
        landmark_ids : sequence of int
            Ids of a measurement's values (any subset of the model's ids, any order).

        Returns
        -------
        ndarray of int, shape (len(landmark_ids),)

        Raises
        ------
        MeasurementError
            Empty, duplicate or unknown ids.
        """
        ids = [int(i) for i in np.asarray(landmark_ids).reshape(-1)]
        if not ids:
            raise MeasurementError.for_field("landmark_ids", ids, "empty: no landmark measured")
        if len(set(ids)) != len(ids):
            raise MeasurementError.for_field("landmark_ids", ids, "duplicate ids")
        unknown = [i for i in ids if i not in self._id_to_row]
        if unknown:
            raise MeasurementError.for_field(
                "landmark_ids", ids,
                f"unknown ids {unknown}; the plan's landmarks are "
                f"{sorted(self._id_to_row)}")
        return np.array([self._id_to_row[i] for i in ids], dtype=int)

    def check_measurement(
        self,
        model: str,
        landmark_ids: Sequence[int],
        values: Sequence[float],
        variances: Optional[Sequence[float]] = None,
    ) -> Tuple[np.ndarray, np.ndarray]:
        """Validate a measurement against the models; return ``(rows, z)``.

        Parameters
        ----------
        model : str
            Observation model of the values; must equal ``observation.kind``.
        landmark_ids : sequence of int
        values : sequence of float
            One finite value per id.
        variances : sequence of float, optional
            Reported noise variances: empty/None, or one finite ``>= 0`` value per id.
            They are checked, not used: the filter uses the model's ``R(x^-)``, as the
            planner does.

        Returns
        -------
        rows : ndarray of int
            Model rows (see :meth:`rows`).
        z : ndarray of float
            The values, ready for :meth:`update`.

        Raises
        ------
        MeasurementError
            The message names the field.
        """
        if model != self.observation.kind:
            raise MeasurementError.for_field(
                "model", model, f"the plan's observation model is {self.observation.kind!r}")
        ids = np.asarray(landmark_ids).reshape(-1)
        z = finite_vector("values", values, ids.size, "(one per landmark id)", MeasurementError)
        if variances is not None:
            var = np.asarray(variances, dtype=float).reshape(-1)
            if var.size not in (0, ids.size):
                raise MeasurementError.for_field(
                    "variances", var, f"{var.size} variances for {ids.size} landmark_ids")
            if var.size and not (np.all(np.isfinite(var)) and np.all(var >= 0.0)):
                raise MeasurementError.for_field("variances", var, "must be finite and >= 0")
        return self.rows(ids), z

    # -- filter steps --------------------------------------------------------------
    def predict(self, u: Sequence[float]) -> None:
        """Predict with the nonlinear motion model: ``x^- = f(x, u, 0)``, ``P^- = A P A^T + Q``.

        ``A = A(x_hat, u)`` and ``Q = G Sigma_w G^T`` with ``G = G(x_hat, u)``, both at the
        current estimate (before the prediction). Advances :attr:`step`.

        Parameters
        ----------
        u : array_like, shape (n_u,)
            The control applied, ``u_t``.
        """
        u = finite_vector("u", u, self.motion.n_u, f"for {self.motion.name}")
        x = self.x
        G = self.motion.G(x, u)
        self.filter.F = self.motion.A(x, u)
        self.filter.Q = G @ self.process_noise @ G.T
        self.filter.predict(u)
        self.filter.P = _symmetrize(self.filter.P)
        self.filter.P_prior = self.filter.P.copy()
        # A predict-only step leaves the prior as the posterior.
        self.filter.x_post, self.filter.P_post = self.x, self.P
        self.step += 1

    def _residual(self, z: np.ndarray, hx: np.ndarray) -> np.ndarray:
        nu = np.subtract(z, hx)
        return wrap_angle(nu) if self.observation.kind == "bearing" else nu

    def innovation(self, z: np.ndarray, rows: Optional[np.ndarray] = None
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Innovation of ``z`` at the current (predicted) estimate.

        Parameters
        ----------
        z : ndarray, shape (dim,)
        rows : ndarray of int, optional
            Model rows of ``z`` (default: all rows in model order).

        Returns
        -------
        nu, S, H, R : ndarray
            ``z - h(x^-)`` (wrapped for bearing), ``H P^- H^T + R``, ``H`` and ``R`` at ``x^-``.

        Raises
        ------
        ObservationSingularityError
            ``x^-`` on a landmark (range/bearing).
        """
        rows = np.arange(self.observation.n_z) if rows is None else np.asarray(rows, dtype=int)
        x = self.x
        H = self.observation.H(x)[rows]
        R = self.observation.R(x)[np.ix_(rows, rows)]
        nu = self._residual(np.asarray(z, dtype=float).reshape(-1), self.observation.h(x)[rows])
        S = _symmetrize(H @ self.filter.P @ H.T + R)
        return nu, S, H, R

    def update(self, z: Sequence[float], rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """Correct the predicted belief with ``z`` (filterpy's Joseph-form update).

        ``H`` and ``R`` are evaluated at the predicted estimate ``x^-``. With the gate on,
        a measurement with ``nis > chi2.ppf(gate_probability, dim)`` is not applied.

        Parameters
        ----------
        z : array_like, shape (dim,)
            Measured values (already validated, see :meth:`check_measurement`).
        rows : array_like of int, optional
            Model rows of ``z`` (default: all rows in model order).

        Returns
        -------
        UpdateOutcome
        """
        z = np.asarray(z, dtype=float).reshape(-1)
        rows_arr = (np.arange(self.observation.n_z) if rows is None
                    else np.asarray(rows, dtype=int).reshape(-1))
        if z.shape != rows_arr.shape:
            raise MeasurementError.for_field("values", z,
                                             f"{z.size} values for {rows_arr.size} rows")
        dim = int(z.size)
        threshold = (nis_quantile(self.gate_probability, dim)
                     if self.gate_probability is not None else float("inf"))
        try:
            nu, S, H, R = self.innovation(z, rows_arr)
        except ProblemError as exc:  # ObservationSingularityError: x^- on a landmark
            return UpdateOutcome(False, False, float("nan"), dim, threshold, np.full(dim, np.nan),
                                 np.full((dim, dim), np.nan), f"not updated: {exc}")
        try:
            nis = float(nu @ scipy.linalg.solve(S, nu, assume_a="pos"))
        except (np.linalg.LinAlgError, ValueError):
            return UpdateOutcome(False, False, float("nan"), dim, threshold, nu, S,
                                 "not updated: innovation covariance S is not positive definite")
        if nis > threshold:
            return UpdateOutcome(False, True, nis, dim, threshold, nu, S,
                                 f"gated: NIS {nis:.4g} > chi2.ppf({self.gate_probability}, {dim})"
                                 f" = {threshold:.4g}")
        obs = self.observation
        spec = self.filter_spec
        iterations = 1
        if spec.name == "ekf":
            self.filter.update(
                z,
                HJacobian=lambda x: obs.H(x)[rows_arr],
                Hx=lambda x: obs.h(x)[rows_arr],
                R=R,
                residual=self._residual,
            )
        elif spec.name == "slr":
            try:
                x, P, K, S_last = slr_update(self.x, self.filter.P, z, rows_arr, obs, R,
                                             self._residual, spec.quadrature)
            except np.linalg.LinAlgError as exc:
                return UpdateOutcome(False, False, nis, dim, threshold, nu, S,
                                     f"not updated: statistical linearization failed ({exc})")
            self.filter.x, self.filter.P, self.filter.K, self.filter.S = x, P, K, S_last
            self.filter.y = nu
        else:
            x, P, iterations, K, S_last = iekf_update(
                self.x, self.filter.P, z, lambda x: obs.h(x)[rows_arr],
                lambda x: obs.H(x)[rows_arr], R, self._residual,
                spec.max_iterations, spec.tolerance)
            self.filter.x, self.filter.P, self.filter.K, self.filter.S = x, P, K, S_last
            self.filter.y = nu
        self.filter.x = np.asarray(self.filter.x, dtype=float).reshape(-1)
        self.filter.P = _symmetrize(self.filter.P)
        self.filter.x_post, self.filter.P_post = self.x, self.P
        return UpdateOutcome(True, False, nis, dim, threshold, nu, S, iterations=iterations)

    def step_with(self, u: Sequence[float], z: Optional[Sequence[float]],
                  rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """One full step: :meth:`predict` with ``u``, then :meth:`update` with ``z``.

        Parameters
        ----------
        u : array_like, shape (n_u,)
        z : array_like or None
            ``None`` gives a predict-only step.
        rows : array_like of int, optional

        Returns
        -------
        UpdateOutcome
        """
        self.predict(u)
        if z is None:
            dim = 0
            return UpdateOutcome(False, False, float("nan"), dim, float("inf"), np.zeros(0),
                                 np.zeros((0, 0)), "not updated: no measurement")
        return self.update(z, rows)

    def nees(self, x_true: Sequence[float]) -> float:
        """:func:`nees` of the current belief against a true state."""
        return nees(x_true, self.x, self.P)
