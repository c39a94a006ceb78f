"""Primal-dual interior-point Newton method with exact Hessians (feasible iterates).

Used by :mod:`og_planner.core.planning.optimizer` for Problem 3 (T-LQG) when the
exact Hessian is available (2-D single integrator, the paper's setting).
It solves::

    min f(z)   s.t.  c_i(z) >= 0   (i = 1..m)

for constraints that are quadratic along any line (``c_i(z + a d)`` is a
quadratic in ``a`` with known curvature), which holds for the control
balls ``1 - ||u_t||^2 / r_u^2`` and the goal ball
``1 - ||x_K - x_g||^2 / r_g^2`` of the single integrator, and for *general*
smooth constraints marked as such (``general``: the obstacles' chance constraints of
:mod:`og_planner.core.planning.obstacle_constraints`).  For those the
fraction-to-the-boundary rule is enforced by backtracking on their true values,
``c_i(z + a dz) >= (1 - tau) c_i(z)`` (inside the Armijo line search), and they take no
part in the second-order correction's curvature (its arc must keep their fraction to
the boundary too).  Without general constraints every iterate is the same as before
(the same code path).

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
problem is solved to ``kappa_eps mu``.

The Newton system is an object (:func:`ipm_minimize`'s ``system``):
:class:`DenseNewtonSystem` forms and Cholesky-factors the ``N x N`` matrix (O(N^3), for
small or dense problems such as ``lin_aware``'s quasi-Newton Hessian);
:class:`og_planner.core.planning.stagewise.StagewiseNewtonSystem` solves the same system for T-LQG
by a Riccati recursion in O(K).  One loop serves both.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, NamedTuple, Optional

import numpy as np
from scipy.linalg import lapack

from og_planner.core.models.errors import ProblemError

__all__ = ["IPMOptions", "IPMResult", "ipm_solve", "ipm_minimize", "DenseNewtonSystem",
           "DeadlineError"]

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
    if c.size <= 64:  # a Python loop is faster than numpy calls on a few entries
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
    ci = tau * c
    disc = b * b - 4.0 * d * ci
    ok = disc >= 0.0  # elsewhere q > 0 everywhere
    if not ok.any():
        return 1.0
    b, d, ci = b[ok], d[ok], ci[ok]
    qr = -0.5 * (b + np.copysign(np.sqrt(disc[ok]), b))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.concatenate((np.where(d != 0.0, qr / d, np.inf),
                            np.where(qr != 0.0, ci / qr, np.inf)))
    r = r[(r > 0.0) & (r < 1.0)]
    alpha = float(r.min()) if r.size else 1.0
    return alpha


def _value(fun: Callable[[np.ndarray], float], z: np.ndarray) -> float:
    """``fun(z)``, or ``inf`` where the objective is undefined (e.g. a path through a landmark)."""
    try:
        return fun(z)
    except (ArithmeticError, ValueError):  # ValueError covers ObservationSingularityError
        return np.inf


def _second_order_correction(z, c, dz, curv, system, sig, tau, fun, cons, mu, phi_accept):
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
    s = system.solve(-system.jac_t(sig * curv))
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


class DeadlineError(Exception):
    """Raised inside an iteration (a recursion, a line search) once the deadline has passed."""


class DenseNewtonSystem:
    """Dense Newton system of :func:`ipm_minimize`: ``W = H_f - sum lam_i H_ci + A^T S A``.

    Forms the ``N x N`` matrix and factors ``W + delta I`` with LAPACK's Cholesky (O(N^3)
    time, O(N^2) memory).

    Parameters
    ----------
    hess : callable
        ``z -> H_f(z)`` (N, N), the objective's (exact or approximate) Hessian.
    cons_jac : callable
        ``z -> A(z)`` (m, N).
    cons_hess : callable
        ``lam -> sum_i lam_i Hess c_i`` (N, N) (constant Hessians).
    deadline : float, optional
        ``time.perf_counter()`` value; :meth:`assemble` and :meth:`factor` raise
        :class:`DeadlineError` once it has passed (a dense Hessian or Cholesky already
        running is not interrupted: O(N^3) of uninterruptible work per iteration).

    Notes
    -----
    The Newton-system protocol used by :func:`ipm_minimize`:

    * ``linearize(z)``: the current iterate (constraint Jacobian now; the objective's
      Hessian only when :meth:`assemble` first needs it, so it is evaluated once per
      Newton step, in the order of the iterates);
    * ``jac(d)`` = ``A d``, ``jac_t(v)`` = ``A^T v``;
    * ``assemble(lam, sig)``: set the barrier terms ``-sum lam_i H_ci + A^T diag(sig) A``;
    * ``factor(delta)`` -> bool: factor ``W + delta I``, False if it is not positive
      definite;
    * ``solve(rhs)``: solve with the last successful factorization.
    """

    def __init__(self, hess: Callable[[np.ndarray], np.ndarray],
                 cons_jac: Callable[[np.ndarray], np.ndarray],
                 cons_hess: Callable[[np.ndarray], np.ndarray],
                 deadline: Optional[float] = None) -> None:
        self._hess, self._cons_jac, self._cons_hess = hess, cons_jac, cons_hess
        self.deadline = deadline
        self._z: Optional[np.ndarray] = None
        self._A: Optional[np.ndarray] = None
        self._Hf: Optional[np.ndarray] = None
        self._W: Optional[np.ndarray] = None
        self._L: Optional[np.ndarray] = None

    def _clock(self) -> None:
        # between the big dense operations (each one is not interruptible)
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise DeadlineError

    def linearize(self, z: np.ndarray) -> None:
        """Take ``z`` as the current iterate."""
        self._z = z
        self._A = self._cons_jac(z)
        self._Hf = None
        self._L = None

    def jac(self, d: np.ndarray) -> np.ndarray:
        """Return ``A d``."""
        return self._A @ d

    def jac_t(self, v: np.ndarray) -> np.ndarray:
        """Return ``A^T v``."""
        return self._A.T @ v

    def assemble(self, lam: np.ndarray, sig: np.ndarray) -> None:
        """Form ``W = H_f - sum lam_i H_ci + A^T diag(sig) A``."""
        self._clock()
        if self._Hf is None:
            self._Hf = self._hess(self._z)
        A = self._A
        Wm = self._Hf - self._cons_hess(lam)
        Wm += A.T @ (sig[:, None] * A)
        self._W = Wm
        self._L = None

    def factor(self, delta: float) -> bool:
        """Cholesky factorization of ``W + delta I``; False if it is not positive definite."""
        self._clock()
        Wm = self._W
        if delta == 0.0:
            L, info = _potrf(Wm, lower=1)
        else:
            Wd = Wm.copy()
            Wd.flat[:: Wm.shape[0] + 1] += delta
            L, info = _potrf(Wd, lower=1, overwrite_a=1)
        if info < 0:  # pragma: no cover - invalid argument (never for a finite square W)
            raise np.linalg.LinAlgError("Cholesky factorization: invalid argument")
        self._L = L if info == 0 else None
        return info == 0

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solve ``(W + delta I) x = rhs`` with the last successful :meth:`factor`."""
        x, _ = _potrs(self._L, rhs, lower=1)
        return x


def ipm_solve(
    fun: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    hess: Callable[[np.ndarray], np.ndarray],
    cons: Callable[[np.ndarray], np.ndarray],
    cons_jac: Callable[[np.ndarray], np.ndarray],
    cons_hess: Callable[[np.ndarray], np.ndarray],
    cons_curv: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    options: Optional[IPMOptions] = None,
) -> IPMResult:
    """Solve ``min f(z) s.t. c(z) >= 0`` from a strictly feasible ``z0`` with dense algebra.

    :func:`ipm_minimize` with a :class:`DenseNewtonSystem`.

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
    options : IPMOptions, optional
        As for :func:`ipm_minimize`.

    Returns
    -------
    IPMResult
    """
    return ipm_minimize(fun, grad, cons, cons_curv, DenseNewtonSystem(hess, cons_jac, cons_hess),
                        z0, options)


@dataclass(frozen=True)
class IPMOptions:
    """Options of :func:`ipm_minimize` (checked on construction, naming the field).

    Attributes
    ----------
    tol : float
        Tolerance on the scaled KKT error (``> 0``).
    max_iter : int
        Iteration limit (``>= 0``).
    deadline : float, optional
        ``time.perf_counter()`` value after which to stop: checked at every iteration, at
        every line-search trial, and (through :class:`DeadlineError`) wherever ``fun``,
        ``grad`` or ``system`` raise it; the last iterate (strictly feasible) is returned
        with status ``"time_limit"``.
    mu0 : float
        Initial barrier parameter (``> 0``).
    acceptable_tol, acceptable_iter : float, int
        IPOPT's acceptable-point test: stop as converged when the KKT error
        stays ``<= acceptable_tol`` for ``acceptable_iter`` consecutive
        iterations without reaching ``tol`` (degenerate problems whose error
        stalls at round-off; the message says so).
    second_order_correction : bool
        Try the corrected arc of :func:`_second_order_correction` when the
        fraction-to-the-boundary rule cuts the Newton step (default; off only
        to measure its effect).
    stall_iter : int
        Give up (status ``"failed"``, message ``"stalled: ..."``) when the KKT
        error has not fallen 10x below its best in this many iterations; 0
        disables the test.  :func:`~og_planner.core.planning.optimizer.plan` then
        continues with SLSQP from the last iterate.  (50 also stopped problems
        that went on to converge; 100 did not, on 300 random problems.)
    """

    tol: float = 1e-9
    max_iter: int = 200
    deadline: Optional[float] = None
    mu0: float = 0.1
    acceptable_tol: float = 1e-6
    acceptable_iter: int = 15
    second_order_correction: bool = True
    stall_iter: int = 100

    def __post_init__(self) -> None:
        """Check the fields (ProblemError naming the field)."""
        for name in ("tol", "mu0", "acceptable_tol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not float(v) > 0 or not math.isfinite(float(v)):
                raise ProblemError.for_field(name, v, "must be finite and > 0")
        for name in ("max_iter", "acceptable_iter", "stall_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise ProblemError.for_field(name, v, "must be an integer >= 0")


def ipm_minimize(
    fun: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    cons: Callable[[np.ndarray], np.ndarray],
    cons_curv: Callable[[np.ndarray], np.ndarray],
    system: Any,
    z0: np.ndarray,
    options: Optional[IPMOptions] = None,
    *,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    t_start: Optional[float] = None,
    general: Optional[np.ndarray] = None,
) -> IPMResult:
    """Solve ``min f(z) s.t. c(z) >= 0`` from a strictly feasible ``z0``.

    Parameters
    ----------
    fun, grad : callables
        Objective and its gradient.
    cons : callable
        ``c(z)`` (m,).
    cons_curv : callable
        ``d -> (1/2) d^T Hess c_i d`` for each ``i`` (m,).
    system : object
        The Newton system (protocol in :class:`DenseNewtonSystem`'s notes):
        :class:`DenseNewtonSystem` or
        :class:`~og_planner.core.planning.stagewise.StagewiseNewtonSystem`.
    z0 : ndarray
        Strictly feasible start (``c(z0) > 0``).
    options : IPMOptions, optional
        Tolerances, limits, deadline (default ``IPMOptions()``).
    progress : callable, optional
        Called once per iteration with ``{"iteration", "objective", "kkt_error",
        "elapsed"}`` (objective of the problem as given, seconds since ``t_start``); what it
        raises propagates.
    t_start : float, optional
        ``time.perf_counter()`` origin of ``elapsed`` (default: the call).
    general : ndarray of bool, shape (m,), optional
        The constraints that are not quadratic along lines (``cons_curv`` is not used for
        them): their fraction to the boundary is kept by backtracking on their values.
        None (default): all are quadratic.

    Returns
    -------
    IPMResult
    """
    options = IPMOptions() if options is None else options
    t0 = time.perf_counter() if t_start is None else t_start
    z = np.array(z0, dtype=float)
    c = cons(z)
    if np.any(c <= 0.0):
        return IPMResult(z, np.zeros_like(c), "failed", "start is not strictly feasible", 0, np.inf)
    state = {"z": z, "lam": options.mu0 / c, "it": 0, "err0": np.inf, "n_soc": 0}
    try:
        return _ipm_loop(_Callbacks(fun, grad, cons, cons_curv, progress), system, z, c, state,
                         options, t0, general)
    except DeadlineError:
        return IPMResult(state["z"], state["lam"], "time_limit", "time limit reached",
                         state["it"], state["err0"], state["n_soc"])


class _Callbacks(NamedTuple):
    """The problem's callables of :func:`ipm_minimize` (and its progress callback)."""

    fun: Callable[[np.ndarray], float]
    grad: Callable[[np.ndarray], np.ndarray]
    cons: Callable[[np.ndarray], np.ndarray]
    cons_curv: Callable[[np.ndarray], np.ndarray]
    progress: Optional[Callable[[Dict[str, Any]], None]]


def _ipm_loop(cb: _Callbacks, system: Any, z: np.ndarray, c: np.ndarray, state: Dict[str, Any],
              options: IPMOptions, t0: float, general: Optional[np.ndarray] = None
              ) -> IPMResult:
    """Run the iterations of :func:`ipm_minimize`; ``state`` holds the last accepted iterate.

    ``general``: the mask of the constraints that are not quadratic along lines (None: none).
    """
    quad = None if general is None else ~general
    fun, grad, cons, cons_curv, progress = cb
    tol, max_iter, deadline, mu0 = options.tol, int(options.max_iter), options.deadline, options.mu0
    acceptable_tol, acceptable_iter = options.acceptable_tol, options.acceptable_iter
    stall_iter = options.stall_iter
    # IPOPT defaults (Waechter & Biegler 2006, Sec. 3.1 and eq. 16)
    kappa_eps, kappa_mu, theta_mu, kappa_sigma = 10.0, 0.2, 1.5, 1e10
    mu_min = tol / 10.0
    m = c.size
    mu = mu0
    lam = mu / c
    f = fun(z)
    delta_last = 0.0
    err0 = np.inf
    n_soc = 0
    n_acceptable = 0
    stall_ref, stall_it = np.inf, 0

    def late() -> bool:
        return deadline is not None and time.perf_counter() > deadline

    for it in range(max_iter + 1):
        state.update(z=z, lam=lam, it=it, n_soc=n_soc)
        if late():
            return IPMResult(z, lam, "time_limit", "time limit reached", it, err0, n_soc)
        g = grad(z)
        system.linearize(z)
        rd = g - system.jac_t(lam)
        s_d = max(100.0, float(np.abs(lam).sum()) / m) / 100.0
        comp = lam * c
        err_d = float(np.abs(rd).max()) / s_d
        err0 = max(err_d, float(np.abs(comp).max()) / s_d)
        state["err0"] = err0
        if progress is not None:
            progress({"iteration": it, "objective": float(f), "kkt_error": err0,
                      "elapsed": time.perf_counter() - t0})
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
        sig = lam / c
        system.assemble(lam, sig)
        mu_c = mu / c
        rhs = system.jac_t(mu_c) - g
        # inertia correction (IPOPT Alg. IC): W + delta I positive definite
        delta = 0.0
        while not system.factor(delta):
            if delta == 0.0:
                delta = 1e-4 if delta_last == 0.0 else max(1e-20, delta_last / 3.0)
            else:
                delta *= 100.0 if delta_last == 0.0 else 8.0
            if delta > 1e40:
                return IPMResult(z, lam, "failed", "inertia correction failed", it, err0)
        if delta:
            delta_last = delta
        dz = system.solve(rhs)
        Adz = system.jac(dz)
        tau = max(0.99, 1.0 - mu)
        curv = cons_curv(dz)
        if quad is None:
            a_max = _boundary_step(c, Adz, curv, tau)
        else:  # the general constraints' fraction to the boundary: in the line search,
            # which starts from their linearized bound
            a_max = _boundary_step(c[quad], Adz[quad], curv[quad], tau)
            c_floor = (1.0 - tau) * c[general]
            a_start = min(a_max, _boundary_step(c[general], Adz[general],
                                                np.zeros(c_floor.size), tau))
        phi0 = f - mu * float(np.log(c).sum())
        dphi = float(-rhs @ dz)
        # with general constraints the Armijo test allows round-off, 10 eps |phi0|, as
        # IPOPT's Compare_le does: near the solution their Hessian is inexact, the predicted
        # decrease is at round-off level and the strict test only halved the steps
        slack = 0.0 if quad is None else 10.0 * np.finfo(float).eps * max(1.0, abs(phi0))
        trial = None
        if a_max < 1.0 and options.second_order_correction:
            # the curvature of c cuts the Newton step: try the corrected arc first
            trial = _second_order_correction(z, c, dz, curv, system, sig, tau, fun, cons, mu,
                                             phi0 + 1e-4 * dphi)
        if trial is not None:
            zt, ct, ft, dz_taken = trial
            a = 1.0
            n_soc += 1
        else:
            dz_taken = None
            a = a_max if quad is None else a_start
            accepted = False
            while a > 1e-14:
                if late():
                    raise DeadlineError
                zt = z + a * dz
                ct = cons(zt)
                if np.all(ct > 0.0) and (quad is None or np.all(ct[general] >= c_floor)):
                    ft = _value(fun, zt)
                    phit = ft - mu * float(np.log(ct).sum())
                    if np.isfinite(phit) and phit <= phi0 + 1e-4 * a * dphi + slack:
                        accepted = True
                        break
                    if dphi >= 0 and abs(phit - phi0) <= 1e-15 * max(1.0, abs(phi0)):
                        accepted = True  # stationary to round-off
                        break
                a *= 0.5
            if not accepted:
                return IPMResult(z, lam, "failed", "line search failed", it, err0)
        # dual step for the primal step taken (IPOPT: dlam from the same linearization)
        dlam = mu_c - lam - sig * (system.jac(dz_taken) if dz_taken is not None else Adz)
        neg = dlam < 0.0
        a_lam = min(1.0, float((-tau * lam[neg] / dlam[neg]).min())) if neg.any() else 1.0
        z, c, f = zt, ct, ft
        lam = lam + a_lam * dlam
        # keep the primal-dual Hessian close to the primal one (IPOPT eq. 16)
        lam = np.minimum(np.maximum(lam, mu / (kappa_sigma * c)), kappa_sigma * mu / c)
    return IPMResult(z, lam, "iteration_limit", f"iteration limit {max_iter} reached", max_iter,
                     err0, n_soc)
