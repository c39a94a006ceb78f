#!/usr/bin/env python3
"""Plans that hold in execution: executed Monte-Carlo error of each plan against its promise.

For each paper scenario (Section V) the plans

* ``initial`` - the printed initial path (evaluated, not optimized),
* ``og``      - Problem 2, condition number,
* ``tlqg``    - Problem 3 (nominal linearization),
* ``lin_aware`` - the linearization-aware objective (:mod:`og_planner.core.planning.lin_aware`,
  default construction: statistical linear regression, Gauss-Hermite 3 x 3), and, for the
  choice of construction, ``la_slr_ut`` (SLR with the unscented transform) and
  ``la_efim_gh`` (expected Fisher information, the PCRB's information term),

are each executed ``--runs`` times (seed ``--seed``; common random numbers across plans)
in the closed loop of :func:`og_planner.core.evaluation.monte_carlo.monte_carlo`, with the EKF, the
iterated EKF and the statistically linearized (Gauss-Hermite) filter ``slr``. Printed:
planned ``sum tr P+`` (the plan's promise), executed ``sum tr MSE``
with its 95 % bootstrap interval, the ratio and the verdict "promise kept"
(ratio <= 1.5), and the solve times of T-LQG and ``lin_aware`` (median of ``--repeats``).
Ends with a check of the issue-11 targets.

Run::

    python bench/bench_linearization.py --runs 2000      # ~10 min on 2 loaded cores
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from og_planner.core.planning.plan_result import evaluate
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.evaluation.promise import compare_executions
from og_planner.core.models.scenarios import load_scenario

SCENARIOS = ("paper_range_squared", "paper_range", "paper_range_low_noise")
NEW = ("lin_aware", "la_slr_ut", "la_efim_gh")
FILTERS = ("ekf", "iekf", "slr")


def plans_of(p):
    out = {"initial": evaluate(p, p.initial_guess()),
           "og": plan(p, PlanSettings("og", "condition_number")),
           "tlqg": plan(p, PlanSettings("tlqg")),
           "lin_aware": plan(p, PlanSettings("lin_aware")),
           "la_slr_ut": plan(p, PlanSettings("lin_aware", construction="slr", quadrature="ut")),
           "la_efim_gh": plan(p, PlanSettings("lin_aware", construction="efim", quadrature="gh"))}
    return out


def paired_difference(a, b, resamples=2000, level=0.95):
    """Percentile-bootstrap interval of ``sum tr MSE(a) - sum tr MSE(b)`` over paired runs."""
    ea = np.einsum("rti,rti->rt", a.true_states - a.estimates,
                   a.true_states - a.estimates)[:, 1:].sum(1)
    eb = np.einsum("rti,rti->rt", b.true_states - b.estimates,
                   b.true_states - b.estimates)[:, 1:].sum(1)
    d = ea - eb
    rng = np.random.default_rng(12345)
    boot = d[rng.integers(0, d.size, size=(resamples, d.size))].mean(axis=1)
    q = 0.5 * (1 - level)
    return float(np.quantile(boot, q)), float(np.quantile(boot, 1 - q))


def solve_times(p, repeats):
    t = {}
    for obj in ("tlqg", "lin_aware"):
        t[obj] = []
    for _ in range(repeats):  # interleaved, so both see the same machine load
        for obj in ("tlqg", "lin_aware"):
            t0 = time.perf_counter()
            plan(p, PlanSettings(obj))
            t[obj].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in t.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--scenario", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--json", default=None, help="also write the verdicts to this file")
    args = ap.parse_args(argv)
    doc = {}
    for name in args.scenario:
        p = load_scenario(name).validate()
        plans = plans_of(p)
        times = solve_times(p, args.repeats)
        cmp = compare_executions(p, plans, FILTERS,
                                 MonteCarloSettings(runs=args.runs, seed=args.seed))
        print(f"\n== {name}  (runs {args.runs}, seed {args.seed})")
        print(f"   solve time (median of {args.repeats}): tlqg {times['tlqg'] * 1e3:.1f} ms, "
              f"lin_aware {times['lin_aware'] * 1e3:.1f} ms "
              f"({times['lin_aware'] / times['tlqg']:.2f}x)")
        for lab, r in plans.items():
            if r.status not in ("converged", "evaluated"):
                print(f"   {lab}: {r.status} ({r.message})")
        print(f"   {'plan':<11} {'status':<10} {'nominal':>9} {'planned':>9}"
              + "".join(f" | {f.upper() + ' MSE':>9} {'[95% boot]':>19} {'ratio':>7} kept"
                        for f in FILTERS))
        for lab, r in plans.items():
            row = f"   {lab:<11} {r.status:<10} {r.sum_trace:9.4g} {r.planned_sum_trace:9.4g}"
            for f in FILTERS:
                e = cmp.verdict(lab, f)
                row += (f" | {e.executed_sum_mse:9.4g} [{e.executed_interval[0]:8.4g},"
                        f"{e.executed_interval[1]:8.4g}] {e.ratio:7.3g}"
                        f" {'yes' if e.kept else 'no ':>4}")
            print(row)
        b = cmp.best
        print(f"   best executed: {b.label} with {b.filter} (sum tr MSE {b.executed_sum_mse:.4g}, "
              f"ratio {b.ratio:.3g})")
        # issue-11 targets, for the lin_aware plan with its best filter
        paper_ekf = min(cmp.verdict(lab, "ekf").executed_sum_mse
                        for lab in ("initial", "og", "tlqg"))
        paper_any = min(cmp.verdict(lab, f).executed_sum_mse for lab in ("initial", "og", "tlqg")
                        for f in FILTERS)
        new_best = min((v for v in cmp.verdicts if v.label == "lin_aware"),
                       key=lambda v: v.executed_sum_mse)
        # paired (common random numbers) bootstrap of the difference to the best paper plan
        ref = min((v for v in cmp.verdicts if v.label in ("initial", "og", "tlqg")),
                  key=lambda v: v.executed_sum_mse)
        lo, hi = paired_difference(cmp.results[(new_best.label, new_best.filter)],
                                   cmp.results[(ref.label, ref.filter)])
        lim = 3.0 if name == "paper_range" else 1.5
        print(f"   targets: best overall is a lin_aware plan: {b.label in NEW}; "
              f"lin_aware ({new_best.filter}) {new_best.executed_sum_mse:.4g} < best paper plan "
              f"(EKF) {paper_ekf:.4g}: {new_best.executed_sum_mse < paper_ekf}; < best paper plan "
              f"(any filter: {ref.label}/{ref.filter}) {paper_any:.4g}: "
              f"{new_best.executed_sum_mse < paper_any} (paired 95% interval of the difference "
              f"[{lo:.3g}, {hi:.3g}]); ratio {new_best.ratio:.3g} <= {lim}: {new_best.ratio <= lim}"
              + (f"; planned / T-LQG's ="
                 f" {new_best.planned_sum_trace / plans['tlqg'].sum_trace:.3g} <= 1.3"
                 if name == "paper_range_squared" else ""))
        doc[name] = {"comparison": cmp.to_dict(), "solve_time": times,
                     "plans": {k: {"status": r.status, "nominal_sum_trace": r.sum_trace,
                                   "planned_sum_trace": r.planned_sum_trace,
                                   "solve_time": r.solve_time} for k, r in plans.items()}}
        sys.stdout.flush()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=1)


if __name__ == "__main__":
    main()
