"""Primal-dual interior-point Newton method with exact Hessians (feasible iterates).

Used by :mod:`og_planner.core.optimizer` for Problem 3 (T-LQG) when the
exact Hessian is available (2-D single integrator, the paper's setting).
It solves::

    min f(z)   s.t.  c_i(z) >= 0   (i = 1..m)

for constraints that are quadratic along any line (``c_i(z + a d)`` is a
quadratic in ``a`` with known curvature), which holds for the control
balls ``1 - ||u_t||^2 / r_u^2`` and the goal ball
``1 - ||x_K - x_g||^2 / r_g^2`` of the single integrator.

Each iteration solves the primal-dual Newton system of the barrier problem
``min f - mu sum log c_i`` (IPOPT's formulation without slacks, see
Waechter & Biegler 2006)::

    (H_f - sum_i lam_i H_{c_i} + A^T diag(lam / c) A) dz = -(grad f - A^T mu / c)
    dlam = mu / c - lam - diag(lam / c) A dz

with inertia correction (``+ delta I`` until the Cholesky factorization
succeeds), the exact fraction-to-the-boundary rule on ``c`` (roots of the
quadratics) and on ``lam``, a second-order correction of the step when the
constraints' curvature cuts it (:func:`_second_order_correction`; iterates
that slide along a curved boundary, such as a control at ``||u_t|| = r_u``,
otherwise crawl with tiny steps), an Armijo backtracking line search on the
barrier function, and the superlinear barrier update
``mu <- max(mu_min, min(kappa_mu mu, mu^theta))`` once the barrier
problem is solved to ``kappa_eps mu``.  The dense Newton system costs
O(N^3) with ``N = K n_u`` (N = 320 for K = 160: about a millisecond).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from scipy.linalg import lapack

__all__ = ["IPMResult", "ipm_solve"]

_potrf, _potrs = lapack.dpotrf, lapack.dpotrs


@dataclass
class IPMResult:
    """Outcome of :func:`ipm_solve`.

    Attributes
    ----------
    z : ndarray
        Final iterate (strictly feasible).
    lam : ndarray
        Final multipliers.
    status : str
        ``"converged"``, ``"iteration_limit"``, ``"time_limit"`` or ``"failed"``.
    message : str
    iterations : int
    kkt_error : float
        Scaled first-order error ``E_0`` at ``z``.
    corrections : int
        Iterations that took the second-order-corrected arc.
    """

    z: np.ndarray
    lam: np.ndarray
    status: str
    message: str
    iterations: int
    kkt_error: float
    corrections: int = 0


def _boundary_step(c: np.ndarray, b: np.ndarray, d: np.ndarray, tau: float) -> float:
    """Largest ``a in (0, 1]`` with ``c + a b + a^2 d >= (1 - tau) c`` for all entries.

    Each entry needs ``q(a) = d a^2 + b a + tau c >= 0`` on ``[0, a]`` with
    ``q(0) > 0``; the bound is the smallest positive root of ``q`` (computed
    with the cancellation-free formulas ``q_r = -(b + sign(b) sqrt(disc)) / 2``,
    roots ``q_r / d`` and ``tau c / q_r``).
    """
    alpha = 1.0
    for di, bi, ci in zip(d.tolist(), b.tolist(), (tau * c).tolist()):
        disc = bi * bi - 4.0 * di * ci
        if disc < 0.0:
            continue  # q > 0 everywhere
        qr = -0.5 * (bi + math.copysign(math.sqrt(disc), bi))
        if di != 0.0:
            r = qr / di
            if 0.0 < r < alpha:
                alpha = r
        if qr != 0.0:
            r = ci / qr
            if 0.0 < r < alpha:
                alpha = r
    return alpha


def _value(fun: Callable[[np.ndarray], float], z: np.ndarray) -> float:
    """``fun(z)``, or ``inf`` where the objective is undefined (e.g. a path through a landmark)."""
    try:
        return fun(z)
    except (ArithmeticError, ValueError):  # ValueError covers ObservationSingularityError
        return np.inf


def _second_order_correction(z, c, dz, curv, A, sig, chol, tau, fun, cons, mu, phi_accept):
    """Trial point on the corrected arc ``z + dz + s``, or None if it is not acceptable.

    When the fraction-to-the-boundary rule cuts the Newton step it is the
    curvature ``q_i = (1/2) dz^T Hess c_i dz`` of the constraints (``c(z + dz)
    = c + A dz + q``) that brings ``c`` to the boundary, not the linear
    prediction.  The correction ``s`` is the barrier Newton response to that
    constraint shift, ``(W + delta I) s = -A^T diag(lam / c) q``, solved with
    the factorization already at hand; near an active constraint it gives
    ``A s ~ -q`` and so follows the curved boundary (the second-order
    correction of Waechter & Biegler 2006, Sec. 2.4, written for this
    slack-free barrier).  The arc is accepted when it keeps the
    fraction-to-the-boundary ``c(z + dz + s) >= (1 - tau) c`` and satisfies the
    Armijo condition of the full Newton step.

    Returns
    -------
    tuple or None
        ``(z_trial, c_trial, f_trial, step)``.
    """
    s, _ = _potrs(chol, -(A.T @ (sig * curv)), lower=1)
    step = dz + s
    zt = z + step
    ct = cons(zt)
    if not np.all(ct >= (1.0 - tau) * c):
        return None
    ft = _value(fun, zt)
    phit = ft - mu * float(np.log(ct).sum())
    if not (np.isfinite(phit) and phit <= phi_accept):
        return None
    return zt, ct, ft, step


def ipm_solve(
    fun: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    hess: Callable[[np.ndarray], np.ndarray],
    cons: Callable[[np.ndarray], np.ndarray],
    cons_jac: Callable[[np.ndarray], np.ndarray],
    cons_hess: Callable[[np.ndarray], np.ndarray],
    cons_curv: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 200,
    deadline: Optional[float] = None,
    mu0: float = 0.1,
    acceptable_tol: float = 1e-6,
    acceptable_iter: int = 15,
    second_order_correction: bool = True,
    stall_iter: int = 100,
) -> IPMResult:
    """Solve ``min f(z) s.t. c(z) >= 0`` from a strictly feasible ``z0``.

    Parameters
    ----------
    fun, grad, hess : callables
        Objective, its gradient and exact Hessian.
    cons, cons_jac : callables
        ``c(z)`` (m,) and its Jacobian (m, N).
    cons_hess : callable
        ``lam -> sum_i lam_i Hess c_i`` (N, N) (constant Hessians).
    cons_curv : callable
        ``d -> (1/2) d^T Hess c_i d`` for each ``i`` (m,).
    z0 : ndarray
        Strictly feasible start (``c(z0) > 0``).
    tol : float
        Tolerance on the scaled KKT error.
    max_iter : int
    deadline : float, optional
        ``time.perf_counter()`` value after which to stop.
    mu0 : float
        Initial barrier parameter.
    acceptable_tol, acceptable_iter : float, int
        IPOPT's acceptable-point test: stop as converged when the KKT error
        stays ``<= acceptable_tol`` for ``acceptable_iter`` consecutive
        iterations without reaching ``tol`` (degenerate problems whose error
        stalls at round-off; the message says so).
    stall_iter : int
        Give up (status ``"failed"``, message ``"stalled: ..."``) when the KKT
        error has not fallen 10x below its best in this many iterations; 0
        disables the test.  :func:`~og_planner.core.optimizer.plan` then
        continues with SLSQP from the last iterate.  (50 also stopped problems
        that went on to converge; 100 did not, on 300 random problems.)
    second_order_correction : bool
        Try the corrected arc of :func:`_second_order_correction` when the
        fraction-to-the-boundary rule cuts the Newton step (default; off only
        to measure its effect).

    Returns
    -------
    IPMResult
    """
    # IPOPT defaults (Waechter & Biegler 2006, Sec. 3.1 and eq. 16)
    kappa_eps, kappa_mu, theta_mu, kappa_sigma = 10.0, 0.2, 1.5, 1e10
    mu_min = tol / 10.0
    z = np.array(z0, dtype=float)
    c = cons(z)
    if np.any(c <= 0.0):
        return IPMResult(z, np.zeros_like(c), "failed", "start is not strictly feasible", 0, np.inf)
    m = c.size
    N = z.size
    mu = mu0
    lam = mu / c
    f = fun(z)
    delta_last = 0.0
    err0 = np.inf
    n_soc = 0
    n_acceptable = 0
    stall_ref, stall_it = np.inf, 0
    for it in range(max_iter + 1):
        if deadline is not None and time.perf_counter() > deadline:
            return IPMResult(z, lam, "time_limit", "time limit reached", it, err0, n_soc)
        g = grad(z)
        A = cons_jac(z)
        rd = g - A.T @ lam
        s_d = max(100.0, float(np.abs(lam).sum()) / m) / 100.0
        comp = lam * c
        err_d = float(np.abs(rd).max()) / s_d
        err0 = max(err_d, float(np.abs(comp).max()) / s_d)
        if err0 <= tol:
            return IPMResult(z, lam, "converged", f"KKT error {err0:.2g} <= {tol:g}", it, err0,
                             n_soc)
        n_acceptable = n_acceptable + 1 if err0 <= acceptable_tol else 0
        if n_acceptable >= acceptable_iter:
            return IPMResult(z, lam, "converged",
                             f"KKT error <= {acceptable_tol:g} for {acceptable_iter} iterations "
                             f"(acceptable level; {err0:.2g} > tol {tol:g})", it, err0, n_soc)
        if err0 <= stall_ref / 10.0:
            stall_ref, stall_it = err0, it
        elif stall_iter and it - stall_it >= stall_iter:
            return IPMResult(z, lam, "failed",
                             f"stalled: KKT error {err0:.2g}, not 10x below {stall_ref:.2g} "
                             f"in {stall_iter} iterations", it, err0, n_soc)
        if it == max_iter:
            break
        while mu > mu_min and max(err_d, float(np.abs(comp - mu).max()) / s_d) <= kappa_eps * mu:
            mu = max(mu_min, min(kappa_mu * mu, mu**theta_mu))
        Hf = hess(z)
        sig = lam / c
        Wm = Hf - cons_hess(lam)
        Wm += A.T @ (sig[:, None] * A)
        mu_c = mu / c
        rhs = A.T @ mu_c - g
        # inertia correction (IPOPT Alg. IC): W + delta I positive definite
        delta = 0.0
        while True:
            # LAPACK Cholesky (lower triangle; W is symmetric): info > 0 <=> not positive definite
            if delta == 0.0:
                Lw, info = _potrf(Wm, lower=1)
            else:
                Wd = Wm.copy()
                Wd.flat[:: N + 1] += delta
                Lw, info = _potrf(Wd, lower=1, overwrite_a=1)
            if info == 0:
                break
            if info < 0:  # pragma: no cover - invalid argument (never for a finite square W)
                return IPMResult(z, lam, "failed", "Cholesky factorization failed", it, err0)
            if delta == 0.0:
                delta = 1e-4 if delta_last == 0.0 else max(1e-20, delta_last / 3.0)
            else:
                delta *= 100.0 if delta_last == 0.0 else 8.0
            if delta > 1e40:
                return IPMResult(z, lam, "failed", "inertia correction failed", it, err0)
        if delta:
            delta_last = delta
        dz, info = _potrs(Lw, rhs, lower=1)
        Adz = A @ dz
        tau = max(0.99, 1.0 - mu)
        curv = cons_curv(dz)
        a_max = _boundary_step(c, Adz, curv, tau)
        phi0 = f - mu * float(np.log(c).sum())
        dphi = float(-rhs @ dz)
        trial = None
        if a_max < 1.0 and second_order_correction:
            # the curvature of c cuts the Newton step: try the corrected arc first
            trial = _second_order_correction(z, c, dz, curv, A, sig, Lw, tau, fun, cons, mu,
                                             phi0 + 1e-4 * dphi)
        if trial is not None:
            zt, ct, ft, dz_taken = trial
            a = 1.0
            n_soc += 1
        else:
            dz_taken = None
            a = a_max
            accepted = False
            while a > 1e-14:
                zt = z + a * dz
                ct = cons(zt)
                if np.all(ct > 0.0):
                    ft = _value(fun, zt)
                    phit = ft - mu * float(np.log(ct).sum())
                    if np.isfinite(phit) and phit <= phi0 + 1e-4 * a * dphi:
                        accepted = True
                        break
                    if dphi >= 0 and abs(phit - phi0) <= 1e-15 * max(1.0, abs(phi0)):
                        accepted = True  # stationary to round-off
                        break
                a *= 0.5
            if not accepted:
                return IPMResult(z, lam, "failed", "line search failed", it, err0)
        # dual step for the primal step taken (IPOPT: dlam from the same linearization)
        dlam = mu_c - lam - sig * (A @ dz_taken if dz_taken is not None else Adz)
        a_lam = 1.0
        for li, dli in zip(lam.tolist(), dlam.tolist()):
            if dli < 0.0:
                r = -tau * li / dli
                if r < a_lam:
                    a_lam = r
        z, c, f = zt, ct, ft
        lam = lam + a_lam * dlam
        # keep the primal-dual Hessian close to the primal one (IPOPT eq. 16)
        lam = np.minimum(np.maximum(lam, mu / (kappa_sigma * c)), kappa_sigma * mu / c)
    return IPMResult(z, lam, "iteration_limit", f"iteration limit {max_iter} reached", max_iter,
                     err0, n_soc)
