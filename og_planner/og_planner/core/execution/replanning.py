"""Closed-loop T-LQG with replanning from the live belief (issue 12).

T-LQG as its authors use it (Rafieisakhaei, Chakravorty & Kumar, ICRA 2017) replans from the
current belief when the execution drifts from the plan. :class:`ReplanningLoop` is that loop:
it steps a :class:`~og_planner.core.execution.closed_loop.ClosedLoop` and, after each EKF update,
asks a :class:`ReplanTrigger` whether to replan; when due it builds a :class:`ReplanRequest`
(:func:`make_replan_request`: the current belief as the start, the remaining steps as the
horizon, the rest of the previous plan as the warm start, the plan's objective), calls the
:data:`Replanner` synchronously and switches the controller to the new plan
(:meth:`ClosedLoop.switch_plan <og_planner.core.execution.closed_loop.ClosedLoop.switch_plan>`).
The offline Monte Carlo (:mod:`og_planner.core.evaluation.monte_carlo`) and ``tracker_node`` both
step this class: the one closed loop with replanning.

Policy (:class:`ReplanPolicy`, mode ``"none"``, ``"every"`` or ``"deviation"``), after the
update that brings the belief to step ``s`` (``remaining = K - s`` steps left, no replan when
``remaining < min_remaining``):

* ``every``: replan when ``s`` is a multiple of ``period``;
* ``deviation``: replan when the sum of the NIS of the last ``nis_window`` applied updates
  lies outside the two-sided chi-square band of probability ``nis_probability`` of its
  degrees of freedom (the summed measurement dimensions)::

      chi2.ppf((1 - q) / 2, dof) <= sum NIS <= chi2.ppf((1 + q) / 2, dof)

  or when the Mahalanobis distance of the estimate from the plan under the planned
  covariance, ``sqrt((x_hat_s - x^p_s)^T (P^+_s)^{-1} (x_hat_s - x^p_s))``, exceeds
  ``sigma_bound``. After a replan (and after a failed one) the NIS window starts afresh.

A replanner that fails raises :class:`ReplanError`; the execution then continues on the old
plan (``on_failure = "continue"``, the event is kept with ``ok = False``) or stops
(``"abort"``: :attr:`ReplanningLoop.aborted`).

Replanning that does no harm (issue 22): with the policy's ``accept = "better"`` (default) a
new plan is followed only when it is predicted better than continuing the current one, both
judged from the current belief ``(x_hat_s, P_s)`` over the remaining steps by the same cost
(:func:`acceptance_objective`: the T-LQG cost ``sum tr P^+ + u^T W u``, ``lin_aware``'s own
for its plans); continuing means the tracker's feedback along the current plan from
``x_hat_s`` without noise (:func:`continuation_controls`). A new plan not lower by
:data:`ACCEPT_MARGIN` is *rejected* (``ReplanEvent.rejected``; not a failure, never an
abort): the run goes on exactly as without that replan. With ``relax_goal`` (default) a
goal ball out of reach from ``x_hat_s`` in the remaining steps is asked for grown by the
shortfall (:func:`reachable_goal_radius`) instead of the request being refused.

The objective ``"initial"`` (the evaluated straight-line initial path) replans as the
straight line from the current estimate to the goal over the remaining steps (its warm start,
evaluated, not optimized); every other objective is optimized by
:func:`~og_planner.core.planning.optimizer.plan` from the warm start.

The policy and the trigger (:class:`ReplanPolicy`, :class:`ReplanTrigger`) live in
:mod:`og_planner.core.execution.replan_policy`. :class:`ReplanSettings` is what the loop
replans with. No rclpy import here.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.execution.closed_loop import ClosedLoop, ClosedLoopBatch
from og_planner.core.estimation.ekf import BatchOutcome, UpdateOutcome
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker, lqg_control
from og_planner.core.planning.feedback import (
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    resolve_weight,
)
from og_planner.core.models.problem import PlanningProblem, straight_line_controls
from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.execution.replan_policy import (
    ReplanPolicy,
    ReplanTrigger,
    plan_arrays,
)

__all__ = [
    "ReplanError",
    "ReplanRequest",
    "make_replan_request",
    "reachable_goal_radius",
    "continuation_controls",
    "predicted_cost",
    "acceptance_objective",
    "ACCEPT_MARGIN",
    "failure_kind",
    "ReplannedPlan",
    "Replanner",
    "CoreReplanner",
    "core_replanner",
    "ReplanEvent",
    "ReplanJob",
    "replan_job",
    "ReplanSettings",
    "ReplanningBatch",
    "ReplanningLoop",
    "tracker_factory",
]

#: Plan statuses :func:`core_replanner` accepts by default.
ACCEPTED_STATUSES = ("converged", "evaluated")
#: Relative margin by which a new plan's predicted cost must undercut continuing the current
#: plan to be followed (policy ``accept = "better"``): equal costs (a replan that finds the
#: plan it continues, e.g. on a noise-free robot) keep the current plan.
ACCEPT_MARGIN = 1e-9


class ReplanError(RuntimeError):
    """A replan failed (planner failure, no answer within the timeout, unusable plan)."""


@dataclass
class ReplanRequest:
    """What a replanner is asked (see :func:`make_replan_request`).

    Attributes
    ----------
    problem : PlanningProblem
        The original problem with ``start_mean = x_hat``, ``initial_covariance = P``
        (symmetrized), ``horizon`` = the remaining steps and ``initial_controls`` = the warm
        start.
    warm_start : ndarray, shape (remaining, n_u)
    objective : str
    measure : str or None
    step : int
        The execution step the new plan starts at.
    revision : int
        The new plan's revision (previous + 1).
    reason : str
    plan_id : str
        The id of the plan being replanned (a replan keeps it).
    """

    problem: PlanningProblem
    warm_start: np.ndarray
    objective: str
    measure: Optional[str]
    step: int
    revision: int
    reason: str
    plan_id: str = ""


def reachable_goal_radius(problem: PlanningProblem, start: Any, horizon: int) -> float:
    """Return the goal radius a plan of ``horizon`` steps from ``start`` can meet (issue 22).

    ``r_g`` when the goal ball is within reach (``d <= K' s + r_g``, with ``d`` the
    distance of ``start[:2]`` from the goal and ``s`` the longest step); otherwise
    ``d - K' s + r_g``: the ball grown by the shortfall, so that the nearest reachable
    end points (a lens of depth ``r_g``) meet it.
    """
    step = problem.motion().max_step(problem.control_bound)
    d = float(np.hypot(*(np.asarray(problem.goal, dtype=float)
                         - np.asarray(start, dtype=float)[:2])))
    r_g = float(problem.goal_radius)
    return r_g if d <= int(horizon) * step + r_g else d - int(horizon) * step + r_g


def make_replan_request(problem: PlanningProblem, plan_controls: Any, plan_start_step: int,
                        objective: str, measure: Optional[str], step: int, x_hat: Any, P: Any,
                        revision: int, reason: str, plan_id: str = "", *,
                        relax_goal: bool = False) -> ReplanRequest:
    """Build the request to replan from the belief ``(x_hat, P)`` at ``step``.

    Parameters
    ----------
    problem : PlanningProblem
        The original problem (models, goal, bounds).
    plan_controls : array_like, shape (K', n_u)
        The current plan's controls; row ``i`` is step ``plan_start_step + i``.
    plan_start_step : int
    objective, measure : str, str or None
        The objective the plan was made with (``"initial"``: the straight line from
        ``x_hat``, see the module docstring).
    step : int
        The current step; the new plan covers ``step .. plan_start_step + K' - 1``.
    x_hat : array_like, shape (n_x,)
    P : array_like, shape (n_x, n_x)
    revision : int
        The new revision.
    reason : str
    plan_id : str, optional
    relax_goal : bool, optional
        When the goal ball is out of reach from ``x_hat`` in the remaining steps, ask for
        the grown ball of :func:`reachable_goal_radius` instead (default False: the
        request is refused, ``goal ... unreachable``).

    Returns
    -------
    ReplanRequest

    Raises
    ------
    ProblemError
        No step left, or a belief the problem rejects (naming the field).
    """
    U = np.asarray(plan_controls, dtype=float)
    i = int(step) - int(plan_start_step)
    if U.ndim != 2 or not 0 <= i < U.shape[0]:
        raise ProblemError.for_field("step", step, f"no step of the plan left (plan covers "
                                     f"{plan_start_step}..{plan_start_step + len(U) - 1})")
    Pm = np.asarray(P, dtype=float)
    new = problem.copy(start_mean=np.asarray(x_hat, dtype=float).tolist(),
                       initial_covariance=(0.5 * (Pm + Pm.T)).tolist(),
                       horizon=int(U.shape[0] - i), initial_controls=None)
    if relax_goal:
        new.goal_radius = reachable_goal_radius(new, new.start_mean, new.horizon)
    warm = straight_line_controls(new) if objective == "initial" else U[i:].copy()
    new.initial_controls = np.asarray(warm, dtype=float)
    new.validate()
    return ReplanRequest(problem=new, warm_start=np.asarray(warm, dtype=float),
                         objective=str(objective), measure=measure, step=int(step),
                         revision=int(revision), reason=str(reason), plan_id=str(plan_id))


@dataclass
class ReplannedPlan:
    """A replanner's answer: the plan from ``start_step`` to the end of the execution.

    Attributes
    ----------
    states : ndarray, shape (K' + 1, n_x)
    controls : ndarray, shape (K', n_u)
    planned_P : ndarray, shape (K' + 1, n_x, n_x)
    revision : int
    start_step : int
    plan_id : str
    """

    states: np.ndarray
    controls: np.ndarray
    planned_P: np.ndarray
    revision: int
    start_step: int
    plan_id: str = ""


#: A replanner: answers a request with a plan, or raises :class:`ReplanError`.
Replanner = Callable[[ReplanRequest], ReplannedPlan]


@dataclass(frozen=True)
class CoreReplanner:
    """The core's replanner: :func:`~og_planner.core.planning.optimizer.plan` in-process.

    A plain (picklable) callable, so the Monte Carlo can solve the replans of a step in
    worker processes.

    Attributes
    ----------
    settings : PlanSettings
        How each replan solves; its objective and measure are replaced by the request's.
    accept : tuple of str
        Plan statuses taken as a plan (default converged; ``evaluated`` for ``initial``).
    """

    settings: PlanSettings = field(default_factory=PlanSettings)
    accept: Tuple[str, ...] = ACCEPTED_STATUSES

    def __call__(self, request: ReplanRequest) -> ReplannedPlan:
        """Answer ``request``, or raise :class:`ReplanError` (status not accepted, not finite)."""
        try:
            if request.objective == "initial":
                res = evaluate(request.problem, request.warm_start)
            else:
                res = plan(request.problem, dataclasses.replace(
                    self.settings, objective=request.objective, measure=request.measure),
                    request.warm_start)
        except ProblemError as exc:
            raise ReplanError(f"replan rejected: {exc}") from None
        P = res.planned_P
        if res.status not in self.accept:
            raise ReplanError(f"replan {res.status}: {res.message}")
        if P is None or not np.all(np.isfinite(P)) or not np.all(np.isfinite(res.controls)):
            raise ReplanError("replan has no finite covariances")
        return ReplannedPlan(np.asarray(res.states, dtype=float),
                             np.asarray(res.controls, dtype=float), np.asarray(P, dtype=float),
                             int(request.revision), int(request.step), request.plan_id)


def core_replanner(settings: Optional[PlanSettings] = None,
                   accept: Sequence[str] = ACCEPTED_STATUSES) -> Replanner:
    """Make the core's replanner (:class:`CoreReplanner`).

    Parameters
    ----------
    settings : PlanSettings, optional
        How each replan solves (default ``PlanSettings()``: 200 iterations, no time limit).
    accept : sequence of str, optional
        Plan statuses taken as a plan (default converged; ``evaluated`` for ``initial``).

    Returns
    -------
    Replanner
    """
    base = PlanSettings() if settings is None else settings
    if not isinstance(base, PlanSettings):
        raise ProblemError.for_field("settings", base, "must be a PlanSettings")
    return CoreReplanner(base, tuple(accept))


def tracker_factory(lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                    lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT
                    ) -> Callable[[PlanningProblem, np.ndarray, np.ndarray], LQGTracker]:
    """``make_tracker(problem, states, controls)``: the LQG tracker with these weights.

    Parameters
    ----------
    lqr_state_weight, lqr_control_weight : sequence of float
        One value ``s`` (``s I``), a diagonal or a row-major matrix
        (:func:`~og_planner.core.planning.feedback.resolve_weight`).

    Returns
    -------
    callable
    """
    def make_tracker(problem: PlanningProblem, states: np.ndarray, controls: np.ndarray
                     ) -> LQGTracker:
        motion = problem.motion()
        Wx = resolve_weight(lqr_state_weight, motion.n_x, "lqr_state_weight")
        Wu = resolve_weight(lqr_control_weight, motion.n_u, "lqr_control_weight")
        return LQGTracker(motion, states, controls, Wx, Wu, problem.control_bound)

    return make_tracker


@dataclass
class ReplanEvent:
    """One replan attempt.

    Attributes
    ----------
    step : int
        The step the new plan starts at (the belief's step after the triggering update).
    revision : int
        The revision asked for (the current one after a successful replan).
    reason : str
        Why the trigger fired.
    ok : bool
        The replan succeeded and the controller follows it.
    message : str
        Empty when ok, else why it failed.
    latency : float
        Seconds spent in the replanner (and switching).
    rejected : bool
        The replan succeeded but its plan was predicted no better than continuing the
        current one (policy ``accept = "better"``): not followed, not a failure (``ok`` is
        False, ``message`` says so).
    predicted_cost : float
        The new plan's objective from the current belief over the remaining steps (NaN when
        the replan failed or was not compared).
    continue_cost : float
        The same objective of continuing the current plan from the current belief
        (:func:`continuation_controls`; NaN when not compared).
    goal_radius : float
        The goal radius the replan was asked for (grown above ``r_g`` when the goal ball
        was out of reach and the policy relaxes it; NaN when no request was made).
    """

    step: int
    revision: int
    reason: str
    ok: bool
    message: str
    latency: float
    rejected: bool = False
    predicted_cost: float = float("nan")
    continue_cost: float = float("nan")
    goal_radius: float = float("nan")

    @property
    def outcome(self) -> str:
        """``accepted`` (followed), ``rejected`` (predicted no better) or ``failed``."""
        return "accepted" if self.ok else "rejected" if self.rejected else "failed"

    def to_dict(self) -> Dict[str, Any]:
        """Plain fields."""
        return asdict(self)


#: ``make_tracker(problem, states, controls)``: the LQG tracker along a plan.
TrackerFactory = Callable[[PlanningProblem, np.ndarray, np.ndarray], LQGTracker]


@dataclass(frozen=True)
class ReplanSettings:
    """What a :class:`ReplanningLoop` replans with (checked on construction, naming the field).

    Attributes
    ----------
    objective : str
        The objective the plan was made with (what a replan optimizes; ``"initial"``: the
        straight line, see the module docstring).
    measure : str or None
        Its Gramian measure (``og``/``sfim``).
    policy : ReplanPolicy
        When to replan (default mode ``off``).
    replanner : Replanner or None
        Needed unless the policy is none (:func:`core_replanner`, or the tracker's service).
    make_tracker : callable
        ``make_tracker(problem, states, controls) -> LQGTracker`` for a new plan
        (:func:`tracker_factory`; default the tracker's LQR weights).
    """

    objective: str = ""
    measure: Optional[str] = None
    policy: ReplanPolicy = field(default_factory=ReplanPolicy)
    replanner: Optional[Replanner] = None
    make_tracker: TrackerFactory = field(default_factory=lambda: tracker_factory())

    def __post_init__(self) -> None:
        """Check the policy and that a policy that replans has a replanner."""
        if not isinstance(self.policy, ReplanPolicy):
            raise ProblemError.for_field("replan", self.policy, "must be a ReplanPolicy")
        self.policy.validate()
        if self.policy.mode != "none" and self.replanner is None:
            raise ProblemError.for_field("replanner", None,
                                         f"mode {self.policy.mode!r} needs a replanner")
        object.__setattr__(self, "objective", str(self.objective))


@dataclass
class ReplanJob:
    """One run's replan: what :func:`replan_job` needs (built in the loop's process)."""

    problem: PlanningProblem
    plan_controls: np.ndarray
    plan_start_step: int
    objective: str
    measure: Optional[str]
    step: int
    x_hat: np.ndarray
    P: np.ndarray
    revision: int
    reason: str
    plan_id: str
    remaining: int
    plan_states: Optional[np.ndarray] = None
    plan_gains: Optional[np.ndarray] = None
    accept: str = "always"
    accept_cost: str = "estimation"
    relax_goal: bool = False


@dataclass
class ReplanAnswer:
    """What :func:`replan_job` returns: the new tracker and ``P^+`` (None unless followed)."""

    tracker: Optional[LQGTracker]
    planned_P: Optional[np.ndarray]
    event: ReplanEvent


def continuation_controls(motion: Any, x_hat: Any, states: Any, controls: Any, gains: Any,
                          control_bound: float) -> np.ndarray:
    """Return the controls of continuing a plan from ``x_hat``: the LQG closed loop without noise.

    ``x_0 = x_hat``, ``u_t = clip(u^p_t - L_t (x_t - x^p_t), r_u)``,
    ``x_{t+1} = f(x_t, u_t)``: the mean path the tracker's feedback steers the robot along
    when it keeps the plan (the estimate following the mean), so that the plan's objective of
    these controls from the current belief is the planner's own prediction of continuing.

    Parameters
    ----------
    motion : MotionModel
    x_hat : array_like, shape (n_x,)
    states, controls, gains : array_like
        The plan's remaining ``x^p_t`` (``(K' + 1, n_x)`` or ``(K', n_x)``), ``u^p_t``
        ``(K', n_u)`` and ``L_t`` ``(K', n_u, n_x)``, row 0 at the current step.
    control_bound : float

    Returns
    -------
    ndarray, shape (K', n_u)
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    L = np.asarray(gains, dtype=float)
    x = np.asarray(x_hat, dtype=float).copy()
    out = np.empty_like(U)
    for t in range(U.shape[0]):
        out[t] = lqg_control(U[t], L[t], x, X[t], control_bound)
        x = np.asarray(motion.f(x, out[t]), dtype=float)
    return out


def acceptance_objective(objective: str, cost: str = "estimation") -> str:
    """Return the objective a replan of a plan made with ``objective`` is judged by.

    ``cost = "estimation"`` (the policy's default ``accept_cost``): the predicted estimation
    error the execution is measured by, ``lin_aware``'s own objective (its ``sum tr P``
    over the closed-loop spread, what the SLR filter executes) for a ``lin_aware`` plan, the
    T-LQG cost ``sum tr P^+_t + u^T W u`` for every other (``og`` / ``sfim``'s Gramian
    measures are scale-free: a plan can improve them and lose information). ``cost =
    "objective"``: the plan's own objective (``initial``, which has none, T-LQG's).
    ``cost = "lin_aware"``: every plan by ``lin_aware``'s objective (the linearization-aware
    prediction of the estimation error, for plans executed with any filter).
    """
    if cost == "objective":
        return "tlqg" if objective == "initial" else objective
    if cost == "lin_aware":
        return "lin_aware"
    return "lin_aware" if objective == "lin_aware" else "tlqg"


def predicted_cost(problem: PlanningProblem, controls: Any, objective: str,
                   measure: Optional[str] = None) -> float:
    """Return the objective of ``controls`` from ``problem``'s start belief (the prediction).

    :meth:`PlanFunctions.fun <og_planner.core.planning.objectives.PlanFunctions.fun>` of
    ``objective`` (``initial``, the straight line, has no objective of its own: its T-LQG
    cost ``sum tr P^+_t + u^T W u``, whose first part is what the plan promises); NaN when
    it cannot be evaluated (a singular information matrix, not finite).
    """
    obj = "tlqg" if objective == "initial" else objective
    try:
        funcs = PlanFunctions(problem, obj, measure)
        value = float(funcs.fun(np.asarray(controls, dtype=float).reshape(-1)))
    except (ProblemError, np.linalg.LinAlgError, FloatingPointError, ValueError):
        return float("nan")
    return value if np.isfinite(value) else float("nan")


#: Kinds of failed replans: (text in the message, kind), the first match wins.
FAILURE_KINDS: Tuple[Tuple[str, str], ...] = (
    ("unreachable", "goal out of reach"),
    ("replan infeasible", "infeasible"),
    ("replan iteration_limit", "iteration limit"),
    ("replan time_limit", "time limit"),
    ("replan failed", "solver failed"),
    ("did not answer", "no answer"),
    ("not finite", "not finite"),
    ("controls for", "wrong length"),
    ("no replanner", "no replanner"),
)


def failure_kind(message: str) -> str:
    """Return the kind of a failed replan from its message (:data:`FAILURE_KINDS`, or other)."""
    for text, kind in FAILURE_KINDS:
        if text in message:
            return kind
    return "other"


def _better(new: float, current: float) -> bool:
    """Say whether the new predicted cost undercuts continuing by :data:`ACCEPT_MARGIN`."""
    if not np.isfinite(new):
        return False
    if not np.isfinite(current):
        return True
    return new < current - ACCEPT_MARGIN * abs(current)


def replan_job(job: ReplanJob, replanner: Optional[Replanner], make_tracker: "TrackerFactory"
               ) -> ReplanAnswer:
    """Do one run's replan: the request, the replanner, the answer's checks, the new tracker.

    With the current plan's states and gains in the job, the new plan is compared with
    continuing the current one, both by the plan's objective from the current belief over
    the remaining steps (:func:`predicted_cost` of the new controls and of
    :func:`continuation_controls`; both kept in the answer); with ``job.accept == "better"``
    a new plan not lower by :data:`ACCEPT_MARGIN` is rejected (``tracker`` None,
    ``rejected`` True).

    Returns
    -------
    ReplanAnswer
        The tracker and planned ``P`` when the new plan is to be followed, else None and
        why (``message``).
    """
    t0 = time.perf_counter()
    radius = float("nan")
    new_cost = old_cost = float("nan")

    def answer(tracker: Optional[LQGTracker], P: Optional[np.ndarray], message: str,
               rejected: bool = False) -> ReplanAnswer:
        return ReplanAnswer(tracker, P, ReplanEvent(
            int(job.step), int(job.revision), job.reason, not message, message,
            time.perf_counter() - t0, rejected, new_cost, old_cost, radius))
    try:
        if replanner is None:
            raise ReplanError("no replanner")
        request = make_replan_request(job.problem, job.plan_controls, job.plan_start_step,
                                      job.objective, job.measure, job.step, job.x_hat, job.P,
                                      job.revision, job.reason, job.plan_id,
                                      relax_goal=job.relax_goal)
        radius = float(request.problem.goal_radius)
        new = replanner(request)
        X, P = plan_arrays(new.states, new.planned_P)
        U = np.asarray(new.controls, dtype=float)
        if U.shape != (job.remaining, job.plan_controls.shape[1]) \
                or X.shape[0] != job.remaining + 1:
            raise ReplanError(f"replan has {U.shape[0]} controls for {job.remaining} steps")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.all(np.isfinite(P))):
            raise ReplanError("replan is not finite")
        if job.plan_states is not None and job.plan_gains is not None:
            i = int(job.step) - int(job.plan_start_step)
            rest = continuation_controls(request.problem.motion(), job.x_hat,
                                         job.plan_states[i:], job.plan_controls[i:],
                                         job.plan_gains[i:], request.problem.control_bound)
            judge = acceptance_objective(job.objective, job.accept_cost)
            new_cost = predicted_cost(request.problem, U, judge, job.measure)
            old_cost = predicted_cost(request.problem, rest, judge, job.measure)
            if job.accept == "better" and not _better(new_cost, old_cost):
                return answer(None, None, f"replan rejected: predicted cost {new_cost:.6g} not "
                              f"below {old_cost:.6g} of continuing the current plan", True)
        tracker = make_tracker(request.problem, X, U)
    except (ReplanError, ProblemError) as exc:
        return answer(None, None, str(exc))
    return answer(tracker, P, "")


#: The replanner and tracker factory of the worker processes: set before they are forked,
#: inherited by them (so neither need be picklable; only the jobs and answers travel).
_WORKER: Tuple[Optional[Replanner], Any] = (None, None)


def _job_in_worker(job: ReplanJob) -> ReplanAnswer:
    """:func:`replan_job` with the replanner and factory the worker inherited."""
    return replan_job(job, *_WORKER)


def _pid(_: int) -> int:
    return os.getpid()


class ReplanningBatch:
    """N executions (a :class:`ClosedLoopBatch`) that replan from their beliefs when due.

    After each update, the :class:`ReplanTrigger` says which runs replan; their requests
    (:func:`make_replan_request`) are solved together - in ``workers`` processes when more
    than one - and each run follows its new plan from that step on (its own row of the
    :class:`~og_planner.core.execution.closed_loop.PlanBank`). A failed replan keeps the old
    plan (``on_failure = "continue"``) or stops that run (``"abort"``: :attr:`aborted`).

    Parameters
    ----------
    loop : ClosedLoopBatch
        At step 0, following the initial plan.
    problem : PlanningProblem
        The original problem of the plan.
    plan_states, plan_controls, plan_P : array_like
        The initial plan, shapes ``(K + 1, n_x)``, ``(K, n_u)``, ``(K + 1, n_x, n_x)``.
    settings : ReplanSettings
    plan_id : str, optional
    monitor : ConsistencyMonitor, optional
        Of ``N`` runs; records every update's outcome of the runs still executing.
    revision : int, optional
        The initial plan's revision (default 0).
    workers : int, optional
        Processes that solve the replans of a step (default 1: in this process).

    Attributes
    ----------
    events : list of list of ReplanEvent
        Per run.
    revision : ndarray of int, shape (N,)
    aborted : list of (str or None)
        Per run: why it stopped.
    """

    def __init__(self, loop: ClosedLoopBatch, problem: PlanningProblem, plan_states: Any,
                 plan_controls: Any, plan_P: Any, settings: ReplanSettings, *,
                 plan_id: str = "", monitor: Any = None, revision: int = 0,
                 workers: int = 1) -> None:
        if not isinstance(settings, ReplanSettings):
            raise ProblemError.for_field("settings", settings, "must be a ReplanSettings")
        X, P = plan_arrays(plan_states, plan_P)
        U = np.asarray(plan_controls, dtype=float)
        if U.ndim != 2 or U.shape[0] != X.shape[0] - 1 or U.shape[0] != loop.horizon:
            raise ProblemError.for_field("plan_controls", U.shape,
                                         f"need ({loop.horizon}, n_u) for the loop's horizon")
        N = loop.belief.runs
        self.loop = loop
        self.problem = problem
        self.settings = settings
        self.objective, self.measure = settings.objective, settings.measure
        self.policy, self.replanner = settings.policy, settings.replanner
        self.make_tracker = settings.make_tracker
        self.plan_id = str(plan_id)
        self.monitor = monitor
        self.workers = max(1, int(workers))
        loop.plans.covariances = P[None].copy()
        self.trigger = ReplanTrigger(self.policy, N)
        self.events: List[List[ReplanEvent]] = [[] for _ in range(N)]
        self.revision = np.full(N, int(revision))
        self.aborted: List[Optional[str]] = [None] * N
        self._active = np.ones(N, dtype=bool)
        self._pool: Any = None

    @property
    def active(self) -> np.ndarray:
        """Per run: still executing (not aborted); a copy."""
        return self._active.copy()

    def abort(self, runs: np.ndarray, reason: str) -> None:
        """Stop runs ``runs`` now (their :attr:`aborted` says ``reason``)."""
        for r in np.asarray(runs, dtype=int).reshape(-1).tolist():
            if self.aborted[r] is None:
                self.aborted[r] = reason
                self._active[r] = False

    def plan_of(self, run: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``(states, controls, planned_P, start_step)`` of the plan run ``run`` follows."""
        bank = self.loop.plans
        m = int(bank.index[run])
        s = int(bank.start[m])
        return bank.states[m, s:], bank.controls[m, s:], bank.covariances[m, s:], s

    def control(self, t: int) -> np.ndarray:
        """``u_t`` of every run's plan (:meth:`ClosedLoopBatch.control`), shape ``(N, n_u)``."""
        return self.loop.control(t)

    def update(self, U: np.ndarray, Z: Optional[np.ndarray] = None,
               rows: Optional[np.ndarray] = None, measured: Optional[np.ndarray] = None
               ) -> BatchOutcome:
        """Predict and update every run (:meth:`ClosedLoopBatch.update`), then replan the due."""
        outcome = self.loop.update(U, Z, rows, measured)
        self.after_update(outcome)
        return outcome

    def after_update(self, outcome: Any) -> None:
        """Record the update of the runs still executing; replan the runs the trigger names."""
        active = self.active
        if self.monitor is not None:
            self.monitor.record(outcome, active)
        loop = self.loop
        if loop.done:
            return
        step = loop.step
        bank = loop.plans
        if self.policy.mode == "none":
            return
        idx = bank.index
        due = self.trigger.observe(step, outcome, loop.belief.x, bank.states[idx, step],
                                   bank.covariances[idx, step], loop.horizon,
                                   active & loop.belief.finite)
        if due:
            self.replan(due)

    def _solve_all(self, jobs: List[ReplanJob]) -> List[ReplanAnswer]:
        if self.workers == 1 or len(jobs) < 2:
            return [replan_job(job, self.replanner, self.make_tracker) for job in jobs]
        if self._pool is None:
            import concurrent.futures
            import multiprocessing
            global _WORKER
            _WORKER = (self.replanner, self.make_tracker)
            self._pool = concurrent.futures.ProcessPoolExecutor(
                self.workers, mp_context=multiprocessing.get_context("fork"))
            for _ in self._pool.map(_pid, range(self.workers)):  # fork them now
                pass
        chunk = max(1, len(jobs) // (4 * self.workers))
        return list(self._pool.map(_job_in_worker, jobs, chunksize=chunk))

    def close(self) -> None:
        """Stop the worker processes (if any)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def replan(self, reasons: Dict[int, str]) -> List[ReplanEvent]:
        """Replan runs ``reasons`` now from their beliefs (what the trigger calls; also by hand).

        Returns
        -------
        list of ReplanEvent
            One per run, also appended to its :attr:`events`. A run that replanned follows its
            new plan from the current step and its :attr:`revision` is raised.
        """
        loop = self.loop
        step = loop.step
        runs = sorted(int(r) for r in reasons)
        jobs = []
        bank = loop.plans
        for r in runs:
            X, U, _, start = self.plan_of(r)
            m = int(bank.index[r])
            jobs.append(ReplanJob(self.problem, U, start, self.objective, self.measure, step,
                                  loop.belief.x[r], loop.belief.P[r], int(self.revision[r]) + 1,
                                  reasons[r], self.plan_id, loop.horizon - step,
                                  plan_states=X, plan_gains=bank.gains[m, start:],
                                  accept=self.policy.accept,
                                  accept_cost=self.policy.accept_cost,
                                  relax_goal=self.policy.relax_goal))
        events: List[ReplanEvent] = []
        new_runs: List[int] = []
        trackers: List[LQGTracker] = []
        covariances: List[np.ndarray] = []
        for r, job, ans in zip(runs, jobs, self._solve_all(jobs)):
            if ans.tracker is not None:
                trackers.append(ans.tracker)
                covariances.append(ans.planned_P)
                new_runs.append(r)
            event = ans.event
            if event.outcome == "failed" and self.policy.on_failure == "abort":
                self.abort(np.array([r]), f"replan at step {step} failed: {event.message}")
            self.events[r].append(event)
            events.append(event)
        if new_runs:
            loop.switch_plans(np.array(new_runs), trackers, step, covariances)
            self.revision[new_runs] += 1
        self.trigger.clear_window(np.array(runs, dtype=int))
        return events


class ReplanningLoop:
    """A :class:`ClosedLoop` that replans from its belief when its policy says so.

    A :class:`ReplanningBatch` of one run (the tracker's execution).

    Parameters
    ----------
    loop : ClosedLoop
        At step 0, following the initial plan.
    problem : PlanningProblem
        The original problem of the plan.
    plan_states, plan_controls, plan_P : array_like
        The initial plan, shapes ``(K + 1, n_x)``, ``(K, n_u)``, ``(K + 1, n_x, n_x)``.
    settings : ReplanSettings
        The plan's objective and measure, the policy, the replanner and the tracker factory.
    plan_id : str, optional
    monitor : ConsistencyMonitor, optional
        Of one run; records every update's outcome.
    revision : int, optional
        The initial plan's revision (default 0).
    """

    def __init__(self, loop: ClosedLoop, problem: PlanningProblem, plan_states: Any,
                 plan_controls: Any, plan_P: Any, settings: ReplanSettings, *,
                 plan_id: str = "", monitor: Any = None, revision: int = 0) -> None:
        self.loop = loop
        self.batch = ReplanningBatch(loop.batch, problem, plan_states, plan_controls, plan_P,
                                     settings, plan_id=plan_id, monitor=monitor,
                                     revision=revision)
        self.problem, self.settings, self.monitor = problem, settings, monitor
        self.objective, self.measure = settings.objective, settings.measure
        self.policy, self.replanner = settings.policy, settings.replanner
        self.make_tracker = settings.make_tracker
        self.plan_id = str(plan_id)

    @property
    def events(self) -> List[ReplanEvent]:
        """The replan attempts."""
        return self.batch.events[0]

    @property
    def revision(self) -> int:
        """The current plan's revision."""
        return int(self.batch.revision[0])

    @property
    def aborted(self) -> Optional[str]:
        """Why the execution stopped (a failed replan with ``on_failure = "abort"``)."""
        return self.batch.aborted[0]

    @property
    def plan(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``(states, controls, planned_P, start_step)`` of the plan being followed."""
        return self.batch.plan_of(0)

    @property
    def replans(self) -> int:
        """Successful replans."""
        return sum(1 for e in self.events if e.ok)

    @property
    def failed_replans(self) -> int:
        """Failed replans (rejected ones not counted: :attr:`rejected_replans`)."""
        return sum(1 for e in self.events if e.outcome == "failed")

    @property
    def rejected_replans(self) -> int:
        """Replans rejected as predicted no better than continuing (policy ``accept``)."""
        return sum(1 for e in self.events if e.rejected)

    @property
    def done(self) -> bool:
        """The execution finished (or aborted)."""
        return self.loop.done or self.aborted is not None

    def control(self, t: int) -> np.ndarray:
        """``u_t`` of the plan being followed (:meth:`ClosedLoop.control`).

        Raises
        ------
        ProblemError
            ``t`` is not the current step, or the execution aborted.
        """
        if self.aborted is not None:
            raise ProblemError.for_field("t", t, f"the execution aborted: {self.aborted}")
        return self.loop.control(t)

    def update(self, u: Sequence[float], z: Optional[Sequence[float]] = None,
               rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """EKF predict and update (:meth:`ClosedLoop.update`), then replan when due."""
        outcome = self.loop.update(u, z, rows)
        self.batch.after_update(outcome)
        return outcome

    def update_from(self, u: Sequence[float], measurement: Any) -> UpdateOutcome:
        """:meth:`update` with a measurement object (:meth:`ClosedLoop.update_from`)."""
        outcome = self.loop.update_from(u, measurement)
        self.batch.after_update(outcome)
        return outcome

    def replan(self, reason: str) -> ReplanEvent:
        """Replan now from the current belief (:meth:`ReplanningBatch.replan` of the one run)."""
        return self.batch.replan({0: reason})[0]
