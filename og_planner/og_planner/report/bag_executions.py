"""The executions of a recorded bag, matched to their plans by identity or by order.

A bag recorded since plan identity holds the tracker's ``execution_events``
(``og_interfaces_msgs/ExecutionEvent``: ``started``, ``replanned``, ``replan_failed``,
then one of ``succeeded`` / ``failed`` / ``aborted`` / ``canceled``, each with the
``execution_id`` of its Execute goal and the ``plan_id`` / ``revision`` it follows).
:func:`executions_by_identity` then makes one :class:`ExecutionRecord` per
``execution_id``:

* **time** of a message: its ``header.stamp`` (the publisher's clock: the tracker stamps
  its events and beliefs, the robot its true states, the planner its plans), or the bag's
  receive time when the stamp is zero.
* **window** of an execution: from its ``started`` event (else its first event) to its
  final event; without a final event (``unfinished``: the tracker or the recording stopped
  first) up to the next execution's start (the end of the bag for the last).
* **beliefs**: an ``executed_belief`` belongs to the execution whose window holds its time
  (the tracker runs one execution at a time, so windows do not overlap); a step-0 belief
  just before a window (a ``started`` event stamped after the prior: outside every window,
  or the last belief of an unfinished window) belongs to the next execution when that one
  has no step-0 belief of its own. Beliefs in no window are
  counted in a note. The action feedback (when no ``executed_belief`` was recorded) is
  matched by its goal id, which is the execution id.
* **truth**: a ``ground_truth_state`` episode (split at step 0; resets without steps
  dropped) belongs to the execution whose window holds its last message (the robot is
  reset before or at the start of an execution, and steps inside it).
* **plan**: the ``planned_trajectory`` with the execution's ``plan_id`` and revision 0
  (the latest published before the start when there are several); **replans**: those
  with that ``plan_id``, revision >= 1 and a time inside the window, each with its
  ``start_step``; the events name the reason of each replan and the failed ones.
* **planned covariance in force** at execution step ``t``: revision ``r`` covers steps
  ``start_step_r`` up to the next revision's ``start_step`` (revision 0 from step 0), and
  its ``P⁺`` at ``t`` is that of its trajectory at ``t - start_step_r``.

A bag without events (recorded before plan identity, or by a tracker that does not
publish them) keeps the rule of older versions, :func:`executions_by_order`: the belief
stream split at step 0, the executions matched to the executed plans in order.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.report.records import ExecutionRecord

__all__ = ['EVENTS', 'FINAL_EVENTS', 'Event', 'Stamped', 'episodes', 'executions_by_identity',
           'executions_by_order', 'message_time', 'parse_events', 'planned_in_force']

#: The final events of an execution (``ExecutionEvent.event``).
FINAL_EVENTS: Tuple[str, ...] = ('succeeded', 'failed', 'aborted', 'canceled')
#: Every event name of ``ExecutionEvent.msg``.
EVENTS: Tuple[str, ...] = ('started', 'replanned', 'replan_failed') + FINAL_EVENTS


def message_time(header: Any, bag_time: int) -> int:
    """Return a message's time [ns]: its header stamp, or ``bag_time`` when the stamp is zero."""
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns > 0 else int(bag_time)


@dataclass(frozen=True)
class Event:
    """One recorded ``ExecutionEvent`` (time [ns], see :func:`message_time`)."""

    time: int
    execution_id: str
    plan_id: str
    revision: int
    step: int
    event: str
    message: str


@dataclass(frozen=True)
class Stamped:
    """One recorded belief: time [ns], step, mean, covariance, the goal id (feedback).

    ``components``: a Gaussian mixture's ``(weights (c,), means (c, n), covariances
    (c, n, n))`` as recorded (``BeliefState.components``; ``c = 0`` for one Gaussian and in
    bags recorded before issue 22; None: not a recorded message, the plan's prior);
    ``ambiguous``: ``BeliefState.ambiguous``.
    """

    time: int
    step: int
    mean: np.ndarray
    cov: np.ndarray
    goal_id: str = ''
    components: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
    ambiguous: bool = False


def parse_events(messages: Sequence[Any]) -> Tuple[List[Event], List[str]]:
    """Decode recorded ``execution_events`` (bag messages) into events in time order.

    A re-delivered event (same execution, event, step, revision, time and message) counts
    once; an event name not in :data:`EVENTS` or an empty execution id is left out, with
    a note.

    Returns
    -------
    (list of Event, list of str)
        The events sorted by time (stable), and the notes.
    """
    seen = set()
    events: List[Event] = []
    skipped: Dict[str, int] = {}
    for bm in messages:
        msg = bm.message
        ev = Event(message_time(msg.header, bm.timestamp), str(msg.execution_id),
                   str(msg.plan_id), int(msg.revision), int(msg.step), str(msg.event),
                   str(msg.message))
        if ev.event not in EVENTS or not ev.execution_id:
            why = (f'event {ev.event!r}' if ev.event not in EVENTS else 'no execution_id')
            skipped[why] = skipped.get(why, 0) + 1
            continue
        if ev in seen:
            continue
        seen.add(ev)
        events.append(ev)
    events.sort(key=lambda e: e.time)
    notes = [f'{n} execution_events left out ({why})' for why, n in sorted(skipped.items())]
    return events, notes


def episodes(items: Sequence[Stamped], start_step: int) -> List[List[Stamped]]:
    """Split a stream of beliefs into episodes at each ``step == start_step``."""
    out: List[List[Stamped]] = []
    for item in items:
        if item.step == start_step or not out:
            out.append([])
        out[-1].append(item)
    return out


def planned_in_force(steps: Sequence[int], revisions: Sequence[Dict[str, Any]],
                     covariances: Dict[int, Optional[np.ndarray]], n: int
                     ) -> Tuple[np.ndarray, List[int]]:
    """Return the planned ``P⁺`` in force at each step, and the revision in force.

    Parameters
    ----------
    steps : sequence of int
        Execution steps.
    revisions : sequence of dict
        ``revision`` and ``start_step`` of each revision followed, sorted by start step.
    covariances : dict
        ``{revision: P⁺ of its trajectory (K_r + 1, n, n)}``; ``None`` when not recorded.
    n : int
        State dimension.

    Returns
    -------
    (ndarray (len(steps), n, n), list of int)
        NaN where the revision in force has no recorded trajectory or ends before ``t``.
    """
    out = np.full((len(steps), n, n), np.nan)
    in_force: List[int] = []
    for i, t in enumerate(steps):
        current = revisions[0]
        for rev in revisions:
            if rev['start_step'] <= t:
                current = rev
        in_force.append(int(current['revision']))
        covs = covariances.get(current['revision'])
        k = t - current['start_step']
        if covs is not None and 0 <= k < len(covs):
            out[i] = covs[k]
    return out, in_force


def executions_by_order(beliefs: Sequence[Stamped], start_step: int, truths: Sequence[Stamped],
                        plan_indices: Sequence[int]) -> Tuple[List[ExecutionRecord], List[str]]:
    """Match executions by the rule of bags without events: split at step 0, in order.

    ``beliefs`` are split at ``start_step`` (0 for ``executed_belief``, 1 for the
    feedback), ``truths`` at 0 (episodes of one message dropped), and the ``j``-th
    execution is matched to ``plan_indices[j]`` (the executed plans in order).
    """
    runs = episodes(beliefs, start_step) if beliefs else []
    truth_runs = [e for e in episodes(truths, 0) if len(e) > 1] if truths else []
    notes = []
    if runs and len(runs) != len(plan_indices):
        notes.append(f'{len(runs)} executions recorded for {len(plan_indices)} '
                     'executed plans: matched in order')
    out = []
    for j, (index, run) in enumerate(zip(plan_indices, runs)):
        ex = ExecutionRecord(plan_index=index, matched='order', outcome='unknown',
                             steps=[b.step for b in run],
                             means=np.array([b.mean for b in run]),
                             covariances=np.array([b.cov for b in run]))
        if j < len(truth_runs):
            ex.truth = np.array([b.mean for b in truth_runs[j]])
        out.append(ex)
    return out, notes


@dataclass
class _Window:
    execution_id: str
    start: int
    end: float
    events: List[Event]
    final: Optional[Event]


def _windows(events: Sequence[Event]) -> Tuple[List[_Window], List[str]]:
    by_id: Dict[str, List[Event]] = {}
    for ev in events:
        by_id.setdefault(ev.execution_id, []).append(ev)
    notes = []
    windows = []
    for eid, evs in by_id.items():
        started = [e for e in evs if e.event == 'started']
        if not started:
            notes.append(f'execution {eid}: no "started" event recorded; it starts at its '
                         f'first event ({evs[0].event})')
        finals = [e for e in evs if e.event in FINAL_EVENTS]
        windows.append(_Window(eid, (started or evs)[0].time, float('inf'), evs,
                               finals[-1] if finals else None))
    windows.sort(key=lambda w: w.start)
    for i, w in enumerate(windows):
        if w.final is not None:
            w.end = w.final.time
        elif i + 1 < len(windows):
            w.end = windows[i + 1].start - 1
    return windows, notes


def _containing(windows: Sequence[_Window], time: int) -> Optional[int]:
    found = None
    for i, w in enumerate(windows):
        if w.start <= time <= w.end:
            found = i  # overlapping windows: the latest started
    return found


def executions_by_identity(
        events: Sequence[Event], beliefs: Sequence[Stamped], from_feedback: bool,
        truths: Sequence[Stamped], plans: Sequence[Tuple[str, int, np.ndarray, np.ndarray]],
        replans: Sequence[Tuple[str, int, int, int, np.ndarray]], n: int
) -> Tuple[List[ExecutionRecord], List[str]]:
    """Make one execution per ``execution_id`` of the events (the module's rule).

    Parameters
    ----------
    events : sequence of Event
        :func:`parse_events` output.
    beliefs : sequence of Stamped
        ``executed_belief`` (``from_feedback`` False) or the action feedback's estimates
        with their goal ids (True: matched by goal id, the plan's prior prepended).
    truths : sequence of Stamped
        ``ground_truth_state``.
    plans : sequence of (plan_id, time, states, covariances)
        The revision-0 trajectories, index = plan index of the record.
    replans : sequence of (plan_id, revision, start_step, time, covariances)
        The trajectories of revision >= 1 (re-deliveries already dropped).
    n : int
        State dimension.

    Returns
    -------
    (list of ExecutionRecord, list of str)
        The executions in the order they started, and notes on the bag.
    """
    windows, notes = _windows(events)
    members: List[List[Stamped]] = [[] for _ in windows]
    if from_feedback:
        index = {w.execution_id: i for i, w in enumerate(windows)}
        stray = 0
        for b in beliefs:
            if b.goal_id in index:
                members[index[b.goal_id]].append(b)
            else:
                stray += 1
        if stray:
            notes.append(f'{stray} feedback messages of goals without execution_events')
    else:
        loose = []
        for b in beliefs:
            i = _containing(windows, b.time)
            if i is None:
                loose.append(b)
            else:
                members[i].append(b)
        stray = 0
        for b in loose:  # a prior stamped just before its "started" event
            nxt = next((i for i, w in enumerate(windows) if w.start > b.time), None)
            if b.step == 0 and nxt is not None and not any(m.step == 0 for m in members[nxt]):
                members[nxt].append(b)
            else:
                stray += 1
        for i in range(len(windows) - 1):  # the same, inside an unfinished window
            run = sorted(members[i], key=lambda b: b.time)
            if len(run) > 1 and run[-1].step == 0 and \
                    not any(m.step == 0 for m in members[i + 1]):
                members[i].remove(run[-1])
                members[i + 1].append(run[-1])
        if stray:
            notes.append(f'{stray} executed beliefs outside every execution (no '
                         'execution_events around them): not reported')
    truth_of: Dict[int, List[Stamped]] = {}
    for run in (e for e in episodes(truths, 0) if len(e) > 1) if truths else []:
        i = _containing(windows, run[-1].time)
        if i is not None:
            truth_of[i] = run  # the last episode inside the window

    out = []
    for i, w in enumerate(windows):
        first = next((e for e in w.events if e.event == 'started'), w.events[0])
        ex = ExecutionRecord(plan_index=None, execution_id=w.execution_id,
                             plan_id=first.plan_id, matched='identity',
                             outcome=w.final.event if w.final else 'unfinished',
                             message=w.final.message if w.final else '', start_ns=w.start)
        if w.final is None:
            ex.notes.append('no final event recorded (the execution or the recording '
                            'stopped first): outcome unfinished')
        candidates = [(t, j) for j, (pid, t, _, _) in enumerate(plans) if pid == ex.plan_id]
        if candidates:
            before = [c for c in candidates if c[0] <= w.start]
            ex.plan_index = max(before)[1] if before else min(candidates)[1]
        else:
            ex.notes.append(f'its plan (plan_id {ex.plan_id!r}, revision 0) is not in the '
                            'bag: no planned comparison')
        # Replans: trajectories of the plan inside the window, reasons from the events.
        reasons = {e.revision: e.message for e in w.events if e.event == 'replanned'}
        recorded: Dict[int, Tuple[int, np.ndarray]] = {}
        for pid, rev, start_step, t, covs in replans:
            if pid == ex.plan_id and rev >= 1 and w.start <= t <= w.end:
                recorded[rev] = (start_step, covs)  # the latest of a revision wins
        revisions = [{'revision': 0, 'start_step': 0, 'recorded': ex.plan_index is not None,
                      'reason': ''}]
        for rev, (start_step, _) in recorded.items():
            revisions.append({'revision': rev, 'start_step': start_step, 'recorded': True,
                              'reason': reasons.get(rev, '')})
        for e in w.events:
            if e.event == 'replanned' and e.revision not in recorded and e.revision >= 1:
                revisions.append({'revision': e.revision, 'start_step': e.step,
                                  'recorded': False, 'reason': e.message})
                ex.notes.append(f'replan revision {e.revision} at step {e.step}: its '
                                'trajectory is not in the bag (planned covariance unknown '
                                'from that step)')
        ex.revisions = sorted(revisions, key=lambda r: (r['start_step'], r['revision']))
        ex.replans = [{'step': e.step, 'revision': e.revision, 'ok': e.event == 'replanned',
                       'reason': e.message}
                      for e in w.events if e.event in ('replanned', 'replan_failed')]
        for rev, (start_step, _) in sorted(recorded.items()):
            if rev not in reasons:
                ex.replans.append({'step': start_step, 'revision': rev, 'ok': True,
                                   'reason': ''})
                ex.notes.append(f'replan revision {rev} recorded without a "replanned" event')
        run = sorted(members[i], key=lambda b: (b.time, b.step))
        if from_feedback and run and ex.plan_index is not None:
            _, _, states, covs = plans[ex.plan_index]
            run = [Stamped(w.start, 0, states[0], covs[0])] + run
        ex.steps = [b.step for b in run]
        if run:
            ex.means = np.array([b.mean for b in run])
            ex.covariances = np.array([b.cov for b in run])
            covs_of: Dict[int, Optional[np.ndarray]] = {
                rev: c for rev, (_, c) in recorded.items()}
            covs_of[0] = plans[ex.plan_index][3] if ex.plan_index is not None else None
            ex.planned_covariances, ex.revision_in_force = planned_in_force(
                ex.steps, ex.revisions, covs_of, n)
        if i in truth_of:
            ex.truth = np.array([b.mean for b in truth_of[i]])
        out.append(ex)
    return out, notes
