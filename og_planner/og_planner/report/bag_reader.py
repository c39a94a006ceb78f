"""Reading a recorded bag into a :class:`~og_planner.report.records.RunRecord`.

:func:`record_from_bag` reads the plans (``planned_trajectory``, one sample per plan even
when a latched plan was delivered twice), the run-info record
(:mod:`og_planner.report.run_info`), the executions (``executed_belief``, else the
``execute`` action feedback) and the truth (``ground_truth_state``), matches executions and
truths to the executed plans in order, and re-runs the Monte Carlo with the recorded seeds
(every plan with the EKF, the IEKF and the filter its promise assumes). The filter a plan's
covariances assume is its ``BeliefTrajectory.filter`` (:func:`plan_filter`; bags before
that field: ``ekf``), the filter of the recorded execution the tracker's
(:func:`execution_filter`).
An unfinished bag is repaired first (:mod:`og_planner.bag.recovery`). Reading a bag needs
the sourced workspace (message definitions, :mod:`og_planner.conversions`).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.errors import ProblemError
from og_planner.core.lqg import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.monte_carlo import DEFAULT_RUNS
from og_planner.report.records import PlanRecord, ReportError, RunRecord, run_monte_carlo
from og_planner.report.run_info import RUN_INFO_TOPIC, parse_run_info

__all__ = ['execution_filter', 'plan_filter', 'record_from_bag']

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


def _episodes(beliefs: Sequence[Tuple[int, np.ndarray, np.ndarray]], start_step: int
              ) -> List[List[Tuple[int, np.ndarray, np.ndarray]]]:
    """Split a stream of (step, mean, cov) into executions at each ``step == start_step``."""
    out: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    for item in beliefs:
        if item[0] == start_step or not out:
            out.append([])
        out[-1].append(item)
    return out


def _belief(msg: Any) -> Tuple[int, np.ndarray, np.ndarray]:
    from og_planner.conversions import belief_from_msg

    mean, cov = belief_from_msg(msg)
    return int(msg.step), mean, cov


def _unique_samples(messages: Sequence[Any]) -> List[Any]:
    """Drop the repeated deliveries of one sample (same header stamp) from the messages.

    A transient-local subscription that loses and regains its match (e.g. a liveliness
    lapse on a loaded machine) receives the publisher's history again; a re-delivered
    sample carries the stamp and the content of the original (a new plan has a new stamp;
    bags written by tools that leave stamps at zero still differ in content).
    """
    seen = set()
    unique = []
    for bm in messages:
        stamp = bm.message.header.stamp
        key = (int(stamp.sec), int(stamp.nanosec), str(bm.message.header.frame_id),
               str(bm.message.objective), np.asarray(bm.message.controls, float).tobytes())
        if key in seen:
            continue
        seen.add(key)
        unique.append(bm)
    return unique


def record_from_bag(path: os.PathLike, runs: Optional[int] = None,
                    progress: bool = False) -> RunRecord:
    """Rebuild a run record from a recorded bag and re-run its Monte Carlo.

    Reads (topics relative, any namespace): ``planned_trajectory`` (the plans, in order),
    ``run_info`` (:func:`make_run_info`: scenario, seeds, Monte-Carlo runs, LQR weights,
    solver statistics), ``executed_belief`` (the executions, split at step 0; the
    ``execute`` action feedback when it is absent) and ``ground_truth_state`` (the truth,
    split at step 0, resets without steps dropped). Executions and truths are matched to
    the executed plans in order.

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
    og_planner.bag.BagError
        Missing, empty, corrupt or foreign bag, or an unfinished one with nothing to
        recover (an unfinished MCAP recording with complete chunks is repaired in place
        by :func:`og_planner.bag.recovery.recovery_note` — the original moved to
        ``<bag>.unfinished`` — and the report notes it).
    ReportError
        A readable bag without plans, or with a bad run_info / plan message.
    """
    from og_planner.bag import messages_by_topic
    from og_planner.bag.recovery import recovery_note
    from og_planner.conversions import trajectory_from_msg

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
    by_topic[plan_topic] = _unique_samples(by_topic[plan_topic])
    parsed = []
    for i, msg in enumerate(by_topic[plan_topic]):
        try:
            parsed.append(trajectory_from_msg(msg.message))
        except ProblemError as exc:
            raise ReportError(f'planned_trajectory message {i} in {bag} is malformed: '
                              f'{exc}') from None
    problem = parsed[0][0]
    info_plans = list(info.get('plans') or [])
    if info_plans and len(info_plans) != len(parsed):
        notes.append(f'run_info lists {len(info_plans)} plans but the bag has {len(parsed)} '
                     'planned_trajectory messages: plan statistics matched by objective')
    plans: List[PlanRecord] = []
    for i, ((prob, states, covs, controls), bm) in enumerate(zip(parsed, by_topic[plan_topic])):
        objective = str(bm.message.objective)
        meta: Mapping[str, Any] = {}
        if info_plans and len(info_plans) == len(parsed):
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

    # Executions (executed_belief, else the action feedback with the plan's prior).
    executions: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    source = ''
    belief_topic = _topic(by_topic, 'executed_belief')
    feedback_topic = _topic(by_topic, 'execute/_action/feedback')
    if belief_topic and by_topic[belief_topic]:
        executions = _episodes([_belief(m.message) for m in by_topic[belief_topic]], 0)
        source = f'ROS execution ({belief_topic})'
    elif feedback_topic and by_topic[feedback_topic]:
        executions = _episodes([_belief(m.message.feedback.estimate)
                                for m in by_topic[feedback_topic]], 1)
        source = f'ROS execution ({feedback_topic}; prior from the plan)'
    truths: List[List[Tuple[int, np.ndarray, np.ndarray]]] = []
    truth_topic = _topic(by_topic, 'ground_truth_state')
    if truth_topic and by_topic[truth_topic]:
        truths = [e for e in _episodes([_belief(m.message) for m in by_topic[truth_topic]], 0)
                  if len(e) > 1]
    if info_plans and len(info_plans) == len(plans):
        executed_plans = [p for p, meta in zip(plans, info_plans) if meta.get('executed', True)]
    else:
        executed_plans = list(plans)
    if executions and len(executions) != len(executed_plans):
        notes.append(f'{len(executions)} executions recorded for {len(executed_plans)} '
                     'executed plans: matched in order')
    for j, (p, ex) in enumerate(zip(executed_plans, executions)):
        steps = [s for s, _, _ in ex]
        means = [m for _, m, _ in ex]
        covs = [c for _, _, c in ex]
        if steps[0] == 1:  # feedback: prepend the plan's prior
            steps, means, covs = [0] + steps, [p.states[0]] + means, [p.covariances[0]] + covs
        if steps != list(range(len(steps))):
            p.notes.append(f'execution steps {steps} are not 0..k in order')
        p.executed_means, p.executed_covariances = np.array(means), np.array(covs)
        p.executed_source = source
        if len(steps) - 1 < len(p.controls):
            p.notes.append(f'execution stopped after {len(steps) - 1} of {len(p.controls)} '
                           'steps')
        if np.max(np.abs(p.executed_means[0] - p.states[0])) > 1e-12 or \
                np.max(np.abs(p.executed_covariances[0] - p.covariances[0])) > 1e-12:
            p.notes.append('the execution\'s prior differs from the plan\'s x^p_0, P+_0: '
                           'the matching of executions to plans may be off')
        if j < len(truths):
            p.truth = np.array([m for _, m, _ in truths[j]])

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
        source=f'bag {bag}', notes=notes)
    run_monte_carlo(record, progress)
    return record
