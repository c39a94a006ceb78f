"""The tracker's replanning: its closed loop, replans through the planner's ``plan`` service.

:mod:`og_planner.tracker.node` executes a plan through one
:class:`~og_planner.core.execution.replanning.ReplanningLoop` (the core's, as the Monte Carlo does);
this module builds it from an execution's parameters (:func:`execution_loop`), turns the
core's replan requests into ``Plan`` service calls (:func:`service_replanner`) and words
each attempt for the log and the ``ExecutionEvent`` (:func:`replan_message`). The policy
parameters (``replan_mode``, ``replan_period``, ...) are :mod:`og_planner.tracker.parameters`; their
meaning: docs/ARCHITECTURE.md, section "The tracker: measurement choice, replanning,
verdict".
"""
from __future__ import annotations

import time
from typing import Any, Callable, Dict, Tuple

import numpy as np

from og_interfaces_msgs.srv import Plan

from og_planner.ros.conversions import belief_from_msg, problem_to_msg
from og_planner.ros.field_values import flat
from og_planner.core.execution.closed_loop import ClosedLoop
from og_planner.core.estimation.consistency import ConsistencyMonitor
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.replanning import (
    ReplanError,
    ReplanEvent,
    ReplannedPlan,
    ReplanSettings,
    ReplanningLoop,
    tracker_factory,
)
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.tracker.lockstep import Abort, LockstepLink
from og_planner.tracker.goals import PreparedPlan, replanned_from_response
from og_planner.tracker.parameters import replan_policy

__all__ = ['execution_loop', 'execution_policy', 'replan_message', 'service_replanner']


def execution_policy(cfg: Dict[str, Any]) -> ReplanPolicy:
    """Return the execution's replanning policy (:class:`~.lockstep.Abort` if invalid)."""
    try:
        return replan_policy(cfg)
    except ProblemError as exc:  # the parameters are checked one by one when set
        raise Abort(f'invalid replanning parameters: {exc}', error=False) from None


def execution_loop(prepared: PreparedPlan, cfg: Dict[str, Any], policy: ReplanPolicy,
                   replanner: Any, plan_id: str, revision: int
                   ) -> Tuple[ReplanningLoop, ConsistencyMonitor]:
    """Build the execution's replanning closed loop and its consistency monitor.

    The loop starts on the prepared plan (its EKF and LQG tracker); a replan optimizes the
    plan's objective and measure (``tlqg`` when it names none) through ``replanner``.
    """
    monitor = ConsistencyMonitor(window=cfg['consistency_window'],
                                 probability=cfg['consistency_probability'],
                                 max_gated_fraction=cfg['max_gated_fraction'],
                                 max_inconsistent_fraction=cfg['max_inconsistent_fraction'],
                                 tails=cfg['nis_band'])
    plan_msg = prepared.plan_msg
    states = np.array([belief_from_msg(b)[0] for b in plan_msg.beliefs])
    covs = np.array([belief_from_msg(b)[1] for b in plan_msg.beliefs])
    settings = ReplanSettings(
        plan_msg.objective or 'tlqg', plan_msg.og_measure or None, policy, replanner,
        tracker_factory(cfg['lqr_state_weight'], cfg['lqr_control_weight']))
    loop = ReplanningLoop(
        ClosedLoop(prepared.ekf, prepared.tracker), prepared.problem, states,
        prepared.tracker.controls, covs, settings,
        plan_id=plan_id, monitor=monitor, revision=int(revision))
    return loop, monitor


def replan_message(ev: ReplanEvent, revision: int, aborting: bool) -> Tuple[str, str]:
    """Return ``(event, message)`` of one replan attempt.

    ``event`` is the ``ExecutionEvent`` name (``replanned`` or ``replan_failed``); a failed
    attempt's message says whether the execution stops (``aborting``) or continues on
    ``revision``, the plan followed; a rejected one (predicted no better than continuing,
    ``ReplanEvent.rejected``) says so and continues.
    """
    if ev.ok:
        return 'replanned', (f'replanned at step {ev.step} ({ev.reason}): revision '
                             f'{ev.revision} in {1e3 * ev.latency:.1f} ms')
    if ev.rejected:  # predicted no better than the plan followed: never aborts
        return 'replan_failed', (f'replan at step {ev.step} ({ev.reason}) not followed: '
                                 f'{ev.message}; continuing on revision {revision}')
    on_failure = 'aborting' if aborting else f'continuing on revision {revision}'
    return 'replan_failed', (f'replan at step {ev.step} ({ev.reason}) failed: {ev.message}; '
                             f'{on_failure}')


def service_replanner(plan_client: Any, link: LockstepLink, cfg: Dict[str, Any],
                      interrupted: Callable[[], None]) -> Callable[[Any], ReplannedPlan]:
    """Return an execution's :data:`~.replanning.Replanner`: ``plan`` calls.

    Each request is the core's :class:`~og_planner.core.execution.replanning.ReplanRequest` as a
    ``Plan`` request (the belief as the start, the remaining horizon, the warm start as
    the initial guess, the plan's objective and measure, its id, the new revision and
    the start step). The wait for the answer is bounded by ``replan_timeout`` (service
    discovery included); ``interrupted`` (cancel, shutdown) ends it by raising. Raises
    :class:`~og_planner.core.execution.replanning.ReplanError` when the planner is not there,
    does not answer in time, or answers with a failure or a plan that does not fit.
    """
    timeout = float(cfg['replan_timeout'])

    def replan(request: Any) -> ReplannedPlan:
        deadline = time.monotonic() + timeout
        if not plan_client.wait_for_service(timeout_sec=timeout):
            raise ReplanError(f'the planner\'s "plan" service is not available (waited '
                              f'replan_timeout = {timeout:g} s)')
        msg = Plan.Request(
            problem=problem_to_msg(request.problem), objective=request.objective,
            og_measure=request.measure or '', initial_guess=flat(request.warm_start),
            max_iterations=int(cfg['replan_max_iterations']),
            time_limit=float(cfg['replan_time_limit']), plan_id=request.plan_id,
            revision=int(request.revision), start_step=int(request.step))
        response = link.call(
            lambda: plan_client.call_async(msg),
            plan_client.remove_pending_request, max(0.0, deadline - time.monotonic()),
            interrupted,
            f'the planner did not answer the replan within replan_timeout = {timeout:g} s',
            error=ReplanError)
        return replanned_from_response(response, request)
    return replan
