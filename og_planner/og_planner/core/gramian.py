"""Observability Gramian, standard Fisher information and their scalar measures.

Paper eq. (OG)::

    Q^p_{K+1} = sum_{t=0}^{K} Phi_t^T H_t^T H_t Phi_t,
    Phi_0 = I,   Phi_t = A_{t-1} A_{t-2} ... A_0          (t >= 1)

and eq. (SFIM)::

    F_K = sum_{t=0}^{K} Phi_t^T H_t^T R_t^{-1} H_t Phi_t.

Two typos in the paper are corrected here: the transition product is
written ``tilde A_t = prod_{tau=0}^{t} A_tau`` (it must stop at ``A_{t-1}``,
so that ``Phi_0 = I`` maps ``x_0`` to itself), and eq. (SFIM) ends with
``tilde A_K`` instead of ``tilde A_t`` (the right factor must match the left
one for ``F`` to be the Fisher information of ``x_0``).  With
``R_t = sigma I`` eq. (SFIM simplified) ``F = Q / sigma`` holds.

Both are evaluated by the backward (Horner) recursion
``V_K = C_K, V_t = C_t + A_t^T V_{t+1} A_t, Q = V_0`` in O(K n^3).

Measures (Section II-A) are listed in :data:`MEASURES`.  They are computed
from the eigen-decomposition of the symmetric ``Q``; the ones that need
``Q^{-1}`` floor the eigenvalues at ``max(EIG_FLOOR_REL * lambda_max,
EIG_FLOOR_ABS)`` so that a singular Gramian gives a large *finite* value
(never NaN/inf); :func:`is_singular` tells when the floor was hit.
"""

from __future__ import annotations

from typing import Dict, Tuple

import numpy as np

from .errors import ProblemError
from .motion_model import MotionModel
from .observation_model import ObservationModel

__all__ = [
    "observability_gramian",
    "sfim",
    "MEASURES",
    "gramian_measure",
    "all_measures",
    "measure_value_and_gradient",
    "is_singular",
    "EIG_FLOOR_REL",
    "EIG_FLOOR_ABS",
]

MEASURES = (
    "det_inv",
    "trace_inv",
    "neg_trace",
    "inv_lambda_min",
    "inv_lambda_max",
    "condition_number",
)
#: Measures that need ``Q^{-1}`` (or ``1/lambda_min``) and so a non-singular Gramian.
INVERSE_MEASURES = ("det_inv", "trace_inv", "inv_lambda_min", "condition_number")

EIG_FLOOR_REL = 1e-12
EIG_FLOOR_ABS = 1e-15


def _information_sum(
    motion: MotionModel, obs: ObservationModel, X: np.ndarray, U: np.ndarray, weighted: bool
) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    n = motion.n_x
    Hpos, R = obs.jacobians(X)
    Wt = Hpos / R[..., None] if weighted else Hpos
    C2 = np.einsum("tli,tlj->tij", Wt, Hpos)  # (K+1, 2, 2) position block of H^T R^-1 H
    if getattr(motion, "identity_dynamics", False):
        Q = np.zeros((n, n))
        Q[:2, :2] = C2.sum(axis=0)
        return Q
    A, _, _ = motion.jacobians(X, U)
    K = U.shape[0]
    V = np.zeros((n, n))
    V[:2, :2] = C2[K]
    for t in range(K - 1, -1, -1):
        V = A[t].T @ V @ A[t]
        V[:2, :2] += C2[t]
    return 0.5 * (V + V.T)


def observability_gramian(
    motion: MotionModel, obs: ObservationModel, X: np.ndarray, U: np.ndarray
) -> np.ndarray:
    """(K+1)-step observability Gramian, paper eq. (OG).

    Parameters
    ----------
    motion : MotionModel
    obs : ObservationModel
    X : ndarray, shape (K + 1, n_x)
        Nominal states; ``H_t`` is evaluated at ``X[t]``, ``t = 0..K``.
    U : ndarray, shape (K, n_u)

    Returns
    -------
    ndarray, shape (n_x, n_x)
        ``sum_{t=0}^{K} Phi_t^T H_t^T H_t Phi_t`` with ``Phi_0 = I``,
        ``Phi_t = A_{t-1} ... A_0`` (see the module notes on the paper's
        index typos).
    """
    return _information_sum(motion, obs, X, U, weighted=False)


def sfim(motion: MotionModel, obs: ObservationModel, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Standard Fisher information matrix, paper eq. (SFIM) (typo corrected).

    Returns
    -------
    ndarray, shape (n_x, n_x)
        ``sum_{t=0}^{K} Phi_t^T H_t^T R_t^{-1} H_t Phi_t``; equals
        ``Q / sigma_nu`` when ``R_t = sigma_nu I`` (``distance_coeff = 0``).
    """
    return _information_sum(motion, obs, X, U, weighted=True)


def _check_name(name: str) -> None:
    if name not in MEASURES:
        raise ProblemError.for_field("measure", name, f"unknown Gramian measure; expected one of {MEASURES}")


def _floored_eig(Q: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[0] != Q.shape[1] or not np.all(np.isfinite(Q)):
        raise ProblemError.for_field("Q", Q, "need a finite square matrix")
    lam, V = np.linalg.eigh(0.5 * (Q + Q.T))
    floor = max(EIG_FLOOR_REL * float(abs(lam[-1])), EIG_FLOOR_ABS)
    lam_f = np.maximum(lam, floor)
    return lam, lam_f, V, floor


def is_singular(Q: np.ndarray) -> bool:
    """True when ``lambda_min(Q)`` is at or below the eigenvalue floor."""
    lam, _, _, floor = _floored_eig(Q)
    return bool(lam[0] <= floor)


def measure_value_and_gradient(Q: np.ndarray, name: str) -> Tuple[float, np.ndarray]:
    """A Gramian measure and its gradient with respect to ``Q``.

    Parameters
    ----------
    Q : ndarray, shape (n, n)
        Symmetric PSD matrix.
    name : str
        One of :data:`MEASURES`.

    Returns
    -------
    value : float
    grad : ndarray, shape (n, n)
        Symmetric ``d value / d Q``.  Uses eigenvectors:
        ``d lambda_i = v_i^T dQ v_i`` (valid for simple eigenvalues; for the
        spectral sums ``det_inv``, ``trace_inv``, ``neg_trace`` it is exact for
        repeated ones too).  Eigenvalues below the floor contribute zero
        gradient (the floored measure is constant there).
    """
    _check_name(name)
    lam, lf, V, floor = _floored_eig(Q)
    live = (lam > floor).astype(float)
    if name == "neg_trace":
        return -float(lam.sum()), -np.eye(Q.shape[0])
    if name == "det_inv":
        val = float(np.prod(1.0 / lf))
        g = -val / lf * live
    elif name == "trace_inv":
        val = float(np.sum(1.0 / lf))
        g = -live / (lf * lf)
    elif name == "inv_lambda_min":
        val = 1.0 / lf[0]
        g = np.zeros_like(lf)
        g[0] = -live[0] / (lf[0] * lf[0])
    elif name == "inv_lambda_max":
        val = 1.0 / lf[-1]
        g = np.zeros_like(lf)
        g[-1] = -live[-1] / (lf[-1] * lf[-1])
    else:  # condition_number
        val = lf[-1] / lf[0]
        g = np.zeros_like(lf)
        g[-1] += live[-1] / lf[0]
        g[0] += -live[0] * lf[-1] / (lf[0] * lf[0])
    grad = (V * g) @ V.T
    return float(val), grad


def gramian_measure(Q: np.ndarray, name: str) -> float:
    """Scalar measure ``g(Q)`` (Section II-A).

    Parameters
    ----------
    Q : ndarray, shape (n, n)
    name : {"det_inv", "trace_inv", "neg_trace", "inv_lambda_min", "inv_lambda_max", "condition_number"}

    Returns
    -------
    float
        Finite for every finite ``Q`` (eigenvalue floor, see module notes).

    Raises
    ------
    ProblemError
        Unknown measure name or a non-finite ``Q``.
    """
    return measure_value_and_gradient(Q, name)[0]


def all_measures(Q: np.ndarray) -> Dict[str, float]:
    """All six measures of :data:`MEASURES` as a ``dict``."""
    _check_name("neg_trace")
    lam, lf, _, _ = _floored_eig(Q)
    return {
        "det_inv": float(np.prod(1.0 / lf)),
        "trace_inv": float(np.sum(1.0 / lf)),
        "neg_trace": -float(lam.sum()),
        "inv_lambda_min": float(1.0 / lf[0]),
        "inv_lambda_max": float(1.0 / lf[-1]),
        "condition_number": float(lf[-1] / lf[0]),
    }
