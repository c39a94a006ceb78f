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


def test_mirror_line_of_two_beacons():
    p = load_scenario("paper_range")  # beacons (0.2, 0), (0.6, 0.3)
    line, reason = mirror_line(p)
    assert line is not None and "mirror" in reason
    c, nrm = line
    assert abs(float(nrm @ np.array([0.4, 0.3]))) < 1e-12  # normal to the beacon line
    assert abs(float((np.array([0.2, 0.0]) - c) @ nrm)) < 1e-12
    # the reflection of any point measures the same ranges
    x = np.array([-1.5, -0.5])
    xm = x - 2.0 * float((x - c) @ nrm) * nrm
    obs = p.observation()
    assert np.allclose(obs.h(x), obs.h(xm), atol=1e-12)


def test_mirror_term_closed_form():
    """Start (-1.5, -0.5) is 0.62 m from the line; with Sigma = 0.25 I, l = 2 s^2 / 0.25."""
    p = load_scenario("paper_range")
    m = MirrorModel(p)
    K = p.horizon
    X = np.tile([-1.5, -0.5], (K + 1, 1))
    S = np.tile(0.25 * np.eye(2), (K + 1, 1, 1))
    value = m.forward(X, S)
    l_ = 2.0 * 0.62 ** 2 / 0.25
    w = 1.0 / (1.0 + np.exp(l_))
    assert np.allclose(m.log_ratio[1:], l_, atol=1e-12)
    assert value == pytest.approx(K * w * (1 - w) * (2 * 0.62) ** 2, rel=1e-12)
    # on the line the two hypotheses coincide: no spread
    on = np.tile([0.2, 0.0], (K + 1, 1))
    assert m.forward(on, S) == pytest.approx(0.0, abs=1e-15)


def test_mirror_adjoint_against_central_differences():
    p = load_scenario("paper_range")
    m = MirrorModel(p)
    rng = np.random.default_rng(3)
    K = p.horizon
    X = np.array([-0.2, 0.4]) + 0.3 * rng.standard_normal((K + 1, 2))
    A = rng.standard_normal((K + 1, 2, 2))
    S = 0.2 * np.eye(2) + 0.1 * A @ np.swapaxes(A, 1, 2)
    m.forward(X, S)
    xbar, Sbar = m.backward()
    eps = 1e-6
    for t in range(1, K + 1):
        for i in range(2):
            Xp, Xm = X.copy(), X.copy()
            Xp[t, i] += eps
            Xm[t, i] -= eps
            fd = (m.forward(Xp, S) - m.forward(Xm, S)) / (2 * eps)
            assert xbar[t, i] == pytest.approx(fd, abs=1e-7)
        for i, j in ((0, 0), (1, 1), (0, 1)):
            E = np.zeros((K + 1, 2, 2))
            E[t, i, j] = E[t, j, i] = eps
            fd = (m.forward(X, S + E) - m.forward(X, S - E)) / (2 * eps)
            got = Sbar[t, i, j] * (1 if i == j else 2)  # symmetric perturbation
            assert got == pytest.approx(fd, abs=1e-7)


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
        # and the mirror term is not zero there (the test can fail)
        assert f.fun(z) - PlanFunctions(p, "lin_aware").fun(z) > 1e-3


def test_gradient_with_distance_dependent_noise():
    p = load_scenario("paper_range").copy(distance_coeff=0.01)
    f = PlanFunctions(p, "mirror_aware")
    z = _point(p, 2)
    assert np.allclose(f.grad(z), _central_fd(f, z), rtol=0, atol=1e-6)


@pytest.mark.parametrize("name", ["paper_range_squared", "paper_range_low_noise"])
def test_no_mirror_equals_lin_aware(name):
    p = load_scenario(name)
    f, t = PlanFunctions(p, "mirror_aware"), PlanFunctions(p, "lin_aware")
    assert not f.mirror.exists and "not collinear" in f.mirror.reason
    z = _point(p)
    assert f.fun(z) == t.fun(z)
    assert np.array_equal(f.grad(z), t.grad(z))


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
    assert r.filter == "slr" and r.planned_P is not None  # lin_aware's promise
    q = plan(load_scenario("paper_range_low_noise"),
             PlanSettings(objective="mirror_aware", max_iterations=30))
    assert "no mirror" in q.message


def test_the_report_plans_mirror_aware_only_where_a_mirror_exists(tmp_path):
    from og_planner.report.experiments import offline_record
    from og_planner.report.records import CONDITIONAL_PLANS
    from og_planner.report.writer import write_report

    assert not CONDITIONAL_PLANS['mirror_aware'](load_scenario("paper_range_squared"))
    rec = offline_record('paper_range', runs=2, execution_seed=None, max_iterations=20,
                         replan_modes=())
    labels = [p.label for p in rec.plans]
    assert labels[-1] == 'mirror_aware' and 'lin_aware' in labels
    mirror = rec.plans[-1]
    assert mirror.filter == 'slr' and "mirror across the line" in mirror.message
    assert {'ekf', 'iekf'} <= set(mirror.executions)  # Monte-Carlo'd like the others
    text = write_report(rec, tmp_path)['report'].read_text(encoding='utf-8')
    assert 'mirror-aware' in text or 'mirror_aware' in text
