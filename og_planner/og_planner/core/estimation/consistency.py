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

No rclpy import here (numpy, scipy only).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.stats

from og_planner.core.models.errors import ProblemError

__all__ = ["nees", "nis_quantile", "mean_nees_band", "bootstrap_mean_band", "chi2_band",
           "goal_ball_distance", "within_sigma", "ConsistencyMonitor", "ExecutionVerdict",
           "SIGMA_BOUND", "NIS_TAILS"]

#: Which NIS window sums are inconsistent: outside the two-sided band, or above it only.
NIS_TAILS = ("both", "upper")

#: The error bound of the Monte Carlo's final check: ``sqrt(e^T P^{-1} e) <= 3``.
SIGMA_BOUND = 3.0


def nees(x_true: Sequence[float], x_hat: Sequence[float], P: np.ndarray) -> float:
    """Compute the normalized estimation error squared ``(x - x_hat)^T P^{-1} (x - x_hat)``.

    Parameters
    ----------
    x_true, x_hat : array_like, shape (n,)
    P : ndarray, shape (n, n)
        The estimator's covariance (positive definite).

    Returns
    -------
    float
        For a consistent estimator, chi-square distributed with ``n`` degrees of freedom.
    """
    e = np.asarray(x_true, dtype=float).reshape(-1) - np.asarray(x_hat, dtype=float).reshape(-1)
    return float(e @ scipy.linalg.solve(np.asarray(P, dtype=float), e, assume_a="pos"))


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
    rng = np.random.default_rng([int(seed), 0xB0075])
    idx = rng.integers(0, N, size=(int(resamples), N))
    boot = sq[idx].mean(axis=1)  # (B, K + 1)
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


def within_sigma(x_true: Sequence[float], x_hat: Sequence[float], P: np.ndarray,
                 bound: float = SIGMA_BOUND) -> bool:
    """Check ``sqrt((x - x_hat)^T P^{-1} (x - x_hat)) <= bound`` (False when not finite).

    Parameters
    ----------
    x_true, x_hat : array_like, shape (n,)
    P : ndarray, shape (n, n)
    bound : float, optional
        Default 3 (sigma).

    Returns
    -------
    bool
    """
    try:
        d2 = nees(x_true, x_hat, P)
    except (np.linalg.LinAlgError, ValueError):
        return False
    return bool(np.isfinite(d2) and d2 <= float(bound) ** 2)


def goal_ball_distance(x_hat: Sequence[float], P: np.ndarray, goal: Sequence[float],
                       radius: float) -> float:
    """Squared Mahalanobis distance from ``x_hat`` to the ball ``||y - goal|| <= radius``.

    ``min_{||y - g|| <= r} (x_hat - y)^T P^{-1} (x_hat - y)`` over the ball (0 inside it).
    With ``P = V diag(p) V^T`` and ``c = V^T (x_hat - g)``, the minimizer on the sphere is
    ``y - g = V diag(1 / (1 + mu p)) c`` with ``mu >= 0`` solving ``||y - g|| = r``
    (a monotone scalar equation, :func:`scipy.optimize.brentq`).

    Parameters
    ----------
    x_hat : array_like, shape (d,)
    P : ndarray, shape (d, d)
        Positive definite.
    goal : array_like, shape (d,)
    radius : float
        ``>= 0``.

    Returns
    -------
    float
        ``inf`` when ``P`` is not positive definite or anything is not finite.
    """
    d = np.asarray(x_hat, dtype=float) - np.asarray(goal, dtype=float)
    P = 0.5 * (np.asarray(P, dtype=float) + np.asarray(P, dtype=float).T)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(P))):
        return float("inf")
    r = float(radius)
    if float(np.linalg.norm(d)) <= r:
        return 0.0
    p, V = np.linalg.eigh(P)
    if p.min() <= 0:
        return float("inf")
    c = V.T @ d

    def gap(mu: float) -> float:
        return float(np.sum((c / (1.0 + mu * p)) ** 2)) - r * r

    hi = 1.0
    while gap(hi) > 0:
        hi *= 10.0
    mu = scipy.optimize.brentq(gap, 0.0, hi, xtol=1e-14, rtol=1e-12) if r > 0 else np.inf
    if not np.isfinite(mu):
        return float(np.sum(c * c / p))
    w = mu * p / (1.0 + mu * p)
    return float(np.sum((c * w) ** 2 / p))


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


@dataclass
class ConsistencyMonitor:
    """The consistency of one execution, update by update (see the module docstring).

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
    steps: int = field(default=0, init=False)
    updates: int = field(default=0, init=False)
    gated_steps: int = field(default=0, init=False)
    windows: int = field(default=0, init=False)
    inconsistent_windows: int = field(default=0, init=False)
    inconsistent_steps: List[int] = field(default_factory=list, init=False)
    nees_values: List[float] = field(default_factory=list, init=False)
    nonfinite: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        """Validate the parameters."""
        if isinstance(self.window, bool) or not isinstance(self.window, (int, np.integer)) \
                or self.window < 1:
            raise ProblemError.for_field("window", self.window, "must be an integer >= 1")
        self.probability = _probability("probability", self.probability)
        self.max_gated_fraction = _probability("max_gated_fraction", self.max_gated_fraction,
                                               closed=True)
        self.max_inconsistent_fraction = _probability(
            "max_inconsistent_fraction", self.max_inconsistent_fraction, closed=True)
        if self.tails not in NIS_TAILS:
            raise ProblemError.for_field("tails", self.tails, f"must be one of {NIS_TAILS}")
        self._window: Deque[Tuple[float, int]] = deque(maxlen=int(self.window))

    def record(self, outcome: Any) -> Optional[bool]:
        """Record one step's :class:`~og_planner.core.estimation.ekf.UpdateOutcome`.

        Returns
        -------
        bool or None
            For a full window: is its NIS sum inside the band? ``None`` otherwise.
        """
        self.steps += 1
        if getattr(outcome, "gated", False):
            self.gated_steps += 1
        nis = float(getattr(outcome, "nis", float("nan")))
        dim = int(getattr(outcome, "dim", 0))
        if not (getattr(outcome, "applied", False) and dim > 0):
            return None
        if not np.isfinite(nis):
            self.nonfinite = True
            return None
        self.updates += 1
        self._window.append((nis, dim))
        if len(self._window) < self.window:
            return None
        return self._judge_window()

    def record_nees(self, value: float) -> None:
        """Record the NEES of a step against the ground truth (diagnostics)."""
        self.nees_values.append(float(value))

    def _judge_window(self) -> bool:
        total, dof = self.window_nis
        lo, hi = chi2_band(self.probability, dof)
        self.windows += 1
        inside = (lo <= total <= hi) if self.tails == "both" else total <= hi
        if not inside:
            self.inconsistent_windows += 1
            if len(self.inconsistent_steps) < 20:
                self.inconsistent_steps.append(self.steps)
        return bool(inside)

    @property
    def window_nis(self) -> Tuple[float, int]:
        """``(sum NIS, degrees of freedom)`` over the current window."""
        return (float(sum(v for v, _ in self._window)), int(sum(d for _, d in self._window)))

    @property
    def band(self) -> Tuple[float, float]:
        """The two-sided chi-square band of the current window's degrees of freedom."""
        return chi2_band(self.probability, self.window_nis[1])

    @property
    def gated_fraction(self) -> float:
        """Gated steps / recorded steps (0 before any step)."""
        return self.gated_steps / self.steps if self.steps else 0.0

    def verdict(self, x_hat: Sequence[float], P: np.ndarray, goal: Sequence[float],
                goal_radius: float, steps: Optional[int] = None,
                confidence: float = 0.99,
                goal_covariance: Optional[np.ndarray] = None) -> ExecutionVerdict:
        """Judge the execution at its end (see the module docstring for the criteria).

        Parameters
        ----------
        x_hat : array_like, shape (n_x,)
            Final estimate (its first two entries are the position).
        P : ndarray, shape (n_x, n_x)
            Final covariance.
        goal : array_like, shape (2,)
        goal_radius : float
        steps : int, optional
            Steps of the execution (default: the recorded ones).
        confidence : float, optional
            Of the goal-ball check (default 0.99).
        goal_covariance : ndarray, shape (n_x, n_x), optional
            The covariance of the goal-ball check (default ``P``); the Monte Carlo and the
            tracker pass the last step's predicted ``P^-_K``
            (:attr:`~og_planner.core.execution.closed_loop.ClosedLoop.P_prior`).

        Returns
        -------
        ExecutionVerdict
        """
        confidence = _probability("confidence", confidence)
        if self.windows == 0 and self._window:
            self._judge_window()  # shorter than the window: one partial window
        reasons: List[str] = []
        steps = self.steps if steps is None else int(steps)
        frac = self.inconsistent_windows / self.windows if self.windows else 0.0
        if self.windows and frac > self.max_inconsistent_fraction:
            reasons.append(
                f"NIS window outside its {100 * self.probability:g}% band in "
                f"{self.inconsistent_windows} of {self.windows} windows (> "
                f"{100 * self.max_inconsistent_fraction:g}%), at steps "
                f"{', '.join(str(s) for s in self.inconsistent_steps[:5])}"
                f"{' ...' if self.inconsistent_windows > 5 else ''}")
        gated = self.gated_steps / steps if steps else 0.0
        if gated > self.max_gated_fraction:
            reasons.append(f"{100 * gated:.0f}% of the steps gated > "
                           f"{100 * self.max_gated_fraction:g}%")
        x = np.asarray(x_hat, dtype=float)
        Pm = np.asarray(P, dtype=float)
        g = np.asarray(goal, dtype=float).reshape(-1)
        k = g.size
        if self.nonfinite or not (np.all(np.isfinite(x)) and np.all(np.isfinite(Pm))):
            reasons.append("the estimate or its covariance is not finite")
        dist = float(np.linalg.norm(x[:k] - g)) if np.all(np.isfinite(x)) else float("inf")
        C = Pm if goal_covariance is None else np.asarray(goal_covariance, dtype=float)
        m2 = goal_ball_distance(x[:k], C[:k, :k], g, goal_radius)
        thr = float(np.sqrt(scipy.stats.chi2.ppf(confidence, k)))
        maha = float(np.sqrt(m2))
        if not maha <= thr:
            reasons.append(
                f"final estimate not inside the goal ball with {100 * confidence:g}% "
                f"confidence: {dist:.3g} m from the goal (radius {float(goal_radius):g} m), "
                f"{maha:.3g} sigma from the ball > {thr:.3g}")
        finite_nees = [v for v in self.nees_values if np.isfinite(v)]
        return ExecutionVerdict(
            success=not reasons, reasons=reasons, steps=steps, updates=self.updates,
            windows=self.windows, inconsistent_windows=self.inconsistent_windows,
            inconsistent_steps=list(self.inconsistent_steps), inconsistent_fraction=frac,
            gated_steps=self.gated_steps, gated_fraction=gated, goal_distance=dist,
            goal_mahalanobis=maha, goal_threshold=thr, confidence=confidence,
            mean_nees=float(np.mean(finite_nees)) if finite_nees else None)
