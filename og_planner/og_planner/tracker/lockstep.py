"""The tracker's side of the lockstep link: one command out, the matching measurement in.

The lockstep protocol of ``docs/ARCHITECTURE.md``, step ``t`` of an execution::

    publish ControlCommand(step=t)                       (the caller's publisher)
    wait for RangeMeasurement(step=t+1)                  (the caller's subscription
                                                          calls on_measurement)
    retransmit the same command every retransmit_period s while none arrived

:class:`LockstepLink` does the step matching, the retransmission and the wait.

Choosing the measurement of a step: several measurements may arrive for one step (the
robot's, retransmitted copies of it, and anything else publishing on ``range``, e.g. an
impostor racing the robot). Each one of the awaited step goes through, in order:

1. the filter's checks (:meth:`og_planner.core.estimation.ekf.BeliefEKF.check_measurement`: model,
   landmark ids and kinds, lengths, finite values; rejected as ``malformed`` / ``non-finite``);
2. physical plausibility (:func:`og_planner.core.estimation.plausibility.implausible` with the
   execution's ``max_range`` and the model's noise standard deviations at the predicted
   state, each value by its row's kind: negative range or range², beyond ``max_range``,
   bearing outside [-pi, pi], each by more than 5 sigma of the sensor noise; rejected by that
   reason);
3. the filter's own Mahalanobis gate, judged against a copy of the filter predicted with
   the step's command (when the gate is on): the first measurement that passes is taken
   at once. One that fails is *held* and the link keeps waiting, at most ``gate_wait`` s
   (and within the step's timeout), for one that passes; a second, different gated one
   ends the wait (the one of the lower NIS is kept). When none passed, the held one is
   handed to the filter, which gates it again: the step is predict-only (counted as
   gated), the estimate does not jump.

A measurement that passed all three is final for its step: retransmitted copies of it (and
of a held one) are dropped silently, a different measurement of that step is rejected as
``late``, and step numbers other than the awaited one as ``old step`` / ``future step``.
Every rejection is returned to the owner as a :class:`Rejection` (kind
:data:`REJECTION_KINDS`), which counts it by kind. An impostor whose values pass all three
checks is indistinguishable from the robot: the first such measurement is taken. Before the
first command, :meth:`LockstepLink.wait_ready` waits for the readiness handshake
(:func:`missing_for_ready`). It holds no ROS entity: the node injects the command publisher
as a callable and shares its condition variable, so that cancel and shutdown requests wake
the wait. No rclpy import.
"""
from __future__ import annotations

import copy
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.estimation.ekf import MeasurementError
from og_planner.core.estimation.plausibility import (
    KINDS,
    check_max_range,
    implausible,
    implausible_reason,
    reason_kind,
)

__all__ = ['Abort', 'LockstepLink', 'LockstepTimeout', 'REJECTION_KINDS', 'Rejection',
           'missing_for_ready']


class Abort(Exception):  # noqa: N818 - an outcome (cancel, shutdown), not only errors
    """Ends an execution with a message.

    Parameters
    ----------
    message : str
        The result's message.
    canceled : bool, optional
        Ended by a cancel request (the goal is canceled, not aborted).
    error : bool, optional
        Reported as ERROR in /diagnostics (false for an invalid goal).
    """

    def __init__(self, message: str, canceled: bool = False, error: bool = True) -> None:
        super().__init__(message)
        self.canceled = canceled
        self.error = error


class LockstepTimeout(Abort):
    """The robot did not get ready or answer, or no valid measurement arrived, in time.

    ``step`` is the step whose measurement did not arrive (``None`` for the readiness
    handshake and the reset).
    """

    def __init__(self, message: str, step: Optional[int] = None) -> None:
        super().__init__(message)
        self.step = step


def missing_for_ready(cmd_subscriptions: int, range_publishers: int, robot_info: Any,
                      robot_info_publishers: int) -> List[str]:
    """Say what the readiness handshake still waits for (empty: the link is ready).

    Parameters
    ----------
    cmd_subscriptions : int
        Matched subscriptions of the tracker's ``cmd`` publisher.
    range_publishers : int
        Matched publishers of the tracker's ``range`` subscription.
    robot_info : RobotInfo or None
        The robot's latest ``robot_info`` (``None``: none yet).
    robot_info_publishers : int
        Publishers of ``robot_info`` (0: the robot whose info is latched has left).

    Returns
    -------
    list of str
        One phrase per missing item, for the message of :meth:`LockstepLink.wait_ready`.
    """
    missing = []
    if cmd_subscriptions < 1:
        missing.append('a matched subscription of "cmd"')
    if range_publishers < 1:
        missing.append('a matched publisher of "range"')
    if robot_info is None or robot_info_publishers < 1:
        missing.append('"robot_info" from the robot')
    elif not robot_info.ready:
        missing.append(f'"robot_info" with ready = true (revision {robot_info.revision} is '
                       'not ready)')
    return missing


#: Kinds of the measurements the link rejects (the tracker counts each by kind in
#: /diagnostics), besides the physically impossible ones of
#: :data:`og_planner.core.estimation.plausibility.KINDS`: ``malformed`` (another model, unknown ids,
#: mismatched lengths, bad variances), ``old step`` / ``future step`` (a step number that
#: is not the awaited one), ``late`` (a different measurement of a step already taken) and
#: ``gated`` (failed the Mahalanobis gate and superseded by one that passed, or by a
#: gated one with a lower NIS).
REJECTION_KINDS = ('malformed', 'old step', 'future step', 'late', 'gated') + KINDS


@dataclass(frozen=True)
class Rejection:
    """A measurement the link did not take: its ``kind`` (:data:`REJECTION_KINDS`) and why."""

    kind: str
    message: str

    def __str__(self) -> str:
        """Return the message."""
        return self.message


@dataclass
class _Run:
    """State of the execution in progress, shared with the measurement callback."""

    ekf: Any
    horizon: int
    max_range: float = math.inf
    gate_wait: float = 0.0
    expected_step: int = 0
    predicted: Any = None
    sigmas: Optional[np.ndarray] = None
    pending: Optional[Tuple[np.ndarray, np.ndarray]] = None
    held: Optional[Tuple[float, np.ndarray, np.ndarray]] = None
    held_since: float = 0.0
    taken: Optional[Tuple[int, np.ndarray, np.ndarray]] = None
    rejected_this_step: int = 0
    other_steps_seen: int = 0
    last_other_step: Optional[int] = None


class LockstepLink:
    """The command/measurement exchange of the tracker's executions (module docstring).

    Parameters
    ----------
    cond : threading.Condition
        The owner's condition variable: every wait of the link is on it, and every state
        change of the link happens under it. The owner notifies it on cancel or shutdown
        requests, which ``interrupted`` (see :meth:`exchange`) then reports.
    send : callable
        ``send(step, values)`` publishes ``ControlCommand(step, values)`` (with a fresh
        stamp); called with ``cond`` held.
    clock : callable, optional
        Monotonic time [s] (default :func:`time.monotonic`).
    """

    def __init__(self, cond: threading.Condition, send: Callable[[int, Sequence[float]], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._cond = cond
        self._send = send
        self._clock = clock
        self._run: Optional[_Run] = None

    def start(self, ekf: Any, horizon: int, max_range: float = math.inf,
              gate_wait: float = 0.0) -> None:
        """Begin an execution: measurements are checked with ``ekf`` from now on.

        Parameters
        ----------
        ekf : BeliefEKF
            The execution's filter (its ``check_measurement``, its models and its gate).
        horizon : int
            Steps of the execution.
        max_range : float, optional
            The sensor's largest range [m]
            (:func:`og_planner.core.estimation.plausibility.implausible`).
        gate_wait : float, optional
            Seconds to keep waiting, after a measurement of the awaited step failed the
            gate, for one that passes (module docstring).
        """
        check_max_range(max_range, allow_inf=True)
        with self._cond:
            self._run = _Run(ekf=ekf, horizon=horizon, max_range=float(max_range),
                             gate_wait=max(0.0, float(gate_wait)))

    def stop(self) -> None:
        """End the execution: later measurements are ignored."""
        with self._cond:
            self._run = None

    @property
    def running(self) -> bool:
        """Whether an execution is in progress (between :meth:`start` and :meth:`stop`)."""
        with self._cond:
            return self._run is not None

    def wait_ready(self, missing: Callable[[], List[str]], timeout: float,
                   interrupted: Callable[[], None]) -> None:
        """Do the readiness handshake: wait until ``missing()`` is empty.

        Volatile commands sent before the endpoints match would be lost, so the first
        command of an execution waits for matched ``cmd`` / ``range`` endpoints and the
        robot's ready ``robot_info`` (see :func:`missing_for_ready`).

        Parameters
        ----------
        missing : callable
            Called with the condition held; what is still missing (empty: ready).
        timeout : float
            Seconds to wait.
        interrupted : callable
            As in :meth:`exchange`.

        Raises
        ------
        LockstepTimeout
            Still not ready after ``timeout`` (the message lists what is missing).
        """
        deadline = self._clock() + timeout
        with self._cond:
            while True:
                still = missing()
                if not still:
                    return
                interrupted()
                now = self._clock()
                if now >= deadline:
                    raise LockstepTimeout(
                        f'the robot is not ready after ready_timeout = {timeout:g} s: still '
                        f'waiting for {", ".join(still)} (is sim_robot_node running on this '
                        'ROS_DOMAIN_ID?)')
                self._cond.wait(timeout=min(0.05, deadline - now))

    def reset(self, call: Callable[[], Any], forget: Callable[[Any], None], timeout: float,
              interrupted: Callable[[], None]) -> Any:
        """Call the robot's ``reset_robot`` and wait (bounded) for the response.

        :meth:`call` with the timeout message ``reset_robot did not answer within X s``.
        """
        return self.call(call, forget, timeout, interrupted,
                         f'reset_robot did not answer within {timeout:g} s')

    def call(self, call: Callable[[], Any], forget: Callable[[Any], None], timeout: float,
             interrupted: Callable[[], None], timeout_message: str,
             error: Callable[[str], BaseException] = LockstepTimeout) -> Any:
        """Send a service request and wait (bounded) for the response.

        Parameters
        ----------
        call : callable
            Sends the request; returns its future (``add_done_callback``, ``result``).
        forget : callable
            ``forget(future)`` drops a request not waited for any more.
        timeout : float
            Seconds to wait for the response.
        interrupted : callable
            As in :meth:`exchange`.
        timeout_message : str
            The message of the exception raised at the timeout.
        error : callable, optional
            Builds that exception (default :class:`LockstepTimeout`).

        Returns
        -------
        The response (``future.result()``).

        Raises
        ------
        LockstepTimeout (or ``error(timeout_message)``)
            No response within ``timeout``.
        """
        done = threading.Event()
        future = call()
        future.add_done_callback(lambda _f: done.set())
        deadline = self._clock() + timeout
        while not done.wait(timeout=min(0.05, max(0.0, deadline - self._clock()))):
            try:
                with self._cond:
                    interrupted()
            except BaseException:
                forget(future)
                raise
            if self._clock() >= deadline:
                forget(future)
                raise error(timeout_message)
        return future.result()

    def compute(self, work: Callable[[], Any], budget: float, interrupted: Callable[[], None],
                over_budget: str) -> Any:
        """Run ``work()`` within ``budget`` seconds; return its result (or raise its error).

        The work runs on a daemon thread of its own while the caller waits, waking every
        50 ms for ``interrupted`` (cancel, shutdown), so that neither a long computation nor
        a shutdown request leaves the tracker blocked. Past the budget the caller gets
        :class:`Abort` (``over_budget``, an error) and the work is abandoned: it only holds
        the objects of its own execution, and its thread does not keep the process alive.

        Parameters
        ----------
        work : callable
            The computation (e.g. the filter update of a step).
        budget : float
            Seconds it may take.
        interrupted : callable
            As in :meth:`exchange` (called with the condition held).
        over_budget : str
            The message of the :class:`Abort` raised past the budget.

        Raises
        ------
        Abort
            Past the budget, or raised by ``interrupted``.
        """
        done = threading.Event()
        outcome: dict = {}

        def run() -> None:
            try:
                outcome['value'] = work()
            except BaseException as exc:  # handed to the caller
                outcome['error'] = exc
            finally:
                done.set()

        threading.Thread(target=run, name='tracker-step', daemon=True).start()
        deadline = self._clock() + budget
        while not done.wait(timeout=min(0.05, max(0.0, deadline - self._clock()))):
            with self._cond:
                interrupted()
            if self._clock() >= deadline:
                raise Abort(over_budget)
        if 'error' in outcome:
            raise outcome['error']
        return outcome.get('value')

    def exchange(self, t: int, values: Sequence[float], timeout: float, period: float,
                 interrupted: Callable[[], None]) -> Tuple[np.ndarray, np.ndarray]:
        """Send the command of step ``t``; return the chosen measurement of step ``t + 1``.

        Parameters
        ----------
        t : int
            The step of the command.
        values : sequence of float
            The control ``u_t`` (also the prediction the gate judges measurements against).
        timeout : float
            Seconds to wait for a valid measurement.
        period : float
            Seconds between retransmissions of the command.
        interrupted : callable
            Called with the condition held after every wake-up; raises the owner's
            exception to end the wait (cancel, shutdown).

        Returns
        -------
        rows, z : ndarray
            As :meth:`og_planner.core.estimation.ekf.BeliefEKF.check_measurement` returns them: the
            first plausible measurement that passed the gate, else (after ``gate_wait``,
            or at the timeout) the gated one of the lowest NIS (the filter then gates it:
            a predict-only step).

        Raises
        ------
        LockstepTimeout
            No valid measurement within ``timeout`` (the message counts the rejected ones
            and the measurements of other steps).
        RuntimeError
            No execution was started.
        """
        values = [float(v) for v in values]
        with self._cond:
            run = self._run
            if run is None:
                raise RuntimeError('LockstepLink.exchange before start()')
            run.expected_step = t + 1
            run.pending = None
            run.held = None
            run.rejected_this_step = 0
            run.other_steps_seen = 0
            run.last_other_step = None
            run.predicted = _predicted(run.ekf, values)
            run.sigmas = _sigmas(run.predicted if run.predicted is not None else run.ekf)
            self._send(t, values)
            start = self._clock()
            deadline = start + timeout
            next_send = start + period
            while True:
                now = self._clock()
                if run.pending is None and run.held is not None and (
                        now >= run.held_since + run.gate_wait or now >= deadline):
                    _nis, rows, z = run.held
                    run.pending, run.taken = (rows, z), (t + 1, rows, z)
                    run.held = None
                if run.pending is not None:
                    rows, z = run.pending
                    run.pending = None
                    return rows, z
                interrupted()
                if now >= deadline:
                    extra = ''
                    if run.other_steps_seen:
                        extra = (f'; {run.other_steps_seen} measurements of other steps, last '
                                 f'step {run.last_other_step} (is the robot reset and in '
                                 'lockstep?)')
                    raise LockstepTimeout(f'no valid measurement for step {t + 1} within '
                                          f'{timeout:g} s ({run.rejected_this_step} '
                                          f'rejected{extra})', step=t + 1)
                if now >= next_send:
                    self._send(t, values)
                    next_send = now + period
                wake = min(deadline, next_send, now + 0.05)
                if run.held is not None:
                    wake = min(wake, run.held_since + run.gate_wait)
                self._cond.wait(timeout=max(0.0, wake - now))

    def on_measurement(self, step: int, model: str, landmark_ids: Sequence[int],
                       values: Sequence[float], variances: Sequence[float],
                       kinds: Optional[Sequence[str]] = None) -> List[Rejection]:
        """Take a measurement from the robot (thread-safe; called by the subscription).

        ``kinds``: the kind of each value (``RangeMeasurement.kinds``; None or empty: the
        model's single kind), which finds its rows and its physical bounds.

        Returns
        -------
        list of Rejection
            The measurements this one made the link reject (itself, or a held gated one
            it superseded), for the owner to count by kind and report; empty when it was
            taken, held, a retransmitted copy of the one taken, or no execution runs.
        """
        with self._cond:
            run = self._run
            if run is None:
                return []
            expected = run.expected_step
            taken = run.taken if run.taken is not None and run.taken[0] == step else None
            if taken is None and step != expected:
                run.other_steps_seen += 1
                run.last_other_step = step
                kind = 'old step' if step < expected else 'future step'
                return [Rejection(kind, f'measurement of step {step} while step {expected} '
                                  f'is awaited ({kind})')]
            ekf, predicted, max_range, sigmas = run.ekf, run.predicted, run.max_range, run.sigmas
        rejection = None
        try:
            rows, z = ekf.check_measurement(model, landmark_ids, values, variances, kinds)
        except MeasurementError as exc:
            finite = np.all(np.isfinite(np.asarray(values, dtype=float)))
            rejection = Rejection('malformed' if finite else 'non-finite', str(exc))
        if rejection is None and taken is not None:
            if np.array_equal(rows, taken[1]) and np.array_equal(z, taken[2]):
                return []  # a retransmitted copy of the measurement taken
            rejection = Rejection('late', f'measurement of step {step}: another measurement '
                                  'of this step was taken already')
        if rejection is None:
            sig = sigmas[rows] if sigmas is not None else None
            row_kinds = ekf.observation.row_kinds[rows]
            bad = implausible(model, z, max_range, sig, kinds=row_kinds)
            if bad:
                rejection = Rejection(reason_kind(bad[0][1]),
                                      implausible_reason(model, landmark_ids, z, max_range, sig,
                                                         kinds=row_kinds))
        if rejection is not None:
            with self._cond:
                if self._run is run and run.expected_step == step:
                    run.rejected_this_step += 1
            return [rejection]
        nis, gated = _gate(predicted, rows, z)
        with self._cond:
            if self._run is not run or run.expected_step != step:
                return []
            if run.taken is not None and run.taken[0] == step:
                same = np.array_equal(rows, run.taken[1]) and np.array_equal(z, run.taken[2])
                return [] if same else [Rejection(
                    'late', f'measurement of step {step}: another measurement of this step '
                    'was taken already')]
            if not gated:
                run.pending, run.taken = (rows, z), (step, rows, z)
                superseded, run.held = run.held, None
                self._cond.notify_all()
                if superseded is None:
                    return []
                run.rejected_this_step += 1
                return [Rejection('gated', f'measurement of step {step}: NIS '
                                  f'{superseded[0]:.4g} failed the gate, superseded by one '
                                  'that passed')]
            gate_msg = f'measurement of step {step}: NIS {nis:.4g} failed the gate'
            if run.held is not None and np.array_equal(rows, run.held[1]) \
                    and np.array_equal(z, run.held[2]):
                return []  # a retransmitted copy of the held one
            if run.held is None:
                run.held, run.held_since = (nis, rows, z), self._clock()
                self._cond.notify_all()
                return []
            run.rejected_this_step += 1
            # Two different measurements of the step failed the gate (the robot's and an
            # impostor's, or a filter far off): no better one is to be expected, the one of
            # the lower NIS goes to the filter at once.
            run.held_since = -math.inf
            self._cond.notify_all()
            if nis < run.held[0]:
                old, run.held = run.held, (nis, rows, z)
                return [Rejection('gated', f'measurement of step {step}: NIS {old[0]:.4g} '
                                  f'failed the gate, superseded by one of NIS {nis:.4g}')]
            return [Rejection('gated', gate_msg + ' (a gated one of a lower NIS is held)')]


def _predicted(ekf: Any, u: Sequence[float]) -> Any:
    """Return a copy of ``ekf`` predicted with ``u`` (``None`` if the prediction fails).

    The gate of :func:`_gate` judges the measurements of the step against it, with the
    filter's own gate (:meth:`og_planner.core.estimation.ekf.BeliefEKF.update`).
    """
    if getattr(ekf, 'gate_probability', None) is None:
        return None
    try:
        trial = copy.deepcopy(ekf)
        trial.predict(u)
    except Exception:  # no screening then; the filter itself reports the failure
        return None
    return trial


def _sigmas(ekf: Any) -> Optional[np.ndarray]:
    """Return the noise standard deviations ``sqrt(R_ii)`` of every model row at ``ekf.x``."""
    try:
        return np.sqrt(np.clip(np.diag(ekf.observation.R(ekf.x)), 0.0, None))
    except Exception:  # no tolerance then: the exact physical bounds
        return None


def _gate(predicted: Any, rows: np.ndarray, z: np.ndarray) -> Tuple[float, bool]:
    """``(nis, gated)`` of a measurement under the predicted filter (no gate: not gated)."""
    if predicted is None:
        return float('nan'), False
    outcome = copy.deepcopy(predicted).update(z, rows)
    return outcome.nis, bool(outcome.gated)
