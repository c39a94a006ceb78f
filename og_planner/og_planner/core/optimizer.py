"""Trajectory optimization for Problems 2 (OG/SFIM-based) and 3 (T-LQG).

Solves, over ``u^p_{0:K-1}``::

    min  J(U)                         (see :mod:`og_planner.core.objectives`)
    s.t. x^p_{t+1} = f(x^p_t, u^p_t, 0),  x^p_0 = start_mean      (eliminated: single shooting)
         ||x^p_K[:2] - x_g||^2 <= r_g^2
         ||u^p_t||^2 <= r_u^2,  t = 0..K-1

with :func:`scipy.optimize.minimize` (SLSQP) fed *exact* gradients of the
objective and the constraints (adjoint/reverse mode, O(K n^3) per gradient).
The objective is divided by its value at the initial guess (a fixed
positive scale) so that one tolerance serves every scenario.

Status is reported honestly:

* ``converged``  - SLSQP's optimality test passed, or it stopped on a
  line-search failure at a point that is feasible and satisfies the
  first-order (KKT) conditions to ``kkt_tol`` (checked here from the
  multipliers SLSQP returns);
* ``iteration_limit`` / ``time_limit`` - stopped early (the best feasible
  iterate seen is returned if there is one);
* ``infeasible`` - the final point violates a constraint by more than
  ``feas_tol``;
* ``failed`` - anything else (incompatible linearization, a singular Gramian
  for an inverse-based measure, a path through a landmark, numerical
  trouble).

:func:`plan` never raises for solver trouble; it raises
:class:`~og_planner.core.errors.ProblemError` only for bad input.  The
covariances, traces and measures in the result always come from
:func:`og_planner.core.riccati.covariance_evolution` (the project's single
Joseph-form :func:`~og_planner.core.riccati.kalman_update`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Dict, Optional

import numpy as np
import scipy.optimize

from .errors import ObservationSingularityError, ProblemError
from .gramian import MEASURES, all_measures, observability_gramian
from .objectives import OBJECTIVES, PlanFunctions
from .problem import PlanningProblem
from .riccati import CovarianceEvolution, covariance_evolution, rollout, tlqg_cost

__all__ = ["OBJECTIVES", "STATUSES", "PlanResult", "Evaluation", "plan", "evaluate"]

STATUSES = ("converged", "iteration_limit", "time_limit", "infeasible", "failed")


@dataclass
class PlanResult:
    """Outcome of :func:`plan`.

    Attributes
    ----------
    status : str
        One of :data:`STATUSES` (``"evaluated"`` for :class:`Evaluation`).
    success : bool
        ``status == "converged"`` (or ``"evaluated"``).
    message : str
        Human-readable detail (solver message).
    objective : str
        ``"tlqg"``, ``"og"`` or ``"sfim"``.
    measure : str or None
        Gramian measure for ``og``/``sfim``.
    controls : ndarray, shape (K, n_u)
    states : ndarray, shape (K + 1, n_x)
        Nominal states ``x^p_t``.
    evolution : CovarianceEvolution
        Riccati evolution along ``states``.
    objective_value : float
        Optimized objective (unscaled) at ``controls``.
    sum_trace : float
        ``sum_{t=1}^{K} tr P^+_t``.
    iterations : int
        SLSQP major iterations.
    solve_time : float
        Wall time in seconds from the call to the returned result.
    trace_per_step : ndarray, shape (K + 1,)
        ``tr P^+_t`` for ``t = 0..K`` (index 0 is ``tr Sigma_x0``).
    measures : dict
        The six OG measures of :data:`~og_planner.core.gramian.MEASURES` at ``controls``.
    tlqg_cost : float
        ``sum_t [tr P^+_t + u^T W u]`` at ``controls`` (Problem 3 value).
    constraint_violation : float
        ``max(0, -min c_i)`` over the squared-form constraints.
    kkt_residual : float or None
        Relative first-order residual at the end (None if not computed).
    n_evals, n_grads : int
        Objective forward / adjoint passes.
    """

    status: str
    success: bool
    message: str
    objective: str
    measure: Optional[str]
    controls: np.ndarray
    states: np.ndarray
    evolution: Optional[CovarianceEvolution]
    objective_value: float
    sum_trace: float
    iterations: int
    solve_time: float
    trace_per_step: np.ndarray = field(default_factory=lambda: np.zeros(0))
    measures: Dict[str, float] = field(default_factory=dict)
    tlqg_cost: float = float("nan")
    constraint_violation: float = 0.0
    kkt_residual: Optional[float] = None
    n_evals: int = 0
    n_grads: int = 0

    def to_dict(self) -> Dict[str, Any]:
        """JSON-safe summary (lists and floats; covariances as nested lists)."""
        ev = self.evolution
        return {
            "status": self.status,
            "success": bool(self.success),
            "message": self.message,
            "objective": self.objective,
            "measure": self.measure,
            "objective_value": _finite_or_none(self.objective_value),
            "tlqg_cost": _finite_or_none(self.tlqg_cost),
            "sum_trace": _finite_or_none(self.sum_trace),
            "trace_per_step": [_finite_or_none(v) for v in np.asarray(self.trace_per_step)],
            "measures": {k: _finite_or_none(v) for k, v in self.measures.items()},
            "iterations": int(self.iterations),
            "solve_time": float(self.solve_time),
            "constraint_violation": _finite_or_none(self.constraint_violation),
            "kkt_residual": None if self.kkt_residual is None else _finite_or_none(self.kkt_residual),
            "n_evals": int(self.n_evals),
            "n_grads": int(self.n_grads),
            "controls": np.asarray(self.controls).tolist(),
            "states": np.asarray(self.states).tolist(),
            "covariances": None if ev is None else ev.P_post.tolist(),
        }


@dataclass
class Evaluation(PlanResult):
    """Evaluation of given controls (:func:`evaluate`); ``status = "evaluated"``."""


def _finite_or_none(v: float) -> Optional[float]:
    v = float(v)
    return v if np.isfinite(v) else None


def _check_names(objective: str, measure: Optional[str]) -> Optional[str]:
    if objective not in OBJECTIVES:
        raise ProblemError.for_field("objective", objective, f"unknown objective; expected one of {OBJECTIVES}")
    if objective == "tlqg":
        if measure is not None and measure not in MEASURES:
            raise ProblemError.for_field("measure", measure, f"unknown Gramian measure; expected one of {MEASURES}")
        return None
    measure = "condition_number" if measure is None else measure
    if measure not in MEASURES:
        raise ProblemError.for_field("measure", measure, f"unknown Gramian measure; expected one of {MEASURES}")
    return measure


def _check_controls(problem: PlanningProblem, U: Any, name: str = "initial_controls") -> np.ndarray:
    K, n_u = int(problem.horizon), problem.motion().n_u
    try:
        arr = np.array(U, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError.for_field(name, U, "not a numeric array") from None
    if arr.shape != (K, n_u):
        raise ProblemError.for_field(name, U, f"shape {arr.shape}, expected ({K}, {n_u})")
    if not np.all(np.isfinite(arr)):
        raise ProblemError.for_field(name, U, "must be finite")
    return arr


def _evaluate_into(problem: PlanningProblem, U: np.ndarray) -> Dict[str, Any]:
    """Reported quantities at ``U`` via the shared Joseph-form recursion."""
    motion, obs = problem.motion(), problem.observation()
    X = rollout(motion, problem.start_mean, U)
    ev = covariance_evolution(motion, obs, X, U, problem.initial_covariance, problem.process_noise)
    Q = observability_gramian(motion, obs, X, U)
    tr = ev.trace_post
    return {
        "states": X,
        "evolution": ev,
        "sum_trace": float(tr[1:].sum()),
        "trace_per_step": tr,
        "measures": all_measures(Q),
        "tlqg_cost": tlqg_cost(ev, U, problem.control_weight),
    }


def evaluate(problem: PlanningProblem, controls: Any) -> Evaluation:
    """Evaluate a control sequence (e.g. "the initial path's evaluation").

    Parameters
    ----------
    problem : PlanningProblem
    controls : array_like, shape (K, n_u)

    Returns
    -------
    Evaluation
        ``status = "evaluated"``, ``objective = "tlqg"``, ``objective_value``
        = the T-LQG cost, plus states, evolution, traces and OG measures.

    Raises
    ------
    ProblemError
        Invalid problem or controls; :class:`ObservationSingularityError`
        when the path passes through a landmark (range/bearing).
    """
    t0 = time.perf_counter()
    problem.validate()
    U = _check_controls(problem, controls, "controls")
    q = _evaluate_into(problem, U)
    funcs = PlanFunctions(problem, "tlqg")
    c = funcs.constraints(U.reshape(-1))
    return Evaluation(
        status="evaluated",
        success=True,
        message="evaluated given controls",
        objective="tlqg",
        measure=None,
        controls=U,
        states=q["states"],
        evolution=q["evolution"],
        objective_value=q["tlqg_cost"],
        sum_trace=q["sum_trace"],
        iterations=0,
        solve_time=time.perf_counter() - t0,
        trace_per_step=q["trace_per_step"],
        measures=q["measures"],
        tlqg_cost=q["tlqg_cost"],
        constraint_violation=float(max(0.0, -c.min())),
    )


class _TimeLimit(Exception):
    pass


class _NonFinite(Exception):
    pass


def _kkt_residual(funcs: PlanFunctions, z: np.ndarray, mult: np.ndarray, scale: float) -> float:
    """``||grad f - C^T mu|| / max(||grad f||, |f| scale floor)`` with SLSQP's multipliers."""
    g = funcs.grad(z) / scale
    C = funcs.constraints_jac(z)
    mu = np.maximum(np.asarray(mult, dtype=float)[: C.shape[0]], 0.0)
    r = g - C.T @ mu
    c = funcs.constraints(z)
    comp = float(np.max(np.abs(mu * np.minimum(c, 0.0) + mu * np.maximum(c, 0.0)))) if c.size else 0.0
    denom = max(float(np.linalg.norm(g)), 1.0)
    return max(float(np.linalg.norm(r)) / denom, comp)


def plan(
    problem: PlanningProblem,
    objective: str = "tlqg",
    measure: Optional[str] = None,
    initial_controls: Optional[Any] = None,
    max_iterations: int = 200,
    time_limit: Optional[float] = None,
    *,
    tol: float = 1e-10,
    feas_tol: float = 1e-9,
    kkt_tol: float = 1e-6,
) -> PlanResult:
    """Solve Problem 3 (``tlqg``) or Problem 2 (``og``/``sfim``).

    Parameters
    ----------
    problem : PlanningProblem
    objective : {"tlqg", "og", "sfim"}, optional
    measure : str, optional
        Gramian measure for ``og``/``sfim`` (default ``"condition_number"``,
        as in the paper's Section V); must be None or valid for ``tlqg``
        (ignored there).
    initial_controls : array_like, shape (K, n_u), optional
        Start; default ``problem.initial_controls`` or the straight line.
    max_iterations : int, optional
        SLSQP major-iteration limit (default 200).
    time_limit : float, optional
        Wall-clock limit in seconds (checked at every function evaluation).
    tol : float, optional
        SLSQP accuracy on the scaled objective (``ftol``), default 1e-10.
    feas_tol : float, optional
        Largest constraint violation (squared form) accepted as feasible.
    kkt_tol : float, optional
        Relative first-order residual accepted after a line-search stop.

    Returns
    -------
    PlanResult

    Raises
    ------
    ProblemError
        Only for invalid input (problem fields, names, initial controls,
        ``max_iterations < 1``, ``time_limit <= 0``).
    """
    t_start = time.perf_counter()
    measure = _check_names(objective, measure)
    problem.validate()
    if isinstance(max_iterations, bool) or int(max_iterations) != max_iterations or max_iterations < 1:
        raise ProblemError.for_field("max_iterations", max_iterations, "must be an integer >= 1")
    if time_limit is not None and not (float(time_limit) > 0):
        raise ProblemError.for_field("time_limit", time_limit, "must be > 0 seconds")
    U0 = _check_controls(problem, problem.initial_guess() if initial_controls is None else initial_controls)
    funcs = PlanFunctions(problem, objective, measure)
    deadline = None if time_limit is None else t_start + float(time_limit)
    z0 = U0.reshape(-1)

    status, message, iterations = "failed", "", 0
    z_final = z0.copy()
    best: Dict[str, Any] = {"z": None, "f": np.inf}
    kkt = None
    scale = 1.0
    try:
        f0 = funcs.fun(z0)
        if not np.isfinite(f0):
            raise _NonFinite
        scale = max(abs(f0), 1e-12)

        def fun(z: np.ndarray) -> float:
            if deadline is not None and time.perf_counter() > deadline:
                raise _TimeLimit
            v = funcs.fun(z)
            if not np.isfinite(v):
                raise _NonFinite
            return v / scale

        def jac(z: np.ndarray) -> np.ndarray:
            return funcs.grad(z) / scale

        def callback(intermediate_result: scipy.optimize.OptimizeResult) -> None:
            z = intermediate_result.x
            if funcs.constraints(z).min() >= -feas_tol and intermediate_result.fun * scale < best["f"]:
                best["z"], best["f"] = np.array(z), intermediate_result.fun * scale
            if deadline is not None and time.perf_counter() > deadline:
                raise StopIteration

        cons = [{"type": "ineq", "fun": funcs.constraints, "jac": funcs.constraints_jac}]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                res = scipy.optimize.minimize(
                    fun,
                    z0,
                    jac=jac,
                    method="SLSQP",
                    constraints=cons,
                    callback=callback,
                    options={"maxiter": int(max_iterations), "ftol": tol},
                )
                timed_out = deadline is not None and time.perf_counter() > deadline and res.status in (-1, 1)
            except _TimeLimit:
                res, timed_out = None, True
        if res is not None:
            iterations = int(res.nit)
            z_final = np.asarray(res.x, dtype=float)
        viol = float(max(0.0, -funcs.constraints(z_final).min()))
        if timed_out:
            status, message = "time_limit", f"time limit {time_limit:g} s reached"
            if best["z"] is not None:
                z_final = best["z"]
            iterations = max(iterations, funcs.n_grads - 1)
        elif res.status == 0 and viol <= feas_tol:
            status, message = "converged", res.message
        elif res.status == 9:
            status, message = "iteration_limit", f"iteration limit {max_iterations} reached"
            if viol > feas_tol and best["z"] is not None:
                z_final = best["z"]
        elif viol > feas_tol:
            status, message = "infeasible", f"{res.message}; constraint violation {viol:.3g}"
        else:
            kkt = _kkt_residual(funcs, z_final, res.multipliers, scale)
            if res.status == 8 and kkt <= kkt_tol:
                status, message = "converged", f"{res.message} at a KKT point (residual {kkt:.2g})"
            else:
                status, message = "failed", f"{res.message} (KKT residual {kkt:.2g})"
        if res is not None and kkt is None and status == "converged":
            kkt = _kkt_residual(funcs, z_final, res.multipliers, scale)
        if status == "converged" and funcs.singular():
            status, message = "failed", "Gramian is singular at the solution (inverse-based measure undefined)"
    except ObservationSingularityError as exc:
        status, message = "failed", f"path reached a landmark: {exc}"
    except _NonFinite:
        status, message = "failed", "objective is not finite"
    except (np.linalg.LinAlgError, FloatingPointError, ValueError, ArithmeticError) as exc:
        status, message = "failed", f"numerical failure: {type(exc).__name__}: {exc}"

    U = z_final.reshape(int(problem.horizon), funcs.n_u)
    try:
        obj_val = float(funcs.fun(z_final))
        q = _evaluate_into(problem, U)
        viol = float(max(0.0, -funcs.constraints(z_final).min()))
    except (ObservationSingularityError, np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        X = rollout(funcs.motion, problem.start_mean, U)
        q = {"states": X, "evolution": None, "sum_trace": float("nan"), "trace_per_step": np.zeros(0),
             "measures": {}, "tlqg_cost": float("nan")}
        obj_val, viol = float("nan"), float("nan")
        status = "failed"
        message = message or f"cannot evaluate the final controls: {exc}"
    return PlanResult(
        status=status,
        success=status == "converged",
        message=str(message),
        objective=objective,
        measure=measure,
        controls=U,
        states=q["states"],
        evolution=q["evolution"],
        objective_value=obj_val,
        sum_trace=q["sum_trace"],
        iterations=iterations,
        solve_time=time.perf_counter() - t_start,
        trace_per_step=q["trace_per_step"],
        measures=q["measures"],
        tlqg_cost=q["tlqg_cost"],
        constraint_violation=viol,
        kkt_residual=kkt,
        n_evals=funcs.n_evals,
        n_grads=funcs.n_grads,
    )
