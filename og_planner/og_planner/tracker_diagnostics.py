"""The tracker's counters and its ``/diagnostics`` status.

:class:`TrackerStats` holds what the tracker node (:mod:`og_planner.tracker_node`) counts
over its life and over the current execution; its methods record the events of an
execution (start, step, end, a rejected goal). :func:`diagnostic_status` turns the counters
into the ``diagnostic_msgs/DiagnosticStatus`` the node publishes every
``diagnostics_period`` s and on events:

- ERROR after an abort by timeout, reset failure or divergence (the last outcome);
- WARN when the current or last execution had rejected or gated measurements, predict-only
  steps, a last NIS above ``chi2.ppf(gate_probability, dim)``, or the last goal was
  rejected;
- OK otherwise (``executing step t/K`` or the last outcome).

The value ``filter`` names the filter of the current or last execution (``ekf``, ``iekf``
or ``slr``; empty before the first).

Not thread-safe by itself: the node holds its lock around every call. No rclpy import.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from og_interfaces_msgs.msg import RobotInfo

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
        self.goal_rejected_last = False
        self.last_outcome = 'executing'

    def record_update(self, step: int, nis: float, gated: bool, applied: bool,
                      nis_threshold: float, traces: Optional[Tuple[float, float]]) -> None:
        """Record the filter update of ``step``.

        Its NIS, gated or predict-only (not applied), and the executed and planned traces
        (``None``: the filter diverged; the last ones stay).
        """
        self.step = step
        if traces is not None:
            self.trace_p, self.planned_trace_p = traces
        self.last_nis = nis
        if gated:
            self.gated += 1
            self.run_gated += 1
        elif not applied:
            self.not_updated += 1
            self.run_not_updated += 1
        self.nis_threshold = nis_threshold

    def record_rejected_measurement(self) -> int:
        """Count a rejected measurement; return the total so far."""
        self.rejected += 1
        self.run_rejected += 1
        return self.rejected

    def record_rejected_goal(self, reason: str) -> None:
        """Record a goal rejected in the goal callback for ``reason``."""
        self.rejected_goals += 1
        self.last_rejected_goal = reason
        self.goal_rejected_last = True

    def finish(self, outcome: str, message: str, error: bool, timeout: bool = False) -> None:
        """End the execution with ``outcome``.

        ``succeeded``, ``canceled`` or ``aborted`` (``timeout``: aborted waiting for a
        measurement).
        """
        self.executing = False
        self.timeouts += int(timeout)
        self.last_outcome = f'{outcome}: {message}'
        self.error = error
        if outcome == 'succeeded':
            self.succeeded += 1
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
        :meth:`og_planner.refusals.RefusalLog.values` of the refused parameter changes.
    """
    status = DiagnosticStatus()
    status.name = name
    status.hardware_id = 'og_planner'
    problems = []
    if s.last_outcome.startswith('aborted'):
        problems.append(s.last_outcome)
    if s.run_rejected:
        problems.append(f'{s.run_rejected} measurements rejected')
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
        'plans received': str(plans_received),
        'rejected goals': str(s.rejected_goals),
        'last rejected goal': s.last_rejected_goal,
        'robot ready': str(bool(robot_info is not None and robot_info.ready)).lower(),
        'robot info revision': str(robot_info.revision) if robot_info is not None else '',
        **(refusals or {}),
    }
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status
