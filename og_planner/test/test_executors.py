"""The tracker's executor: the rclpy#1452 backport, its version gate, and its behaviour."""
import inspect
import threading
import time

import pytest

pytest.importorskip('rclpy')

import rclpy
from rclpy.executors import Executor, MultiThreadedExecutor
from rclpy.task import Future
from std_msgs.msg import Int32

from og_planner.ros.executors import (
    FIXED_IN,
    PacedMultiThreadedExecutor,
    multi_threaded_executor,
    needs_backport,
    rclpy_version,
)


def test_gate_by_version():
    assert needs_backport((7, 1, 9)) is False
    assert needs_backport((8, 0, 0)) is False
    assert needs_backport((10, 0, 1)) is False
    if rclpy_version() is not None and rclpy_version()[:3] < FIXED_IN:
        assert needs_backport() is True
        assert needs_backport((7, 1, 5)) is True


def test_installed_rclpy_still_has_the_bug_the_gate_assumes():
    """Fails when the installed rclpy's executor changes under the gate: revisit then.

    The bug (ros2/rclpy#1452): ``_wait_for_ready_callbacks`` yields every pending task that
    is not executing right now — also one whose previous run is still queued in the pool —
    and ``MultiThreadedExecutor._spin_once_impl`` submits whatever it gets, with no check.
    """
    wait_source = inspect.getsource(Executor._wait_for_ready_callbacks)
    spin_source = inspect.getsource(MultiThreadedExecutor._spin_once_impl)
    buggy = ('not task.executing() and not task.done()' in ' '.join(wait_source.split())
             and 'self._executor.submit(handler)' in spin_source
             and 'executing' not in spin_source)
    assert buggy == needs_backport(), (
        f'rclpy {rclpy_version()}: the stock executor {"still has" if buggy else "no longer has"}'
        f' the pending-task flood but the gate says needs_backport() = {needs_backport()}; '
        'update og_planner.ros.executors.FIXED_IN')


def test_factory_picks_by_gate(ros_context):
    executor = multi_threaded_executor(2, context=ros_context)
    try:
        assert isinstance(executor, MultiThreadedExecutor)
        assert isinstance(executor, PacedMultiThreadedExecutor) == needs_backport()
    finally:
        executor.shutdown(timeout_sec=1.0)


def test_pending_task_completes_and_subscription_is_served(ros_context):
    node = rclpy.create_node('paced_executor_test', context=ros_context)
    executor = PacedMultiThreadedExecutor(num_threads=3, context=ros_context)
    executor.add_node(node)
    received = []
    gate = Future(executor=executor)
    node.create_subscription(Int32, 'numbers', lambda m: received.append(m.data), 50)
    pub = node.create_publisher(Int32, 'numbers', 50)

    async def waiter():
        # Pending for a while: what an action server's get_result handler does.
        return (await gate) + 1

    task = executor.create_task(waiter)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'no match'
            time.sleep(0.01)
        for i in range(20):
            pub.publish(Int32(data=i))
        while len(received) < 20:
            assert time.monotonic() < deadline, f'only {len(received)} of 20 while a task waits'
            time.sleep(0.01)
        assert not task.done()
        # at most one queued run of the waiting task (finished runs may await their reaping)
        assert sum(not f.done() for f in executor._submitted.values()) <= 1
        # Completed from an executor callback (as an action server completes a result
        # future); the timer also keeps waking the executor, as a live node's events do.
        node.create_timer(0.05, lambda: gate.done() or gate.set_result(41))
        while not task.done():
            assert time.monotonic() < deadline, 'the pending task never completed'
            time.sleep(0.01)
        assert task.result() == 42
        assert received == list(range(20))
    finally:
        executor.shutdown(timeout_sec=2.0)
        thread.join(timeout=2.0)
        node.destroy_node()
