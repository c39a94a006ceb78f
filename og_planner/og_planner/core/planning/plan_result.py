"""The result of a plan: :class:`PlanResult`, and the evaluation of given controls.

:func:`og_planner.core.planning.optimizer.plan` returns a :class:`PlanResult`; :func:`evaluate`
returns its subclass :class:`Evaluation` for a given control sequence (``status =
"evaluated"``). The covariances, traces and measures of both always come from
:func:`og_planner.core.planning.riccati.covariance_evolution` (the Joseph-form
:func:`~og_planner.core.planning.riccati.kalman_update`) along the nominal path, through the one
helper that computes them. :data:`STATUSES` are the solver outcomes of a plan.

No rclpy import here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

import numpy as np

from og_planner.core.models.checks import finite_array
from og_planner.core.models.errors import ObservationSingularityError, ProblemError
from og_planner.core.planning.gramian import all_measures, observability_gramian
from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.riccati import (
    CovarianceEvolution,
    covariance_evolution,
    rollout,
    tlqg_cost,
)

__all__ = ["FEASIBILITY_TOL", "STATUSES", "PlanResult", "Evaluation", "evaluate",
           "violated_constraints"]

STATUSES = ("converged", "iteration_limit", "time_limit", "infeasible", "failed")

#: Largest violation of a squared-form constraint an evaluation accepts as feasible
#: (the optimizer's default ``feas_tol``).
FEASIBILITY_TOL = 1e-9


@dataclass
class PlanResult:
    """Outcome of :func:`~og_planner.core.planning.optimizer.plan`.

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
        The six OG measures of :data:`~og_planner.core.planning.gramian.MEASURES` at
        ``controls`` (empty when the Gramian is undefined: a range/bearing
        state on a landmark).
    tlqg_cost : float
        ``sum_t [tr P^+_t + u^T W u]`` at ``controls`` (Problem 3 value).
    constraint_violation : float
        ``max(0, -min c_i)`` over the squared-form constraints.
    kkt_residual : float or None
        Relative first-order residual at the end (None if not computed).
    n_evals, n_grads : int
        Objective forward / adjoint passes.
    planned_covariances : ndarray, shape (K + 1, n_x, n_x), or None
        ``lin_aware`` only: the covariances it plans with (see :attr:`planned_P`).
    construction, quadrature : str or None
        ``lin_aware`` only: its information construction and quadrature.
    obstacle_margin : float or None
        Problems with obstacles only: the smallest chance-constraint value ``g`` [m] over
        the steps and obstacles (eqs. OC-1/OC-2 of
        :mod:`~og_planner.core.planning.obstacle_constraints`; ``>= 0``: every constraint
        holds).
    collision_bound : ndarray, shape (K,), or None
        Problems with obstacles only: the planned bound on the collision probability at
        steps ``t = 1..K`` (the Gaussian probability of crossing the obstacles' separating
        half-planes, summed; ``<= collision_probability`` where the constraints hold).
    min_clearance : float or None
        Problems with obstacles only: the smallest clearance of the nominal path [m]
        (signed distance to the nearest obstacle minus the robot's radius, ``t = 1..K``).
    collision_probability : float or None
        Problems with obstacles only: ``delta``, the bound the plan was asked to keep.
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
    planned_covariances: Optional[np.ndarray] = None
    construction: Optional[str] = None
    quadrature: Optional[str] = None
    obstacle_margin: Optional[float] = None
    collision_bound: Optional[np.ndarray] = None
    min_clearance: Optional[float] = None
    collision_probability: Optional[float] = None

    @property
    def filter(self) -> str:
        """The filter model behind :attr:`planned_P`, the one to execute the plan with.

        ``"slr"`` (the statistically linearized update,
        :func:`og_planner.core.estimation.filters.slr_update`)
        for ``lin_aware`` and ``mirror_aware`` (whose promise is ``lin_aware``'s); ``"ekf"`` (the
        nominal linearization) for every other plan.
        """
        return "slr" if self.objective in ("lin_aware", "mirror_aware") else "ekf"

    @property
    def planned_P(self) -> Optional[np.ndarray]:
        """The covariances the plan promises, shape ``(K + 1, n_x, n_x)``.

        ``lin_aware``: its own ``P^+_t`` (eqs. LA-1..LA-7 of
        :mod:`og_planner.core.planning.lin_aware`);
        every other objective: the nominal Riccati evolution ``evolution.P_post``.
        """
        if self.planned_covariances is not None:
            return self.planned_covariances
        return None if self.evolution is None else self.evolution.P_post

    @property
    def planned_sum_trace(self) -> float:
        """The promised sum of traces of the posterior covariance, ``sum_{t=1}^K tr P^+_t``.

        Over :attr:`planned_P`: ``lin_aware``'s own covariances when it has them, else the
        nominal evolution's (:attr:`sum_trace`).
        """
        if self.planned_covariances is None:
            return float(self.sum_trace)
        return float(np.trace(np.asarray(self.planned_covariances)[1:], axis1=1, axis2=2).sum())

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
            "kkt_residual": (None if self.kkt_residual is None
                             else _finite_or_none(self.kkt_residual)),
            "n_evals": int(self.n_evals),
            "n_grads": int(self.n_grads),
            "controls": np.asarray(self.controls).tolist(),
            "states": np.asarray(self.states).tolist(),
            "covariances": None if ev is None else ev.P_post.tolist(),
            **({} if self.planned_covariances is None else {
                "planned_sum_trace": _finite_or_none(self.planned_sum_trace),
                "planned_covariances": np.asarray(self.planned_covariances).tolist(),
                "construction": self.construction,
                "quadrature": self.quadrature,
                "filter": self.filter,
            }),
            **({} if self.collision_bound is None else {
                "obstacle_margin": _finite_or_none(self.obstacle_margin),
                "min_clearance": _finite_or_none(self.min_clearance),
                "collision_probability": float(self.collision_probability),
                "collision_bound": [_finite_or_none(v) for v in
                                    np.asarray(self.collision_bound)],
            }),
        }


@dataclass
class Evaluation(PlanResult):
    """Evaluation of given controls (:func:`evaluate`); ``status = "evaluated"``."""


def _finite_or_none(v: float) -> Optional[float]:
    v = float(v)
    return v if np.isfinite(v) else None


def _check_controls(problem: PlanningProblem, U: Any, name: str = "initial_controls") -> np.ndarray:
    K, n_u = int(problem.horizon), problem.motion().n_u
    return np.array(finite_array(name, U, (K, n_u)), dtype=float)


def _evaluate_into(problem: PlanningProblem, U: np.ndarray) -> Dict[str, Any]:
    """Compute the reported quantities at ``U`` via the shared Joseph-form recursion."""
    motion, obs = problem.motion(), problem.observation()
    X = rollout(motion, problem.start_mean, U)
    ev = covariance_evolution(motion, obs, X, U, problem.initial_covariance, problem.process_noise)
    try:
        measures = all_measures(observability_gramian(motion, obs, X, U))
    except ObservationSingularityError:  # H_0 undefined (start on a landmark): OG undefined
        measures = {}
    tr = ev.trace_post
    return {
        "states": X,
        "evolution": ev,
        "sum_trace": float(tr[1:].sum()),
        "trace_per_step": tr,
        "measures": measures,
        "tlqg_cost": tlqg_cost(ev, U, problem.control_weight),
    }


def _obstacle_info(funcs: PlanFunctions, z: np.ndarray) -> Dict[str, Any]:
    """Return the result's obstacle fields at ``z`` (empty without obstacles or if undefined)."""
    oc = funcs.obstacles
    if oc is None:
        return {}
    try:
        g = oc.values(z)
        return {"obstacle_margin": float(g.min()),
                "collision_bound": oc.collision_bounds(z),
                "min_clearance": float(oc.map.clearance(oc.X[1:, :2]).min()),
                "collision_probability": oc.map.collision_probability}
    except (ObservationSingularityError, np.linalg.LinAlgError, ValueError, ArithmeticError):
        return {}


def violated_constraints(problem: PlanningProblem, controls: np.ndarray, c: np.ndarray,
                         tol: float = FEASIBILITY_TOL) -> List[str]:
    """Name the constraints of Problem 3 that ``controls`` violate (empty: feasible).

    Parameters
    ----------
    problem : PlanningProblem
    controls : ndarray, shape (K, n_u)
    c : ndarray, shape (K + 1,) or (K + 1 + K M,)
        :meth:`~og_planner.core.planning.objectives.PlanFunctions.constraints` at
        ``controls``: ``r_u^2 - ||u_t||^2`` (t = 0..K-1), then ``r_g^2 - ||x_K - x_g||^2``,
        then the ``K M`` obstacle chance constraints of a problem with obstacles.
    tol : float, optional
        Largest accepted violation of a squared-form constraint.

    Returns
    -------
    list of str
        ``"control bound: ..."`` (the largest ``||u_t||``, its step and how many steps
        exceed ``r_u``), ``"goal ball: ..."`` (``||x_K - x_g||`` against ``r_g``) and
        ``"obstacle chance constraint: ..."`` (the most violated step and obstacle).
    """
    K = int(problem.horizon)
    out: List[str] = []
    over = np.flatnonzero(c[:K] < -tol)
    if over.size:
        norms = np.linalg.norm(np.asarray(controls, dtype=float), axis=1)
        t = int(np.argmax(norms))
        out.append(f"control bound: ||u_{t}|| = {norms[t]:.6g} > r_u = "
                   f"{float(problem.control_bound):g} ({over.size} of {K} steps exceed it)")
    if c[K] < -tol:
        rg = float(problem.goal_radius)
        distance = float(np.sqrt(max(0.0, rg * rg - float(c[K]))))
        out.append(f"goal ball: ||x_K - x_g|| = {distance:.6g} > r_g = {rg:g}")
    if c.size > K + 1:
        g = np.asarray(c[K + 1:]).reshape(K, -1)
        n_bad = int(np.count_nonzero(g < -tol))
        if n_bad:
            t, o = np.unravel_index(int(np.argmin(g)), g.shape)
            out.append(f"obstacle chance constraint: obstacles[{o}] at step {t + 1}: margin "
                       f"{float(g[t, o]):.3g} m < 0 ({n_bad} of {g.size} step-obstacle pairs "
                       f"violate it)")
    return out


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
        ``success`` says whether the path is feasible (Problem 3's constraints:
        ``||u_t|| <= r_u``, ``||x_K - x_g|| <= r_g``, within :data:`FEASIBILITY_TOL`);
        when it is not, ``message`` names the violated constraints
        (:func:`violated_constraints`).

    Raises
    ------
    ProblemError
        Invalid problem or controls; :class:`ObservationSingularityError`
        when the path passes through a landmark (range/bearing); a ``ProblemError``
        naming ``controls`` (and the violated constraints) when the covariance
        recursion is numerically singular along the path (e.g. controls of 1e6).
    """
    t0 = time.perf_counter()
    problem.validate()
    U = _check_controls(problem, controls, "controls")
    funcs = PlanFunctions(problem, "tlqg")
    c = funcs.constraints(U.reshape(-1))
    violated = violated_constraints(problem, U, c)
    try:
        q = _evaluate_into(problem, U)
    except np.linalg.LinAlgError:
        raise ProblemError(
            "controls: the covariances along this path cannot be computed (the Kalman "
            "update is numerically singular)"
            + (f"; the path is infeasible: {'; '.join(violated)}" if violated else ""),
            field="controls") from None
    return Evaluation(
        status="evaluated",
        success=not violated,
        message=("evaluated given controls" if not violated else
                 f"evaluated given controls: infeasible: {'; '.join(violated)}"),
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
        **_obstacle_info(funcs, U.reshape(-1)),
    )
