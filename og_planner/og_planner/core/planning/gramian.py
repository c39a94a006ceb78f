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

from typing import Dict, Optional, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel

__all__ = [
    "observability_gramian",
    "sfim",
    "position_information",
    "information_rows",
    "information_recursion",
    "information_vjp",
    "MEASURES",
    "DEFAULT_MEASURE",
    "check_measure",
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


def position_information(H: np.ndarray, R: np.ndarray, weighted: bool) -> np.ndarray:
    """Leading blocks ``C_t = sum_i w_i h_i h_i^T`` of ``H_t^T R_t^{-1} H_t`` (or ``H_t^T H_t``).

    Parameters
    ----------
    H : ndarray, shape (T, L, m)
        The rows of :func:`information_rows`: ``dh_i/dp`` (``m = 2``, the position block) or
        the full-state rows with the heading column (``m = n_x``).
    R : ndarray, shape (T, L)
        Variances ``R_ii``.
    weighted : bool
        ``w_i = 1/R_ii`` (SFIM) if True, else ``w_i = 1`` (OG).

    Returns
    -------
    ndarray, shape (T, m, m)
    """
    Hw = H / R[..., None] if weighted else H
    return np.einsum("tli,tlj->tij", Hw, H)


def information_rows(obs: ObservationModel, Hpos: np.ndarray, n_x: int) -> np.ndarray:
    """Return the rows of ``H`` whose information ``H^T R^{-1} H`` the planner forms.

    ``Hpos`` (the position Jacobians, ``(..., n_z, 2)``) when ``h`` does not depend on the
    heading (then the information is the position block, the rest zero); otherwise the
    full-state rows ``(..., n_z, n_x)``: the position columns and the constant heading column
    :attr:`~og_planner.core.models.observation_model.ObservationModel.heading_jacobian`
    (bearings relative to the heading), so the information has heading and cross terms.
    """
    if obs.heading_index is None or not np.any(obs.heading_jacobian):
        return Hpos
    H = np.zeros(Hpos.shape[:-1] + (n_x,))
    H[..., :2] = Hpos
    H[..., obs.heading_index] = obs.heading_jacobian
    return H


def information_recursion(C2: np.ndarray, A: Optional[np.ndarray],
                          n: int) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Compute the backward (Horner) sum ``V_K = C_K, V_t = C_t + A_t^T V_{t+1} A_t``, ``Q = V_0``.

    Parameters
    ----------
    C2 : ndarray, shape (K + 1, m, m)
        Leading blocks of ``C_t`` (:func:`position_information`; the rest is zero).
    A : ndarray, shape (K, n, n), or None
        ``A_t``; ``None`` for identity dynamics (then ``Q = sum_t C_t``).
    n : int
        State dimension.

    Returns
    -------
    Q : ndarray, shape (n, n)
        Symmetrized ``V_0``.
    V : ndarray, shape (K + 1, n, n), or None
        The partial sums ``V_t`` (the adjoint needs them); ``None`` for identity dynamics.
    """
    m = C2.shape[-1]
    if A is None:
        Q = np.zeros((n, n))
        Q[:m, :m] = C2.sum(axis=0)
        return 0.5 * (Q + Q.T), None
    K = A.shape[0]
    V = np.zeros((K + 1, n, n))
    V[K, :m, :m] = C2[K]
    for t in range(K - 1, -1, -1):
        V[t] = A[t].T @ V[t + 1] @ A[t]
        V[t, :m, :m] += C2[t]
    return 0.5 * (V[0] + V[0].T), V


def _information_sum(
    motion: MotionModel, obs: ObservationModel, X: np.ndarray, U: np.ndarray, weighted: bool
) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    Hpos, R = obs.jacobians(X)
    H = information_rows(obs, Hpos, motion.n_x)
    A = None if getattr(motion, "identity_dynamics", False) else motion.jacobians(X, U)[0]
    return information_recursion(position_information(H, R, weighted), A, motion.n_x)[0]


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
    """Compute the standard Fisher information matrix, paper eq. (SFIM) (typo corrected).

    Returns
    -------
    ndarray, shape (n_x, n_x)
        ``sum_{t=0}^{K} Phi_t^T H_t^T R_t^{-1} H_t Phi_t``; equals
        ``Q / sigma_nu`` when ``R_t = sigma_nu I`` (one noise variance, ``c = 0``, no
        landmark covariances).
    """
    return _information_sum(motion, obs, X, U, weighted=True)


#: The Gramian measure of ``og``/``sfim`` when none is given (the paper's Section V).
DEFAULT_MEASURE = "condition_number"


def check_measure(name: str, field: str = "measure") -> str:
    """``name`` if it is one of :data:`MEASURES`, else a :class:`ProblemError` naming ``field``.

    Parameters
    ----------
    name : str
    field : str, optional
        Field (parameter, request field) the name came from, for the message.

    Returns
    -------
    str
    """
    if name not in MEASURES:
        raise ProblemError.for_field(field, name,
                                     f"unknown Gramian measure; expected one of {MEASURES}")
    return name


def _floored_eig(Q: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2 or Q.shape[0] != Q.shape[1] or not np.all(np.isfinite(Q)):
        raise ProblemError.for_field("Q", Q, "need a finite square matrix")
    lam, V = np.linalg.eigh(0.5 * (Q + Q.T))
    floor = max(EIG_FLOOR_REL * float(abs(lam[-1])), EIG_FLOOR_ABS)
    lam_f = np.maximum(lam, floor)
    return lam, lam_f, V, floor


def _measure(name: str, lam: np.ndarray, lf: np.ndarray) -> float:
    """Compute the measure ``name`` from the eigenvalues ``lam`` and their floored values ``lf``."""
    if name == "det_inv":
        return float(np.prod(1.0 / lf))
    if name == "trace_inv":
        return float(np.sum(1.0 / lf))
    if name == "neg_trace":
        return -float(lam.sum())
    if name == "inv_lambda_min":
        return float(1.0 / lf[0])
    if name == "inv_lambda_max":
        return float(1.0 / lf[-1])
    return float(lf[-1] / lf[0])  # condition_number


def is_singular(Q: np.ndarray) -> bool:
    """Tell whether ``lambda_min(Q)`` is at or below the eigenvalue floor."""
    lam, _, _, floor = _floored_eig(Q)
    return bool(lam[0] <= floor)


def measure_value_and_gradient(Q: np.ndarray, name: str) -> Tuple[float, np.ndarray]:
    """Compute a Gramian measure and its gradient with respect to ``Q``.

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
    check_measure(name)
    lam, lf, V, floor = _floored_eig(Q)
    if name == "neg_trace":
        return _measure(name, lam, lf), -np.eye(Q.shape[0])
    val = _measure(name, lam, lf)
    live = (lam > floor).astype(float)
    g = np.zeros_like(lf)
    if name == "det_inv":
        g = -val / lf * live
    elif name == "trace_inv":
        g = -live / (lf * lf)
    elif name == "inv_lambda_min":
        g[0] = -live[0] / (lf[0] * lf[0])
    elif name == "inv_lambda_max":
        g[-1] = -live[-1] / (lf[-1] * lf[-1])
    else:  # condition_number
        g[-1] += live[-1] / lf[0]
        g[0] += -live[0] * lf[-1] / (lf[0] * lf[0])
    grad = (V * g) @ V.T
    return float(val), grad


def gramian_measure(Q: np.ndarray, name: str) -> float:
    """Scalar measure ``g(Q)`` (Section II-A).

    Parameters
    ----------
    Q : ndarray, shape (n, n)
    name : {"det_inv", "trace_inv", "neg_trace", "inv_lambda_min", "inv_lambda_max",
            "condition_number"}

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
    lam, lf, _, _ = _floored_eig(Q)
    return {name: _measure(name, lam, lf) for name in MEASURES}


def information_vjp(
    Cbar: np.ndarray,
    H: np.ndarray,
    Hess: np.ndarray,
    R: Optional[np.ndarray],
    dR: Optional[np.ndarray],
) -> np.ndarray:
    """Return the gradient w.r.t. positions of ``sum_t <Cbar_t, sum_i w_i h_i h_i^T>``.

    The adjoint of the measurement information ``sum_i w_i h_i h_i^T`` (the summand of
    eqs. OG and SFIM), shared by the objectives and ``lin_aware``.  The rows ``h_i`` are
    the position gradients (``m = 2``) or full-state rows (``m = n_x``, position first)
    whose other columns do not depend on the state (the heading column
    ``ObservationModel.heading_jacobian``): only ``h_i[:2]`` has a Hessian.

    Parameters
    ----------
    Cbar : (T, m, m) symmetric adjoints.
    H : (T, L, m) measurement rows ``h_i``.
    Hess : (T, L, 2, 2) position Hessians of ``h_i``.
    R : (T, L) or None
        Variances; ``w_i = 1/R_i`` (None: ``w_i = 1``).
    dR : (T, L, 2) or None
        ``dR_i/dp`` (None or zero: no state-dependent noise).

    Returns
    -------
    ndarray, shape (T, 2)
    """
    v = H @ Cbar  # (T, L, m): rows h_i^T Cbar = (Cbar h_i)^T
    vw = v if R is None else v / R[..., None]
    out = (Hess @ vw[..., :2, None]).sum(axis=1)[..., 0]  # sum_i Hess_i vw_i
    out *= 2.0
    if dR is not None and R is not None:
        q = np.einsum("tli,tli->tl", H, vw) / R
        out -= np.einsum("tl,tli->ti", q, dR)
    return out
