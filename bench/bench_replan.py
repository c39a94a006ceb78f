#!/usr/bin/env python3
"""Benchmark of closed-loop T-LQG with replanning (issue 12): the targets, side by side.

Sections (every run seeded; run ``i`` of a Monte Carlo is reset with ``seed + i``)
---------------------------------------------------------------------------------
1. Horizon-300 ``initial`` plan: the ``paper_range_squared`` scenario (the default scenario,
   Sec. V-A) with ``horizon = 300`` and the straight-line initial path, evaluated (objective
   ``initial``); ``--h300-runs`` (default 20) Monte-Carlo runs executed without replanning
   and with replanning on deviation (:class:`~og_planner.core.execution.replan_policy.ReplanPolicy`
   defaults). Printed: the fraction of runs ending with the error within 3 sigma of the
   final ``P`` (target >= 95 % with replanning), the verdict's success fraction, and how
   many runs beyond 3 sigma the verdict still calls success (target 0 without replanning).

2. Range scenario (V-B, ``paper_range``): the T-LQG plan, ``--vb-runs`` (default 2000)
   Monte-Carlo runs without replanning, with replanning on deviation and every step (the
   same seeds: common random numbers). Printed: executed ``sum_t tr MSE_t`` (target: >= 3x
   lower with replanning), the success and within-3-sigma fractions, replans per run,
   failed replans and why.

3. Replan latency on the paper scenarios: median (and 90th percentile) wall time per
   successful T-LQG replan (warm start from the rest of the previous plan) over the runs of
   a Monte Carlo replanning every step (target <= 20 ms median).

Run::

    python bench/bench_replan.py                 # the full measurement (a few minutes)
    python bench/bench_replan.py --quick         # 5 / 100 / 10 runs
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Dict, List, Tuple

import numpy as np

from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, MonteCarloResult, monte_carlo
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.models.problem import straight_line_controls
from og_planner.core.execution.replan_policy import ReplanPolicy
from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario

POLICIES: Dict[str, ReplanPolicy] = {
    'off': ReplanPolicy(),
    'deviation': ReplanPolicy(mode='deviation'),
    'every step': ReplanPolicy(mode='every', period=1, min_remaining=1),
}


def _row(name: str, mc: MonteCarloResult) -> str:
    reasons = ', '.join(f'{k} {v}' for k, v in sorted(mc.failure_reasons.items())) or '-'
    lat = mc.replan_latencies
    lat_s = f'{1e3 * np.median(lat):7.1f}' if lat.size else '      -'
    return (f'  {name:<11} {mc.sum_mse_trace:14.6g} {mc.within_sigma_fraction:8.3f} '
            f'{mc.success_fraction:8.3f} {mc.replans_per_run:8.2f} {mc.failed_replans:7d} '
            f'{lat_s} {mc.elapsed:8.1f}   {reasons}')


HEADER = ('  mode        sum tr MSE      within3s  success  replans  failed  med ms   wall s'
          '   verdict failures (runs)')


def horizon_300(runs: int, seed: int) -> List[Tuple[str, MonteCarloResult]]:
    """Section 1: the horizon-300 ``initial`` plan with and without replanning."""
    problem = load_scenario('paper_range_squared').copy(horizon=300,
                                                        initial_controls=None).validate()
    ev = evaluate(problem, straight_line_controls(problem))
    out = []
    for name in ('off', 'deviation'):
        out.append((name, monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                                      MonteCarloSettings(runs=runs, seed=seed, bootstrap=100,
                                                         execution=ExecutionSettings(
                                                             objective='initial',
                                                             replan=POLICIES[name])))))
    # The filter alone: no feedback (W_x = 0, so L_t = 0), the robot follows the nominal
    # controls open loop. Its 3-sigma fraction bounds what any replanning of the controls
    # can give this filter.
    out.append(('no feedback', monte_carlo(problem, ev.states, ev.controls, ev.evolution.P_post,
                                           MonteCarloSettings(runs=runs, seed=seed, bootstrap=100,
                                                              execution=ExecutionSettings(
                                                                  lqr_state_weight=(0.0,))))))
    return out


def failed_causes(mc: MonteCarloResult) -> Dict[str, int]:
    """Failed replans by cause (the goal out of reach from the belief, or the message)."""
    kinds: Dict[str, int] = {}
    for ev in mc.replan_events:
        for e in ev:
            if not e.ok:
                k = ('goal out of reach from the belief' if 'exceeds' in e.message
                     else e.message.split(':')[0][:40])
                kinds[k] = kinds.get(k, 0) + 1
    return kinds


def _beyond_but_success(mc: MonteCarloResult) -> int:
    return sum(1 for v, w in zip(mc.verdicts, mc.within_sigma) if v.success and not w)


def mirror_share(problem: Any, mc: MonteCarloResult) -> Tuple[float, float]:
    """Share of ``sum tr MSE`` from steps whose estimate is nearer the truth's mirror image.

    The mirror image is the reflection of the true position across the line through the
    first two landmarks (two ranges do not tell a point from its reflection). Returns
    ``(share of the squared error, fraction of runs with such a step)``.
    """
    l0, l1 = np.asarray(problem.landmarks[0]), np.asarray(problem.landmarks[1])
    d = (l1 - l0) / np.linalg.norm(l1 - l0)
    X = mc.true_states[..., :2]
    V = X - l0
    refl = l0 + 2.0 * (V @ d)[..., None] * d - V
    Xh = mc.estimates[..., :2]
    mirrored = np.linalg.norm(Xh - refl, axis=-1) < np.linalg.norm(Xh - X, axis=-1)
    E = mc.true_states - mc.estimates
    sq = np.einsum('rti,rti->rt', E, E)[:, 1:]
    m = mirrored[:, 1:]
    return float(sq[m].sum() / sq.sum()), float(m.any(axis=1).mean())


def range_vb(runs: int, seed: int, modes: Tuple[str, ...]) -> List[Tuple[str, MonteCarloResult]]:
    """Section 2: the V-B T-LQG plan executed with each replanning mode."""
    problem = load_scenario('paper_range').validate()
    res = plan(problem, PlanSettings('tlqg'))
    return [(name, monte_carlo(problem, res.states, res.controls, res.planned_P,
                               MonteCarloSettings(runs=runs, seed=seed, bootstrap=200,
                                                  execution=ExecutionSettings(
                                                      objective='tlqg', replan=POLICIES[name]))))
            for name in modes]


def latency(runs: int, seed: int) -> List[Tuple[str, np.ndarray, int]]:
    """Section 3: seconds per successful T-LQG replan, replanning every step."""
    out = []
    for name in PAPER_SCENARIOS:
        problem = load_scenario(name).validate()
        res = plan(problem, PlanSettings('tlqg'))
        mc = monte_carlo(problem, res.states, res.controls, res.planned_P,
                         MonteCarloSettings(runs=runs, seed=seed, bootstrap=10,
                                            execution=ExecutionSettings(
                                                objective='tlqg', replan=POLICIES['every step'])))
        out.append((name, mc.replan_latencies, mc.failed_replans))
    return out


def main(argv: Any = None) -> None:
    """Print the three sections."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='5 / 100 / 10 runs')
    ap.add_argument('--h300-runs', type=int, default=20)
    ap.add_argument('--vb-runs', type=int, default=2000)
    ap.add_argument('--latency-runs', type=int, default=30)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--sections', default='123', help='which sections to run (default 123)')
    args = ap.parse_args(argv)
    if args.quick:
        args.h300_runs, args.vb_runs, args.latency_runs = 5, 100, 10
    t0 = time.perf_counter()
    if '1' in args.sections:
        print(f'1. Horizon-300 initial plan (paper_range_squared, K = 300, straight line, '
              f'evaluated), {args.h300_runs} runs, seed {args.seed}')
        print(HEADER)
        for name, mc in horizon_300(args.h300_runs, args.seed):
            print(_row(name, mc))
            print(f'  {"":<11} runs beyond 3 sigma yet verdict success: '
                  f'{_beyond_but_success(mc)}; failed replans by cause: '
                  f'{failed_causes(mc) or "-"}')
    if '2' in args.sections:
        print(f'\n2. Range scenario V-B (paper_range), T-LQG plan, {args.vb_runs} runs, '
              f'seed {args.seed}')
        print(HEADER)
        rows = range_vb(args.vb_runs, args.seed, ('off', 'deviation', 'every step'))
        for name, mc in rows:
            print(_row(name, mc))
        vb = load_scenario('paper_range').validate()
        for name, mc in rows:
            share, frac = mirror_share(vb, mc)
            kinds = failed_causes(mc)
            print(f'  {name}: {100 * share:.1f}% of sum tr MSE from steps whose estimate is '
                  f'nearer the mirror image of the truth (across the landmark line; '
                  f'{100 * frac:.0f}% of the runs have such a step); mean NEES sum '
                  f'{mc.sum_mean_nees:.4g} (consistent: {mc.horizon * mc.n_x}); failed replans '
                  f'by cause: {kinds or "-"}')
        base = rows[0][1].sum_mse_trace
        for name, mc in rows[1:]:
            lo, hi = mc.sum_mse_trace_band
            print(f'  {name}: sum tr MSE {base:.4g} -> {mc.sum_mse_trace:.4g} '
                  f'(95% bootstrap {lo:.4g}..{hi:.4g}): {base / mc.sum_mse_trace:.2f}x lower')
    if '3' in args.sections:
        print(f'\n3. Replan latency (T-LQG, warm start, replanning every step), '
              f'{args.latency_runs} runs per scenario, seed {args.seed}')
        for name, lat, failed in latency(args.latency_runs, args.seed):
            if lat.size:
                print(f'  {name:<24} median {1e3 * np.median(lat):6.1f} ms   p90 '
                      f'{1e3 * np.percentile(lat, 90):6.1f} ms   ({lat.size} replans, '
                      f'{failed} failed)')
            else:
                print(f'  {name:<24} no successful replan ({failed} failed)')
    print(f'\n(total {time.perf_counter() - t0:.0f} s)')


if __name__ == '__main__':
    main()
