"""The closed-loop step of a plan's execution: T-LQG control, EKF predict and update.

One execution of a plan of ``K`` steps is, for ``t = 0..K-1``::

    u_t        = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)         control(t)
    (the robot applies u_t and measures z_{t+1} at x_{t+1})         the caller's I/O
    x_hat_{t+1}, P_{t+1} = EKF predict with u_t, update with z_{t+1} update(u_t, z, rows)

:class:`ClosedLoopBatch` does the two halves for N runs at once (arrays with a leading run
axis: the offline Monte Carlo steps thousands, :mod:`og_planner.core.evaluation.monte_carlo`);
each run follows its own plan (:class:`PlanBank`: the initial plan, shared, and the replans of
each run from the step they were made). :class:`ClosedLoop` is one execution, a batch of one:
``tracker_node`` calls it around its ROS exchange with the robot, so the tracker and the Monte
Carlo run the same arithmetic in the same order.

No rclpy import here (numpy only).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.estimation.ekf import BatchOutcome, BeliefBatch, BeliefEKF, UpdateOutcome
from og_planner.core.models.errors import ProblemError
from og_planner.core.execution.lqg import LQGTracker, lqg_control

__all__ = ["ClosedLoop", "ClosedLoopBatch", "PlanBank"]


class PlanBank:
    """The plans N runs follow, indexed by execution step (the initial plan and the replans).

    Plan ``m`` holds ``x^p``, ``u^p`` and the LQR gains ``L`` of its
    :class:`~og_planner.core.execution.lqg.LQGTracker` at rows ``start_m..K`` (NaN before:
    a replan covers the remaining steps only); :attr:`index` says which plan each run
    follows. Every run starts on plan 0.

    Parameters
    ----------
    tracker : LQGTracker
        Along the initial plan (``K`` steps).
    runs : int
    """

    def __init__(self, tracker: LQGTracker, runs: int) -> None:
        self.horizon = int(tracker.horizon)
        self.control_bound = float(tracker.control_bound)
        self.states = np.array(tracker.states, dtype=float)[None]
        self.controls = np.array(tracker.controls, dtype=float)[None]
        self.gains = np.array(tracker.gains, dtype=float)[None]
        self.start = np.zeros(1, dtype=int)
        self.index = np.zeros(int(runs), dtype=int)
        #: Planned covariances ``P^+`` of the plans, (plans, K + 1, n, n), when the caller
        #: keeps them (the replanning loop's deviation trigger); None otherwise.
        self.covariances: Optional[np.ndarray] = None

    @property
    def plans(self) -> int:
        """Plans in the bank."""
        return int(self.start.size)

    def add(self, runs: np.ndarray, trackers: Sequence[LQGTracker], at_step: int,
            covariances: Optional[Sequence[np.ndarray]] = None) -> None:
        """Let runs ``runs[k]`` follow ``trackers[k]`` (covering steps ``at_step..K``) from now on.

        ``covariances[k]``: the new plan's ``P^+`` (``K - at_step + 1`` rows), kept when the
        bank keeps :attr:`covariances`.
        """
        runs = np.asarray(runs, dtype=int).reshape(-1)
        m = len(trackers)
        if m != runs.size:
            raise ProblemError.for_field("trackers", m, f"one per run ({runs.size})")
        if m == 0:
            return
        K, (n, n_u) = self.horizon, (self.states.shape[2], self.controls.shape[2])
        X = np.full((m, K + 1, n), np.nan)
        U = np.full((m, K, n_u), np.nan)
        L = np.full((m, K, n_u, n), np.nan)
        for k, tr in enumerate(trackers):
            X[k, at_step:], U[k, at_step:], L[k, at_step:] = tr.states, tr.controls, tr.gains
        first = self.plans
        self.states = np.concatenate([self.states, X])
        self.controls = np.concatenate([self.controls, U])
        self.gains = np.concatenate([self.gains, L])
        self.start = np.concatenate([self.start, np.full(m, int(at_step))])
        if self.covariances is not None:
            C = np.full((m, K + 1, n, n), np.nan)
            for k, P in enumerate(covariances if covariances is not None else []):
                C[k, at_step:] = P
            self.covariances = np.concatenate([self.covariances, C])
        self.index[runs] = first + np.arange(m)

    def at(self, t: int, runs: Optional[np.ndarray] = None
           ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(u^p_t, L_t, x^p_t)`` of each run's plan (the given runs, default all)."""
        idx = self.index if runs is None else self.index[runs]
        if self.plans == 1:
            N = idx.size
            return (np.broadcast_to(self.controls[0, t], (N,) + self.controls.shape[2:]),
                    np.broadcast_to(self.gains[0, t], (N,) + self.gains.shape[2:]),
                    np.broadcast_to(self.states[0, t], (N,) + self.states.shape[2:]))
        return self.controls[idx, t], self.gains[idx, t], self.states[idx, t]


class ClosedLoopBatch:
    """N executions of a plan, step by step: :meth:`control`, the caller's I/O, :meth:`update`.

    Parameters
    ----------
    belief : BeliefBatch
        The filters of the N runs, at the plan's prior (step 0); its filter option (EKF,
        iterated EKF or SLR, :func:`~og_planner.core.estimation.filters.check_filter`) is
        the executions' filter model.
    tracker : LQGTracker
        The feedback along the initial plan; its horizon is the executions' ``K``.

    Raises
    ------
    ProblemError
        The filter is not at step 0 or its state dimension is not the plan's.
    """

    def __init__(self, belief: BeliefBatch, tracker: LQGTracker) -> None:
        if belief.step != 0:
            raise ProblemError.for_field("ekf", belief.step, "the filter must start at step 0")
        if tracker.states.shape[1] != belief.motion.n_x:
            raise ProblemError.for_field("tracker", tracker.states.shape,
                                         f"plan states of dimension {tracker.states.shape[1]} for "
                                         f"a filter of dimension {belief.motion.n_x}")
        self.belief = belief
        self.plans = PlanBank(tracker, belief.runs)

    @property
    def horizon(self) -> int:
        """``K``, the number of steps."""
        return self.plans.horizon

    @property
    def step(self) -> int:
        """Index ``t`` of the current beliefs (0 = the prior, ``K`` = done)."""
        return self.belief.step

    @property
    def done(self) -> bool:
        """True after the update of step ``K``."""
        return self.belief.step >= self.horizon

    def control(self, t: int) -> np.ndarray:
        """Return the controls ``u_t = clip(u^p_t - L_t (x_hat_t - x^p_t), r_u)``, ``(N, n_u)``.

        Each run's ``u^p, L, x^p`` are its own plan's (:class:`PlanBank`).
        """
        u_p, L, x_p = self.plans.at(int(t))
        return lqg_control(u_p, L, self.belief.x, x_p, self.plans.control_bound)

    def update(self, U: np.ndarray, Z: Optional[np.ndarray] = None,
               rows: Optional[np.ndarray] = None,
               measured: Optional[np.ndarray] = None) -> BatchOutcome:
        """Predict with ``u_t``, update with the measurements ``z_{t+1}`` (second half).

        ``Z = None``: predict-only for every run; ``measured`` marks the runs that have one.
        """
        self.belief.predict(U)
        if Z is None:
            N = self.belief.runs
            Z = np.zeros((N, 0 if rows is None else len(rows)))
            rows = np.zeros(0, dtype=int) if rows is None else rows
            measured = np.zeros(N, dtype=bool)
        return self.belief.update(Z, rows, measured)

    def switch_plans(self, runs: np.ndarray, trackers: Sequence[LQGTracker],
                     at_step: int, covariances: Optional[Sequence[np.ndarray]] = None) -> None:
        """Let runs ``runs`` follow new plans from ``at_step`` on (replans, :mod:`.replanning`).

        Raises
        ------
        ProblemError
            ``at_step`` is not the current step, or a tracker does not cover exactly the
            remaining steps (nothing changes then).
        """
        at = int(at_step)
        if at != self.step or self.done:
            raise ProblemError.for_field("at_step", at_step,
                                         f"the execution is at step {self.step} of {self.horizon}")
        for tracker in trackers:
            if tracker.horizon != self.horizon - at:
                raise ProblemError.for_field("tracker", tracker.horizon,
                                             f"need {self.horizon - at} steps (the remaining ones)")
            if tracker.states.shape[1] != self.belief.motion.n_x:
                raise ProblemError.for_field("tracker", tracker.states.shape,
                                             f"plan states of dimension {tracker.states.shape[1]} "
                                             f"for a filter of dimension {self.belief.motion.n_x}")
        self.plans.add(runs, trackers, at, covariances)


class ClosedLoop:
    """One execution of a plan (the tracker's): a :class:`ClosedLoopBatch` of one run.

    Parameters
    ----------
    ekf : BeliefEKF
        The filter, at the plan's prior (step 0).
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
        self.ekf = ekf
        self.batch = ClosedLoopBatch(ekf.batch, tracker)
        self._pending: Optional[int] = None

    @property
    def filter(self):
        """The filter model of the execution (a :class:`~.filters.FilterSpec`)."""
        return self.ekf.filter_spec

    @property
    def horizon(self) -> int:
        """``K``, the number of steps (unchanged by :meth:`switch_plan`)."""
        return self.batch.horizon

    @property
    def plan_start_step(self) -> int:
        """The step the current tracker's plan starts at (0 until :meth:`switch_plan`)."""
        return int(self.batch.plans.start[self.batch.plans.index[0]])

    def switch_plan(self, tracker: LQGTracker, at_step: int) -> None:
        """Follow a new plan from ``at_step`` on (a replan, :mod:`.replanning`).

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
        if self._pending is not None:
            raise ProblemError.for_field(
                "at_step", at_step, f"the execution is at step {self.step} of {self.horizon}"
                " with a control pending")
        self.batch.switch_plans(np.zeros(1, dtype=int), [tracker], at_step)

    @property
    def step(self) -> int:
        """Index ``t`` of the current belief (0 = the prior, ``K`` = done)."""
        return self.batch.step

    @property
    def done(self) -> bool:
        """True after the update of step ``K``."""
        return self.batch.done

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
        return self.ekf.P_prior

    @property
    def finite(self) -> bool:
        """True while the estimate and the covariance are finite (the EKF did not diverge)."""
        return self.ekf.finite

    def control(self, t: int) -> np.ndarray:
        """Return the control ``u_t`` of step ``t`` from the current estimate, shape ``(n_u,)``.

        Raises
        ------
        ProblemError
            ``t`` is not the current step (or the execution is done).
        """
        if int(t) != self.step or self.done:
            raise ProblemError.for_field(
                "t", t, f"the execution is at step {self.step} of {self.horizon}")
        self._pending = int(t)
        return self.batch.control(int(t))[0]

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

        Raises
        ------
        ProblemError
            No :meth:`control` of the current step came first.
        """
        if self._pending != self.step:
            raise ProblemError.for_field(
                "u", u, f"call control({self.step}) before the update of step {self.step}")
        self._pending = None
        return self.ekf.step_with(u, z, rows)

    def update_from(self, u: Sequence[float], measurement: Any) -> UpdateOutcome:
        """:meth:`update` with a measurement object, validated first.

        Parameters
        ----------
        u : array_like, shape (n_u,)
        measurement : object or None
            With ``model``, ``landmark_ids``, ``values``, ``variances`` and optionally
            ``kinds`` (a :class:`~og_planner.core.execution.simulation.Measurement`); ``None``:
            predict-only.

        Raises
        ------
        MeasurementError
            The measurement does not fit the filter's models (naming the field).
        """
        if measurement is None:
            return self.update(u)
        m = measurement
        rows, z = self.ekf.check_measurement(m.model, m.landmark_ids, m.values, m.variances,
                                             getattr(m, 'kinds', None))
        return self.update(u, z, rows)
