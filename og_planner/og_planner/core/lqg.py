"""Time-varying LQR gains for the T-LQG tracking controller.

T-LQG (paper Section V, ref. [rafieisakhaei2016belief]) executes the
optimized nominal path with an LQG policy: a Kalman filter (the Riccati
recursion of :mod:`og_planner.core.riccati`) and the feedback law::

    u_t = u^p_t - L_t (x_hat_t - x^p_t),     clipped to ||u_t|| <= r_u

with ``L_t`` from the finite-horizon backward Riccati recursion of the
linearized system (eq. linearized system)::

    V_K = W_x^final
    L_t = (W_u + B_t^T V_{t+1} B_t)^{-1} B_t^T V_{t+1} A_t
    V_t = W_x + L_t^T W_u L_t + (A_t - B_t L_t)^T V_{t+1} (A_t - B_t L_t)

(the Joseph-like form keeps ``V_t`` symmetric PSD).  For time-invariant
``(A, B)`` and a long horizon ``L_0`` tends to the gain of
:func:`scipy.linalg.solve_discrete_are`.

:class:`LQGTracker` holds the gains along a plan (the controller of ``tracker_node`` and of
the Monte Carlo); :func:`resolve_weight` turns a weight parameter into a matrix.
"""

from __future__ import annotations

from typing import List, Optional, Sequence

import numpy as np
import scipy.linalg

from .checks import finite_vector
from .errors import ProblemError
from .motion_model import MotionModel
from .problem import check_covariance

__all__ = ["DEFAULT_LQR_STATE_WEIGHT", "DEFAULT_LQR_CONTROL_WEIGHT", "lqr_gains", "clip_control",
           "lqg_control", "LQGTracker", "resolve_weight"]

#: Default LQR state weight ``W_x`` of the tracker (``[s]`` = ``s I``; also terminal): the
#: ``lqr_state_weight`` parameter of ``tracker_node`` and of the offline Monte Carlo.
DEFAULT_LQR_STATE_WEIGHT = (1.0,)
#: Default LQR control weight ``W_u`` of the tracker (``[s]`` = ``s I``): the
#: ``lqr_control_weight`` parameter of ``tracker_node`` and of the offline Monte Carlo.
DEFAULT_LQR_CONTROL_WEIGHT = (0.1,)


def lqr_gains(
    A_list: Sequence[np.ndarray],
    B_list: Sequence[np.ndarray],
    Wx: np.ndarray,
    Wu: np.ndarray,
    Wx_final: Optional[np.ndarray] = None,
) -> List[np.ndarray]:
    """Finite-horizon LQR gains by the backward Riccati recursion.

    Parameters
    ----------
    A_list : sequence of K arrays, shape (n_x, n_x)
        ``A_t`` for ``t = 0..K-1``.
    B_list : sequence of K arrays, shape (n_x, n_u)
    Wx : ndarray, shape (n_x, n_x)
        Stage state weight (PSD).
    Wu : ndarray, shape (n_u, n_u)
        Control weight; ``W_u + B^T V B`` must be positive definite.
    Wx_final : ndarray, shape (n_x, n_x), optional
        Terminal weight ``V_K`` (default ``Wx``).

    Returns
    -------
    list of K arrays, shape (n_u, n_x)
        ``L_t`` such that ``u_t = u^p_t - L_t (x_hat_t - x^p_t)``.

    Raises
    ------
    ProblemError
        Mismatched shapes or a singular ``W_u + B^T V B``.
    """
    if len(A_list) != len(B_list):
        raise ProblemError.for_field("B_list", len(B_list),
                                     f"need as many B_t as A_t ({len(A_list)})")
    Wx = np.asarray(Wx, dtype=float)
    Wu = np.asarray(Wu, dtype=float)
    V = np.array(Wx if Wx_final is None else Wx_final, dtype=float)
    gains: List[np.ndarray] = [np.empty(0)] * len(A_list)
    for t in range(len(A_list) - 1, -1, -1):
        A = np.asarray(A_list[t], dtype=float)
        B = np.asarray(B_list[t], dtype=float)
        BtV = B.T @ V
        lhs = Wu + BtV @ B
        try:
            L = scipy.linalg.solve(0.5 * (lhs + lhs.T), BtV @ A, assume_a="sym")
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ProblemError.for_field(
                "Wu", Wu, f"W_u + B^T V B singular at t = {t} ({exc}); use a positive definite W_u"
            ) from None
        gains[t] = L
        Acl = A - B @ L
        V = Wx + L.T @ Wu @ L + Acl.T @ V @ Acl
        V = 0.5 * (V + V.T)
    return gains


def clip_control(u: np.ndarray, r_u: float) -> np.ndarray:
    """Scale ``u`` onto the ball ``||u||_2 <= r_u`` (direction kept).

    Parameters
    ----------
    u : ndarray, shape (n_u,)
    r_u : float
        Bound (``> 0``).

    Returns
    -------
    ndarray, shape (n_u,)
    """
    u = np.asarray(u, dtype=float)
    norm = float(np.linalg.norm(u))
    if norm <= r_u or norm == 0.0:
        return u.copy()
    return u * (r_u / norm)


def lqg_control(
    u_nominal: np.ndarray,
    gain: np.ndarray,
    x_hat: np.ndarray,
    x_nominal: np.ndarray,
    r_u: float,
) -> np.ndarray:
    """T-LQG feedback ``clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)``.

    Parameters
    ----------
    u_nominal : ndarray, shape (n_u,)
    gain : ndarray, shape (n_u, n_x)
    x_hat : ndarray, shape (n_x,)
        Current state estimate.
    x_nominal : ndarray, shape (n_x,)
    r_u : float

    Returns
    -------
    ndarray, shape (n_u,)
    """
    u = np.asarray(u_nominal, dtype=float) - np.asarray(gain, dtype=float) @ (
        np.asarray(x_hat, dtype=float) - np.asarray(x_nominal, dtype=float)
    )
    return clip_control(u, r_u)


class LQGTracker:
    """T-LQG feedback along a nominal belief trajectory.

    ``L_t`` come from :func:`og_planner.core.lqg.lqr_gains` with ``A_t, B_t`` at
    ``(x^p_t, u^p_t)`` (the planner's linearization points); :meth:`control` is
    :func:`og_planner.core.lqg.lqg_control`.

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


def resolve_weight(values: Sequence[float], n: int, name: str) -> np.ndarray:
    """Build an ``n x n`` weight matrix from a flat parameter value.

    Parameters
    ----------
    values : sequence of float
        One value ``s`` (``s I``), ``n`` values (a diagonal) or ``n * n`` values
        (row-major full matrix).
    n : int
        Dimension.
    name : str
        Parameter name for the error message.

    Returns
    -------
    ndarray, shape (n, n)

    Raises
    ------
    ProblemError
        Another length or non-finite values (PSD is checked by the user of the matrix).
    """
    arr = finite_vector(name, values)
    if arr.size == 1:
        return float(arr[0]) * np.eye(n)
    if arr.size == n * n:
        return arr.reshape(n, n)
    if arr.size == n:
        return np.diag(arr)
    raise ProblemError.for_field(
        name, arr,
        f"{arr.size} values: need 1 (s I), {n} (diagonal) or {n * n} (row-major {n}x{n})")
