"""Stage-wise Newton step (:mod:`og_planner.core.planning.stagewise`) against the dense one."""

import time
import tracemalloc

import numpy as np
import pytest

from og_planner.core.planning.objectives import PlanFunctions
from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.ipm import DeadlineError, DenseNewtonSystem, ipm_minimize
from og_planner.core.planning.ball_constraints import BallConstraints
from og_planner.core.planning.stagewise import StagewiseNewtonSystem

SCENARIO_NAMES = ["paper_range_squared", "paper_range", "paper_range_low_noise"]


def _problems():
    """Return the three scenarios at K = 7 and 30, with distance-dependent noise and a weight."""
    out = []
    for name in SCENARIO_NAMES:
        p = load_scenario(name)
        out.append((name, p))
        out.append((f"{name}-K30", p.copy(horizon=30, control_bound=0.3, initial_controls=None)))
    p = load_scenario("paper_range")
    out.append(("range-dR-W", p.copy(distance_coeff=0.05, control_weight=[[0.3, 0.1], [0.1, 0.2]],
                                     horizon=12, initial_controls=None)))
    # uncertain beacons: d^2 R / dp^2 with Hessian and third-derivative terms
    beacons = [(0.01 * np.eye(2)).tolist()] * 2
    out.append(("range-beacons", p.copy(distance_coeff=0.05, landmark_covariances=beacons,
                                        horizon=12, initial_controls=None)))
    out.append(("range-bearing-beacons", p.copy(observation_model="range_bearing",
                                                bearing_noise=0.02, landmark_covariances=beacons,
                                                horizon=12, initial_controls=None)))
    return out


@pytest.mark.parametrize("name,problem", _problems(), ids=[n for n, _ in _problems()])
def test_stagewise_step_equals_dense_step(name, problem):
    """Same Newton step to 1e-10 and the same inertia decision on random points/multipliers."""
    f = PlanFunctions(problem, "tlqg")
    bc = BallConstraints(f)
    rng = np.random.default_rng(7)
    scale = 1.7
    decisions = set()
    for _ in range(15):
        z = rng.uniform(-1.0, 1.0, f.n_vars) * (0.7 * problem.control_bound)
        lam = rng.uniform(0.0, 2.0, f.K + 1)
        sig = lam / np.abs(bc.cons(z))
        dense = DenseNewtonSystem(lambda x: f.hess(x) / scale, bc.jac, bc.hess)
        stage = StagewiseNewtonSystem(f, scale)
        for s in (dense, stage):
            s.linearize(z)
            s.assemble(lam, sig)
        v = rng.normal(size=f.K + 1)
        d = rng.normal(size=f.n_vars)
        np.testing.assert_allclose(stage.jac_t(v), dense.jac_t(v), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(stage.jac(d), dense.jac(d), rtol=1e-13, atol=1e-13)
        for delta in (0.0, 1e-3, 1e-1, 10.0):
            ok = dense.factor(delta)
            assert stage.factor(delta) == ok, delta
            decisions.add(ok)
            if ok:
                for rhs in (rng.normal(size=f.n_vars), -dense.jac_t(sig * bc.curv(d))):
                    x_dense, x_stage = dense.solve(rhs), stage.solve(rhs)
                    err = np.abs(x_stage - x_dense).max() / np.abs(x_dense).max()
                    assert err <= 1e-10, err
    assert True in decisions  # positive definite cases were solved


def test_inertia_decision_on_indefinite_systems():
    """Negative multipliers on the balls make the matrix indefinite: both reject it."""
    p = load_scenario("paper_range").copy(horizon=20, initial_controls=None)
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    rng = np.random.default_rng(3)
    seen = set()
    for _ in range(30):
        z = rng.uniform(-0.5, 0.5, f.n_vars)
        lam = rng.uniform(-3.0, 1.0, f.K + 1)  # negative: -lam Hess c is negative definite
        sig = np.zeros(f.K + 1)
        dense = DenseNewtonSystem(f.hess, bc.jac, bc.hess)
        stage = StagewiseNewtonSystem(f, 1.0)
        for s in (dense, stage):
            s.linearize(z)
            s.assemble(lam, sig)
        for delta in (0.0, 1.0, 1e2, 1e4):
            ok = dense.factor(delta)
            assert stage.factor(delta) == ok
            seen.add(ok)
    assert seen == {True, False}


def _perturbed_problems(n, seed=11):
    """``n`` well-conditioned problems: the paper's three-landmark layouts, perturbed.

    Bases alternate between ``paper_range_squared`` and ``paper_range_low_noise`` (three
    landmarks around the path: the state is observable everywhere), K cycles through 7, 25
    and 40 with the bound scaled so that K r_u stays the same; landmarks move by N(0, 0.15^2)
    and the start by N(0, 0.2^2). Problems with one or two landmarks (the earlier random
    set) have long inertia-correction paths whose iteration counts round-off decides.
    """
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        base = load_scenario(("paper_range_squared", "paper_range_low_noise")[i % 2])
        K = (7, 25, 40)[i % 3]
        lms = np.asarray(base.landmarks) + rng.normal(0.0, 0.15, np.shape(base.landmarks))
        start = np.asarray(base.start_mean) + rng.normal(0.0, 0.2, 2)
        out.append(base.copy(horizon=K, landmarks=lms.tolist(), start_mean=start.tolist(),
                             control_bound=0.8 * 7 / K * 1.5, initial_controls=None))
    return out


#: Which of :func:`_perturbed_problems` (seed 11) the solver comparison uses: all of the
#: first 13 but #1 (K = 25: 107 stage-wise against 112 dense iterations here, 103 against 98
#: under OpenBLAS's Prescott kernels — a long inertia-correction path, where round-off
#: decides how many iterations it takes). Each of the others takes the same iterations with
#: both solvers, with the default and with the Prescott kernels (measured, issue 19).
PERTURBED = (0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
#: The dense reference's iterations on a well-conditioned problem are at most this (57 seen).
WELL_CONDITIONED_ITERATIONS = 80


def _comparison_problems():
    perturbed = _perturbed_problems(max(PERTURBED) + 1)
    return [(n, load_scenario(n)) for n in SCENARIO_NAMES] + [
        (f"perturbed-{i}", perturbed[i]) for i in PERTURBED]


@pytest.mark.parametrize("name,problem", _comparison_problems(),
                         ids=[n for n, _ in _comparison_problems()])
def test_stagewise_solver_matches_dense_solver(name, problem):
    """The whole solver, structured against dense, on well-conditioned problems.

    Both converge in the interior point, their objectives agree to 1e-9 (relative), the KKT
    residual is small, and the iteration counts agree to 2 + 10 %: the two take the same
    steps up to round-off, and on these problems round-off does not change the path (the
    counts are equal on every machine measured; the slack is for a CPU that rounds
    differently, not the factor 2 an ill-conditioned problem needed, issue 19).
    """
    a = plan(problem, PlanSettings("tlqg", newton="stagewise"))
    b = plan(problem, PlanSettings("tlqg", newton="dense"))
    assert b.status == "converged", (name, b.message)
    assert a.status == "converged", (name, a.message)
    assert "SLSQP" not in a.message + b.message, (name, a.message, b.message)
    assert b.iterations <= WELL_CONDITIONED_ITERATIONS, (name, b.iterations)
    for r in (a, b):
        assert r.constraint_violation <= 1e-9, (name, r.constraint_violation)
        assert r.kkt_residual <= 1e-6, (name, r.kkt_residual)
    assert a.objective_value == pytest.approx(b.objective_value, rel=1e-9, abs=0.0), name
    assert abs(a.iterations - b.iterations) <= 2 + b.iterations // 10, (
        name, a.iterations, b.iterations)


def test_auto_takes_stagewise_for_long_horizons_and_plan_validates_newton():
    from og_planner.core.models.errors import ProblemError
    from og_planner.core.planning.optimizer import STAGEWISE_MIN_HORIZON

    p = load_scenario("paper_range_squared").copy(horizon=STAGEWISE_MIN_HORIZON + 1,
                                                  control_bound=0.8, initial_controls=None)
    calls = []
    orig = StagewiseNewtonSystem.factor

    def spy(self, delta):
        calls.append(delta)
        return orig(self, delta)

    StagewiseNewtonSystem.factor = spy
    try:
        r = plan(p, PlanSettings("tlqg"))
    finally:
        StagewiseNewtonSystem.factor = orig
    assert r.status == "converged" and calls
    with pytest.raises(ProblemError, match="^newton"):
        plan(p, PlanSettings("tlqg", newton="banded"))
    with pytest.raises(ProblemError, match="^newton"):
        plan(p, PlanSettings("og", newton="stagewise"))


def _long_problem(K):
    """Scenario 1's landmarks and noises, straight-line start, r_u = 0.8 (issue 13)."""
    return load_scenario("paper_range_squared").copy(horizon=K, control_bound=0.8,
                                                     initial_controls=None)


def test_newton_step_memory_is_linear_in_the_horizon():
    """K = 2000 (N = 4000): one interior-point iteration allocates far less than N^2 doubles."""
    K = 2000
    p = _long_problem(K)
    N = 2 * K
    tracemalloc.start()
    try:
        r = plan(p, PlanSettings("tlqg", max_iterations=1))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert r.status == "iteration_limit" and r.iterations == 1
    assert peak < N * N * 8 / 8, peak  # one N x N array is 128 MB; measured ~5 MB


def test_deadline_inside_the_recursions():
    p = _long_problem(200)
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    z = bc.interior_start(p, p.initial_guess().reshape(-1))
    s = StagewiseNewtonSystem(f, 1.0, deadline=time.perf_counter() - 1.0)
    s.linearize(z)
    s.assemble(np.full(f.K + 1, 0.1), np.full(f.K + 1, 0.1))
    with pytest.raises(DeadlineError):
        s.factor(0.0)


def test_deadline_raised_mid_iteration_returns_the_feasible_iterate():
    """A Newton system that runs out of time in its 3rd factorization: time_limit, iterate kept."""
    p = load_scenario("paper_range")
    f = PlanFunctions(p, "tlqg")
    bc = BallConstraints(f)
    z0 = p.initial_controls.reshape(-1)

    class Late(DenseNewtonSystem):
        n = 0

        def linearize(self, z):
            Late.n += 1
            super().linearize(z)

        def factor(self, delta):
            if Late.n == 3:
                raise DeadlineError
            return super().factor(delta)

    res = ipm_minimize(f.fun, f.grad, bc.cons, bc.curv, Late(f.hess, bc.jac, bc.hess), z0)
    assert res.status == "time_limit" and res.iterations == 2
    assert bc.cons(res.z).min() > 0.0


def test_time_limit_holds_when_one_iteration_is_long():
    """K = 3000 with time_limit 0.05 s: stopped inside the first iterations (dense: > 10 s)."""
    p = _long_problem(3000)
    t0 = time.perf_counter()
    r = plan(p, PlanSettings("tlqg", time_limit=0.05))
    wall = time.perf_counter() - t0
    assert r.status == "time_limit", r.message
    assert np.all(np.isfinite(r.controls))
    assert wall < 5.0, wall  # generous: only catches a solve that ignores the limit


def test_progress_is_called_once_per_iteration_and_its_errors_propagate():
    p = load_scenario("paper_range")
    seen = []
    r = plan(p, PlanSettings("tlqg"), progress=seen.append)
    assert [s["iteration"] for s in seen] == list(range(r.iterations + 1))
    assert all(set(s) == {"iteration", "objective", "kkt_error", "elapsed"} for s in seen)
    assert seen[-1]["kkt_error"] == pytest.approx(r.kkt_residual)
    assert seen[0]["objective"] == pytest.approx(1.0)  # scaled by the start's value
    assert all(b["elapsed"] >= a["elapsed"] for a, b in zip(seen, seen[1:]))

    class CancelledError(Exception):
        pass

    def cancel(info):
        if info["iteration"] == 3:
            raise CancelledError

    with pytest.raises(CancelledError):
        plan(p, PlanSettings("tlqg"), progress=cancel)

    def bad(info):  # a ValueError is not swallowed as a "numerical failure"
        raise ValueError("from the callback")

    with pytest.raises(ValueError, match="from the callback"):
        plan(p, PlanSettings("tlqg"), progress=bad)
    with pytest.raises(ValueError, match="from the callback"):
        plan(p, PlanSettings("og"), progress=bad)
    slsqp = []
    r = plan(p, PlanSettings("og"), progress=slsqp.append)
    assert [s["iteration"] for s in slsqp] == list(range(1, len(slsqp) + 1)) and slsqp
    assert np.isnan(slsqp[0]["kkt_error"])


def test_lin_aware_evaluations_check_the_deadline():
    """lin_aware's forward pass (the slow part of its iterations) stops at the deadline."""
    p = _long_problem(200)
    f = PlanFunctions(p, "lin_aware")
    z = p.initial_guess().reshape(-1)
    with pytest.raises(DeadlineError):
        f.fun(z, time.perf_counter() - 1.0)
    assert np.isfinite(f.fun(z))
    with pytest.raises(DeadlineError):
        f.grad(z + 1e-3, time.perf_counter() - 1.0)
    r = plan(p, PlanSettings("lin_aware", time_limit=1e-3))
    assert r.status == "time_limit" and np.isfinite(r.objective_value)
