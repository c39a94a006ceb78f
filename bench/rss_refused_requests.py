#!/usr/bin/env python3
"""Resident memory of planner_node over N refused Plan requests (a measurement, not a test).

Starts the installed ``planner_node`` (:func:`og_planner.ros.processes.start_node`, its own
leased domain), sends N requests that are refused (8 in flight at a time: the service
queue keeps 10), and prints the node's VmRSS every N/10 requests, the length of the
response message and the size of the node's output.

Kinds of request: ``cov`` (a 3-value initial_covariance: a short message), ``guess``
(a 1000-value initial_guess with a NaN), ``big`` (a 10^4-value one).

Usage (inside ``scripts/env.sh``)::

    python bench/rss_refused_requests.py [N] [cov|guess|big] [extra ros args...]

e.g. ``... 2000 big --disable-rosout-logs`` to see what the /rosout publisher keeps
(Jazzy's rcl rosout QoS: reliable, transient-local, depth 1000, lifespan 10 s: the
history holds the last 1000 log messages, so an unbounded log text grows the node by
1000 x its size).
"""
from __future__ import annotations

import os
import sys
import tempfile
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from og_interfaces_msgs.srv import Plan
from og_planner.ros.processes import allocate_domain_id, start_node, wait_until

IN_FLIGHT = 8


def rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith('VmRSS'):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError('no VmRSS')


def make_request(kind: str) -> Plan.Request:
    request = Plan.Request()
    if kind == 'guess':
        request.initial_guess = [float('nan')] + [0.1] * 999
    elif kind == 'big':
        request.initial_guess = [float('nan')] + [0.1] * 9999
    elif kind == 'cov':
        request.problem.initial_covariance = [0.1, 0.0, 0.1]
    else:
        raise SystemExit(f'unknown kind {kind!r}: cov, guess or big')
    return request


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
    kind = sys.argv[2] if len(sys.argv) > 2 else 'cov'
    extra = sys.argv[3:]
    request = make_request(kind)
    log_path = os.path.join(tempfile.mkdtemp(prefix='rss_planner_'), 'planner.log')
    with allocate_domain_id() as lease:
        proc = start_node('og_planner', 'planner_node', lease.domain_id,
                          ['--ros-args'] + extra, log_path=log_path)
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        node = None
        try:
            wait_until(lambda: 'ready' in proc.output() or not proc.running(), 30,
                       what='planner_node ready')
            node = rclpy.create_node('rss_client', context=context)
            client = node.create_client(Plan, 'plan')
            assert client.wait_for_service(timeout_sec=20)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            samples = [(0, rss_mb(proc.pid))]
            message = ''
            done = 0
            t0 = time.monotonic()
            while done < n:
                futures = [client.call_async(request) for _ in range(IN_FLIGHT)]
                deadline = time.monotonic() + 60
                while not all(f.done() for f in futures) and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.1)
                assert all(f.done() for f in futures), 'requests unanswered'
                message = futures[-1].result().message
                done += IN_FLIGHT
                if done % max(1, n // 10) < IN_FLIGHT:
                    samples.append((done, rss_mb(proc.pid)))
            print(f'kind={kind} N={done}: response message {len(message)} chars: '
                  f'{message[:120]!r}')
            print('RSS [MB]: ' + ' '.join(f'{i}:{m:.1f}' for i, m in samples)
                  + f' ({time.monotonic() - t0:.1f} s)')
            print(f'node output: {os.path.getsize(log_path)} bytes')
        finally:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
            proc.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
