#!/usr/bin/env python3
"""Benchmark: planning with obstacles against planning without them on the same room (issue 18).

Target: planning with the obstacle chance constraints
(:mod:`og_planner.core.planning.obstacle_constraints`) costs at most 3x planning without
them, on the same problem from the same initial path.

The room: 4 x 4 m, split at x = 2 by a wall (0.1 m thick) with a 1 m door at
y in (1.5, 2.5), a pillar (disc, radius 0.25 m) in the first half, 3 range beacons
(``distance_coeff`` 0.05), the robot (radius 0.1 m) from (0.7, 3.2) to (3.3, 0.8), K = 20,
``r_u`` 0.5 (1.2 for the unicycle, whose turns need it), with
``delta = 0.05``; the initial path runs through the door (strictly feasible, so the
single integrator's objectives start in the interior point).  The obstacle-free problem
is the same room with ``obstacles = []`` (its plan cuts through the wall).

Printed per model (single integrator, unicycle) and objective (``tlqg``, ``lin_aware``):
status, iterations and the median wall time of ``--repeat`` solves without and with the
obstacles, the ratio, and the plan's smallest obstacle margin and largest per-step
collision bound.

Run::

    python bench/bench_obstacles.py [--horizon 20] [--repeat 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import statistics
import time
from pathlib import Path

import numpy as np

from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.optimizer import PlanSettings, plan

# the room is the tests' (og_planner/test/test_obstacle_planning.py): the benchmark times
# the problem the tests check
_TESTS = Path(__file__).resolve().parents[1] / "og_planner" / "test" / "test_obstacle_planning.py"
_spec = importlib.util.spec_from_file_location("test_obstacle_planning", _TESTS)
_room_module = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_room_module)


def room(motion: str, K: int) -> PlanningProblem:
    """Return the tests' room (the guess through the door; the unicycle heads along leg 1)."""
    return _room_module.room(motion, K)


def timed(problem: PlanningProblem, objective: str, repeat: int):
    """Return the last result and the median wall time of ``repeat`` solves."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = plan(problem, PlanSettings(objective=objective))
        times.append(time.perf_counter() - t0)
    return result, statistics.median(times)


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"room, K = {args.horizon}, median of {args.repeat}")
    print(f"{'model':<18} {'objective':<10} {'free: status':>18} {'it':>4} {'s':>7} "
          f"{'walls: status':>18} {'it':>4} {'s':>7} {'ratio':>6} {'margin':>9} "
          f"{'max bound':>9}")
    for motion in ("single_integrator", "unicycle"):
        walls = room(motion, args.horizon)
        free = dataclasses.replace(walls, obstacles=())
        for objective in ("tlqg", "lin_aware"):
            a, ta = timed(free, objective, args.repeat)
            b, tb = timed(walls, objective, args.repeat)
            print(f"{motion:<18} {objective:<10} {a.status:>18} {a.iterations:>4} {ta:7.3f} "
                  f"{b.status:>18} {b.iterations:>4} {tb:7.3f} {tb / ta:6.2f} "
                  f"{b.obstacle_margin:9.2e} {float(np.max(b.collision_bound)):9.4f}")


if __name__ == "__main__":
    main()
