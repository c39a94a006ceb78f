"""Reading a recorded bag into a :class:`~og_planner.report.records.RunRecord`.

:func:`record_from_bag` reads the plans (``planned_trajectory``, one sample per plan even
when a latched plan was delivered twice; revision 0 of each plan id is a plan, revisions
>= 1 its replans), the run-info record (:mod:`og_planner.report.run_info`), the
executions (``executed_belief``, else the ``execute`` action feedback), the tracker's
``execution_events`` and the truth (``ground_truth_state``), matches executions and truths
to their plans — by identity when the bag has events, else in order
(:mod:`og_planner.report.bag_executions` states the rule) — and re-runs the Monte Carlo
with the recorded seeds
(every plan with the EKF, the IEKF and the filter its promise assumes). The filter a plan's
covariances assume is its ``BeliefTrajectory.filter`` (:func:`plan_filter`; bags before
that field: ``ekf``), the filter of the recorded execution the tracker's
(:func:`execution_filter`).
An unfinished bag is repaired first (:mod:`og_planner.bag.recovery`). Reading a bag needs
the sourced workspace (message definitions, :mod:`og_planner.ros.conversions`).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence

import numpy as np

from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
from og_planner.report.bag_executions import (
    Stamped,
    executions_by_identity,
    executions_by_order,
    message_time,
    parse_events,
)
from og_planner.report.records import (
    ExecutionRecord,
    PlanRecord,
    ReportError,
    RunRecord,
    run_monte_carlo,
)
from og_planner.report.run_info import RUN_INFO_TOPIC, parse_run_info

__all__ = ['EVENTS_TOPIC', 'execution_filter', 'plan_filter', 'record_from_bag']

#: The tracker's execution events (``og_interfaces_msgs/ExecutionEvent``).
EVENTS_TOPIC = 'execution_events'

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

def _topic(topics: Iterable[str], name: str) -> Optional[str]:
    """Return the recorded topic for a relative name (``/name`` first, else ``/<ns>/name``)."""
    topics = sorted(topics)
    if '/' + name in topics:
        return '/' + name
    matches = [t for t in topics if t.endswith('/' + name)]
    return matches[0] if matches else None


def _stamped(msg: Any, bag_time: int, goal_id: str = '') -> Stamped:
    """Return a recorded ``BeliefState`` with its time (:func:`message_time`) and step."""
    from og_planner.ros.conversions import belief_from_msg

    mean, cov = belief_from_msg(msg)
    return Stamped(message_time(msg.header, bag_time), int(msg.step), mean, cov, goal_id)


def _goal_id(feedback: Any) -> str:
    """Return the goal id of an action feedback message as 32 lowercase hex digits."""
    return bytes(int(v) for v in feedback.goal_id.uuid).hex()


def _attach(plans: List[PlanRecord], executions: List[ExecutionRecord]) -> None:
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


def _unique_samples(messages: Sequence[Any]) -> List[Any]:
    """Drop the repeated deliveries of one sample (same header stamp) from the messages.

    A transient-local subscription that loses and regains its match (e.g. a liveliness
    lapse on a loaded machine) receives the publisher's history again; a re-delivered
    sample carries the stamp and the content of the original (a new plan has a new stamp;
    bags written by tools that leave stamps at zero still differ in content). A replan is
    told apart by its identity too: ``(plan_id, revision, start_step)``.
    """
    from og_planner.ros.conversions import trajectory_identity

    seen = set()
    unique = []
    for bm in messages:
        stamp = bm.message.header.stamp
        key = (int(stamp.sec), int(stamp.nanosec), str(bm.message.header.frame_id),
               str(bm.message.objective), np.asarray(bm.message.controls, float).tobytes(),
               *trajectory_identity(bm.message))
        if key in seen:
            continue
        seen.add(key)
        unique.append(bm)
    return unique


def record_from_bag(path: os.PathLike, runs: Optional[int] = None,
                    progress: bool = False) -> RunRecord:
    """Rebuild a run record from a recorded bag and re-run its Monte Carlo.

    Reads (topics relative, any namespace): ``planned_trajectory`` (the plans, in order;
    revisions >= 1 are replans), ``run_info`` (:func:`make_run_info`: scenario, seeds,
    Monte-Carlo runs, LQR weights, solver statistics), ``executed_belief`` (the executed
    beliefs; the ``execute`` action feedback when it is absent), ``execution_events`` and
    ``ground_truth_state`` (the truth, split at step 0, resets without steps dropped).
    With events every execution is reported (:attr:`RunRecord.executions`), matched to
    its plan by id (:func:`~og_planner.report.bag_executions.executions_by_identity`);
    without, executions and truths are matched to the executed plans in order. The first
    execution of each plan is also the plan's ``executed_*``.

    Parameters
    ----------
    path : path-like
        The bag directory.
    runs : int, optional
        Monte-Carlo runs (default: run_info's, else 200).
    progress : bool, optional

    Returns
    -------
    RunRecord

    Raises
    ------
    og_planner.bag.errors.BagError
        Missing, empty, corrupt or foreign bag, or an unfinished one with nothing to
        recover (an unfinished MCAP recording with complete chunks is repaired in place
        by :func:`og_planner.bag.recovery.recovery_note` — the original moved to
        ``<bag>.unfinished`` — and the report notes it).
    ReportError
        A readable bag without plans, or with a bad run_info / plan message.
    """
    from og_planner.bag.reader import messages_by_topic
    from og_planner.bag.recovery import recovery_note
    from og_planner.ros.conversions import trajectory_from_msg, trajectory_identity

    bag = Path(path)
    recovered = recovery_note(bag)  # an unfinished (killed) recording is repaired first
    by_topic = messages_by_topic(bag)
    total = sum(len(v) for v in by_topic.values())
    if total == 0:
        raise ReportError(f'empty bag {bag}: no messages recorded '
                          f'(topics: {", ".join(sorted(by_topic)) or "none"})')
    plan_topic = _topic(by_topic, 'planned_trajectory')
    if plan_topic is None or not by_topic[plan_topic]:
        raise ReportError(f'no planned_trajectory messages in {bag}: not a recording of an '
                          f'og-demo run (topics: {", ".join(sorted(by_topic))})')
    notes: List[str] = [recovered] if recovered else []
    info_topic = _topic(by_topic, RUN_INFO_TOPIC)
    info: Dict[str, Any] = {}
    if info_topic is not None and by_topic[info_topic]:
        info = parse_run_info(str(by_topic[info_topic][-1].message.data))
    else:
        notes.append('no run_info record in the bag: scenario from the problem, seeds, '
                     'Monte-Carlo runs and LQR weights are defaults, solver statistics '
                     'unknown')

    # A latched plan can be delivered twice (a transient-local subscription that re-matches
    # under load gets the history again): the same sample has the same header stamp.
    # Revision 0 of a plan is a plan of the report; revisions >= 1 are replans of it.
    originals, replans = [], []
    parsed = []
    for i, bm in enumerate(_unique_samples(by_topic[plan_topic])):
        try:
            trajectory = trajectory_from_msg(bm.message)
        except ProblemError as exc:
            raise ReportError(f'planned_trajectory message {i} in {bag} is malformed: '
                              f'{exc}') from None
        plan_id, revision, start_step = trajectory_identity(bm.message)
        if revision >= 1:
            replans.append((plan_id, revision, start_step,
                            message_time(bm.message.header, bm.timestamp), trajectory[2]))
        else:
            originals.append(bm)
            parsed.append(trajectory)
    if not parsed:
        raise ReportError(f'no plan of revision 0 in {bag}: {len(replans)} replans only')
    problem = parsed[0][0]
    info_plans = list(info.get('plans') or [])
    ids = [trajectory_identity(bm.message)[0] for bm in originals]
    info_ids = {str(m.get('plan_id')): m for m in info_plans if m.get('plan_id')}
    by_id = bool(info_ids) and all(pid in info_ids for pid in ids)
    if info_plans and len(info_plans) != len(parsed) and not by_id:
        notes.append(f'run_info lists {len(info_plans)} plans but the bag has {len(parsed)} '
                     'planned_trajectory messages: plan statistics matched by objective')
    plans: List[PlanRecord] = []
    for i, ((prob, states, covs, controls), bm) in enumerate(zip(parsed, originals)):
        objective = str(bm.message.objective)
        meta: Mapping[str, Any] = {}
        if by_id:  # run_info names the plan ids: whatever the order
            meta = info_ids[ids[i]]
        elif info_plans and len(info_plans) == len(parsed):
            meta = info_plans[i]
        elif info_plans:
            meta = next((p for p in info_plans if p.get('objective') == objective), {})
        label = str(meta.get('label') or objective or f'plan{i}')
        value = meta.get('objective_value')
        p = PlanRecord(
            label=label, objective=objective, measure=str(bm.message.og_measure),
            status=str(meta.get('status', 'unknown')), iterations=meta.get('iterations'),
            solve_time=meta.get('solve_time'), states=states, controls=controls,
            covariances=covs, objective_value=float('nan') if value is None else float(value),
            message=str(meta.get('message', '')), filter=plan_filter(bm.message, meta))
        p.executed_filter = execution_filter(info, meta, p.filter)
        p.execution_seed = meta.get('execution_seed', info.get('execution_seed'))
        p.executed_message = str(meta.get('execution_message', ''))
        if prob.to_dict() != problem.to_dict():
            p.notes.append('its problem differs from the first plan\'s; the report uses the '
                           'first plan\'s problem for the Monte Carlo of every plan')
        plans.append(p)
    labels = [p.label for p in plans]
    for lab in set(labels):
        if labels.count(lab) > 1:
            notes.append(f'{labels.count(lab)} plans labelled {lab!r}')

    # Executions: by identity (execution_events), else by order (bags before plan identity).
    belief_topic = _topic(by_topic, 'executed_belief')
    feedback_topic = _topic(by_topic, 'execute/_action/feedback')
    from_feedback = not (belief_topic and by_topic[belief_topic]) and bool(
        feedback_topic and by_topic[feedback_topic])
    beliefs: List[Stamped] = []
    source = ''
    if belief_topic and by_topic[belief_topic]:
        beliefs = [_stamped(m.message, m.timestamp) for m in by_topic[belief_topic]]
        source = f'ROS execution ({belief_topic})'
    elif from_feedback:
        beliefs = [_stamped(m.message.feedback.estimate, m.timestamp, _goal_id(m.message))
                   for m in by_topic[feedback_topic]]
        source = f'ROS execution ({feedback_topic}; prior from the plan)'
    truth_topic = _topic(by_topic, 'ground_truth_state')
    truths = [_stamped(m.message, m.timestamp) for m in by_topic[truth_topic]] \
        if truth_topic else []
    event_topic = _topic(by_topic, EVENTS_TOPIC)
    events, event_notes = parse_events(by_topic[event_topic] if event_topic else [])
    notes += event_notes
    if events:
        executions, more = executions_by_identity(
            events, beliefs, from_feedback, truths,
            [(trajectory_identity(bm.message)[0], message_time(bm.message.header, bm.timestamp),
              p.states, p.covariances) for p, bm in zip(plans, originals)],
            replans, problem.start_mean.size)
    else:
        if info_plans and len(info_plans) == len(plans):
            executed = [i for i, meta in enumerate(info_plans) if meta.get('executed', True)]
        else:
            executed = list(range(len(plans)))
        executions, more = executions_by_order(beliefs, 1 if from_feedback else 0, truths,
                                               executed)
        if beliefs and any(trajectory_identity(bm.message)[0] for bm in originals):
            more.append(f'no {EVENTS_TOPIC} recorded: executions matched to plans in order')
        for ex in executions:
            if ex.steps and ex.steps[0] == 1:  # the feedback: prepend the plan's prior
                p = plans[ex.plan_index]
                ex.steps = [0] + ex.steps
                ex.means = np.concatenate([p.states[:1], ex.means])
                ex.covariances = np.concatenate([p.covariances[:1], ex.covariances])
    notes += more
    for ex in executions:
        ex.source = source
        if ex.plan_index is not None:
            ex.filter = plans[ex.plan_index].executed_filter
    _attach(plans, executions)

    mc = info.get('monte_carlo') or {}
    scenario = str(info.get('scenario') or problem.name or '')
    record = RunRecord(
        scenario=scenario, problem=problem, plans=plans,
        seeds={'execution': info.get('execution_seed'),
               'monte_carlo': int(mc.get('seed', 0))},
        monte_carlo_runs=int(runs if runs is not None else mc.get('runs', DEFAULT_RUNS)),
        lqr_state_weight=[float(v) for v in info.get('lqr_state_weight',
                                                    DEFAULT_LQR_STATE_WEIGHT)],
        lqr_control_weight=[float(v) for v in info.get('lqr_control_weight',
                                                      DEFAULT_LQR_CONTROL_WEIGHT)],
        source=f'bag {bag}', notes=notes, executions=executions)
    run_monte_carlo(record, progress)
    return record
