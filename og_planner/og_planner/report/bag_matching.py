"""Matching a bag's recording into a run record: stage 2 of :mod:`~og_planner.report.bag_reader`.

From a :class:`~og_planner.report.bag_read.RecordedRun` (plain data, nothing matched):

- :func:`plan_records` pairs each plan with its run-info entry (by ``plan_id`` when
  run_info names every plan's, else by position when the counts agree, else by
  objective) into :class:`~og_planner.report.records.PlanRecord` objects: solver
  statistics, the filter its covariances assume (:func:`plan_filter`) and the filter the
  tracker executed it with (:func:`execution_filter`);
- :func:`match_executions` matches the executions and truths to their plans — by
  identity when the bag has ``execution_events``, else in order
  (:mod:`og_planner.report.bag_executions` states the rule) — and :func:`attach_first`
  checks each against its plan, the first of each plan filling the plan's ``executed_*``;
- :func:`match_run` does both and makes the :class:`~og_planner.report.records.RunRecord`
  (scenario, seeds, Monte-Carlo runs, LQR weights from run_info), without its Monte Carlo.

No I/O, no ROS: pure functions of the recording.
"""
from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.report.bag_executions import executions_by_identity, executions_by_order
from og_planner.report.bag_read import EVENTS_TOPIC, RecordedPlan, RecordedRun
from og_planner.report.records import ExecutionRecord, PlanRecord, RunRecord

__all__ = ['DEFAULT_FILTER', 'attach_first', 'execution_filter', 'match_executions',
           'match_run', 'plan_filter', 'plan_records']

#: The filter of plans and executions in bags recorded before the filter options.
DEFAULT_FILTER = 'ekf'


def _filter_name(value: Any) -> str:
    """Return a recorded filter name, lower-case (``''`` when absent or empty)."""
    return str(value or '').strip().lower()


def plan_filter(msg: Any, meta: Mapping[str, Any]) -> str:
    """Return the filter a recorded plan's covariances assume.

    The ``BeliefTrajectory`` message's ``filter`` field when present and not empty, else
    the run-info entry's ``filter``, else :data:`DEFAULT_FILTER` (bags recorded before the
    field).
    """
    return (_filter_name(getattr(msg, 'filter', '')) or _filter_name(meta.get('filter'))
            or DEFAULT_FILTER)


def execution_filter(info: Mapping[str, Any], meta: Mapping[str, Any], planned: str) -> str:
    """Return the filter the tracker executed a recorded plan with.

    From the run-info plan entry (``execution_filter``, ``executed_filter`` or
    ``tracker_filter``), else the run-info's ``tracker_filter``; ``auto`` means the plan's
    own filter ``planned``. Without any: ``planned`` (a bag with the plans' ``filter``
    field; for older bags that is :data:`DEFAULT_FILTER`).
    """
    for value in (meta.get('execution_filter'), meta.get('executed_filter'),
                  meta.get('tracker_filter'), info.get('tracker_filter')):
        name = _filter_name(value)
        if name:
            return planned if name == 'auto' else name
    return planned


def _run_info_entries(info: Mapping[str, Any], plans: Sequence[RecordedPlan]
                      ) -> Tuple[List[Mapping[str, Any]], List[str]]:
    """Return each plan's run-info entry (``{}`` when none) and a note on a count mismatch.

    By ``plan_id`` when run_info names every plan's; else by position when run_info lists
    as many plans as the bag has; else by objective (the first entry with the plan's).
    """
    info_plans = list(info.get('plans') or [])
    info_ids = {str(m.get('plan_id')): m for m in info_plans if m.get('plan_id')}
    by_id = bool(info_ids) and all(p.plan_id in info_ids for p in plans)
    notes = []
    if info_plans and len(info_plans) != len(plans) and not by_id:
        notes.append(f'run_info lists {len(info_plans)} plans but the bag has {len(plans)} '
                     'planned_trajectory messages: plan statistics matched by objective')
    entries: List[Mapping[str, Any]] = []
    for i, plan in enumerate(plans):
        if by_id:  # run_info names the plan ids: whatever the order
            entries.append(info_ids[plan.plan_id])
        elif info_plans and len(info_plans) == len(plans):
            entries.append(info_plans[i])
        elif info_plans:
            objective = str(plan.message.objective)
            entries.append(next((m for m in info_plans if m.get('objective') == objective),
                                {}))
        else:
            entries.append({})
    return entries, notes


def plan_records(run: RecordedRun) -> Tuple[List[PlanRecord], List[str]]:
    """Return the plan records of a recording (run info matched) and the notes on them.

    A plan whose problem differs from the first plan's gets a note (the report uses the
    first plan's problem for every Monte Carlo); so do labels used more than once.
    """
    entries, notes = _run_info_entries(run.info, run.plans)
    problem = run.plans[0].problem
    plans: List[PlanRecord] = []
    for i, (rec, meta) in enumerate(zip(run.plans, entries)):
        objective = str(rec.message.objective)
        value = meta.get('objective_value')
        p = PlanRecord(
            label=str(meta.get('label') or objective or f'plan{i}'), objective=objective,
            measure=str(rec.message.og_measure), status=str(meta.get('status', 'unknown')),
            iterations=meta.get('iterations'), solve_time=meta.get('solve_time'),
            states=rec.states, controls=rec.controls, covariances=rec.covariances,
            objective_value=float('nan') if value is None else float(value),
            message=str(meta.get('message', '')), filter=plan_filter(rec.message, meta))
        p.executed_filter = execution_filter(run.info, meta, p.filter)
        p.execution_seed = meta.get('execution_seed', run.info.get('execution_seed'))
        p.executed_message = str(meta.get('execution_message', ''))
        if rec.problem.to_dict() != problem.to_dict():
            p.notes.append('its problem differs from the first plan\'s; the report uses the '
                           'first plan\'s problem for the Monte Carlo of every plan')
        plans.append(p)
    labels = [p.label for p in plans]
    for lab in set(labels):
        if labels.count(lab) > 1:
            notes.append(f'{labels.count(lab)} plans labelled {lab!r}')
    return plans, notes


def _executed_in_order(run: RecordedRun, plans: Sequence[PlanRecord]) -> List[int]:
    """Return the indices of the executed plans (run_info's ``executed`` flags if it lists them)."""
    info_plans = list(run.info.get('plans') or [])
    if info_plans and len(info_plans) == len(plans):
        return [i for i, meta in enumerate(info_plans) if meta.get('executed', True)]
    return list(range(len(plans)))


def match_executions(run: RecordedRun, plans: Sequence[PlanRecord]
                     ) -> Tuple[List[ExecutionRecord], List[str]]:
    """Match the recorded executions (and truths) to ``plans``.

    The rule is :mod:`~og_planner.report.bag_executions`'s. With events: by identity
    (:func:`~og_planner.report.bag_executions.executions_by_identity`); without: by order
    (:func:`~og_planner.report.bag_executions.executions_by_order`; the feedback's
    executions get the plan's prior as step 0). Each execution gets the recording's
    source and its plan's executed filter.

    Returns
    -------
    (list of ExecutionRecord, list of str)
        The executions and the notes on the matching.
    """
    if run.events:
        executions, notes = executions_by_identity(
            run.events, run.beliefs, run.from_feedback, run.truths,
            [(rec.plan_id, rec.time, p.states, p.covariances)
             for p, rec in zip(plans, run.plans)],
            run.replans, run.plans[0].problem.start_mean.size)
    else:
        executions, notes = executions_by_order(
            run.beliefs, 1 if run.from_feedback else 0, run.truths,
            _executed_in_order(run, plans))
        if run.beliefs and any(rec.plan_id for rec in run.plans):
            notes.append(f'no {EVENTS_TOPIC} recorded: executions matched to plans in order')
        for ex in executions:
            if ex.steps and ex.steps[0] == 1:  # the feedback: prepend the plan's prior
                p = plans[ex.plan_index]
                ex.steps = [0] + ex.steps
                ex.means = np.concatenate([p.states[:1], ex.means])
                ex.covariances = np.concatenate([p.covariances[:1], ex.covariances])
    for ex in executions:
        ex.source = run.belief_source
        if ex.plan_index is not None:
            ex.filter = plans[ex.plan_index].executed_filter
    return executions, notes


def attach_first(plans: List[PlanRecord], executions: Sequence[ExecutionRecord]) -> None:
    """Check each execution against its plan; the first of each plan fills its ``executed_*``.

    The checks (steps 0..k, stopped early, a prior other than the plan's) go to the
    plan's notes for its first execution (as in bags before plan identity, where a plan
    has one) and to the execution's own notes for the others.
    """
    seen: set = set()
    for ex in executions:
        if ex.plan_index is None or ex.means is None or not len(ex.steps):
            continue
        p = plans[ex.plan_index]
        first = ex.plan_index not in seen
        seen.add(ex.plan_index)
        notes = p.notes if first else ex.notes
        steps = list(ex.steps)
        if steps != list(range(len(steps))):
            notes.append(f'execution steps {steps} are not 0..k in order')
        if len(steps) - 1 < len(p.controls):
            notes.append(f'execution stopped after {len(steps) - 1} of {len(p.controls)} '
                         'steps')
        if np.max(np.abs(ex.means[0] - p.states[0])) > 1e-12 or \
                np.max(np.abs(ex.covariances[0] - p.covariances[0])) > 1e-12:
            notes.append('the execution\'s prior differs from the plan\'s x^p_0, P+_0: '
                         'the matching of executions to plans may be off')
        if first:
            p.executed_means, p.executed_covariances = ex.means, ex.covariances
            p.executed_source = ex.source
            if ex.truth is not None:
                p.truth = ex.truth
            if not p.executed_message and ex.matched == 'identity':
                p.executed_message = f'{ex.outcome}' + (f': {ex.message}' if ex.message else '')


def match_run(run: RecordedRun, runs: Optional[int] = None) -> RunRecord:
    """Return the run record of a recording: plans and executions matched, no Monte Carlo.

    Parameters
    ----------
    run : RecordedRun
    runs : int, optional
        Monte-Carlo runs (default: run_info's, else
        :data:`~og_planner.core.evaluation.monte_carlo.DEFAULT_RUNS`).

    Returns
    -------
    RunRecord
        ``problem`` is the first plan's; ``notes`` are the recording's, then the plans',
        the events' and the matching's, in that order.
    """
    plans, plan_notes = plan_records(run)
    executions, execution_notes = match_executions(run, plans)
    attach_first(plans, executions)
    info: Dict[str, Any] = run.info
    problem = run.plans[0].problem
    mc = info.get('monte_carlo') or {}
    return RunRecord(
        scenario=str(info.get('scenario') or problem.name or ''), problem=problem,
        plans=plans,
        seeds={'execution': info.get('execution_seed'),
               'monte_carlo': int(mc.get('seed', 0))},
        monte_carlo_runs=int(runs if runs is not None else mc.get('runs', DEFAULT_RUNS)),
        lqr_state_weight=[float(v) for v in info.get('lqr_state_weight',
                                                    DEFAULT_LQR_STATE_WEIGHT)],
        lqr_control_weight=[float(v) for v in info.get('lqr_control_weight',
                                                      DEFAULT_LQR_CONTROL_WEIGHT)],
        source=f'bag {run.bag}',
        notes=[*run.notes, *plan_notes, *run.event_notes, *execution_notes],
        executions=executions)
