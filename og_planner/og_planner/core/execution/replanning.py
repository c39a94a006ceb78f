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
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.ekf import UpdateOutcome
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.planning.feedback import (
    DEFAULT_LQR_CONTROL_WEIGHT,
    DEFAULT_LQR_STATE_WEIGHT,
    resolve_weight,
)
from og_planner.core.models.problem import PlanningProblem, straight_line_controls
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
    "ReplannedPlan",
    "Replanner",
    "core_replanner",
    "ReplanEvent",
    "ReplanSettings",
    "ReplanningLoop",
    "tracker_factory",
]

#: Plan statuses :func:`core_replanner` accepts by default.
ACCEPTED_STATUSES = ("converged", "evaluated")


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


def make_replan_request(problem: PlanningProblem, plan_controls: Any, plan_start_step: int,
                        objective: str, measure: Optional[str], step: int, x_hat: Any, P: Any,
                        revision: int, reason: str, plan_id: str = "") -> ReplanRequest:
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


def core_replanner(settings: Optional[PlanSettings] = None,
                   accept: Sequence[str] = ACCEPTED_STATUSES) -> Replanner:
    """Make the core's replanner: :func:`~og_planner.core.planning.optimizer.plan` in-process.

    Parameters
    ----------
    settings : PlanSettings, optional
        How each replan solves (default ``PlanSettings()``: 200 iterations, no time limit);
        its objective and measure are replaced by the request's.
    accept : sequence of str, optional
        Plan statuses taken as a plan (default converged; ``evaluated`` for ``initial``).

    Returns
    -------
    Replanner
        Raises :class:`ReplanError` when the plan's status is not accepted or the plan has no
        finite covariances.
    """
    base = PlanSettings() if settings is None else settings
    if not isinstance(base, PlanSettings):
        raise ProblemError.for_field("settings", base, "must be a PlanSettings")
    accepted = tuple(accept)

    def replanner(request: ReplanRequest) -> ReplannedPlan:
        try:
            if request.objective == "initial":
                res = evaluate(request.problem, request.warm_start)
            else:
                res = plan(request.problem, dataclasses.replace(
                    base, objective=request.objective, measure=request.measure),
                    request.warm_start)
        except ProblemError as exc:
            raise ReplanError(f"replan rejected: {exc}") from None
        P = res.planned_P
        if res.status not in accepted:
            raise ReplanError(f"replan {res.status}: {res.message}")
        if P is None or not np.all(np.isfinite(P)) or not np.all(np.isfinite(res.controls)):
            raise ReplanError("replan has no finite covariances")
        return ReplannedPlan(np.asarray(res.states, dtype=float),
                             np.asarray(res.controls, dtype=float), np.asarray(P, dtype=float),
                             int(request.revision), int(request.step), request.plan_id)

    return replanner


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
    """

    step: int
    revision: int
    reason: str
    ok: bool
    message: str
    latency: float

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


class ReplanningLoop:
    """A :class:`ClosedLoop` that replans from the belief when its policy says so.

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
        Records every update's outcome.
    revision : int, optional
        The initial plan's revision (default 0).

    Attributes
    ----------
    events : list of ReplanEvent
    revision : int
        The current plan's revision.
    aborted : str or None
        Why the execution stopped (a failed replan with ``on_failure = "abort"``).
    """

    def __init__(self, loop: ClosedLoop, problem: PlanningProblem, plan_states: Any,
                 plan_controls: Any, plan_P: Any, settings: ReplanSettings, *,
                 plan_id: str = "", monitor: Any = None, revision: int = 0) -> None:
        if not isinstance(settings, ReplanSettings):
            raise ProblemError.for_field("settings", settings, "must be a ReplanSettings")
        policy = settings.policy
        X, P = plan_arrays(plan_states, plan_P)
        U = np.asarray(plan_controls, dtype=float)
        if U.ndim != 2 or U.shape[0] != X.shape[0] - 1 or U.shape[0] != loop.horizon:
            raise ProblemError.for_field("plan_controls", U.shape,
                                         f"need ({loop.horizon}, n_u) for the loop's horizon")
        self.loop = loop
        self.problem = problem
        self.settings = settings
        self.objective, self.measure = settings.objective, settings.measure
        self.policy, self.replanner = policy, settings.replanner
        self.make_tracker = settings.make_tracker
        self.plan_id = str(plan_id)
        self.monitor = monitor
        self.revision = int(revision)
        self.states, self.controls, self.planned_P = X, U, P
        self.start_step = int(loop.step)
        self.trigger = ReplanTrigger(policy, X, P, self.start_step)
        self.events: List[ReplanEvent] = []
        self.aborted: Optional[str] = None

    # -- the current plan ---------------------------------------------------------------
    @property
    def plan(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``(states, controls, planned_P, start_step)`` of the plan being followed."""
        return self.states, self.controls, self.planned_P, self.start_step

    @property
    def replans(self) -> int:
        """Successful replans."""
        return sum(1 for e in self.events if e.ok)

    @property
    def failed_replans(self) -> int:
        """Failed replans."""
        return sum(1 for e in self.events if not e.ok)

    @property
    def done(self) -> bool:
        """The execution finished (or aborted)."""
        return self.loop.done or self.aborted is not None

    # -- the step -------------------------------------------------------------------------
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
        self._after_update(outcome)
        return outcome

    def update_from(self, u: Sequence[float], measurement: Any) -> UpdateOutcome:
        """:meth:`update` with a measurement object (:meth:`ClosedLoop.update_from`)."""
        outcome = self.loop.update_from(u, measurement)
        self._after_update(outcome)
        return outcome

    def _after_update(self, outcome: UpdateOutcome) -> None:
        if self.monitor is not None:
            self.monitor.record(outcome)
        if self.loop.done or not self.loop.finite:
            return
        reason = self.trigger.observe(self.loop.step, outcome, self.loop.x)
        if reason is not None:
            self.replan(reason)

    def replan(self, reason: str) -> ReplanEvent:
        """Replan now from the current belief (what the trigger calls; also by hand).

        Returns
        -------
        ReplanEvent
            Also appended to :attr:`events`. On success the controller follows the new plan
            from the current step and :attr:`revision` is raised.
        """
        step = self.loop.step
        revision = self.revision + 1
        t0 = time.perf_counter()
        try:
            if self.replanner is None:
                raise ReplanError("no replanner")
            request = make_replan_request(
                self.problem, self.controls, self.start_step, self.objective, self.measure,
                step, self.loop.x, self.loop.P, revision, reason, self.plan_id)
            new = self.replanner(request)
            X, P = plan_arrays(new.states, new.planned_P)
            U = np.asarray(new.controls, dtype=float)
            remaining = self.loop.horizon - step
            if U.shape != (remaining, self.controls.shape[1]) or X.shape[0] != remaining + 1:
                raise ReplanError(f"replan has {U.shape[0]} controls for {remaining} steps")
            if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))
                    and np.all(np.isfinite(P))):
                raise ReplanError("replan is not finite")
            tracker = self.make_tracker(request.problem, X, U)
            self.loop.switch_plan(tracker, step)
        except (ReplanError, ProblemError) as exc:
            event = ReplanEvent(step, revision, reason, False, str(exc),
                                time.perf_counter() - t0)
            self.events.append(event)
            self.trigger.clear_window()
            if self.policy.on_failure == "abort":
                self.aborted = f"replan at step {step} failed: {exc}"
            return event
        self.states, self.controls, self.planned_P, self.start_step = X, U, P, step
        self.revision = revision
        self.trigger.reset(X, P, step)
        event = ReplanEvent(step, revision, reason, True, "", time.perf_counter() - t0)
        self.events.append(event)
        return event
