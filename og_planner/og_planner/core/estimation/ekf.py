"""The EKF of the tracker and of the Monte-Carlo evaluation.

One extended Kalman filter step, with the same models and the same linearization
convention as the planner (``docs/ARCHITECTURE.md`` "Time indexing", paper eq. riccati)::

    predict   x^-_{t+1} = f(x_t, u_t, 0)
              P^-_{t+1} = A_t P_t A_t^T + G_t Sigma_w G_t^T      A_t, G_t at (x_t, u_t)
    update    nu        = z_{t+1} - h(x^-_{t+1})                  (bearing rows wrapped)
              S         = H P^- H^T + R                           H, R at x^-_{t+1}
              K         = P^- H^T S^{-1}
              x_{t+1}   = x^- + K nu
              P_{t+1}   = (I - K H) P^- (I - K H)^T + K R K^T     (Joseph form, symmetrized)

The arithmetic is that of :class:`filterpy.kalman.ExtendedKalmanFilter` (its ``predict``
``P = F P F^T + Q`` and its Joseph-form ``update``, the tests' independent reference) on
stacks of runs: :class:`BeliefBatch` holds N beliefs with a leading run axis and steps them
together; :class:`BeliefEKF`, the tracker's filter, is a batch of one. With the true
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

Measurements may cover any subset of the model's rows in any order: :meth:`BeliefEKF.rows`
maps (landmark id, kind) pairs to the observation model's rows (a batch shares its rows; the
runs without a measurement are masked); the innovations of the subset's angular (bearing)
rows are wrapped to ``[-pi, pi)`` (``ObservationModel.residual``), in the update and in the
NIS of the gate alike. An optional Mahalanobis gate rejects a measurement whose normalized
innovation squared ``nu^T S^{-1} nu`` exceeds the chi-square quantile
``chi2.ppf(gate_probability, dim z)``; the step is then predict-only. Every run's outcome is
a status (:data:`APPLIED`, :data:`GATED`, ...) in a :class:`BatchOutcome`, not a branch.

The consistency statistics (:func:`~og_planner.core.estimation.consistency.nees`,
:func:`~og_planner.core.estimation.consistency.nis_quantile`,
:func:`~og_planner.core.estimation.consistency.mean_nees_band`) live in their own module; the
closed-loop step that joins this filter and the LQG controller is
:class:`og_planner.core.execution.closed_loop.ClosedLoop` (a higher layer).

No rclpy import here (numpy and scipy only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.checks import finite_vector, positive_definite
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.consistency import nees, nis_quantile
from og_planner.core.estimation.filters import (
    MULTIMODAL_FILTERS,
    check_filter,
    iekf_update,
    slr_update,
)
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ROW_KINDS, ObservationModel
from og_planner.core.models.problem import check_covariance

__all__ = [
    "APPLIED",
    "GATED",
    "SINGULAR",
    "S_NOT_PD",
    "SLR_FAILED",
    "NO_MEASUREMENT",
    "BatchOutcome",
    "BeliefBatch",
    "MomentBelief",
    "check_gate_probability",
    "judge_innovations",
    "MeasurementError",
    "UpdateOutcome",
    "measurement_rows",
    "BeliefEKF",
]


class MeasurementError(ProblemError):
    """A measurement the filter cannot use (wrong model, unknown ids, bad values).

    The message names the offending field (``model``, ``landmark_ids``, ``values``,
    ``variances``) and its value, like every :class:`ProblemError`.
    """


def measurement_rows(observation: ObservationModel, landmark_ids: Sequence[int],
                     kinds: Optional[Sequence[str]] = None) -> np.ndarray:
    """Return the observation-model rows of a measurement's values, by (landmark id, kind).

    Parameters
    ----------
    observation : ObservationModel
    landmark_ids : sequence of int
        The landmark of each value (any subset of the model's ids, any order).
    kinds : sequence of str, optional
        The kind of each value (``"range"``, ``"range_squared"`` or ``"bearing"``,
        ``RangeMeasurement.kinds``); None or empty: every value is of the model's single
        kind. A ``range_bearing`` measurement must name its kinds; it may hold any subset of
        its (id, kind) pairs (timed mode sends ranges and bearings apart).

    Returns
    -------
    ndarray of int, shape (len(landmark_ids),)

    Raises
    ------
    MeasurementError
        Empty, duplicate or unknown ids (``landmark_ids``); kinds missing, of the wrong
        length, unknown or not measured by the model, or an (id, kind) pair that is not a
        row (``kinds``).
    """
    obs = observation
    ids = [int(i) for i in np.asarray(landmark_ids).reshape(-1)]
    if not ids:
        raise MeasurementError.for_field("landmark_ids", ids, "empty: no landmark measured")
    given = [] if kinds is None else [str(k) for k in np.asarray(kinds, dtype=object)
                                      .reshape(-1)]
    model_kinds = sorted(set(obs.row_kinds.tolist()))
    if not given:
        if obs.kind not in ROW_KINDS:
            raise MeasurementError.for_field(
                "kinds", given, f"a {obs.kind!r} measurement must name the kind of each "
                f"value (one of {model_kinds})")
        kind_list = [obs.kind] * len(ids)
    elif len(given) != len(ids):
        raise MeasurementError.for_field("kinds", given,
                                         f"{len(given)} kinds for {len(ids)} landmark_ids")
    else:
        bad = sorted({k for k in given if k not in model_kinds})
        if bad:
            raise MeasurementError.for_field(
                "kinds", given, f"kinds {bad} are not measured by the plan's {obs.kind!r} "
                f"model (its kinds: {model_kinds})")
        kind_list = given
    pairs = list(zip(ids, kind_list))
    if len(set(pairs)) != len(pairs):
        raise MeasurementError.for_field(
            "landmark_ids", ids, "duplicate ids" if len(set(kind_list)) == 1
            else f"duplicate (id, kind) pairs {pairs}")
    known = [int(i) for i in obs.landmark_ids]
    unknown = [i for i in ids if i not in known]
    if unknown:
        raise MeasurementError.for_field(
            "landmark_ids", ids,
            f"unknown ids {unknown}; the plan's landmarks are {sorted(known)}")
    table = {(known[int(k)], str(kind)): r
             for r, (k, kind) in enumerate(zip(obs.row_landmarks, obs.row_kinds))}
    missing = [p for p in pairs if p not in table]
    if missing:
        raise MeasurementError.for_field(
            "kinds", kind_list,
            f"(id, kind) pairs {missing} are not rows of the plan's {obs.kind!r} model")
    return np.array([table[p] for p in pairs], dtype=int)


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
    ambiguous : bool
        A second mode of the belief carries weight after the step (the Gaussian-sum filter,
        :func:`og_planner.core.estimation.gaussian_sum.ambiguous_modes`; the particle filter,
        :func:`og_planner.core.estimation.particle.cloud_ambiguous`; always False for one
        Gaussian).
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
    ambiguous: bool = False


def _symmetrize(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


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



#: Per-run status of a measurement update (:attr:`BatchOutcome.status`).
APPLIED, GATED, SINGULAR, S_NOT_PD, SLR_FAILED, NO_MEASUREMENT = range(6)


def judge_innovations(nu: np.ndarray, S: np.ndarray, defined: np.ndarray, has: np.ndarray,
                      gate_probability: Optional[float]
                      ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Status, NIS and gate threshold of N runs' innovations (the update's checks, in order).

    A run without a measurement (``has`` False) is :data:`NO_MEASUREMENT`; else where its
    innovation is undefined (``defined`` False) :data:`SINGULAR` (``nu``, ``S`` set to NaN in
    place); else where ``S`` is not positive definite :data:`S_NOT_PD`; else its NIS
    ``nu^T S^{-1} nu`` is computed and, with a gate, :data:`GATED` above
    ``chi2.ppf(gate_probability, d)``; the rest are :data:`APPLIED`.

    Parameters
    ----------
    nu : ndarray, shape (N, d)
    S : ndarray, shape (N, d, d)
    defined, has : ndarray of bool, shape (N,)
    gate_probability : float or None

    Returns
    -------
    status : ndarray of int, shape (N,)
    nis, threshold : ndarray, shape (N,)
        NaN where not computed; ``inf`` without gate or measurement.
    """
    N, d = nu.shape
    status = np.full(N, APPLIED)
    status[~defined] = SINGULAR
    status[~has] = NO_MEASUREMENT
    nu[status == SINGULAR] = np.nan
    S[status == SINGULAR] = np.nan
    nis = np.full(N, np.nan)
    i = np.flatnonzero(status == APPLIED)
    if i.size:
        pd = positive_definite(S[i])
        status[i[~pd]] = S_NOT_PD
        i = i[pd]
    if i.size:
        nis[i] = np.einsum("ri,ri->r", nu[i], np.linalg.solve(S[i], nu[i][..., None])[..., 0])
    threshold = np.full(N, np.inf)
    if gate_probability is not None:
        threshold[has] = nis_quantile(gate_probability, d)
        status[i[nis[i] > threshold[i]]] = GATED
    return status, nis, threshold


@dataclass
class BatchOutcome:
    """What one measurement update did to each of N runs (arrays with a leading run axis).

    Attributes
    ----------
    status : ndarray of int, shape (N,)
        :data:`APPLIED`, :data:`GATED`, :data:`SINGULAR` (``H(x^-)`` undefined),
        :data:`S_NOT_PD`, :data:`SLR_FAILED` or :data:`NO_MEASUREMENT`.
    nis : ndarray, shape (N,)
        ``nu^T S^{-1} nu`` (NaN where not computed).
    dim : ndarray of int, shape (N,)
        Scalar measurements of the run (0 without a measurement).
    threshold : ndarray, shape (N,)
        The gate's ``chi2.ppf(gate_probability, dim)`` (``inf`` without gate or measurement).
    innovation : ndarray, shape (N, d)
    S : ndarray, shape (N, d, d)
        ``H P^- H^T + R`` (NaN where ``H`` is undefined).
    iterations : ndarray of int, shape (N,)
        Gauss-Newton iterations (0 where not applied).
    x_prior : ndarray, shape (N, n)
        The predicted means (for the reasons of :meth:`outcome`).
    gate_probability : float or None
    observation : ObservationModel
    ambiguous : ndarray of bool, shape (N,), optional
        Per run: a second mode carries weight after the step (:class:`UpdateOutcome`);
        None: no run (one Gaussian).
    """

    status: np.ndarray
    nis: np.ndarray
    dim: np.ndarray
    threshold: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    iterations: np.ndarray
    x_prior: np.ndarray
    gate_probability: Optional[float]
    observation: ObservationModel
    ambiguous: Optional[np.ndarray] = None

    @property
    def applied(self) -> np.ndarray:
        """Per run: was the state corrected."""
        return self.status == APPLIED

    @property
    def gated(self) -> np.ndarray:
        """Per run: did the Mahalanobis gate reject the measurement."""
        return self.status == GATED

    def reason(self, i: int) -> str:
        """Why run ``i`` was not updated (empty when it was)."""
        code = int(self.status[i])
        if code == APPLIED:
            return ""
        if code == NO_MEASUREMENT:
            return "not updated: no measurement"
        if code == GATED:
            return (f"gated: NIS {self.nis[i]:.4g} > chi2.ppf({self.gate_probability}, "
                    f"{int(self.dim[i])}) = {self.threshold[i]:.4g}")
        if code == S_NOT_PD:
            return "not updated: innovation covariance S is not positive definite"
        if code == SLR_FAILED:
            return "not updated: statistical linearization failed (Matrix is not positive definite)"
        try:
            self.observation.H(self.x_prior[i])
        except ProblemError as exc:
            return f"not updated: {exc}"
        return "not updated: the measurement Jacobian is undefined"

    def outcome(self, i: int) -> UpdateOutcome:
        """Run ``i``'s :class:`UpdateOutcome` (what the tracker reports)."""
        d = int(self.dim[i])
        return UpdateOutcome(bool(self.status[i] == APPLIED), bool(self.status[i] == GATED),
                             float(self.nis[i]), d, float(self.threshold[i]),
                             np.array(self.innovation[i, :d]), np.array(self.S[i, :d, :d]),
                             self.reason(i), int(self.iterations[i]),
                             bool(self.ambiguous is not None and self.ambiguous[i]))


def _batch_vector(name: str, value: Any, n: int, runs: Optional[int]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 1:
        a = finite_vector(name, a, n)[None, :]
        return np.repeat(a, 1 if runs is None else int(runs), axis=0)
    if a.ndim != 2 or a.shape[1] != n or (runs is not None and a.shape[0] != runs) \
            or not np.all(np.isfinite(a)):
        raise ProblemError.for_field(name, a.shape, f"need finite ({n},) or (runs, {n})")
    return a.copy()


def _batch_covariance(name: str, value: Any, n: int, runs: int) -> np.ndarray:
    C = np.asarray(value, dtype=float)
    if C.ndim == 2:
        check_covariance(name, C, n)
        return np.repeat(_symmetrize(C)[None], runs, axis=0)
    if C.shape != (runs, n, n) or not np.all(np.isfinite(C)):
        raise ProblemError.for_field(name, C.shape, f"need finite ({n}, {n}) or ({runs}, {n}, {n})")
    return _symmetrize(C)


class MomentBelief:
    """What every belief of N runs shares: its published moments ``x`` (N, n), ``P`` (N, n, n).

    The base of :class:`BeliefBatch`, the Gaussian sum and the particle filter
    (:mod:`og_planner.core.estimation.beliefs`): ``runs``, ``finite`` and the NEES of the
    moments.
    """

    x: np.ndarray
    P: np.ndarray

    @property
    def runs(self) -> int:
        """``N``."""
        return int(self.x.shape[0])

    @property
    def finite(self) -> np.ndarray:
        """Per run: are the estimate and the covariance finite? shape ``(N,)``."""
        return np.all(np.isfinite(self.x), axis=1) & np.all(np.isfinite(self.P), axis=(1, 2))

    def nees(self, X_true: np.ndarray) -> np.ndarray:
        """:func:`~og_planner.core.estimation.consistency.nees` of each run, shape ``(N,)``."""
        return nees(X_true, self.x, self.P)


class BeliefBatch(MomentBelief):
    """The EKF (or iterated EKF, or SLR filter) of N runs at once (module docstring).

    All runs step together (one :attr:`step`); each has its own belief ``(x_r, P_r)``.
    A batch of one is the tracker's filter (:class:`BeliefEKF`), the Monte Carlo steps
    thousands: the same arithmetic, in arrays with a leading run axis.

    Parameters
    ----------
    motion, observation : MotionModel, ObservationModel
    mean : array_like, shape (n_x,) or (N, n_x)
        Prior means (one shared by every run, or one per run).
    covariance : array_like, shape (n_x, n_x) or (N, n_x, n_x)
    process_noise : array_like, shape (n_w, n_w)
    gate_probability : float, optional
        The Mahalanobis gate's chi-square probability (None: no gate).
    filter, iekf_max_iterations, iekf_tolerance : optional
        The measurement update (:func:`~og_planner.core.estimation.filters.check_filter`).
    runs : int, optional
        ``N`` when ``mean`` is shared (default 1).

    Attributes
    ----------
    x, P : ndarray, shape (N, n_x), (N, n_x, n_x)
        Current beliefs.
    x_prior, P_prior : ndarray
        The last predicted beliefs (the prior at step 0).
    step : int
    """

    def __init__(self, motion: MotionModel, observation: ObservationModel, mean: Any,
                 covariance: Any, process_noise: Any, gate_probability: Optional[float] = None,
                 filter: Any = "ekf", iekf_max_iterations: Optional[int] = None,
                 iekf_tolerance: Optional[float] = None, runs: Optional[int] = None) -> None:
        self.filter_spec = check_filter(filter, iekf_max_iterations, iekf_tolerance)
        if self.filter_spec.name in MULTIMODAL_FILTERS:
            raise ProblemError.for_field(
                "filter", self.filter_spec.name, "not one Gaussian: build the belief with "
                "og_planner.core.estimation.beliefs.make_belief")
        self.motion, self.observation = motion, observation
        n = motion.n_x
        self.x = _batch_vector("mean", mean, n, runs)
        N = self.x.shape[0]
        self.P = _batch_covariance("covariance", covariance, n, N)
        Sw = np.asarray(process_noise, dtype=float)
        check_covariance("process_noise", Sw, motion.n_w)
        self.process_noise = Sw
        self.gate_probability = check_gate_probability(gate_probability)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.step = 0

    def predict(self, U: np.ndarray) -> None:
        """``x^- = f(x, u, 0)``, ``P^- = A P A^T + G Sigma_w G^T`` with ``A, G`` at ``(x_hat, u)``.

        Parameters
        ----------
        U : ndarray, shape (N, n_u)
            The controls applied (checked finite by the caller).
        """
        m = self.motion
        if m.identity_dynamics:  # A = G = I: the products are exact copies
            P = self.P + self.process_noise
        else:
            A, _, G = m.jacobians(self.x, U)
            Q = G @ self.process_noise @ np.swapaxes(G, -1, -2)
            P = A @ self.P @ np.swapaxes(A, -1, -2) + Q
        self.x = np.asarray(m.f(self.x, U), dtype=float)
        self.P = _symmetrize(P)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.step += 1

    def update(self, Z: np.ndarray, rows: Optional[np.ndarray] = None,
               measured: Optional[np.ndarray] = None) -> BatchOutcome:
        """Correct the predicted beliefs with the measurements ``Z`` (one row per run).

        ``H`` and ``R`` are evaluated at ``x^-``. A run is predict-only (its status says
        why) without a measurement (``measured`` False), where ``H(x^-)`` is undefined,
        where ``S`` is not positive definite, where the gate rejects ``Z`` (``NIS >
        chi2.ppf(gate_probability, d)``) or where the SLR cannot factor ``P^-_dd``.

        Parameters
        ----------
        Z : ndarray, shape (N, d)
            Values (already validated).
        rows : ndarray of int, shape (d,), optional
            Their observation-model rows (default all, in model order).
        measured : ndarray of bool, shape (N,), optional
            Which runs have a measurement (default all).

        Returns
        -------
        BatchOutcome
        """
        obs = self.observation
        N, n = self.x.shape
        rows = np.arange(obs.n_z) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        d = rows.size
        Z = np.asarray(Z, dtype=float).reshape(N, d)
        has = np.ones(N, dtype=bool) if measured is None else np.asarray(measured, dtype=bool)
        x, P = self.x, self.P
        h, H, Rd, defined = obs.linearize(x)
        h, H, Rd = h[:, rows], H[:, rows], Rd[:, rows]
        R = np.zeros((N, d, d))
        R[:, np.arange(d), np.arange(d)] = Rd

        def residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
            return obs.residual(z, hx, rows)  # the angular rows of the subset wrapped

        with np.errstate(invalid="ignore"):
            nu = residual(Z, h)
            S = _symmetrize(H @ P @ np.swapaxes(H, -1, -2) + R)
        status, nis, threshold = judge_innovations(nu, S, defined, has, self.gate_probability)
        iterations = np.zeros(N, dtype=int)
        i = np.flatnonzero(status == APPLIED)
        if i.size:
            spec = self.filter_spec
            if spec.name == "slr":
                xs, Ps, _, _, ok = slr_update(x[i], P[i], Z[i], rows, obs, R[i],
                                              residual, spec.quadrature)
                status[i[~ok]] = SLR_FAILED
                iterations[i[ok]] = 1
                i, xs, Ps = i[ok], xs[ok], Ps[ok]
            else:
                def linearize(X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
                    hX, HX, _, ok = obs.linearize(X)
                    return hX[:, rows], HX[:, rows], ok

                sel = slice(None) if i.size == N else i
                xs, Ps, its, _, _ = iekf_update(x[sel], P[sel], Z[sel], h[sel], H[sel], R[sel],
                                                linearize, residual, spec.max_iterations,
                                                spec.tolerance)
                iterations[i] = its
            if i.size == N:  # every run updated: no gathers
                self.x, self.P = xs, Ps
            else:
                self.x = x.copy()
                self.P = P.copy()
                self.x[i], self.P[i] = xs, Ps
        dim = np.where(has, d, 0)
        return BatchOutcome(status, nis, dim, threshold, nu, S, iterations, self.x_prior,
                            self.gate_probability, obs)


class BeliefEKF:
    """The filter of one execution (the tracker's): a :class:`BeliefBatch` of one run.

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
        The measurement update (:func:`~og_planner.core.estimation.filters.check_filter`).
    iekf_max_iterations, iekf_tolerance : optional
        The iterated EKF's cap (``>= 1``) and stop tolerance (finite, ``> 0``).

    Raises
    ------
    ProblemError
        Shapes or covariances that do not fit the models.

    Attributes
    ----------
    batch : BeliefBatch
        The one-run batch that does the arithmetic.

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

    def __init__(self, motion: MotionModel, observation: ObservationModel, mean: Sequence[float],
                 covariance: np.ndarray, process_noise: np.ndarray,
                 gate_probability: Optional[float] = None, filter: Any = "ekf",
                 iekf_max_iterations: Optional[int] = None,
                 iekf_tolerance: Optional[float] = None) -> None:
        x0 = finite_vector("mean", mean, motion.n_x, f"for {motion.name}")
        self.batch = BeliefBatch(motion, observation, x0, covariance, process_noise,
                                 gate_probability, filter, iekf_max_iterations, iekf_tolerance)
        self._adopt(self.batch)

    def _adopt(self, batch: Any) -> None:
        self.batch = batch
        self.motion, self.observation = batch.motion, batch.observation
        self.filter_spec = batch.filter_spec
        self.process_noise = batch.process_noise
        self.gate_probability = batch.gate_probability

    @classmethod
    def from_batch(cls, batch: Any) -> "BeliefEKF":
        """Wrap a belief of one run at step 0, of any kind, as the filter of one execution.

        ``batch``: a :class:`BeliefBatch`, or the Gaussian-sum / particle belief of
        :func:`og_planner.core.estimation.beliefs.make_belief` (the same protocol); its
        mixture's (particles') moments are :attr:`x` and :attr:`P`.

        Raises
        ------
        ProblemError
            ``batch`` holds more than one run or has stepped already.
        """
        if batch.runs != 1 or batch.step != 0:
            raise ProblemError.for_field("batch", (batch.runs, batch.step),
                                         "need one run at step 0")
        self = cls.__new__(cls)
        self._adopt(batch)
        return self

    # -- state -----------------------------------------------------------------
    @property
    def step(self) -> int:
        """Index ``t`` of the current belief (0 = the prior)."""
        return self.batch.step

    @property
    def x(self) -> np.ndarray:
        """Current estimate ``x_hat_t`` (a copy), shape ``(n_x,)``."""
        return self.batch.x[0].copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance ``P_t`` (a copy), shape ``(n_x, n_x)``."""
        return self.batch.P[0].copy()

    @property
    def P_prior(self) -> np.ndarray:
        """The last predicted covariance ``P^-_t`` (a copy; the prior at step 0)."""
        return self.batch.P_prior[0].copy()

    @property
    def finite(self) -> bool:
        """True while the estimate and the covariance are finite."""
        return bool(self.batch.finite[0])

    # -- measurements --------------------------------------------------------------
    def rows(self, landmark_ids: Sequence[int], kinds: Optional[Sequence[str]] = None
             ) -> np.ndarray:
        """Observation-model rows of the given (landmark id, kind) pairs (:func:`measurement_rows`).

        Parameters
        ----------
        landmark_ids : sequence of int
            Ids of a measurement's values (any subset of the model's ids, any order).
        kinds : sequence of str, optional
            The kind of each value (``RangeMeasurement.kinds``); None or empty: the model's
            single kind (a ``range_bearing`` measurement must name its kinds).

        Returns
        -------
        ndarray of int, shape (len(landmark_ids),)

        Raises
        ------
        MeasurementError
            Naming ``landmark_ids`` or ``kinds`` (:func:`measurement_rows`).
        """
        return measurement_rows(self.observation, landmark_ids, kinds)

    def check_measurement(
        self,
        model: str,
        landmark_ids: Sequence[int],
        values: Sequence[float],
        variances: Optional[Sequence[float]] = None,
        kinds: Optional[Sequence[str]] = None,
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
        kinds : sequence of str, optional
            The kind of each value (:meth:`rows`); required for ``range_bearing``.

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
        return self.rows(ids, kinds), z

    # -- filter steps --------------------------------------------------------------
    def predict(self, u: Sequence[float]) -> None:
        """Predict with the nonlinear motion model (:meth:`BeliefBatch.predict`)."""
        u = finite_vector("u", u, self.motion.n_u, f"for {self.motion.name}")
        self.batch.predict(u[None, :])

    def update(self, z: Sequence[float], rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """Correct the predicted belief with ``z`` (:meth:`BeliefBatch.update`).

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
        return self.batch.update(z[None, :], rows_arr).outcome(0)

    def step_with(self, u: Sequence[float], z: Optional[Sequence[float]],
                  rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """One full step: :meth:`predict` with ``u``, then :meth:`update` with ``z``.

        ``z = None`` gives a predict-only step.
        """
        self.predict(u)
        if z is None:
            return UpdateOutcome(False, False, float("nan"), 0, float("inf"), np.zeros(0),
                                 np.zeros((0, 0)), "not updated: no measurement")
        return self.update(z, rows)

    def nees(self, x_true: Sequence[float]) -> float:
        """:func:`nees` of the current belief against a true state."""
        return nees(x_true, self.x, self.P)
