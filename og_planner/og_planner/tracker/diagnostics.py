"""The tracker's counters and its ``/diagnostics`` status.

:class:`TrackerStats` holds what the tracker node (:mod:`og_planner.tracker.node`) counts
over its life and over the current execution; its methods record the events of an
execution (start, step, end, a rejected goal). :func:`diagnostic_status` turns the counters
into the ``diagnostic_msgs/DiagnosticStatus`` the node publishes every
``diagnostics_period`` s and on events:

- ERROR after an abort by timeout, reset failure or divergence (the last outcome);
- WARN when the current or last execution had rejected or gated measurements, predict-only
  steps, failed replans, NIS windows outside their band, a last NIS above
  ``chi2.ppf(gate_probability, dim)``, a failed verdict, or the last goal was rejected;

Rejected measurements are counted by kind (``rejected: <kind>`` and ``rejected: <kind>
(total)`` for every kind of :data:`og_planner.tracker.lockstep.REJECTION_KINDS`: ``malformed``,
``old step``, ``future step``, ``late``, ``gated`` and the physically impossible kinds of
:data:`og_planner.core.estimation.plausibility.KINDS`). The replans (``plan id``, ``revision``,
``replans``, ``replan failures``, ``last replan``), the verdict's NIS window (``window
NIS``, ``inconsistent NIS windows``) and the NEES against the simulator's
``ground_truth_state`` (``last NEES``, ``mean NEES``, ``NEES samples``; ``nan`` when no
ground truth is published) are values too, and so are the timed mode's ``execution mode``,
``fused measurements``, ``late measurements (replayed)`` and ``refused measurements (too
old)`` (:mod:`og_planner.tracker.timed`; 0 in lockstep).
- OK otherwise (``executing step t/K`` or the last outcome).

The value ``filter`` names the filter of the current or last execution (``ekf``, ``iekf``,
``slr``, ``gsf`` or ``pf``; empty before the first). ``components`` (1 for one Gaussian; the
particles of ``pf``), ``component weights`` (the Gaussian sum's, heaviest first, 4
significant digits; empty otherwise), ``ambiguous`` (the last update left a second mode with
weight: :func:`og_planner.core.estimation.gaussian_sum.ambiguous_modes`, for ``pf``
:func:`og_planner.core.estimation.particle.cloud_ambiguous`) and ``ambiguous
steps`` describe the belief after the last update.

Not thread-safe by itself: the node holds its lock around every call. No rclpy import.
"""
from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from og_interfaces_msgs.msg import RobotInfo

from og_planner.core.execution.record import StepRecord
from og_planner.tracker.lockstep import REJECTION_KINDS as _KINDS

__all__ = ['TrackerStats', 'diagnostic_status']


@dataclass
class TrackerStats:
    """Counters and last values reported in /diagnostics (``run_*``: current execution)."""

    executing: bool = False
    step: int = 0
    horizon: int = 0
    last_nis: float = float('nan')
    nis_threshold: float = float('nan')
    rejected: int = 0
    gated: int = 0
    not_updated: int = 0
    run_rejected: int = 0
    run_gated: int = 0
    run_not_updated: int = 0
    timeouts: int = 0
    executions: int = 0
    succeeded: int = 0
    aborted: int = 0
    canceled: int = 0
    trace_p: float = float('nan')
    planned_trace_p: float = float('nan')
    last_outcome: str = 'idle'
    error: bool = False
    rejected_goals: int = 0
    last_rejected_goal: str = ''
    goal_rejected_last: bool = False
    filter: str = ''
    rejected_by_kind: Dict[str, int] = field(default_factory=dict)
    run_rejected_by_kind: Dict[str, int] = field(default_factory=dict)
    plan_id: str = ''
    revision: int = 0
    replans: int = 0
    replan_failures: int = 0
    run_replans: int = 0
    run_replan_failures: int = 0
    last_replan: str = ''
    last_nees: float = float('nan')
    run_nees_sum: float = 0.0
    run_nees_count: int = 0
    window_nis: float = float('nan')
    inconsistent_windows: int = 0
    failed: int = 0
    last_verdict: str = ''
    replan_latencies: List[float] = field(default_factory=list)
    execution_mode: str = 'lockstep'
    timed_counts: Dict[str, int] = field(default_factory=dict)
    components: int = 0
    component_weights: str = ''
    ambiguous: bool = False
    run_ambiguous_steps: int = 0

    def begin(self, horizon: int, planned_trace: float, filter_name: str = 'ekf') -> None:
        """Start an execution of ``horizon`` steps.

        Its prior trace is ``planned_trace``, its filter ``filter_name``.
        """
        self.executing, self.step, self.horizon = True, 0, horizon
        self.filter = filter_name
        self.executions += 1
        self.trace_p = self.planned_trace_p = float(planned_trace)
        self.last_nis = float('nan')
        self.nis_threshold = float('nan')
        self.error = False
        self.run_rejected = self.run_gated = self.run_not_updated = 0
        self.run_rejected_by_kind = {}
        self.run_replans = self.run_replan_failures = 0
        self.last_replan = ''
        self.replan_latencies = []
        self.last_nees = float('nan')
        self.run_nees_sum, self.run_nees_count = 0.0, 0
        self.window_nis = float('nan')
        self.inconsistent_windows = 0
        self.goal_rejected_last = False
        self.last_outcome = 'executing'
        self.execution_mode, self.timed_counts = 'lockstep', {}
        self.components, self.component_weights = 0, ''
        self.ambiguous, self.run_ambiguous_steps = False, 0

    def record_belief(self, belief: Any, outcome: Any) -> None:
        """Record the belief after a step's update: its components and the ambiguity flag.

        ``belief``: the execution's belief of one run (``components()`` for a Gaussian sum,
        ``particles`` for the particle filter, else one Gaussian); ``outcome``: the step's
        :class:`~og_planner.core.estimation.ekf.UpdateOutcome`.
        """
        if hasattr(belief, 'components'):
            w = belief.components(0)[0]
            self.components = int(w.size)
            self.component_weights = ','.join(f'{v:.4g}' for v in w)
        else:
            particles = getattr(belief, 'particles', None)
            self.components = 1 if particles is None else int(particles.shape[1])
            self.component_weights = ''
        self.ambiguous = bool(getattr(outcome, 'ambiguous', False))
        self.run_ambiguous_steps += self.ambiguous

    def record_step(self, step: StepRecord, nis_threshold: float, measured: bool = True) -> None:
        """Record the filter update of a step (:class:`~.record.StepRecord`).

        Its NIS, gated or predict-only (not applied), the executed and planned traces (the
        last ones stay when the filter diverged) and its NEES (:meth:`record_nees`) if any.
        ``measured`` False: a timed step without a measurement (not predict-only).
        """
        outcome = step.outcome
        self.step = step.step
        if step.finite:
            self.trace_p, self.planned_trace_p = step.executed_trace, step.planned_trace
        self.last_nis = outcome.nis
        if outcome.gated:
            self.gated += 1
            self.run_gated += 1
        elif not outcome.applied and measured:
            self.not_updated += 1
            self.run_not_updated += 1
        self.nis_threshold = nis_threshold
        if step.nees is not None:
            self.record_nees(step.nees)

    def record_rejected_measurement(self, kind: str = 'malformed') -> int:
        """Count a rejected measurement under its ``kind``; return the total so far.

        ``kind`` is one of :data:`og_planner.tracker.lockstep.REJECTION_KINDS` (``malformed``,
        ``old step``, ``future step``, ``late``, ``gated``, ``non-finite``, ``negative
        range``, ...).
        """
        self.rejected += 1
        self.run_rejected += 1
        self.rejected_by_kind[kind] = self.rejected_by_kind.get(kind, 0) + 1
        self.run_rejected_by_kind[kind] = self.run_rejected_by_kind.get(kind, 0) + 1
        return self.rejected

    def record_replan(self, ok: bool, revision: int, plan_id: str, message: str) -> None:
        """Count a replan (``ok``) or a failed one; the plan followed is now ``revision``."""
        if ok:
            self.replans += 1
            self.run_replans += 1
        else:
            self.replan_failures += 1
            self.run_replan_failures += 1
        self.revision, self.plan_id = int(revision), plan_id
        self.last_replan = message

    def record_consistency(self, window_nis: float, inconsistent_windows: int) -> None:
        """Record the NIS sum of the sliding window and the windows outside their band."""
        self.window_nis = float(window_nis)
        self.inconsistent_windows = int(inconsistent_windows)

    def record_nees(self, value: float) -> None:
        """Record the NEES of the estimate against the simulator's ground truth."""
        self.last_nees = float(value)
        if math.isfinite(value):
            self.run_nees_sum += float(value)
            self.run_nees_count += 1

    def record_rejected_goal(self, reason: str) -> None:
        """Record a goal rejected in the goal callback for ``reason``."""
        self.rejected_goals += 1
        self.last_rejected_goal = reason
        self.goal_rejected_last = True

    def snapshot(self) -> Dict[str, Any]:
        """Return a copy of the counters, with ``replan_latency_median`` (NaN: no replan)."""
        out = dict(self.__dict__)
        out['rejected_by_kind'] = dict(self.rejected_by_kind)
        out['run_rejected_by_kind'] = dict(self.run_rejected_by_kind)
        out['replan_latencies'] = list(self.replan_latencies)
        out['timed_counts'] = dict(self.timed_counts)
        lat = self.replan_latencies
        out['replan_latency_median'] = statistics.median(lat) if lat else float('nan')
        return out

    def finish(self, outcome: str, message: str, error: bool, timeout: bool = False) -> None:
        """End the execution with ``outcome``.

        ``succeeded``, ``failed`` (executed, verdict failed, goal succeeded with success
        false), ``canceled`` or ``aborted`` (``timeout``: aborted waiting for a
        measurement).
        """
        self.executing = False
        self.timeouts += int(timeout)
        self.last_outcome = f'{outcome}: {message}'
        self.error = error
        if outcome == 'succeeded':
            self.succeeded += 1
        elif outcome == 'failed':
            self.failed += 1
        elif outcome == 'canceled':
            self.canceled += 1
        else:
            self.aborted += 1


def diagnostic_status(name: str, s: TrackerStats, plans_received: int,
                      robot_info: Optional[RobotInfo],
                      refusals: Optional[Dict[str, str]] = None) -> DiagnosticStatus:
    """Build the tracker's status (module docstring for the levels).

    Parameters
    ----------
    name : str
        ``status.name`` (the node's name and ``: EKF tracker``).
    s : TrackerStats
        The counters.
    plans_received : int
        Plans received on ``planned_trajectory``.
    robot_info : RobotInfo or None
        The robot's latest ``robot_info``.
    refusals : dict, optional
        :meth:`og_planner.ros.refusals.RefusalLog.values` of the refused parameter changes.
    """
    status = DiagnosticStatus()
    status.name = name
    status.hardware_id = 'og_planner'
    problems = []
    if s.last_outcome.startswith(('aborted', 'failed')):
        problems.append(s.last_outcome)
    if s.run_rejected:
        kinds = ', '.join(f'{n} {k}' for k, n in sorted(s.run_rejected_by_kind.items()))
        problems.append(f'{s.run_rejected} measurements rejected ({kinds})')
    if s.run_replan_failures:
        problems.append(f'{s.run_replan_failures} replans failed (last: {s.last_replan})')
    if s.inconsistent_windows:
        problems.append(f'{s.inconsistent_windows} NIS windows outside their band')
    if s.run_gated:
        problems.append(f'{s.run_gated} gated')
    if s.run_not_updated:
        problems.append(f'{s.run_not_updated} predict-only steps')
    if math.isfinite(s.last_nis) and math.isfinite(s.nis_threshold) \
            and s.last_nis > s.nis_threshold:
        problems.append(f'last NIS {s.last_nis:.3g} above the chi-square quantile '
                        f'{s.nis_threshold:.3g}')
    if s.goal_rejected_last:
        problems.append(f'last goal rejected: {s.last_rejected_goal}')
    if s.error:
        status.level = DiagnosticStatus.ERROR
        status.message = s.last_outcome
    elif problems:
        status.level = DiagnosticStatus.WARN
        status.message = '; '.join(problems)
    else:
        status.level = DiagnosticStatus.OK
        status.message = (f'executing step {s.step}/{s.horizon}' if s.executing
                          else s.last_outcome)
    values = {
        'executing': str(s.executing).lower(),
        'filter': s.filter,
        'step': str(s.step),
        'horizon': str(s.horizon),
        'last NIS': f'{s.last_nis:.6g}',
        'NIS quantile': f'{s.nis_threshold:.6g}',
        'rejected measurements': str(s.run_rejected),
        'gated measurements': str(s.run_gated),
        'predict-only steps': str(s.run_not_updated),
        'rejected measurements (total)': str(s.rejected),
        'gated measurements (total)': str(s.gated),
        'predict-only steps (total)': str(s.not_updated),
        'timeouts': str(s.timeouts),
        'trace P': f'{s.trace_p:.6g}',
        'planned trace P+': f'{s.planned_trace_p:.6g}',
        'executions': str(s.executions),
        'succeeded': str(s.succeeded),
        'aborted': str(s.aborted),
        'canceled': str(s.canceled),
        'last outcome': s.last_outcome,
        'failed': str(s.failed),
        'last verdict': s.last_verdict,
        'plan id': s.plan_id,
        'revision': str(s.revision),
        'replans': str(s.run_replans),
        'replan failures': str(s.run_replan_failures),
        'replans (total)': str(s.replans),
        'replan failures (total)': str(s.replan_failures),
        'last replan': s.last_replan,
        'replan latency median [ms]': (
            f'{1e3 * statistics.median(s.replan_latencies):.3g}' if s.replan_latencies
            else 'nan'),
        'window NIS': f'{s.window_nis:.6g}',
        'inconsistent NIS windows': str(s.inconsistent_windows),
        'last NEES': f'{s.last_nees:.6g}',
        'mean NEES': (f'{s.run_nees_sum / s.run_nees_count:.6g}' if s.run_nees_count
                      else 'nan'),
        'NEES samples': str(s.run_nees_count),
        'components': str(s.components),
        'component weights': s.component_weights,
        'ambiguous': str(s.ambiguous).lower(),
        'ambiguous steps': str(s.run_ambiguous_steps),
        'execution mode': s.execution_mode,
        'fused measurements': str(s.timed_counts.get('fused', 0)),
        'late measurements (replayed)': str(s.timed_counts.get('late', 0)),
        'refused measurements (too old)': str(s.timed_counts.get('refused', 0)),
        **{f'rejected: {k}': str(s.run_rejected_by_kind.get(k, 0)) for k in _KINDS},
        **{f'rejected: {k} (total)': str(s.rejected_by_kind.get(k, 0)) for k in _KINDS},
        'plans received': str(plans_received),
        'rejected goals': str(s.rejected_goals),
        'last rejected goal': s.last_rejected_goal,
        'robot ready': str(bool(robot_info is not None and robot_info.ready)).lower(),
        'robot info revision': str(robot_info.revision) if robot_info is not None else '',
        **(refusals or {}),
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status
