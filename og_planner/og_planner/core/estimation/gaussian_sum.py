"""The Gaussian-sum filter (``filter="gsf"``): a bank of EKF components per run, batched.

The belief of each of N runs is a mixture ``sum_c w_c N(m_c, P_c)`` of at most
``max_components`` components (:class:`~og_planner.core.estimation.filters.FilterSpec`;
arrays ``weights`` (N, C), ``means`` (N, C, n), ``covariances`` (N, C, n, n); a slot of
weight 0 is free). One step (Alspach & Sorenson 1972; Anderson & Moore 1979, ch. 8.4)::

    predict  m_c, P_c <- the EKF predict of each component          (ekf.BeliefBatch.predict)
    split    a component whose measurement is too nonlinear over its spread splits in three
    update   m_c, P_c <- the EKF update of each component  (Joseph form, as filters.iekf_update)
             log w_c  <- log w_c + log N(nu_c; 0, S_c),   nu_c = z - h(m_c),
                         S_c = H_c P_c H_c^T + R_c, then normalized (log-sum-exp)
    reduce   prune components lighter than prune_weight, merge pairs of small Runnalls cost

The published estimate and covariance (:attr:`GaussianSumBatch.x`, :attr:`~GaussianSumBatch.P`)
are the mixture's moments ``x = sum w_c m_c``, ``P = sum w_c (P_c + (m_c - x)(m_c - x)^T)``.
The run's innovation statistics (its NIS and the gate, :func:`~.ekf.judge_innovations`) are
those of the mixture's predicted measurement: ``nu = sum w_c nu_c``,
``S = sum w_c (S_c + (nu_c - nu)(nu_c - nu)^T)``. With one component (no split) every step is
the EKF's, number for number (:class:`~og_planner.core.estimation.ekf.BeliefBatch`).

Splitting (in the manner of Faubel, McDonough & Klakow 2009, the split and merge unscented
Gaussian mixture filter: split where the nonlinearity is, along the direction where it is):
for each measured component, with ``L = V Lambda^{1/2}`` from the eigen-decomposition of its
position covariance (``a = (1, 0)`` is the principal axis) and the four whitened directions
``a_k`` at 0, 45, 90 and 135 degrees, the 3-point Gauss-Hermite second difference of each
measured row ``j``, ``delta_kj = h_j(m + sqrt3 L a_k) + h_j(m - sqrt3 L a_k) - 2 h_j(m)``
(angles wrapped), gives the variance of the row's linearization error along ``a_k``,
``Omega_kj = delta_kj^2 / 18`` (the SLR residual of eq. LA-4b for a quadratic in one
direction). The component splits when ``max_kj Omega_kj / R_jj > split_threshold`` - where
the range likelihood folds over the spread (a spread across the landmark line, or around a
landmark) - along the direction ``v = P_{:,pos} L^{-T} a_k`` of the largest ratio, into the
three components of :data:`SPLIT_WEIGHTS`, :data:`SPLIT_MEANS`, :data:`SPLIT_STD`::

    w_i = w SPLIT_WEIGHTS_i,  m_i = m + SPLIT_MEANS_i v,  P_i = P - (1 - SPLIT_STD^2) v v^T

which keeps the mixture's mean and covariance exactly. The split of ``N(0, 1)`` is the
moment-preserving three-component mixture of standard deviation 0.5 nearest to ``N(0, 1)`` in
the L2 distance (a split library in the sense of Huber, Bailey, Durrant-Whyte & Hanebeck 2008;
the test re-derives it). Components split, most nonlinear first, while a run has two free
slots; a full run updates its components unsplit.

Reduction: components with ``w_c < prune_weight`` are dropped (the weights renormalized; the
heaviest always stays), then, among the pairs whose means lie within a Mahalanobis distance
:data:`MERGE_DISTANCE` of each other (under ``P_i + P_j``: they overlap, one mode), the pair of
smallest Runnalls (2007) cost
``B_ij = 1/2 [(w_i + w_j) log det P_ij - w_i log det P_i - w_j log det P_j]`` (``P_ij`` the
moment-matched covariance of the pair) merges into its moment-matched Gaussian, repeatedly
(at most ``max_components - 1`` merges per step). The distance gate keeps a light component
between two mirror modes from merging into one of them (a tie the cost alone would break
one-sidedly); such a component is pruned when its weight has decayed.

Ambiguity (:func:`ambiguous_modes`): components whose means lie within a Mahalanobis distance
:data:`MODE_DISTANCE` of each other (under ``P_i + P_j``, linked transitively) form one mode;
the belief is ambiguous when the second-heaviest mode weighs at least :data:`AMBIGUITY_WEIGHT`.

Cost (the batched Monte Carlo steps thousands of runs): every step is a few array operations
over all the runs' components at once, with no loop over runs or components. The inverses,
determinants and quadratic forms of the small ``n x n`` / ``d x d`` blocks are closed-form
for ``n, d <= 3`` (:func:`_spd_inverse`; LAPACK otherwise), gathers use ``np.take``, ``h``,
``H`` and ``R`` at a component's mean are evaluated once per step (a split's centre keeps
its mean), the pair distances and merge costs of a run are computed once per step and only
the merged component's pairs are recomputed after a merge (the same pairs the mode grouping
then uses), and runs with fewer than two free slots skip the split test. The arithmetic is
the module's, to round-off (``test_gaussian_sum_reference.py`` checks it against a
per-component loop).

No rclpy import here (numpy only).
"""

from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

from og_planner.core.estimation.ekf import (
    APPLIED,
    BatchOutcome,
    BeliefBatch,
    MomentBelief,
    judge_innovations,
)
from og_planner.core.estimation.filters import check_filter
from og_planner.core.models.checks import positive_definite
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel

__all__ = ["AMBIGUITY_WEIGHT", "MERGE_DISTANCE", "MODE_DISTANCE", "SPLIT_MEANS", "SPLIT_STD",
           "SPLIT_WEIGHTS", "GaussianSumBatch", "ambiguous_modes", "mixture_moments",
           "mode_weights"]

#: The second-heaviest mode's weight from which a belief is ambiguous.
AMBIGUITY_WEIGHT = 0.05
#: Mahalanobis distance (under ``P_i + P_j``) within which two components are one mode.
MODE_DISTANCE = 3.0
#: Mahalanobis distance (under ``P_i + P_j``) within which two components may merge.
MERGE_DISTANCE = 1.0
#: Standard deviation of the three components of the split of ``N(0, 1)``.
SPLIT_STD = 0.5
#: Weights of the split of ``N(0, 1)`` (sides, centre, sides; L2-nearest at SPLIT_STD).
SPLIT_WEIGHTS = np.array([0.252329234595411, 0.495341530809178, 0.252329234595411])
#: Means of the split of ``N(0, 1)``: ``+-sqrt((1 - SPLIT_STD^2) / (2 w_side))``.
SPLIT_MEANS = np.sqrt((1.0 - SPLIT_STD ** 2) / (2.0 * SPLIT_WEIGHTS[0])) * np.array(
    [-1.0, 0.0, 1.0])
#: Whitened directions (unit, in the eigen-basis of the position covariance) checked for a split.
_DIRECTIONS = np.array([[1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)], [0.0, 1.0],
                        [-np.sqrt(0.5), np.sqrt(0.5)]])


def _sym(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def mixture_moments(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of N mixtures (weights summing to 1; free slots of weight 0).

    Parameters
    ----------
    weights : ndarray, shape (N, C)
    means : ndarray, shape (N, C, n)
    covariances : ndarray, shape (N, C, n, n)

    Returns
    -------
    x : ndarray, shape (N, n)
        ``sum_c w_c m_c``.
    P : ndarray, shape (N, n, n)
        ``sum_c w_c (P_c + (m_c - x)(m_c - x)^T)``, symmetrized.
    """
    w = np.asarray(weights, dtype=float)
    act = w > 0
    x = np.einsum("nc,nci->ni", w, np.where(act[..., None], means, 0.0))
    D = np.where(act[..., None], means - x[:, None, :], 0.0)
    C = np.where(act[..., None, None], covariances, 0.0)
    P = np.einsum("nc,ncij->nij", w, C + D[..., :, None] * D[..., None, :])
    return x, _sym(P)


def _active_pairs(weights: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(run, i, j)`` of every pair ``i < j`` of components with weight > 0."""
    C = weights.shape[1]
    iu, ju = np.triu_indices(C, 1)
    act = weights > 0
    r, k = np.nonzero(act[:, iu] & act[:, ju])
    return r, iu[k], ju[k]


def _take(A: np.ndarray, r: np.ndarray, c: Optional[np.ndarray] = None) -> np.ndarray:
    """``A[r, c]`` (``A[r]`` without ``c``) by ``np.take`` over the flattened leading axes.

    The same values as fancy indexing, several times faster on the small trailing blocks
    (n, n) of the components.
    """
    if c is None:
        return np.take(A, r, axis=0)
    N, C = A.shape[:2]
    return np.take(A.reshape((N * C,) + A.shape[2:]), r * C + c, axis=0)


def _det(S: np.ndarray) -> np.ndarray:
    """Return the determinants of a stack of ``n x n`` matrices, ``n <= 3`` (closed form)."""
    n = S.shape[-1]
    if n == 1:
        return S[..., 0, 0].copy()
    if n == 2:
        return S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    return (S[..., 0, 0] * (S[..., 1, 1] * S[..., 2, 2] - S[..., 1, 2] * S[..., 2, 1])
            - S[..., 0, 1] * (S[..., 1, 0] * S[..., 2, 2] - S[..., 1, 2] * S[..., 2, 0])
            + S[..., 0, 2] * (S[..., 1, 0] * S[..., 2, 1] - S[..., 1, 1] * S[..., 2, 0]))


def _logdet(P: np.ndarray) -> np.ndarray:
    """``log det P`` of a stack (``inf`` where ``det P <= 0``); closed form for ``n <= 3``."""
    if P.shape[-1] <= 3:
        det = _det(P)
        pos = det > 0
        return np.where(pos, np.log(np.where(pos, det, 1.0)), np.inf)
    sign, ld = np.linalg.slogdet(P)
    return np.where(sign > 0, ld, np.inf)


def _spd_inverse(S: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverses and log-determinants of a stack of symmetric matrices, where positive definite.

    For ``n <= 3`` in closed form (the adjugate over the determinant; positive definiteness
    by Sylvester's criterion on the leading minors), else a Cholesky test,
    ``np.linalg.inv`` and ``np.linalg.slogdet``.

    Parameters
    ----------
    S : ndarray, shape (k, n, n)

    Returns
    -------
    inverse : ndarray, shape (k, n, n)
        Meaningless where ``pd`` is False.
    logdet : ndarray, shape (k,)
        NaN where ``pd`` is False.
    pd : ndarray of bool, shape (k,)
    """
    k, n = S.shape[0], S.shape[-1]
    adj = np.empty_like(S)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if n == 1:
            det = S[:, 0, 0].copy()
            pd = det > 0
            adj[:, 0, 0] = 1.0
        elif n == 2:
            a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
            det = a * d - b * c
            pd = (a > 0) & (det > 0)
            adj[:, 0, 0], adj[:, 0, 1], adj[:, 1, 0], adj[:, 1, 1] = d, -b, -c, a
        elif n == 3:
            s = [[S[:, i, j] for j in range(3)] for i in range(3)]
            for i in range(3):
                i1, i2 = (i + 1) % 3, (i + 2) % 3
                for j in range(3):
                    j1, j2 = (j + 1) % 3, (j + 2) % 3
                    adj[:, j, i] = s[i1][j1] * s[i2][j2] - s[i1][j2] * s[i2][j1]  # cofactor
            det = s[0][0] * adj[:, 0, 0] + s[0][1] * adj[:, 1, 0] + s[0][2] * adj[:, 2, 0]
            pd = (s[0][0] > 0) & (adj[:, 2, 2] > 0) & (det > 0)
        else:
            pd = positive_definite(S) if k else np.zeros(0, dtype=bool)
            Ss = np.where(pd[:, None, None], S, np.eye(n))
            _, ld = np.linalg.slogdet(Ss)
            return np.linalg.inv(Ss), np.where(pd, ld, np.nan), pd
        inverse = adj / np.where(pd, det, 1.0)[:, None, None]
        logdet = np.where(pd, np.log(np.where(pd, det, 1.0)), np.nan)
    return inverse, logdet, pd


def _quadratic(S: np.ndarray, D: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``D^T S^{-1} D`` of a stack (NaN where ``S`` is not positive definite) and ``pd``.

    ``S`` (k, n, n), ``D`` (k, n) (:func:`_spd_inverse`).
    """
    if S.shape[-1] == 2:  # the common case, without forming the inverse
        a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
        det = a * d - b * c
        pd = (a > 0) & (det > 0)
        x, y = D[:, 0], D[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = (d * x * x - (b + c) * x * y + a * y * y) / det
    else:
        inverse, _, pd = _spd_inverse(S)
        q = np.sum((inverse @ D[..., None])[..., 0] * D, axis=-1)
    return np.where(pd, q, np.nan), pd


def _pair_distance2(means: np.ndarray, covariances: np.ndarray, r: np.ndarray, i: np.ndarray,
                    j: np.ndarray) -> np.ndarray:
    """``(m_i - m_j)^T (P_i + P_j)^{-1} (m_i - m_j)`` of the pairs (NaN where not PD)."""
    D = _take(means, r, i) - _take(means, r, j)
    S = _take(covariances, r, i) + _take(covariances, r, j)
    return _quadratic(S, D)[0]


def _distance_matrix(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     runs: np.ndarray) -> np.ndarray:
    """:func:`_pair_distance2` of the active pairs ``i < j`` of ``runs``, (R, C, C), NaN else."""
    C = weights.shape[1]
    D2 = np.full((runs.size, C, C), np.nan)
    pr, pi, pj = _active_pairs(weights[runs])
    if pr.size:
        D2[pr, pi, pj] = _pair_distance2(means, covariances, runs[pr], pi, pj)
    return D2


def _modes(weights: np.ndarray, D2: np.ndarray, distance: float) -> np.ndarray:
    """Mode weights (R, C), unsorted, from the pair distances ``D2`` (R, C, C).

    Components are linked when ``D2 <= distance^2`` (the upper triangle of ``D2``; NaN: not
    linked); a mode is a connected set, labelled by its smallest component index (label
    propagation to the fixed point); column ``k`` is the weight of the mode labelled ``k``.
    """
    R, C = weights.shape
    near = D2 <= float(distance) ** 2
    link = near | np.swapaxes(near, 1, 2)
    label = np.broadcast_to(np.arange(C), (R, C))
    for _ in range(C):
        new = label
        for j in range(C):
            new = np.minimum(new, np.where(link[:, :, j], label[:, j:j + 1], C))
        if np.array_equal(new, label):
            break
        label = new
    flat = (np.arange(R)[:, None] * C + label).ravel()
    return np.bincount(flat, weights=weights.ravel(), minlength=R * C).reshape(R, C)


def mode_weights(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                 distance: float = MODE_DISTANCE) -> np.ndarray:
    """Weights of the modes of N mixtures, heaviest first, shape (N, C) (module docstring).

    Components ``i, j`` are linked when ``(m_i - m_j)^T (P_i + P_j)^{-1} (m_i - m_j) <=
    distance^2``; a mode is a connected set of linked components (its weight their sum).
    """
    w = np.asarray(weights, dtype=float)
    out = np.zeros(w.shape)
    out[:, 0] = w.sum(axis=1)
    runs = np.flatnonzero((w > 0).sum(axis=1) >= 2)
    if runs.size:
        mw = _modes(w[runs], _distance_matrix(w, means, covariances, runs), distance)
        out[runs] = -np.sort(-mw, axis=1)
    return out


def ambiguous_modes(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                    distance: float = MODE_DISTANCE, weight: float = AMBIGUITY_WEIGHT
                    ) -> np.ndarray:
    """Per mixture: does its second-heaviest mode weigh ``>= weight``? shape (N,)."""
    return mode_weights(weights, means, covariances, distance)[:, 1] >= float(weight)


def _transpose(A: np.ndarray) -> np.ndarray:
    """``A^T`` of a stack, contiguous (a strided operand makes ``@`` several times slower)."""
    return np.ascontiguousarray(np.swapaxes(A, -1, -2))


def _slot_sum(A: np.ndarray) -> np.ndarray:
    """``A.sum(axis=1)`` of (N, C, ...) by slot, in the same order (faster for small C)."""
    out = A[:, 0].copy()
    for c in range(1, A.shape[1]):
        out += A[:, c]
    return out


def _joseph(P: np.ndarray, K: np.ndarray, H: np.ndarray, Rd: np.ndarray) -> np.ndarray:
    """``(I - K H) P (I - K H)^T + K diag(Rd) K^T``, symmetrized (the EKF's Joseph form).

    ``P`` (k, n, n), ``K`` (k, n, d), ``H`` (k, d, n), ``Rd`` (k, d); for ``n = 2`` entry by
    entry (the products of ``@`` on 2 x 2 blocks, without its per-matrix overhead).
    """
    if P.shape[-1] != 2:
        I_KH = np.eye(P.shape[-1]) - K @ H
        return _sym(I_KH @ P @ _transpose(I_KH) + (K * Rd[:, None, :]) @ _transpose(K))
    d = K.shape[-1]
    KH = [[sum(K[:, i, q] * H[:, q, j] for q in range(d)) for j in range(2)] for i in range(2)]
    a00, a01, a10, a11 = 1.0 - KH[0][0], -KH[0][1], -KH[1][0], 1.0 - KH[1][1]
    p00, p01, p10, p11 = P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1]
    b00, b01 = a00 * p00 + a01 * p10, a00 * p01 + a01 * p11  # (I - K H) P
    b10, b11 = a10 * p00 + a11 * p10, a10 * p01 + a11 * p11
    KR = [[K[:, i, q] * Rd[:, q] for q in range(d)] for i in range(2)]
    krk = [[sum(KR[i][q] * K[:, j, q] for q in range(d)) for j in range(2)] for i in range(2)]
    out = np.empty_like(P)
    out[:, 0, 0] = b00 * a00 + b01 * a01 + krk[0][0]
    out[:, 1, 1] = b10 * a10 + b11 * a11 + krk[1][1]
    out[:, 0, 1] = out[:, 1, 0] = 0.5 * ((b00 * a10 + b01 * a11 + krk[0][1])
                                         + (b10 * a00 + b11 * a01 + krk[1][0]))
    return out


def _merge_pair(wi, mi, Pi, wj, mj, Pj):
    w = wi + wj
    a, b = (wi / w)[..., None], (wj / w)[..., None]
    m = a * mi + b * mj
    di, dj = mi - m, mj - m
    P = (a[..., None] * (Pi + di[..., :, None] * di[..., None, :])
         + b[..., None] * (Pj + dj[..., :, None] * dj[..., None, :]))
    return w, m, _sym(P)


def _merge_cost(W: np.ndarray, Mn: np.ndarray, Pc: np.ndarray, r: np.ndarray, i: np.ndarray,
                j: np.ndarray, ld_i: np.ndarray, ld_j: np.ndarray) -> np.ndarray:
    """Runnalls' cost of merging the pairs (``ld``: the components' log-determinants)."""
    wi, wj = _take(W, r, i), _take(W, r, j)
    _, _, Pij = _merge_pair(wi, _take(Mn, r, i), _take(Pc, r, i), wj, _take(Mn, r, j),
                            _take(Pc, r, j))
    cost = 0.5 * ((wi + wj) * _logdet(Pij) - wi * ld_i - wj * ld_j)
    return np.where(np.isfinite(cost), cost, np.inf)


class GaussianSumBatch(MomentBelief):
    """The Gaussian-sum filter of N runs at once (module docstring).

    The same protocol as :class:`~og_planner.core.estimation.ekf.BeliefBatch` (``x``, ``P``,
    ``x_prior``, ``P_prior``, ``step``, ``runs``, ``finite``, :meth:`predict`,
    :meth:`update`, :meth:`nees`), ``x`` and ``P`` the mixture's moments.

    Parameters
    ----------
    motion, observation, mean, covariance, process_noise, gate_probability, runs
        As for :class:`~og_planner.core.estimation.ekf.BeliefBatch` (the prior is one
        component of weight 1).
    filter : "gsf" or FilterSpec
        With the mixture's parameters (:func:`~og_planner.core.estimation.filters.check_filter`).
    iekf_max_iterations, iekf_tolerance : optional
        Must be None (the components' update is the EKF's).
    weights : array_like, shape (C0,) or (N, C0), optional
        A mixture prior: then ``mean`` is (C0, n) or (N, C0, n) and ``covariance``
        (C0, n, n) or (N, C0, n, n) (``C0 <= max_components``).

    Attributes
    ----------
    weights, means, covariances : ndarray
        The components, (N, C), (N, C, n), (N, C, n, n) with ``C = max_components``.
    x, P, x_prior, P_prior : ndarray
        The mixture's moments now and after the last predict.
    step : int
    """

    def __init__(self, motion: MotionModel, observation: ObservationModel, mean: Any,
                 covariance: Any, process_noise: Any, gate_probability: Optional[float] = None,
                 filter: Any = "gsf", iekf_max_iterations: Optional[int] = None,
                 iekf_tolerance: Optional[float] = None, runs: Optional[int] = None,
                 weights: Any = None) -> None:
        spec = check_filter(filter, iekf_max_iterations, iekf_tolerance)
        if spec.name != "gsf":
            raise ProblemError.for_field("filter", spec.name, "a GaussianSumBatch needs 'gsf'")
        self.filter_spec = spec
        self.motion, self.observation = motion, observation
        C = spec.max_components
        if weights is None:
            prior = BeliefBatch(motion, observation, mean, covariance, process_noise,
                                gate_probability, runs=runs)
            w0, m0, P0 = np.ones((prior.runs, 1)), prior.x[:, None], prior.P[:, None]
        else:
            w0, m0, P0, prior = self._mixture_prior(weights, mean, covariance, process_noise,
                                                    gate_probability, runs)
        N, C0 = w0.shape
        if C0 > C:
            raise ProblemError.for_field("weights", C0, f"more than max_components = {C}")
        self.process_noise, self.gate_probability = prior.process_noise, prior.gate_probability
        self.weights = np.zeros((N, C))
        self.means = np.repeat(m0[:, :1], C, axis=1)
        self.covariances = np.repeat(P0[:, :1], C, axis=1)
        self.weights[:, :C0], self.means[:, :C0], self.covariances[:, :C0] = w0, m0, P0
        self.step = 0
        self._moments()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def _mixture_prior(self, weights, mean, covariance, process_noise, gate_probability, runs):
        w = np.asarray(weights, dtype=float)
        m = np.asarray(mean, dtype=float)
        P = np.asarray(covariance, dtype=float)
        N = int(runs) if runs is not None else (w.shape[0] if w.ndim == 2 else 1)
        C0, n = w.shape[-1], self.motion.n_x
        w = np.broadcast_to(w, (N, C0)).copy()
        if not (np.all(np.isfinite(w)) and np.all(w > 0)):
            raise ProblemError.for_field("weights", w.tolist(), "must be finite and > 0")
        try:
            m = np.broadcast_to(m, (N, C0, n)).copy()
            P = np.broadcast_to(P, (N, C0, n, n)).copy()
        except ValueError:
            raise ProblemError.for_field("mean", m.shape, f"need ({C0}, {n}) means and "
                                         f"({C0}, {n}, {n}) covariances") from None
        for c in range(C0):  # validates each component as a prior (naming mean, covariance)
            prior = BeliefBatch(self.motion, self.observation, m[:, c], P[:, c], process_noise,
                                gate_probability, runs=N)
        return w / w.sum(axis=1, keepdims=True), m, _sym(P), prior

    # -- state ---------------------------------------------------------------------------------
    def components(self, run: int = 0) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return run ``run``'s components, heaviest first, the free slots left out.

        ``(weights (c,), means (c, n), covariances (c, n, n))``: the diagnostics and the
        tracker's message.
        """
        w = self.weights[run]
        k = np.flatnonzero(w > 0)
        k = k[np.argsort(-w[k], kind="stable")]
        return w[k].copy(), self.means[run, k].copy(), self.covariances[run, k].copy()

    @property
    def component_counts(self) -> np.ndarray:
        """Components per run, shape ``(N,)``."""
        return (self.weights > 0).sum(axis=1)

    @property
    def ambiguous(self) -> np.ndarray:
        """Per run: a second mode carries weight (:func:`ambiguous_modes`), shape ``(N,)``."""
        return ambiguous_modes(self.weights, self.means, self.covariances)

    def _moments(self) -> None:
        self.x, self.P = mixture_moments(self.weights, self.means, self.covariances)

    # -- steps ---------------------------------------------------------------------------------
    def predict(self, U: np.ndarray) -> None:
        """Predict every component as the EKF does (:meth:`BeliefBatch.predict`'s arithmetic).

        Parameters
        ----------
        U : ndarray, shape (N, n_u)
        """
        r, c = np.nonzero(self.weights > 0)
        mot = self.motion
        m, Pc = _take(self.means, r, c), _take(self.covariances, r, c)
        u = _take(np.asarray(U, dtype=float), r)
        if mot.identity_dynamics:
            P = Pc + self.process_noise
        else:
            A, _, G = mot.jacobians(m, u)
            Q = G @ self.process_noise @ np.swapaxes(G, -1, -2)
            P = A @ Pc @ np.swapaxes(A, -1, -2) + Q
        self.means[r, c] = np.asarray(mot.f(m, u), dtype=float)
        self.covariances[r, c] = _sym(P)
        self._moments()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.step += 1

    def _split(self, rows: np.ndarray, r: np.ndarray, c: np.ndarray, h0: np.ndarray,
               Rd: np.ndarray) -> Tuple[np.ndarray, Tuple[np.ndarray, ...], np.ndarray,
                                         np.ndarray]:
        """Split the too-nonlinear components of the measured runs (module docstring).

        ``r, c`` are the measured runs' components, ``h0``, ``Rd`` their ``h`` and ``R``
        diagonal on ``rows``. Only the runs with two free slots are looked at (the others
        cannot split). Returns the runs split, their weights, means and covariances before
        the split (to undo it), and the ``(run, slot)`` of the new components.
        """
        spec, obs = self.filter_spec, self.observation
        none = np.zeros(0, dtype=int)
        nothing = (none, (), none, none)
        if not np.isfinite(spec.split_threshold) or rows.size == 0 or r.size == 0:
            return nothing
        N, C = self.weights.shape
        act = self.weights > 0
        free = C - act.sum(axis=1)
        can = free[r] >= 2
        if not can.any():
            return nothing
        r, c, h0, Rd = r[can], c[can], h0[can], Rd[can]
        m, P = _take(self.means, r, c), _take(self.covariances, r, c)
        lam, V = np.linalg.eigh(P[:, :2, :2])
        ok = np.all(np.isfinite(lam), axis=1) & (lam[:, 0] > 0)
        sq = np.sqrt(np.where(ok[:, None], lam, 1.0))
        L = V * sq[:, None, :]
        off = np.sqrt(3.0) * np.swapaxes(L @ _DIRECTIONS.T, 1, 2)  # (k, 4, 2): L a_k
        k, n, d = r.size, m.shape[1], rows.size
        X = np.repeat(m[:, None, :], 8, axis=1)  # m + off (4 directions), then m - off
        X[:, :4, :2] += off
        X[:, 4:, :2] -= off
        y = obs.values(X.reshape(-1, n))[:, rows].reshape(k, 8, d)
        delta = obs.residual(y[:, :4], h0[:, None], rows) + obs.residual(y[:, 4:], h0[:, None],
                                                                          rows)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.max(delta ** 2 / 18.0 / Rd[:, None, :], axis=2)  # (k, 4)
        ratio = np.where(np.isfinite(ratio), ratio, 0.0)
        best = np.argmax(ratio, axis=1)
        score = ratio[np.arange(k), best]
        want = ok & (score > spec.split_threshold)
        if not want.any():
            return nothing
        key = np.full((N, C), -np.inf)
        key[r[want], c[want]] = score[want]
        rank = np.empty((N, C), dtype=int)
        order = np.argsort(-key, axis=1, kind="stable")
        rank[np.arange(N)[:, None], order] = np.arange(C)[None, :]
        chosen = np.isfinite(key) & (rank < (free // 2)[:, None])
        rs, cs = np.nonzero(chosen)
        if rs.size == 0:
            return nothing
        sel = np.zeros((N, C), dtype=int)
        sel[r, c] = np.arange(k)
        j = sel[rs, cs]
        a = _DIRECTIONS[best[j]]
        # v = P_{:,pos} L^{-T} a, L^{-T} = V diag(1 / sqrt(lambda))
        v = np.einsum("kij,kj->ki", P[j][:, :, :2],
                      np.einsum("kij,kj->ki", V[j], a / sq[j]))
        Pn = _sym(P[j] - (1.0 - SPLIT_STD ** 2) * v[:, :, None] * v[:, None, :])
        free_slots = np.argsort(act, axis=1, kind="stable")  # free slots first
        kk = rank[rs, cs]
        w = self.weights[rs, cs]
        runs = np.unique(rs)
        saved = (self.weights[runs], self.means[runs], self.covariances[runs])
        new_r, new_c = [], []
        for side, slot in ((0, free_slots[rs, 2 * kk]), (2, free_slots[rs, 2 * kk + 1])):
            self.weights[rs, slot] = w * SPLIT_WEIGHTS[side]
            self.means[rs, slot] = m[j] + SPLIT_MEANS[side] * v
            self.covariances[rs, slot] = Pn
            new_r.append(rs)
            new_c.append(slot)
        self.weights[rs, cs] = w * SPLIT_WEIGHTS[1]
        self.covariances[rs, cs] = Pn
        return runs, saved, np.concatenate(new_r), np.concatenate(new_c)

    def update(self, Z: np.ndarray, rows: Optional[np.ndarray] = None,
               measured: Optional[np.ndarray] = None) -> BatchOutcome:
        """Split, update every component, reweight, reduce (module docstring).

        The run's status, NIS and gate are the mixture's
        (:func:`~og_planner.core.estimation.ekf.judge_innovations`): a gated run is
        predict-only (no split, no reweighting). A component whose ``H`` is undefined (its
        mean on a range landmark) or whose ``S_c`` is not positive definite is not updated; its
        likelihood uses ``S_c = R_c`` (resp. is zero); a run none of whose components is
        defined is :data:`~og_planner.core.estimation.ekf.SINGULAR`.

        Parameters
        ----------
        Z, rows, measured
            As for :meth:`BeliefBatch.update`.

        Returns
        -------
        BatchOutcome
            With ``ambiguous`` per run (:func:`ambiguous_modes`, after the step).
        """
        obs = self.observation
        N, C, n = self.means.shape
        rows = np.arange(obs.n_z) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        d = rows.size
        Z = np.asarray(Z, dtype=float).reshape(N, d)
        has = np.ones(N, dtype=bool) if measured is None else np.asarray(measured, dtype=bool)
        if d == 0:
            has = np.zeros(N, dtype=bool)
        # h, H, R of the measured components, once: the split's centre keeps its mean
        r0, c0 = np.nonzero((self.weights > 0) & has[:, None])
        lin = self._linearize(_take(self.means, r0, c0), rows)
        split_runs, saved, new_r, new_c = self._split(rows, r0, c0, lin[0], lin[2])
        r, c = np.nonzero((self.weights > 0) & has[:, None])
        if new_r.size:
            at = np.full((N, C), -1)
            at[r0, c0] = np.arange(r0.size)
            at[new_r, new_c] = r0.size + np.arange(new_r.size)
            more = self._linearize(_take(self.means, new_r, new_c), rows)
            lin = tuple(_take(np.concatenate((a, b)), _take(at, r, c)) for a, b in zip(lin, more))
        h, H, Rd, defined = lin
        m, Pc, w = (_take(a, r, c) for a in (self.means, self.covariances, self.weights))
        R = np.zeros((r.size, d, d))
        R[:, np.arange(d), np.arange(d)] = Rd

        def residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
            return obs.residual(z, hx, rows)

        with np.errstate(invalid="ignore"):
            nu_c = residual(_take(Z, r), h)
            PHT = Pc @ _transpose(H)
            S_c = _sym(H @ PHT + R)
        S_c[~defined] = R[~defined]
        pad_nu = np.zeros((N, C, d))
        pad_nu[r, c] = w[:, None] * nu_c
        nu = _slot_sum(pad_nu)
        dev = nu_c - nu[r]
        pad_S = np.zeros((N, C, d, d))
        pad_S[r, c] = w[:, None, None] * (S_c + dev[:, :, None] * dev[:, None, :])
        S = _sym(_slot_sum(pad_S))
        run_defined = np.zeros(N, dtype=bool)
        run_defined[r[defined]] = True
        status, nis, threshold = judge_innovations(nu, S, run_defined | ~has, has,
                                                   self.gate_probability)
        if split_runs.size:  # gated or unusable: undo the split
            undo = np.flatnonzero(status[split_runs] != APPLIED)
            for arr, old in zip((self.weights, self.means, self.covariances), saved):
                arr[split_runs[undo]] = old[undo]
        iterations = np.where(status == APPLIED, 1, 0)
        g = np.flatnonzero(status[r] == APPLIED)
        merged: Tuple[np.ndarray, np.ndarray] = (np.zeros(0, dtype=int), np.zeros((0, C, C)))
        if g.size:
            # the likelihoods N(nu_c; 0, S_c) of the applied runs' components, their EKF updates
            S_inv, logdet, pd = _spd_inverse(_take(S_c, g))
            nu_g = _take(nu_c, g)
            sol = (S_inv @ nu_g[..., None])[..., 0]
            loglik = np.where(pd, -0.5 * (np.sum(nu_g * sol, axis=1) + logdet
                                          + d * np.log(2.0 * np.pi)), -np.inf)
            u = pd & defined[g]
            i = g[u]
            if i.size:
                K = _take(PHT, i) @ _take(S_inv, np.flatnonzero(u))
                self.means[r[i], c[i]] = _take(m, i) + (K @ _take(nu_c, i)[..., None])[..., 0]
                self.covariances[r[i], c[i]] = _joseph(_take(Pc, i), K, _take(H, i),
                                                       _take(Rd, i))
            L = np.full((N, C), -np.inf)
            L[r[g], c[g]] = np.log(w[g]) + loglik
            runs = np.unique(r[g])
            Lr = L[runs]
            top = np.max(Lr, axis=1, keepdims=True)
            top = np.where(np.isfinite(top), top, 0.0)
            e = np.exp(Lr - top)
            tot = e.sum(axis=1, keepdims=True)
            bad = ~(tot[:, 0] > 0)  # every likelihood zero: keep the prior weights
            e[bad] = self.weights[runs[bad]]
            tot[bad] = e[bad].sum(axis=1, keepdims=True)
            self.weights[runs] = e / tot
            self._prune(runs)
            merged = self._merge(runs)
        self._moments()
        return BatchOutcome(status, nis, np.where(has, d, 0), threshold, nu, S, iterations,
                            self.x_prior, self.gate_probability, obs,
                            ambiguous=self._ambiguous_after(*merged))

    def _linearize(self, X: np.ndarray, rows: np.ndarray
                   ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``h``, ``H``, ``R`` diagonal (the measured rows) and ``defined`` at the means ``X``."""
        h, H, Rd, defined = self.observation.linearize(X)
        return h[:, rows], H[:, rows], Rd[:, rows], defined

    def _ambiguous_after(self, merged_runs: np.ndarray, merged_D2: np.ndarray) -> np.ndarray:
        """:attr:`ambiguous`, reusing the pair distances the merge kept up to date."""
        W = self.weights
        out = np.zeros(W.shape[0], dtype=bool)
        runs = np.flatnonzero((W > 0).sum(axis=1) >= 2)
        if runs.size == 0:
            return out
        D2 = np.empty((runs.size,) + W.shape[1:] * 2)
        known = np.isin(runs, merged_runs)
        D2[known] = merged_D2[np.searchsorted(merged_runs, runs[known])]
        if not known.all():
            D2[~known] = _distance_matrix(W, self.means, self.covariances, runs[~known])
        C = W.shape[1]
        second = np.partition(_modes(W[runs], D2, MODE_DISTANCE), C - 2, axis=1)[:, C - 2]
        out[runs] = second >= AMBIGUITY_WEIGHT
        return out

    def _prune(self, runs: np.ndarray) -> None:
        """Drop the components lighter than ``prune_weight`` (the heaviest stays)."""
        w = self.weights[runs]
        heaviest = np.argmax(w, axis=1)
        drop = (w < self.filter_spec.prune_weight) & (w > 0)
        drop[np.arange(runs.size), heaviest] = False
        if drop.any():
            w = np.where(drop, 0.0, w)
            self.weights[runs] = w / w.sum(axis=1, keepdims=True)

    def _merge(self, runs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Merge the overlapping pair of smallest Runnalls cost, repeatedly (module docstring).

        The pair distances and costs of a run are computed once; a merge of ``(a, b)``
        recomputes only the pairs of ``a`` (``b`` is freed). Returns the runs with two
        components or more before the merges and their pair distances after them
        (:func:`_distance_matrix`, for the ambiguity flag).
        """
        W, Mn, Pc = self.weights, self.means, self.covariances
        C = W.shape[1]
        runs = runs[(W[runs] > 0).sum(axis=1) >= 2]
        D2 = _distance_matrix(W, Mn, Pc, runs)
        if runs.size == 0:
            return runs, D2
        LD = _logdet(Pc[runs])
        cost = np.full(D2.shape, np.inf)
        q, i, j = np.nonzero(D2 <= MERGE_DISTANCE ** 2)
        cost[q, i, j] = _merge_cost(W, Mn, Pc, runs[q], i, j, LD[q, i], LD[q, j])
        live = np.arange(runs.size)
        for _ in range(C - 1):
            flat = cost[live].reshape(live.size, C * C)
            k = np.argmin(flat, axis=1)  # the first (pair order i < j) of the cheapest
            go = np.isfinite(flat[np.arange(live.size), k])
            live, k = live[go], k[go]
            if live.size == 0:
                break
            a, b = k // C, k % C
            r = runs[live]
            wn, mn, Pn = _merge_pair(*(_take(X, r, s) for s in (a, b) for X in (W, Mn, Pc)))
            W[r, a], Mn[r, a], Pc[r, a] = wn, mn, Pn
            W[r, b] = 0.0
            LD[live, a] = _logdet(Pn)
            for arr, empty in ((cost, np.inf), (D2, np.nan)):
                for s in (a, b):
                    arr[live, s, :] = empty
                    arr[live, :, s] = empty
            q, j = np.nonzero(W[r] > 0)
            keep = j != a[q]
            q, j = q[keep], j[keep]
            lo, hi = np.minimum(a[q], j), np.maximum(a[q], j)
            d2 = _pair_distance2(Mn, Pc, r[q], lo, hi)
            D2[live[q], lo, hi] = d2
            near = d2 <= MERGE_DISTANCE ** 2
            q, lo, hi = q[near], lo[near], hi[near]
            cost[live[q], lo, hi] = _merge_cost(W, Mn, Pc, r[q], lo, hi, LD[live[q], lo],
                                                LD[live[q], hi])
        return runs, D2
