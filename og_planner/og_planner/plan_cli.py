"""``og-plan``: plan a bundled scenario (paper or diff-drive) or a problem file without ROS.

For the initial path and each requested objective (Problems 2/3 of the
paper, and ``lin_aware``: :mod:`og_planner.core.planning.lin_aware`) it prints
``sum_{t=1}^K tr P^+_t`` (nominal linearization), ``tr P^+_t`` per step, the six OG
measures (Section II-A), status, iterations and solve time; for ``lin_aware`` also
its own planned ``sum tr P^+`` (the covariance it promises).

A problem with obstacles (its ``obstacles``, ``robot_radius``, ``collision_probability``;
:mod:`og_planner.core.models.obstacles`) is printed with them: the table lists the
obstacles and gives each plan's smallest clearance ``min_{t=1..K} (signed distance of x^p_t
to the nearest obstacle) - r`` (negative: the planned mean path is in collision) and, for an
optimized plan, its chance constraints (``obstacle_margin``, the largest per-step
``collision_bound`` against ``delta``: :class:`~og_planner.core.planning.plan_result.PlanResult`);
the JSON document has the obstacles in ``definition`` and each row a ``min_clearance``
(the initial path's computed here). The output of an obstacle-free problem is unchanged.

Examples
--------
::

    og-plan                                   # paper_range_squared, T-LQG
    og-plan paper_range --objective tlqg og --measure condition_number det_inv
    og-plan my_problem.yaml --json
    og-plan diff_drive_range_bearing --objective tlqg --json   # the unicycle, range + bearing

Exit codes: 0 success (every requested solve converged), 1 some solve did
not converge, 2 bad input (one-line message on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from og_planner.cli_errors import OneLineParser, write_stdout
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.obstacles import Disc
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.planning.gramian import DEFAULT_MEASURE, MEASURES, check_measure
from og_planner.core.planning.objectives import GRAMIAN_OBJECTIVES, OBJECTIVES, check_objective
from og_planner.core.planning.plan_result import PlanResult, evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.models.scenarios import SCENARIOS, load_scenario

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """Build the ``og-plan`` argument parser."""
    p = OneLineParser(
        prog="og-plan",
        description="Plan with T-LQG (Problem 3) or OG/SFIM measures (Problem 2) on a bundled "
        "scenario (the paper's or the diff-drive robot's) or a YAML/JSON problem file; no ROS "
        "needed.",
    )
    p.add_argument(
        "problem",
        nargs="?",
        default="paper_range_squared",
        help=f"scenario name {SCENARIOS}, a scenario-library name (og-scenarios list) or"
        " path to a YAML/JSON problem (default paper_range_squared)",
    )
    p.add_argument("--objective", nargs="+", default=["tlqg"], metavar="OBJ",
                   help=f"objectives to solve, from {OBJECTIVES} (default tlqg)")
    p.add_argument("--measure", nargs="+", default=None, metavar="M",
                   help=f"Gramian measures for og/sfim, from {MEASURES} (default condition_number)")
    p.add_argument("--max-iterations", type=int, default=200,
                   help="iteration limit of each solver run: the interior point (T-LQG, single "
                   "integrator), then SLSQP if it continues from there (default 200)")
    p.add_argument("--time-limit", type=float, default=None,
                   help="wall-clock limit per solve in seconds")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of tables")
    p.add_argument("--list", action="store_true", help="list bundled scenarios and exit")
    return p


def _row(label: str, res: PlanResult, problem: PlanningProblem) -> Dict[str, Any]:
    d = res.to_dict()
    d["label"] = label
    if problem.obstacles and res.states is not None and d.get("min_clearance") is None:
        # An evaluated path (the planner's results carry their own, the same definition).
        d["min_clearance"] = min_clearance(problem, res.states)
    return d


def min_clearance(problem: PlanningProblem, states: Any) -> float:
    """Return ``min_{t=1..K}`` clearance of the planned means ``states`` (K + 1, n) [m].

    The clearance of a point is its signed distance to the nearest obstacle minus the
    robot's radius (:meth:`~og_planner.core.models.obstacles.ObstacleMap.clearance`); the
    definition of :attr:`~og_planner.core.planning.plan_result.PlanResult.min_clearance`.
    """
    return float(np.min(problem.obstacle_map().clearance(np.asarray(states)[1:, :2])))


def _fmt_obstacles(problem: PlanningProblem) -> List[str]:
    """Return the table's lines of a problem's obstacles (none without obstacles)."""
    if not problem.obstacles:
        return []
    lines = [f"obstacles: {len(problem.obstacles)} (robot radius {problem.robot_radius:g} m, "
             f"collision probability {problem.collision_probability:g} per step)"]
    for i, o in enumerate(problem.obstacles):
        if isinstance(o, Disc):
            lines.append(f"   [{i}] disc centre ({o.center[0]:g}, {o.center[1]:g}) "
                         f"radius {o.radius:g}")
        else:
            corners = " ".join(f"({x:g}, {y:g})" for x, y in o.vertices)
            lines.append(f"   [{i}] polygon {corners}")
    return lines


def _fmt_table(problem: PlanningProblem, problem_name: str, rows: List[Dict[str, Any]]) -> str:
    lines = [f"problem: {problem_name}"] + _fmt_obstacles(problem)
    for r in rows:
        lines.append("")
        lines.append(f"== {r['label']}")
        lines.append(
            f"   status {r['status']}  iterations {r['iterations']}"
            f"  solve time {r['solve_time'] * 1e3:.2f} ms"
            + (f"  ({r['message']})" if r["status"] not in ("converged", "evaluated") else "")
        )
        st = r["sum_trace"]
        lines.append(f"   sum tr P+ (t=1..K) = {st:.6g}" if st is not None
                     else "   sum tr P+ = n/a")
        if r.get("min_clearance") is not None:
            lines.append(f"   min clearance of the planned means = {r['min_clearance']:.4g} m"
                         + (" (in collision)" if r["min_clearance"] < 0 else ""))
        if r.get("collision_bound"):
            bound = max(v for v in r["collision_bound"] if v is not None)
            lines.append(f"   chance constraints: margin {r['obstacle_margin']:.4g} m, planned "
                         f"collision probability <= {bound:.3g} per step (delta "
                         f"{r['collision_probability']:g})")
        if r.get("planned_sum_trace") is not None:
            lines.append(f"   planned sum tr P+ ({r['objective']}, {r['construction']}/"
                         f"{r['quadrature']}) = {r['planned_sum_trace']:.6g}")
        if r["objective"] != "tlqg" or r["status"] != "evaluated":
            ov = r["objective_value"]
            lines.append(f"   objective ({r['objective']}"
                         f"{'/' + r['measure'] if r['measure'] else ''}) = "
                         + (f"{ov:.6g}" if ov is not None else "n/a"))
        tr = r["trace_per_step"]
        lines.append("   tr P+_t (t=0..K): " + " ".join(f"{v:.4g}" for v in tr))
        ms = r["measures"]
        lines.append("   OG measures: " + "  ".join(
            f"{k}={ms[k]:.4g}" if ms.get(k) is not None else f"{k}=n/a" for k in MEASURES))
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``og-plan`` (``og_planner.plan_cli:main``).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code (0 ok, 1 a solve did not converge, 2 bad input).
    """
    args = build_parser().parse_args(argv)
    if args.list:
        print("\n".join(SCENARIOS))
        return 0
    try:
        for o in args.objective:
            check_objective(o)
        measures = [check_measure(m) for m in (args.measure or [DEFAULT_MEASURE])]
        problem = load_scenario(args.problem)
        U0 = problem.initial_guess()
        init = evaluate(problem, U0)
        rows = [_row("initial path" + ("" if problem.initial_controls is not None
                                       else " (straight line)"), init, problem)]
        ok = True
        for obj in args.objective:
            for m in (measures if obj in GRAMIAN_OBJECTIVES else [None]):
                res = plan(problem, PlanSettings(obj, m, max_iterations=args.max_iterations,
                                                 time_limit=args.time_limit))
                ok = ok and res.success
                rows.append(_row(obj if m is None else f"{obj} ({m})", res, problem))
    except ProblemError as exc:
        sys.stderr.write(f"og-plan: error: {exc}\n")
        return 2
    except (OSError, ValueError, ArithmeticError) as exc:  # pragma: no cover - defensive
        sys.stderr.write(f"og-plan: error: {type(exc).__name__}: {' '.join(str(exc).split())}\n")
        return 2
    name = problem.name or str(args.problem)
    if args.json:
        doc = {"problem": name, "definition": problem.to_dict(), "results": rows}
        write_stdout(json.dumps(doc, allow_nan=False, default=_json_default) + "\n")
    else:
        write_stdout(_fmt_table(problem, name, rows) + "\n")
    return 0 if ok else 1


def _json_default(o: Any) -> Any:  # pragma: no cover - numpy scalars
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
