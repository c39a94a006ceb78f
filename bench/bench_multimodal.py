#!/usr/bin/env python3
"""The multi-modal filters (issue 22): their cost per step and the mirror ambiguity of V-B.

1. Cost: the batched Monte Carlo (:func:`og_planner.core.evaluation.monte_carlo.monte_carlo`,
   ``--runs`` runs, one chunk, ``workers=1``) of the initial path of ``paper_range`` with the
   EKF, the Gaussian-sum filter (``gsf``) and the particle filter (``pf``, ``--particles``):
   wall time per step of the whole closed loop (robots, controller, filter, monitor), and of
   the filter alone (its ``predict`` + ``update`` on the recorded controls and measurements,
   timed apart), each against the EKF's.
2. The range scenario (Sec. V-B): the T-LQG and the lin_aware plans executed ``--runs`` times
   (seed ``--seed``, common random numbers) with ``ekf``, ``slr``, ``gsf`` and ``pf``:
   ``sum tr MSE``, the ratio to the plan's promise (its planned ``sum tr P+``), the mean NEES
   sum, the success fraction and the ambiguous (run, step) pairs.

Run::

    python bench/bench_multimodal.py --runs 2000 --json /tmp/multimodal.json   # ~10 min
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.filters import check_filter
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate


def _filters(particles: int):
    return {"ekf": "ekf", "slr": "slr", "gsf": check_filter("gsf"),
            "pf": check_filter("pf", particles=particles)}


def filter_only_time(problem, mc, spec, repeats: int = 1) -> float:
    """Seconds of the filter's predict + update over the Monte Carlo's controls and truth."""
    obs, mot = problem.observation(), problem.motion()
    N, K = mc.runs, mc.horizon
    Z = [obs.values(mc.true_states[:, t + 1]) for t in range(K)]  # noise-free: cost only
    best = np.inf
    for _ in range(repeats):
        b = make_belief(mot, obs, mc.estimates[0, 0], mc.covariances[0, 0],
                        problem.process_noise, None, spec, runs=N, seeds=np.arange(N))
        U = np.diff(mc.true_states, axis=1)  # any controls of the right shape
        t0 = time.perf_counter()
        for t in range(K):
            b.predict(U[:, t])
            b.update(Z[t])
        best = min(best, time.perf_counter() - t0)
    return best


def cost(runs: int, particles: int) -> dict:
    p = load_scenario("paper_range").validate()
    ev = evaluate(p, p.initial_guess())
    out = {}
    for name, spec in _filters(particles).items():
        if name == "slr":
            continue
        t0 = time.perf_counter()
        mc = monte_carlo(p, ev.states, ev.controls, ev.evolution.P_post, MonteCarloSettings(
            runs=runs, workers=1, chunk=runs, bootstrap=10,
            execution=ExecutionSettings(filter=spec)))
        wall = time.perf_counter() - t0
        out[name] = {"mc_per_step": wall / p.horizon,
                     "filter_per_step": filter_only_time(p, mc, spec) / p.horizon}
        print(f"{name:4s} MC {1e3 * out[name]['mc_per_step']:8.1f} ms/step   filter alone "
              f"{1e3 * out[name]['filter_per_step']:8.1f} ms/step ({runs} runs)", flush=True)
    for name in out:
        out[name]["mc_ratio"] = out[name]["mc_per_step"] / out["ekf"]["mc_per_step"]
        out[name]["filter_ratio"] = out[name]["filter_per_step"] / out["ekf"]["filter_per_step"]
        print(f"{name:4s} x EKF: MC {out[name]['mc_ratio']:6.2f}, filter alone "
              f"{out[name]['filter_ratio']:6.2f}")
    return out


def range_scenario(runs: int, seed: int, particles: int) -> dict:
    p = load_scenario("paper_range").validate()
    plans = {"initial": evaluate(p, p.initial_guess()),
             "tlqg": plan(p, PlanSettings("tlqg")), "lin_aware": plan(p, PlanSettings("lin_aware"))}
    out = {}
    for label, res in plans.items():
        P = res.planned_P if hasattr(res, "planned_P") and res.planned_P is not None \
            else res.evolution.P_post
        promise = float(np.trace(P[1:], axis1=1, axis2=2).sum())
        for name, spec in _filters(particles).items():
            t0 = time.perf_counter()
            mc = monte_carlo(p, res.states, res.controls, P, MonteCarloSettings(
                runs=runs, seed=seed, workers=1, execution=ExecutionSettings(filter=spec)))
            row = {"planned": promise, "sum_mse": mc.sum_mse_trace,
                   "band": list(mc.sum_mse_trace_band), "ratio": mc.sum_mse_trace / promise,
                   "sum_mean_nees": mc.sum_mean_nees, "success": mc.success_fraction,
                   "ambiguous_steps": mc.ambiguous_steps, "used_runs": mc.used_runs,
                   "seconds": time.perf_counter() - t0}
            out[f"{label}/{name}"] = row
            print(f"{label:9s} {name:4s} planned {promise:7.3f}  sum tr MSE {row['sum_mse']:8.3f} "
                  f"[{row['band'][0]:.3g}, {row['band'][1]:.3g}]  ratio {row['ratio']:6.2f}  "
                  f"NEES sum {row['sum_mean_nees']:9.1f}  success {row['success']:.2f}  "
                  f"ambiguous {row['ambiguous_steps']:6d}  ({row['seconds']:.0f} s)", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--skip-cost", action="store_true")
    ap.add_argument("--skip-scenario", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    result = {"runs": a.runs, "seed": a.seed, "particles": a.particles}
    if not a.skip_cost:
        result["cost"] = cost(a.runs, a.particles)
    if not a.skip_scenario:
        result["range"] = range_scenario(a.runs, a.seed, a.particles)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
