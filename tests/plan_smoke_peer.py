"""A server or client process for the cross-process smoke test of the Plan service type.

``python plan_smoke_peer.py server`` serves ``plan`` with a fixed, recognizable answer;
``python plan_smoke_peer.py client`` calls it once and prints the answer as JSON. Both exit
within their deadlines. Only the interface and the transport are under test here.
"""
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from og_interfaces_msgs.msg import BeliefState
from og_interfaces_msgs.srv import Plan


def serve(deadline: float) -> int:
    node = rclpy.create_node('plan_smoke_server')

    def handle(request: Plan.Request, response: Plan.Response) -> Plan.Response:
        response.success = True
        response.message = f'echo {request.objective} K={request.problem.horizon}'
        response.solver_status = 'converged'
        response.iterations = len(request.initial_guess)
        response.trajectory.objective = request.objective
        response.trajectory.beliefs = [BeliefState(step=t, mean=[float(t), -float(t)],
                                                   covariance=[1.0, 0.0, 0.0, 1.0])
                                       for t in range(request.problem.horizon + 1)]
        return response

    node.create_service(Plan, 'plan', handle)
    print('ready', flush=True)
    end = time.monotonic() + deadline
    try:
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def call(deadline: float) -> int:
    node = rclpy.create_node('plan_smoke_client')
    client = node.create_client(Plan, 'plan')
    if not client.wait_for_service(timeout_sec=deadline):
        print(json.dumps({'error': 'service not available'}), flush=True)
        return 3
    request = Plan.Request(objective='tlqg', initial_guess=[0.0] * 14)
    request.problem.horizon = 7
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=deadline)
    if not future.done():
        print(json.dumps({'error': 'no response'}), flush=True)
        return 4
    resp = future.result()
    print(json.dumps({'success': resp.success, 'message': resp.message,
                      'iterations': resp.iterations, 'status': resp.solver_status,
                      'beliefs': [list(b.mean) for b in resp.trajectory.beliefs]}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    rclpy.init()
    role, seconds = sys.argv[1], float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    sys.exit(serve(seconds) if role == 'server' else call(seconds))
