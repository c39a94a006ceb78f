#!/usr/bin/env python3
"""The mirror_aware plan on the range scenario (paper V-B, issue 22 item 3).

Plans ``paper_range`` with T-LQG, lin_aware and mirror_aware
(:mod:`og_planner.core.planning.mirror`), prints each plan's mirror term (eq. MA-5 over
``lin_aware``'s spread: the predicted mirror weights ``w_t`` along it) and executes every
plan ``--runs`` times (seed ``--seed``, common random numbers,
:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`)
with the filters ``--filters`` (default ekf, slr, gsf): ``sum tr MSE``, its bootstrap band, the
ratio to the plan's promise (its planned ``sum tr P+``), the success fraction and the
ambiguous (run, step) pairs. The numbers go to docs/MIRROR_AMBIGUITY.md.

Run::

    python bench/bench_mirror.py --runs 2000 --json /tmp/mirror.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from og_planner.core.estimation.filters import check_filter
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.lin_aware import LinAwareModel
from og_planner.core.planning.mirror import MirrorModel
from og_planner.core.planning.optimizer import PlanSettings, plan

PLANS = ("tlqg", "lin_aware", "mirror_aware")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenario", default="paper_range")
    ap.add_argument("--filters", default="ekf,slr,gsf")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    p = load_scenario(a.scenario).validate()
    mirror = MirrorModel(p)
    spread = LinAwareModel(p)
    print(f"{a.scenario}: {mirror.reason}", flush=True)
    out = {"scenario": a.scenario, "runs": a.runs, "seed": a.seed, "plans": {}, "mc": {}}
    for label in PLANS:
        res = plan(p, PlanSettings(label))
        P = res.planned_P
        promise = float(np.trace(P[1:], axis1=1, axis2=2).sum())
        spread.forward(res.states, res.controls)
        term = mirror.forward(res.states, spread.Sigma)  # eq. MA-5 over lin_aware's spread
        out["plans"][label] = {"status": res.status, "objective": res.objective_value,
                               "promise": promise, "mirror_term": term,
                               "mirror_weights": mirror.weight.tolist(),
                               "states": np.asarray(res.states).tolist()}
        print(f"{label:12s} {res.status:10s} promise {promise:7.3f}  mirror term {term:.4f}  "
              f"w_t {np.array2string(mirror.weight, precision=4)}", flush=True)
        for name in a.filters.split(","):
            spec = check_filter(name) if name in ("gsf", "pf") else name
            t0 = time.perf_counter()
            mc = monte_carlo(p, res.states, res.controls, P, MonteCarloSettings(
                runs=a.runs, seed=a.seed, workers=1, execution=ExecutionSettings(filter=spec)))
            row = {"planned": promise, "sum_mse": mc.sum_mse_trace,
                   "band": list(mc.sum_mse_trace_band), "ratio": mc.sum_mse_trace / promise,
                   "success": mc.success_fraction, "ambiguous_steps": int(mc.ambiguous_steps),
                   "used_runs": mc.used_runs, "seconds": time.perf_counter() - t0}
            out["mc"][f"{label}/{name}"] = row
            print(f"  {name:4s} sum tr MSE {row['sum_mse']:8.3f} [{row['band'][0]:.3g}, "
                  f"{row['band'][1]:.3g}]  ratio {row['ratio']:6.2f}  success "
                  f"{row['success']:.3f}  ambiguous {row['ambiguous_steps']:6d}  "
                  f"({row['seconds']:.0f} s)", flush=True)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
