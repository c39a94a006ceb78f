"""The bootstrap particle filter (``filter="pf"``): the reference of the multi-modal beliefs.

Each of N runs holds M particles ``x^(i)`` with log weights (Gordon, Salmond & Smith 1993)::

    predict   x^(i) <- f(x^(i), u, w^(i)),   w^(i) ~ N(0, Sigma_w)           (the true system's)
    update    log w^(i) += log N(z; h(x^(i)), R(x^(i)))  (bearings wrapped), normalized
              ESS = 1 / sum w_i^2;  systematic resampling when ESS < M / 2

The particles start as draws from the prior ``N(x_0, Sigma_x0)``. The published estimate and
covariance are the weighted mean and covariance of the particles. The run's innovation
statistics (NIS, gate: :func:`~og_planner.core.estimation.ekf.judge_innovations`) are those of
the particles' predicted measurement, ``nu = sum w_i (z - h(x^(i)))``,
``S = sum w_i (R_i + (nu_i - nu)(nu_i - nu)^T)``. Every run draws from its own stream,
``numpy.random.default_rng([seed, PARTICLE_STREAM])`` with the run's seed, so a run's result
does not depend on the other runs or on the chunking (and differs from the robot's stream,
``default_rng(seed)``). The ESS of each update is recorded (:attr:`ParticleBatch.ess`).

Cost: the runs go through a step in chunks of about :data:`_BLOCK` particles (their draws,
``f``, ``h``, weights, resampling and moments while the chunk's arrays are in the cache); the
resampling is one ``searchsorted`` per chunk (:func:`systematic_resample`'s ``first`` keeps
the offsets of the whole batch, so the chunking changes no index), the resampled particles
are gathered with one ``np.take``. Each run still draws from its own stream, one call per
step: that and ``h`` at every particle dominate (``docs/MULTIMODAL.md``).

No rclpy import here (numpy only).
"""

from __future__ import annotations

from typing import Any, List, Optional, Sequence

import numpy as np

from og_planner.core.estimation.ekf import (
    APPLIED,
    BatchOutcome,
    BeliefBatch,
    MomentBelief,
    judge_innovations,
)
from og_planner.core.estimation.filters import check_filter
from og_planner.core.estimation.gaussian_sum import AMBIGUITY_WEIGHT, MODE_DISTANCE
from og_planner.core.models.checks import positive_definite
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel
from og_planner.core.models.observation_model import ObservationModel

__all__ = ["CLUSTER_ITERATIONS", "PARTICLE_STREAM", "ParticleBatch", "cloud_ambiguous",
           "systematic_resample"]

#: Second word of each run's particle stream's seed (``default_rng([seed, PARTICLE_STREAM])``).
PARTICLE_STREAM = 0x5046
#: Two-means iterations of :func:`cloud_ambiguous` along the cloud's principal axis.
CLUSTER_ITERATIONS = 4
#: Particles processed together: a chunk of runs goes through a whole step (draws, ``f``, ``h``,
#: weights, resampling, moments) while its arrays stay in the cache.
_BLOCK = 1 << 15


def _chunks(N: int, M: int):
    """Slices of runs holding about :data:`_BLOCK` particles each."""
    per = max(1, _BLOCK // M)
    return [slice(s, min(N, s + per)) for s in range(0, N, per)]


def _sqrt_psd(P: np.ndarray) -> np.ndarray:
    """``L`` with ``L L^T = P`` for PSD ``P`` (eigen-decomposition, zero eigenvalues allowed)."""
    lam, V = np.linalg.eigh(0.5 * (P + np.swapaxes(P, -1, -2)))
    return V * np.sqrt(np.clip(lam, 0.0, None))[..., None, :]


def systematic_resample(weights: np.ndarray, u: np.ndarray, first: int = 0) -> np.ndarray:
    """Return the indices of the systematic resampling of N weight vectors (Kitagawa 1996).

    Parameters
    ----------
    weights : ndarray, shape (N, M)
        Normalized weights.
    u : ndarray, shape (N,)
        One uniform draw in ``[0, 1)`` per run.
    first : int, optional
        The index of the first of these runs in a larger set resampled in pieces: the runs
        are searched side by side at offsets ``2 (first + r)``, so the pieces give the same
        indices, bit for bit, as the whole set at once.

    Returns
    -------
    ndarray of int, shape (N, M)
        Particle ``k`` of run ``r`` becomes particle ``idx[r, k]``, at positions
        ``(u_r + k) / M`` of the weights' cumulative sum.
    """
    N, M = weights.shape
    cum = np.cumsum(weights, axis=1)
    cum[:, -1] = 1.0
    pos = (u[:, None] + np.arange(M)[None, :]) / M
    offset = 2.0 * (int(first) + np.arange(N))[:, None]  # runs side by side, one sorted array
    idx = np.searchsorted((cum + offset).ravel(), (pos + offset).ravel(), side="right")
    return np.minimum(idx.reshape(N, M) - M * np.arange(N)[:, None], M - 1)


def cloud_ambiguous(particles: np.ndarray, weights: np.ndarray, mean: np.ndarray,
                    covariance: np.ndarray, distance: float = MODE_DISTANCE,
                    weight: float = AMBIGUITY_WEIGHT) -> np.ndarray:
    """Return per run whether its particles form two modes, the lighter weighing ``>= weight``.

    The meaning of :func:`~og_planner.core.estimation.gaussian_sum.ambiguous_modes` for a
    particle cloud. Each run's cloud is split in two along its principal axis ``v`` (the
    eigenvector of the largest eigenvalue of ``covariance``): a weighted two-means of the
    projections ``s_i = v^T (x_i - mean)``, started at the threshold 0 (the mean) and
    iterated :data:`CLUSTER_ITERATIONS` times (threshold: the midpoint of the two sides'
    weighted means). The run is ambiguous when the two clusters' weighted means ``m_1, m_2``
    lie more than ``distance`` apart, ``(m_1 - m_2)^T (P_1 + P_2)^{-1} (m_1 - m_2) >
    distance^2`` with ``P_1, P_2`` the clusters' weighted covariances (as two Gaussian-sum
    components are two modes), and the lighter weighs ``>= weight``. A Gaussian cloud is
    not: its halves are ``1.87`` apart in that distance.

    Parameters
    ----------
    particles : ndarray, shape (N, M, n)
    weights : ndarray, shape (N, M)
        Normalized.
    mean, covariance : ndarray, shape (N, n), (N, n, n)
        The particles' weighted moments.
    distance, weight : float, optional

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    X, w = np.asarray(particles, dtype=float), np.asarray(weights, dtype=float)
    N, M, n = X.shape
    out = np.zeros(N, dtype=bool)
    if N == 0 or M < 2:
        return out
    v = np.linalg.eigh(covariance)[1][:, :, -1]
    D = X - mean[:, None, :]
    proj = (D @ v[:, :, None])[..., 0]  # (N, M)
    ws = w * proj
    t = np.zeros(N)
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(CLUSTER_ITERATIONS):
            left = proj <= t[:, None]
            w1 = np.sum(w * left, axis=1)
            s1 = np.sum(ws * left, axis=1)
            m1, m2 = s1 / w1, (np.sum(ws, axis=1) - s1) / (1.0 - w1)
            t = np.where((w1 > 0) & (w1 < 1), 0.5 * (m1 + m2), t)
        left = proj <= t[:, None]
        W1 = np.sum(w * left, axis=1)
        W2 = np.sum(w * ~left, axis=1)
        ok = np.minimum(W1, W2) >= float(weight)
        if not ok.any():
            return out
        i = np.flatnonzero(ok)
        stats = []
        for mask, Wc in ((left[i], W1[i]), (~left[i], W2[i])):
            wc = np.where(mask, w[i], 0.0) / Wc[:, None]
            mc = (wc[:, None, :] @ X[i])[:, 0]
            Dc = X[i] - mc[:, None, :]
            stats.append((mc, np.swapaxes(Dc * wc[..., None], 1, 2) @ Dc))
        dm = stats[0][0] - stats[1][0]
        Ps = stats[0][1] + stats[1][1]
        Ps = 0.5 * (Ps + np.swapaxes(Ps, -1, -2))
    pd = positive_definite(Ps)
    if pd.any():
        j = np.flatnonzero(pd)
        d2 = np.sum(dm[j] * np.linalg.solve(Ps[j], dm[j][..., None])[..., 0], axis=1)
        out[i[j]] = d2 > float(distance) ** 2
    return out


class ParticleBatch(MomentBelief):
    """The bootstrap particle filter of N runs at once (module docstring).

    The protocol of :class:`~og_planner.core.estimation.ekf.BeliefBatch` (``x``, ``P``,
    ``x_prior``, ``P_prior``, ``step``, ``runs``, ``finite``, :meth:`predict`, :meth:`update`,
    :meth:`nees`).

    Parameters
    ----------
    motion, observation, mean, covariance, process_noise, gate_probability, runs
        As for :class:`~og_planner.core.estimation.ekf.BeliefBatch`.
    filter : "pf" or FilterSpec
        With ``particles`` (:func:`~og_planner.core.estimation.filters.check_filter`).
    iekf_max_iterations, iekf_tolerance : optional
        Must be None.
    seeds : sequence of int, optional
        The runs' seeds (default ``0..N-1``).

    Attributes
    ----------
    particles : ndarray, shape (N, M, n)
    log_weights : ndarray, shape (N, M)
        Normalized (``logsumexp = 0``).
    ess : list of ndarray
        The effective sample size of each update, per run (before resampling; NaN where not
        updated).
    resampled : list of ndarray of bool
        Per update, the runs resampled.
    """

    def __init__(self, motion: MotionModel, observation: ObservationModel, mean: Any,
                 covariance: Any, process_noise: Any, gate_probability: Optional[float] = None,
                 filter: Any = "pf", iekf_max_iterations: Optional[int] = None,
                 iekf_tolerance: Optional[float] = None, runs: Optional[int] = None,
                 seeds: Optional[Sequence[int]] = None) -> None:
        spec = check_filter(filter, iekf_max_iterations, iekf_tolerance)
        if spec.name != "pf":
            raise ProblemError.for_field("filter", spec.name, "a ParticleBatch needs 'pf'")
        prior = BeliefBatch(motion, observation, mean, covariance, process_noise,
                            gate_probability, runs=runs)
        self.filter_spec = spec
        self.motion, self.observation = motion, observation
        self.process_noise, self.gate_probability = prior.process_noise, prior.gate_probability
        N, n, M = prior.runs, motion.n_x, spec.particles
        seeds = np.arange(N) if seeds is None else np.asarray(seeds, dtype=int).reshape(-1)
        if seeds.size != N:
            raise ProblemError.for_field("seeds", seeds.size, f"one per run ({N})")
        self._rngs = [np.random.default_rng([int(s), PARTICLE_STREAM]) for s in seeds]
        self._noise_sqrt_T = np.ascontiguousarray(_sqrt_psd(self.process_noise).T)
        L0_T = np.swapaxes(_sqrt_psd(prior.P), -1, -2)
        self.particles = np.empty((N, M, n))
        self.log_weights = np.full((N, M), -np.log(M))
        self.x, self.P = np.empty((N, n)), np.empty((N, n, n))
        for b in _chunks(N, M):
            draws = np.stack([self._rngs[r].standard_normal((M, n))
                              for r in range(b.start, b.stop)])
            self.particles[b] = prior.x[b, None, :] + draws @ L0_T[b]
            self._moments(b)
        self.ess: List[np.ndarray] = []
        self.resampled: List[np.ndarray] = []
        self.step = 0
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    @property
    def weights(self) -> np.ndarray:
        """Normalized particle weights, shape ``(N, M)``."""
        return np.exp(self.log_weights)

    def _moments(self, b: slice) -> None:
        """Set :attr:`x`, :attr:`P` of the runs ``b``: the particles' weighted moments."""
        w = np.exp(self.log_weights[b])
        X = self.particles[b]
        self.x[b] = (w[:, None, :] @ X)[:, 0]
        D = X - self.x[b][:, None, :]
        P = np.swapaxes(D * w[..., None], 1, 2) @ D
        self.P[b] = 0.5 * (P + np.swapaxes(P, -1, -2))

    def predict(self, U: np.ndarray) -> None:
        """Propagate every particle through ``f`` with its own process-noise draw.

        Parameters
        ----------
        U : ndarray, shape (N, n_u)
        """
        N, M, n = self.particles.shape
        n_w = self.motion.n_w
        U = np.asarray(U, dtype=float)
        for b in _chunks(N, M):
            k = b.stop - b.start
            W = np.stack([self._rngs[r].standard_normal((M, n_w))
                          for r in range(b.start, b.stop)]) @ self._noise_sqrt_T
            X = self.particles[b].reshape(-1, n)
            u = np.repeat(U[b], M, axis=0)
            self.particles[b] = np.asarray(self.motion.f(X, u, W.reshape(-1, n_w)),
                                           dtype=float).reshape(k, M, n)
            self._moments(b)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.step += 1

    def update(self, Z: np.ndarray, rows: Optional[np.ndarray] = None,
               measured: Optional[np.ndarray] = None) -> BatchOutcome:
        """Reweight the particles by the likelihood of ``Z``; resample where ESS < M / 2.

        Parameters
        ----------
        Z, rows, measured
            As for :meth:`BeliefBatch.update`.

        Returns
        -------
        BatchOutcome
            Status, NIS and gate of the particles' predicted measurement (module docstring).
        """
        obs = self.observation
        N, M, n = self.particles.shape
        rows = np.arange(obs.n_z) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        d = rows.size
        Z = np.asarray(Z, dtype=float).reshape(N, d)
        has = np.ones(N, dtype=bool) if measured is None else np.asarray(measured, dtype=bool)
        if d == 0:
            has = np.zeros(N, dtype=bool)
        nu, S = np.zeros((N, d)), np.zeros((N, d, d))
        status = np.empty(N, dtype=int)
        nis, threshold = np.empty(N), np.empty(N)
        ess = np.full(N, np.nan)
        resampled = np.zeros(N, dtype=bool)
        ambiguous = np.zeros(N, dtype=bool)
        ranked = 0  # resampled runs so far (their place in systematic_resample's offsets)
        for b in _chunks(N, M):
            k = b.stop - b.start
            loglik = np.zeros((k, M))
            m = np.flatnonzero(has[b])
            if m.size:
                wb = np.exp(self.log_weights[b][m])[:, None, :]
                X = self.particles[b][m].reshape(-1, n)
                hX = obs.values(X)[:, rows].reshape(m.size, M, d)
                nu_i = obs.residual(Z[b][m][:, None, :], hX, rows)
                nb = (wb @ nu_i)[:, 0]
                D = nu_i - nb[:, None, :]
                Sb = np.swapaxes(D * wb.transpose(0, 2, 1), 1, 2) @ D
                if obs.has_noise_gradient:  # R at each particle
                    Rd = obs.linearize(X)[2][:, rows].reshape(m.size, M, d)
                    loglik[m] = -0.5 * np.sum(nu_i ** 2 / Rd + np.log(2.0 * np.pi * Rd), axis=2)
                    Sb[:, np.arange(d), np.arange(d)] += (wb @ Rd)[:, 0]
                else:  # R constant: its normalizing term is common to every particle
                    Rd = np.diag(obs.R(X[0]))[rows]
                    loglik[m] = -0.5 * ((nu_i * nu_i) @ (1.0 / Rd)
                                        + np.sum(np.log(2.0 * np.pi * Rd)))
                    Sb[:, np.arange(d), np.arange(d)] += Rd
                nu[b.start + m], S[b.start + m] = nb, 0.5 * (Sb + np.swapaxes(Sb, -1, -2))
            status[b], nis[b], threshold[b] = judge_innovations(
                nu[b], S[b], np.ones(k, dtype=bool), has[b], self.gate_probability)
            a = np.flatnonzero(status[b] == APPLIED)
            if a.size:
                lw = self.log_weights[b][a] + loglik[a]
                top = np.max(lw, axis=1, keepdims=True)
                lw = lw - (top + np.log(np.sum(np.exp(lw - top), axis=1, keepdims=True)))
                self.log_weights[b.start + a] = lw
                wa = np.exp(lw)
                ess[b.start + a] = 1.0 / np.sum(wa * wa, axis=1)
                low = ess[b.start + a] < 0.5 * M
                rs = a[low]
                if rs.size:
                    u = np.array([self._rngs[b.start + r].random() for r in rs])
                    idx = systematic_resample(wa[low], u, first=ranked)
                    ranked += rs.size
                    flat = self.particles[b].reshape(k * M, n)
                    self.particles[b.start + rs] = np.take(flat, (rs[:, None] * M + idx), axis=0)
                    self.log_weights[b.start + rs] = -np.log(M)
                    resampled[b.start + rs] = True
                self._moments(b)
            ambiguous[b] = cloud_ambiguous(self.particles[b], np.exp(self.log_weights[b]),
                                           self.x[b], self.P[b])
        self.ess.append(ess)
        self.resampled.append(resampled)
        return BatchOutcome(status, nis, np.where(has, d, 0), threshold, nu, S,
                            np.where(status == APPLIED, 1, 0), self.x_prior,
                            self.gate_probability, obs, ambiguous=ambiguous)
