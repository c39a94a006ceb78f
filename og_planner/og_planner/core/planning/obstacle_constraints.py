"""Chance constraints that keep every planned belief clear of the obstacles, with exact Jacobians.

At every step ``t = 1..K`` and obstacle ``o`` of the problem's
:class:`~og_planner.core.models.obstacles.ObstacleMap` the planned position ``p_t`` (the
nominal path) and the planned spread ``S_t`` of the TRUE position around it must satisfy
(``docs/OBSTACLES.md``; Blackmore, Ono & Williams 2011, the linearized chance constraint)::

    g = n . (p - q) - rho - r - kappa sqrt(n^T S n) >= 0,   kappa = Phi^-1(1 - delta / M)

with the separating half-plane of the obstacle at ``p`` (unit normal ``n``, through ``q``):

    disc o (centre c, radius rho):  q = c,  n = (p - c) / ||p - c||                 (eq. OC-1)
    convex polygon o (rho = 0), q the nearest point of the polygon to p:            (eq. OC-2)
        on the interior of face j:  n = a_j, n . (p - q) = a_j . p - b_j  (the face form)
        at a corner v:              n = (p - v) / ||p - v||  (a disc of radius 0)

``r`` is the robot's radius, ``delta`` the problem's ``collision_probability`` and ``M`` the
number of obstacles (uniform risk allocation ``delta / M`` per obstacle, Boole's
inequality, eq. OC-3).  Why it bounds the risk: the half-plane beyond the tangent at ``q``
(shifted out by ``r``) holds the whole inflated obstacle (it is convex), and the robot's
position ``x ~ N(p, S)`` crosses it with probability ``Phi(-(n . (p - q) - rho - r) /
sqrt(n^T S n))``, which ``g >= 0`` keeps below ``delta / M``.  Summed over the obstacles,
the probability of a collision at step ``t`` is at most ``delta``.  The values are in metres
(no further scaling: SLSQP and the interior point see them as they are).

The polygon's half-plane (a deviation from the design note's "max over faces", reported):
where the nearest point lies on a face, ``g`` is exactly the face form
``a_j . p - b_j - r - kappa sqrt(a_j^T S a_j)``; near a corner the max over the faces is
not differentiable (on the corner's bisector) and more conservative than needed, so the
corner's own half-plane (the tangent of the polygon at the corner, a disc of radius 0) is
used: ``n`` and ``n . (p - q)`` (the Euclidean distance to a convex set) are continuously
differentiable outside the polygon, so ``g`` is C^1 there; its curvature jumps between a
face (0) and a corner (``1 / ||p - v||``).  A log-sum-exp smooth max would not be
conservative, a shifted one gives away ``log(V) / beta`` metres everywhere.  Inside a
polygon (infeasible anyway) the face of the largest margin is used (``g < 0``).

The constraints hold at the steps: a step longer than an obstacle's inflated thickness
(``2 (r + kappa sigma)`` plus the wall) can jump a thin wall; keep ``r_u dt`` below it or
sample the obstacles finer than the steps (``docs/OBSTACLES.md``).

The spread.  ``S_t = (P^+_t + D^+_t)[:2, :2]`` is the closed-loop spread of the
linearized loop that executes the plan (eqs. LA-1..LA-7 of
:mod:`og_planner.core.planning.lin_aware`, with the nominal information
``J_t = H_t^T R_t^{-1} H_t`` of T-LQG at ``x^p_t``): ``P^+_t`` the estimation error of the
Kalman recursion of eq. (riccati)
(:func:`~og_planner.core.planning.riccati.covariance_evolution`, called, not re-written),
``D^+_t`` the spread of the estimate around the nominal under the tracker's LQR feedback
(:class:`~og_planner.core.planning.feedback.LQRRecursion`)::

    D^-_t = F_{t-1} D^+_{t-1} F_{t-1}^T,  F_t = A_t - B_t L_t,  D^+_0 = 0          (eq. LA-2)
    D^+_t = D^-_t + P^-_t - P^+_t                                                   (eq. LA-7)

so that ``P^+_t + D^+_t = P^-_t + D^-_t``: the measurement at ``t`` moves the estimate,
not the true state.  The same spread serves every objective (a property of the path, not
of the objective); ``lin_aware`` plans with a larger spread of its own (its information
over the spread is smaller than the nominal one), see ``docs/OBSTACLES.md``.

Derivatives: forward mode, with tangents for all ``N = K n_u`` controls at once (leading
array axis): the rollout ``xdot_{t+1} = A_t xdot_t + B_t udot_t``, the Jacobians
``A_t, B_t, G_t`` through their derivatives in ``(x_t, u_t)`` (read off
:meth:`~og_planner.core.models.motion_model.MotionModel.jacobian_vjp` with unit seeds,
so any motion model that implements it is supported), the information
``Jdot = sym2(Hdot^T R^-1 H) - H^T R^-1 Rdot R^-1 H``, the Kalman update
``P^+dot = T P^-dot T^T - P^+ Jdot P^+`` (``T = I - K_t H_t``), the LQR gains
(:meth:`~og_planner.core.planning.feedback.LQRRecursion.jvp`) and eq. LA-2.  For identity
dynamics (the single integrator) ``F_t`` is constant and only the information carries
tangents.  O(K N n^3) per Jacobian.  Values and Jacobians are cached for the last ``z``.

No rclpy import here (numpy and scipy only).
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np
from scipy.special import ndtr

from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.feedback import (
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    LQRRecursion,
    resolve_weight,
)
from og_planner.core.planning.gramian import information_rows
from og_planner.core.planning.riccati import covariance_evolution

__all__ = ["ObstacleConstraints"]


#: Largest ``K n^2`` for which identity dynamics keep the ``(K n^2)^2`` propagator of
#: eq. LA-2 (8 MB); longer horizons run the recursion step by step.
_PROPAGATOR_MAX = 1024


def _sym2(X: np.ndarray) -> np.ndarray:
    """``X + X^T`` over the last two axes."""
    return X + np.swapaxes(X, -1, -2)


def _vec_kron(M: np.ndarray) -> np.ndarray:
    """``kron(M_t, M_t)^T`` for (K, n, n): row-major ``vec(M X M^T) = vec(X) @ kron^T``."""
    K, n = M.shape[0], M.shape[1]
    return np.einsum("tij,tkl->tikjl", M, M).reshape(K, n * n, n * n).transpose(0, 2, 1)


class ObstacleConstraints:
    """The chance constraints of eqs. OC-1..OC-3 for one problem, their Jacobian and Hessian.

    Parameters
    ----------
    problem : PlanningProblem
        Validated problem with obstacles (an empty map gives ``M = 0`` constraints a step).
    lqr_state_weight, lqr_control_weight : sequence of float, optional
        The tracker's LQR weights (default: the tracker's and the Monte Carlo's defaults).

    Attributes
    ----------
    K, M, N : int
        Steps, obstacles, decision variables ``K n_u``.
    size : int
        ``K M``: constraint ``t * M + o`` (row-major ``(K, M)``) is step ``t + 1``, obstacle
        ``o``.
    """

    def __init__(self, problem: PlanningProblem,
                 lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                 lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT) -> None:
        self.map = omap = problem.obstacle_map()
        self.motion = motion = problem.motion()
        self.obs = problem.observation()
        self.K = K = int(problem.horizon)
        self.n = n = motion.n_x
        self.n_u = motion.n_u
        self.N = K * self.n_u
        self.M = M = len(omap.obstacles)
        self.size = K * M
        self.kappa = omap.quantile
        self.radius = omap.robot_radius
        self.x0 = np.array(problem.start_mean, dtype=float)
        self.P0 = 0.5 * (problem.initial_covariance + problem.initial_covariance.T)
        self.Sw = 0.5 * (problem.process_noise + problem.process_noise.T)
        self.Wx = resolve_weight(lqr_state_weight, n, "lqr_state_weight")
        self.Wu = resolve_weight(lqr_control_weight, self.n_u, "lqr_control_weight")
        self.identity = bool(getattr(motion, "identity_dynamics", False))
        if self.identity:
            eye = np.eye(n)
            self._lqr = LQRRecursion([eye] * K, [eye] * K, self.Wx, self.Wu)
            self._F = F = eye - self._lqr.gains  # F_t = A - B L_t, independent of the plan
            self._Phi = self._propagator(F) if K * n * n <= _PROPAGATOR_MAX else None
        # discs
        self._dc, self._drho, self._down = omap.discs
        # polygons: faces padded to (polygons, V_max) (-inf margins on the padding)
        poly = [i for i, o in enumerate(omap.obstacles) if i not in set(self._down.tolist())]
        self._pown = np.array(poly, dtype=int)
        vmax = max([omap.obstacles[i].offsets.size for i in poly], default=1)
        self._pa = np.zeros((len(poly), vmax, 2))
        self._pb = np.zeros((len(poly), vmax))
        self._pv = np.zeros((len(poly), vmax, 2))  # vertices
        self._pe = np.zeros((len(poly), vmax, 2))  # edges vertices[j + 1] - vertices[j]
        self._pvalid = np.zeros((len(poly), vmax), dtype=bool)
        for k, i in enumerate(poly):
            o = omap.obstacles[i]
            V = o.offsets.size
            self._pa[k, :V], self._pb[k, :V], self._pvalid[k, :V] = o.normals, o.offsets, True
            self._pv[k, :V] = o.vertices
            self._pe[k, :V] = np.roll(o.vertices, -1, axis=0) - o.vertices
            self._pe[k, V:] = 1.0  # padding: any non-zero edge (masked out)
        self._ee = (self._pe ** 2).sum(axis=2)
        self._Ud: Optional[np.ndarray] = None  # the control tangents (built on first use)
        self._Xd: Optional[np.ndarray] = None  # the rollout's tangents for A = B = I
        self._z: Optional[np.ndarray] = None
        self._jz: Optional[np.ndarray] = None
        self.n_evals = 0
        self.n_jacobians = 0

    @staticmethod
    def _propagator(F: np.ndarray) -> np.ndarray:
        """Eq. LA-2 as one linear map: ``vec(D^+) = vec(P^- - P^+) @ Phi`` over all steps.

        ``D^+_t = sum_{s <= t} F_{t-1} .. F_s (P^-_s - P^+_s) (..)^T``; block ``(s, t)`` of
        ``Phi`` (``(K n^2, K n^2)``, block upper triangular) is ``KF_s KF_{s+1} .. KF_{t-1}``
        with ``KF_r = kron(F_r, F_r)^T`` (row vectors).  For identity dynamics ``F_t`` does
        not depend on the plan, so ``Phi`` is built once.
        """
        K, n = F.shape[0], F.shape[1]
        nn = n * n
        KF = _vec_kron(F)
        Phi = np.zeros((K, nn, K, nn))
        for t in range(K):
            Phi[t, :, t, :] = np.eye(nn)
            if t:
                Phi[:t, :, t, :] = Phi[:t, :, t - 1, :] @ KF[t]
        return Phi.reshape(K * nn, K * nn)

    # ------------------------------------------------------------------ forward
    def _cached(self, z: np.ndarray, ref: Optional[np.ndarray]) -> bool:
        return ref is not None and z.shape == ref.shape and z.tobytes() == ref.tobytes()

    def _forward(self, z: np.ndarray) -> None:
        """Nominal path, spread ``S_t`` and the constraint values at ``z`` (cached)."""
        z = np.asarray(z, dtype=float)
        if self._cached(z, self._z):
            return
        K, n = self.K, self.n
        U = z.reshape(K, self.n_u)
        X = self.motion.rollout(self.x0, U)
        ev = covariance_evolution(self.motion, self.obs, X, U, self.P0, self.Sw)
        A, B, G = self.motion.jacobians(X, U)
        if self.identity:
            lqr, F = self._lqr, np.broadcast_to(self._F, (K, n, n))
        else:
            lqr = LQRRecursion(A, B, self.Wx, self.Wu)
            F = A - B @ lqr.gains
        Dp = np.zeros((K + 1, n, n))
        if self.identity and self._Phi is not None:  # eqs. LA-2 and LA-7 at once
            Dp[1:] = ((ev.P_prior[1:] - ev.P_post[1:]).reshape(-1) @ self._Phi).reshape(K, n, n)
        else:
            for t in range(1, K + 1):  # eqs. LA-2 and LA-7
                Dp[t] = F[t - 1] @ Dp[t - 1] @ F[t - 1].T + ev.P_prior[t] - ev.P_post[t]
                Dp[t] = 0.5 * (Dp[t] + Dp[t].T)
        S = (ev.P_post[1:] + Dp[1:])[:, :2, :2]
        self.X, self.U, self.evolution, self.A, self.B, self.G = X, U, ev, A, B, G
        self.lqr, self.F, self.D_post, self.S = lqr, F, Dp, S
        self._values()
        self._z = np.array(z, copy=True)
        self._jz = None
        self.n_evals += 1

    def _values(self) -> None:
        """Eqs. OC-1/OC-2 at the cached path: ``self.g`` (K, M) and the pieces of the Jacobian.

        Every obstacle at every step is reduced to its separating half-plane: the unit
        normal ``n`` (K, M, 2), the distance ``d`` (K, M) of ``p_t`` beyond the obstacle along
        ``n`` and the curvature ``k`` (K, M) of ``d`` (``1 / ||p - q||`` where ``n`` turns
        with ``p``: discs and polygon corners; 0 on a face).
        """
        K, kappa, r = self.K, self.kappa, self.radius
        p, S = self.X[1:, :2], self.S
        nv = np.zeros((K, self.M, 2))
        d = np.zeros((K, self.M))
        k = np.zeros((K, self.M))
        # discs: n = (p - c) / ||p - c||
        rel = p[:, None, :] - self._dc[None]  # (K, D, 2)
        dist = np.hypot(rel[..., 0], rel[..., 1])
        nv[:, self._down] = rel / dist[..., None]
        d[:, self._down] = dist - self._drho
        k[:, self._down] = 1.0 / dist
        if self._pown.size:
            nv[:, self._pown], d[:, self._pown], k[:, self._pown] = self._nearest(p)
        Sn = nv @ S  # (K, M, 2); S symmetric
        sd = np.sqrt((nv * Sn).sum(axis=2))
        self.g = d - r - kappa * sd
        self._geo = (nv, d, k, Sn, sd)

    def _nearest(self, p: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(n, d, k)`` of eq. OC-2 for every polygon at the points ``p`` (K, 2).

        Outside: the nearest point ``q`` of the polygon; on the interior of face ``j``,
        ``n = a_j``, ``d = a_j . p - b_j`` (the face form of the contract), ``k = 0``; at a
        corner ``v``, ``n = (p - v) / ||p - v||``, ``d = ||p - v||``, ``k = 1 / d`` (a disc of
        radius 0).  Inside (infeasible anyway): the face of the largest margin (``d < 0``).
        """
        rel = p[:, None, None, :] - self._pv[None]  # (K, P, V, 2)
        tpar = np.clip((rel * self._pe).sum(axis=3) / self._ee, 0.0, 1.0)
        gap = rel - tpar[..., None] * self._pe
        gd = np.where(self._pvalid, np.hypot(gap[..., 0], gap[..., 1]), np.inf)
        j = np.argmin(gd, axis=2)[..., None]  # (K, P, 1)
        dist = np.take_along_axis(gd, j, axis=2)[..., 0]
        tj = np.take_along_axis(tpar, j, axis=2)[..., 0]
        gj = np.take_along_axis(gap, j[..., None], axis=2)[:, :, 0]
        margin = np.where(self._pvalid, np.einsum("tpvi,pvi->tpv", rel, self._pa), -np.inf)
        jf = np.argmax(margin, axis=2)[..., None]
        depth = np.take_along_axis(margin, jf, axis=2)[..., 0]
        P = self._pown.size
        a_in = self._pa[np.arange(P)[None], jf[..., 0]]  # the deepest face's normal
        a_on = self._pa[np.arange(P)[None], j[..., 0]]  # the nearest face's normal
        corner = (tj <= 0.0) | (tj >= 1.0)
        inside = depth < 0.0
        safe = np.where(dist > 0.0, dist, 1.0)
        n = np.where(inside[..., None], a_in,
                     np.where(corner[..., None], gj / safe[..., None], a_on))
        on_face = np.take_along_axis(margin, j, axis=2)[..., 0]  # a_j . p - b_j
        d = np.where(inside, depth, np.where(corner, dist, on_face))
        k = np.where(corner & ~inside, 1.0 / safe, 0.0)
        return n, d, k

    def values(self, z: np.ndarray) -> np.ndarray:
        """Constraint values ``g`` [m] at ``z`` (K n_u,), shape ``(K M,)``; feasible: ``>= 0``."""
        self._forward(z)
        return self.g.reshape(-1).copy()

    # ----------------------------------------------------------------- tangents
    def _jacobian_derivatives(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``dA_t, dB_t, dG_t`` in ``(x_t, u_t)``: shapes (K, n, n, n + n_u), ... (unit seeds)."""
        K, n, n_u = self.K, self.n, self.n_u
        X, U, motion = self.X, self.U, self.motion
        n_w = self.G.shape[2]
        out = []
        for shape, slot in (((n, n), 0), ((n, n_u), 2), ((n, n_w), 1)):
            D = np.empty((K,) + shape + (n + n_u,))
            for i in range(shape[0]):
                for k in range(shape[1]):
                    seed = np.zeros((K,) + shape)
                    seed[:, i, k] = 1.0
                    args = [None, None, None]
                    args[slot] = seed
                    xb, ub = motion.jacobian_vjp(X, U, args[0], args[1], args[2])
                    D[:, i, k, :n], D[:, i, k, n:] = xb, ub
            out.append(D)
        return out[0], out[1], out[2]

    def _tangents(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the tangents of ``p_t`` (K, N, 2) and ``S_t`` (K, N, 2, 2), ``t = 1..K``."""
        K, n, N = self.K, self.n, self.N
        A, B, G, ev = self.A, self.B, self.G, self.evolution
        if self._Ud is None:  # unit vectors: O(K N) memory, as every tangent here
            self._Ud = np.zeros((K, N, self.n_u))
            for t in range(K):
                self._Ud[t, t * self.n_u: (t + 1) * self.n_u] = np.eye(self.n_u)
        Ud = self._Ud
        # the rollout: xdot_{t+1} = A_t xdot_t + B_t udot_t (a constant sum for A = B = I)
        if self.identity:
            if self._Xd is None:
                self._Xd = np.concatenate((np.zeros((1, N, n)), np.cumsum(Ud, axis=0)))
            Xd = self._Xd
        else:
            Xd = np.zeros((K + 1, N, n))
            for t in range(K):
                Xd[t + 1] = Xd[t] @ A[t].T + Ud[t] @ B[t].T
        # the information J_t = H^T R^-1 H at x^p_t and its tangents
        Hp, Hess, R, dR = self.obs.derivatives(self.X[1:])
        H = information_rows(self.obs, Hp, n)  # (K, n_z, m)
        m = H.shape[-1]
        pd = Xd[1:, :, :2]
        HW = H / R[..., None]  # (K, n_z, m)
        # Jdot is linear in pdot: Jdot = sum_i pdot_i dJ/dp_i, with (Hess_i: d H / d p_i)
        # dJ/dp_i = sym2(Hess_i^T R^-1 H) - H^T R^-1 diag(dR_i) R^-1 H
        dJ = np.zeros((K, 2, n, n))
        for i in range(2):
            Y = np.swapaxes(Hess[..., i], 1, 2) @ HW  # (K, 2, m)
            dJ[:, i, :2, :m] = Y
            dJ[:, i, :m, :2] += np.swapaxes(Y, 1, 2)
            if self.obs.has_noise_gradient:
                dJ[:, i, :m, :m] -= np.swapaxes(HW * dR[..., i, None], 1, 2) @ HW
        if not self.identity:
            dA, dB, dG = self._jacobian_derivatives()
            XU = np.concatenate((Xd[:K], Ud), axis=2)  # (K, N, n + n_u)
            Ad = np.einsum("tijk,tNk->tNij", dA, XU)
            Bd = np.einsum("tijk,tNk->tNij", dB, XU)
            Gd = np.einsum("tijk,tNk->tNij", dG, XU)
            Ld = self.lqr.jvp(Ad, Bd)
            L = self.lqr.gains
        Pp, Dp, F = ev.P_post, self.D_post, np.asarray(self.F)
        T = np.eye(n) - np.array(ev.gains) @ np.array(ev.H)  # (I + P^- J)^-1 = I - K H
        # the driving terms of the tangent recursion, batched over t (index t - 1)
        # - P^+ Jdot P^+ = - sum_i pdot_i P^+ dJ/dp_i P^+ (row-major vec)
        dJP = -(Pp[1:, None] @ dJ @ Pp[1:, None]).reshape(K, 2, n * n)
        drive_P = pd @ dJP  # (K, N, n^2)
        drive_Pm = drive_D = None
        if not self.identity:  # eqs. LA-1 and LA-2 through A_t, G_t, B_t and L_t
            L = self.lqr.gains
            drive_Pm = (_sym2(Ad @ (Pp[:-1] @ np.swapaxes(A, 1, 2))[:, None])
                        + _sym2(Gd @ (self.Sw @ np.swapaxes(G, 1, 2))[:, None]))
            Fd = Ad - Bd @ L[:, None] - B[:, None] @ Ld
            drive_D = _sym2(Fd @ (Dp[:-1] @ np.swapaxes(F, 1, 2))[:, None])
        # row-major vec: vec(M X M^T) = kron(M, M) vec(X); the recursion is linear in the
        # tangents, one (N, n^2) x (n^2, n^2) product per term and step
        nn = n * n
        KT = _vec_kron(T)
        pos = np.array([0, 1, n, n + 1])  # the position block in vec form
        if self.identity and self._Phi is not None:
            # P^-dot_t = P^+dot_{t-1}; D^+dot = vec(P^-dot - P^+dot) @ Phi (eq. LA-2 at once)
            Pall = np.empty((K + 1, N, nn))
            Pall[0] = 0.0
            for t in range(K):
                Pall[t + 1] = Pall[t] @ KT[t] + drive_P[t]
            delta = np.swapaxes(Pall[:-1] - Pall[1:], 0, 1).reshape(N, K * nn)
            Dall = np.swapaxes((delta @ self._Phi).reshape(N, K, nn), 0, 1)
            return pd, (Pall[1:] + Dall)[..., pos].reshape(K, N, 2, 2)
        KF = _vec_kron(F)
        KA = None if self.identity else _vec_kron(A)
        Pd = np.zeros((N, nn))  # tangents of P^+_{t-1}
        Dd = np.zeros((N, nn))  # tangents of D^+_{t-1}
        Sd = np.empty((K, N, 4))
        for t in range(K):
            if KA is None:
                Pmd = Pd
                Dmd = Dd @ KF[t]
            else:
                Pmd = Pd @ KA[t] + drive_Pm[t].reshape(N, nn)
                Dmd = Dd @ KF[t] + drive_D[t].reshape(N, nn)
            Pd_new = Pmd @ KT[t] + drive_P[t]
            Dd = Dmd + Pmd - Pd_new
            Pd = Pd_new
            Sd[t] = (Pmd + Dmd)[:, pos]  # P^+ + D^+ = P^- + D^-
        Sd = Sd.reshape(K, N, 2, 2)
        return pd, Sd

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """Exact Jacobian of :meth:`values` at ``z``, shape ``(K M, K n_u)`` (cached)."""
        self._forward(z)
        if self._jz is not None:
            return self._jac.copy()
        K, N, kappa = self.K, self.N, self.kappa
        pd, Sd = self._tangents()
        self._pd = pd
        pdT, SdT = np.swapaxes(pd, 1, 2), np.swapaxes(Sd.reshape(K, N, 4), 1, 2)
        nv, _, k, Sn, sd = self._geo
        # dg/dp = n - kappa (d n / d p)^T S n / sqrt(n^T S n), d n / d p = k (I - n n^T)
        proj = Sn - (nv * Sn).sum(axis=2)[..., None] * nv  # (I - n n^T) S n
        gp = nv - (kappa * k / sd)[..., None] * proj
        gS = -(0.5 * kappa / sd)[..., None, None] * (nv[..., :, None] * nv[..., None, :])
        jac = gp @ pdT + gS.reshape(K, -1, 4) @ SdT  # (K, M, N)
        self._jac = jac.reshape(K * self.M, N)
        self._jz = self._z
        self.n_jacobians += 1
        return self._jac.copy()

    def hessian(self, z: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``sum_i lam_i Hess g_i`` of the mean-dependent part, shape ``(K n_u, K n_u)``.

        What is kept: the second derivative of the distance ``||p_t - q||`` to a disc's
        centre or a polygon's nearest corner (``(I - n n^T) / ||p - q||``; a face is linear
        in ``p``, its Hessian zero) through the rollout's first derivatives (exact for the
        single integrator, whose rollout is linear).  What is left out: every second
        derivative through the spread ``S_t`` (the ``kappa sqrt(.)`` terms, including their
        dependence on ``n``) and the rollout's own curvature (the unicycle).  The interior
        point adds a symmetric-rank-one estimate of the left-out part
        (:meth:`~og_planner.core.planning.ball_constraints.BallConstraints.hess`); its line
        search is on the true values.

        Parameters
        ----------
        z : ndarray, shape (K n_u,)
        lam : ndarray, shape (K M,)
            Multipliers of :meth:`values`.
        """
        self.jacobian(z)
        nv, _, k, _, _ = self._geo
        w = np.asarray(lam, dtype=float).reshape(self.K, self.M) * k
        C = -np.swapaxes(nv * w[..., None], 1, 2) @ nv  # - sum_o w n n^T, (K, 2, 2)
        C[:, 0, 0] += w.sum(axis=1)
        C[:, 1, 1] += w.sum(axis=1)
        pd = self._pd
        left = np.swapaxes(pd @ C, 0, 1).reshape(self.N, -1)
        return left @ np.swapaxes(pd, 0, 1).reshape(self.N, -1).T

    # ------------------------------------------------------------------ report
    def collision_bounds(self, z: np.ndarray) -> np.ndarray:
        """Return the planned bound on the collision probability per step ``t = 1..K`` (K,).

        ``sum_o Phi(-(d_o - r) / sigma_o)`` over the obstacles, with the distance ``d_o``
        beyond the obstacle and the spread ``sigma_o = sqrt(n^T S n)`` along the normal of
        eqs. OC-1/OC-2: the Gaussian probability of crossing each obstacle's separating
        half-plane, summed (Boole).  At most ``delta`` where every constraint holds.
        """
        self._forward(z)
        _, d, _, _, sd = self._geo
        total = ndtr(-(d - self.radius) / sd).sum(axis=1)
        return total
