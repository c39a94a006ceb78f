#!/usr/bin/env python3
"""The filters and the Monte Carlo on issue 17's diff-drive scenarios (measurements, not tests).

1. Cost per run-step of the batched closed loop (:func:`~og_planner.core.execution.run.
   execute_runs`, the Monte Carlo's loop without its statistics) on the evaluated initial
   path: the paper's ``paper_range`` (single integrator, 2 range rows, K = 7) against the
   unicycle ``diff_drive_range`` (3 range rows) and ``diff_drive_range_bearing`` (3 range +
   3 bearing rows, uncertain beacons drawn per run), ``--runs`` runs, each filter; the
   median of ``--repeats`` wall times divided by ``runs * K``.
2. ``monte_carlo`` statistics of the diff-drive scenarios' initial (evaluated straight line)
   and T-LQG plans (``optimizer.plan``, objective ``tlqg``, as the planner is on this commit)
   with each filter at ``--runs`` runs: ``sum tr MSE``, ``sum tr P+`` (planned), their ratio,
   the mean NEES over steps 1..K (``n_x = 3`` when consistent) and the fraction of steps
   whose mean NEES lies in the 99 % band, the verdicts' success fraction.

Run: ``python bench/bench_rows.py [--runs 2000] [--repeats 3] [--json out.json]``.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import time

import numpy as np

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings, check_plan, execute_runs
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate

FILTERS = ('ekf', 'iekf', 'slr')


def _initial(problem):
    ev = evaluate(problem, problem.initial_guess())
    return ev.states, ev.controls, ev.planned_P


def cost_per_run_step(runs: int, repeats: int) -> list:
    """Section 1: microseconds per run-step of ``execute_runs``."""
    out = []
    for name in ('paper_range', 'diff_drive_range', 'diff_drive_range_bearing'):
        problem = load_scenario(name).validate()
        X, U, P = check_plan(problem, *_initial(problem))
        K = U.shape[0]
        for f in FILTERS:
            ex = ExecutionSettings(filter=f)
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                execute_runs(problem, ex, X, U, P, np.arange(runs))
                times.append(time.perf_counter() - t0)
            us = 1e6 * float(np.median(times)) / (runs * K)
            out.append({'scenario': name, 'filter': f, 'K': K, 'n_z': problem.observation().n_z,
                        'us_per_run_step': us})
            print(f'{name:26s} {f:4s} K={K:3d}  {us:7.2f} us/run-step', flush=True)
    return out


def statistics(runs: int) -> list:
    """Section 2: the Monte Carlo of the diff-drive plans with each filter."""
    out = []
    for name in ('diff_drive_range', 'diff_drive_range_bearing'):
        problem = load_scenario(name).validate()
        plans = {'initial': (_initial(problem), 'evaluated', 0.0)}
        t0 = time.perf_counter()
        res = plan(problem, PlanSettings(objective='tlqg'), problem.initial_guess())
        plans['tlqg'] = ((res.states, res.controls, res.planned_P), res.status,
                         time.perf_counter() - t0)
        for objective, ((X, U, P), status, solve) in plans.items():
            for f in FILTERS:
                mc = monte_carlo(problem, X, U, P, MonteCarloSettings(
                    runs=runs, seed=0, execution=ExecutionSettings(filter=f)))
                K = mc.horizon
                row = {'scenario': name, 'plan': objective, 'status': status,
                       'solve_s': solve, 'filter': f,
                       'sum_planned_trace': mc.sum_planned_trace,
                       'sum_mse_trace': mc.sum_mse_trace, 'sum_ratio': mc.sum_ratio,
                       'sum_mse_trace_band': list(mc.sum_mse_trace_band),
                       'mean_nees': mc.sum_mean_nees / K,
                       'nees_inside_fraction': float(np.mean(mc.nees_inside[1:])),
                       'success_fraction': mc.success_fraction,
                       'not_updated_steps': mc.not_updated_steps,
                       'diverged': len(mc.diverged_runs), 'elapsed_s': mc.elapsed}
                out.append(row)
                print(f'{name:26s} {objective:7s} ({status}, {solve:5.1f} s) {f:4s} '
                      f'sum tr MSE {mc.sum_mse_trace:8.4f}  planned {mc.sum_planned_trace:8.4f}'
                      f'  ratio {mc.sum_ratio:6.3f}  NEES {row["mean_nees"]:6.3f}  in band '
                      f'{row["nees_inside_fraction"]:5.2f}  success {mc.success_fraction:5.2f}'
                      f'  not updated {mc.not_updated_steps}  ({mc.elapsed:5.1f} s)',
                      flush=True)
    return out


def main() -> None:
    """Run both sections and print (and optionally save) the numbers."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=2000)
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--json', default=None)
    ap.add_argument('--skip-cost', action='store_true')
    ap.add_argument('--skip-statistics', action='store_true')
    a = ap.parse_args()
    commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                            text=True).stdout.strip()
    print(f'commit {commit}, {a.runs} runs', flush=True)
    result = {'commit': commit, 'runs': a.runs}
    if not a.skip_cost:
        result['cost'] = cost_per_run_step(a.runs, a.repeats)
    if not a.skip_statistics:
        result['statistics'] = statistics(a.runs)
    if a.json:
        with open(a.json, 'w') as fh:
            json.dump(result, fh, indent=1)


if __name__ == '__main__':
    main()
