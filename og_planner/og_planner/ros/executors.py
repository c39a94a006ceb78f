"""The multi-threaded executor of the tracker, with a version-gated backport of an rclpy fix.

rclpy's ``MultiThreadedExecutor`` up to Jazzy's rclpy 7.1.8 submits every pending task — a
coroutine awaiting a future, such as an action server's ``get_result`` handler, which stays
pending for a whole execution — to its thread pool on *every* spin iteration, and returns
from waiting at once while such a task exists (ros2/rclpy#1452). The pool queue then fills
with no-op task runs, the spinning thread burns a core, and real callbacks (here: the
measurement subscription) wait behind them for seconds. Upstream fixed it (ros2/rclpy#1547
on rolling; on Jazzy the task scheduling was reworked by the backport ros2/rclpy#1560 in
rclpy 7.1.9, which yields a pending task only when the future it awaits is done).

:func:`multi_threaded_executor` is what nodes use: the stock ``MultiThreadedExecutor`` where
rclpy has the fix, and :class:`PacedMultiThreadedExecutor` — the backport — only where it
does not (:func:`needs_backport`: rclpy older than :data:`FIXED_IN`, with the 7.1 internals
the backport relies on). The backport is the one place in the project that touches rclpy's
private executor internals (``_spin_once_impl``, ``_futures``, ``_executor``, ``_guard``);
``og_planner/test/test_executors.py`` checks on the installed rclpy that the stock executor
still shows the bug wherever the gate applies the backport and no longer shows it where the
gate does not, so an rclpy upgrade that changes the behaviour fails that test instead of
breaking silently.
"""
from __future__ import annotations

import concurrent.futures
import importlib.metadata
import inspect
import time
from typing import Callable, Dict, Optional, Tuple, Union

from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import (ConditionReachedException, ExternalShutdownException,
                             MultiThreadedExecutor, ShutdownException, TimeoutException)
from rclpy.task import Task

#: The first rclpy release (Jazzy) whose ``MultiThreadedExecutor`` no longer re-queues
#: pending tasks on every spin (ros2/rclpy#1560, backport of #1469).
FIXED_IN: Tuple[int, int, int] = (7, 1, 9)

#: The private members of rclpy 7.1's ``MultiThreadedExecutor`` the backport relies on.
_INTERNALS = ('_futures', '_executor')


def rclpy_version() -> Optional[Tuple[int, ...]]:
    """Return the installed rclpy version as a tuple of ints, ``None`` when it is not known."""
    try:
        text = importlib.metadata.version('rclpy')
    except importlib.metadata.PackageNotFoundError:
        return None
    parts = []
    for piece in text.split('.'):
        digits = ''.join(ch for ch in piece if ch.isdigit())
        if not digits:
            break
        parts.append(int(digits))
    return tuple(parts) or None


def _has_backport_internals() -> bool:
    """Whether this rclpy's executor has the 7.1 structure the backport overrides."""
    try:
        init_source = inspect.getsource(MultiThreadedExecutor.__init__)
    except (OSError, TypeError):  # no source to check: do not override blindly
        return False
    return (callable(getattr(MultiThreadedExecutor, '_spin_once_impl', None))
            and all(f'self.{name} =' in init_source for name in _INTERNALS))


def needs_backport(version: Optional[Tuple[int, ...]] = None) -> bool:
    """Whether the installed rclpy needs :class:`PacedMultiThreadedExecutor`.

    Parameters
    ----------
    version : tuple of int, optional
        The rclpy version to judge; default: the installed one (:func:`rclpy_version`).

    Returns
    -------
    bool
        True for a 7.x rclpy older than :data:`FIXED_IN` whose executor has the internals
        the backport overrides; False otherwise (fixed, or a structure the backport does
        not know: then the stock executor is used).
    """
    version = rclpy_version() if version is None else version
    if version is None or version[0] != FIXED_IN[0] or tuple(version[:3]) >= FIXED_IN:
        return False
    return _has_backport_internals()


class PacedMultiThreadedExecutor(MultiThreadedExecutor):
    """Backport for rclpy < :data:`FIXED_IN`: one queued run per pending task, paced.

    A pending task is submitted again only once its previous run has finished, and at
    most once per ``task_poll_period`` seconds, so callbacks are served promptly and a
    waiting action does not burn a core. Use :func:`multi_threaded_executor` rather than
    this class directly.
    """

    def __init__(self, *args, task_poll_period: float = 0.001, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._task_poll_period = float(task_poll_period)
        self._submitted: Dict[Task, object] = {}

    def _spin_once_impl(self, timeout_sec: Optional[Union[float, object]] = None,
                        wait_condition: Callable[[], bool] = lambda: False) -> None:
        try:
            handler, entity, node = self.wait_for_ready_callbacks(
                timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException,
                ConditionReachedException):
            return
        if isinstance(handler, Task):
            previous = self._submitted.get(handler)
            if previous is not None and not previous.done():
                # Its last run is still queued or finishing: do not queue another; wait
                # for it a little, and if it is still not done come back at once (the
                # guard condition wakes the wait set) instead of blocking in it.
                concurrent.futures.wait([previous], timeout=self._task_poll_period)
                if not previous.done():
                    self._guard.trigger()
                    self._reap()
                    return
            elif previous is not None:
                # A pending task that already ran once: re-run it, paced.
                time.sleep(self._task_poll_period)
            self._submitted[handler] = self._executor.submit(handler)
        else:
            self._executor.submit(handler)
        self._futures.append(handler)
        self._reap()

    def _reap(self) -> None:
        for future in self._futures[:]:
            if future.done():
                self._futures.remove(future)
                try:
                    future.result()  # raise any exceptions
                except InvalidHandle:
                    # A handler that ran into the executor's shutdown (its guard condition
                    # destroyed), as rclpy skips destroyed entities; otherwise a real error.
                    if not self._is_shutdown:
                        raise
        for task in [t for t in self._submitted if t.done()]:
            del self._submitted[task]


def multi_threaded_executor(num_threads: Optional[int] = None, *,
                            context: Optional[Context] = None) -> MultiThreadedExecutor:
    """Make a multi-threaded executor without the pending-task flood of ros2/rclpy#1452.

    Parameters
    ----------
    num_threads : int, optional
        Size of the thread pool (rclpy's default when ``None``).
    context : rclpy.context.Context, optional
        The context of the executor.

    Returns
    -------
    rclpy.executors.MultiThreadedExecutor
        :class:`PacedMultiThreadedExecutor` where :func:`needs_backport`, else the stock one.
    """
    cls = PacedMultiThreadedExecutor if needs_backport() else MultiThreadedExecutor
    return cls(num_threads, context=context)
