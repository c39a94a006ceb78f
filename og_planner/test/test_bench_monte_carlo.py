"""The batched numpy baseline of ``bench/bench_monte_carlo.py`` computes our Monte Carlo.

With per-run streams (run ``i`` draws ``default_rng(seed + i)``, as the simulator does) the
baseline's ``tr MSE_t`` equals :func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`'s
per step, for the EKF, the IEKF (10 Gauss-Newton iterations in both: ours with a tolerance
no step reaches) and the SLR filter; so the benchmark's ratios compare equal computations.
With one generator for all runs (``plain``) the draws, and so the numbers, differ.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from og_planner.core.estimation.filters import check_filter
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan

_BENCH = Path(__file__).resolve().parents[2] / 'bench' / 'bench_monte_carlo.py'
RUNS, SEED = 20, 7


def _load_bench():
    spec = importlib.util.spec_from_file_location('bench_monte_carlo', _BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules['bench_monte_carlo'] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


bench = _load_bench()


@pytest.fixture(scope='module')
def tlqg():
    p = load_scenario('paper_range_squared').validate()
    res = plan(p, PlanSettings(objective='tlqg'), p.initial_guess())
    return p, (res.states, res.controls, res.planned_P)


# Ours stops iterating when ||x_{i+1} - x_i|| <= tolerance; with 1e-300 only an exactly
# repeated iterate stops it, and the remaining iterations would repeat it: 10 steps as well.
FILTERS = {'ekf': 'ekf', 'iekf': check_filter('iekf', bench.IEKF_ITERATIONS, 1e-300),
           'slr': 'slr'}


@pytest.mark.parametrize('name', sorted(FILTERS))
def test_per_run_streams_reproduce_monte_carlo(tlqg, name):
    p, pl = tlqg
    mc = monte_carlo(p, *pl, MonteCarloSettings(runs=RUNS, seed=SEED,
                                                execution=ExecutionSettings(filter=FILTERS[name])))
    base = bench.baseline_monte_carlo(p, *pl, RUNS, seed=SEED, filter=name, noise='streams')
    assert mc.used_runs == RUNS
    np.testing.assert_allclose(base.mse_trace, mc.mse_trace, rtol=1e-9, atol=0)
    np.testing.assert_allclose(base.true_states, mc.true_states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(base.estimates, mc.estimates, rtol=0, atol=1e-9)
    np.testing.assert_allclose(base.mean_nees, mc.mean_nees, rtol=1e-9, atol=0)
    assert base.sum_mse_trace == pytest.approx(mc.sum_mse_trace, rel=1e-9)


def test_benchmark_iekf_stops_at_its_tolerance_close_to_ten_steps(tlqg):
    """The benchmark's IEKF (default tolerance, cap 10) agrees with 10 steps to 1e-9."""
    p, pl = tlqg
    mc = bench.ours(p, pl, RUNS, SEED, 'iekf')
    assert mc.filter.max_iterations == bench.IEKF_ITERATIONS
    base = bench.baseline_monte_carlo(p, *pl, RUNS, seed=SEED, filter='iekf')
    assert base.sum_mse_trace == pytest.approx(mc.sum_mse_trace, rel=bench.CHECK_RTOL)


def test_streams_are_the_simulators_draws_and_plain_differs(tlqg):
    p, pl = tlqg
    K, n, L = pl[1].shape[0], p.start_mean.size, p.landmarks.shape[0]
    dim = n + K * (n + L)
    streams = bench.standard_draws(3, dim, SEED, 'streams')
    for i in range(3):
        rng = np.random.default_rng(SEED + i)
        split = np.concatenate([rng.standard_normal(n)]
                               + [rng.standard_normal(m) for _ in range(K) for m in (n, L)])
        np.testing.assert_array_equal(streams[i], split)
    mc = monte_carlo(p, *pl, MonteCarloSettings(runs=RUNS, seed=SEED))
    plain = bench.baseline_monte_carlo(p, *pl, RUNS, seed=SEED, noise='plain')
    assert not np.allclose(plain.true_states, mc.true_states)


def test_baseline_refuses_what_it_does_not_implement(tlqg):
    p, pl = tlqg
    with pytest.raises(ValueError, match='filter'):
        bench.baseline_monte_carlo(p, *pl, 2, filter='ukf')
    with pytest.raises(ValueError, match='noise'):
        bench.baseline_monte_carlo(p, *pl, 2, noise='sobol')
    with pytest.raises(ValueError, match='range-squared'):
        bench.baseline_monte_carlo(p.copy(observation_model='range'), *pl, 2)
