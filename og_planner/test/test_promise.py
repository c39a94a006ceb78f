"""Plan against execution (core/promise.py).

The verdict "promise kept", its bootstrap interval (core/consistency.py), comparisons of
plans x filters, and bad input.
"""

import numpy as np
import pytest

from og_planner.core.estimation.consistency import bootstrap_mean_band
from og_planner.core.models.errors import ProblemError
from og_planner.core.estimation.filters import check_filter
from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.evaluation.promise import (
    PROMISE_FACTOR,
    compare_executions,
    execute_plan,
    promise_verdict,
)
from og_planner.core.models.scenarios import load_scenario


@pytest.fixture(scope="module")
def low_noise():
    p = load_scenario("paper_range_low_noise").validate()
    return p, {"initial": evaluate(p, p.initial_guess()),
               "lin_aware": plan(p, PlanSettings("lin_aware"))}


def test_bootstrap_band_is_a_percentile_interval_of_the_mean():
    rng = np.random.default_rng(0)
    x = rng.exponential(size=(4000, 3))
    band, sum_band = bootstrap_mean_band(x, 2000, 0.95, 0)
    se = x.std(axis=0, ddof=1) / np.sqrt(x.shape[0])
    np.testing.assert_allclose(band[0], x.mean(0) - 1.96 * se, rtol=0.02)
    np.testing.assert_allclose(band[1], x.mean(0) + 1.96 * se, rtol=0.02)
    s = x[:, 1:].sum(axis=1)
    half = 1.96 * s.std(ddof=1) / np.sqrt(s.size)
    assert sum_band[0] == pytest.approx(s.mean() - half, rel=0.02)
    assert sum_band[1] == pytest.approx(s.mean() + half, rel=0.02)


def test_verdict_against_the_plans_own_promise(low_noise):
    p, plans = low_noise
    la = plans["lin_aware"]
    assert la.filter == "slr" and plans["initial"].filter == "ekf"
    # the plan's own filter model
    assert execute_plan(p, la, MonteCarloSettings(runs=2)).filter.name == "slr"
    mc = execute_plan(p, la, MonteCarloSettings(runs=40, seed=3), "iekf")
    np.testing.assert_allclose(mc.planned_P, la.planned_P)  # lin_aware's own P+, not nominal
    v = promise_verdict(mc, label="lin_aware", objective=la.objective)
    assert v.filter == "iekf" and v.factor == PROMISE_FACTOR and v.runs == 40
    assert v.planned_sum_trace == pytest.approx(la.planned_sum_trace)
    assert v.ratio == pytest.approx(mc.sum_mse_trace / la.planned_sum_trace)
    lo, hi = mc.sum_mse_trace_band
    assert v.ratio_interval == pytest.approx((lo / v.planned_sum_trace, hi / v.planned_sum_trace))
    assert v.ratio_interval[0] <= v.ratio <= v.ratio_interval[1]
    assert v.kept == (v.ratio <= 1.5) and v.kept_surely == (v.ratio_interval[1] <= 1.5)
    strict = promise_verdict(mc, factor=0.5 * v.ratio)
    assert not strict.kept and not strict.kept_surely
    assert v.to_dict()["ratio_interval"] == list(v.ratio_interval)


def test_compare_plans_and_filters(low_noise):
    p, plans = low_noise
    cmp = compare_executions(p, plans, ("ekf", "iekf"), MonteCarloSettings(runs=30, seed=0))
    assert [(v.label, v.filter) for v in cmp.verdicts] == [
        ("initial", "ekf"), ("initial", "iekf"), ("lin_aware", "ekf"), ("lin_aware", "iekf")]
    assert cmp.best.executed_sum_mse == min(v.executed_sum_mse for v in cmp.verdicts)
    mc = monte_carlo(p, plans["initial"].states, plans["initial"].controls,
                     plans["initial"].evolution.P_post, MonteCarloSettings(runs=30, seed=0))
    assert cmp.verdict("initial", "ekf").executed_sum_mse == mc.sum_mse_trace
    assert cmp.to_dict()["best"] == {"label": cmp.best.label, "filter": cmp.best.filter}


def test_bad_input(low_noise):
    p, plans = low_noise
    mc = execute_plan(p, plans["initial"], MonteCarloSettings(runs=3))
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ProblemError, match="^factor = "):
            promise_verdict(mc, factor=bad)
    with pytest.raises(ProblemError, match="^filter = 'ukf'"):
        compare_executions(p, plans, ("ekf", "ukf"), MonteCarloSettings(runs=2))
    with pytest.raises(ProblemError, match="^iekf_max_iterations = 0"):
        execute_plan(p, plans["initial"], MonteCarloSettings(runs=2), check_filter("iekf", 0))
    with pytest.raises(ProblemError, match="^plans = "):
        compare_executions(p, {}, settings=MonteCarloSettings(runs=2))
    with pytest.raises(ProblemError, match="^label = "):
        compare_executions(p, plans, ("ekf",), MonteCarloSettings(runs=2)).verdict("tlqg")
