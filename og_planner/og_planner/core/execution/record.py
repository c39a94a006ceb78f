"""The record of one execution of a plan, step by step: :class:`ExecutionRecord`.

``tracker_node`` (:mod:`og_planner.tracker.node`) keeps one while it steps the core's
:class:`~og_planner.core.execution.replanning.ReplanningLoop`: the prior, then after the update
of each step ``t`` (:meth:`ExecutionRecord.step_of`, :meth:`ExecutionRecord.add`) the belief
``(x_hat_{t+1}, P_{t+1})``, the planned covariance ``P^+_{t+1}`` of the plan followed after the
update (a replan's from its start step on), the update's
:class:`~og_planner.core.estimation.ekf.UpdateOutcome` (NIS, gated, predict-only), the NEES
against the true state when one is known
(:func:`~og_planner.core.estimation.consistency.nees`) and the replan attempts the update
triggered, and the mixture's components of a Gaussian-sum belief (:func:`belief_components`);
at the end the execution's verdict. The node turns the record into its action
result once (:func:`og_planner.tracker.goals.execution_result`). Plain data, no rclpy import.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.estimation.consistency import ExecutionVerdict, nees
from og_planner.core.estimation.ekf import UpdateOutcome
from og_planner.core.execution.replanning import ReplanEvent, ReplanningLoop

__all__ = ['Components', 'ExecutionRecord', 'StepRecord', 'belief_components']

#: A Gaussian mixture's components: weights (c,), means (c, n), covariances (c, n, n).
Components = Tuple[np.ndarray, np.ndarray, np.ndarray]


def belief_components(ekf: Any) -> Optional[Components]:
    """Return the components of an execution's belief of one run, heaviest first.

    ``ekf``: the :class:`~og_planner.core.estimation.ekf.BeliefEKF` of the execution. For a
    Gaussian sum (its ``batch`` a
    :class:`~og_planner.core.estimation.gaussian_sum.GaussianSumBatch`) the active
    components of run 0 (its ``components(0)``: copies, weights summing to 1); ``None`` for
    one Gaussian (EKF, IEKF, SLR) and for the particle filter (no component summary).
    """
    components = getattr(ekf.batch, 'components', None)
    return components(0) if callable(components) else None


@dataclass
class StepRecord:
    """The belief of one step of an execution and how it came about.

    Attributes
    ----------
    step : int
        ``t`` of the belief: 0 the prior, ``t + 1`` after the update of step ``t``.
    estimate : ndarray, shape (n_x,)
        ``x_hat_t``.
    covariance : ndarray, shape (n_x, n_x)
        ``P_t``.
    planned_covariance : ndarray, shape (n_x, n_x), or None
        ``P^+_t`` of the plan followed after the update (None: the plan has no row ``t``, or
        the prior).
    outcome : UpdateOutcome or None
        The update that brought the belief to ``step`` (None for the prior).
    predicted_covariance : ndarray, shape (n_x, n_x), or None
        ``P^-_t``, the covariance predicted before that update (the verdict's goal
        covariance; None for the prior).
    nees : float or None
        ``(x_t - x_hat_t)^T P_t^{-1} (x_t - x_hat_t)`` against the true state ``x_t``
        (:func:`~og_planner.core.estimation.consistency.nees`; NaN when ``P_t`` is not
        positive definite); None without a true state of the belief's dimension.
    replans : list of ReplanEvent
        The replan attempts after this update (the trigger fires at most once per update).
    time_ns : int or None
        When the caller recorded the step [ns] (the tracker: the ROS time of the belief it
        published).
    components : tuple of ndarray, or None
        The mixture's components of a Gaussian-sum belief, ``(weights (c,), means (c, n),
        covariances (c, n, n))`` heaviest first (:func:`belief_components`); None for one
        Gaussian and for particles.
    """

    step: int
    estimate: np.ndarray
    covariance: np.ndarray
    planned_covariance: Optional[np.ndarray] = None
    outcome: Optional[UpdateOutcome] = None
    predicted_covariance: Optional[np.ndarray] = None
    nees: Optional[float] = None
    replans: List[ReplanEvent] = field(default_factory=list)
    time_ns: Optional[int] = None
    components: Optional[Components] = None

    @property
    def executed_trace(self) -> float:
        """``tr P_t``."""
        return float(np.trace(self.covariance))

    @property
    def planned_trace(self) -> float:
        """``tr P^+_t`` (NaN without a planned covariance)."""
        if self.planned_covariance is None:
            return float('nan')
        return float(np.trace(self.planned_covariance))

    @property
    def finite(self) -> bool:
        """The estimate and the covariance are finite (the filter did not diverge)."""
        return bool(np.all(np.isfinite(self.estimate)) and np.all(np.isfinite(self.covariance)))

    @property
    def ambiguous(self) -> bool:
        """The update left a second mode with weight (``outcome.ambiguous``; False at t = 0)."""
        return bool(self.outcome is not None and self.outcome.ambiguous)

    @property
    def gated(self) -> bool:
        """The step's measurement failed the Mahalanobis gate (a predict-only step)."""
        return bool(self.outcome is not None and self.outcome.gated)


@dataclass
class ExecutionRecord:
    """One execution of a plan as it happened (see the module docstring).

    Attributes
    ----------
    execution_id : str
        The caller's id of the execution (the tracker: the goal id in hex).
    plan_id : str
        The id of the plan executed (a replan keeps it).
    revision : int
        The revision of the plan followed: the executed plan's at the start, raised by every
        successful replan :meth:`add` records.
    filter : str
        The filter that runs (``ekf``, ``iekf``, ``slr``; empty before it is built).
    planned_traces : list of float
        ``tr P^+_t``, ``t = 0..K``, of the plan executed (before any replan).
    steps : list of StepRecord
        The beliefs so far (``steps[0]``: the prior), every one finite.
    replans, replan_failures : int
        Successful and failed replan attempts of the steps so far.
    replan_rejections : int
        Replans not followed, predicted no better than continuing (issue 22; not failures).
    verdict : ExecutionVerdict or None
        The execution's verdict, once it ran all its steps (None: it stopped before).
    rejected_measurements : int
        Measurements the caller rejected before the filter (the tracker's screen), counted
        at the verdict.
    """

    execution_id: str = ''
    plan_id: str = ''
    revision: int = 0
    filter: str = ''
    planned_traces: List[float] = field(default_factory=list)
    steps: List[StepRecord] = field(default_factory=list)
    replans: int = 0
    replan_failures: int = 0
    replan_rejections: int = 0
    verdict: Optional[ExecutionVerdict] = None
    rejected_measurements: int = 0
    _events: int = field(default=0, init=False, repr=False)

    @property
    def executed_traces(self) -> List[float]:
        """``tr P_t`` of the beliefs so far."""
        return [s.executed_trace for s in self.steps]

    @property
    def last_step(self) -> int:
        """The step of the last belief (0 before and at the prior)."""
        return self.steps[-1].step if self.steps else 0

    @property
    def gated_steps(self) -> int:
        """Steps whose measurement was gated."""
        return sum(1 for s in self.steps if s.gated)

    def step_of(self, loop: ReplanningLoop, outcome: UpdateOutcome,
                truth: Optional[Sequence[float]] = None) -> StepRecord:
        """Return the record of the update ``loop`` just made (not added: :meth:`add`).

        Parameters
        ----------
        loop : ReplanningLoop
            After its :meth:`~og_planner.core.execution.replanning.ReplanningLoop.update`
            (and the replan it may have made).
        outcome : UpdateOutcome
            What that update returned.
        truth : array_like, optional
            The true state of the belief's step; the NEES is computed when it is given, of
            the belief's dimension and the belief is finite.

        Returns
        -------
        StepRecord
            With the replan attempts of ``loop`` that no added step holds yet and the
            belief's components (:func:`belief_components`).
        """
        x, P = loop.loop.x, loop.loop.P
        step = int(loop.loop.step)
        _states, _controls, plan_P, start = loop.plan
        i = step - int(start)
        planned = np.array(plan_P[i], dtype=float) if 0 <= i < len(plan_P) else None
        record = StepRecord(step, x, P, planned, outcome, loop.loop.P_prior,
                            replans=list(loop.events[self._events:]),
                            components=belief_components(loop.loop.ekf))
        if record.finite and truth is not None and len(truth) == len(x):
            record.nees = _nees_or_nan(truth, x, P)
        return record

    def add(self, step: StepRecord) -> StepRecord:
        """Append ``step``; count its replan attempts (a successful one sets the revision)."""
        self.steps.append(step)
        for event in step.replans:
            if event.ok:
                self.replans += 1
                self.revision = int(event.revision)
            elif event.rejected:
                self.replan_rejections += 1
            else:
                self.replan_failures += 1
        self._events += len(step.replans)
        return step


def _nees_or_nan(truth: Any, x: np.ndarray, P: np.ndarray) -> float:
    """:func:`~og_planner.core.estimation.consistency.nees`, NaN when ``P`` is not solvable."""
    try:
        return nees(truth, x, P)
    except (np.linalg.LinAlgError, ValueError):
        return float('nan')
