"""Checks of an ``execute`` goal's plan before the tracker runs it.

:func:`prepare_plan` parses a plan and builds the filter and the controller of its
execution (raising :class:`GoalError` with the reason when it cannot run);
:func:`plan_reason` checks a parsed plan on its own terms (finite values, symmetric
positive semi-definite covariances, a goal radius and a control bound above their floors,
controls within the plan's control bound); :func:`og_planner.tracker.robot_check.robot_mismatch`
compares it with the robot's ``robot_info``. Both return a reason for the
log and ``/diagnostics`` (``None``: fine); :func:`bounded` cuts a reason to
:data:`MAX_REASON_CHARS`. :func:`execution_filter` chooses the execution's filter from the
tracker's ``filter`` parameter and the plan (:func:`filter_parameter_reason` checks those
parameters, with the core's :func:`~og_planner.core.estimation.filters.check_filter`).

The goal's answers come from the core's record of the execution
(:class:`~og_planner.core.execution.record.ExecutionRecord`): :func:`execution_result` is the
``Execute`` result (built once, at the end), :func:`execution_feedback` the feedback of a
step, :func:`step_belief` the ``BeliefState`` of a step (published and in the result alike)
and :func:`execution_summary` the result's message. No rclpy import.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from builtin_interfaces.msg import Time
from og_interfaces_msgs.action import Execute
from og_interfaces_msgs.msg import BeliefState, BeliefTrajectory

from og_planner.ros.conversions import (
    belief_to_msg,
    trajectory_filter,
    trajectory_from_msg,
    trajectory_identity,
)
from og_planner.core.execution.record import ExecutionRecord, StepRecord
from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.filters import (
    FILTERS,
    MULTIMODAL_FILTERS,
    FilterSpec,
    check_filter,
)
from og_planner.core.estimation.ekf import BeliefEKF
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.planning.feedback import resolve_weight
from og_planner.core.models.errors import ProblemError, format_value
from og_planner.core.execution.replanning import ACCEPTED_STATUSES, ReplanError, ReplannedPlan
from og_planner.core.planning.riccati import rollout
from og_planner.tracker.lockstep import Abort

__all__ = ['AUTO_FILTER', 'DRIFT_WARNING', 'FILTER_CHOICES', 'GoalError', 'IEKF_RANGES',
           'MAX_IEKF_ITERATIONS', 'MAX_REASON_CHARS', 'MIN_CONTROL_BOUND', 'MIN_GOAL_RADIUS',
           'MIN_IEKF_TOLERANCE', 'PSD_TOLERANCE', 'PreparedPlan', 'bounded',
           'covariance_reason', 'execution_feedback', 'execution_filter', 'execution_result',
           'execution_summary', 'filter_parameter_reason', 'plan_reason', 'prepare_plan',
           'replanned_from_response', 'step_belief']

#: The tracker's ``filter`` value that executes a plan with the filter its trajectory names.
AUTO_FILTER = 'auto'
#: Accepted values of the tracker's ``filter`` parameter.
FILTER_CHOICES = (AUTO_FILTER,) + tuple(FILTERS)

#: Characters of a rejection reason kept in the log and /diagnostics.
MAX_REASON_CHARS = 300


#: Smallest goal radius r_g [m] an execution is judged against (5e-324 squared is 0: the
#: goal-ball distance of the verdict would divide by it).
MIN_GOAL_RADIUS = 1e-9
#: Smallest control bound r_u of a plan that is executed.
MIN_CONTROL_BOUND = 1e-9
#: Relative tolerance of the planned covariances' symmetry and semi-definiteness:
#: ``|P - P^T| <= tol s`` and ``lambda_min(P) >= -tol s``, ``s = max(1, max |P_ij|)``.
PSD_TOLERANCE = 1e-9


def plan_reason(problem, states: np.ndarray, covs: np.ndarray, controls: np.ndarray
                ) -> Optional[str]:
    """Why a parsed plan cannot be executed on its own terms (``None`` when it can).

    Non-finite means, covariances or controls; a planned covariance that is not symmetric
    positive semi-definite (:data:`PSD_TOLERANCE`); a goal radius or control bound below
    :data:`MIN_GOAL_RADIUS` / :data:`MIN_CONTROL_BOUND`; controls above the plan's control
    bound (``||u_t||_2 <= r_u``, with a relative tolerance of 1e-6 for the solver's
    feasibility tolerance).
    """
    for name, arr in (('trajectory.beliefs[].mean', states),
                      ('trajectory.beliefs[].covariance', covs),
                      ('trajectory.controls', controls)):
        bad = ~np.isfinite(arr)
        if np.any(bad):
            t = int(np.argwhere(bad)[0][0])
            return f'{name}: non-finite values at step {t}: {format_value(arr[t], 80)}'
    reason = covariance_reason(covs)
    if reason is not None:
        return reason
    for name, value, floor in (('goal_radius', problem.goal_radius, MIN_GOAL_RADIUS),
                               ('control_bound', problem.control_bound, MIN_CONTROL_BOUND)):
        if not float(value) >= floor:
            return (f'trajectory.problem.{name} = {float(value):g}: must be >= {floor:g} '
                    '(a degenerate bound)')
    bound = float(problem.control_bound)
    with np.errstate(over='ignore'):
        norms = np.linalg.norm(controls, axis=1)
    over = norms > bound * (1.0 + 1e-6) + 1e-12
    if np.any(over):
        t = int(np.argmax(over))
        return (f'trajectory.controls: ||u_{t}|| = {format_value(float(norms[t]))} exceeds the '
                f'control bound r_u = {bound:g} ({int(np.count_nonzero(over))} of '
                f'{len(norms)} controls; u_{t} = {format_value(controls[t], 80)})')
    return None


def covariance_reason(covs: np.ndarray) -> Optional[str]:
    """Why the planned covariances ``(K+1, n, n)`` are not symmetric PSD (``None``: they are).

    Within :data:`PSD_TOLERANCE` relative to ``max(1, max |P_ij|)`` of each matrix; the
    reason names the first bad step.
    """
    covs = np.asarray(covs, dtype=float)
    if covs.size == 0:
        return None
    scale = np.maximum(1.0, np.max(np.abs(covs), axis=(1, 2)))
    asym = np.max(np.abs(covs - np.swapaxes(covs, 1, 2)), axis=(1, 2))
    bad = asym > PSD_TOLERANCE * scale
    if np.any(bad):
        t = int(np.argmax(bad))
        return (f'trajectory.beliefs[{t}].covariance: not symmetric (max |P - P^T| = '
                f'{asym[t]:.3g}): {format_value(covs[t], 80)}')
    lam = np.linalg.eigvalsh(0.5 * (covs + np.swapaxes(covs, 1, 2)))[:, 0]
    bad = lam < -PSD_TOLERANCE * scale
    if np.any(bad):
        t = int(np.argmax(bad))
        return (f'trajectory.beliefs[{t}].covariance: not positive semi-definite (smallest '
                f'eigenvalue {lam[t]:.3g}): {format_value(covs[t], 80)}')
    return None


def bounded(text: str) -> str:
    """``text``, cut to :data:`MAX_REASON_CHARS` characters (``...`` marks a cut)."""
    return text if len(text) <= MAX_REASON_CHARS else text[:MAX_REASON_CHARS - 3] + '...'


#: Largest difference between a plan's means and the rollout of its controls that is not
#: warned about (the feedback tracks the given means either way).
DRIFT_WARNING = 1e-6


#: Largest ``iekf_max_iterations``: 1000 Gauss-Newton steps of a 3-state filter take about
#: 50 ms (a step of 4.6e18 would never end).
MAX_IEKF_ITERATIONS = 1000
#: Smallest ``iekf_tolerance`` [state units] (about 5 ulp of 1).
MIN_IEKF_TOLERANCE = 1e-15
#: Accepted ranges ``(low, high)`` of the iterated EKF's parameters (both ends included).
IEKF_RANGES = {'iekf_max_iterations': (1, MAX_IEKF_ITERATIONS),
               'iekf_tolerance': (MIN_IEKF_TOLERANCE, 1e6)}


def filter_parameter_reason(name: str, value: Any) -> Optional[str]:
    """Why ``value`` is refused for the tracker parameter ``name`` (``None`` when valid).

    ``filter`` must be one of :data:`FILTER_CHOICES`; ``iekf_max_iterations`` and
    ``iekf_tolerance`` are checked by :func:`og_planner.core.estimation.filters.check_filter` (an
    integer ``>= 1``; finite and ``> 0``) and, since they bound the work of every update,
    against :data:`IEKF_RANGES`: at most :data:`MAX_IEKF_ITERATIONS` iterations, a tolerance
    of at least :data:`MIN_IEKF_TOLERANCE` (below the round-off of a state of order 1, an
    iteration would never stop before its cap). The reason names the parameter.
    """
    try:
        if name == 'filter':
            if value not in FILTER_CHOICES:
                raise ProblemError.for_field('filter', value,
                                             f'unknown filter; expected one of {FILTER_CHOICES}')
        elif name == 'iekf_max_iterations':
            check_filter('iekf', max_iterations=value)
        elif name == 'iekf_tolerance':
            check_filter('iekf', tolerance=value)
    except ProblemError as exc:
        return str(exc)
    if name in IEKF_RANGES:
        low, high = IEKF_RANGES[name]
        if not low <= float(value) <= high:
            return (f'{name} = {format_value(value)}: must be in [{low:g}, {high:g}] (it '
                    'bounds the work of every measurement update)')
    return None


def execution_filter(parameter: str, plan_filter: str, iekf_max_iterations: Optional[int] = None,
                     iekf_tolerance: Optional[float] = None) -> FilterSpec:
    """Choose the filter of an execution: the ``filter`` parameter, or the plan's (``auto``).

    Parameters
    ----------
    parameter : str
        The tracker's ``filter`` (:data:`FILTER_CHOICES`).
    plan_filter : str
        ``BeliefTrajectory.filter`` of the plan (``""``: it names none, the EKF).
    iekf_max_iterations, iekf_tolerance : optional
        The iterated EKF's cap and tolerance (used by ``iekf`` only).

    Returns
    -------
    FilterSpec
        What :class:`~og_planner.core.estimation.ekf.BeliefEKF` takes as its ``filter``; the core's
        :func:`~og_planner.core.estimation.filters.check_filter` refuses a bad name or value with a
        :class:`~og_planner.core.models.errors.ProblemError` naming the field.
    """
    name = (plan_filter or 'ekf') if parameter == AUTO_FILTER else parameter
    if name != 'iekf':
        return check_filter(name)
    return check_filter(name, iekf_max_iterations, iekf_tolerance)


class GoalError(Abort):
    """A goal that cannot run; the message says why (``invalid goal: <field> ...``).

    An :class:`~og_planner.tracker.lockstep.Abort` that is not an error in /diagnostics (the
    goal is rejected, or the execution aborted with WARN).
    """

    def __init__(self, message: str) -> None:
        super().__init__(message, error=False)


@dataclass
class PreparedPlan:
    """A goal's plan, parsed and checked, with the filter and the controller to execute it."""

    plan_msg: BeliefTrajectory
    problem: Any
    ekf: BeliefEKF
    tracker: LQGTracker
    planned: np.ndarray
    from_latest: bool
    drift: float
    states: np.ndarray = None
    covariances: np.ndarray = None
    controls: np.ndarray = None


def prepare_plan(plan_msg: BeliefTrajectory, latest: Optional[BeliefTrajectory],
                 gate_probability: Optional[float], lqr_state_weight: Sequence[float],
                 lqr_control_weight: Sequence[float], filter_parameter: str = AUTO_FILTER,
                 iekf_max_iterations: Optional[int] = None,
                 iekf_tolerance: Optional[float] = None) -> PreparedPlan:
    """Parse a goal's plan and build the filter and the LQG controller that execute it.

    Parameters
    ----------
    plan_msg : BeliefTrajectory
        The goal's plan; an empty one (no beliefs, no controls) stands for ``latest``.
    latest : BeliefTrajectory or None
        The latest plan published on ``planned_trajectory`` (``None``: none yet).
    gate_probability : float or None
        Probability of the filter's Mahalanobis gate (``None``: no gate).
    lqr_state_weight, lqr_control_weight : sequence of float
        The tracker parameters of the same names (resolved for the plan's dimensions by
        :func:`og_planner.core.planning.feedback.resolve_weight`).
    filter_parameter, iekf_max_iterations, iekf_tolerance : optional
        The tracker parameters of the same names (``filter``: see :func:`execution_filter`;
        the filter is ``ekf.filter_spec`` of the result).

    Returns
    -------
    PreparedPlan
        With ``planned`` the planned traces ``tr P+_t`` (t = 0..K) and ``drift`` the largest
        difference between the plan's means and the rollout of its controls.

    Raises
    ------
    GoalError
        No plan (an empty goal and no ``latest``), the plan is malformed or has bad values
        (naming the field), or a weight does not fit the plan's dimensions.
    """
    from_latest = not plan_msg.beliefs and not plan_msg.controls
    if from_latest:
        plan_msg = latest
        if plan_msg is None:
            raise GoalError('invalid goal: the goal\'s plan is empty and no plan has been '
                            'published on "planned_trajectory" yet (call the plan service '
                            'first)')
    try:
        problem, states, covs, controls = trajectory_from_msg(plan_msg)
    except ProblemError as exc:
        raise GoalError(f'invalid goal: {exc}') from None
    reason = plan_reason(problem, states, covs, controls)
    if reason is not None:
        raise GoalError(f'invalid goal: {reason}')
    motion, obs = problem.motion(), problem.observation()
    try:
        spec = execution_filter(filter_parameter, trajectory_filter(plan_msg),
                                iekf_max_iterations, iekf_tolerance)
    except ProblemError as exc:
        raise GoalError(f'parameter {exc}') from None
    try:
        if spec.name in MULTIMODAL_FILTERS:  # a Gaussian sum / particles (one run, seed 0)
            ekf = BeliefEKF.from_batch(make_belief(motion, obs, states[0], covs[0],
                                                   problem.process_noise, gate_probability,
                                                   spec, seeds=[0]))
        else:
            ekf = BeliefEKF(motion, obs, states[0], covs[0], problem.process_noise,
                            gate_probability, filter=spec)
    except ProblemError as exc:
        raise GoalError(f'invalid goal: trajectory.beliefs[0] (the prior): {exc}') from None
    try:
        w_x = resolve_weight(lqr_state_weight, motion.n_x, 'lqr_state_weight')
        w_u = resolve_weight(lqr_control_weight, motion.n_u, 'lqr_control_weight')
    except ProblemError as exc:
        raise GoalError(f'parameter {exc} (for {motion.name}: n = {motion.n_x}, '
                        f'm = {motion.n_u})') from None
    try:
        tracker = LQGTracker(motion, states, controls, w_x, w_u, problem.control_bound)
    except ProblemError as exc:
        field_name = getattr(exc, 'field', '') or ''
        prefix = {'states': 'trajectory.beliefs',
                  'controls': 'trajectory.controls'}.get(field_name, '')
        where = f'invalid goal: {prefix} ' if prefix else 'cannot track the plan: '
        raise GoalError(f'{where}{exc}') from None
    drift = float(np.max(np.abs(rollout(motion, states[0], controls) - states)))
    return PreparedPlan(plan_msg, problem, ekf, tracker, np.trace(covs, axis1=1, axis2=2),
                        from_latest, drift, states, covs, controls)


def replanned_from_response(response: Any, request: Any) -> ReplannedPlan:
    """Return the plan of the planner's answer to a replan (``Plan`` response), checked.

    Parameters
    ----------
    response : Plan.Response
    request : og_planner.core.execution.replanning.ReplanRequest
        What was asked (its horizon, revision, step and plan id).

    Returns
    -------
    ReplannedPlan

    Raises
    ------
    ReplanError
        The planner failed (``success`` false, or a solver status the core's replanner
        does not accept either: :data:`og_planner.core.execution.replanning.ACCEPTED_STATUSES`), or
        the trajectory is malformed or does not answer the request (horizon, identity).
    """
    if response is None:
        raise ReplanError('the planner gave no response')
    if not response.success or response.solver_status not in ACCEPTED_STATUSES:
        raise ReplanError(bounded(f'the planner answered {response.solver_status or "failure"}'
                                  f': {response.message}'))
    try:
        _problem, states, covs, controls = trajectory_from_msg(response.trajectory)
    except ProblemError as exc:
        raise ReplanError(bounded(f'the planner\'s replan is malformed: {exc}')) from None
    plan_id, revision, start_step = trajectory_identity(response.trajectory)
    want = (request.plan_id or plan_id, int(request.revision), int(request.step))
    if (plan_id, revision, start_step) != want:
        raise ReplanError(f'the planner\'s replan is {plan_id!r} revision {revision} from step '
                          f'{start_step}, not {want[0]!r} revision {want[1]} from step '
                          f'{want[2]}')
    if controls.shape[0] != int(request.problem.horizon):
        raise ReplanError(f'the planner\'s replan has {controls.shape[0]} steps, not the '
                          f'{int(request.problem.horizon)} remaining')
    return ReplannedPlan(states, controls, covs, revision, start_step, plan_id)


def step_belief(step: StepRecord, frame_id: str) -> BeliefState:
    """Return the ``BeliefState`` of a recorded step, stamped with its ``time_ns``.

    With the step's components (a Gaussian sum's, heaviest first; none for one Gaussian or
    particles) and its update's ambiguity flag (``BeliefState.msg``).
    """
    stamp = None
    if step.time_ns is not None:
        sec, nanosec = divmod(int(step.time_ns), 1_000_000_000)
        stamp = Time(sec=sec, nanosec=nanosec)
    return belief_to_msg(step.estimate, step.covariance, step.step, stamp, frame_id,
                         components=step.components, ambiguous=step.ambiguous)


def execution_feedback(record: ExecutionRecord, step: StepRecord, estimate: BeliefState,
                       event: str = '', event_message: str = '') -> Execute.Feedback:
    """Return the ``Execute`` feedback after the update of ``step`` (its belief ``estimate``).

    ``event`` / ``event_message``: the step's replan attempt (``replanned`` or
    ``replan_failed`` and why; empty without one).
    """
    return Execute.Feedback(
        step=int(step.step), estimate=estimate, planned_trace=step.planned_trace,
        executed_trace=step.executed_trace, plan_id=record.plan_id,
        revision=int(record.revision), replans=int(record.replans),
        replan_failures=int(record.replan_failures), event=event,
        event_message=bounded(event_message))


def execution_summary(record: ExecutionRecord) -> str:
    """Return the message of an execution that ran all its steps (verdict aside)."""
    return (f'executed {record.last_step} steps with the {record.filter} filter; '
            f'sum_t tr P_t = {sum(record.executed_traces[1:]):.6g} '
            f'(planned {sum(record.planned_traces[1:]):.6g}); revision '
            f'{record.revision} ({record.replans} replans, {record.replan_failures} failed)')


def execution_result(record: ExecutionRecord, success: bool, message: str,
                     frame_id: str) -> Execute.Result:
    """Return the ``Execute`` result of a recorded execution (built once, at its end).

    Parameters
    ----------
    record : ExecutionRecord
        The execution as far as it ran (``steps``: the executed beliefs).
    success : bool
        Every step executed and the verdict a success.
    message : str
        The outcome, or why the execution stopped.
    frame_id : str
        The frame of the executed beliefs (the tracker's ``frame_id``).

    Returns
    -------
    Execute.Result
        ``verdict_reasons`` (bounded), ``gated_steps`` and ``rejected_measurements`` are those
        of an execution that reached its verdict (empty / 0 when it stopped before).
    """
    result = Execute.Result(
        success=bool(success), message=message,
        executed_beliefs=[step_belief(s, frame_id) for s in record.steps],
        planned_traces=record.planned_traces, executed_traces=record.executed_traces,
        filter=record.filter, execution_id=record.execution_id, plan_id=record.plan_id,
        revision=int(record.revision), replans=int(record.replans),
        replan_failures=int(record.replan_failures))
    if record.verdict is not None:
        result.verdict_reasons = [bounded(r) for r in record.verdict.reasons]
        result.gated_steps = int(record.gated_steps)
        result.rejected_measurements = int(record.rejected_measurements)
    return result
