"""The batched Gaussian-sum filter against a straightforward per-run, per-component loop.

``GaussianSumBatch`` vectorizes the split test, the component updates, the pairwise merge and
the mode grouping over runs and components (closed-form small inverses, pair distances kept
up to date between merges). :class:`ReferenceGSF` below is the same filter written as the
module docstring of :mod:`og_planner.core.estimation.gaussian_sum` states it, one run and one
component at a time, with LAPACK (``numpy.linalg``) and ``scipy.stats`` for every inverse,
determinant and likelihood. Both must agree to round-off on runs that split, merge, prune,
gate and become ambiguous.
"""

import numpy as np
import scipy.stats

from og_planner.core.estimation.ekf import APPLIED, judge_innovations
from og_planner.core.estimation.filters import check_filter
from og_planner.core.estimation.gaussian_sum import (
    AMBIGUITY_WEIGHT,
    MERGE_DISTANCE,
    MODE_DISTANCE,
    SPLIT_MEANS,
    SPLIT_STD,
    SPLIT_WEIGHTS,
    GaussianSumBatch,
)
from og_planner.core.models.scenarios import load_scenario

DIRECTIONS = np.array([[1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)], [0.0, 1.0],
                       [-np.sqrt(0.5), np.sqrt(0.5)]])


def _sym(P):
    return 0.5 * (P + P.T)


def _merged(wi, mi, Pi, wj, mj, Pj):
    w = wi + wj
    m = (wi * mi + wj * mj) / w
    P = (wi * (Pi + np.outer(mi - m, mi - m)) + wj * (Pj + np.outer(mj - m, mj - m))) / w
    return w, m, _sym(P)


def _d2(mi, Pi, mj, Pj):
    D = mi - mj
    return float(D @ np.linalg.solve(Pi + Pj, D))


class ReferenceGSF:
    """One run's Gaussian sum, a loop over its components (slots as the batched filter's)."""

    def __init__(self, motion, obs, mean, cov, Q, spec, gate):
        C, n = spec.max_components, len(mean)
        self.motion, self.obs, self.Q, self.spec, self.gate = motion, obs, Q, spec, gate
        self.w = np.zeros(C)
        self.m = np.tile(np.asarray(mean, float), (C, 1))
        self.P = np.tile(np.asarray(cov, float), (C, 1, 1))
        self.w[0] = 1.0
        self.splits = self.merges = 0
        self.n = n

    def active(self):
        return [c for c in range(self.w.size) if self.w[c] > 0]

    def predict(self, u):
        for c in self.active():
            A, _, G = self.motion.jacobians(self.m[c][None], u[None])
            self.P[c] = _sym(A[0] @ self.P[c] @ A[0].T + G[0] @ self.Q @ G[0].T)
            self.m[c] = self.motion.f(self.m[c][None], u[None])[0]

    def _h(self, x):
        return self.obs.values(x[None])[0]

    def _split(self):
        obs, C = self.obs, self.w.size
        cand = []
        for c in self.active():
            lam, V = np.linalg.eigh(self.P[c][:2, :2])
            if not (np.all(np.isfinite(lam)) and lam[0] > 0):
                continue
            L = V * np.sqrt(lam)
            h0, R = self._h(self.m[c]), np.diag(obs.R(self.m[c]))
            ratios = []
            for a in DIRECTIONS:
                e = np.zeros(self.n)
                e[:2] = np.sqrt(3.0) * L @ a
                delta = (obs.residual(self._h(self.m[c] + e), h0)
                         + obs.residual(self._h(self.m[c] - e), h0))
                ratios.append(np.max(delta ** 2 / 18.0 / R))
            k = int(np.argmax(ratios))
            if ratios[k] > self.spec.split_threshold:
                cand.append((-ratios[k], c, V @ (DIRECTIONS[k] / np.sqrt(lam))))
        cand.sort(key=lambda t: (t[0], t[1]))
        free = [c for c in range(C) if self.w[c] == 0]
        for t, (_, c, Linv_a) in enumerate(cand[:len(free) // 2]):
            v = self.P[c][:, :2] @ Linv_a
            Pn = _sym(self.P[c] - (1.0 - SPLIT_STD ** 2) * np.outer(v, v))
            for side, slot in ((0, free[2 * t]), (2, free[2 * t + 1])):
                self.w[slot] = self.w[c] * SPLIT_WEIGHTS[side]
                self.m[slot] = self.m[c] + SPLIT_MEANS[side] * v
                self.P[slot] = Pn
            self.w[c] *= SPLIT_WEIGHTS[1]
            self.P[c] = Pn
            self.splits += 1

    def update(self, z):
        obs, spec = self.obs, self.spec
        saved = (self.w.copy(), self.m.copy(), self.P.copy())
        self._split()
        act = self.active()
        d = z.size
        parts = {}
        for c in act:
            h, H, Rd, ok = obs.linearize(self.m[c][None])
            R = np.diag(Rd[0])
            nu = obs.residual(z, h[0])
            S = _sym(H[0] @ self.P[c] @ H[0].T + R) if ok[0] else R
            parts[c] = (nu, S, H[0], R, bool(ok[0]))
        nu = sum(self.w[c] * parts[c][0] for c in act)
        S = _sym(sum(self.w[c] * (parts[c][1] + np.outer(parts[c][0] - nu, parts[c][0] - nu))
                     for c in act))
        defined = any(parts[c][4] for c in act)
        status, nis, _ = judge_innovations(nu[None].copy(), S[None].copy(),
                                           np.array([defined]), np.array([True]), self.gate)
        if status[0] != APPLIED:
            self.w, self.m, self.P = saved
            return int(status[0]), float(nis[0])
        logw = np.full(self.w.size, -np.inf)
        for c in act:
            nu_c, S_c, H, R, ok = parts[c]
            try:
                np.linalg.cholesky(S_c)
            except np.linalg.LinAlgError:
                continue
            logw[c] = np.log(self.w[c]) + scipy.stats.multivariate_normal(
                np.zeros(d), S_c).logpdf(nu_c)
            if ok:
                K = self.P[c] @ H.T @ np.linalg.inv(S_c)
                I_KH = np.eye(self.n) - K @ H
                self.m[c] = self.m[c] + K @ nu_c
                self.P[c] = _sym(I_KH @ self.P[c] @ I_KH.T + K @ R @ K.T)
        if np.isfinite(logw).any():
            e = np.exp(logw - logw.max())
            self.w = e / e.sum()
        heaviest = int(np.argmax(self.w))
        drop = [c for c in self.active() if self.w[c] < spec.prune_weight and c != heaviest]
        if drop:
            self.w[drop] = 0.0
            self.w /= self.w.sum()
        for _ in range(self.w.size - 1):
            best = None
            act = self.active()
            for ai, i in enumerate(act):
                for j in act[ai + 1:]:
                    if not _d2(self.m[i], self.P[i], self.m[j], self.P[j]) <= MERGE_DISTANCE ** 2:
                        continue
                    _, _, Pij = _merged(self.w[i], self.m[i], self.P[i], self.w[j], self.m[j],
                                        self.P[j])
                    ld = [np.linalg.slogdet(M)[1] for M in (Pij, self.P[i], self.P[j])]
                    cost = 0.5 * ((self.w[i] + self.w[j]) * ld[0] - self.w[i] * ld[1]
                                  - self.w[j] * ld[2])
                    if best is None or cost < best[0]:
                        best = (cost, i, j)
            if best is None:
                break
            _, i, j = best
            self.w[i], self.m[i], self.P[i] = _merged(self.w[i], self.m[i], self.P[i],
                                                      self.w[j], self.m[j], self.P[j])
            self.w[j] = 0.0
            self.merges += 1
        return int(status[0]), float(nis[0])

    def ambiguous(self):
        act = self.active()
        mode = {c: c for c in act}

        def root(c):
            while mode[c] != c:
                c = mode[c]
            return c

        for ai, i in enumerate(act):
            for j in act[ai + 1:]:
                if _d2(self.m[i], self.P[i], self.m[j], self.P[j]) <= MODE_DISTANCE ** 2:
                    mode[max(root(i), root(j))] = min(root(i), root(j))
        weights = {}
        for c in act:
            weights[root(c)] = weights.get(root(c), 0.0) + self.w[c]
        mw = sorted(weights.values(), reverse=True)
        return len(mw) > 1 and mw[1] >= AMBIGUITY_WEIGHT

    def moments(self):
        act = self.active()
        x = sum(self.w[c] * self.m[c] for c in act)
        P = sum(self.w[c] * (self.P[c] + np.outer(self.m[c] - x, self.m[c] - x)) for c in act)
        return x, _sym(P)


def test_batched_gsf_equals_the_per_component_reference_loop():
    p = load_scenario("paper_range").validate()
    motion, obs, Q = p.motion(), p.observation(), p.process_noise
    spec, gate, N = check_filter("gsf", max_components=6), 0.999, 24
    rng = np.random.default_rng(5)
    X0 = rng.multivariate_normal(p.start_mean, p.initial_covariance, size=N)
    batch = GaussianSumBatch(motion, obs, p.start_mean, p.initial_covariance, Q, gate, spec,
                             runs=N)
    refs = [ReferenceGSF(motion, obs, p.start_mean, p.initial_covariance, Q, spec, gate)
            for _ in range(N)]
    X, statuses = X0, []
    for u in p.initial_guess():
        X = X + u + rng.multivariate_normal(np.zeros(2), Q, size=N)
        Z = obs.values(X) + rng.normal(size=(N, 2)) * np.sqrt(p.measurement_noise)
        Z[0] += 3.0  # an outlier: gated, the split undone
        U = np.tile(u, (N, 1))
        batch.predict(U)
        out = batch.update(Z)
        for i, ref in enumerate(refs):
            ref.predict(U[i])
            status, nis = ref.update(Z[i])
            assert out.status[i] == status
            np.testing.assert_allclose(out.nis[i], nis, rtol=1e-12)
            np.testing.assert_allclose(batch.weights[i], ref.w, rtol=0, atol=1e-12)
            act = ref.w > 0
            np.testing.assert_allclose(batch.means[i, act], ref.m[act], rtol=0, atol=1e-12)
            np.testing.assert_allclose(batch.covariances[i, act], ref.P[act], rtol=0,
                                       atol=1e-12)
            x, P = ref.moments()
            np.testing.assert_allclose(batch.x[i], x, rtol=0, atol=1e-12)
            np.testing.assert_allclose(batch.P[i], P, rtol=0, atol=1e-12)
            assert bool(out.ambiguous[i]) == ref.ambiguous()
        statuses.append(out.status.copy())
    # the case exercises every branch: splits, merges, prunes, a gated run, ambiguity
    assert sum(r.splits for r in refs) > 10 and sum(r.merges for r in refs) > 5
    assert np.any(np.array(statuses) != APPLIED)
    assert batch.component_counts.max() > 2 and batch.ambiguous.any()
