"""The LQG controller of the T-LQG tracker: LQR feedback around the plan, clipped.

T-LQG (paper Section V) executes the optimized nominal path with an LQG policy: a Kalman
filter (:class:`og_planner.core.estimation.ekf.BeliefEKF`) and the feedback law::

    u_t = u^p_t - L_t (x_hat_t - x^p_t),     clipped to ||u_t|| <= r_u

with the gains ``L_t`` of :func:`og_planner.core.planning.feedback.lqr_gains`.
:class:`LQGTracker` holds the gains along a plan (the controller of the tracker node and
of the Monte Carlo).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.problem import check_covariance
from og_planner.core.planning.feedback import lqr_gains

__all__ = ["clip_control", "lqg_control", "LQGTracker"]


def clip_control(u: np.ndarray, r_u: float) -> np.ndarray:
    """Scale ``u`` onto the ball ``||u||_2 <= r_u`` (direction kept), row by row.

    Parameters
    ----------
    u : ndarray, shape (..., n_u)
        One control or one per run.
    r_u : float
        Bound (``> 0``).

    Returns
    -------
    ndarray, shape (..., n_u)
    """
    u = np.asarray(u, dtype=float)
    norm = np.sqrt(np.einsum("...i,...i->...", u, u))[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where((norm <= r_u) | (norm == 0.0), 1.0, r_u / norm)
    return u * scale


def lqg_control(
    u_nominal: np.ndarray,
    gain: np.ndarray,
    x_hat: np.ndarray,
    x_nominal: np.ndarray,
    r_u: float,
) -> np.ndarray:
    """T-LQG feedback ``clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)``, for one run or N at once.

    Parameters
    ----------
    u_nominal : ndarray, shape (..., n_u)
    gain : ndarray, shape (..., n_u, n_x)
    x_hat : ndarray, shape (..., n_x)
        Current state estimates.
    x_nominal : ndarray, shape (..., n_x)
    r_u : float

    Returns
    -------
    ndarray, shape (..., n_u)
    """
    dx = np.asarray(x_hat, dtype=float) - np.asarray(x_nominal, dtype=float)
    u = np.asarray(u_nominal, dtype=float) - (np.asarray(gain, dtype=float) @ dx[..., None])[..., 0]
    return clip_control(u, r_u)


class LQGTracker:
    """T-LQG feedback along a nominal belief trajectory.

    ``L_t`` come from :func:`og_planner.core.planning.feedback.lqr_gains` with ``A_t, B_t`` at
    ``(x^p_t, u^p_t)`` (the planner's linearization points); :meth:`control` is
    :func:`og_planner.core.execution.lqg.lqg_control`.

    Parameters
    ----------
    motion : MotionModel
    states : ndarray, shape (K + 1, n_x)
        Nominal states ``x^p_t``.
    controls : ndarray, shape (K, n_u)
        Nominal controls ``u^p_t``.
    state_weight : ndarray, shape (n_x, n_x)
        ``W_x`` (PSD), also the terminal weight unless ``final_weight`` is given.
    control_weight : ndarray, shape (n_u, n_u)
        ``W_u`` (positive definite).
    control_bound : float
        ``r_u > 0``; controls are scaled onto ``||u|| <= r_u``.
    final_weight : ndarray, shape (n_x, n_x), optional

    Raises
    ------
    ProblemError
        Inconsistent shapes or weights.
    """

    def __init__(self, motion: MotionModel, states: np.ndarray, controls: np.ndarray,
                 state_weight: np.ndarray, control_weight: np.ndarray, control_bound: float,
                 final_weight: Optional[np.ndarray] = None) -> None:
        X = np.asarray(states, dtype=float)
        U = np.asarray(controls, dtype=float)
        K = U.shape[0] if U.ndim == 2 else -1
        if U.ndim != 2 or U.shape[1] != motion.n_u or K < 1:
            raise ProblemError.for_field("controls", U.shape, f"need (K >= 1, {motion.n_u})")
        if X.shape != (K + 1, motion.n_x):
            raise ProblemError.for_field("states", X.shape, f"need ({K + 1}, {motion.n_x})")
        Wx = np.asarray(state_weight, dtype=float)
        Wu = np.asarray(control_weight, dtype=float)
        check_covariance("state_weight", Wx, motion.n_x)
        check_covariance("control_weight", Wu, motion.n_u, allow_singular=False)
        if not (np.isfinite(control_bound) and control_bound > 0):
            raise ProblemError.for_field("control_bound", control_bound, "must be finite and > 0")
        A, B, _ = motion.jacobians(X, U)
        self.states, self.controls = X, U
        self.control_bound = float(control_bound)
        self.gains = lqr_gains(list(A), list(B), Wx, Wu, final_weight)

    @property
    def horizon(self) -> int:
        """``K``, the number of controls."""
        return int(self.controls.shape[0])

    def control(self, t: int, x_hat: Sequence[float]) -> np.ndarray:
        """``u_t = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)`` for ``t = 0..K-1``."""
        return lqg_control(self.controls[t], self.gains[t], np.asarray(x_hat, dtype=float),
                           self.states[t], self.control_bound)
