"""Benchmark of the ROS graph (issue 4 targets), side by side in one run.

* Plan-service round-trip overhead: client wall time of a ``plan`` call minus the solve
  time the planner reports, median over repeated T-LQG requests (target ≤ 5 ms).
* Closed-loop lockstep execution rate across the three processes: steps per second of
  an ``execute`` action on a long plan (K = 200, target ≥ 200 steps/s), and on the paper's
  K = 7 plan including the per-goal overhead (reset + goal handshake + result).

Prints figures and ratios; not a test. Run: ``make bench`` (or ``python bench/bench_graph.py``
inside ``scripts/env.sh``).
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from og_planner.core.models.scenarios import load_scenario
from og_planner.demo.graph import DemoGraph


def main() -> int:
    repeats = 40
    with tempfile.TemporaryDirectory() as tmp, \
            DemoGraph.for_problem(load_scenario('paper_range_squared'), Path(tmp)) as graph:
        from og_interfaces_msgs.srv import Plan

        client = graph.client
        client.plan('tlqg')  # warm-up
        walls, solves, overheads = [], [], []
        for _ in range(repeats):
            start = time.perf_counter()
            response = client.plan('tlqg')
            wall = time.perf_counter() - start
            walls.append(wall)
            solves.append(response.solve_time)
            overheads.append(wall - response.solve_time)
        med = statistics.median(overheads)
        print(f'plan service, T-LQG on paper_range_squared, {repeats} calls:')
        print(f'  round trip median {1e3 * statistics.median(walls):7.2f} ms, solve median '
              f'{1e3 * statistics.median(solves):7.2f} ms, overhead median {1e3 * med:6.2f} ms '
              f'(p90 {1e3 * sorted(overheads)[int(0.9 * repeats)]:6.2f} ms)  '
              f'target <= 5 ms: {"met" if med <= 5e-3 else "MISSED"} (ratio {med / 5e-3:.2f})')

        for horizon in (7, 200):
            request = Plan.Request(objective='initial')
            if horizon != 7:
                request.problem.horizon = horizon
            response = client._wait(client.plan_client.call_async(request), 'plan')
            assert response.success, response.message
            rates = []
            for seed in range(5):
                client.reset(seed)
                start = time.perf_counter()
                result = client.execute(response.trajectory)
                wall = time.perf_counter() - start
                assert result.success, result.message
                rates.append(horizon / wall)
            rate = statistics.median(rates)
            print(f'lockstep execution, K = {horizon:3d} '
                  f'({"incl. per-goal overhead" if horizon == 7 else "long plan"}): '
                  f'median {rate:7.1f} steps/s over {len(rates)} runs  '
                  f'target >= 200 steps/s: {"met" if rate >= 200 else "MISSED"} '
                  f'(ratio {rate / 200:.2f})')
        if graph.dead():
            print(f'nodes died: {graph.dead()}\n{graph.logs()}')
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
