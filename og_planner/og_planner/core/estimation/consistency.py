"""Consistency statistics of an estimator: NEES, NIS windows, the goal ball, the verdict.

Used by the EKF's Mahalanobis gate (:mod:`og_planner.core.estimation.ekf`), the offline Monte Carlo
(:mod:`og_planner.core.evaluation.monte_carlo`) and the tracker node.

:class:`ConsistencyMonitor` watches one execution: the NIS of its applied updates in a
sliding window of ``window`` updates against the two-sided chi-square band of the summed
degrees of freedom, the fraction of gated steps, and (where the truth is known, the Monte
Carlo) the NEES. Its :meth:`~ConsistencyMonitor.verdict` is the execution's
:class:`ExecutionVerdict`; ``success`` is False, with a reason each, when

* more than ``max_inconsistent_fraction`` of the NIS windows lie outside their band (an
  execution shorter than the window is judged on the one partial window of all its updates),
* more than ``max_gated_fraction`` of the steps were gated,
* the estimate or covariance is not finite, or
* the final estimate is not inside the goal ball with the given confidence: the goal ball
  ``||y - x_g|| <= r_g`` does not meet the confidence ellipse of ``C``,
  ``min_{||y - x_g|| <= r_g} (x_hat_K - y)^T C_pos^{-1} (x_hat_K - y) > chi2.ppf(confidence, 2)``
  (``C_pos``: the position block; :func:`goal_ball_distance`). ``C`` is the
  ``goal_covariance`` of :meth:`~ConsistencyMonitor.verdict`: the Monte Carlo and the
  tracker pass the last step's predicted covariance ``P^-_K`` (the uncertainty of the last
  motion, which no controller corrects: the robot aimed into the ball if its measured end is
  within that spread of it). In words: at that confidence the end of the execution is not
  explained by a robot steered into the goal ball.

:class:`ConsistencyMonitor` watches N executions at once (arrays with a leading run axis:
the Monte Carlo's runs); the tracker's execution is a monitor of one run.

No rclpy import here (numpy, scipy only).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.stats

from og_planner.core.models.checks import positive_definite
from og_planner.core.models.errors import ProblemError

__all__ = ["nees", "nis_quantile", "mean_nees_band", "bootstrap_mean_band", "chi2_band",
           "goal_ball_distance", "within_sigma", "chi2_bands", "ConsistencyMonitor",
           "ExecutionVerdict", "NISWindow",
           "SIGMA_BOUND", "NIS_TAILS"]

#: Which NIS window sums are inconsistent: outside the two-sided band, or above it only.
NIS_TAILS = ("both", "upper")

#: The error bound of the Monte Carlo's final check: ``sqrt(e^T P^{-1} e) <= 3``.
SIGMA_BOUND = 3.0


def nees(x_true: Any, x_hat: Any, P: np.ndarray) -> Any:
    """Compute the normalized estimation error squared ``(x - x_hat)^T P^{-1} (x - x_hat)``.

    Parameters
    ----------
    x_true, x_hat : array_like, shape (n,) or (N, n)
    P : ndarray, shape (n, n) or (N, n, n)
        The estimator's covariance (positive definite).

    Returns
    -------
    float or ndarray, shape (N,)
        For a consistent estimator, chi-square distributed with ``n`` degrees of freedom.
        For N runs, NaN where ``P_r`` is not positive definite or anything is not finite.

    Raises
    ------
    numpy.linalg.LinAlgError
        One run (1-D input) whose ``P`` is not positive definite.
    """
    xt = np.asarray(x_true, dtype=float)
    if xt.ndim == 1:
        e = xt.reshape(-1) - np.asarray(x_hat, dtype=float).reshape(-1)
        return float(e @ scipy.linalg.solve(np.asarray(P, dtype=float), e, assume_a="pos"))
    E = xt - np.asarray(x_hat, dtype=float)
    C = np.asarray(P, dtype=float)
    out = np.full(E.shape[0], np.nan)
    ok = np.all(np.isfinite(E), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
    i = np.flatnonzero(ok)
    if i.size:
        i = i[positive_definite(C[i])]
        try:
            out[i] = np.einsum("ri,ri->r", E[i], np.linalg.solve(C[i], E[i][..., None])[..., 0])
        except np.linalg.LinAlgError:  # Cholesky passed, LU hit an exact zero pivot (rank 1)
            for r in i:
                try:
                    out[r] = E[r] @ np.linalg.solve(C[r], E[r])
                except np.linalg.LinAlgError:
                    pass
    return out


def nis_quantile(probability: float, dim: int) -> float:
    """Chi-square quantile ``chi2.ppf(probability, dim)`` of the NIS of ``dim`` measurements.

    Parameters
    ----------
    probability : float
        In ``(0, 1)``.
    dim : int
        Degrees of freedom (number of scalar measurements, ``>= 1``).

    Returns
    -------
    float
    """
    return float(scipy.stats.chi2.ppf(float(probability), max(1, int(dim))))


def mean_nees_band(runs: int, dim: int, probability: float = 0.99) -> Tuple[float, float]:
    """Two-sided acceptance band of the mean NEES over ``runs`` independent runs.

    ``runs * mean`` is chi-square with ``runs * dim`` degrees of freedom for a consistent
    filter (Bar-Shalom, Li, Kirubarajan, *Estimation with Applications to Tracking and
    Navigation*, Sec. 5.4.2).

    Parameters
    ----------
    runs : int
        Number of Monte-Carlo runs ``N >= 1``.
    dim : int
        State dimension ``n``.
    probability : float, optional
        Band probability (default 0.99).

    Returns
    -------
    (lo, hi) : tuple of float
        ``chi2.ppf((1 -+ probability) / 2, N n) / N``.
    """
    dof = int(runs) * int(dim)
    a = 0.5 * (1.0 - float(probability))
    return (float(scipy.stats.chi2.ppf(a, dof)) / runs,
            float(scipy.stats.chi2.ppf(1.0 - a, dof)) / runs)


def bootstrap_mean_band(samples: np.ndarray, resamples: int, level: float, seed: int
                        ) -> Tuple[np.ndarray, Tuple[float, float]]:
    """Percentile bootstrap of the mean over runs, per step and of the sum over steps ``1..``.

    Resamples the runs (rows) with replacement ``resamples`` times (Efron & Tibshirani 1993,
    percentile interval), with a generator of its own seeded by ``[seed, 0xB0075]``.

    Parameters
    ----------
    samples : ndarray, shape (N, K + 1)
        Per-run values (e.g. the squared error ``||e_t||^2``), ``N >= 1``.
    resamples : int
        Bootstrap resamples ``B >= 1``.
    level : float
        Coverage in ``(0, 1)`` (0.95: the 2.5 % and 97.5 % quantiles).
    seed : int

    Returns
    -------
    band : ndarray, shape (2, K + 1)
        Lower and upper bound of the mean at each step.
    sum_band : (float, float)
        The interval of the mean of ``sum_{t >= 1} samples[:, t]``.
    """
    sq = np.asarray(samples, dtype=float)
    N = sq.shape[0]
    B = int(resamples)
    rng = np.random.default_rng([int(seed), 0xB0075])
    # Resample counts times values, in blocks of resamples of about 2^22 indices (one block,
    # the same draws as one (B, N) call, up to N = 4194): memory stays O(N K), not O(B N K).
    block = max(1, (1 << 22) // max(N, 1))
    boot = np.empty((B, sq.shape[1]))
    for b in range(0, B, block):
        m = min(block, B - b)
        idx = rng.integers(0, N, size=(m, N))
        counts = np.bincount((idx + N * np.arange(m)[:, None]).ravel(),
                             minlength=m * N).reshape(m, N)
        boot[b:b + m] = counts @ sq / N  # (m, K + 1): the means of the resampled runs
    a = 0.5 * (1.0 - float(level))
    band = np.quantile(boot, [a, 1.0 - a], axis=0)
    boot_sum = boot[:, 1:].sum(axis=1)
    return band, (float(np.quantile(boot_sum, a)), float(np.quantile(boot_sum, 1.0 - a)))


def chi2_band(probability: float, dof: int) -> Tuple[float, float]:
    """Two-sided chi-square band ``chi2.ppf((1 -+ probability) / 2, dof)``.

    Parameters
    ----------
    probability : float
        In ``(0, 1)``.
    dof : int
        Degrees of freedom (``>= 1``).

    Returns
    -------
    (lo, hi) : tuple of float
    """
    a = 0.5 * (1.0 - float(probability))
    d = max(1, int(dof))
    return float(scipy.stats.chi2.ppf(a, d)), float(scipy.stats.chi2.ppf(1.0 - a, d))


def chi2_bands(probability: float, dof: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`chi2_band` for an array of degrees of freedom (each ``>= 1`` after clipping)."""
    d = np.maximum(1, np.asarray(dof, dtype=int))
    a = 0.5 * (1.0 - float(probability))
    values, inverse = np.unique(d, return_inverse=True)
    lo = scipy.stats.chi2.ppf(a, values)[inverse]
    hi = scipy.stats.chi2.ppf(1.0 - a, values)[inverse]
    return lo.reshape(d.shape), hi.reshape(d.shape)


def within_sigma(x_true: Any, x_hat: Any, P: np.ndarray, bound: float = SIGMA_BOUND) -> Any:
    """Check ``sqrt((x - x_hat)^T P^{-1} (x - x_hat)) <= bound`` (False when not finite).

    Parameters
    ----------
    x_true, x_hat : array_like, shape (n,) or (N, n)
    P : ndarray, shape (n, n) or (N, n, n)
    bound : float, optional
        Default 3 (sigma).

    Returns
    -------
    bool or ndarray of bool, shape (N,)
    """
    if np.asarray(x_true).ndim == 2:
        d2 = nees(x_true, x_hat, P)
        with np.errstate(invalid="ignore"):
            return np.isfinite(d2) & (d2 <= float(bound) ** 2)
    try:
        d2 = nees(x_true, x_hat, P)
    except (np.linalg.LinAlgError, ValueError):
        return False
    return bool(np.isfinite(d2) and d2 <= float(bound) ** 2)


def goal_ball_distance(x_hat: Any, P: np.ndarray, goal: Sequence[float], radius: float) -> Any:
    """Squared Mahalanobis distance from ``x_hat`` to the ball ``||y - goal|| <= radius``.

    ``min_{||y - g|| <= r} (x_hat - y)^T P^{-1} (x_hat - y)`` over the ball (0 inside it).
    With ``P = V diag(p) V^T`` and ``c = V^T (x_hat - g)``, the minimizer on the sphere is
    ``y - g = V diag(1 / (1 + mu p)) c`` with ``mu >= 0`` solving ``||y - g|| = r``, a convex
    decreasing scalar equation ``sum c_i^2 / (1 + mu p_i)^2 = r^2``: Newton's method from
    ``mu = 0`` increases monotonically to the root (run by run, to round-off).

    Parameters
    ----------
    x_hat : array_like, shape (d,) or (N, d)
    P : ndarray, shape (d, d) or (N, d, d)
        Positive definite.
    goal : array_like, shape (d,)
    radius : float
        ``>= 0``.

    Returns
    -------
    float or ndarray, shape (N,)
        ``inf`` where ``P`` is not positive definite or anything is not finite.
    """
    single = np.asarray(x_hat).ndim == 1
    D = np.atleast_2d(np.asarray(x_hat, dtype=float)) - np.asarray(goal, dtype=float)
    C = np.asarray(P, dtype=float).reshape((-1,) + np.shape(P)[-2:])
    C = 0.5 * (C + np.swapaxes(C, -1, -2))
    r = float(radius)
    out = np.full(D.shape[0], np.inf)
    ok = np.all(np.isfinite(D), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
    inside = np.zeros_like(ok)
    inside[ok] = np.linalg.norm(D[ok], axis=1) <= r
    out[inside] = 0.0
    i = np.flatnonzero(ok & ~inside)
    if i.size:
        p, V = np.linalg.eigh(C[i])
        pd = p.min(axis=1) > 0
        i, p, V = i[pd], p[pd], V[pd]
        c = np.einsum("nji,nj->ni", V, D[i])
        if r > 0:
            mu = np.zeros(i.size)
            for _ in range(200):
                q = 1.0 + mu[:, None] * p
                gap = np.sum(c * c / q ** 2, axis=1) - r * r
                slope = -2.0 * np.sum(c * c * p / q ** 3, axis=1)
                step = np.where(gap > 0, -gap / slope, 0.0)
                mu_new = mu + step
                if np.all(mu_new <= mu * (1.0 + 1e-15)):
                    break
                mu = mu_new
            w = mu[:, None] * p / (1.0 + mu[:, None] * p)
            out[i] = np.sum((c * w) ** 2 / p, axis=1)
        else:
            out[i] = np.sum(c * c / p, axis=1)
    return float(out[0]) if single else out


@dataclass
class ExecutionVerdict:
    """How an execution ended, judged by :meth:`ConsistencyMonitor.verdict`.

    Attributes
    ----------
    success : bool
        No reason below.
    reasons : list of str
        Why not (empty on success).
    steps : int
        Steps of the execution.
    updates : int
        Applied updates (whose NIS count).
    windows : int
        NIS windows evaluated.
    inconsistent_windows : int
        Of them, outside their band.
    inconsistent_steps : list of int
        The steps (belief index) ending an inconsistent window (the first 20).
    inconsistent_fraction : float
    gated_steps : int
    gated_fraction : float
    goal_distance : float
        Euclidean distance of the final estimate's position from the goal.
    goal_mahalanobis : float
        ``sqrt`` of :func:`goal_ball_distance` under the final position covariance.
    goal_threshold : float
        ``sqrt(chi2.ppf(confidence, 2))``.
    confidence : float
    mean_nees : float or None
        Mean NEES over the steps with ground truth (diagnostics only, not in ``success``).
    ambiguous_steps : int
        Steps after which a second mode of the belief carried weight (a multi-modal filter's
        ``ambiguous`` outcome; always 0 for one Gaussian). Information, not in ``success``.
    """

    success: bool
    reasons: List[str]
    steps: int
    updates: int
    windows: int
    inconsistent_windows: int
    inconsistent_steps: List[int]
    inconsistent_fraction: float
    gated_steps: int
    gated_fraction: float
    goal_distance: float
    goal_mahalanobis: float
    goal_threshold: float
    confidence: float
    mean_nees: Optional[float] = None
    ambiguous_steps: int = 0

    def to_dict(self) -> Dict[str, Any]:
        """JSON-able fields (non-finite floats as ``None``)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not np.isfinite(v):
                d[k] = None
        return d


def _probability(name: str, value: Any, closed: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise ProblemError.for_field(name, value, "must be a number")
    v = float(value)
    ok = (0.0 <= v <= 1.0) if closed else (0.0 < v < 1.0)
    if not ok:
        raise ProblemError.for_field(name, value, f"must be in {'[0, 1]' if closed else '(0, 1)'}")
    return v


class NISWindow:
    """The NIS of the last ``size`` applied updates of each of N runs (a ring buffer per run).

    Parameters
    ----------
    runs, size : int
    """

    def __init__(self, runs: int, size: int) -> None:
        self.size = int(size)
        self._nis = np.zeros((int(runs), self.size))
        self._dim = np.zeros((int(runs), self.size), dtype=int)
        self.count = np.zeros(int(runs), dtype=int)

    def push(self, runs: np.ndarray, nis: np.ndarray, dim: np.ndarray) -> None:
        """Add one update (its NIS and dimension) to each of the runs ``runs``."""
        pos = self.count[runs] % self.size
        self._nis[runs, pos], self._dim[runs, pos] = nis, dim
        self.count[runs] += 1

    def clear(self, runs: np.ndarray) -> None:
        """Forget the windows of runs ``runs``."""
        self.count[runs] = 0

    def filled(self, runs: np.ndarray) -> np.ndarray:
        """Return the updates in each run's window (at most ``size``)."""
        return np.minimum(self.count[runs], self.size)

    def sums(self, runs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(sum NIS, degrees of freedom)`` of each run's window, added oldest first."""
        runs = np.asarray(runs, dtype=int)
        n = self.filled(runs)
        k = np.arange(self.size)
        order = (self.count[runs][:, None] - n[:, None] + k) % self.size
        valid = k < n[:, None]
        vals = np.where(valid, np.take_along_axis(self._nis[runs], order, axis=1), 0.0)
        total = np.zeros(runs.size)
        for j in range(self.size):  # oldest first, as one run's running sum
            total = total + vals[:, j]
        return total, np.where(valid, np.take_along_axis(self._dim[runs], order, axis=1),
                               0).sum(axis=1)


@dataclass
class ConsistencyMonitor:
    """The consistency of N executions, update by update (see the module docstring).

    Every counter is an array with one entry per run; a monitor of one run (``runs = 1``,
    the default) is the tracker's.

    Parameters
    ----------
    window : int
        Applied updates in the sliding NIS window (``>= 1``, default 10).
    probability : float
        Probability of the window's two-sided chi-square band (default 0.99).
    max_gated_fraction : float
        In ``[0, 1]``: more gated steps than this fraction fail the execution (default 0.5).
    max_inconsistent_fraction : float
        In ``[0, 1]``: more NIS windows outside their band than this fraction fail the
        execution (default 0.1; a consistent filter has about ``1 - probability``).
    tails : {"both", "upper"}
        ``"both"`` (default): a window sum outside the two-sided band is inconsistent;
        ``"upper"``: only a sum above it (an overconfident filter; a noise-free robot has
        NIS = 0, below any band). The tracker's ``nis_band`` parameter.
    runs : int
        ``N >= 1`` (default 1).

    Raises
    ------
    ProblemError
        A parameter out of range (naming it).
    """

    window: int = 10
    probability: float = 0.99
    max_gated_fraction: float = 0.5
    max_inconsistent_fraction: float = 0.1
    tails: str = "both"
    runs: int = 1

    def __post_init__(self) -> None:
        """Validate the parameters and start every run's counters at zero."""
        for name, low in (("window", 1), ("runs", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ProblemError.for_field(name, v, f"must be an integer >= {low}")
        self.probability = _probability("probability", self.probability)
        self.max_gated_fraction = _probability("max_gated_fraction", self.max_gated_fraction,
                                               closed=True)
        self.max_inconsistent_fraction = _probability(
            "max_inconsistent_fraction", self.max_inconsistent_fraction, closed=True)
        if self.tails not in NIS_TAILS:
            raise ProblemError.for_field("tails", self.tails, f"must be one of {NIS_TAILS}")
        N, W = int(self.runs), int(self.window)
        self.steps = np.zeros(N, dtype=int)
        self.updates = np.zeros(N, dtype=int)
        self.gated_steps = np.zeros(N, dtype=int)
        self.windows = np.zeros(N, dtype=int)
        self.inconsistent_windows = np.zeros(N, dtype=int)
        #: The steps ending each run's first 20 inconsistent windows (-1: none yet).
        self._incon_steps = np.full((N, 20), -1, dtype=int)
        self._bands: Dict[int, Tuple[float, float]] = {}
        self.nonfinite = np.zeros(N, dtype=bool)
        #: Steps after which the belief was ambiguous (the outcome's ``ambiguous``), per run.
        self.ambiguous_steps = np.zeros(N, dtype=int)
        self._window = NISWindow(N, W)
        self._nees_sum = np.zeros(N)
        self._nees_count = np.zeros(N, dtype=int)

    def record(self, outcome: Any, active: Optional[np.ndarray] = None) -> Any:
        """Record one step's outcome of every run.

        Parameters
        ----------
        outcome : BatchOutcome or UpdateOutcome
            A :class:`~og_planner.core.estimation.ekf.BatchOutcome` (arrays per run) or, for
            a monitor of one run, an :class:`~og_planner.core.estimation.ekf.UpdateOutcome`.
        active : ndarray of bool, shape (N,), optional
            Runs still executing (default all).

        Returns
        -------
        bool or None
            For an ``UpdateOutcome``: is the now full window's NIS sum inside the band?
            (``None`` when the window is not full or nothing was added); None for a batch.
        """
        single = np.ndim(getattr(outcome, "nis", 0.0)) == 0
        applied = np.atleast_1d(np.asarray(getattr(outcome, "applied", False), dtype=bool))
        gated = np.atleast_1d(np.asarray(getattr(outcome, "gated", False), dtype=bool))
        nis = np.atleast_1d(np.asarray(getattr(outcome, "nis", np.nan), dtype=float))
        dim = np.atleast_1d(np.asarray(getattr(outcome, "dim", 0), dtype=int))
        act = (np.ones(self.runs, dtype=bool) if active is None
               else np.asarray(active, dtype=bool))
        self.steps += act
        self.gated_steps += act & gated
        ambiguous = getattr(outcome, "ambiguous", None)
        if ambiguous is not None:
            self.ambiguous_steps += act & np.atleast_1d(np.asarray(ambiguous, dtype=bool))
        use = act & applied & (dim > 0)
        bad = use & ~np.isfinite(nis)
        self.nonfinite |= bad
        use &= ~bad
        self.updates += use
        r = np.flatnonzero(use)
        if r.size == 0:
            return None
        self._window.push(r, nis[r], dim[r])
        full = r[self._window.count[r] >= self.window]
        inside = self._judge(full)
        if single:
            return bool(inside[0]) if full.size else None
        return None

    def _judge(self, r: np.ndarray) -> np.ndarray:
        """Judge the windows of runs ``r`` (oldest update first); count the outside ones."""
        if r.size == 0:
            return np.zeros(0, dtype=bool)
        total, dof = self._window.sums(r)
        lo, hi = self._band_of(dof)
        inside = (lo <= total) & (total <= hi) if self.tails == "both" else total <= hi
        self.windows[r] += 1
        out = r[~inside]
        if out.size:
            first = self.inconsistent_windows[out]
            keep = first < self._incon_steps.shape[1]
            self._incon_steps[out[keep], first[keep]] = self.steps[out[keep]]
            self.inconsistent_windows[out] += 1
        return inside

    def _band_of(self, dof: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """:func:`chi2_bands` of the window probability, cached per degrees of freedom."""
        d = np.maximum(1, np.asarray(dof, dtype=int))
        values, inverse = np.unique(d, return_inverse=True)
        new = [int(v) for v in values if int(v) not in self._bands]
        if new:
            lo, hi = chi2_bands(self.probability, np.array(new))
            self._bands.update({k: (a, b) for k, a, b in zip(new, lo.tolist(), hi.tolist())})
        lo = np.array([self._bands[int(v)][0] for v in values])[inverse]
        hi = np.array([self._bands[int(v)][1] for v in values])[inverse]
        return lo.reshape(d.shape), hi.reshape(d.shape)

    def inconsistent_steps_of(self, run: int) -> List[int]:
        """Return the steps (belief index) ending run ``run``'s first 20 inconsistent windows."""
        row = self._incon_steps[run]
        return [int(v) for v in row[row >= 0]]

    def record_nees(self, value: Any, active: Optional[np.ndarray] = None) -> None:
        """Record the NEES of a step against the ground truth (diagnostics), one per run."""
        v = np.atleast_1d(np.asarray(value, dtype=float))
        ok = np.isfinite(v) & (True if active is None else np.asarray(active, dtype=bool))
        self._nees_sum += np.where(ok, v, 0.0)
        self._nees_count += ok

    def window_nis_of(self, run: int = 0) -> Tuple[float, int]:
        """``(sum NIS, degrees of freedom)`` over run ``run``'s current window."""
        total, dof = self._window.sums(np.array([int(run)]))
        return float(total[0]), int(dof[0])

    @property
    def window_nis(self) -> Tuple[float, int]:
        """:meth:`window_nis_of` the first run (the execution of a monitor of one)."""
        return self.window_nis_of(0)

    @property
    def band(self) -> Tuple[float, float]:
        """The two-sided chi-square band of the first run's window's degrees of freedom."""
        return chi2_band(self.probability, self.window_nis[1])

    @property
    def gated_fraction(self) -> np.ndarray:
        """Gated steps / recorded steps per run (0 before any step)."""
        return self.gated_steps / np.maximum(self.steps, 1)

    def verdicts(self, x_hat: np.ndarray, P: np.ndarray, goal: Sequence[float],
                 goal_radius: float, steps: Optional[np.ndarray] = None,
                 confidence: float = 0.99, goal_covariance: Optional[np.ndarray] = None
                 ) -> List[ExecutionVerdict]:
        """Judge every execution at its end (see the module docstring for the criteria).

        Parameters
        ----------
        x_hat : ndarray, shape (N, n_x)
            Final estimates (their first two entries are the position).
        P : ndarray, shape (N, n_x, n_x)
            Final covariances.
        goal : array_like, shape (2,)
        goal_radius : float
        steps : ndarray of int, shape (N,), optional
            Steps of each execution (default: the recorded ones).
        confidence : float, optional
            Of the goal-ball check (default 0.99).
        goal_covariance : ndarray, shape (N, n_x, n_x), optional
            The covariance of the goal-ball check (default ``P``); the Monte Carlo and the
            tracker pass the last step's predicted ``P^-_K``
            (:attr:`~og_planner.core.execution.closed_loop.ClosedLoop.P_prior`).

        Returns
        -------
        list of ExecutionVerdict
        """
        confidence = _probability("confidence", confidence)
        partial = np.flatnonzero((self.windows == 0) & (self._window.count > 0))
        self._judge(partial)  # shorter than the window: one partial window
        N = self.runs
        steps = self.steps.copy() if steps is None else np.broadcast_to(
            np.asarray(steps, dtype=int), (N,))
        x = np.asarray(x_hat, dtype=float).reshape(N, -1)
        Pm = np.asarray(P, dtype=float).reshape(N, x.shape[1], x.shape[1])
        C = Pm if goal_covariance is None else np.asarray(goal_covariance, dtype=float).reshape(
            Pm.shape)
        g = np.asarray(goal, dtype=float).reshape(-1)
        k = g.size
        finite_x = np.all(np.isfinite(x), axis=1)
        finite = finite_x & np.all(np.isfinite(Pm), axis=(1, 2))
        dist = np.full(N, np.inf)
        dist[finite_x] = np.linalg.norm(x[finite_x, :k] - g, axis=1)
        maha = np.sqrt(goal_ball_distance(x[:, :k], C[:, :k, :k], g, goal_radius))
        thr = float(np.sqrt(scipy.stats.chi2.ppf(confidence, k)))
        windows, incon = self.windows.tolist(), self.inconsistent_windows.tolist()
        frac = (self.inconsistent_windows / np.maximum(self.windows, 1)).tolist()
        gated = (self.gated_steps / np.maximum(steps, 1)).tolist()
        bad_nis = (self.windows > 0) & (np.asarray(frac) > self.max_inconsistent_fraction)
        bad_gate = np.asarray(gated) > self.max_gated_fraction
        bad_finite = self.nonfinite | ~finite
        bad_goal = ~(maha <= thr)
        failing = (bad_nis | bad_gate | bad_finite | bad_goal).tolist()
        mean_nees = np.where(self._nees_count > 0,
                             self._nees_sum / np.maximum(self._nees_count, 1), np.nan).tolist()
        steps_l, updates, gated_steps = steps.tolist(), self.updates.tolist(), \
            self.gated_steps.tolist()
        ambiguous_steps = self.ambiguous_steps.tolist()
        dist_l, maha_l = dist.tolist(), maha.tolist()
        out: List[ExecutionVerdict] = []
        for r in range(N):
            reasons: List[str] = []
            if failing[r]:
                if bad_nis[r]:
                    reasons.append(
                        f"NIS window outside its {100 * self.probability:g}% band in "
                        f"{incon[r]} of {windows[r]} windows (> "
                        f"{100 * self.max_inconsistent_fraction:g}%), at steps "
                        f"{', '.join(str(s) for s in self.inconsistent_steps_of(r)[:5])}"
                        f"{' ...' if incon[r] > 5 else ''}")
                if bad_gate[r]:
                    reasons.append(f"{100 * gated[r]:.0f}% of the steps gated > "
                                   f"{100 * self.max_gated_fraction:g}%")
                if bad_finite[r]:
                    reasons.append("the estimate or its covariance is not finite")
                if bad_goal[r]:
                    reasons.append(
                        f"final estimate not inside the goal ball with {100 * confidence:g}% "
                        f"confidence: {dist_l[r]:.3g} m from the goal (radius "
                        f"{float(goal_radius):g} m), {maha_l[r]:.3g} sigma from the ball > "
                        f"{thr:.3g}")
            out.append(ExecutionVerdict(
                success=not reasons, reasons=reasons, steps=steps_l[r], updates=updates[r],
                windows=windows[r], inconsistent_windows=incon[r],
                inconsistent_steps=(self.inconsistent_steps_of(r) if incon[r] else []),
                inconsistent_fraction=frac[r] if windows[r] else 0.0,
                gated_steps=gated_steps[r], gated_fraction=gated[r] if steps_l[r] else 0.0,
                goal_distance=dist_l[r], goal_mahalanobis=maha_l[r], goal_threshold=thr,
                confidence=confidence,
                mean_nees=mean_nees[r] if self._nees_count[r] else None,
                ambiguous_steps=ambiguous_steps[r]))
        return out

    def verdict(self, x_hat: Sequence[float], P: np.ndarray, goal: Sequence[float],
                goal_radius: float, steps: Optional[int] = None,
                confidence: float = 0.99,
                goal_covariance: Optional[np.ndarray] = None) -> ExecutionVerdict:
        """:meth:`verdicts` of a monitor of one run (the tracker's execution).

        Parameters
        ----------
        x_hat : array_like, shape (n_x,)
        P : ndarray, shape (n_x, n_x)
        goal, goal_radius, steps, confidence, goal_covariance
            As in :meth:`verdicts`, for the one run.

        Returns
        -------
        ExecutionVerdict
        """
        if self.runs != 1:
            raise ProblemError.for_field("runs", self.runs, "verdict() judges a monitor of one "
                                         "run; use verdicts()")
        x = np.asarray(x_hat, dtype=float).reshape(1, -1)
        C = None if goal_covariance is None else np.asarray(goal_covariance, dtype=float)[None]
        return self.verdicts(x, np.asarray(P, dtype=float)[None], goal, goal_radius,
                             None if steps is None else np.array([int(steps)]), confidence,
                             C)[0]
