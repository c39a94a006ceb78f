"""Offline closed-loop executions of a plan: the Monte Carlo's runs (:func:`execute_runs`).

:func:`execute_runs` resets N true systems
(:class:`~og_planner.core.execution.simulation.RobotBatch`, run ``i`` seeded with its own seed)
and steps the tracker's loop for all of them at once,
:class:`~og_planner.core.execution.replanning.ReplanningBatch`
around :class:`~og_planner.core.execution.closed_loop.ClosedLoopBatch` (whose batch of one,
``ReplanningLoop`` around ``ClosedLoop``, is what ``tracker_node`` steps), with an
:class:`ExecutionSettings` (filter, LQR weights, gate, replanning policy and replanner,
consistency monitor, goal confidence); the
:class:`~og_planner.core.estimation.consistency.ConsistencyMonitor` gives each run's verdict.
:class:`RunBatch` holds the N runs, :class:`RunTrace` one of them. Used by
:func:`~og_planner.core.evaluation.monte_carlo.simulate_run` and
:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`. No rclpy import here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.models.checks import as_float_array, finite_array
from og_planner.core.execution.closed_loop import ClosedLoopBatch
from og_planner.core.estimation.consistency import (
    ConsistencyMonitor,
    ExecutionVerdict,
    SIGMA_BOUND,
    nees,
    within_sigma,
)
from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.ekf import check_gate_probability
from og_planner.core.estimation.filters import check_filter
from og_planner.core.estimation.plausibility import implausible_runs
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.execution.replanning import (
    ReplanEvent,
    ReplanningBatch,
    ReplanSettings,
    Replanner,
    TrackerFactory,
    core_replanner,
    tracker_factory,
)
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.execution.simulation import RobotBatch

__all__ = ['DEFAULT_CONSISTENCY', 'ExecutionSettings', 'RunBatch', 'RunTrace', 'check_plan',
           'execute_runs', 'finite_or_none', 'reason_kind']

#: Parameters of each run's ConsistencyMonitor unless ``consistency=`` says otherwise: the
#: tracker node's defaults (``nis_band`` "upper": only a NIS window sum above its band counts).
DEFAULT_CONSISTENCY: Dict[str, Any] = {'tails': 'upper'}


@dataclass
class RunTrace:
    """One closed-loop execution (what the tracker would publish, plus the truth).

    Attributes
    ----------
    seed : int
        Seed of the true system's reset.
    true_states : ndarray, shape (K + 1, n_x)
        ``x_t`` of the simulated robot.
    estimates : ndarray, shape (K + 1, n_x)
        EKF means ``x_hat_t`` (index 0: the plan's prior mean).
    covariances : ndarray, shape (K + 1, n_x, n_x)
        EKF covariances ``P_t``.
    controls : ndarray, shape (K, n_u)
        Executed controls ``u_t`` (after the LQG feedback and the clipping).
    nees : ndarray, shape (K + 1,)
        ``e_t^T P_t^{-1} e_t`` with ``e_t = x_t - x_hat_t``.
    singular_steps : list of int
        Steps ``t`` without a measurement (a bearing sensor on a landmark): predict-only.
    not_updated_steps : list of int
        Steps with a measurement the filter did not apply (gated, its predicted state on a
        landmark, ``S`` not positive definite, or the SLR's ``P^-_pp`` not factorable):
        predict-only as well.
    events : list of ReplanEvent
        The replan attempts (:class:`~og_planner.core.execution.replanning.ReplanEvent`).
    revision : int
        The revision of the plan followed at the end (0: never replanned).
    verdict : ExecutionVerdict or None
        The execution's verdict
        (:meth:`~og_planner.core.estimation.consistency.ConsistencyMonitor.verdict`
        at the goal with the run's confidence; an aborted run fails with the abort reason).
    within_sigma : bool
        The final error ``x_K - x_hat_K`` lies within 3 sigma of the final ``P_K``
        (:func:`~og_planner.core.estimation.consistency.within_sigma`).
    aborted : str or None
        Why the execution stopped early (a failed replan, policy ``on_failure="abort"``); the
        rows after the stop are NaN.
    ambiguous_steps : list of int
        Steps after which the belief was ambiguous (a second mode carried weight).
    """

    seed: int
    true_states: np.ndarray
    estimates: np.ndarray
    covariances: np.ndarray
    controls: np.ndarray
    nees: np.ndarray
    singular_steps: List[int] = field(default_factory=list)
    not_updated_steps: List[int] = field(default_factory=list)
    events: List[ReplanEvent] = field(default_factory=list)
    revision: int = 0
    verdict: Optional[ExecutionVerdict] = None
    within_sigma: bool = False
    aborted: Optional[str] = None
    ambiguous_steps: List[int] = field(default_factory=list)

    @property
    def replans(self) -> int:
        """Successful replans of the run."""
        return sum(1 for e in self.events if e.ok)

    @property
    def success(self) -> bool:
        """The run's verdict is success."""
        return bool(self.verdict is not None and self.verdict.success)

    @property
    def finite(self) -> bool:
        """True when every estimate and covariance is finite (the EKF did not diverge)."""
        return bool(np.all(np.isfinite(self.estimates)) and np.all(np.isfinite(self.covariances)))


def check_plan(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any
               ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check a plan's shapes against the problem; return finite ``(states, controls, P)``."""
    motion = problem.motion()
    U = as_float_array('controls', controls)
    if U.ndim != 2 or U.shape[0] < 1 or U.shape[1] != motion.n_u:
        raise ProblemError.for_field('controls', U.shape, f'need (K >= 1, {motion.n_u})')
    K, n = U.shape[0], motion.n_x
    return (finite_array('states', states, (K + 1, n)), finite_array('controls', U),
            finite_array('planned_P', planned_P, (K + 1, n, n)))


@dataclass(frozen=True)
class ExecutionSettings:
    """How a plan is executed in closed loop: the tracker's settings.

    Checked on construction (:class:`~og_planner.core.models.errors.ProblemError` naming the
    field) and normalized: ``filter`` becomes a :class:`FilterSpec`, ``replan`` a policy (default
    off), ``replanner`` the core's (:func:`~og_planner.core.execution.replanning.core_replanner`)
    when the policy replans and none is given, ``consistency`` the monitor's full parameters.

    Attributes
    ----------
    filter : {"ekf", "iekf", "slr", "gsf", "pf"} or FilterSpec
        The filter model (:func:`~og_planner.core.estimation.filters.check_filter`; default the
        EKF, the tracker's default); the belief is built by
        :func:`~og_planner.core.estimation.beliefs.make_belief` (``pf``: each run's particles
        drawn from a stream of the run's seed).
    lqr_state_weight, lqr_control_weight : sequence of float
        The tracker's ``lqr_state_weight`` / ``lqr_control_weight`` parameters (one value
        ``s`` for ``s I``, a diagonal, or a row-major matrix).
    gate_probability : float or None
        The tracker's Mahalanobis gate (its ``gate_probability`` with ``mahalanobis_gate``
        true): a measurement with ``NIS > chi2.ppf(gate_probability, dim z)`` is not applied
        (the step is predict-only). Default None: no gate.
    objective, measure : str or None
        The objective (and Gramian measure) the plan was made with (``initial``, ``tlqg``,
        ``og``, ``sfim``, ``lin_aware``): what a replan optimizes; required with replanning.
    replan : ReplanPolicy
        When to replan (:class:`~og_planner.core.execution.replan_policy.ReplanPolicy`; default
        off).
    replanner : Replanner or None
        Default :func:`~og_planner.core.execution.replanning.core_replanner` (``optimizer.plan``)
        when ``replan`` replans.
    consistency : dict
        Parameters of each run's
        :class:`~og_planner.core.estimation.consistency.ConsistencyMonitor` (given ones over
        :data:`DEFAULT_CONSISTENCY`).
    goal_confidence : float
        Confidence of the verdict's goal-ball check, in ``(0, 1)`` (default 0.99).
    """

    filter: Any = "ekf"
    lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT
    lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT
    gate_probability: Optional[float] = None
    objective: Optional[str] = None
    measure: Optional[str] = None
    replan: Optional[ReplanPolicy] = None
    replanner: Optional[Replanner] = None
    consistency: Optional[Mapping[str, Any]] = None
    goal_confidence: float = 0.99

    def __post_init__(self) -> None:
        """Check every field (naming it) and fill in the defaults."""
        spec = check_filter(self.filter)
        gate = check_gate_probability(self.gate_probability)
        policy = ReplanPolicy() if self.replan is None else self.replan
        if not isinstance(policy, ReplanPolicy):
            raise ProblemError.for_field('replan', policy, 'must be a ReplanPolicy')
        policy.validate()
        if policy.mode != 'none' and not self.objective:
            raise ProblemError.for_field('objective', self.objective,
                                         'replanning needs the objective the plan was made with')
        replanner = self.replanner
        if policy.mode != 'none' and replanner is None:
            replanner = core_replanner()
        monitor = {**DEFAULT_CONSISTENCY, **dict(self.consistency or {})}
        ConsistencyMonitor(**monitor)  # validates the parameters, naming them
        confidence = self.goal_confidence
        if isinstance(confidence, bool) or not 0.0 < float(confidence) < 1.0:
            raise ProblemError.for_field('goal_confidence', confidence, 'must be in (0, 1)')
        for name, value in (('filter', spec), ('gate_probability', gate), ('replan', policy),
                            ('replanner', replanner), ('consistency', monitor),
                            ('goal_confidence', float(confidence))):
            object.__setattr__(self, name, value)

    @property
    def make_tracker(self) -> TrackerFactory:
        """The LQG tracker factory with these LQR weights (:func:`tracker_factory`)."""
        return tracker_factory(self.lqr_state_weight, self.lqr_control_weight)

    def replanning(self) -> ReplanSettings:
        """Return what the run's :class:`ReplanningLoop` replans with."""
        return ReplanSettings(self.objective or '', self.measure, self.replan, self.replanner,
                              self.make_tracker)


@dataclass
class RunBatch:
    """N closed-loop executions of one plan (what :func:`execute_runs` returns).

    Per-run arrays have a leading run axis; rows after a run's stop (an abort) are NaN.

    Attributes
    ----------
    seeds : ndarray of int, shape (N,)
    true_states, estimates : ndarray, shape (N, K + 1, n_x)
    covariances : ndarray, shape (N, K + 1, n_x, n_x)
    controls : ndarray, shape (N, K, n_u)
    nees : ndarray, shape (N, K + 1)
    singular : ndarray of bool, shape (N, K + 1)
        Steps without a measurement (a bearing sensor on a landmark).
    not_updated : ndarray of bool, shape (N, K + 1)
        Steps with a measurement the filter did not apply (gated or unusable).
    events : list of list of ReplanEvent
    revision : ndarray of int, shape (N,)
    verdicts : list of ExecutionVerdict
    within_sigma : ndarray of bool, shape (N,)
    aborted : list of (str or None)
    ambiguous : ndarray of bool, shape (N, K + 1)
        Steps after which the belief was ambiguous (a second mode carried weight: the
        Gaussian-sum filter; all False for one Gaussian).
    """

    seeds: np.ndarray
    true_states: np.ndarray
    estimates: np.ndarray
    covariances: np.ndarray
    controls: np.ndarray
    nees: np.ndarray
    singular: np.ndarray
    not_updated: np.ndarray
    events: List[List[ReplanEvent]]
    revision: np.ndarray
    verdicts: List[ExecutionVerdict]
    within_sigma: np.ndarray
    aborted: List[Optional[str]]
    ambiguous: Optional[np.ndarray] = None

    @property
    def finite(self) -> np.ndarray:
        """Per run: every estimate and covariance finite (the filter did not diverge)."""
        return (np.all(np.isfinite(self.estimates), axis=(1, 2))
                & np.all(np.isfinite(self.covariances), axis=(1, 2, 3)))

    def trace(self, i: int) -> RunTrace:
        """Run ``i`` as a :class:`RunTrace`."""
        return RunTrace(int(self.seeds[i]), self.true_states[i], self.estimates[i],
                        self.covariances[i], self.controls[i], self.nees[i],
                        [int(t) for t in np.flatnonzero(self.singular[i])],
                        [int(t) for t in np.flatnonzero(self.not_updated[i])],
                        events=list(self.events[i]), revision=int(self.revision[i]),
                        verdict=self.verdicts[i], within_sigma=bool(self.within_sigma[i]),
                        aborted=self.aborted[i],
                        ambiguous_steps=([] if self.ambiguous is None else
                                         [int(t) for t in np.flatnonzero(self.ambiguous[i])]))


def execute_runs(problem: PlanningProblem, ex: ExecutionSettings, X: np.ndarray, U: np.ndarray,
                 P: np.ndarray, seeds: Sequence[int], simulate_noise: bool = True,
                 workers: int = 1) -> RunBatch:
    """N executions at once: robots reset with ``seeds``, then the tracker's (replanning) loop.

    The true systems are a :class:`~og_planner.core.execution.simulation.RobotBatch` (run
    ``i`` draws what ``reset_robot(seed=seeds[i])`` draws), the filters the belief of
    :func:`~og_planner.core.estimation.beliefs.make_belief` at the plan's prior (a
    :class:`~og_planner.core.estimation.ekf.BeliefBatch` for the EKF), the loop a
    :class:`~og_planner.core.execution.replanning.ReplanningBatch` around a
    :class:`~og_planner.core.execution.closed_loop.ClosedLoopBatch` with one
    :class:`~og_planner.core.estimation.consistency.ConsistencyMonitor` of N runs. A run
    whose replan fails with ``on_failure="abort"`` stops after that step.

    Parameters
    ----------
    problem : PlanningProblem
    ex : ExecutionSettings
    X, U, P : ndarray
        The checked plan (:func:`check_plan`).
    seeds : sequence of int
    simulate_noise : bool, optional
    workers : int, optional
        Processes that solve the replans of a step (default 1).

    Returns
    -------
    RunBatch
    """
    K = U.shape[0]
    seeds = np.asarray(seeds, dtype=int).reshape(-1)
    N = seeds.size
    robots = RobotBatch(problem, seeds.tolist(), K, simulate_noise)
    n, n_u = robots.motion.n_x, robots.motion.n_u
    true_states = np.full((N, K + 1, n), np.nan)
    estimates = np.full((N, K + 1, n), np.nan)
    covariances = np.full((N, K + 1, n, n), np.nan)
    executed = np.full((N, K, n_u), np.nan)
    singular = np.zeros((N, K + 1), dtype=bool)
    not_updated = np.zeros((N, K + 1), dtype=bool)

    replanning = ex.replanning()
    belief = make_belief(robots.motion, robots.observation, X[0], P[0], problem.process_noise,
                         ex.gate_probability, ex.filter, runs=N, seeds=seeds)
    ambiguous = np.zeros((N, K + 1), dtype=bool)
    loop = ClosedLoopBatch(belief, replanning.make_tracker(problem, X, U))
    monitor = ConsistencyMonitor(**ex.consistency, runs=N)
    rl = ReplanningBatch(loop, problem, X, U, P, replanning, monitor=monitor, workers=workers)
    true_states[:, 0] = robots.state
    estimates[:, 0], covariances[:, 0] = belief.x, belief.P
    last = np.zeros(N, dtype=int)
    goal_cov = belief.P.copy()
    try:
        for t in range(K):
            active = rl.active
            if not active.any():
                break
            u = rl.control(t)
            x_next, values, variances, measured = robots.step(u)
            # The tracker refuses a physically impossible value before its filter; in lockstep
            # the robot's one measurement of the step is then never valid: the goal aborts.
            bad = active & measured & implausible_runs(robots.observation.kind, values,
                                                       sigmas=np.sqrt(variances),
                                                       kinds=robots.observation.row_kinds)
            if bad.any():
                rl.abort(np.flatnonzero(bad), f'no valid measurement of step {t + 1}: '
                         'a physically impossible value (the tracker aborts the goal)')
                active &= ~bad
            outcome = rl.update(u, values, None, measured)
            a = np.flatnonzero(active)
            singular[a, t + 1] = ~measured[a]
            not_updated[a, t + 1] = measured[a] & ~outcome.applied[a]
            if outcome.ambiguous is not None:
                ambiguous[a, t + 1] = outcome.ambiguous[a]
            executed[a, t] = u[a]
            true_states[a, t + 1] = x_next[a]
            estimates[a, t + 1], covariances[a, t + 1] = belief.x[a], belief.P[a]
            goal_cov[a] = belief.P_prior[a]
            last[a] = t + 1
    finally:
        rl.close()
    values = np.full((N, K + 1), np.nan)
    for t in range(K + 1):
        ran = last >= t
        values[ran, t] = nees(true_states[ran, t], estimates[ran, t], covariances[ran, t])
        if t > 0:
            monitor.record_nees(values[:, t], ran)
    r = np.arange(N)
    verdicts = monitor.verdicts(estimates[r, last], covariances[r, last], problem.goal,
                                problem.goal_radius, steps=last, confidence=ex.goal_confidence,
                                goal_covariance=goal_cov)
    for i, why in enumerate(rl.aborted):
        if why is not None:
            verdicts[i].success = False
            verdicts[i].reasons.insert(0, f'aborted: {why}')
    ok = np.array([why is None for why in rl.aborted], dtype=bool)
    within = np.zeros(N, dtype=bool)
    within[ok] = within_sigma(true_states[ok, K], estimates[ok, K], covariances[ok, K],
                              SIGMA_BOUND)
    return RunBatch(seeds, true_states, estimates, covariances, executed, values, singular,
                    not_updated, rl.events, rl.revision.copy(), verdicts, within,
                    list(rl.aborted), ambiguous)


def finite_or_none(v: float) -> Optional[float]:
    """``float(v)``, or None when not finite (JSON)."""
    return float(v) if np.isfinite(v) else None


#: Kinds of verdict reasons (the start of :meth:`ConsistencyMonitor.verdict`'s reasons).
REASON_KINDS = (('aborted', 'aborted'), ('NIS', 'NIS inconsistent'), ('%', 'gated'),
                 ('the estimate', 'not finite'), ('final estimate', 'goal ball'))


def reason_kind(reason: str) -> str:
    """Kind of a verdict reason (:data:`REASON_KINDS`; ``other`` when none fits)."""
    for start, kind in REASON_KINDS:
        if reason.startswith(start) or (start == '%' and 'gated' in reason):
            return kind
    return 'other'
