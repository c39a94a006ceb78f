#!/usr/bin/env python3
"""Calibration of the seed-block check (issue 21, :mod:`og_planner.core.evaluation.seed_blocks`).

Synthetic cells: ``B + 1`` blocks of ``N`` per-run values drawn from a known distribution,
the main block's band made as the Monte Carlo makes it (percentile bootstrap of the mean,
1000 resamples), then :func:`~og_planner.core.evaluation.seed_blocks.assess_blocks`. Printed
per distribution, as fractions of the cells:

- ``naive``: at least one further block outside the main band (the rule "flag when a block
  falls outside");
- ``further_mean_out``: the mean of the further blocks outside the main band;
- ``a``, ``b``, ``flag``: criterion (a) (dispersion), (b) (dominance), either (the flag);
- ``main_cover``, ``pooled_cover``, ``pooled_boot_cover``: the true mean inside the main
  band, the robust pooled interval, the pooled bootstrap band alone.

Distributions: ``chi2`` (14 dof: the summed squared error of a consistent 2-state filter
over K = 7 steps, light-tailed), ``mixture`` (chi2, and 1 run in 1000 with 1000 times the
error: a filter that loses the truth), ``pareto`` (tail index 1.5: infinite variance),
``lognormal`` (sigma 1.5).

With ``--cell`` it runs real cells instead (2000 runs, 4 further blocks each; minutes with
the per-run Monte Carlo), e.g. ``--cell paper_range_low_noise:tlqg:iekf``.

Run::

    python bench/calibrate_seed_blocks.py --runs 2000 --cells 400
    python bench/calibrate_seed_blocks.py --cell paper_range_low_noise:tlqg:iekf
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from og_planner.core.estimation.consistency import bootstrap_mean_band
from og_planner.core.evaluation.seed_blocks import assess_blocks

#: The true mean of each distribution.
TRUE_MEAN = {'chi2': 14.0, 'mixture': 0.999 * 14 + 0.001 * 14000, 'pareto': 3.0,
             'lognormal': float(np.exp(1.5 ** 2 / 2))}


def draw(kind: str, rng: np.random.Generator, n: int) -> np.ndarray:
    """Draw ``n`` per-run values of distribution ``kind``."""
    if kind == 'chi2':
        return rng.chisquare(14, n)
    if kind == 'mixture':
        s = rng.chisquare(14, n)
        s[rng.random(n) < 1e-3] *= 1000.0
        return s
    if kind == 'pareto':
        return rng.pareto(1.5, n) + 1.0
    return rng.lognormal(0.0, 1.5, n)


def calibrate(kind: str, runs: int, cells: int, blocks: int = 4) -> dict:
    """Return the fractions of ``cells`` synthetic cells (see the module docstring)."""
    rng = np.random.default_rng(123)
    keys = ('naive', 'further_mean_out', 'a', 'b', 'flag', 'main_cover', 'pooled_cover',
            'pooled_boot_cover')
    count = dict.fromkeys(keys, 0)
    mu = TRUE_MEAN[kind]
    for c in range(cells):
        samples = [draw(kind, rng, runs) for _ in range(blocks + 1)]
        sq = np.zeros((runs, 2))
        sq[:, 1] = samples[0]
        _, band = bootstrap_mean_band(sq, 1000, 0.95, c)
        chk = assess_blocks(samples, band, seed=c)
        lo, hi = band
        further = float(np.concatenate(samples[1:]).mean())
        for key, hit in (('naive', chk.outside_blocks > 0),
                         ('further_mean_out', not lo <= further <= hi),
                         ('a', chk.dispersion > chk.dispersion_limit),
                         ('b', chk.largest_run_share > chk.dominance),
                         ('flag', chk.heavy_tailed), ('main_cover', lo <= mu <= hi),
                         ('pooled_cover', chk.pooled_band[0] <= mu <= chk.pooled_band[1]),
                         ('pooled_boot_cover',
                          chk.pooled_bootstrap_band[0] <= mu <= chk.pooled_bootstrap_band[1])):
            count[key] += bool(hit)
    return {k: round(v / cells, 3) for k, v in count.items()}


def real_cell(spec: str, runs: int) -> dict:
    """Check one cell ``scenario:objective:filter`` of the closed loop (4 further blocks)."""
    from og_planner.core.evaluation.monte_carlo import MonteCarloSettings
    from og_planner.core.evaluation.seed_blocks import check_seed_blocks
    from og_planner.core.execution.run import ExecutionSettings
    from og_planner.core.models.scenarios import load_scenario
    from og_planner.core.planning.optimizer import PlanSettings, plan

    scenario, objective, flt = spec.split(':')
    problem = load_scenario(scenario).validate()
    res = plan(problem, PlanSettings(objective))
    chk = check_seed_blocks(problem, res.states, res.controls, res.planned_P,
                            MonteCarloSettings(runs=runs, execution=ExecutionSettings(
                                filter=flt)), 4)
    return chk.to_dict()


def main() -> None:
    """Print the calibration table, or the checks of real cells."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=2000, help='runs per block')
    parser.add_argument('--cells', type=int, default=400, help='synthetic cells')
    parser.add_argument('--kind', nargs='+', default=list(TRUE_MEAN))
    parser.add_argument('--cell', nargs='+', default=None,
                        help='real cells scenario:objective:filter instead')
    args = parser.parse_args()
    for spec in args.cell or []:
        t0 = time.perf_counter()
        check = real_cell(spec, args.runs)
        print(spec, f'{time.perf_counter() - t0:.0f} s', json.dumps(check), flush=True)
    if args.cell:
        return
    for kind in args.kind:
        t0 = time.perf_counter()
        table = calibrate(kind, args.runs, args.cells)
        print(kind, args.runs, args.cells, table, f'{time.perf_counter() - t0:.0f} s',
              flush=True)


if __name__ == '__main__':
    main()
