"""The LQR feedback every plan assumes: finite-horizon gains along a nominal path.

T-LQG (paper Section V, ref. [rafieisakhaei2016belief]) executes a nominal path with the
feedback law ``u_t = u^p_t - L_t (x_hat_t - x^p_t)`` (the controller is
:class:`og_planner.core.execution.lqg.LQGTracker`); the ``lin_aware`` objective predicts the
closed-loop spread of the true state under the same gains. ``L_t`` comes from the
finite-horizon backward Riccati recursion of the linearized system (eq. linearized system)::

    V_K = W_x^final
    L_t = (W_u + B_t^T V_{t+1} B_t)^{-1} B_t^T V_{t+1} A_t
    V_t = W_x + L_t^T W_u L_t + (A_t - B_t L_t)^T V_{t+1} (A_t - B_t L_t)

(the Joseph-like form keeps ``V_t`` symmetric PSD).  For time-invariant ``(A, B)`` and a
long horizon ``L_0`` tends to the gain of :func:`scipy.linalg.solve_discrete_are`.
:class:`LQRRecursion` keeps the recursion for its exact adjoint (the ``lin_aware``
objective's gradient through the gains); :func:`resolve_weight` turns a weight parameter
into a matrix.
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from og_planner.core.models.checks import finite_vector
from og_planner.core.models.errors import ProblemError

__all__ = ["DEFAULT_LQR_STATE_WEIGHT", "DEFAULT_LQR_CONTROL_WEIGHT", "lqr_gains", "LQRRecursion",
           "resolve_weight"]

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
    return _lqr_recursion(A_list, B_list, Wx, Wu, Wx_final, _sym_solve)[0]


def _sym_solve(S: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    return scipy.linalg.solve(S, rhs, assume_a="sym")


def _lqr_recursion(A_list, B_list, Wx, Wu, Wx_final, solve):
    """``(gains, V, S)``: the gains, ``V_{t+1}`` and ``sym(W_u + B_t^T V_{t+1} B_t)`` per ``t``."""
    if len(A_list) != len(B_list):
        raise ProblemError.for_field("B_list", len(B_list),
                                     f"need as many B_t as A_t ({len(A_list)})")
    Wx = np.asarray(Wx, dtype=float)
    Wu = np.asarray(Wu, dtype=float)
    V = np.array(Wx if Wx_final is None else Wx_final, dtype=float)
    K = len(A_list)
    gains: List[np.ndarray] = [np.empty(0)] * K
    V_next: List[np.ndarray] = [np.empty(0)] * K
    S_all: List[np.ndarray] = [np.empty(0)] * K
    for t in range(K - 1, -1, -1):
        A = np.asarray(A_list[t], dtype=float)
        B = np.asarray(B_list[t], dtype=float)
        BtV = B.T @ V
        lhs = Wu + BtV @ B
        S = 0.5 * (lhs + lhs.T)
        try:
            L = solve(S, BtV @ A)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ProblemError.for_field(
                "Wu", Wu, f"W_u + B^T V B singular at t = {t} ({exc}); use a positive definite W_u"
            ) from None
        gains[t], V_next[t], S_all[t] = L, V, S
        Acl = A - B @ L
        V = Wx + L.T @ Wu @ L + Acl.T @ V @ Acl
        V = 0.5 * (V + V.T)
    return gains, V_next, S_all


class LQRRecursion:
    """The Riccati recursion of :func:`lqr_gains`, kept for its adjoint :meth:`vjp`.

    The planner's ``lin_aware`` objective differentiates the tracker's gains along the plan
    (their ``A_t, B_t`` depend on it for the unicycle).  The gains equal :func:`lqr_gains`'s
    to round-off (``numpy.linalg.solve`` instead of scipy's symmetric solver: a tenth of
    the call overhead).

    Parameters
    ----------
    A_list, B_list, Wx, Wu, Wx_final
        As for :func:`lqr_gains`.

    Attributes
    ----------
    gains : ndarray, shape (K, n_u, n_x)

    Raises
    ------
    ProblemError
        As :func:`lqr_gains`.
    """

    def __init__(self, A_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray],
                 Wx: np.ndarray, Wu: np.ndarray, Wx_final: Optional[np.ndarray] = None) -> None:
        gains, self._V_next, self._S = _lqr_recursion(A_list, B_list, Wx, Wu, Wx_final,
                                                      np.linalg.solve)
        self.gains = np.array(gains)
        self._A, self._B = A_list, B_list

    def vjp(self, Lbar: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Gradient of ``sum_t <Lbar_t, L_t>`` in ``A_t, B_t`` (reverse mode).

        The recursion runs backward in ``t``, its adjoint forward from ``Vbar_0 = 0``
        (``V_K`` is constant).  With ``S = W_u + B^T V' B``, ``N = B^T V' A``,
        ``L = S^{-1} N``, ``A_cl = A - B L``, ``V' = V_{t+1}``::

            Nbar   = S^{-1} Lbar_t,   Sbar = -sym(Nbar L^T)
            Abar   = 2 V' A_cl Vbar_t + V' B Nbar
            Bbar   = -2 V' A_cl Vbar_t L^T + V' A Nbar^T + 2 V' B Sbar
            Vbar_{t+1} = sym(A_cl Vbar_t A_cl^T + B Nbar A^T + B Sbar B^T)

        ``V_t = W_x + L^T W_u L + A_cl^T V' A_cl`` reaches ``V_t`` through ``L_t`` with the
        derivative ``2 (S L - N) = 0`` (``L_t`` minimizes it: the envelope theorem), so
        ``Vbar_t`` adds nothing to ``Lbar_t`` and only the ``Vbar`` recursion is sequential
        (two n_x x n_x products a step); the rest is batched over ``t``.  Exact up to the
        round-off of ``S L = N``.  O(K n^3).

        Parameters
        ----------
        Lbar : ndarray, shape (K, n_u, n_x)
            Adjoints of the gains.

        Returns
        -------
        Abar : ndarray, shape (K, n_x, n_x)
        Bbar : ndarray, shape (K, n_x, n_u)
        """
        A = np.asarray(self._A, dtype=float)
        B = np.asarray(self._B, dtype=float)
        L, Vn, S = self.gains, np.array(self._V_next), np.array(self._S)
        Lt, Bt, At = (np.swapaxes(M, 1, 2) for M in (L, B, A))
        Acl = A - B @ L
        Nb = np.linalg.solve(S, Lbar)
        Sb = -Nb @ Lt
        Sb = 0.5 * (Sb + np.swapaxes(Sb, 1, 2))
        VB = Vn @ B
        C = B @ Nb @ At + B @ Sb @ Bt
        C = 0.5 * (C + np.swapaxes(C, 1, 2))
        K, n_x = A.shape[:2]
        Vb = np.zeros((K, n_x, n_x))  # Vbar_t, the adjoint of V_t (V_0 is not used)
        for t in range(K - 1):
            Vn_b = Acl[t] @ Vb[t] @ Acl[t].T + C[t]
            Vb[t + 1] = 0.5 * (Vn_b + Vn_b.T)
        Aclb = 2.0 * Vn @ Acl @ Vb
        return Aclb + VB @ Nb, -Aclb @ Lt + Vn @ A @ np.swapaxes(Nb, 1, 2) + 2.0 * VB @ Sb

    def jvp(self, Adot: np.ndarray, Bdot: np.ndarray) -> np.ndarray:
        """Tangents of the gains for tangents of ``A_t, B_t`` (forward mode, many at once).

        The recursion runs backward from ``Vdot_K = 0``; with ``S, N, L, A_cl, V'`` as in
        :meth:`vjp`::

            Sdot   = sym2(Bdot^T V' B) + B^T Vdot' B
            Ndot   = Bdot^T V' A + B^T Vdot' A + B^T V' Adot
            Ldot_t = S^{-1} (Ndot - Sdot L)
            Vdot_t = A_cl^T Vdot' A_cl + sym2((Adot - Bdot L)^T V' A_cl)

        (``sym2(X) = X + X^T``; ``V_t`` reaches ``L_t`` with derivative zero, the envelope
        theorem of :meth:`vjp`).  The transpose of :meth:`vjp` (tested by the dot product).

        Parameters
        ----------
        Adot : ndarray, shape (K, N, n_x, n_x)
            ``N`` tangents of each ``A_t``.
        Bdot : ndarray, shape (K, N, n_x, n_u)

        Returns
        -------
        ndarray, shape (K, N, n_u, n_x)
            The tangents of ``L_t``.
        """
        A = np.asarray(self._A, dtype=float)
        B = np.asarray(self._B, dtype=float)
        L, Vn = self.gains, np.array(self._V_next)
        Sinv = np.linalg.inv(np.array(self._S))
        K = A.shape[0]
        Ld = np.empty(Adot.shape[:2] + L.shape[1:])
        Vd = np.zeros(Adot.shape[1:])
        for t in range(K - 1, -1, -1):
            At, Bt, Lt, V = A[t], B[t], L[t], Vn[t]
            Ad, Bd = Adot[t], Bdot[t]
            BdV = np.swapaxes(Bd, -1, -2) @ V  # (N, n_u, n_x)
            BtVd = Bt.T @ Vd  # (N, n_u, n_x)
            X = BdV @ Bt
            Sd = X + np.swapaxes(X, -1, -2) + BtVd @ Bt
            Nd = BdV @ At + BtVd @ At + (Bt.T @ V) @ Ad
            Ld[t] = Sinv[t] @ (Nd - Sd @ Lt)
            Acl = At - Bt @ Lt
            Y = np.swapaxes(Ad - Bd @ Lt, -1, -2) @ V @ Acl
            Vd = Acl.T @ Vd @ Acl + Y + np.swapaxes(Y, -1, -2)
        return Ld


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
