"""Why replans fail and why replanning on deviation can make a plan worse (issue 22, item 4).

For each scenario, the plans of ``og-report-all`` (initial, OG, T-LQG, lin_aware) are executed
``--runs`` times (Monte-Carlo seed 0, the plan's own filter, the same seeds in every mode):
without replanning, replanning on deviation as before issue 22 (``accept = "always"``,
``relax_goal = False``) and with the issue-22 policy (the defaults: ``accept = "better"``,
``relax_goal = True``). Per plan and mode: Σ tr MSE, replans attempted / accepted / rejected /
failed, the failures by kind; for the old policy also, over its accepted replans: how many the
planner itself predicted worse than continuing, the remaining steps, and (two landmarks) how
many started from an estimate on the wrong side of the landmark line.

Usage: ``python bench/bench_replan_harm.py [--runs N] [--scenario S ...] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Dict, List

import numpy as np

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate
from og_planner.report.records import PLAN_ORDER

SCENARIOS = ('paper_range_squared', 'paper_range', 'paper_range_low_noise')
MODES = {'off': None,
         'deviation (before)': ReplanPolicy(mode='deviation', accept='always', relax_goal=False),
         'deviation (issue 22)': ReplanPolicy(mode='deviation')}


def _plans(problem, labels=None) -> List[Dict[str, Any]]:
    out = []
    for label, objective, measure in PLAN_ORDER:
        if labels and label not in labels:
            continue
        if objective == 'initial':
            res = evaluate(problem, problem.initial_guess())
        else:
            res = plan(problem, PlanSettings(objective, measure or None, max_iterations=200))
        out.append({'label': label, 'objective': objective, 'measure': measure or None,
                    'res': res})
    return out


def _side(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sign of the side of the line a-b that the points p lie on."""
    d = b - a
    return np.sign(d[0] * (p[..., 1] - a[1]) - d[1] * (p[..., 0] - a[0]))


def _event_stats(problem, mc) -> Dict[str, Any]:
    """Statistics over the accepted replans of a Monte Carlo (needs all runs used)."""
    ev = [(i, e) for i, evs in enumerate(mc.replan_events) for e in evs if e.ok]
    if not ev:
        return {}
    worse = sum(1 for _, e in ev if np.isfinite(e.predicted_cost) and np.isfinite(e.continue_cost)
                and e.predicted_cost >= e.continue_cost)
    remaining = np.array([mc.horizon - e.step for _, e in ev])
    ratios = np.array([e.predicted_cost / e.continue_cost for _, e in ev
                       if np.isfinite(e.predicted_cost) and np.isfinite(e.continue_cost)
                       and e.continue_cost > 0])
    out = {'accepted': len(ev), 'predicted_worse': worse,
           'remaining_median': float(np.median(remaining)),
           'remaining_counts': {int(k): int(v) for k, v in
                                zip(*np.unique(remaining, return_counts=True))},
           'predicted_ratio_median': float(np.median(ratios)) if ratios.size else None}
    L = np.asarray(problem.landmarks, dtype=float)
    if L.shape[0] == 2 and mc.used_runs == mc.runs:
        wrong = sum(1 for i, e in ev
                    if _side(mc.true_states[i, e.step, :2], L[0], L[1])
                    != _side(mc.estimates[i, e.step, :2], L[0], L[1]))
        out['wrong_side'] = wrong
    return out


def run(scenarios, runs: int, labels=None, modes=None) -> List[Dict[str, Any]]:
    """Return one row per scenario, plan (``labels``, default all) and mode.

    ``modes``: name -> policy (default :data:`MODES`).
    """
    rows = []
    for name in scenarios:
        problem = load_scenario(name).validate()
        for p in _plans(problem, labels):
            res = p['res']
            for mode, policy in (modes or MODES).items():
                ex = ExecutionSettings(filter=res.filter, objective=p['objective'],
                                       measure=p['measure'], replan=policy)
                t0 = time.perf_counter()
                mc = monte_carlo(problem, res.states, res.controls, res.planned_P,
                                 MonteCarloSettings(runs=runs, seed=0, execution=ex, workers=1,
                                                    bootstrap=200))
                fails = mc.replan_failure_kinds
                relaxed = sum(1 for evs in mc.replan_events for e in evs
                              if np.isfinite(e.goal_radius)
                              and e.goal_radius > problem.goal_radius * (1 + 1e-12))
                row = {'scenario': name, 'plan': p['label'], 'filter': res.filter,
                       'mode': mode, 'runs': runs, 'sum_mse_trace': mc.sum_mse_trace,
                       'band': list(mc.sum_mse_trace_band),
                       'planned': mc.sum_planned_trace,
                       'success': mc.success_fraction,
                       'attempted': mc.attempted_replans, 'accepted': mc.accepted_replans,
                       'rejected': mc.rejected_replans, 'failed': mc.failed_replans,
                       'failure_kinds': fails, 'relaxed_goal': relaxed,
                       'events': _event_stats(problem, mc),
                       'seconds': time.perf_counter() - t0}
                rows.append(row)
                print(json.dumps(row), flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=200)
    ap.add_argument('--scenario', nargs='+', default=list(SCENARIOS))
    ap.add_argument('--plans', nargs='+', default=None,
                    help='plan labels (initial og tlqg lin_aware; default all)')
    ap.add_argument('--modes', nargs='+', default=list(MODES), metavar='MODE',
                    help=f'modes of {list(MODES)} (default all)')
    ap.add_argument('--accept-cost', nargs='+', default=[], metavar='COST',
                    help='also replan on deviation comparing these predicted costs '
                         '(ReplanPolicy.accept_cost: estimation, objective, lin_aware)')
    ap.add_argument('--json', default=None)
    args = ap.parse_args(argv)
    modes = {m: MODES[m] for m in args.modes}
    for cost in args.accept_cost:
        modes[f'deviation (accept_cost={cost})'] = ReplanPolicy(mode='deviation',
                                                                accept_cost=cost)
    rows = run(args.scenario, args.runs, args.plans, modes)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(rows, f, indent=1)
    print('| scenario | plan | mode | Σ tr MSE | attempted | accepted | rejected | failed '
          '(kinds) | accepted predicted worse |')
    for r in rows:
        e = r['events']
        print(f"| {r['scenario']} | {r['plan']} | {r['mode']} | {r['sum_mse_trace']:.4g} | "
              f"{r['attempted']} | {r['accepted']} | {r['rejected']} | {r['failed']} "
              f"{r['failure_kinds'] or ''} | {e.get('predicted_worse', '')} |")
    return 0


if __name__ == '__main__':
    sys.exit(main())


