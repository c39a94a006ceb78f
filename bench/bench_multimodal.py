#!/usr/bin/env python3
"""The multi-modal filters (issue 22): their cost per step and the mirror ambiguity of V-B.

1. Cost: the batched Monte Carlo (:func:`og_planner.core.evaluation.monte_carlo.monte_carlo`,
   ``--runs`` runs, one chunk, ``workers=1``) of the initial path, the T-LQG and the
   lin_aware plans of ``paper_range`` with the EKF, the Gaussian-sum filter (``gsf``) and the
   particle filter (``pf`` with each of ``--cost-particles``; on the initial path only unless
   ``--pf-all-plans``): wall and CPU time per step of the whole closed loop (robots,
   controller, filter, monitor), the best of ``--repeats`` runs taken in turn (EKF, GSF, EKF,
   GSF, ...: the machine's load hits both alike), each against the EKF's; and, on the initial
   path, of the filter alone (its ``predict`` + ``update`` on the recorded controls and
   measurements, timed apart).
2. The range scenario (Sec. V-B): the initial path, the T-LQG and the lin_aware plans executed
   ``--runs`` times (seed ``--seed``, common random numbers) with ``ekf``, ``slr``, ``gsf`` and
   ``pf`` with each of ``--particles``: ``sum tr MSE``, the ratio to the plan's promise (its
   planned ``sum tr P+``), the mean NEES sum, the success fraction and the ambiguous
   (run, step) pairs.

Run (``OPENBLAS_NUM_THREADS=1`` makes the CPU times single-threaded work; the machine's load
average is printed with the results)::

    OPENBLAS_NUM_THREADS=1 python bench/bench_multimodal.py --runs 2000 --json /tmp/mm.json
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List, Sequence

import numpy as np

from og_planner.core.estimation.beliefs import make_belief
from og_planner.core.estimation.filters import check_filter
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate


def _filters(particles: Sequence[int]) -> dict:
    out = {"ekf": "ekf", "slr": "slr", "gsf": check_filter("gsf")}
    for M in particles:
        out["pf" if M == particles[0] else f"pf{M}"] = check_filter("pf", particles=M)
    return out


def _load() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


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


def _plans(p) -> dict:
    return {"initial": evaluate(p, p.initial_guess()),
            "tlqg": plan(p, PlanSettings("tlqg")), "lin_aware": plan(p, PlanSettings("lin_aware"))}


def _planned_P(res):
    return res.planned_P if getattr(res, "planned_P", None) is not None else res.evolution.P_post


def cost(runs: int, particles: Sequence[int], repeats: int, pf_all_plans: bool) -> dict:
    p = load_scenario("paper_range").validate()
    out = {"load_before": _load()}
    for label, res in _plans(p).items():
        specs = {k: v for k, v in _filters(particles).items() if k != "slr"
                 and (label == "initial" or pf_all_plans or not k.startswith("pf"))}
        best = {k: (np.inf, np.inf) for k in specs}
        last = {}
        for rep in range(repeats):
            for name, spec in specs.items():
                if rep and name.startswith("pf"):
                    continue  # one run of the particle filter: minutes, not the noise, matter
                w0, c0 = time.perf_counter(), time.process_time()
                last[name] = monte_carlo(p, res.states, res.controls, _planned_P(res),
                                         MonteCarloSettings(runs=runs, workers=1, chunk=runs,
                                                            bootstrap=10, execution=
                                                            ExecutionSettings(filter=spec)))
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
        rows = {}
        for name in specs:
            wall, cpu = best[name]
            rows[name] = {"mc_per_step": wall / p.horizon, "mc_cpu_per_step": cpu / p.horizon}
            if label == "initial":
                rows[name]["filter_per_step"] = filter_only_time(p, last[name],
                                                                 specs[name]) / p.horizon
        for name, row in rows.items():
            ekf = rows["ekf"]
            row["mc_ratio"] = row["mc_per_step"] / ekf["mc_per_step"]
            row["mc_cpu_ratio"] = row["mc_cpu_per_step"] / ekf["mc_cpu_per_step"]
            alone = ""
            if "filter_per_step" in row:
                row["filter_ratio"] = row["filter_per_step"] / ekf["filter_per_step"]
                alone = (f"   filter alone {1e3 * row['filter_per_step']:8.1f} ms/step "
                         f"(x EKF {row['filter_ratio']:7.2f})")
            print(f"{label:9s} {name:7s} MC {1e3 * row['mc_per_step']:8.1f} ms/step wall "
                  f"(x EKF {row['mc_ratio']:7.2f}), {1e3 * row['mc_cpu_per_step']:8.1f} ms/step "
                  f"CPU (x EKF {row['mc_cpu_ratio']:7.2f}){alone}  ({runs} runs)", flush=True)
        out[label] = rows
    out["load_after"] = _load()
    print(f"load average before / after: {out['load_before']} / {out['load_after']}")
    return out


def range_scenario(runs: int, seed: int, particles: Sequence[int]) -> dict:
    p = load_scenario("paper_range").validate()
    out = {"load_before": _load()}
    for label, res in _plans(p).items():
        P = _planned_P(res)
        promise = float(np.trace(P[1:], axis1=1, axis2=2).sum())
        for name, spec in _filters(particles).items():
            t0 = time.perf_counter()
            mc = monte_carlo(p, res.states, res.controls, P, MonteCarloSettings(
                runs=runs, seed=seed, workers=1, execution=ExecutionSettings(filter=spec)))
            row = {"planned": promise, "sum_mse": mc.sum_mse_trace,
                   "band": list(mc.sum_mse_trace_band), "ratio": mc.sum_mse_trace / promise,
                   "sum_mean_nees": mc.sum_mean_nees, "success": mc.success_fraction,
                   "ambiguous_steps": mc.ambiguous_steps,
                   "ambiguous_runs": int(sum(v.ambiguous_steps > 0 for v in mc.verdicts)),
                   "used_runs": mc.used_runs, "seconds": time.perf_counter() - t0}
            out[f"{label}/{name}"] = row
            print(f"{label:9s} {name:7s} planned {promise:7.3f}  sum tr MSE {row['sum_mse']:8.3f} "
                  f"[{row['band'][0]:.3g}, {row['band'][1]:.3g}]  ratio {row['ratio']:6.2f}  "
                  f"NEES sum {row['sum_mean_nees']:9.1f}  success {row['success']:.2f}  "
                  f"ambiguous {row['ambiguous_steps']:6d} ({row['ambiguous_runs']} runs)  "
                  f"({row['seconds']:.0f} s)", flush=True)
    out["load_after"] = _load()
    print(f"load average before / after: {out['load_before']} / {out['load_after']}")
    return out


def _counts(text: str) -> List[int]:
    return [int(v) for v in text.split(",") if v.strip()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=_counts, default=[4000, 1000],
                    help="particle counts of the V-B rows (the first is the 'pf' row)")
    ap.add_argument("--cost-particles", type=_counts, default=[4000, 1000, 500])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pf-all-plans", action="store_true")
    ap.add_argument("--skip-cost", action="store_true")
    ap.add_argument("--skip-scenario", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    result = {"runs": a.runs, "seed": a.seed, "particles": a.particles,
              "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}
    if not a.skip_cost:
        result["cost"] = cost(a.runs, a.cost_particles, a.repeats, a.pf_all_plans)
    if not a.skip_scenario:
        result["range"] = range_scenario(a.runs, a.seed, a.particles)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
