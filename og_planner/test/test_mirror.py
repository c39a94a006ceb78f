"""The mirror_aware objective: the mirror line, closed forms, exact gradients, the solve."""

import numpy as np
import pytest

from og_planner.core.models.errors import ProblemError
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.mirror import MirrorModel, mirror_line
from og_planner.core.planning.objectives import PlanFunctions, check_objective
from og_planner.core.planning.optimizer import PlanSettings, plan


def _central_fd(f, z, eps=1e-6):
    eye = np.eye(z.size)
    return np.array([(f.fun(z + eps * e) - f.fun(z - eps * e)) / (2 * eps) for e in eye])


def _point(problem, seed=0, scale=0.05):
    rng = np.random.default_rng(seed)
    return problem.initial_guess().reshape(-1) + scale * rng.standard_normal(2 * problem.horizon)


def test_mirror_line_of_two_beacons_and_the_prior_ratio():
    p = load_scenario("paper_range")  # beacons (0.2, 0), (0.6, 0.3); start (-1.5, -0.5)
    line, reason = mirror_line(p)
    assert line is not None and "mirror" in reason
    c, nrm = line
    assert abs(float(nrm @ np.array([0.4, 0.3]))) < 1e-12  # normal to the beacon line
    m = MirrorModel(p)
    # signed distance of the start from the line: |(-1.7, -0.5) . (-0.6, 0.8)| = 0.62
    assert np.linalg.norm(m.delta) == pytest.approx(1.24, abs=1e-12)
    assert m.l0 == pytest.approx(0.5 * 1.24 ** 2 / 0.25, abs=1e-12)  # P0 = 0.25 I
    # the mirror of the start measures the same ranges
    x0 = np.asarray(p.start_mean, dtype=float)
    obs = p.observation()
    assert np.allclose(obs.h(x0), obs.h(x0 - m.delta), atol=1e-12)


def test_a_path_along_the_line_keeps_the_mirror_weight():
    """Moving parallel to the beacon line keeps h(x) = h(x'): l_t stays l_0."""
    p = load_scenario("paper_range")
    m = MirrorModel(p)
    along = np.array([0.8, 0.6]) * 0.1
    X = np.asarray(p.start_mean, dtype=float) + np.arange(p.horizon + 1)[:, None] * along
    value = m.forward(X)
    w0 = 1.0 / (1.0 + np.exp(m.l0))
    assert np.allclose(m.log_ratio, m.l0, atol=1e-9)
    assert value == pytest.approx(p.horizon * w0 * (1 - w0) * 1.24 ** 2, rel=1e-9)


def test_collinear_three_beacons_have_a_mirror_and_bearing_rows_none():
    p = load_scenario("paper_range").copy(landmarks=[[0.2, 0.0], [0.6, 0.3], [1.0, 0.6]],
                                         landmark_ids=[0, 1, 2])
    assert mirror_line(p)[0] is not None
    q = load_scenario("paper_range").copy(observation_model="bearing")
    line, reason = mirror_line(q)
    assert line is None and "bearing" in reason


def test_gradient_matches_central_differences_with_a_mirror():
    p = load_scenario("paper_range")
    f = PlanFunctions(p, "mirror_aware")
    for seed in (0, 1):
        z = _point(p, seed)
        g = f.grad(z)
        fd = _central_fd(f, z)
        assert np.max(np.abs(g - fd)) <= 1e-6 * max(1.0, np.max(np.abs(g)))
        # and the mirror term alone is not zero there (the test can fail)
        assert f.fun(z) - PlanFunctions(p, "tlqg").fun(z) > 1e-4


def test_gradient_with_distance_dependent_noise():
    p = load_scenario("paper_range").copy(distance_coeff=0.01)
    f = PlanFunctions(p, "mirror_aware")
    z = _point(p, 2)
    assert np.allclose(f.grad(z), _central_fd(f, z), rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["paper_range_squared", "paper_range_low_noise"])
def test_no_mirror_equals_tlqg(name):
    p = load_scenario(name)
    f, t = PlanFunctions(p, "mirror_aware"), PlanFunctions(p, "tlqg")
    assert not f.mirror.exists and "not collinear" in f.mirror.reason
    z = _point(p)
    assert f.fun(z) == t.fun(z)
    assert np.array_equal(f.grad(z), t.grad(z))
    assert np.array_equal(f.hess(z), t.hess(z))


def test_objective_name_is_checked():
    assert check_objective("mirror_aware") == ("mirror_aware", None)
    assert PlanSettings(objective="mirror_aware").objective == "mirror_aware"
    with pytest.raises(ProblemError):
        check_objective("mirror")


def test_plan_solves_and_says_whether_a_mirror_exists():
    p = load_scenario("paper_range")
    r = plan(p, PlanSettings(objective="mirror_aware", max_iterations=60))
    assert r.status in ("converged", "iteration_limit") and np.isfinite(r.objective_value)
    assert "mirror across the line" in r.message
    assert r.constraint_violation <= 1e-9
    t = plan(p, PlanSettings(objective="tlqg", max_iterations=60))
    # the mirror term is >= 0, so the optimum of the sum is not below the T-LQG optimum
    assert r.objective_value >= t.objective_value - 1e-6
    q = plan(load_scenario("paper_range_low_noise"),
             PlanSettings(objective="mirror_aware", max_iterations=30))
    assert "no mirror" in q.message


def test_the_report_plans_mirror_aware_only_where_a_mirror_exists():
    from og_planner.report.experiments import offline_record
    from og_planner.report.records import CONDITIONAL_PLANS

    assert not CONDITIONAL_PLANS['mirror_aware'](load_scenario("paper_range_squared"))
    rec = offline_record('paper_range', runs=2, execution_seed=None, max_iterations=20,
                         replan_modes=())
    labels = [p.label for p in rec.plans]
    assert labels[-1] == 'mirror_aware' and 'lin_aware' in labels
    mirror = rec.plans[-1]
    assert mirror.filter == 'ekf' and "mirror across the line" in mirror.message
    assert {'ekf', 'iekf'} <= set(mirror.executions)  # Monte-Carlo'd like the others
