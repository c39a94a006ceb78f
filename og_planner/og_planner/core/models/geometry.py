"""Plane geometry: the covariance ellipse of a 2-D position block, the quaternion of a yaw.

:func:`covariance_ellipse` is used by the RViz markers (:mod:`og_planner.ros.markers`) and the
report figures (:mod:`og_planner.report`), which draw the 1-σ ellipses of the planned
``P⁺_t`` as the paper's Figs. 1 and 3 do. :func:`yaw_to_quaternion` is the one
implementation of a planar heading as a quaternion, used by the markers, the tracker's
``estimate`` (:func:`og_planner.ros.conversions.pose_with_covariance_to_msg`) and the
simulated robot's ground truth and ``/tf``. numpy only.
"""
from __future__ import annotations

import math
from typing import Tuple

import numpy as np

__all__ = ['covariance_ellipse', 'yaw_to_quaternion']


def covariance_ellipse(covariance: np.ndarray, n_sigma: float = 1.0
                       ) -> Tuple[float, float, float]:
    """Semi-axes and orientation of the ``n_sigma`` ellipse of a 2-D covariance.

    The ellipse ``{p : (p - x)^T P^{-1} (p - x) = n_sigma^2}`` of a symmetric PSD
    ``P = V diag(λ1, λ2) V^T`` (λ1 >= λ2) has semi-axes ``n_sigma sqrt(λ1)`` along the
    first eigenvector and ``n_sigma sqrt(λ2)`` along the second.

    Parameters
    ----------
    covariance : ndarray, shape (2, 2)
        Position covariance (symmetrized before the decomposition; eigenvalues below
        zero from round-off are clipped to 0).
    n_sigma : float, optional
        Number of standard deviations (default 1).

    Returns
    -------
    semi_major : float
        ``n_sigma * sqrt(λ1)`` [m].
    semi_minor : float
        ``n_sigma * sqrt(λ2)`` [m], ``<= semi_major``.
    yaw : float
        Angle of the major axis from the x axis [rad], in ``(-π/2, π/2]``.

    Raises
    ------
    ValueError
        If ``covariance`` is not a finite 2 x 2 matrix.

    Examples
    --------
    >>> covariance_ellipse(np.diag([4.0, 1.0]))
    (2.0, 1.0, 0.0)
    """
    P = np.asarray(covariance, dtype=float)
    if P.shape != (2, 2) or not np.all(np.isfinite(P)):
        raise ValueError(f'covariance: need a finite 2x2 matrix, got {P.tolist()}')
    eigenvalues, eigenvectors = np.linalg.eigh(0.5 * (P + P.T))  # ascending
    lam_minor, lam_major = np.clip(eigenvalues, 0.0, None)
    major = eigenvectors[:, 1]
    yaw = math.atan2(major[1], major[0])
    # An eigenvector is defined up to sign: fold the axis angle into (-pi/2, pi/2].
    if yaw > math.pi / 2:
        yaw -= math.pi
    elif yaw <= -math.pi / 2:
        yaw += math.pi
    return (float(n_sigma * math.sqrt(lam_major)), float(n_sigma * math.sqrt(lam_minor)),
            float(yaw))


def yaw_to_quaternion(yaw: float) -> Tuple[float, float, float, float]:
    """Return the unit quaternion ``(x, y, z, w)`` of a rotation by ``yaw`` [rad] about z (REP-103).

    Parameters
    ----------
    yaw : float
        Heading [rad], counter-clockwise from the x axis.

    Returns
    -------
    tuple of float
        ``(0, 0, sin(yaw / 2), cos(yaw / 2))``.

    Examples
    --------
    >>> yaw_to_quaternion(0.0)
    (0.0, 0.0, 0.0, 1.0)
    """
    half = 0.5 * float(yaw)
    return 0.0, 0.0, math.sin(half), math.cos(half)
