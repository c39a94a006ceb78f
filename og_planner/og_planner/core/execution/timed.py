"""The timed execution of a plan: control ticks at the control rate, fusion by stamp.

In timed mode (the robot integrates at its own rate and stamps its measurements) an
execution of a plan of ``K`` steps is, at the ticks ``s_t`` (``t = 0..K-1``, one step
duration apart, on the caller's clock)::

    (x_hat(s_t), P(s_t)) = the fused belief predicted to s_t          (not committed)
    u_t = clip(u^p_t - L_t (x_hat(s_t) - x^p_t), r_u)                  control(s_t)
    the commanded u_t is the motion input from s_t on                 (motion_input commands)

and, between the ticks, every measurement is fused at its stamp and every odometry twist
(``motion_input: odometry``) is the motion input from its stamp on
(:class:`~og_planner.core.estimation.stamped.StampedFusion`: part-step predictions, late
measurements by rewind and replay, too-old ones refused). The execution records one entry
per tick (:class:`~og_planner.core.execution.record.StepRecord`): entry ``t`` is the belief
at ``s_t`` (entry 0 the prior, entry ``K`` the belief at ``s_K``, :meth:`TimedLoop.finish`),
with the planned ``P^+_t`` and, as its outcome, the measurements fused since the previous
tick combined (:func:`step_outcome`: NIS and dimensions summed, a chi-square of the summed
degrees of freedom for independent updates), which a
:class:`~og_planner.core.estimation.consistency.ConsistencyMonitor` records as one step:
the lockstep tracker's feedback, result, NEES and verdict machinery applies unchanged.

No rclpy import here.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence

import numpy as np
import scipy.linalg

from og_planner.core.estimation.ekf import BeliefEKF, UpdateOutcome
from og_planner.core.estimation.stamped import MOTION_INPUTS, FusionResult, StampedFusion
from og_planner.core.execution.lqg import LQGTracker
from og_planner.core.execution.record import StepRecord
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.motion_model import MotionModel

__all__ = ["CONTROL_RATE_TOLERANCE", "NO_MEASUREMENT_REASON", "TimedLoop", "step_outcome",
           "timed_step_duration"]

#: The reason of the outcome of a control step in which no measurement was fused.
NO_MEASUREMENT_REASON = "not updated: no measurement in the step"

#: The unicycle plan's ``dt`` must equal ``1 / control_rate`` within this [s].
CONTROL_RATE_TOLERANCE = 1e-9


def timed_step_duration(motion: MotionModel, control_rate: float) -> float:
    """Return the step duration [s] of a timed execution at ``control_rate`` [Hz].

    :meth:`MotionModel.step_duration`: ``1 / control_rate`` for the single integrator, the
    plan's ``dt`` for the unicycle, which must then equal ``1 / control_rate``.

    Raises
    ------
    ProblemError
        ``control_rate`` not finite and positive, or a unicycle ``dt`` that is not
        ``1 / control_rate`` within :data:`CONTROL_RATE_TOLERANCE` (naming both).
    """
    rate = float(control_rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ProblemError.for_field("control_rate", control_rate, "must be finite and > 0")
    duration = float(motion.step_duration(rate))
    if abs(duration - 1.0 / rate) > CONTROL_RATE_TOLERANCE:
        raise ProblemError.for_field(
            "control_rate", control_rate,
            f"the plan's {motion.name} dt = {duration:g} s is not 1 / control_rate = "
            f"{1.0 / rate:g} s (set control_rate to {1.0 / duration:g} Hz or plan with "
            f"dt = {1.0 / rate:g} s)")
    return duration


def step_outcome(outcomes: Sequence[UpdateOutcome]) -> UpdateOutcome:
    """Combine the updates fused within one control step into one outcome.

    Applied when any was applied: its NIS and dimension are the sums over the applied
    updates (their innovations stacked, ``S`` block-diagonal); otherwise predict-only,
    ``gated`` when one was gated, the reason of the last one (or "no measurement").
    """
    applied = [o for o in outcomes if o.applied]
    if applied:
        return UpdateOutcome(
            True, False, float(sum(o.nis for o in applied)), int(sum(o.dim for o in applied)),
            math.inf, np.concatenate([o.innovation for o in applied]),
            scipy.linalg.block_diag(*[o.S for o in applied]), "",
            int(sum(o.iterations for o in applied)))
    gated = any(o.gated for o in outcomes)
    reason = outcomes[-1].reason if outcomes else NO_MEASUREMENT_REASON
    return UpdateOutcome(False, gated, math.nan, 0, math.inf, np.zeros(0), np.zeros((0, 0)),
                         reason)


class TimedLoop:
    """One timed execution of a plan (module docstring).

    Parameters
    ----------
    ekf : BeliefEKF
        The filter at the plan's prior (its models, noise, update and gate).
    tracker : LQGTracker
        The feedback along the plan (``K`` steps).
    plan_covariances : array_like, shape (K + 1, n_x, n_x)
        The planned ``P^+_t``.
    start_stamp : float
        ``s_0`` [s]: the stamp of the prior.
    step_duration : float
        Seconds of one step (:func:`timed_step_duration`).
    history_length : float, optional
        Of the fusion (default 1.0 s).
    motion_input : {"commands", "odometry"}, optional
        The motion input: the commanded controls (default) or the odometry twists given to
        :meth:`odometry`.
    monitor : ConsistencyMonitor, optional
        Of one run; records every tick's combined outcome.

    Raises
    ------
    ProblemError
        A bad ``motion_input`` or plan covariances of another shape.
    """

    def __init__(self, ekf: BeliefEKF, tracker: LQGTracker, plan_covariances: Any,
                 start_stamp: float, step_duration: float, history_length: float = 1.0,
                 motion_input: str = "commands", monitor: Any = None) -> None:
        if motion_input not in MOTION_INPUTS:
            raise ProblemError.for_field("motion_input", motion_input,
                                         f"must be one of {MOTION_INPUTS}")
        covs = np.asarray(plan_covariances, dtype=float)
        n = ekf.motion.n_x
        if covs.shape != (tracker.horizon + 1, n, n):
            raise ProblemError.for_field("plan_covariances", covs.shape,
                                         f"need ({tracker.horizon + 1}, {n}, {n})")
        self.fusion = StampedFusion(ekf, start_stamp, step_duration, history_length)
        self.tracker, self.plan_covariances = tracker, covs
        self.motion_input, self.monitor = motion_input, monitor
        self.step_duration = float(step_duration)
        self.start_stamp = float(start_stamp)
        self._ticks = 0
        self._outcomes: List[UpdateOutcome] = []
        self.last_control = np.zeros(ekf.motion.n_u)

    @property
    def horizon(self) -> int:
        """``K``."""
        return self.tracker.horizon

    @property
    def step(self) -> int:
        """The next control step (``K`` when every control was given)."""
        return self._ticks

    @property
    def done(self) -> bool:
        """Every control was given (:meth:`finish` records the last entry)."""
        return self._ticks >= self.horizon

    def tick_stamp(self, t: int) -> float:
        """``s_t = s_0 + t * step_duration``: when control ``t`` is due [s]."""
        return self.start_stamp + int(t) * self.step_duration

    def _entry(self, t: int, stamp: float) -> StepRecord:
        x, P = self.fusion.belief_at(stamp)
        if t == 0:
            return StepRecord(0, x, P, self.plan_covariances[0].copy())
        outcome = step_outcome(self._outcomes)
        self._outcomes = []
        if self.monitor is not None:
            self.monitor.record(outcome)
        return StepRecord(t, x, P, self.plan_covariances[t].copy(), outcome, P.copy())

    def control(self, stamp: float) -> tuple:
        """Give control ``t`` = :attr:`step` at ``stamp``; return ``(u_t, entry_t)``.

        ``u_t`` is the T-LQG feedback on the belief predicted to ``stamp``; with
        ``motion_input`` commands it is the motion input from ``stamp`` on. ``entry_t`` is
        the record of the belief at ``stamp`` (entry 0: the prior).

        Raises
        ------
        ProblemError
            Every control was given already.
        """
        t = self._ticks
        if t >= self.horizon:
            raise ProblemError.for_field("t", t, f"the execution gave all {self.horizon} "
                                         "controls")
        entry = self._entry(t, float(stamp))
        u = self.tracker.control(t, entry.estimate)
        if self.motion_input == "commands":
            self.fusion.set_input(stamp, u)
        self.last_control = np.array(u, dtype=float)
        self._ticks += 1
        return u, entry

    def finish(self, stamp: float) -> StepRecord:
        """Record entry ``K``, the belief at ``stamp``; the commanded input is zero from then.

        Raises
        ------
        ProblemError
            Not every control was given yet.
        """
        if not self.done:
            raise ProblemError.for_field("t", self._ticks, f"{self.horizon - self._ticks} "
                                         "controls remain")
        entry = self._entry(self.horizon, float(stamp))
        self.last_control = np.zeros_like(self.last_control)
        if self.motion_input == "commands":
            self.fusion.set_input(stamp, self.last_control)
        return entry

    def fuse(self, stamp: float, rows: Sequence[int], z: Sequence[float]) -> FusionResult:
        """Fuse a measurement at its stamp (:meth:`StampedFusion.fuse`), for the step's entry."""
        result = self.fusion.fuse(stamp, rows, z)
        if result.accepted and result.outcome is not None:
            self._outcomes.append(result.outcome)
        return result

    def odometry(self, stamp: float, u: Sequence[float],
                 covariance: Optional[np.ndarray] = None) -> Optional[FusionResult]:
        """Take a measured twist (a control per step) as the motion input from ``stamp``.

        Only with ``motion_input`` odometry (:meth:`StampedFusion.set_input`, ``Sigma_u``
        through ``B``); ignored (None) with commands.
        """
        if self.motion_input != "odometry":
            return None
        return self.fusion.set_input(stamp, u, covariance)
