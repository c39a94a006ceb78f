"""Monte-Carlo intervals against independent seed blocks (core/evaluation/seed_blocks.py).

The statistics on synthetic per-run values (a heavy-tailed cell is flagged, a light-tailed
one is not, the robust interval covers what the main band misses), and on the closed loop:
the blocks' seeds are disjoint from the main run's, each block is the Monte Carlo of its
seed, and the check is deterministic.
"""
import dataclasses

import numpy as np
import pytest

from og_planner.core.estimation.consistency import bootstrap_mean_band
from og_planner.core.evaluation import seed_blocks
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.evaluation.seed_blocks import (
    DISPERSION_FALSE_ALARM,
    DOMINANCE_SHARE,
    assess_blocks,
    block_seeds,
    check_seed_blocks,
    dominance_limit,
    run_squared_errors,
)
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.plan_result import evaluate

N = 2000
B = 4
BOOT = 300


def _band(main, seed=0):
    """Return the main block's band as the Monte Carlo makes it (bootstrap of the mean)."""
    sq = np.zeros((len(main), 2))
    sq[:, 1] = main
    return bootstrap_mean_band(sq, BOOT, 0.95, seed)[1]


def _light(rng):
    """Draw the per-run summed squared errors of a consistent filter: chi-square, 14 dof."""
    return rng.chisquare(14, N)


def _heavy(rng):
    """Draw rare runs whose filter loses the truth: 1 run in 1000 has 1000 times the error."""
    s = rng.chisquare(14, N)
    lost = rng.random(N) < 1e-3
    s[lost] *= 1000.0
    return s


def _assess(draw, seed):
    rng = np.random.default_rng(seed)
    blocks = [draw(rng) for _ in range(B + 1)]
    return assess_blocks(blocks, _band(blocks[0], seed), planned_sum_trace=10.0, runs=N,
                         seed=seed, bootstrap=BOOT)


@pytest.mark.parametrize('seed', range(6))
def test_a_light_tailed_cell_is_not_flagged(seed):
    chk = _assess(_light, seed)
    assert not chk.heavy_tailed, chk.reasons
    assert chk.reasons == []
    assert chk.dispersion <= chk.dispersion_limit
    assert chk.largest_run_share < 0.01  # a chi-square run holds a tiny share of the variance
    lo, hi = chk.pooled_band
    assert lo <= 14.0 <= hi  # the true mean
    assert chk.pooled_sum_ratio == pytest.approx(chk.pooled_sum_mse_trace / 10.0)


@pytest.mark.parametrize('seed', range(6))
def test_a_heavy_tailed_cell_is_flagged(seed):
    chk = _assess(_heavy, seed)
    assert chk.heavy_tailed
    assert any('pooled squared deviations' in r for r in chk.reasons), chk.reasons
    assert chk.largest_run_share > DOMINANCE_SHARE


def test_the_lucky_main_block_of_the_issue_is_caught():
    """A main block without the rare runs: a narrow band that excludes the true mean.

    The further blocks have them (as the issue's low-noise T-LQG + IEKF cell: band [0.477,
    1.05] against 1.10 on 8000 further runs): both criteria fire, the further blocks lie
    outside the band, and the robust interval covers the true mean the band misses.
    """
    rng = np.random.default_rng(5)
    main = rng.chisquare(14, N)
    further = []
    for _ in range(B):
        s = rng.chisquare(14, N)
        s[:3] *= 1000.0  # three lost runs per block
        further.append(s)
    true_mean = 14.0 * (1 + 3 * 999 / N)
    chk = assess_blocks([main, *further], _band(main), runs=N, bootstrap=BOOT)
    assert chk.heavy_tailed and len(chk.reasons) == 2, chk.reasons
    assert chk.inside == [False] * B and chk.outside_blocks == B
    lo, hi = chk.band
    assert not lo <= true_mean <= hi
    assert chk.pooled_band[0] <= true_mean <= chk.pooled_band[1]
    assert chk.block_range == (min(chk.sum_mse_trace[1:]), max(chk.sum_mse_trace[1:]))
    assert chk.largest_run_block >= 1


def test_dispersion_alone_flags_blocks_that_disagree():
    """Blocks shifted against each other by 5 standard errors: criterion (a)."""
    rng = np.random.default_rng(2)
    blocks = [rng.normal(10.0 + 0.5 * b, 1.0, N) for b in range(B + 1)]
    chk = assess_blocks(blocks, _band(blocks[0]), bootstrap=BOOT)
    assert chk.heavy_tailed and chk.dispersion > chk.dispersion_limit
    assert chk.largest_run_share < DOMINANCE_SHARE
    assert 'scatter' in chk.reasons[0] and len(chk.reasons) == 1
    # The batch-means interval holds the spread of the blocks; the pooled bootstrap does not.
    assert chk.batch_means_band[1] - chk.batch_means_band[0] > \
        3 * (chk.pooled_bootstrap_band[1] - chk.pooled_bootstrap_band[0])
    assert chk.pooled_band == (min(chk.batch_means_band[0], chk.pooled_bootstrap_band[0]),
                               max(chk.batch_means_band[1], chk.pooled_bootstrap_band[1]))


def test_dominance_limit_is_an_exponential_tail_at_small_samples():
    assert dominance_limit(10_000) == pytest.approx(DOMINANCE_SHARE)
    assert dominance_limit(250) == pytest.approx(
        (np.log(250) - np.log(-np.log(1 - DISPERSION_FALSE_ALARM)) - 1) ** 2 / 250)
    assert 0.3 < dominance_limit(250) < 0.4
    # Exponential draws exceed it rarely (the false alarm, 1 %).
    rng = np.random.default_rng(0)
    n, draws = 250, 2000
    x = rng.exponential(size=(draws, n))
    d2 = (x - x.mean(axis=1, keepdims=True)) ** 2
    share = d2.max(axis=1) / d2.sum(axis=1)
    assert np.mean(share > dominance_limit(n)) < 0.03


def test_assess_blocks_is_deterministic_and_checks_its_input():
    a, b = _assess(_heavy, 1), _assess(_heavy, 1)
    assert a.to_dict() == b.to_dict()
    with pytest.raises(ProblemError, match='samples'):
        assess_blocks([np.ones(5)], (1.0, 1.0))
    with pytest.raises(ProblemError, match=r'samples\[1\]'):
        assess_blocks([np.ones(5), np.array([1.0, np.nan])], (1.0, 1.0))
    with pytest.raises(ProblemError, match='band'):
        assess_blocks([np.ones(5), np.ones(5)], (2.0, 1.0))
    with pytest.raises(ProblemError, match='level'):
        assess_blocks([np.ones(5), np.ones(5)], (1.0, 1.0), level=1.0)


def test_block_seeds_share_no_run():
    seeds = block_seeds(7, 10, 4)
    assert seeds == [7, 17, 27, 37, 47]
    runs = [set(range(s, s + 10)) for s in seeds]
    assert sum(len(r) for r in runs) == len(set().union(*runs))


@pytest.fixture(scope='module')
def cell():
    p = load_scenario('paper_range_squared').validate()
    ev = evaluate(p, p.initial_guess())
    return p, ev.states, ev.controls, ev.evolution.P_post


def test_blocks_are_the_monte_carlos_of_disjoint_seeds(cell, monkeypatch):
    problem, X, U, P = cell
    settings = MonteCarloSettings(runs=4, seed=3, execution=ExecutionSettings(filter='iekf'))
    main = monte_carlo(problem, X, U, P, settings)
    seen = []
    real = monte_carlo

    def spy(problem, states, controls, planned_P, s, **kwargs):
        seen.append((s.seed, s.runs, s.execution.filter.name))
        return real(problem, states, controls, planned_P, s, **kwargs)

    monkeypatch.setattr(seed_blocks, 'monte_carlo', spy)
    chk = check_seed_blocks(problem, X, U, P, settings, 2, main=main)
    assert seen == [(7, 4, 'iekf'), (11, 4, 'iekf')]
    assert chk.block_seeds == [3, 7, 11]
    runs = [set(range(s, s + 4)) for s in chk.block_seeds]
    assert not (runs[0] & runs[1]) and not (runs[0] & runs[2]) and not (runs[1] & runs[2])
    assert chk.sum_mse_trace[0] == pytest.approx(main.sum_mse_trace, rel=1e-12)
    for b, first in enumerate(chk.block_seeds[1:], start=1):
        mc = real(problem, X, U, P, dataclasses.replace(settings, seed=first))
        assert chk.sum_mse_trace[b] == pytest.approx(mc.sum_mse_trace, rel=1e-12)
        assert chk.sum_ratio[b] == pytest.approx(mc.sum_ratio, rel=1e-12)
        assert chk.inside[b - 1] == (main.sum_mse_trace_band[0] <= mc.sum_mse_trace
                                     <= main.sum_mse_trace_band[1])
    assert np.mean(run_squared_errors(main)) == pytest.approx(main.sum_mse_trace, rel=1e-12)
    assert chk.band == tuple(main.sum_mse_trace_band)
    assert chk.pooled_runs == sum(chk.used_runs) == 12


def test_check_is_deterministic_and_runs_the_main_block_itself(cell):
    problem, X, U, P = cell
    settings = MonteCarloSettings(runs=3, seed=1)
    first = check_seed_blocks(problem, X, U, P, settings, 1).to_dict()
    again = check_seed_blocks(problem, X, U, P, settings, 1,
                              main=monte_carlo(problem, X, U, P, settings)).to_dict()
    first.pop('elapsed'), again.pop('elapsed')
    assert first == again


def test_check_refuses_a_main_of_other_settings(cell):
    problem, X, U, P = cell
    settings = MonteCarloSettings(runs=3, seed=1)
    main = monte_carlo(problem, X, U, P, settings)
    with pytest.raises(ProblemError, match='main.seed'):
        check_seed_blocks(problem, X, U, P, dataclasses.replace(settings, seed=2), 1, main=main)
    with pytest.raises(ProblemError, match='main.filter'):
        check_seed_blocks(problem, X, U, P, dataclasses.replace(
            settings, execution=ExecutionSettings(filter='iekf')), 1, main=main)
    with pytest.raises(ProblemError, match='blocks'):
        check_seed_blocks(problem, X, U, P, settings, 0, main=main)
