"""The Gaussian-sum filter (``filter="gsf"``): a bank of EKF components per run, batched.

The belief of each of N runs is a mixture ``sum_c w_c N(m_c, P_c)`` of at most
``max_components`` components (:class:`~og_planner.core.estimation.filters.FilterSpec`;
arrays ``weights`` (N, C), ``means`` (N, C, n), ``covariances`` (N, C, n, n); a slot of
weight 0 is free). One step (Alspach & Sorenson 1972; Anderson & Moore 1979, ch. 8.4)::

    predict  m_c, P_c <- the EKF predict of each component          (ekf.BeliefBatch.predict)
    split    a component whose measurement is too nonlinear over its spread splits in three
    update   m_c, P_c <- the EKF update of each component           (filters.iekf_update)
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
from og_planner.core.estimation.filters import check_filter, iekf_update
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


def _pair_distance2(means: np.ndarray, covariances: np.ndarray, r: np.ndarray, i: np.ndarray,
                    j: np.ndarray) -> np.ndarray:
    """``(m_i - m_j)^T (P_i + P_j)^{-1} (m_i - m_j)`` of the pairs (NaN where singular)."""
    D = means[r, i] - means[r, j]
    S = covariances[r, i] + covariances[r, j]
    try:  # the components are positive definite, so are their sums (checked if not)
        return np.einsum("pk,pk->p", D, np.linalg.solve(S, D[..., None])[..., 0])
    except np.linalg.LinAlgError:
        ok = positive_definite(S)
    S[~ok] = np.eye(D.shape[-1])
    d2 = np.einsum("pk,pk->p", D, np.linalg.solve(S, D[..., None])[..., 0])
    return np.where(ok, d2, np.nan)


def mode_weights(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                 distance: float = MODE_DISTANCE) -> np.ndarray:
    """Weights of the modes of N mixtures, heaviest first, shape (N, C) (module docstring).

    Components ``i, j`` are linked when ``(m_i - m_j)^T (P_i + P_j)^{-1} (m_i - m_j) <=
    distance^2``; a mode is a connected set of linked components (its weight their sum).
    """
    w = np.asarray(weights, dtype=float)
    N, C = w.shape
    out = np.zeros((N, C))
    out[:, 0] = w.sum(axis=1)
    pr, pi, pj = _active_pairs(w)
    if pr.size == 0:
        return out
    runs, inv = np.unique(pr, return_inverse=True)
    near = _pair_distance2(means, covariances, pr, pi, pj) <= float(distance) ** 2
    link = np.zeros((runs.size, C, C), dtype=np.int64)
    link[:, np.arange(C), np.arange(C)] = 1
    link[inv[near], pi[near], pj[near]] = 1
    link[inv[near], pj[near], pi[near]] = 1
    for _ in range(int(np.ceil(np.log2(max(C, 2))))):  # transitive closure by squaring
        link = np.minimum(link @ link, 1)
    label = np.argmax(link, axis=2)  # the smallest component index of each one's mode
    onehot = label[..., None] == np.arange(C)
    mw = np.einsum("rc,rck->rk", w[runs], onehot)
    out[runs] = -np.sort(-mw, axis=1)
    return out


def ambiguous_modes(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                    distance: float = MODE_DISTANCE, weight: float = AMBIGUITY_WEIGHT
                    ) -> np.ndarray:
    """Per mixture: does its second-heaviest mode weigh ``>= weight``? shape (N,)."""
    return mode_weights(weights, means, covariances, distance)[:, 1] >= float(weight)


def _merge_pair(wi, mi, Pi, wj, mj, Pj):
    w = wi + wj
    a, b = (wi / w)[..., None], (wj / w)[..., None]
    m = a * mi + b * mj
    di, dj = mi - m, mj - m
    P = (a[..., None] * (Pi + di[..., :, None] * di[..., None, :])
         + b[..., None] * (Pj + dj[..., :, None] * dj[..., None, :]))
    return w, m, _sym(P)


def _logdet(P: np.ndarray) -> np.ndarray:
    sign, ld = np.linalg.slogdet(P)
    return np.where(sign > 0, ld, np.inf)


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
        m, Pc, u = self.means[r, c], self.covariances[r, c], np.asarray(U, dtype=float)[r]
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

    def _split(self, rows: np.ndarray, has: np.ndarray) -> None:
        """Split the too-nonlinear components of the measured runs (module docstring)."""
        spec, obs = self.filter_spec, self.observation
        if not np.isfinite(spec.split_threshold) or rows.size == 0:
            return
        act = self.weights > 0
        r, c = np.nonzero(act & has[:, None])
        if r.size == 0:
            return
        m, P = self.means[r, c], self.covariances[r, c]
        lam, V = np.linalg.eigh(P[:, :2, :2])
        ok = np.all(np.isfinite(lam), axis=1) & (lam[:, 0] > 0)
        sq = np.sqrt(np.where(ok[:, None], lam, 1.0))
        L = V * sq[:, None, :]
        off = np.sqrt(3.0) * np.einsum("kij,aj->kai", L, _DIRECTIONS)  # (k, 4, 2)
        k, n, d = r.size, m.shape[1], rows.size
        Xp = np.repeat(m[:, None, :], 4, axis=1)
        Xm = Xp.copy()
        Xp[..., :2] += off
        Xm[..., :2] -= off
        h0, _, Rd, _ = obs.linearize(m)
        h0, Rd = h0[:, rows], Rd[:, rows]
        yp = obs.values(Xp.reshape(-1, n))[:, rows].reshape(k, 4, d)
        ym = obs.values(Xm.reshape(-1, n))[:, rows].reshape(k, 4, d)
        delta = obs.residual(yp, h0[:, None], rows) + obs.residual(ym, h0[:, None], rows)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.max(delta ** 2 / 18.0 / Rd[:, None, :], axis=2)  # (k, 4)
        ratio = np.where(np.isfinite(ratio), ratio, 0.0)
        best = np.argmax(ratio, axis=1)
        score = ratio[np.arange(k), best]
        want = ok & (score > spec.split_threshold)
        if not want.any():
            return
        N, C = self.weights.shape
        key = np.full((N, C), -np.inf)
        key[r[want], c[want]] = score[want]
        rank = np.empty((N, C), dtype=int)
        order = np.argsort(-key, axis=1, kind="stable")
        rank[np.arange(N)[:, None], order] = np.arange(C)[None, :]
        free = C - act.sum(axis=1)
        chosen = np.isfinite(key) & (rank < (free // 2)[:, None])
        rs, cs = np.nonzero(chosen)
        if rs.size == 0:
            return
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
        for side, slot in ((0, free_slots[rs, 2 * kk]), (2, free_slots[rs, 2 * kk + 1])):
            self.weights[rs, slot] = w * SPLIT_WEIGHTS[side]
            self.means[rs, slot] = m[j] + SPLIT_MEANS[side] * v
            self.covariances[rs, slot] = Pn
        self.weights[rs, cs] = w * SPLIT_WEIGHTS[1]
        self.covariances[rs, cs] = Pn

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
        saved = (self.weights.copy(), self.means.copy(), self.covariances.copy())
        self._split(rows, has)
        r, c = np.nonzero((self.weights > 0) & has[:, None])
        m, Pc, w = self.means[r, c], self.covariances[r, c], self.weights[r, c]
        h, H, Rd, defined = obs.linearize(m)
        h, H, Rd = h[:, rows], H[:, rows], Rd[:, rows]
        R = np.zeros((r.size, d, d))
        R[:, np.arange(d), np.arange(d)] = Rd

        def residual(z: np.ndarray, hx: np.ndarray) -> np.ndarray:
            return obs.residual(z, hx, rows)

        with np.errstate(invalid="ignore"):
            nu_c = residual(Z[r], h)
            S_c = _sym(H @ Pc @ np.swapaxes(H, -1, -2) + R)
        S_c[~defined] = R[~defined]
        pad_nu = np.zeros((N, C, d))
        pad_nu[r, c] = w[:, None] * nu_c
        nu = pad_nu.sum(axis=1)
        dev = nu_c - nu[r]
        pad_S = np.zeros((N, C, d, d))
        pad_S[r, c] = w[:, None, None] * (S_c + dev[:, :, None] * dev[:, None, :])
        S = _sym(pad_S.sum(axis=1))
        run_defined = np.zeros(N, dtype=bool)
        run_defined[r[defined]] = True
        status, nis, threshold = judge_innovations(nu, S, run_defined | ~has, has,
                                                   self.gate_probability)
        not_applied = np.flatnonzero(has & (status != APPLIED))
        if not_applied.size:  # gated or unusable: undo the split
            for arr, old in zip((self.weights, self.means, self.covariances), saved):
                arr[not_applied] = old[not_applied]
        iterations = np.where(status == APPLIED, 1, 0)
        go = status[r] == APPLIED
        if go.any():
            pd = np.zeros(r.size, dtype=bool)
            pd[defined] = positive_definite(S_c[defined])
            u = go & pd
            logw = np.log(w)
            with np.errstate(invalid="ignore", divide="ignore"):
                sol = np.linalg.solve(np.where(pd[:, None, None], S_c, np.eye(d)),
                                      nu_c[..., None])[..., 0]
                sign, ld = np.linalg.slogdet(np.where((pd | ~defined)[:, None, None], S_c,
                                                      np.eye(d)))
            loglik = -0.5 * (np.einsum("ki,ki->k", nu_c, sol) + ld + d * np.log(2.0 * np.pi))
            loglik[~(pd | ~defined)] = -np.inf
            i = np.flatnonzero(u)
            if i.size:
                def linearize(X: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
                    hX, HX, _, okX = obs.linearize(X)
                    return hX[:, rows], HX[:, rows], okX

                spec = self.filter_spec
                xs, Ps, _, _, _ = iekf_update(m[i], Pc[i], Z[r[i]], h[i], H[i], R[i], linearize,
                                              residual, spec.max_iterations, spec.tolerance)
                self.means[r[i], c[i]], self.covariances[r[i], c[i]] = xs, Ps
            g = np.flatnonzero(go)
            L = np.full((N, C), -np.inf)
            L[r[g], c[g]] = logw[g] + loglik[g]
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
            self._merge(runs)
        self._moments()
        return BatchOutcome(status, nis, np.where(has, d, 0), threshold, nu, S, iterations,
                            self.x_prior, self.gate_probability, obs,
                            ambiguous=self.ambiguous)

    def _prune(self, runs: np.ndarray) -> None:
        """Drop the components lighter than ``prune_weight`` (the heaviest stays)."""
        w = self.weights[runs]
        heaviest = np.argmax(w, axis=1)
        drop = (w < self.filter_spec.prune_weight) & (w > 0)
        drop[np.arange(runs.size), heaviest] = False
        if drop.any():
            w = np.where(drop, 0.0, w)
            self.weights[runs] = w / w.sum(axis=1, keepdims=True)

    def _merge(self, runs: np.ndarray) -> None:
        """Merge the overlapping pair of smallest Runnalls cost, repeatedly (module docstring)."""
        W, Mn, Pc = self.weights, self.means, self.covariances
        for _ in range(W.shape[1] - 1):
            runs = runs[(W[runs] > 0).sum(axis=1) >= 2]
            if runs.size == 0:
                return
            pr, pi, pj = _active_pairs(W[runs])
            r = runs[pr]
            near = _pair_distance2(Mn, Pc, r, pi, pj) <= MERGE_DISTANCE ** 2
            if not near.any():
                return
            r, pi, pj = r[near], pi[near], pj[near]
            wi, wj = W[r, pi], W[r, pj]
            _, _, Pij = _merge_pair(wi, Mn[r, pi], Pc[r, pi], wj, Mn[r, pj], Pc[r, pj])
            cost = 0.5 * ((wi + wj) * _logdet(Pij) - wi * _logdet(Pc[r, pi])
                          - wj * _logdet(Pc[r, pj]))
            cost = np.where(np.isfinite(cost), cost, np.inf)
            order = np.lexsort((cost, r))
            first = order[np.unique(r[order], return_index=True)[1]]  # each run's cheapest
            first = first[np.isfinite(cost[first])]
            if first.size == 0:
                return
            r, a, b = r[first], pi[first], pj[first]
            wn, mn, Pn = _merge_pair(W[r, a], Mn[r, a], Pc[r, a], W[r, b], Mn[r, b], Pc[r, b])
            W[r, a], Mn[r, a], Pc[r, a] = wn, mn, Pn
            W[r, b] = 0.0
            runs = r
