"""Kalman update and the Riccati covariance recursion along a nominal path.

Paper eq. (riccati) / Problem 3 constraints::

    P^-_t = A_{t-1} P^+_{t-1} A_{t-1}^T + G_{t-1} Sigma_w G_{t-1}^T
    S_t   = H_t P^-_t H_t^T + M_t Sigma_nu M_t^T
    P^+_t = (I - P^-_t H_t^T S_t^{-1} H_t) P^-_t,      P^+_0 = Sigma_x0

with ``A_{t-1}, G_{t-1}`` at ``(x^p_{t-1}, u^p_{t-1})`` and ``H_t, R_t`` at the
*predicted* nominal state ``x^p_t`` for ``t = 1..K`` (no update at ``t = 0``).

:func:`kalman_update` is the measurement update of the planner's reported
covariances (:func:`covariance_evolution`, used by
:func:`og_planner.core.planning.plan_result.evaluate` and
:func:`~og_planner.core.planning.optimizer.plan`).
The EKF of the tracker and of the Monte Carlo (:mod:`og_planner.core.estimation.ekf`) uses
filterpy's Joseph-form update instead, with the same models and linearization points,
so that a noise-free execution reproduces these covariances to round-off (tested).  It
uses the Joseph form ``(I - K H) P (I - K H)^T + K R K^T``, which stays
symmetric positive semi-definite under round-off, computes the gain with a
linear solve (no explicit inverse) and symmetrizes its outputs.

:func:`covariance_evolution` runs the update in information form by default (diagonal
``R``, as every observation model here has)::

    J_t   = H_t^T R_t^{-1} H_t = sum_i h_i h_i^T / R_i            (n x n, O(n^2 m))
    P^+_t = (I + P^-_t J_t)^{-1} P^-_t,      K_t = P^+_t H_t^T R_t^{-1}

(Woodbury; equal to eq. (riccati 4) in exact arithmetic, the same form the objective's
forward pass uses), so a step costs O(n^2 m + n^3) for ``m`` landmarks instead of the
``m x m`` innovation solve of the Joseph form; ``form="joseph"`` keeps
:func:`kalman_update` (the tests check both agree to 1e-12 on the paper scenarios).  The
innovation covariances ``S_t`` (``m x m`` each) are formed only when
:attr:`CovarianceEvolution.S` is read.

The T-LQG cost (Problem 3) is :func:`tlqg_cost`
``sum_{t=1}^{K} [tr P^+_t + u_{t-1}^T W u_{t-1}]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel, rollout_by_steps
from og_planner.core.models.observation_model import ObservationModel

__all__ = [
    "rollout",
    "kalman_update",
    "CovarianceEvolution",
    "covariance_evolution",
    "UPDATE_FORMS",
    "tlqg_cost",
]


def rollout(motion: MotionModel, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Nominal trajectory ``x^p_{t+1} = f(x^p_t, u^p_t, 0)``.

    Parameters
    ----------
    motion : MotionModel
    x0 : ndarray, shape (n_x,)
    U : ndarray, shape (K, n_u)

    Returns
    -------
    ndarray, shape (K + 1, n_x)
    """
    U = np.asarray(U, dtype=float)
    if hasattr(motion, "rollout"):
        return motion.rollout(np.asarray(x0, dtype=float), U)
    return rollout_by_steps(motion, np.asarray(x0, dtype=float), U)


def kalman_update(
    P_prior: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    M: Optional[np.ndarray] = None,
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joseph-form Kalman covariance update.

    Parameters
    ----------
    P_prior : ndarray, shape (n, n)
        Prior covariance ``P^-`` (symmetrized on entry).
    H : ndarray, shape (m, n)
        Measurement Jacobian.
    R : ndarray, shape (m, m) or (m,)
        Measurement-noise covariance (a 1-D array is its diagonal).
    M : ndarray, shape (m, p), optional
        Noise Jacobian; the noise covariance becomes ``M R M^T`` (default ``I``).

    Returns
    -------
    P_post : ndarray, shape (n, n)
        ``(I - K H) P^- (I - K H)^T + K R_eff K^T``, symmetrized.
    S : ndarray, shape (m, m)
        Innovation covariance ``H P^- H^T + R_eff``.
    K : ndarray, shape (n, m)
        Gain ``P^- H^T S^{-1}`` (from ``S K^T = H P^-`` by a linear solve).

    Raises
    ------
    ProblemError
        Inconsistent shapes or a singular innovation covariance.

    Notes
    -----
    Equals paper eq. (riccati 4) ``(I - P H^T S^{-1} H) P`` in exact
    arithmetic; the Joseph form keeps ``P_post`` PSD under round-off.
    """
    P = np.asarray(P_prior, dtype=float)
    H = np.asarray(H, dtype=float)
    R = np.asarray(R, dtype=float)
    if R.ndim == 1:
        R = np.diag(R)
    if M is not None:
        M = np.asarray(M, dtype=float)
        R = M @ R @ M.T
    n = P.shape[0]
    if P.shape != (n, n) or H.ndim != 2 or H.shape[1] != n or R.shape != (H.shape[0], H.shape[0]):
        raise ProblemError(
            f"kalman_update shapes: P_prior {P.shape}, H {H.shape}, R {R.shape} are inconsistent",
            field="H",
            value=H,
        )
    P = 0.5 * (P + P.T)
    if H.shape[0] == 0:
        return P.copy(), np.zeros((0, 0)), np.zeros((n, 0))
    HP = H @ P
    S = HP @ H.T + R
    S = 0.5 * (S + S.T)
    try:
        K = np.linalg.solve(S, HP).T
    except np.linalg.LinAlgError:
        raise ProblemError.for_field("S", S, "innovation covariance is singular") from None
    IKH = np.eye(n) - K @ H
    P_post = IKH @ P @ IKH.T + K @ R @ K.T
    P_post = 0.5 * (P_post + P_post.T)
    return P_post, S, K


@dataclass
class CovarianceEvolution:
    """Riccati covariance evolution along a nominal trajectory.

    Attributes
    ----------
    P_prior : ndarray, shape (K + 1, n, n)
        ``P^-_t``; index 0 holds ``Sigma_x0``.
    P_post : ndarray, shape (K + 1, n, n)
        ``P^+_t``; ``P_post[0] = Sigma_x0``.
    gains : list of ndarray
        Kalman gains ``K_t``, ``t = 1..K`` (``gains[t-1]``, ``n x m``).
    H : list of ndarray
        Measurement Jacobians ``H_t`` at ``x^p_t``, ``t = 1..K``.
    R : list of ndarray
        Diagonals of the measurement-noise covariances ``R_t``, ``t = 1..K``.
    """

    P_prior: np.ndarray
    P_post: np.ndarray
    gains: List[np.ndarray] = field(default_factory=list)
    H: List[np.ndarray] = field(default_factory=list)
    R: List[np.ndarray] = field(default_factory=list)

    @property
    def S(self) -> List[np.ndarray]:
        """Innovation covariances ``S_t = H_t P^-_t H_t^T + R_t``, ``t = 1..K`` (``S[t-1]``).

        Formed on each access (``m x m`` each: ``K m^2`` numbers for ``m`` landmarks).
        """
        out = []
        for t, (H, R) in enumerate(zip(self.H, self.R), start=1):
            S = H @ self.P_prior[t] @ H.T + np.diag(R)
            out.append(0.5 * (S + S.T))
        return out

    @property
    def trace_post(self) -> np.ndarray:
        """``tr P^+_t`` for ``t = 0..K``, shape (K + 1,)."""
        return np.trace(self.P_post, axis1=1, axis2=2)

    @property
    def sum_trace(self) -> float:
        """``sum_{t=1}^{K} tr P^+_t`` (first term of Problem 3)."""
        return float(self.trace_post[1:].sum())


#: Measurement-update forms of :func:`covariance_evolution`.
UPDATE_FORMS = ("information", "joseph")


def covariance_evolution(
    motion: MotionModel,
    obs: ObservationModel,
    X: np.ndarray,
    U: np.ndarray,
    initial_covariance: np.ndarray,
    process_noise: np.ndarray,
    form: str = "information",
) -> CovarianceEvolution:
    """Run paper eq. (riccati) along the nominal path ``(X, U)``.

    Parameters
    ----------
    motion : MotionModel
    obs : ObservationModel
    X : ndarray, shape (K + 1, n_x)
        Nominal states (e.g. from :func:`rollout`).
    U : ndarray, shape (K, n_u)
    initial_covariance : ndarray, shape (n_x, n_x)
        ``Sigma_x0 = P^+_0``.
    process_noise : ndarray, shape (n_w, n_w)
        ``Sigma_w``.
    form : {"information", "joseph"}, optional
        Measurement update: the information form (default, O(n^2 m) per step, see the
        module notes) or :func:`kalman_update`'s Joseph form (an ``m x m`` solve per step).

    Returns
    -------
    CovarianceEvolution

    Raises
    ------
    ObservationSingularityError
        A range/bearing Jacobian is needed on a landmark.
    ProblemError
        An unknown ``form``.
    """
    if form not in UPDATE_FORMS:
        raise ProblemError.for_field("form", form, f"unknown update form; expected one of "
                                     f"{UPDATE_FORMS}")
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    K = U.shape[0]
    n = motion.n_x
    A, _, G = motion.jacobians(X, U)
    Sw = np.asarray(process_noise, dtype=float)
    Hpos, Rdiag = obs.jacobians(X[1:]) if K else (np.zeros((0, obs.n_z, 2)), np.zeros((0, obs.n_z)))
    P_prior = np.empty((K + 1, n, n))
    P_post = np.empty((K + 1, n, n))
    P0 = np.asarray(initial_covariance, dtype=float)
    P_prior[0] = P_post[0] = 0.5 * (P0 + P0.T)
    Qw = G @ Sw @ np.swapaxes(G, 1, 2)
    H_all = np.zeros((K, obs.n_z, n))
    H_all[:, :, :2] = Hpos
    if obs.heading_index is not None:
        H_all[:, :, obs.heading_index] = obs.heading_jacobian  # dh/dtheta (relative bearings)
    HRinv = np.swapaxes(H_all / Rdiag[..., None], 1, 2)  # (K, n, m): H^T R^{-1}
    J = HRinv @ H_all  # (K, n, n): sum_i h_i h_i^T / R_i
    eye = np.eye(n)
    gains: List[np.ndarray] = []
    identity = bool(getattr(motion, "identity_dynamics", False))  # A = I: P^- = P^+ + Q
    if identity and n == 2 and form == "information":
        _information_2(P_prior, P_post, Qw, J)
        return CovarianceEvolution(P_prior, P_post, list(P_post[1:] @ HRinv), list(H_all),
                                   list(Rdiag))
    for t in range(1, K + 1):
        if identity:
            Pm = P_post[t - 1] + Qw[t - 1]
        else:
            At = A[t - 1]
            Pm = At @ P_post[t - 1] @ At.T + Qw[t - 1]
        Pm = 0.5 * (Pm + Pm.T)
        P_prior[t] = Pm
        if form == "joseph":
            P_post[t], _, Kg = kalman_update(Pm, H_all[t - 1], Rdiag[t - 1])
            gains.append(Kg)
        else:
            M = eye + Pm @ J[t - 1]
            Pp = _solve2(M, Pm) if n == 2 else np.linalg.solve(M, Pm)
            P_post[t] = 0.5 * (Pp + Pp.T)
    if form != "joseph":
        gains = list(P_post[1:] @ HRinv)
    return CovarianceEvolution(P_prior, P_post, gains, list(H_all), list(Rdiag))


def _information_2(P_prior: np.ndarray, P_post: np.ndarray, Qw: np.ndarray,
                   J: np.ndarray) -> None:
    """Run the information-form recursion for ``A = I``, ``n = 2`` on Python floats (in place).

    The same arithmetic as the loop of :func:`covariance_evolution` (``P^- = sym(P^+ + Q)``,
    ``P^+ = sym((I + P^- J)^{-1} P^-)``), without numpy's per-call overhead on 2 x 2 arrays
    (the obstacle constraints evaluate it at every line-search point).
    """
    pa, pb, pc = float(P_post[0, 0, 0]), float(P_post[0, 1, 1]), float(P_post[0, 0, 1])
    q = Qw.reshape(-1, 4).tolist()
    jj = J.reshape(-1, 4).tolist()
    out_m, out_p = [], []
    for (q00, q01, q10, q11), (j00, j01, j10, j11) in zip(q, jj):
        ma, mb, mc = pa + q00, pb + q11, pc + 0.5 * (q01 + q10)
        m11 = 1.0 + ma * j00 + mc * j10
        m12 = ma * j01 + mc * j11
        m21 = mc * j00 + mb * j10
        m22 = 1.0 + mc * j01 + mb * j11
        det = m11 * m22 - m12 * m21
        if det == 0.0:  # as np.linalg.solve: the callers report a singular recursion
            raise np.linalg.LinAlgError("Singular matrix")
        idet = 1.0 / det
        t11, t12, t21, t22 = m22 * idet, -m12 * idet, -m21 * idet, m11 * idet
        pa = t11 * ma + t12 * mc
        pb = t21 * mc + t22 * mb
        pc = 0.5 * ((t11 * mc + t12 * mb) + (t21 * ma + t22 * mc))
        out_m.append((ma, mc, mc, mb))
        out_p.append((pa, pc, pc, pb))
    if out_m:
        P_prior[1:] = np.array(out_m).reshape(-1, 2, 2)
        P_post[1:] = np.array(out_p).reshape(-1, 2, 2)


def _solve2(M: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``M^{-1} rhs`` for a 2 x 2 ``M`` in closed form (``I + P J``: eigenvalues >= 1)."""
    a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
    det = a * d - b * c
    if det == 0.0:  # as np.linalg.solve
        raise np.linalg.LinAlgError("Singular matrix")
    idet = 1.0 / det
    return np.array([[d, -b], [-c, a]]) @ rhs * idet


def tlqg_cost(evolution: CovarianceEvolution, U: np.ndarray, W: np.ndarray) -> float:
    """T-LQG objective of Problem 3.

    Parameters
    ----------
    evolution : CovarianceEvolution
    U : ndarray, shape (K, n_u)
    W : ndarray, shape (n_u, n_u)

    Returns
    -------
    float
        ``sum_{t=1}^{K} [tr P^+_t + u_{t-1}^T W u_{t-1}]``.
    """
    U = np.asarray(U, dtype=float)
    W = np.asarray(W, dtype=float)
    return evolution.sum_trace + float(np.einsum("ti,ij,tj->", U, W, U))
