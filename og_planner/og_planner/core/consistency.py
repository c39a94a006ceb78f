"""Consistency statistics of an estimator: NEES, the NIS gate quantile and the mean-NEES band.

Used by the EKF's Mahalanobis gate (:mod:`og_planner.core.ekf`), the offline Monte Carlo
(:mod:`og_planner.core.monte_carlo`) and the tracker node. No rclpy import here (numpy,
scipy only).
"""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
import scipy.linalg
import scipy.stats

__all__ = ["nees", "nis_quantile", "mean_nees_band"]


def nees(x_true: Sequence[float], x_hat: Sequence[float], P: np.ndarray) -> float:
    """Normalized estimation error squared ``(x - x_hat)^T P^{-1} (x - x_hat)``.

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
