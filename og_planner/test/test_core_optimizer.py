"""Problems 2/3 solved by plan().

Feasibility, the paper's ordering of results, honest status reporting, bad-input handling.
"""

import json

import numpy as np
import pytest

from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario
from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.gramian import DEFAULT_MEASURE, check_measure
from og_planner.core.planning.objectives import check_objective

FEAS = 1e-9


def _feasible(problem, res):
    U, X = res.controls, res.states
    assert np.all(np.sum(U**2, axis=1) <= problem.control_bound**2 + FEAS)
    assert np.sum((X[-1, :2] - problem.goal) ** 2) <= problem.goal_radius**2 + FEAS


@pytest.fixture(scope="module")
def paper_results():
    out = {}
    for name in PAPER_SCENARIOS:
        p = load_scenario(name)
        out[name] = (p, evaluate(p, p.initial_controls), plan(p, PlanSettings("tlqg")),
                     plan(p, PlanSettings("og")))
    return out


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_tlqg_beats_initial_and_og(paper_results, name):
    p, init, tlqg, og = paper_results[name]
    assert init.status == "evaluated"
    assert tlqg.status == "converged", tlqg.message
    assert og.status == "converged", og.message
    _feasible(p, tlqg)
    _feasible(p, og)
    assert tlqg.sum_trace <= init.sum_trace
    assert tlqg.sum_trace <= og.sum_trace
    assert tlqg.objective_value == pytest.approx(tlqg.sum_trace, rel=1e-12)  # W = 0
    assert og.objective_value == pytest.approx(og.measures["condition_number"], rel=1e-12)
    assert tlqg.trace_per_step.shape == (p.horizon + 1,)
    assert tlqg.iterations > 0 and tlqg.solve_time > 0


def test_sfim_equals_og_for_constant_noise():
    p = load_scenario("paper_range_squared")
    a = plan(p, PlanSettings("og", "condition_number"))
    b = plan(p, PlanSettings("sfim", "condition_number"))
    np.testing.assert_allclose(a.controls, b.controls, atol=1e-6)


def test_og_plan_insensitive_to_covariances_tlqg_not():
    p = load_scenario("paper_range_squared")
    q = p.copy(initial_covariance=[[0.4, 0.0], [0.0, 0.1]], process_noise=[[0.01, 0.0], [0.0, 0.2]],
               measurement_noise=0.5)
    og_p, og_q = plan(p, PlanSettings("og")), plan(q, PlanSettings("og"))
    np.testing.assert_array_equal(og_p.controls, og_q.controls)
    assert og_p.objective_value == og_q.objective_value
    t_p, t_q = plan(p, PlanSettings("tlqg")), plan(q, PlanSettings("tlqg"))
    assert abs(t_p.objective_value - t_q.objective_value) > 1e-3
    assert np.abs(t_p.controls - t_q.controls).max() > 1e-3


@pytest.mark.parametrize("measure",
                         ["det_inv", "trace_inv", "neg_trace", "inv_lambda_min", "inv_lambda_max"])
def test_other_measures_converge_to_a_better_feasible_path(measure):
    p = load_scenario("paper_range_squared")
    res = plan(p, PlanSettings("og", measure))
    assert res.status == "converged", res.message
    _feasible(p, res)
    assert res.measure == measure
    assert res.objective_value == pytest.approx(res.measures[measure], rel=1e-12)  # W = 0
    assert res.objective_value < evaluate(p, p.initial_controls).measures[measure]


def test_check_objective_is_the_one_name_check():
    assert check_objective("tlqg") == ("tlqg", None)
    assert check_objective("tlqg", "det_inv") == ("tlqg", None)
    assert check_objective("og") == ("og", DEFAULT_MEASURE)
    assert check_objective("sfim", "det_inv") == ("sfim", "det_inv")
    assert check_objective("initial", extra_objectives=("initial",)) == ("initial", None)
    with pytest.raises(ProblemError, match="^default_objective = 'initial'"):
        check_objective("initial", objective_field="default_objective")
    with pytest.raises(ProblemError, match="^og_measure = 'x'"):
        check_objective("tlqg", "x", measure_field="og_measure")
    with pytest.raises(ProblemError, match="^og_measure = 'y'"):
        check_objective("og", None, measure_field="og_measure", default_measure="y")
    with pytest.raises(ProblemError, match="^measure = 'z'"):
        check_measure("z")
    with pytest.raises(ProblemError, match="^measure = 'bar'"):
        PlanFunctions(load_scenario("paper_range"), "tlqg", "bar")  # checked, also for tlqg


def test_unicycle_plan():
    p = load_scenario("paper_range").copy(
        motion_model="unicycle", start_mean=[-1.5, -0.5, 1.4],
        initial_covariance=np.diag([0.25, 0.25, 0.01]).tolist(),
        process_noise=np.diag([0.1, 1.0, 0.01]).tolist(), initial_controls=None)
    res = plan(p, PlanSettings("tlqg"))
    assert res.status == "converged", res.message
    _feasible(p, res)
    assert res.sum_trace <= evaluate(p, p.initial_guess()).sum_trace


def test_status_iteration_and_time_limits():
    p = load_scenario("paper_range")
    r = plan(p, PlanSettings("tlqg", max_iterations=2))
    assert r.status == "iteration_limit" and not r.success and r.iterations == 2
    r = plan(p, PlanSettings("tlqg", time_limit=1e-9))
    assert r.status == "time_limit" and not r.success
    assert np.all(np.isfinite(r.controls))


def test_failed_not_raised_when_path_hits_landmark():
    p = load_scenario("paper_range")
    q = p.copy(start_mean=[0.2, 0.0], goal=[0.2, 0.5], initial_controls=None)
    # H_0 undefined: the start sits on landmark 0
    res = plan(q, PlanSettings("og", "condition_number"))
    assert res.status == "failed" and "landmark 0" in res.message
    res = plan(q, PlanSettings("tlqg"))  # T-LQG never linearizes at x_0: no error
    assert res.status in ("converged", "iteration_limit"), res.message
    assert np.all(np.isfinite(res.controls))


def test_bad_input_raises():
    p = load_scenario("paper_range")
    with pytest.raises(ProblemError, match="^objective = 'foo'"):
        plan(p, PlanSettings("foo"))
    with pytest.raises(ProblemError, match="^measure = 'bar'"):
        plan(p, PlanSettings("og", "bar"))
    with pytest.raises(ProblemError, match="^initial_controls = "):
        plan(p, PlanSettings("tlqg"), initial_controls=np.zeros((3, 2)))
    with pytest.raises(ProblemError, match="^max_iterations = "):
        plan(p, PlanSettings("tlqg", max_iterations=0))
    with pytest.raises(ProblemError, match="^controls = "):
        evaluate(p, np.full((7, 2), np.nan))


def test_result_to_dict_is_json():
    p = load_scenario("paper_range_low_noise")
    res = plan(p, PlanSettings("tlqg"))
    d = json.loads(json.dumps(res.to_dict()))
    assert d["status"] == "converged" and len(d["controls"]) == 7 and len(d["trace_per_step"]) == 8
    assert set(d["measures"]) == {"det_inv", "trace_inv", "neg_trace", "inv_lambda_min",
                                  "inv_lambda_max", "condition_number"}


def test_no_dense_slsqp_fallback_for_long_horizons():
    """Above SLSQP_FALLBACK_MAX_VARIABLES the interior point has no dense SLSQP fallback.

    Its dense workspace would need 128 B (K m)^2; the status says why.
    """
    from og_planner.core.planning.optimizer import SLSQP_FALLBACK_MAX_VARIABLES
    K = SLSQP_FALLBACK_MAX_VARIABLES // 2 + 1
    p = load_scenario("paper_range_squared")
    # the goal is exactly at reach: K r_u + r_g = distance, so the constraints have no
    # interior (the interior point has no strictly feasible start)
    d = float(np.hypot(*(np.asarray(p.goal) - p.start_mean[:2])))
    for K_ in (K, 7):
        ru = (d - p.goal_radius) / K_
        while K_ * ru + p.goal_radius < d:  # validation's test, in floating point
            ru = np.nextafter(ru, np.inf)
        r = plan(p.copy(horizon=K_, control_bound=ru, initial_controls=None), PlanSettings("tlqg"))
        if K_ == K:
            assert r.status == "infeasible" and "no SLSQP fallback" in r.message, r.message
        else:  # a short horizon still gets SLSQP, which finds the boundary solution
            assert r.message.startswith("SLSQP") and r.success, r.message
