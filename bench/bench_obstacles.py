#!/usr/bin/env python3
"""Benchmark: planning with obstacles against planning without them on the same room (issue 18).

Target: planning with the obstacle chance constraints
(:mod:`og_planner.core.planning.obstacle_constraints`) costs at most 3x planning without
them, on the same problem from the same initial path.

The room: 4 x 4 m, split at x = 2 by a wall (0.1 m thick) with a 1 m door at
y in (1.5, 2.5), a pillar (disc, radius 0.25 m) in the first half, 3 range beacons
(``distance_coeff`` 0.05), the robot (radius 0.1 m) from (0.7, 3.2) to (3.3, 0.8) with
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
import statistics
import time

import numpy as np

from og_planner.core.models.obstacles import Disc, wall
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.optimizer import PlanSettings, plan

START, GOAL = np.array([0.7, 3.2]), np.array([3.3, 0.8])
WAYPOINTS = np.array([START, [1.5, 2.0], [2.5, 2.0], GOAL])
OBSTACLES = (wall([2.0, 0.0], [2.0, 1.5], 0.1), wall([2.0, 2.5], [2.0, 4.0], 0.1),
             Disc([1.0, 1.7], 0.25))


def room(motion: str, K: int) -> PlanningProblem:
    """Return the room with the guess through the door (the unicycle heads along leg 1)."""
    seg = np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    s = np.linspace(0.0, seg.sum(), K + 1)
    pts = np.column_stack([np.interp(s, cum, WAYPOINTS[:, i]) for i in range(2)])
    d = np.diff(pts, axis=0)
    if motion == "unicycle":
        heading = np.arctan2(d[:, 1], d[:, 0])
        U = np.column_stack([np.linalg.norm(d, axis=1), np.r_[np.diff(heading), 0.0]])
        start, n = np.r_[START, heading[0]], 3
    else:
        U, start, n = d, START, 2
    return PlanningProblem(
        start_mean=start, initial_covariance=np.diag([0.0025, 0.0025, 0.002][:n]),
        goal=GOAL, goal_radius=0.1, horizon=K, control_bound=1.2,
        control_weight=0.1 * np.eye(2), process_noise=0.0005 * np.eye(n),
        measurement_noise=0.01, motion_model=motion, observation_model="range",
        landmarks=np.array([[1.0, 1.0], [3.0, 3.0], [0.5, 2.0]]), distance_coeff=0.05,
        initial_controls=U, obstacles=OBSTACLES, robot_radius=0.1,
        collision_probability=0.05).validate()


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
