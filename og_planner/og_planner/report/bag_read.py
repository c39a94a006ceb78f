"""Decoding a recorded bag for a report: stage 1 of :mod:`og_planner.report.bag_reader`.

The bag's messages come from :func:`og_planner.bag.contents.read_bag` (it never writes into
the bag; an unfinished recording is read from a repaired temporary copy).
:func:`recorded_run` decodes them into plain data (:class:`RecordedRun`):
the plans (``planned_trajectory``, one sample per plan even when a latched plan was
delivered twice; revision 0 of each plan id is a plan, revisions >= 1 its replans), the
run-info record (:mod:`og_planner.report.run_info`), the executed beliefs
(``executed_belief``, else the ``execute`` action feedback), the truth
(``ground_truth_state``) and the tracker's ``execution_events``. Nothing is matched here:
that is :mod:`og_planner.report.bag_matching`. Reading a bag needs the sourced workspace
(message definitions, :mod:`og_planner.ros.conversions`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, List, Sequence, Tuple

import numpy as np

from og_planner.bag.contents import BagContents
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.report.bag_executions import Event, Stamped, message_time, parse_events
from og_planner.report.records import ReportError
from og_planner.report.run_info import RUN_INFO_TOPIC, parse_run_info

__all__ = ['EVENTS_TOPIC', 'RecordedPlan', 'RecordedRun', 'recorded_run', 'unique_samples']

#: The tracker's execution events (``og_interfaces_msgs/ExecutionEvent``).
EVENTS_TOPIC = 'execution_events'

@dataclass(frozen=True)
class RecordedPlan:
    """One recorded plan (revision 0 of its plan id), decoded.

    Attributes
    ----------
    message : object
        The ``BeliefTrajectory`` message (rosbags' decoded object: ``objective``,
        ``og_measure``, ``filter`` when recorded, ...).
    time : int
        Its time [ns] (:func:`~og_planner.report.bag_executions.message_time`).
    plan_id : str
        ``''`` in bags before plan identity.
    problem : PlanningProblem
    states, covariances, controls : ndarray
        ``x^p_t`` (K+1, n), ``P^+_t`` (K+1, n, n), ``u_t`` (K, m).
    """

    message: Any
    time: int
    plan_id: str
    problem: PlanningProblem
    states: np.ndarray
    covariances: np.ndarray
    controls: np.ndarray


@dataclass(frozen=True)
class RecordedRun:
    """A bag's recording as plain data, nothing matched yet (:func:`recorded_run`).

    Attributes
    ----------
    bag : Path
    notes : list of str
        The reading's notes (:attr:`BagContents.notes`, a missing run_info).
    info : dict
        The run-info record (:func:`~og_planner.report.run_info.parse_run_info`; ``{}``
        when the bag has none).
    plans : list of RecordedPlan
        The revision-0 plans, in order, each sample once (:func:`unique_samples`).
    replans : list of tuple
        ``(plan_id, revision, start_step, time, covariances)`` of revisions >= 1.
    beliefs : list of Stamped
        The executed beliefs (``executed_belief``, else the feedback's estimates with
        their goal ids).
    belief_source : str
        Where they come from (``''`` without any).
    from_feedback : bool
        The beliefs are the ``execute`` action feedback (no step-0 belief, goal ids).
    truths : list of Stamped
        ``ground_truth_state``.
    events : list of Event
        ``execution_events`` (:func:`~og_planner.report.bag_executions.parse_events`).
    event_notes : list of str
        What was left out of the events.
    """

    bag: Path
    notes: List[str]
    info: Dict[str, Any]
    plans: List[RecordedPlan]
    replans: List[Tuple[str, int, int, int, np.ndarray]]
    beliefs: List[Stamped]
    belief_source: str
    from_feedback: bool
    truths: List[Stamped]
    events: List[Event]
    event_notes: List[str]


def _stamped(msg: Any, bag_time: int, goal_id: str = '') -> Stamped:
    """Return a recorded ``BeliefState`` with its time (:func:`message_time`) and step.

    With its components and ambiguity flag (none, false in a bag recorded before issue 22).
    """
    from og_planner.ros.conversions import belief_from_msg, components_from_msg

    mean, cov = belief_from_msg(msg)
    return Stamped(message_time(msg.header, bag_time), int(msg.step), mean, cov, goal_id,
                   components_from_msg(msg), bool(getattr(msg, 'ambiguous', False)))


def _goal_id(feedback: Any) -> str:
    """Return the goal id of an action feedback message as 32 lowercase hex digits."""
    return bytes(int(v) for v in feedback.goal_id.uuid).hex()


def unique_samples(messages: Sequence[Any]) -> List[Any]:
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


def _plans(bag: Path, messages: Iterable[Any]
           ) -> Tuple[List[RecordedPlan], List[Tuple[str, int, int, int, np.ndarray]]]:
    """Decode the plan messages: revision 0 (the plans) and revisions >= 1 (replans)."""
    from og_planner.ros.conversions import trajectory_from_msg, trajectory_identity

    plans, replans = [], []
    for i, bm in enumerate(unique_samples(list(messages))):
        try:
            problem, states, covs, controls = trajectory_from_msg(bm.message)
        except ProblemError as exc:
            raise ReportError(f'planned_trajectory message {i} in {bag} is malformed: '
                              f'{exc}') from None
        plan_id, revision, start_step = trajectory_identity(bm.message)
        time = message_time(bm.message.header, bm.timestamp)
        if revision >= 1:
            replans.append((plan_id, revision, start_step, time, covs))
        else:
            plans.append(RecordedPlan(bm.message, time, plan_id, problem, states, covs,
                                      controls))
    if not plans:
        raise ReportError(f'no plan of revision 0 in {bag}: {len(replans)} replans only')
    return plans, replans


def _beliefs(contents: BagContents) -> Tuple[List[Stamped], str, bool]:
    """Return the executed beliefs, their source and whether they are the action feedback."""
    belief_topic = contents.topic('executed_belief')
    if contents.messages('executed_belief'):
        return ([_stamped(m.message, m.timestamp) for m in contents.by_topic[belief_topic]],
                f'ROS execution ({belief_topic})', False)
    feedback_topic = contents.topic('execute/_action/feedback')
    if contents.messages('execute/_action/feedback'):
        return ([_stamped(m.message.feedback.estimate, m.timestamp, _goal_id(m.message))
                 for m in contents.by_topic[feedback_topic]],
                f'ROS execution ({feedback_topic}; prior from the plan)', True)
    return [], '', False


def recorded_run(contents: BagContents) -> RecordedRun:
    """Decode a bag's messages into a :class:`RecordedRun` (topics relative, any namespace).

    Raises
    ------
    ReportError
        A bag without messages, without ``planned_trajectory`` messages or without a plan
        of revision 0; a malformed plan message or run_info record.
    """
    bag, by_topic = contents.path, contents.by_topic
    if sum(len(v) for v in by_topic.values()) == 0:
        raise ReportError(f'empty bag {bag}: no messages recorded '
                          f'(topics: {", ".join(sorted(by_topic)) or "none"})'
                          + (' — an unfinished recording without one complete message'
                             if contents.notes else ''))
    if not contents.messages('planned_trajectory'):
        raise ReportError(f'no planned_trajectory messages in {bag}: not a recording of an '
                          f'og-demo run (topics: {", ".join(sorted(by_topic))})')
    notes = list(contents.notes)
    info: Dict[str, Any] = {}
    if contents.messages(RUN_INFO_TOPIC):
        info = parse_run_info(str(contents.messages(RUN_INFO_TOPIC)[-1].message.data))
    else:
        notes.append('no run_info record in the bag: scenario from the problem, seeds, '
                     'Monte-Carlo runs and LQR weights are defaults, solver statistics '
                     'unknown')
    plans, replans = _plans(bag, contents.messages('planned_trajectory'))
    beliefs, source, from_feedback = _beliefs(contents)
    truths = [_stamped(m.message, m.timestamp)
              for m in contents.messages('ground_truth_state')]
    events, event_notes = parse_events(contents.messages(EVENTS_TOPIC))
    return RecordedRun(bag, notes, info, plans, replans, beliefs, source, from_feedback,
                       truths, events, event_notes)
