"""An rclpy action client that is safe to use while its executor spins in another thread.

rclpy 7.1's :class:`rclpy.action.ActionClient` sends a request (``send_goal_async``, a goal
handle's ``get_result_async`` and ``cancel_goal_async``) and only then files the request's
future under its sequence number, holding no lock. When the client's executor spins in
another thread (the tests' usual set-up: a ``SingleThreadedExecutor`` or a
``MultiThreadedExecutor`` in a thread, the test asserting in its own), a response that thread
takes and handles in between finds no future: rclpy logs "Ignoring unexpected goal response"
and the future never completes (seen: a tracker test's goal unanswered for 30 s under load).

:class:`LockedActionClient` closes the window with one lock: a request holds it from the send
to the filed future, and the handling of taken responses (:meth:`execute`, run by the
spinning thread or its pool) takes it before it looks a response up. A response can only be
taken after its request was sent, so by the time its handling holds the lock the future is
filed. Every test that makes action requests uses this class, whatever its executor (a test
that spins in its own thread does not need it, but gets the same client).
"""
import threading

from rclpy.action import ActionClient


class LockedActionClient(ActionClient):
    """:class:`rclpy.action.ActionClient` whose requests and response handling share a lock.

    Same constructor and API as rclpy's client. Requests may be made from any thread while
    an executor spins the client's node in another: none of their responses is dropped.
    """

    def __init__(self, *args, **kwargs) -> None:
        # Before the base class: its constructor adds the client to the node (waitable).
        self._request_lock = threading.RLock()
        super().__init__(*args, **kwargs)

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        """Send a goal (rclpy's ``send_goal_async``) with its future filed under the lock."""
        with self._request_lock:
            return super().send_goal_async(goal, feedback_callback=feedback_callback,
                                           goal_uuid=goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        # Called by ClientGoalHandle.cancel_goal_async.
        with self._request_lock:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        # Called by ClientGoalHandle.get_result_async.
        with self._request_lock:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        """Handle taken responses once no request is between its send and its filed future."""
        with self._request_lock:
            pass
        await super().execute(taken_data)
