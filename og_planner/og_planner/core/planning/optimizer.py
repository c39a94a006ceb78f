"""Trajectory optimization for Problems 2 (OG/SFIM-based) and 3 (T-LQG).

Solves, over ``u^p_{0:K-1}`` (single shooting: the states are eliminated)::

    min  J(U)                         (see :mod:`og_planner.core.planning.objectives`)
    s.t. x^p_{t+1} = f(x^p_t, u^p_t, 0),  x^p_0 = start_mean
         ||x^p_K[:2] - x_g||^2 <= r_g^2
         ||u^p_t||^2 <= r_u^2,  t = 0..K-1

Solvers (``PlanSettings.method="auto"`` picks):

* ``lin_aware`` on the 2-D single integrator: the same interior point with a
  structured quasi-Newton Hessian
  (:class:`~og_planner.core.planning.quasi_newton.QuasiNewtonCorrection`:
  the exact T-LQG Hessian plus an SR1 estimate of the correction).
* T-LQG on the 2-D single integrator (the paper's setting): the primal-dual
  interior-point Newton method of :mod:`og_planner.core.planning.ipm` with the exact
  Hessian (second-order adjoint through the Riccati recursion, stage-wise 5 x 5
  blocks) and the exact constraint derivatives; for ``K >``
  :data:`STAGEWISE_MIN_HORIZON` its Newton systems are solved in O(K) by the
  Riccati recursion of :mod:`og_planner.core.planning.stagewise` (docs/LONG_HORIZONS.md),
  for shorter horizons by a dense Cholesky (the same step).  It needs a strictly
  feasible start (the initial guess, or a blend of it with a straight line when
  it touches/violates a constraint).
* everything else (OG/SFIM measures, the unicycle) and as a fallback when
  the interior point fails or stalls (it then continues from the interior
  point's last iterate): :func:`scipy.optimize.minimize` (SLSQP) with
  *exact* adjoint gradients of the objective and the constraints.

The objective is divided by its value at the initial guess (a fixed
positive scale) so that one tolerance serves every scenario.

Status is reported honestly:

* ``converged`` - the scaled KKT error is below ``tol`` (interior point; or
  it stayed below ``kkt_tol`` for 15 iterations, IPOPT's "acceptable level",
  which the message then says), or SLSQP's optimality test passed, or SLSQP
  stopped on a line-search failure at a feasible point satisfying the
  first-order conditions to ``kkt_tol``;
* ``iteration_limit`` / ``time_limit`` - stopped early (the last, or best
  feasible, iterate is returned);
* ``infeasible`` - the final point violates a constraint by more than
  ``feas_tol``;
* ``failed`` - anything else (incompatible linearization, a singular Gramian
  for an inverse-based measure, a path through a landmark, numerical
  trouble).

:func:`plan` never raises for solver trouble; it raises
:class:`~og_planner.core.models.errors.ProblemError` only for bad input.  The
covariances, traces and measures in the result always come from
:func:`og_planner.core.planning.riccati.covariance_evolution` (the Joseph-form
:func:`~og_planner.core.planning.riccati.kalman_update`; the EKF uses filterpy's update).
How to solve is one :class:`PlanSettings` (objective, measure, solver options, time limit);
:func:`plan` checks its input, chooses the solvers, solves and evaluates the result, each in
a function of its own, and passes the deadline of a time limit to every evaluation as an
argument. The result types (:class:`~og_planner.core.planning.plan_result.PlanResult`,
:class:`~og_planner.core.planning.plan_result.Evaluation`, :data:`STATUSES`) and :func:`evaluate`
live in :mod:`og_planner.core.planning.plan_result`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Dict, Optional, Tuple

import numpy as np
import scipy.optimize

from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.planning.ipm import (
    DeadlineError,
    DenseNewtonSystem,
    IPMOptions,
    ipm_minimize,
)
from og_planner.core.planning.lin_aware import DEFAULT_CONSTRUCTION, check_construction
from og_planner.core.estimation.regression import DEFAULT_QUADRATURE
from og_planner.core.planning.ball_constraints import BallConstraints
from og_planner.core.planning.objectives import PlanFunctions, check_objective
from og_planner.core.planning.plan_result import (
    PlanResult,
    _check_controls,
    _evaluate_into,
    _obstacle_info,
)
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.riccati import rollout
from og_planner.core.planning.stagewise import StagewiseNewtonSystem

__all__ = [
    "METHODS",
    "NEWTON_SYSTEMS",
    "PlanSettings",
    "plan",
]


_TimeLimitError = DeadlineError


class _ProgressError(Exception):
    """Carries what the ``progress`` callback raised through the solvers' error handling."""


def _guarded(progress: Optional[Callable[[Dict[str, Any]], None]]
             ) -> Optional[Callable[[Dict[str, Any]], None]]:
    """``progress`` with its exceptions wrapped in :class:`_ProgressError` (None stays None)."""
    if progress is None:
        return None

    def call(info: Dict[str, Any]) -> None:
        try:
            progress(info)
        except Exception as exc:
            raise _ProgressError from exc

    return call


class _NonFiniteError(Exception):
    pass


def _kkt_residual(funcs: PlanFunctions, z: np.ndarray, mult: np.ndarray, scale: float) -> float:
    """``||grad f - C^T mu|| / max(||grad f||, |f| scale floor)`` with SLSQP's multipliers."""
    g = funcs.grad(z) / scale
    C = funcs.constraints_jac(z)
    mu = np.maximum(np.asarray(mult, dtype=float)[: C.shape[0]], 0.0)
    r = g - C.T @ mu
    c = funcs.constraints(z)
    comp = float(np.max(np.abs(mu * c))) if c.size else 0.0  # complementarity mu_i c_i
    denom = max(float(np.linalg.norm(g)), 1.0)
    return max(float(np.linalg.norm(r)) / denom, comp)


METHODS = ("auto", "ipm", "slsqp")
#: Newton systems of the interior point (:attr:`PlanSettings.newton`).
NEWTON_SYSTEMS = ("auto", "stagewise", "dense")
#: ``newton="auto"`` takes the dense Newton system up to this horizon: both give the same
#: step, and for a few stages the dense Cholesky of a ``2K x 2K`` matrix costs fewer numpy
#: calls than a Riccati recursion (measured K = 7: 0.35 vs 0.44 ms per iteration; K = 40
#: about equal; K = 160: 20x slower).
STAGEWISE_MIN_HORIZON = 24
#: The SLSQP fallback of an interior point that failed (or had no strictly feasible start)
#: is skipped above this many variables ``K m``: its dense least-squares workspace needs
#: about 128 B (K m)^2 (128 MB at K m = 1000, 4.6 GB at K = 3000) and O((K m)^3) time per
#: iteration. The interior point's own status and message are returned instead.
SLSQP_FALLBACK_MAX_VARIABLES = 1000
#: The interior point's initial barrier parameter on problems with obstacles (0.1, the
#: default, without them).  The obstacle constraints (metres, ``K M`` of them) start
#: close to their boundary at a door; ``mu0 = 0.1`` pushed the first iterates far into the
#: rooms and back.  On the room of ``bench/bench_obstacles.py`` (T-LQG / lin_aware):
#: 23 / 22 iterations with 0.1, 19 / 18 with 0.03, 13 / 14 with 0.001 (and a better local
#: optimum, 0.2612 against 0.2645).
OBSTACLE_MU0 = 0.001


@dataclass(frozen=True)
class PlanSettings:
    """How :func:`plan` solves: the objective and the solver's options.

    Checked on construction (:class:`~og_planner.core.models.errors.ProblemError` naming the
    field); the names are normalized (``measure`` defaults for ``og``/``sfim``).

    Attributes
    ----------
    objective : {"tlqg", "og", "sfim", "lin_aware", "mirror_aware"}
    measure : str or None
        Gramian measure for ``og``/``sfim`` (default ``"condition_number"``,
        as in the paper's Section V); must be None or valid for ``tlqg``
        (ignored there).
    method : {"auto", "ipm", "slsqp"}
        ``auto`` (default): the interior-point Newton method with the exact
        Hessian (:mod:`og_planner.core.planning.ipm`) for T-LQG on the 2-D single
        integrator, SLSQP with exact gradients otherwise (and as fallback
        when the interior-point method fails or no interior start exists).
    max_iterations : int
        Iteration limit of each solver run (default 200, ``>= 1``): the interior point's and,
        when SLSQP continues from its last iterate, SLSQP's too (the reported ``iterations``
        add both).
    time_limit : float or None
        Wall-clock limit in seconds (``> 0``; checked at every iteration/evaluation).
    tol : float
        Accuracy on the scaled problem: IPM KKT tolerance / SLSQP ``ftol`` (a tenth of it
        when SLSQP continues from the interior point).
    feas_tol : float
        Largest constraint violation (squared form) accepted as feasible.
    kkt_tol : float
        Relative first-order residual accepted after an SLSQP line-search stop,
        and the interior point's acceptable level (held for 15 iterations).
    construction, quadrature : str
        ``lin_aware`` only (:mod:`og_planner.core.planning.lin_aware`): the information over the
        closed-loop spread (``"slr"``, default, or ``"efim"``) and its quadrature
        (``"gh"``, default, or ``"ut"``); checked for every objective.
    newton : {"auto", "stagewise", "dense"}
        Newton system of the interior point: ``auto`` (default) takes the O(K) Riccati
        recursion of :mod:`og_planner.core.planning.stagewise` for T-LQG with ``K >``
        :data:`STAGEWISE_MIN_HORIZON` and the dense ``N x N`` Cholesky otherwise (the same
        step; ``lin_aware``'s quasi-Newton Hessian is dense); ``dense`` forces the dense one
        (reference, O(K^3) time, O(K^2) memory); ``stagewise`` is T-LQG only.
    """

    objective: str = "tlqg"
    measure: Optional[str] = None
    method: str = "auto"
    max_iterations: int = 200
    time_limit: Optional[float] = None
    tol: float = 1e-9
    feas_tol: float = 1e-9
    kkt_tol: float = 1e-6
    construction: str = DEFAULT_CONSTRUCTION
    quadrature: str = DEFAULT_QUADRATURE
    newton: str = "auto"

    def __post_init__(self) -> None:
        """Check every field (naming it) and normalize the names."""
        objective, measure = check_objective(self.objective, self.measure)
        construction, quadrature = check_construction(self.construction, self.quadrature)
        if self.method not in METHODS:
            raise ProblemError.for_field("method", self.method,
                                         f"unknown method; expected one of {METHODS}")
        if self.newton not in NEWTON_SYSTEMS:
            raise ProblemError.for_field(
                "newton", self.newton, f"unknown Newton system; expected one of {NEWTON_SYSTEMS}")
        it = self.max_iterations
        if isinstance(it, bool) or int(it) != it or it < 1:
            raise ProblemError.for_field("max_iterations", it, "must be an integer >= 1")
        for name in ("tol", "feas_tol", "kkt_tol"):
            v = getattr(self, name)
            zero_ok = name == "feas_tol"
            if isinstance(v, bool) or not np.isfinite(float(v)) or not (
                    float(v) >= 0 if zero_ok else float(v) > 0):
                raise ProblemError.for_field(name, v, "must be finite and "
                                             + (">= 0" if zero_ok else "> 0"))
        if self.time_limit is not None and not (float(self.time_limit) > 0):
            raise ProblemError.for_field("time_limit", self.time_limit, "must be > 0 seconds")
        for name, value in (("objective", objective), ("measure", measure),
                            ("construction", construction), ("quadrature", quadrature),
                            ("max_iterations", int(it))):
            object.__setattr__(self, name, value)


def _solve_slsqp(
    funcs: PlanFunctions,
    z0: np.ndarray,
    scale: float,
    settings: PlanSettings,
    deadline: Optional[float],
    ftol: float,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    it_offset: int = 0,
    t_start: Optional[float] = None,
) -> Dict[str, Any]:
    """SLSQP with exact gradients; returns status, message, iterations, z, kkt.

    ``ftol`` is SLSQP's tolerance; ``progress`` is called after every SLSQP iteration
    (numbered from ``it_offset + 1``).
    """
    max_iterations, feas_tol, kkt_tol = settings.max_iterations, settings.feas_tol, settings.kkt_tol
    best: Dict[str, Any] = {"z": None, "f": np.inf}
    n_it = [it_offset]
    t0 = time.perf_counter() if t_start is None else t_start

    def fun(z: np.ndarray) -> float:
        if deadline is not None and time.perf_counter() > deadline:
            raise _TimeLimitError
        v = funcs.fun(z, deadline)
        if not np.isfinite(v):
            raise _NonFiniteError
        return v / scale

    def jac(z: np.ndarray) -> np.ndarray:
        if deadline is not None and time.perf_counter() > deadline:
            raise _TimeLimitError
        return funcs.grad(z, deadline) / scale

    def callback(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        z = intermediate_result.x
        if funcs.constraints(z).min() >= -feas_tol and intermediate_result.fun * scale < best["f"]:
            best["z"], best["f"] = np.array(z), intermediate_result.fun * scale
        n_it[0] += 1
        if progress is not None:
            progress({"iteration": n_it[0], "objective": float(intermediate_result.fun),
                      "kkt_error": float("nan"), "elapsed": time.perf_counter() - t0})
        if deadline is not None and time.perf_counter() > deadline:
            raise StopIteration

    cons = [{"type": "ineq", "fun": funcs.constraints, "jac": funcs.constraints_jac}]
    res = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = scipy.optimize.minimize(
                fun, z0, jac=jac, method="SLSQP", constraints=cons, callback=callback,
                options={"maxiter": int(max_iterations), "ftol": ftol},
            )
            timed_out = (deadline is not None and time.perf_counter() > deadline
                         and res.status in (-1, 1))
        except _TimeLimitError:
            timed_out = True
    iterations = int(res.nit) if res is not None else max(funcs.n_grads - 1, 0)
    z = np.asarray(res.x, dtype=float) if res is not None else z0
    viol = float(max(0.0, -funcs.constraints(z).min()))
    kkt = None
    if timed_out:
        status, message = "time_limit", f"time limit {settings.time_limit:g} s reached"
        if best["z"] is not None:
            z = best["z"]
    elif res.status == 0 and viol <= feas_tol:
        status, message = "converged", f"SLSQP: {res.message}"
    elif res.status == 9:
        status, message = "iteration_limit", f"iteration limit {max_iterations} reached"
        if viol > feas_tol and best["z"] is not None:
            z = best["z"]
    elif viol > feas_tol:
        status, message = "infeasible", f"SLSQP: {res.message}; constraint violation {viol:.3g}"
    else:
        kkt = _kkt_residual(funcs, z, res.multipliers, scale)
        if res.status == 8 and kkt <= kkt_tol:
            status = "converged"
            message = f"SLSQP: {res.message} at a KKT point (residual {kkt:.2g})"
        else:
            status, message = "failed", f"SLSQP: {res.message} (KKT residual {kkt:.2g})"
    if res is not None and kkt is None and status == "converged":
        kkt = _kkt_residual(funcs, z, res.multipliers, scale)
    return {"status": status, "message": message, "iterations": iterations, "z": z, "kkt": kkt}


def _solve_ipm(
    funcs: PlanFunctions,
    problem: PlanningProblem,
    z0: np.ndarray,
    scale: float,
    settings: PlanSettings,
    deadline: Optional[float],
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    t_start: Optional[float] = None,
) -> Optional[Dict[str, Any]]:
    """Interior-point Newton with the exact T-LQG Hessian; None if no interior start.

    ``settings.newton``: ``"stagewise"`` (T-LQG's default: the O(K) Riccati recursion of
    :mod:`og_planner.core.planning.stagewise`) or ``"dense"`` (the ``N x N`` Cholesky of
    :class:`~og_planner.core.planning.ipm.DenseNewtonSystem`; ``lin_aware``'s quasi-Newton Hessian
    is dense, so it always takes this one).
    """
    bc = BallConstraints(funcs)
    zs = bc.interior_start(problem, z0)
    if zs is None:
        return None
    newton = settings.newton
    if newton == "auto":
        newton = ("stagewise" if funcs.objective == "tlqg" and funcs.K > STAGEWISE_MIN_HORIZON
                  and funcs.obstacles is None else "dense")
    if newton == "stagewise":
        system = StagewiseNewtonSystem(funcs, scale, deadline)
    else:
        system = DenseNewtonSystem(lambda z: funcs.hess(z, deadline) / scale, bc.jac, bc.hess,
                                   deadline)
    res = ipm_minimize(
        lambda z: funcs.fun(z, deadline) / scale,
        lambda z: funcs.grad(z, deadline) / scale,
        bc.cons, bc.curv, system, zs,
        IPMOptions(tol=settings.tol, max_iter=settings.max_iterations, deadline=deadline,
                   acceptable_tol=settings.kkt_tol,
                   mu0=IPMOptions.mu0 if bc.general is None else OBSTACLE_MU0),
        progress=progress, t_start=t_start, general=bc.general,
    )
    msg = f"interior point: {res.message}"
    if zs is not z0:
        msg += " (start moved into the interior)"
    return {"status": res.status, "message": msg, "iterations": res.iterations, "z": res.z,
            "kkt": res.kkt_error}


def plan(
    problem: PlanningProblem,
    settings: Optional[PlanSettings] = None,
    initial_controls: Optional[Any] = None,
    *,
    progress: Optional[Callable[[Dict[str, Any]], None]] = None,
) -> PlanResult:
    """Solve Problem 3 (``tlqg``) or Problem 2 (``og``/``sfim``), or ``lin_aware``.

    Check the input (:func:`_check_input`), solve with the solver the settings choose
    (:func:`_solve`: the interior point, then SLSQP as fallback), and evaluate the final
    controls into the result (:func:`_result`).

    Parameters
    ----------
    problem : PlanningProblem
    settings : PlanSettings, optional
        Objective, measure and solver options (default ``PlanSettings()``: T-LQG).
    initial_controls : array_like, shape (K, n_u), optional
        Start; default ``problem.initial_controls`` or the straight line.
    progress : callable, optional
        Called once per solver iteration (interior point and SLSQP) with a dict
        ``{"iteration": int, "objective": float, "kkt_error": float, "elapsed": float}``:
        the iteration number (SLSQP continues the interior point's count), the scaled
        objective (``J(U) / |J(U_0)|``), the interior point's scaled KKT error (NaN for
        SLSQP, whose callback has no multipliers) and the seconds since ``plan`` was
        called.  Whatever it raises propagates out of ``plan`` unchanged (a caller
        cancels a solve this way).

    Returns
    -------
    PlanResult

    Raises
    ------
    ProblemError
        Only for invalid input (problem fields, initial controls, ``settings`` not a
        :class:`PlanSettings`, ``progress`` not callable, ``method="ipm"`` or
        ``newton="stagewise"`` for a problem without the exact Hessian).

    Notes
    -----
    ``settings.time_limit`` is honoured inside an iteration too: the Riccati recursions, the
    line search, SLSQP's evaluations and ``lin_aware``'s forward pass look at the clock (the
    deadline is passed to them), and the last (interior point; strictly feasible) or best
    feasible (SLSQP) iterate is returned with status ``time_limit``.
    """
    t_start = time.perf_counter()
    settings = PlanSettings() if settings is None else settings
    funcs, z0 = _check_input(problem, settings, initial_controls, progress)
    deadline = None if settings.time_limit is None else t_start + float(settings.time_limit)
    out = _solve(funcs, problem, z0, settings, deadline, _guarded(progress), t_start)
    return _result(problem, funcs, settings, out, t_start)


def _check_input(problem: PlanningProblem, settings: PlanSettings, initial_controls: Any,
                 progress: Any) -> Tuple[PlanFunctions, np.ndarray]:
    """Validate the input; return the objective's functions and the start ``z0``."""
    if not isinstance(settings, PlanSettings):
        raise ProblemError.for_field("settings", settings, "must be a PlanSettings")
    if progress is not None and not callable(progress):
        raise ProblemError.for_field("progress", progress, "must be callable or None")
    problem.validate()
    U0 = _check_controls(problem,
                         problem.initial_guess() if initial_controls is None else initial_controls)
    funcs = PlanFunctions(problem, settings.objective, settings.measure,
                          construction=settings.construction, quadrature=settings.quadrature)
    return funcs, U0.reshape(-1)


def _use_ipm(funcs: PlanFunctions, settings: PlanSettings) -> bool:
    """Whether the interior point runs (first); ProblemError when the settings cannot work."""
    if settings.method == "ipm" and not funcs.has_hessian:
        raise ProblemError.for_field(
            "method", settings.method,
            "the interior-point method needs T-LQG on the 2-D single integrator"
        )
    if settings.newton == "stagewise" and not (funcs.has_hessian
                                               and settings.objective == "tlqg"):
        raise ProblemError.for_field(
            "newton", settings.newton,
            "the stage-wise Newton system needs T-LQG on the 2-D single integrator"
        )
    if settings.newton == "stagewise" and funcs.obstacles is not None:
        raise ProblemError.for_field(
            "newton", settings.newton,
            "the stage-wise Newton system has no obstacle constraints; use dense or auto")
    return settings.method == "ipm" or (settings.method == "auto" and funcs.has_hessian)


def _solve(funcs: PlanFunctions, problem: PlanningProblem, z0: np.ndarray,
           settings: PlanSettings, deadline: Optional[float],
           progress: Optional[Callable[[Dict[str, Any]], None]], t_start: float
           ) -> Dict[str, Any]:
    """Run the solvers; return ``{"status", "message", "iterations", "z", "kkt"}``.

    Solver trouble becomes a status (``time_limit``, ``failed``); only
    :class:`ProblemError` and what ``progress`` raises propagate.
    """
    out: Dict[str, Any] = {"status": "failed", "message": "", "iterations": 0, "z": z0, "kkt": None}
    try:
        f0 = funcs.fun(z0, deadline)
        if not np.isfinite(f0):
            raise _NonFiniteError
        scale = max(abs(f0), 1e-12)
        res_ipm = None
        if _use_ipm(funcs, settings):
            res_ipm = _solve_ipm(funcs, problem, z0, scale, settings, deadline, progress, t_start)
            if res_ipm is not None:
                out = res_ipm
        if _slsqp_fallback(funcs, settings, z0, res_ipm, out):
            start = z0 if res_ipm is None else res_ipm["z"]
            out = _solve_slsqp(funcs, start, scale, settings, deadline, settings.tol * 0.1,
                               progress, 0 if res_ipm is None else res_ipm["iterations"], t_start)
            if res_ipm is not None:
                out["message"] = f"{res_ipm['message']}; then {out['message']}"
                out["iterations"] += res_ipm["iterations"]
        if out["status"] == "converged":
            funcs.fun(out["z"])  # singular() looks at the Gramian of the last evaluation
            if funcs.singular():
                out["status"] = "failed"
                out["message"] = ("Gramian is singular at the solution"
                                  " (inverse-based measure undefined)")
    except _ProgressError as exc:
        raise exc.__cause__ from None
    except DeadlineError:
        out.update(status="time_limit", message=f"time limit {settings.time_limit:g} s reached")
    except ObservationSingularityError as exc:
        out.update(status="failed", message=f"path reached a landmark: {exc}")
    except _NonFiniteError:
        out.update(status="failed", message="objective is not finite")
    except ProblemError:
        raise
    except (np.linalg.LinAlgError, FloatingPointError, ValueError, ArithmeticError) as exc:
        out.update(status="failed", message=f"numerical failure: {type(exc).__name__}: {exc}")
    return out


def _slsqp_fallback(funcs: PlanFunctions, settings: PlanSettings, z0: np.ndarray,
                    res_ipm: Optional[Dict[str, Any]], out: Dict[str, Any]) -> bool:
    """Whether SLSQP runs (after the interior point, if that failed or had no start).

    A long-horizon fallback that is skipped (:data:`SLSQP_FALLBACK_MAX_VARIABLES`) says so in
    ``out``'s message (and status ``infeasible`` when the interior point had no start).
    """
    method = settings.method
    fallback = res_ipm is None or (res_ipm["status"] == "failed" and method == "auto")
    if (fallback and method == "auto" and funcs.has_hessian
            and z0.size > SLSQP_FALLBACK_MAX_VARIABLES):
        # SLSQP is dense (O(N^2) memory, O(N^3) per iteration): not for long horizons.
        if res_ipm is None:
            out.update(status="infeasible",
                       message="no strictly feasible start for the interior point")
        out["message"] += (f"; no SLSQP fallback: K m = {z0.size} > "
                           f"{SLSQP_FALLBACK_MAX_VARIABLES} (its dense workspace)")
        return False
    return fallback


def _result(problem: PlanningProblem, funcs: PlanFunctions, settings: PlanSettings,
            out: Dict[str, Any], t_start: float) -> PlanResult:
    """Evaluate the solvers' final controls (no deadline) into the :class:`PlanResult`."""
    status, message, z_final = out["status"], str(out["message"]), np.asarray(out["z"], dtype=float)
    U = z_final.reshape(int(problem.horizon), funcs.n_u)
    try:
        obj_val = float(funcs.fun(z_final))
        q = _evaluate_into(problem, U)
        viol = float(max(0.0, -funcs.constraints(z_final).min()))
    except (ObservationSingularityError, np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        X = rollout(funcs.motion, problem.start_mean, U)
        q = {"states": X, "evolution": None, "sum_trace": float("nan"),
             "trace_per_step": np.zeros(0),
             "measures": {}, "tlqg_cost": float("nan")}
        obj_val, viol = float("nan"), float("nan")
        status = "failed"
        message = message or f"cannot evaluate the final controls: {exc}"
    if status == "converged" and viol > settings.feas_tol:
        status, message = "infeasible", f"{message}; constraint violation {viol:.3g}"
    obstacle_info = _obstacle_info(funcs, z_final)
    if funcs.mirror is not None:
        message = f"{message} ({funcs.mirror.reason})"
    la = funcs.lin_aware
    planned = None
    if la is not None and np.isfinite(obj_val):
        planned = la.P_post.copy()  # funcs.fun(z_final) above ran the forward pass here
    return PlanResult(
        status=status,
        success=status == "converged",
        message=message,
        objective=settings.objective,
        measure=settings.measure,
        controls=U,
        states=q["states"],
        evolution=q["evolution"],
        objective_value=obj_val,
        sum_trace=q["sum_trace"],
        iterations=int(out["iterations"]),
        solve_time=time.perf_counter() - t_start,
        trace_per_step=q["trace_per_step"],
        measures=q["measures"],
        tlqg_cost=q["tlqg_cost"],
        constraint_violation=viol,
        kkt_residual=None if out["kkt"] is None else float(out["kkt"]),
        n_evals=funcs.n_evals,
        n_grads=funcs.n_grads,
        planned_covariances=planned,
        construction=None if la is None else la.construction,
        quadrature=None if la is None else la.quadrature,
        **obstacle_info,
    )

