"""PacedMultiThreadedExecutor: pending tasks still complete, callbacks keep flowing."""
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.task import Future  # noqa: E402
from std_msgs.msg import Int32  # noqa: E402

from og_planner.executors import PacedMultiThreadedExecutor  # noqa: E402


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
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'no match'
            time.sleep(0.01)
        for i in range(20):
            pub.publish(Int32(data=i))
        while len(received) < 20:
            assert time.monotonic() < deadline, f'only {len(received)} of 20 while a task waits'
            time.sleep(0.01)
        assert not task.done()
        assert len(executor._submitted) <= 1  # at most one queued run of the waiting task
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
