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

__all__ = ["nees", "nis_quantile", "mean_nees_band", "bootstrap_mean_band"]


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
