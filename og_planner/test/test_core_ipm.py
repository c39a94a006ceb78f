"""Interior-point Newton solver (og_planner.core.planning.ipm) and its use by plan()."""

import numpy as np
import pytest

from og_planner.core.models.errors import ProblemError
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.ipm import IPMOptions, _boundary_step, ipm_solve


def test_ipm_projection_onto_ball():
    """Minimize ||z - a||^2 s.t. 1 - ||z||^2 >= 0  ->  z* = a / ||a||, lam* = ||a|| - 1."""
    a = np.array([2.0, -1.0, 0.5])
    res = ipm_solve(
        lambda z: float((z - a) @ (z - a)),
        lambda z: 2.0 * (z - a),
        lambda z: 2.0 * np.eye(3),
        lambda z: np.array([1.0 - z @ z]),
        lambda z: -2.0 * z[None, :],
        lambda lam: -2.0 * lam[0] * np.eye(3),
        lambda d: np.array([-(d @ d)]),
        np.zeros(3),
        IPMOptions(tol=1e-10),
    )
    assert res.status == "converged"
    np.testing.assert_allclose(res.z, a / np.linalg.norm(a), atol=1e-8)
    assert res.lam[0] == pytest.approx(np.linalg.norm(a) - 1.0, rel=1e-6)


def test_boundary_step_matches_brute_force():
    rng = np.random.default_rng(5)
    tau = 0.99
    for _ in range(500):
        c = rng.uniform(0.01, 1.0, 5)
        b = rng.normal(size=5)
        d = rng.normal(size=5) * rng.integers(0, 2, 5)  # include linear (d = 0) cases
        a = _boundary_step(c, b, d, tau)
        grid = np.linspace(0.0, a, 101)[:, None]
        assert (d * grid**2 + b * grid + tau * c).min() >= -1e-12
        if a < 1.0:  # the bound is tight
            assert (d * (1.001 * a) ** 2 + b * 1.001 * a + tau * c).min() < 0.0


def test_ipm_rejects_infeasible_start():
    res = ipm_solve(lambda z: 0.0, lambda z: z * 0, lambda z: np.eye(1), lambda z: np.array([-1.0]),
                    lambda z: np.ones((1, 1)), lambda lam: np.zeros((1, 1)), lambda d: np.zeros(1),
                    np.zeros(1))
    assert res.status == "failed"


#: Largest relative difference of the T-LQG objective between the interior point and SLSQP.
#: Measured: 1.1e-9 (paper_range_squared), 1.2e-9 (paper_range), 3.8e-4
#: (paper_range_low_noise, where SLSQP ends in a different local optimum, 0.04 % lower).
AGREE_REL = 1e-3


@pytest.mark.parametrize("name", ["paper_range_squared", "paper_range", "paper_range_low_noise"])
def test_ipm_and_slsqp_agree_on_kkt_points(name):
    p = load_scenario(name)
    a = plan(p, PlanSettings("tlqg", method="ipm"))
    b = plan(p, PlanSettings("tlqg", method="slsqp"))
    assert a.status == b.status == "converged"
    assert a.message.startswith("interior point") and b.message.startswith("SLSQP")
    for r in (a, b):
        assert r.constraint_violation <= 1e-9
        assert r.objective_value == pytest.approx(r.sum_trace, rel=1e-12)  # W = 0
    # both are local optima of a nonconvex problem: the same value to AGREE_REL, each
    # better than the initial path
    assert a.objective_value == pytest.approx(b.objective_value, rel=AGREE_REL)
    assert max(a.sum_trace, b.sum_trace) < evaluate(p, p.initial_controls).sum_trace


def test_ipm_from_infeasible_start_moves_inside():
    p = load_scenario("paper_range_squared")
    U0 = p.initial_controls * 3.0  # violates ||u|| <= r_u and the goal
    r = plan(p, PlanSettings("tlqg"), initial_controls=U0)
    assert r.status == "converged" and "interior" in r.message
    assert r.constraint_violation <= 1e-9


def test_ipm_not_available_for_unicycle():
    p = load_scenario("paper_range").copy(
        motion_model="unicycle", start_mean=[-1.5, -0.5, 1.4],
        initial_covariance=np.diag([0.25, 0.25, 0.01]).tolist(),
        process_noise=np.diag([0.1, 1.0, 0.01]).tolist(), initial_controls=None)
    with pytest.raises(ProblemError, match="^method = 'ipm'"):
        plan(p, PlanSettings("tlqg", method="ipm"))
    with pytest.raises(ProblemError, match="^method = 'newton'"):
        plan(p, PlanSettings("tlqg", method="newton"))


def _ball_problem(target, tol=1e-10, **kw):
    """Build min ||z - target||^2 s.t. 1 - ||z||^2 >= 0 (the callables for ipm_solve)."""
    t = np.asarray(target, dtype=float)
    n = t.size
    return dict(
        fun=lambda z: float((z - t) @ (z - t)),
        grad=lambda z: 2.0 * (z - t),
        hess=lambda z: 2.0 * np.eye(n),
        cons=lambda z: np.array([1.0 - z @ z]),
        cons_jac=lambda z: -2.0 * z[None, :],
        cons_hess=lambda lam: -2.0 * lam[0] * np.eye(n),
        cons_curv=lambda d: np.array([-(d @ d)]),
        options=IPMOptions(tol=tol, **kw))


def test_second_order_correction_slides_along_a_curved_boundary():
    """At a small barrier parameter, from c = 2e-5 and 3.5 rad (in angle) from the solution.

    Plain Newton steps leave the circle and are cut by the fraction-to-the-boundary rule to
    tiny steps; the corrected arc follows it.  Both reach the same KKT point; the correction
    needs far fewer iterations and is used only when it is switched on.
    """
    target = 3.0 * np.array([np.cos(-2.5), np.sin(-2.5)])
    z0 = 0.99999 * np.array([np.cos(1.0), np.sin(1.0)])
    on = ipm_solve(z0=z0, **_ball_problem(target, mu0=1e-3, stall_iter=0))
    off = ipm_solve(z0=z0,
                    **_ball_problem(target, mu0=1e-3, stall_iter=0, second_order_correction=False))
    assert on.status == off.status == "converged"
    expected = target / np.linalg.norm(target)
    np.testing.assert_allclose(on.z, expected, atol=1e-8)
    np.testing.assert_allclose(off.z, expected, atol=1e-8)
    assert on.corrections > 0 and off.corrections == 0
    assert 3 * on.iterations < off.iterations, (on.iterations, off.iterations)


def test_acceptable_level_stops_a_stalled_solve_and_says_so():
    """A tolerance below round-off can never be met: the acceptable-point test ends the solve."""
    target = np.array([2.0, -1.0, 0.5])
    res = ipm_solve(z0=np.zeros(3), **_ball_problem(target, tol=1e-30))
    assert res.status == "converged" and "acceptable level" in res.message
    assert res.kkt_error <= 1e-6 and res.iterations < 200
    np.testing.assert_allclose(res.z, target / np.linalg.norm(target), atol=1e-6)
    strict = ipm_solve(z0=np.zeros(3),
                       **_ball_problem(target, tol=1e-30, acceptable_iter=10**6, stall_iter=0))
    assert strict.status == "iteration_limit"


def test_stall_test_gives_up_and_says_so():
    """No 10x progress of the KKT error in stall_iter iterations: failed, 'stalled'.

    plan() then continues with SLSQP from the last iterate.
    """
    target = np.array([2.0, -1.0, 0.5])
    res = ipm_solve(z0=np.zeros(3),
                    **_ball_problem(target, tol=1e-30, acceptable_iter=10**6, stall_iter=20))
    assert res.status == "failed" and res.message.startswith("stalled")
    assert 20 <= res.iterations < 200
    np.testing.assert_allclose(res.z, target / np.linalg.norm(target), atol=1e-6)


@pytest.mark.parametrize("name", ["paper_range_squared", "paper_range"])
def test_ball_constraints_second_order_data_is_exact(name):
    """Check the exact curvature data of the ball constraints.

    The interior point needs them for its boundary step and its second-order correction:
    c(z + d) = c + A d + curv(d) and d^T (sum lam_i Hess c_i) d = 2 lam . curv(d).
    """
    from og_planner.core.planning.objectives import PlanFunctions
    from og_planner.core.planning.ball_constraints import BallConstraints

    f = PlanFunctions(load_scenario(name), "tlqg")
    bc = BallConstraints(f)
    rng = np.random.default_rng(11)
    for _ in range(20):
        z = 0.3 * rng.normal(size=f.n_vars)
        d = rng.normal(size=f.n_vars)
        lam = rng.uniform(size=f.K + 1)
        np.testing.assert_allclose(bc.cons(z + d), bc.cons(z) + bc.jac(z) @ d + bc.curv(d),
                                   rtol=1e-10, atol=1e-10)
        assert d @ bc.hess(lam) @ d == pytest.approx(2.0 * lam @ bc.curv(d), rel=1e-10)
