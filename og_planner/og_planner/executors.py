"""A multi-threaded executor that does not flood its thread pool with pending tasks.

rclpy's ``MultiThreadedExecutor`` (Jazzy, rclpy 7.1) submits every pending task — a
coroutine awaiting a future, such as an action server's ``get_result`` handler, which
stays pending for a whole execution — to its thread pool on *every* spin iteration, and
returns from waiting at once while such a task exists (ros2/rclpy#1452, fixed upstream in
ros2/rclpy#1547 after Jazzy's wheels). The pool queue then fills with no-op task runs and
real callbacks (here: the measurement subscription) wait behind them for seconds. This
executor submits a pending task again only once its previous run has finished, and paces
those re-runs (at most one per task per ``task_poll_period``), so callbacks are served
promptly and a waiting action does not burn a core.
"""
from __future__ import annotations

import concurrent.futures
import time
from typing import Callable, Dict, Optional, Union

from rclpy.executors import (ConditionReachedException, ExternalShutdownException,
                             MultiThreadedExecutor, ShutdownException, TimeoutException)
from rclpy.task import Task


class PacedMultiThreadedExecutor(MultiThreadedExecutor):
    """``MultiThreadedExecutor`` with one queued run per pending task, paced."""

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
                future.result()  # raise any exceptions
        for task in [t for t in self._submitted if t.done()]:
            del self._submitted[task]
