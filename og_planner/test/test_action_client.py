"""The tests' action client (``action_client.LockedActionClient``) against rclpy's race.

rclpy files a request's future after sending the request; a response taken by the spinning
thread in between is dropped. The test makes that window certain: the client's handle is
wrapped so that a send returns only once the spinning thread has taken the response. The
locked client still completes every future (goal, result, cancel); rclpy's plain client
would log "Ignoring unexpected goal response" and never answer.
"""
import threading

import pytest

pytest.importorskip('og_interfaces_msgs.action')

from rclpy.action import ActionServer, CancelResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor

from og_interfaces_msgs.action import Execute
from og_planner.ros.processes import wait_until

from action_client import LockedActionClient

WAIT = 30.0


class _LateFilingHandle:
    """The client's rcl handle; a send returns only after its response was taken."""

    def __init__(self, handle) -> None:
        self._handle = handle
        self.taken = {'goal': threading.Event(), 'result': threading.Event(),
                      'cancel': threading.Event()}

    def __getattr__(self, name):
        return getattr(self._handle, name)

    def __enter__(self):
        return self._handle.__enter__()

    def __exit__(self, *exc):
        return self._handle.__exit__(*exc)

    def _send(self, kind, request):
        self.taken[kind].clear()
        sequence = getattr(self._handle, f'send_{kind}_request')(request)
        assert self.taken[kind].wait(WAIT), f'the {kind} response was not taken'
        return sequence

    def _take(self, kind, response_type):
        taken = getattr(self._handle, f'take_{kind}_response')(response_type)
        if all(taken):
            self.taken[kind].set()
        return taken

    def send_goal_request(self, request):
        return self._send('goal', request)

    def send_result_request(self, request):
        return self._send('result', request)

    def send_cancel_request(self, request):
        return self._send('cancel', request)

    def take_goal_response(self, response_type):
        return self._take('goal', response_type)

    def take_result_response(self, response_type):
        return self._take('result', response_type)

    def take_cancel_response(self, response_type):
        return self._take('cancel', response_type)


def _spun(node, context):
    executor = MultiThreadedExecutor(num_threads=4, context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    return executor, thread


def _done(future, what):
    wait_until(future.done, WAIT, interval=0.01, what=what)
    return future.result()


def test_responses_taken_before_the_future_is_filed_are_not_lost(ros_context):
    import rclpy

    release = threading.Event()

    def run(goal_handle):
        release.wait(WAIT)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.succeed()
        return Execute.Result(success=True, message='done')

    server_node = rclpy.create_node('locked_client_server', context=ros_context)
    client_node = rclpy.create_node('locked_client_client', context=ros_context)
    server = ActionServer(server_node, Execute, 'execute', execute_callback=run,
                          cancel_callback=lambda _request: CancelResponse.ACCEPT,
                          callback_group=ReentrantCallbackGroup())
    # A reentrant group on a pool: a status message handled in the window (its handling
    # waits for the lock that the stalled send holds) does not keep the response untaken.
    client = LockedActionClient(client_node, Execute, 'execute',
                                callback_group=ReentrantCallbackGroup())
    handle = _LateFilingHandle(client._client_handle)
    client._client_handle = handle
    # The server blocks in its execute callback until released: it runs on a pool too.
    spinners = [_spun(server_node, ros_context), _spun(client_node, ros_context)]
    try:
        assert client.wait_for_server(timeout_sec=WAIT)
        goal = _done(client.send_goal_async(Execute.Goal()), 'the goal response')
        assert goal.accepted
        assert handle.taken['goal'].is_set()
        release.set()  # the result response comes once the goal is done
        result = goal.get_result_async()
        assert _done(result, 'the result').result.message == 'done'
        assert handle.taken['result'].is_set()

        release.clear()
        second = _done(client.send_goal_async(Execute.Goal()), 'the second goal response')
        assert second.accepted
        cancel = _done(second.cancel_goal_async(), 'the cancel response')
        assert handle.taken['cancel'].is_set()
        assert len(cancel.goals_canceling) == 1
        release.set()
    finally:
        release.set()
        for executor, thread in spinners:
            executor.shutdown(timeout_sec=2.0)
            thread.join(timeout=2.0)
        client._client_handle = handle._handle
        client.destroy()
        server.destroy()
        client_node.destroy_node()
        server_node.destroy_node()
