"""The tracker's side of the lockstep link: one command out, the matching measurement in.

The lockstep protocol of ``docs/ARCHITECTURE.md``, step ``t`` of an execution::

    publish ControlCommand(step=t)                       (the caller's publisher)
    wait for RangeMeasurement(step=t+1)                  (the caller's subscription
                                                          calls on_measurement)
    retransmit the same command every retransmit_period s while none arrived

:class:`LockstepLink` does the step matching, the retransmission and the wait; it checks
each measurement of the expected step with the execution's filter
(:meth:`og_planner.core.ekf.BeliefEKF.check_measurement`) and hands the first valid one to
the waiting :meth:`LockstepLink.exchange`. Measurements of other steps are counted (a
robot not reset or out of lockstep), retransmitted copies of an accepted one are dropped.
Before the first command, :meth:`LockstepLink.wait_ready` waits for the readiness
handshake (:func:`missing_for_ready`). It holds no ROS entity: the node injects the command
publisher as a callable and shares its condition variable, so that cancel and shutdown
requests wake the wait. No rclpy import.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.ekf import MeasurementError

__all__ = ['Abort', 'LockstepLink', 'LockstepTimeout', 'missing_for_ready']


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


@dataclass
class _Run:
    """State of the execution in progress, shared with the measurement callback."""

    ekf: Any
    horizon: int
    expected_step: int = 0
    pending: Optional[Tuple[np.ndarray, np.ndarray]] = None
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

    def start(self, ekf: Any, horizon: int) -> None:
        """Begin an execution: measurements are checked with ``ekf`` from now on."""
        with self._cond:
            self._run = _Run(ekf=ekf, horizon=horizon)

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

        Returns
        -------
        The response (``future.result()``).

        Raises
        ------
        LockstepTimeout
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
                raise LockstepTimeout(f'reset_robot did not answer within {timeout:g} s')
        return future.result()

    def exchange(self, t: int, values: Sequence[float], timeout: float, period: float,
                 interrupted: Callable[[], None]) -> Tuple[np.ndarray, np.ndarray]:
        """Send the command of step ``t``; return the checked measurement of step ``t + 1``.

        Parameters
        ----------
        t : int
            The step of the command.
        values : sequence of float
            The control ``u_t``.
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
            As :meth:`og_planner.core.ekf.BeliefEKF.check_measurement` returns them.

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
            run.rejected_this_step = 0
            run.other_steps_seen = 0
            run.last_other_step = None
            self._send(t, values)
            start = self._clock()
            deadline = start + timeout
            next_send = start + period
            while True:
                if run.pending is not None:
                    rows, z = run.pending
                    run.pending = None
                    return rows, z
                interrupted()
                now = self._clock()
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
                self._cond.wait(timeout=max(0.0, min(deadline, next_send, now + 0.05) - now))

    def on_measurement(self, step: int, model: str, landmark_ids: Sequence[int],
                       values: Sequence[float], variances: Sequence[float]
                       ) -> Optional[MeasurementError]:
        """Take a measurement from the robot (thread-safe; called by the subscription).

        Returns
        -------
        MeasurementError or None
            Why a measurement of the expected step was rejected (for the owner to count
            and report); ``None`` when it was accepted or not the one waited for.
        """
        with self._cond:
            run = self._run
            if run is None:
                return None
            if step != run.expected_step:
                run.other_steps_seen += 1
                run.last_other_step = step
                return None
            if run.pending is not None:
                return None  # a retransmitted copy of the measurement already accepted
            ekf = run.ekf
        try:
            rows, z = ekf.check_measurement(model, landmark_ids, values, variances)
        except MeasurementError as exc:
            with self._cond:
                if self._run is run:
                    run.rejected_this_step += 1
            return exc
        with self._cond:
            if self._run is run and run.expected_step == step and run.pending is None:
                run.pending = (rows, z)
                self._cond.notify_all()
        return None
