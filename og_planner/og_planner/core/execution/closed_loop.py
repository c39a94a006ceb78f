"""The closed-loop step of a plan's execution: T-LQG control, EKF predict and update.

One execution of a plan of ``K`` steps is, for ``t = 0..K-1``::

    u_t        = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)         ClosedLoop.control(t)
    (the robot applies u_t and measures z_{t+1} at x_{t+1})         the caller's I/O
    x_hat_{t+1}, P_{t+1} = EKF predict with u_t, update with z_{t+1} ClosedLoop.update(u_t, z, rows)

:class:`ClosedLoop` holds the filter (:class:`~og_planner.core.estimation.ekf.BeliefEKF`) and the
controller (:class:`~og_planner.core.execution.lqg.LQGTracker`) and does the two halves of the step;
what happens between them (a ROS command and the wait for the measurement in
``tracker_node``, one :meth:`~og_planner.core.execution.simulation.RobotSimulator.step` in the
offline Monte Carlo) belongs to the caller. Both executions step this class, so they run
the same arithmetic in the same order.

No rclpy import here (numpy, scipy and filterpy through the EKF).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np

from og_planner.core.estimation.ekf import BeliefEKF, UpdateOutcome
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker

__all__ = ["ClosedLoop"]


class ClosedLoop:
    """One execution of a plan, step by step: :meth:`control`, the caller's I/O, :meth:`update`.

    Parameters
    ----------
    ekf : BeliefEKF
        The filter, at the plan's prior (step 0); its ``filter`` option (EKF or iterated
        EKF, :func:`~og_planner.core.estimation.filters.check_filter`) is the execution's filter
        model.
    tracker : LQGTracker
        The feedback along the plan; its horizon is the execution's ``K``.

    Raises
    ------
    ProblemError
        The filter is not at step 0 or its state dimension is not the plan's.

    Examples
    --------
    >>> loop = ClosedLoop(ekf, tracker)                    # doctest: +SKIP
    >>> for t in range(loop.horizon):                      # doctest: +SKIP
    ...     u = loop.control(t)
    ...     rows, z = exchange_with_the_robot(t, u)        # the caller's I/O
    ...     outcome = loop.update(u, z, rows)
    """

    def __init__(self, ekf: BeliefEKF, tracker: LQGTracker) -> None:
        if ekf.step != 0:
            raise ProblemError.for_field("ekf", ekf.step, "the filter must start at step 0")
        if tracker.states.shape[1] != ekf.motion.n_x:
            raise ProblemError.for_field("tracker", tracker.states.shape,
                                         f"plan states of dimension {tracker.states.shape[1]} for "
                                         f"a filter of dimension {ekf.motion.n_x}")
        self.ekf = ekf
        self.tracker = tracker
        self._offset = 0
        self._pending: Optional[int] = None

    @property
    def filter(self):
        """The filter model of the execution (a :class:`~.filters.FilterSpec`)."""
        return self.ekf.filter_spec

    @property
    def horizon(self) -> int:
        """``K``, the number of steps (unchanged by :meth:`switch_plan`)."""
        return self._offset + self.tracker.horizon

    @property
    def plan_start_step(self) -> int:
        """The step the current tracker's plan starts at (0 until :meth:`switch_plan`)."""
        return self._offset

    def switch_plan(self, tracker: LQGTracker, at_step: int) -> None:
        """Follow a new plan from ``at_step`` on (a replan, :mod:`.replanning`).

        From then on ``control(t) = tracker.control(t - at_step, x_hat_t)``; the new plan
        covers exactly the remaining steps, so :attr:`horizon` is unchanged.

        Parameters
        ----------
        tracker : LQGTracker
            Along the new plan, ``K - at_step`` steps.
        at_step : int
            The current :attr:`step` (after an update, before the next :meth:`control`).

        Raises
        ------
        ProblemError
            ``at_step`` is not the current step, a control is pending, or the tracker does
            not cover exactly the remaining steps (the loop is left unchanged).
        """
        at = int(at_step)
        if at != self.ekf.step or self._pending is not None or self.done:
            raise ProblemError.for_field(
                "at_step", at_step, f"the execution is at step {self.ekf.step} of {self.horizon}"
                f"{' with a control pending' if self._pending is not None else ''}")
        if tracker.horizon != self.horizon - at:
            raise ProblemError.for_field("tracker", tracker.horizon,
                                         f"need {self.horizon - at} steps (the remaining ones)")
        if tracker.states.shape[1] != self.ekf.motion.n_x:
            raise ProblemError.for_field("tracker", tracker.states.shape,
                                         f"plan states of dimension {tracker.states.shape[1]} "
                                         f"for a filter of dimension {self.ekf.motion.n_x}")
        self.tracker = tracker
        self._offset = at

    @property
    def step(self) -> int:
        """Index ``t`` of the current belief (0 = the prior, ``K`` = done)."""
        return self.ekf.step

    @property
    def done(self) -> bool:
        """True after the update of step ``K``."""
        return self.ekf.step >= self.horizon

    @property
    def x(self) -> np.ndarray:
        """Current estimate ``x_hat_t`` (a copy)."""
        return self.ekf.x

    @property
    def P(self) -> np.ndarray:
        """Current covariance ``P_t`` (a copy)."""
        return self.ekf.P

    @property
    def P_prior(self) -> np.ndarray:
        """The last step's predicted covariance ``P^-_t`` (a copy; the prior at step 0)."""
        return np.array(self.ekf.filter.P_prior, dtype=float)

    @property
    def finite(self) -> bool:
        """True while the estimate and the covariance are finite (the EKF did not diverge)."""
        return bool(np.all(np.isfinite(self.ekf.filter.x))
                    and np.all(np.isfinite(self.ekf.filter.P)))

    def control(self, t: int) -> np.ndarray:
        """Return the control ``u_t`` of step ``t`` from the current estimate.

        The first half of the step; :meth:`update` is the second.

        Parameters
        ----------
        t : int
            Must be the current :attr:`step` (``0..K-1``).

        Returns
        -------
        ndarray, shape (n_u,)
            ``clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)``.

        Raises
        ------
        ProblemError
            ``t`` is not the current step (or the execution is done).
        """
        if int(t) != self.ekf.step or self.done:
            raise ProblemError.for_field(
                "t", t, f"the execution is at step {self.ekf.step} of {self.horizon}")
        self._pending = int(t)
        return self.tracker.control(int(t) - self._offset, self.ekf.x)

    def update(self, u: Sequence[float], z: Optional[Sequence[float]] = None,
               rows: Optional[Sequence[int]] = None) -> UpdateOutcome:
        """Predict with ``u_t``, update with the measurement ``z_{t+1}`` (second half).

        Parameters
        ----------
        u : array_like, shape (n_u,)
            The control applied in step ``t`` (what :meth:`control` returned).
        z : array_like, optional
            The measured values of step ``t + 1``, already validated
            (:meth:`BeliefEKF.check_measurement`); ``None``: predict-only.
        rows : array_like of int, optional
            Observation-model rows of ``z`` (default: all rows in model order).

        Returns
        -------
        UpdateOutcome
            ``applied`` is False for a predict-only step, with the reason.

        Raises
        ------
        ProblemError
            No :meth:`control` of the current step came first.
        """
        if self._pending != self.ekf.step:
            raise ProblemError.for_field(
                "u", u, f"call control({self.ekf.step}) before the update of step {self.ekf.step}")
        self._pending = None
        return self.ekf.step_with(u, z, rows)

    def update_from(self, u: Sequence[float], measurement: Any) -> UpdateOutcome:
        """:meth:`update` with a measurement object, validated first.

        Parameters
        ----------
        u : array_like, shape (n_u,)
        measurement : object or None
            With ``model``, ``landmark_ids``, ``values`` and ``variances`` (a
            :class:`~og_planner.core.execution.simulation.Measurement`); ``None``: predict-only.

        Returns
        -------
        UpdateOutcome

        Raises
        ------
        MeasurementError
            The measurement does not fit the filter's models (naming the field).
        """
        if measurement is None:
            return self.update(u)
        m = measurement
        rows, z = self.ekf.check_measurement(m.model, m.landmark_ids, m.values, m.variances)
        return self.update(u, z, rows)
